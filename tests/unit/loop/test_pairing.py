"""StatePairing: each joint state with the F/T reading of its step, whatever order the
two topics deliver in, and never a wait for a reading that can no longer come."""
from __future__ import annotations

import numpy as np

from dmp_hfpc.loop.pairing import KEEP, StatePairing


def _ms(k: int) -> int:
    return k * 1_000_000


def test_a_state_gets_the_reading_of_its_step_in_either_order():
    p = StatePairing()
    p.add_reading(_ms(0), np.zeros(6))
    p.add_state(_ms(1), "s1")
    assert p.first_ready() is None                        # its reading may still come
    p.add_reading(_ms(1), np.ones(6))
    stamp, state, reading = p.first_ready()
    assert (stamp, state) == (_ms(1), "s1") and np.array_equal(reading, np.ones(6))


def test_a_lost_reading_is_replaced_by_the_newest_earlier_one():
    p = StatePairing()
    for k in (0, 1, 3):
        p.add_reading(_ms(k), np.full(6, float(k)))
    p.add_state(_ms(2), "s2")
    assert p.first_ready()[2][0] == 1.0


def test_a_state_older_than_every_reading_kept_comes_without_one():
    """A backlog of states behind KEEP readings (a node whose 1 kHz path stalled while
    its queues overflowed): before, first_ready waited for ever on the first one, and
    the DMP server never ticked its run again."""
    p = StatePairing()
    for k in range(100, 100 + KEEP + 10):
        p.add_reading(_ms(k), np.full(6, float(k)))
    p.add_state(_ms(50), "old")
    p.add_state(_ms(120), "kept")
    assert p.first_ready() == (_ms(50), "old", None)
    p.pop_first()
    stamp, state, reading = p.first_ready()
    assert (stamp, state) == (_ms(120), "kept") and reading[0] == 120.0


class _Lockstep:
    """A LockstepAnswers with a fake clock and setpoints due at the given stamps (s)."""

    def __init__(self, due_at=(), timeout=2.0) -> None:
        from dmp_hfpc.loop.pairing import LockstepAnswers
        self.now, self.due, self.answered, self.faults = 0.0, set(due_at), [], []
        self.lockstep = LockstepAnswers(lambda t: round(t, 6) in self.due,
                                        lambda stamp, state, reading: self.answered.append((stamp, state, reading[0])),
                                        self.faults.append, timeout, clock=lambda: self.now)


def test_lockstep_answers_each_state_once_its_reading_is_in():
    f = _Lockstep()
    f.lockstep.add_reading(_ms(1), np.full(6, 1.0))
    f.lockstep.add_state(_ms(2), "s2")                  # its reading is not in yet
    assert f.answered == []
    f.lockstep.add_reading(_ms(2), np.full(6, 2.0))
    assert f.answered == [(_ms(2), "s2", 2.0)]


def test_lockstep_waits_for_a_due_setpoint_and_answers_in_order_once_it_came():
    f = _Lockstep(due_at=[0.003])
    for k in (3, 4):
        f.lockstep.add_reading(_ms(k), np.full(6, float(k)))
        f.lockstep.add_state(_ms(k), f"s{k}")
    assert f.answered == []                              # s3 waits for its setpoint, s4 behind it
    f.due.clear()                                        # the setpoint came
    f.lockstep.answer_ready()
    assert [a[1] for a in f.answered] == ["s3", "s4"]


def test_lockstep_faults_on_a_state_kept_waiting_naming_what_it_waited_for():
    f = _Lockstep(due_at=[0.005], timeout=2.0)
    f.lockstep.add_reading(_ms(5), np.full(6, 5.0))
    f.lockstep.add_state(_ms(5), "s5")
    f.now = 1.9
    f.lockstep.check()
    assert f.faults == [] and f.answered == []
    f.now = 2.1
    f.lockstep.check()
    assert f.faults == ["watchdog fault: the state at t = 0.005 s waited 2.0 s for its setpoint (is the DMP "
                        "server running?)"]
    assert f.answered == [(_ms(5), "s5", 5.0)]           # answered (the supervisor holds the arm)
