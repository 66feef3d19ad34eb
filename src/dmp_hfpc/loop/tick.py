"""The loop's tick order, written once: for each state, the run ticks and hands its
setpoint to the controller, the controller answers with torques, and the run learns the
controller's mode (a safety stop ends it); the host then steps the physics with the
torques.  execute_task hosts it with the run and the supervisor in process; the composed
graph (dmp_hfpc_bringup.loop) with the DMP server's and the controller's nodes; the
separate graph keeps the same order with topics at its seams (lockstep: the controller
answers a state only once the setpoint due at it has come).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from dmp_hfpc.control.law import HybridCommandSet
from dmp_hfpc.control.supervisor import TickResult
from dmp_hfpc.execution.run import Handoff


class RunSide(Protocol):
    def tick_state(self, t_ns: int, q: np.ndarray, reading: np.ndarray) -> Handoff | None:
        """The run's tick for the state stamped t_ns: a new setpoint, or None."""

    def controller_mode(self, mode: int, safety_reason: str) -> None:
        """The controller's mode after the tick (a safety stop ends the run)."""


class ControllerSide(Protocol):
    def set_setpoint(self, command: HybridCommandSet, t: float, next_time: float | None) -> None: ...

    def answer_state(self, t_ns: int, q: np.ndarray, dq: np.ndarray, reading: np.ndarray) -> TickResult: ...


class TickOrder:
    """state -> run -> controller -> (the host's) physics."""

    def __init__(self, run: RunSide, controller: ControllerSide) -> None:
        self.run = run
        self.controller = controller

    def answer(self, t_ns: int, q: np.ndarray, dq: np.ndarray, reading: np.ndarray) -> TickResult:
        """The controller's answer to the state stamped t_ns (ns): joints q, dq (nq,),
        the F/T reading (6,) the run and the law see."""
        setpoint = self.run.tick_state(t_ns, q, reading)
        if setpoint is not None:
            self.controller.set_setpoint(*setpoint)
        result = self.controller.answer_state(t_ns, q, dq, reading)
        self.run.controller_mode(result.mode, result.safety_reason)
        return result
