"""The controller's modes and watchdogs around the hybrid control law.

Modes (the ControllerState constants):
- GRAVITY_COMPENSATION: tau = the holding torque (gravity less the shoulder
  spring); the arm is free to be moved, as for kinesthetic demonstrations.
- HOLD: position control of the pose latched when the mode was entered.
- HYBRID: follow the latest setpoint (control.HybridCommandSet).
- SAFETY_STOP: entered from HYBRID when the contact force exceeds the gains'
  force_limit; holds the pose at that moment until a mode is set again.

Watchdog: in HYBRID a setpoint older than `command_timeout` (s of the state's
clock) switches to holding the current pose (reported as command_stale) until
a fresh setpoint arrives.  A joint jump of more than JOINT_JUMP between two
states (a simulator reset) re-latches the holds at the new pose.  The
stale-*state* watchdog is the node's: without
states there is nothing to compute from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import ControlOutput, HybridCommandSet, HybridController, HybridGains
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
                 mode: int = GRAVITY_COMPENSATION):
        self.arm = arm
        self.controller = HybridController(arm, gains, dt, posture)
        self.command_timeout = command_timeout
        self.mode = mode
        self._hold: HybridCommandSet | None = None
        self._command: HybridCommandSet | None = None
        self._command_time = -np.inf
        self._stale_hold: HybridCommandSet | None = None
        self.safety_reason = ""
        self._q: np.ndarray | None = None

    def set_mode(self, mode: int) -> str:
        """Switch mode; HOLD latches the current pose.  Returns a description."""
        if mode not in SETTABLE_MODES.values():
            raise ValueError(f"mode must be 0 (gravity compensation), 1 (hold) or 2 (hybrid), got {mode}")
        if mode == HOLD:
            if self._q is None:
                raise ValueError("no joint state received yet: cannot latch a pose to hold")
            # Latched at the next state, not the last one seen: after a simulator reset
            # the last one may be a pose the arm has just left.
            self._hold = None
        self.mode = mode
        self.safety_reason = ""
        self.controller.reset_integral()
        self.controller.reset_force_limit()
        self._stale_hold = None
        return MODE_NAMES[mode]

    def set_command(self, command: HybridCommandSet, t: float) -> None:
        self._command, self._command_time = command, t

    def _pose_here(self) -> HybridCommandSet:
        self.arm.update(self._q, np.zeros(self.arm.nq))
        return HybridCommandSet(pose=self.arm.tool_pose().copy())

    def tick(self, t: float, q: np.ndarray, dq: np.ndarray, wrench: np.ndarray) -> TickResult:
        """Torques (7,) for the state at time t (s) with the sensed wrench (6,), base frame."""
        if self._q is not None and np.max(np.abs(q - self._q)) > JOINT_JUMP:
            # No arm moves this far in one tick: the simulator was reset under us.  Hold
            # where the arm now is, not where it was (that pull flung it across the room).
            self._hold = None
            self._stale_hold = None
            self.controller.reset_integral()
        self._q = q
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
                cmd = self._command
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
