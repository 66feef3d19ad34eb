"""A hosted run's execute sequence (execution/hosted.py) against a fake controller and a
fake TaskRun: the order of the mode switches, refusals before anything moves, cancel,
timeout, feedback and the controller's stop ending the run."""
from __future__ import annotations

import threading

import pytest

from dmp_hfpc.control.supervisor import GRAVITY_COMPENSATION, HOLD, HYBRID, SAFETY_STOP
from dmp_hfpc.execution.hosted import CANCELLED, HostedRun, drive


class FakeTaskRun:
    def __init__(self, ticks_to_end: int = 3, limit: float = 1.0) -> None:
        self.finished, self.status, self.message = False, "running", ""
        self.limit, self.ticks_to_end, self.command, self.next_time = limit, ticks_to_end, "cmd", 0.1

    def stop(self, status: str, message: str) -> None:
        self.finished, self.status, self.message = True, status, message

    def tick(self, t, q, reading):
        self.ticks_to_end -= 1
        if self.ticks_to_end <= 0:
            self.stop("done", "done")
        return "setpoint"

    def progress(self):
        return "progress"


class FakeController:
    def __init__(self, refuse: str | None = None, unmatched: str | None = None, on_hybrid=None) -> None:
        self.calls, self.refuse, self.unmatched, self.on_hybrid, self.gone = [], refuse, unmatched, on_hybrid, False

    def set_mode(self, mode: int, start_time: float = 0.0, run_id: int = 0):
        self.calls.append((mode, start_time, run_id))
        if self.refuse is not None and mode == HYBRID:
            return False, self.refuse
        if mode == HYBRID and self.on_hybrid is not None:
            self.on_hybrid()
        return True, "ok"

    def match_setpoints(self, run):
        return self.unmatched

    def controller_gone(self) -> bool:
        return self.gone


def test_the_run_takes_its_id_in_hold_then_hybrid_from_its_start_and_holds_after_it_ends():
    run = HostedRun(FakeTaskRun())
    ticker = threading.Thread(target=lambda: [run.tick(0.1 * k, None, None) for k in range(3)])
    controller = FakeController(on_hybrid=ticker.start)
    assert drive(run, 7, 2.5, controller, period=0.01) is None
    assert controller.calls == [(HOLD, 0.0, 7), (HYBRID, 2.5, 7), (HOLD, 0.0, 0)]
    assert run.start == 2.5 and run.first_tick == 0.0 and run.task_run.status == "done"
    assert run.setpoint == "setpoint"


@pytest.mark.parametrize("refuse, unmatched", [("the hybrid controller's set_mode service is not available", None),
                                               (None, "the hybrid controller did not subscribe")])
def test_a_refusal_before_the_start_is_said_and_the_arm_never_goes_hybrid(refuse, unmatched):
    controller = FakeController(refuse=refuse, unmatched=unmatched)
    assert drive(HostedRun(FakeTaskRun()), 7, 0.0, controller, period=0.01) == (refuse or unmatched)
    assert (HYBRID, 0.0, 7) not in controller.calls[:-1] and controller.calls[0] == (HOLD, 0.0, 7)


def test_a_cancel_ends_the_run_aborted_and_feedback_came_before():
    feedback, asked = [], []
    run = HostedRun(FakeTaskRun(ticks_to_end=10 ** 9))
    assert drive(run, 7, 0.0, FakeController(), period=0.01, feedback=feedback.append,
                 cancelled=lambda: asked.append(1) or len(asked) > 3) is None
    assert run.task_run.status == "aborted" and run.task_run.message == CANCELLED and feedback[:1] == ["progress"]


def test_no_states_within_the_wall_budget_is_a_timeout_and_no_hold_is_asked_of_a_controller_gone():
    now = [0.0]

    def clock():
        now[0] += 30.0
        return now[0]
    controller = FakeController()
    controller.gone = True
    run = HostedRun(FakeTaskRun(ticks_to_end=10 ** 9))
    assert drive(run, 7, 0.0, controller, period=0.001, clock=clock) is None
    assert run.task_run.status == "timeout" and "is the simulator running" in run.task_run.message
    assert controller.calls[-1][0] == HYBRID                   # no hold asked of a controller that left


def test_the_controllers_safety_stop_or_leaving_hybrid_mode_ends_the_run():
    run = HostedRun(FakeTaskRun(ticks_to_end=10 ** 9))
    run.controller_mode(GRAVITY_COMPENSATION, "")                     # before the run is hybrid: nothing
    assert run.active
    run.controller_mode(HYBRID, "")
    run.controller_mode(GRAVITY_COMPENSATION, "")
    assert run.task_run.status == "aborted" and "left hybrid mode for gravity_compensation" in run.task_run.message
    stopped = HostedRun(FakeTaskRun(ticks_to_end=10 ** 9))
    stopped.controller_mode(SAFETY_STOP, "contact force 41.7 N")
    assert stopped.task_run.status == "safety_stop" and stopped.done.is_set()
    assert "contact force 41.7 N" in stopped.task_run.message


def test_with_a_reset_the_arm_rests_in_gravity_compensation_and_the_run_starts_the_hold_after_it():
    run = HostedRun(FakeTaskRun())
    ticker = threading.Thread(target=lambda: [run.tick(10.0 + 0.1 * k, None, None) for k in range(3)])
    controller = FakeController(on_hybrid=ticker.start)
    resets = []

    def reset():
        resets.append(list(controller.calls))
        return True, "reset", 10.0
    assert drive(run, 7, 0.0, controller, reset=reset, reset_hold=1.5, period=0.01) is None
    assert resets == [[(GRAVITY_COMPENSATION, 0.0, 7)]]          # the run's id taken, the arm limp, then the reset
    assert controller.calls == [(GRAVITY_COMPENSATION, 0.0, 7), (HYBRID, 11.5, 7), (HOLD, 0.0, 0)]
    assert run.start == 11.5


def test_a_refused_reset_is_the_runs_refusal():
    controller = FakeController()
    assert drive(HostedRun(FakeTaskRun()), 7, 0.0, controller, reset=lambda: (False, "reset_scene refused: x", 0.0),
                 period=0.01) == "reset_scene refused: x"
    assert HYBRID not in [mode for mode, _, _ in controller.calls]


def test_the_tick_orders_run_side_ticks_from_the_start_while_the_run_is_active():
    run = HostedRun(FakeTaskRun(ticks_to_end=2), start=1.0)
    assert run.tick_state(999_999_999, None, None) is None and run.first_tick is None     # before the start
    assert run.tick_state(1_000_000_000, None, None) == ("cmd", 1.0, 0.1)
    assert run.tick_state(1_001_000_000, None, None) == ("cmd", pytest.approx(1.001, abs=1e-12), 0.1) and not run.active
    assert run.tick_state(1_002_000_000, None, None) is None                               # it finished
