"""The tick order (loop/tick.py): run, its setpoint to the controller, the controller,
the controller's mode to the run; with fakes that record what they were handed."""
from __future__ import annotations

import numpy as np

from dmp_hfpc.control.supervisor import HYBRID, SAFETY_STOP, TickResult
from dmp_hfpc.loop.tick import TickOrder


class Run:
    def __init__(self, calls, handoffs):
        self.calls, self.handoffs = calls, iter(handoffs)

    def tick_state(self, t_ns, q, reading):
        self.calls.append(("run", t_ns, q.tolist(), reading.tolist()))
        return next(self.handoffs)

    def controller_mode(self, mode, safety_reason):
        self.calls.append(("mode", mode, safety_reason))


class Controller:
    def __init__(self, calls, mode=HYBRID, reason=""):
        self.calls, self.mode, self.reason = calls, mode, reason

    def set_setpoint(self, command, t, next_time):
        self.calls.append(("setpoint", command, t, next_time))

    def answer_state(self, t_ns, q, dq, reading):
        self.calls.append(("controller", t_ns, dq.tolist()))
        return TickResult(tau=np.full(len(q), 0.5), output=None, command=None, mode=self.mode,
                          command_stale=False, safety_reason=self.reason)


def test_the_run_ticks_first_its_setpoint_reaches_the_controller_before_it_answers_then_the_run_sees_the_mode():
    calls = []
    order = TickOrder(Run(calls, [("cmd", 0.001, 0.005), None]), Controller(calls))
    q, dq, reading = np.zeros(7), np.ones(7), np.arange(6.0)
    result = order.answer(1_000_000, q, dq, reading)
    assert [c[0] for c in calls] == ["run", "setpoint", "controller", "mode"]
    assert calls[1] == ("setpoint", "cmd", 0.001, 0.005) and calls[0][3] == reading.tolist()
    np.testing.assert_array_equal(result.tau, np.full(7, 0.5))
    calls.clear()
    order.answer(2_000_000, q, dq, reading)                 # no new setpoint: none handed on
    assert [c[0] for c in calls] == ["run", "controller", "mode"]


def test_the_run_learns_a_safety_stop_in_the_tick_it_happened():
    calls = []
    order = TickOrder(Run(calls, [None]), Controller(calls, SAFETY_STOP, "force limit"))
    order.answer(0, np.zeros(6), np.zeros(6), np.zeros(6))
    assert calls[-1] == ("mode", SAFETY_STOP, "force limit")
