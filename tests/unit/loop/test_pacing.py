"""The wall-clock pacing and step timing a realtime host uses (loop/pacing.py), on a fake clock."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.loop.pacing import GC_SLACK, LATE, StepTimes, TickClock, window_timing

DT = 1e-3


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _spinner(clock: FakeClock):
    """A host's spin that takes all the time it is given: (the times given, spin)."""
    spins = []

    def spin(left):
        spins.append(left)
        clock.now += left
    return spins, spin


class FakeCollector:
    def __init__(self, clock: FakeClock, due: bool = True, cost: float = 0.0) -> None:
        self.clock, self._due, self.cost, self.runs = clock, due, cost, []

    def due(self) -> bool:
        return self._due

    def collect(self) -> None:
        self.runs.append(self.clock.now)
        self.clock.now += self.cost


def test_each_wait_ends_at_the_next_tick_with_the_host_spinning_in_between():
    clock = FakeClock()
    ticks = TickClock(DT, clock, gc_count=lambda: 0, gc_threshold=700)
    spins, spin = _spinner(clock)                # the host's callbacks take all the time left
    start = clock.now
    for k in range(1, 6):
        clock.now += 0.0002                  # the step's own work
        ticks.wait(spin, FakeCollector(clock, due=False))
        assert clock.now == pytest.approx(start + k * DT, abs=1e-12)
    assert spins == pytest.approx([DT - 0.0002] * 5)


def test_a_due_collection_runs_in_the_wait_only_with_room_for_it_or_when_overdue():
    clock = FakeClock()
    ticks = TickClock(DT, clock, gc_count=lambda: 0, gc_threshold=700)
    roomy = FakeCollector(clock)
    ticks.wait(lambda left: setattr(clock, "now", clock.now + left), roomy)      # a whole dt away
    assert roomy.runs == [clock.now - DT]
    clock.now += DT - GC_SLACK / 2                                              # the next tick is close
    close = FakeCollector(clock)
    ticks.wait(lambda left: setattr(clock, "now", clock.now + left), close)
    assert close.runs == []
    overdue = TickClock(DT, clock, gc_count=lambda: 10_000, gc_threshold=700)   # over GC_OVERDUE x 700
    clock.now += DT - GC_SLACK / 2
    piled = FakeCollector(clock)
    overdue.wait(lambda left: setattr(clock, "now", clock.now + left), piled)
    assert len(piled.runs) == 1


def test_far_behind_the_clock_restarts_from_now_instead_of_catching_up():
    clock = FakeClock()
    ticks = TickClock(DT, clock, gc_count=lambda: 0, gc_threshold=700)
    clock.now += 0.5                                                            # a 500 ms stall
    ticks.wait(lambda left: None, FakeCollector(clock, due=False))
    assert ticks.next_tick == clock.now
    clock.now += 0.0003
    ticks.wait(lambda left: setattr(clock, "now", clock.now + left), FakeCollector(clock, due=False))
    assert clock.now == pytest.approx(ticks.next_tick) and ticks.next_tick == pytest.approx(100.5 + DT)


def test_a_window_gives_the_order_statistics_and_the_late_steps_per_10k():
    rng = np.random.default_rng(0)
    periods = rng.uniform(0.0009, 0.0011, 1000)
    periods[[3, 500, 900]] = [0.002, 0.004, 0.0016]                            # three over 1.5 dt
    ordered = np.sort(periods)
    timing = window_timing(periods.copy(), DT)
    assert timing.p50 == ordered[500] and timing.p99 == ordered[990] and timing.max == 0.004
    assert timing.late_per_10k == 30.0 and LATE == 1.5


def test_step_times_report_once_per_window_and_the_real_time_factor_once_per_second():
    clock = FakeClock()
    times = StepTimes(100, DT, clock)
    reports, factors = [], []
    sim = 0.0
    for _ in range(2500):
        clock.now += DT
        sim += DT / 2                                                           # half real time
        if timing := times.step(clock.now):
            reports.append(timing)
        if (rtf := times.real_time_factor(clock.now, sim)) is not None:
            factors.append(rtf)
    assert len(reports) == 25 and all(r.p50 == pytest.approx(DT) and r.late_per_10k == 0 for r in reports)
    assert len(factors) == 2 and factors == pytest.approx([0.5, 0.5], rel=1e-3)
    with pytest.raises(ValueError, match="at least 2 steps"):
        StepTimes(1, DT, clock)


def test_the_lockstep_wait_ends_when_the_answer_comes_spinning_at_most_poll_at_a_time():
    from dmp_hfpc.loop.pacing import AnswerWatchdog
    clock = FakeClock()
    watchdog = AnswerWatchdog(timeout=5.0, poll=0.1, clock=clock)
    spins, spin = _spinner(clock)
    start = clock.now
    watchdog.wait(lambda: clock.now - start >= 0.25, spin, lambda: True)    # the answer after 0.25 s
    assert spins == pytest.approx([0.1, 0.1, 0.1]) and watchdog.faults == 0


def test_the_lockstep_wait_gives_up_at_its_timeout_or_a_stop_and_faults_are_logged_once_a_second():
    from dmp_hfpc.loop.pacing import LOG_PERIOD, AnswerWatchdog
    clock = FakeClock()
    watchdog = AnswerWatchdog(timeout=0.35, poll=0.1, clock=clock)
    spins, spin = _spinner(clock)
    watchdog.wait(lambda: False, spin, lambda: True)
    assert spins == pytest.approx([0.1, 0.1, 0.1, 0.05]) and clock.now == pytest.approx(100.35)
    spins.clear()
    watchdog.wait(lambda: False, spin, lambda: False)                       # a stop: no wait at all
    assert spins == []
    logged = []
    for _ in range(30):                                                      # 30 faults over 3 s
        logged.append(watchdog.fault())
        clock.now += 0.1
    assert watchdog.faults == 30 and sum(logged) == 3 and logged[0] and LOG_PERIOD == 1.0
