"""The controller's modes and watchdogs around the hybrid control law.

Modes (the ControllerState constants):
- GRAVITY_COMPENSATION: tau = the holding torque (gravity less the shoulder
  spring); the arm is free to be moved, as for kinesthetic demonstrations.
- HOLD: position control of the pose latched when the mode was entered.
- HYBRID: follow the latest setpoint (control.HybridCommandSet).
- SAFETY_STOP: entered from HYBRID when the contact force exceeds the gains'
  force_limit; holds the pose at that moment until a mode is set again.

Setpoints come at their own rate (the DMP server's setpoint_rate); each tick
evaluates the latest one at the tick's time (control.command_at: "extrapolate"
along its twist and acceleration, or "hold").  A setpoint says when the next one
is due (`setpoint_due` tells a host when to wait for it).  A mode can be set to
take effect at a given time of the state's clock, so that a host switches at the
same tick however late its request arrives.

Watchdog: in HYBRID a setpoint older than `command_timeout` (s of the state's
clock) switches to holding the current pose (reported as command_stale) until
a fresh setpoint arrives.  The held pose also becomes the null-space posture.  A joint jump of more than JOINT_JUMP between two
states (a simulator reset) re-latches the holds at the new pose.  The
stale-*state* watchdog is the node's: without
states there is nothing to compute from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import SETPOINT_EVALUATIONS, ControlOutput, HybridCommandSet, HybridController, HybridGains, command_at
from .robot import BaxterArm

GRAVITY_COMPENSATION, HOLD, HYBRID, SAFETY_STOP = 0, 1, 2, 3
MODE_NAMES = {GRAVITY_COMPENSATION: "gravity_compensation", HOLD: "hold", HYBRID: "hybrid",
              SAFETY_STOP: "safety_stop"}
# What set_mode takes, by name (SAFETY_STOP is entered, never set).
SETTABLE_MODES = {MODE_NAMES[m]: m for m in (GRAVITY_COMPENSATION, HOLD, HYBRID)}
COMMAND_TIMEOUT = 0.05       # s
JOINT_JUMP = 0.05            # rad between two states (50 rad/s at 1 kHz): a teleport, not motion


@dataclass
class TickResult:
    tau: np.ndarray
    output: ControlOutput | None
    command: HybridCommandSet | None
    mode: int
    command_stale: bool
    safety_reason: str


class ControlSupervisor:
    def __init__(self, arm: BaxterArm, gains: HybridGains = HybridGains(), dt: float = 1e-3,
                 command_timeout: float = COMMAND_TIMEOUT, posture: np.ndarray | None = None,
                 mode: int = GRAVITY_COMPENSATION, evaluation: str = "extrapolate"):
        if evaluation not in SETPOINT_EVALUATIONS:
            raise ValueError(f"setpoint evaluation must be one of {SETPOINT_EVALUATIONS}, got {evaluation!r}")
        self.arm = arm
        self.evaluation = evaluation
        self.controller = HybridController(arm, gains, dt, posture)
        self.command_timeout = command_timeout
        self.mode = mode
        self._hold: HybridCommandSet | None = None
        self._command: HybridCommandSet | None = None
        self._command_time = -np.inf
        self._next_setpoint: float | None = None    # s; None: no setpoint since the mode was set
        self._pending_mode: tuple[int, float] | None = None
        self._stale_hold: HybridCommandSet | None = None
        self.safety_reason = ""
        self._q: np.ndarray | None = None
        self._t = -np.inf                           # s, the last tick's time

    def set_mode(self, mode: int, at: float | None = None) -> str:
        """Switch mode now, or at the first tick at or after time `at` (s, the states'
        clock); HOLD latches the pose of that tick.  Returns a description."""
        if mode not in SETTABLE_MODES.values():
            raise ValueError(f"mode must be 0 (gravity compensation), 1 (hold) or 2 (hybrid), got {mode}")
        if mode == HOLD and self._q is None:
            raise ValueError("no joint state received yet: cannot latch a pose to hold")
        if at is not None:
            if not np.isfinite(at):
                raise ValueError(f"the switch time must be finite, got {at}")
            self._pending_mode = (mode, float(at))
            return f"{MODE_NAMES[mode]} from t = {at:.3f} s"
        self._pending_mode = None
        return self._switch(mode, self._t)

    def _switch(self, mode: int, t: float) -> str:
        if mode == HOLD:
            # Latched at the next state, not the last one seen: after a simulator reset
            # the last one may be a pose the arm has just left.
            self._hold = None
        self.mode = mode
        self.safety_reason = ""
        self.controller.reset_integral()
        self.controller.reset_force_limit()
        self._stale_hold = None
        if self._command_time < t:        # a setpoint stamped for the switching tick counts
            self._next_setpoint = None
        return MODE_NAMES[mode]

    def set_command(self, command: HybridCommandSet, t: float, next_time: float | None = None) -> None:
        """The setpoint stamped t (s); next_time: when the next one is due (None: none is)."""
        self._command, self._command_time = command, t
        self._next_setpoint = np.inf if next_time is None else next_time

    def setpoint_due(self, t: float) -> bool:
        """Whether the tick at t (s) needs a setpoint not yet received: in HYBRID, the
        first tick after the mode was set, then each tick at or after the announced time."""
        if self._pending_mode is not None and t >= self._pending_mode[1]:
            if self._pending_mode[0] != HYBRID:
                return False
            return self._command_time < t or t >= self._next_setpoint
        return self.mode == HYBRID and (self._next_setpoint is None or t >= self._next_setpoint)

    def _pose_here(self) -> HybridCommandSet:
        """Hold the current pose, with the current joints as the null-space posture."""
        self.arm.update(self._q, np.zeros(self.arm.nq))
        self.controller.posture = self._q.copy()
        return HybridCommandSet(pose=self.arm.tool_pose().copy())

    def tick(self, t: float, q: np.ndarray, dq: np.ndarray, wrench: np.ndarray) -> TickResult:
        """Torques (7,) for the state at time t (s) with the sensed wrench (6,), base frame."""
        if self._q is not None and np.max(np.abs(q - self._q)) > JOINT_JUMP:
            # No arm moves this far in one tick: the simulator was reset under us.  Hold
            # where the arm now is, not where it was (that pull flung it across the room).
            self._hold = None
            self._stale_hold = None
            self.controller.reset_integral()
        self._q, self._t = q, t
        if self._pending_mode is not None and t >= self._pending_mode[1]:
            mode, self._pending_mode = self._pending_mode[0], None
            self._switch(mode, t)
        stale = False
        if self.mode == GRAVITY_COMPENSATION:
            self.arm.update(q, dq)
            return TickResult(self.arm.holding_torque(q), None, None, self.mode, False, "")
        if self.mode == HYBRID:
            if self._command is None or t - self._command_time > self.command_timeout:
                stale = True
                if self._stale_hold is None:
                    self._stale_hold = self._pose_here()
                    self.controller.reset_integral()
                cmd = self._stale_hold
            else:
                self._stale_hold = None
                # In whole nanoseconds, as stamps hold them: the same at any absolute time.
                age = round((t - self._command_time) * 1e9) * 1e-9
                cmd = command_at(self._command, age, self.evaluation)
        else:
            if self._hold is None:
                self._hold = self._pose_here()
            cmd = self._hold
        out = self.controller.compute(q, dq, cmd, wrench)
        if out.safety_stop and self.mode == HYBRID:
            self.mode = SAFETY_STOP
            gains = self.controller.gains
            self.safety_reason = (f"contact force {self.controller.mean_contact_force:.1f} N (mean over "
                                  f"{gains.force_limit_window * 1e3:.0f} ms) above the limit {gains.force_limit:.1f} N")
            self._hold = self._pose_here()
            self.controller.reset_integral()
            out = self.controller.compute(q, dq, self._hold, wrench)
        return TickResult(out.tau, out, cmd, self.mode, stale, self.safety_reason)
