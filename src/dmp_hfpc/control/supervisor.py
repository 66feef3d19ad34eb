"""The controller's modes and watchdogs around the hybrid control law.

Modes (the ControllerState constants):
- GRAVITY_COMPENSATION: tau = the holding torque (gravity less the shoulder
  spring); the arm is free to be moved, as for kinesthetic demonstrations.
- HOLD: position control of the pose latched when the mode was entered.
- HYBRID: follow the latest setpoint (control.HybridCommandSet).
- SAFETY_STOP: entered from HYBRID when the contact force exceeds the gains'
  force_limit, or the motion envelope is left; brakes the joints to rest, then holds
  them there (envelope.MotionEnvelope's stop_*), until a mode is set again.

Setpoints come at their own rate (the DMP server's setpoint_rate); each tick
evaluates the latest one at the tick's time (control.command_at: "extrapolate"
along its twist and acceleration, or "hold").  A setpoint says when the next one
is due (`setpoint_due` tells a host when to wait for it).  A mode can be set to
take effect at a given time of the state's clock, so that a host switches at the
same tick however late its request arrives.

Motion envelope (envelope.MotionEnvelope): in HYBRID each tick's setpoint and the
measured tool are checked against its limits; a violation stops as the force limit does
(SAFETY_STOP, with the reason).

Watchdog: in HYBRID a setpoint older than `command_timeout` (s of the state's
clock) switches to holding the current pose (reported as command_stale) until
a fresh setpoint arrives.  The held pose also becomes the null-space posture.  A joint jump of more than JOINT_JUMP between two
states (a simulator reset) re-latches the holds at the new pose.  The
stale-*state* watchdog is the node's: without
states there is nothing to compute from.
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from numba import njit

from dmp_hfpc.control.law import SETPOINT_EVALUATIONS, ControlOutput, HybridCommandSet, HybridController, HybridGains
from dmp_hfpc.control.kernel import CompiledHybridController, log3, rotation_after
from dmp_hfpc.control.envelope import MotionEnvelope
from dmp_hfpc.robot.arm import Arm

GRAVITY_COMPENSATION, HOLD, HYBRID, SAFETY_STOP = 0, 1, 2, 3
MODE_NAMES = {GRAVITY_COMPENSATION: "gravity_compensation", HOLD: "hold", HYBRID: "hybrid",
              SAFETY_STOP: "safety_stop"}
# What set_mode takes, by name (SAFETY_STOP is entered, never set).
SETTABLE_MODES = {MODE_NAMES[m]: m for m in (GRAVITY_COMPENSATION, HOLD, HYBRID)}
COMMAND_TIMEOUT = 0.05       # s
JOINT_JUMP = 0.05            # rad between two states (50 rad/s at 1 kHz): a teleport, not motion


@dataclass
class TickResult:
    tau: np.ndarray                     # (nq,) N m
    output: ControlOutput | None        # None in gravity compensation
    command: HybridCommandSet | None    # the setpoint followed, as received (output has it at this tick)
    mode: int
    command_stale: bool
    safety_reason: str
    wrench: np.ndarray | None = None    # (6,) the contact wrench, base (tick_sensed)


def force_overtravel(error: np.ndarray, cmd: HybridCommandSet) -> float:
    """How far (m) the tool is past the setpoint along the desired force: the largest
    (1 - S_i) max(0, sign(F_d,i) (p - p_d)_i) over C's linear axes i, for the position
    error (3,) p_d - p in base axes; 0 where S_i = 1 or F_d,i = 0."""
    return _force_overtravel(np.asarray(error, dtype=float), np.asarray(cmd.frame, dtype=float),
                             np.asarray(cmd.selection, dtype=float), np.asarray(cmd.wrench, dtype=float))


@njit("float64(float64[:], float64[:, :], float64[:], float64[:])", cache=True)
def _force_overtravel(error, base_R_C, selection, wrench):
    # Compiled: it runs every tick in hybrid mode.
    farthest = 0.0
    for i in range(3):
        share = 1.0 - selection[i]
        if share == 0.0:
            continue
        error_C = base_R_C[0, i] * error[0] + base_R_C[1, i] * error[1] + base_R_C[2, i] * error[2]
        force_C = base_R_C[0, i] * wrench[0] + base_R_C[1, i] * wrench[1] + base_R_C[2, i] * wrench[2]
        past = -error_C * np.sign(force_C)
        if past > 0.0 and share * past > farthest:
            farthest = share * past
    return farthest


@njit("float64(float64[:], float64[:])", cache=True)
def _largest_change(a, b):
    """max |a - b| (NaN if any difference is NaN, as numpy's max); every tick."""
    largest = 0.0
    for i in range(a.shape[0]):
        d = abs(a[i] - b[i])
        if d > largest or d != d:
            largest = d
            if d != d:
                break
    return largest


_ZERO6 = np.zeros(6)


@njit("float64(float64[:, :], float64[:], float64[:], float64, float64[:, :], float64[:], float64[:], float64)",
      cache=True)
def _turn(R_a, twist_a, accel_a, age_a, R_b, twist_b, accel_b, age_b):
    """|log3(R_a(age_a) R_b(age_b)^T)| (rad): the angle between two setpoints'
    orientations (3, 3), each moved on by its twist and accel (6,) over its age (s;
    control.kernel.rotation_after).  Compiled: it runs at each new setpoint."""
    Ra, Rb, rel = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    rotation_after(R_a, twist_a, accel_a, age_a, Ra)
    rotation_after(R_b, twist_b, accel_b, age_b, Rb)
    for i in range(3):
        for j in range(3):
            rel[i, j] = Ra[i, 0] * Rb[j, 0] + Ra[i, 1] * Rb[j, 1] + Ra[i, 2] * Rb[j, 2]
    w = np.empty(3)
    log3(rel, w)
    return math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])


# The envelope's per-tick measures, as _tick_measures writes them.
M_POSITION_ERROR, M_STEP, M_TOOL_SPEED, M_TOOL_ANGULAR_SPEED, M_OVERTRAVEL, M_JOINT_SPEED_RATIO, M_OUTSIDE = range(7)
MEASURES = 7


@njit("void(float64[:], float64[:], float64[:], float64[:], float64[:], float64[:, :], float64[:], float64[:], "
      "float64[:], float64[:], float64[:], float64[:], float64[::1])", cache=True)
def _tick_measures(setpoint, previous, controlled, twist, error, base_R_C, selection, wrench, dq, velocity_limit,
                   tool, box, out):
    """What MotionEnvelope checks each tick, into out (MEASURES,): |controlled| (m), the
    setpoint's (3,) step from `previous` (3,) (m), the tool's speed and angular speed
    from twist (6,), force_overtravel of error[:3], the largest |dq| / velocity_limit
    (NaN if any is), and 1 if the tool (3,) is outside box (6,: lower then upper
    corner; empty: no box), else 0; all base frame.  Compiled: it runs every tick in
    hybrid mode, where the same in numpy calls took ~20 us."""
    out[M_POSITION_ERROR] = math.sqrt(controlled[0] ** 2 + controlled[1] ** 2 + controlled[2] ** 2)
    out[M_STEP] = math.sqrt((setpoint[0] - previous[0]) ** 2 + (setpoint[1] - previous[1]) ** 2
                            + (setpoint[2] - previous[2]) ** 2)
    out[M_TOOL_SPEED] = math.sqrt(twist[0] ** 2 + twist[1] ** 2 + twist[2] ** 2)
    out[M_TOOL_ANGULAR_SPEED] = math.sqrt(twist[3] ** 2 + twist[4] ** 2 + twist[5] ** 2)
    out[M_OVERTRAVEL] = _force_overtravel(error[:3], base_R_C, selection, wrench)
    ratio = 0.0
    for i in range(dq.shape[0]):
        r = abs(dq[i]) / velocity_limit[i]
        if r > ratio or r != r:                    # a NaN sticks, as in numpy's max
            ratio = r
    out[M_JOINT_SPEED_RATIO] = ratio
    outside = 0.0
    if box.shape[0] == 6:
        for i in range(3):
            if not box[i] <= tool[i] <= box[3 + i]:
                outside = 1.0
    out[M_OUTSIDE] = outside


@dataclass
class SupervisorState:
    """What the supervisor carries from one tick to the next."""

    mode: int = GRAVITY_COMPENSATION
    safety_reason: str = ""                       # why the last safety stop came ("" none)
    q: np.ndarray | None = None                   # the last tick's joints
    t: float = -np.inf                            # s, the last tick's time
    command: HybridCommandSet | None = None       # the newest setpoint
    command_time: float = -np.inf                 # s, its stamp
    next_setpoint: float | None = None            # s, when the next is due; None: none since the mode was set
    pending_mode: tuple[int, float] | None = None   # a mode set for a later tick, and that tick's time (s)
    hold: HybridCommandSet | None = None          # HOLD's latched pose
    stale_hold: HybridCommandSet | None = None    # HYBRID's hold while the setpoint is stale
    rest_q: np.ndarray | None = None              # SAFETY_STOP: the joints held once at rest
    # The setpoint followed last in HYBRID and its stamp (s); None: none since the mode
    # was set or the joints jumped, so the next one steps from the tool.
    followed: HybridCommandSet | None = None
    followed_t: float = 0.0
    since: str = "hybrid mode started"            # why followed is None, for the envelope's message
    last_setpoint: np.ndarray | None = None       # the last HYBRID tick's setpoint position (m)
    last_setpoint_t: float = 0.0                  # s, that tick's time
    feedforward_violation: str = ""               # the envelope's verdict on the setpoint's twist, accel


class ControlSupervisor:
    def __init__(self, arm: Arm, gains: HybridGains = HybridGains(), dt: float = 1e-3,
                 command_timeout: float = COMMAND_TIMEOUT, posture: np.ndarray | None = None,
                 mode: int = GRAVITY_COMPENSATION, evaluation: str = "extrapolate",
                 envelope: MotionEnvelope = MotionEnvelope(), reference_law: bool = False):
        """reference_law: run control.HybridController (numpy) instead of its compiled twin."""
        if evaluation not in SETPOINT_EVALUATIONS:
            raise ValueError(f"setpoint evaluation must be one of {SETPOINT_EVALUATIONS}, got {evaluation!r}")
        self.arm = arm
        self.evaluation = evaluation
        self.controller = (HybridController if reference_law else CompiledHybridController)(arm, gains, dt, posture)
        self.command_timeout = command_timeout
        self.envelope = envelope
        self._box = None            # the workspace box's corners (envelope.workspace_box; set_support_surface)
        self._box_array = np.zeros(0)   # the same, (6,), lower then upper corner; empty: none
        self._measures = np.zeros(MEASURES)
        self._measured: HybridCommandSet | None = None      # the command whose arrays _arrays holds
        self._arrays: tuple = ()                            # its base_R_C, S and desired wrench, float
        self.dt = dt
        self.state = SupervisorState(mode=mode)

    @property
    def mode(self) -> int:
        return self.state.mode

    @mode.setter
    def mode(self, mode: int) -> None:
        self.state.mode = mode

    @property
    def safety_reason(self) -> str:
        return self.state.safety_reason

    @safety_reason.setter
    def safety_reason(self, reason: str) -> None:
        self.state.safety_reason = reason

    def set_mode(self, mode: int, at: float | None = None) -> str:
        """Switch mode now, or at the first tick at or after time `at` (s, the states'
        clock); HOLD latches the pose of that tick.  Returns a description."""
        if mode not in SETTABLE_MODES.values():
            raise ValueError(f"mode must be 0 (gravity compensation), 1 (hold) or 2 (hybrid), got {mode}")
        if mode == HOLD and self.state.q is None:
            raise ValueError("no joint state received yet: cannot latch a pose to hold")
        if at is not None:
            if not np.isfinite(at):
                raise ValueError(f"the switch time must be finite, got {at}")
            self.state.pending_mode = (mode, float(at))
            return f"{MODE_NAMES[mode]} from t = {at:.3f} s"
        self.state.pending_mode = None
        return self._switch(mode, self.state.t)

    def _switch(self, mode: int, t: float) -> str:
        if mode == HOLD:
            # Latched at the next state, not the last one seen: after a simulator reset
            # the last one may be a pose the arm has just left.
            self.state.hold = None
        elif mode == HYBRID and self.mode == GRAVITY_COMPENSATION and self.state.q is not None:
            self.controller.posture = self.state.q.copy()   # no hold latched one: the joints at the switch
        self.mode = mode
        self.safety_reason = ""
        self.state.last_setpoint = None
        self.state.followed, self.state.since = None, "hybrid mode started"
        self.controller.reset_integral()
        self.controller.reset_force_limit()
        self.state.stale_hold = None
        if self.state.command_time < t:        # a setpoint stamped for the switching tick counts
            self.state.next_setpoint = None
        return MODE_NAMES[mode]

    def fault(self, reason: str) -> None:
        """A host's watchdog fault (a setpoint or reading that never came): in HYBRID, or
        about to switch to it, the arm stops as at a limit (SAFETY_STOP with the reason,
        the pose of the next tick held), so that whoever runs the task learns why; in
        the other modes nothing is controlled that could wait for it."""
        pending_hybrid = self.state.pending_mode is not None and self.state.pending_mode[0] == HYBRID
        if self.mode != HYBRID and not pending_hybrid:
            return
        self.state.pending_mode = None
        self.mode = SAFETY_STOP
        self.safety_reason = reason
        self.state.rest_q = None
        self.state.next_setpoint = None
        self.controller.reset_integral()

    def set_command(self, command: HybridCommandSet, t: float, next_time: float | None = None) -> None:
        """The setpoint stamped t (s); next_time: when the next one is due (None: none is)."""
        self.state.command, self.state.command_time = command, t
        self.state.next_setpoint = np.inf if next_time is None else next_time
        self.state.feedforward_violation = self.envelope.feedforward_violation(command.twist, command.accel)

    def setpoint_due(self, t: float) -> bool:
        """Whether the tick at t (s) needs a setpoint not yet received: in HYBRID, the
        first tick after the mode was set, then each tick at or after the announced time."""
        if self.state.pending_mode is not None and t >= self.state.pending_mode[1]:
            if self.state.pending_mode[0] != HYBRID:
                return False
            return self.state.command_time < t or t >= self.state.next_setpoint
        return self.mode == HYBRID and (self.state.next_setpoint is None or t >= self.state.next_setpoint)

    def _pose_here(self) -> HybridCommandSet:
        """Hold the current pose (the arm updated at this tick's joints), with the current
        joints as the null-space posture."""
        self.controller.posture = self.state.q.copy()
        return HybridCommandSet(pose=self.arm.tool_pose().copy())

    def tick_sensed(self, t: float, q: np.ndarray, dq: np.ndarray, reading: np.ndarray) -> TickResult:
        """tick for a tared F/T reading (6,) in sensor axes: the arm is updated once, for
        the contact wrench (in the result) and the law alike."""
        self.arm.update(q, dq)
        wrench = self.arm.contact_wrench(reading)
        result = self.tick(t, q, dq, wrench, updated=True)
        result.wrench = wrench
        return result

    def tick(self, t: float, q: np.ndarray, dq: np.ndarray, wrench: np.ndarray, updated: bool = False) -> TickResult:
        """Torques (nq,) for the state at time t (s) with the sensed wrench (6,), base frame.
        updated: the arm has been updated at (q, dq) for this tick already."""
        if not updated:
            self.arm.update(q, dq)
        if self.state.q is not None and _largest_change(q, self.state.q) > JOINT_JUMP:
            # No arm moves this far in one tick: the simulator was reset under us.  Hold
            # where the arm now is, not where it was (that pull flung it across the room).
            self.state.hold = None
            self.state.stale_hold = None
            self.state.rest_q = None
            self.state.last_setpoint = None
            self.state.followed, self.state.since = None, "the joints jumped (a simulator reset?)"
            self.controller.reset_integral()
        self.state.q, self.state.t = q, t
        if self.state.pending_mode is not None and t >= self.state.pending_mode[1]:
            mode, self.state.pending_mode = self.state.pending_mode[0], None
            self._switch(mode, t)
        stale = False
        age = 0.0
        if self.mode == GRAVITY_COMPENSATION:
            return TickResult(self.arm.holding_torque(q), None, None, self.mode, False, "")
        if self.mode == SAFETY_STOP:
            return self._stopping(q, dq)
        if self.mode == HYBRID:
            if self.state.command is None or t - self.state.command_time > self.command_timeout:
                stale = True
                if self.state.stale_hold is None:
                    self.state.stale_hold = self._pose_here()
                    self.controller.reset_integral()
                cmd = self.state.stale_hold
            else:
                self.state.stale_hold = None
                cmd = self.state.command
                if self.evaluation == "extrapolate":
                    # In whole nanoseconds, as stamps hold them: the same at any absolute time.
                    age = round((t - self.state.command_time) * 1e9) * 1e-9
        else:
            if self.state.hold is None:
                self.state.hold = self._pose_here()
            cmd = self.state.hold
        out = self.controller.compute(q, dq, cmd, wrench, update=False, age=age)
        if self.mode == HYBRID:
            reason = ""
            if out.safety_stop:
                gains = self.controller.gains
                reason = (f"contact force {self.controller.mean_contact_force:.1f} N (mean over "
                          f"{gains.force_limit_window * 1e3:.0f} ms) above the limit {gains.force_limit:.1f} N")
            elif not stale:
                reason = self.state.feedforward_violation or self._envelope_violation(out, cmd, t, dq)
            if reason:
                self.mode = SAFETY_STOP
                self.safety_reason = reason
                self.state.rest_q = None
                self.controller.reset_integral()
                return self._stopping(q, dq)
        return TickResult(out.tau, out, cmd, self.mode, stale, self.safety_reason)

    def set_support_surface(self, lower, upper) -> None:
        """The scene's support surface, its lower and upper corners (3,), base (m), about
        which the envelope keeps its workspace box (envelope.MotionEnvelope.workspace_*);
        ValueError unless both are finite and lower <= upper."""
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lower.shape != (3,) or upper.shape != (3,) or not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError(f"a support surface needs two finite corners (3,), got {lower} and {upper}")
        if np.any(lower > upper):
            raise ValueError(f"the support surface's lower corner {lower} is above its upper corner {upper} on some axis")
        self._box = self.envelope.workspace_box((lower, upper))
        self._box_array = np.array(self._box, dtype=float).ravel()

    def _stopping(self, q: np.ndarray, dq: np.ndarray) -> TickResult:
        """SAFETY_STOP's torques: brake the joints until every one is slower than
        stop_rest_speed, then hold them there (module docstring of envelope)."""
        env, arm = self.envelope, self.arm
        if self.state.rest_q is None and np.abs(dq).max() <= env.stop_rest_speed:
            self.state.rest_q = q.copy()
        tau = arm.braking_torque(q, dq, env.stop_damping, self.dt)
        if self.state.rest_q is not None:
            tau += env.stop_stiffness * (self.state.rest_q - q)
        clipped = np.minimum(np.maximum(tau, -arm.effort_limit), arm.effort_limit)
        tool = arm.tool_pose().translation.copy()
        out = ControlOutput(clipped, np.zeros(6), np.zeros(6), bool((clipped != tau).any()), False,
                            arm.tool_twist(), tool, np.zeros(3))
        return TickResult(clipped, out, None, self.mode, False, self.safety_reason)

    def _envelope_violation(self, out: ControlOutput, cmd: HybridCommandSet, t: float, dq: np.ndarray) -> str:
        """The motion envelope's verdict on this tick's setpoint cmd (stamped
        _command_time), the measured tool and joint speeds dq (nq,) rad/s ('' if within).
        After a stale hold the steps are from the setpoint followed before it, so that a
        late stream that resumes on its course is not a jump."""
        position = out.setpoint_position
        starting = self.state.since if self.state.followed is None else ""
        arm = self.arm
        ticks = 1
        if self.state.last_setpoint is None:
            previous = arm.base_p_tool
        else:
            previous = self.state.last_setpoint
            # A host that skipped states (realtime under load) checks the mean step a tick.
            ticks = max(1, round((self.state.t - self.state.last_setpoint_t) / self.dt))
        self.state.last_setpoint, self.state.last_setpoint_t = position, self.state.t
        turn = 0.0
        if cmd is not self.state.followed:
            # Both orientations as they stand at this tick (control.command_at).
            extrapolate = self.evaluation == "extrapolate"
            before = self.state.followed
            if starting:
                turn = _turn(cmd.pose.rotation, cmd.twist, cmd.accel, (t - self.state.command_time) * extrapolate,
                             arm.base_R_tool, _ZERO6, _ZERO6, 0.0)
            else:
                turn = _turn(cmd.pose.rotation, cmd.twist, cmd.accel, (t - self.state.command_time) * extrapolate,
                             before.pose.rotation, before.twist, before.accel, (t - self.state.followed_t) * extrapolate)
            self.state.followed, self.state.followed_t = cmd, self.state.command_time
        if cmd is not self._measured:
            self._measured = cmd
            self._arrays = tuple(np.asarray(a, dtype=float) for a in (cmd.frame, cmd.selection, cmd.wrench))
        m, env = self._measures, self.envelope
        _tick_measures(position, previous, out.controlled_error, out.tool_twist, out.error, *self._arrays, dq,
                       arm.velocity_limit, arm.base_p_tool, self._box_array, m)
        reason = env.violation(m[M_POSITION_ERROR], m[M_STEP], m[M_TOOL_SPEED], ticks, turn, starting,
                               m[M_OVERTRAVEL], m[M_TOOL_ANGULAR_SPEED])
        # The joint speeds and the box are gated here; their checks say which joint, which axis.
        if not reason and not m[M_JOINT_SPEED_RATIO] <= env.max_joint_speed_ratio:
            reason = env.joint_speed_violation(dq, arm.velocity_limit, arm.robot.joints)
        if not reason and m[M_OUTSIDE]:
            reason = env.workspace_violation(arm.base_p_tool, self._box)
        return reason
