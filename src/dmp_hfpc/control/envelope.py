"""The controller's motion envelope: what a hybrid setpoint and the measured tool must
keep, checked at every tick in hybrid mode.  It is the last line of defence after the
command's own checks (finite values, unit quaternions, S in [0, 1]), in the manner of
libfranka's limit and discontinuity checks.

- max_position_error (m): the position-controlled part of the setpoint's distance
  from the measured tool, |Omega_lin (p_d - p)| (eq. 3's Omega(S), linear block).  The
  force-controlled direction is left out, because there the setpoint may lead the tool
  into the surface (the epsilon push) by design.
- max_setpoint_step (m): how far the setpoint's position may move from one tick to the
  next (over n ticks when the host skipped states: n times that).  The first tick of
  hybrid mode (and the first after a joint jump) steps from the measured tool: a
  session starts where the arm is, as libfranka's motion generators must.
- max_setpoint_angular_step (rad): how far a new setpoint's orientation may jump from
  the one it replaces, both evaluated at the tick it takes over (or, as it starts, from
  the measured tool's).  Rotation is the stiff axis (kp 2500 against 400): here a
  setpoint 0.1 rad off at the tool's position saturated the torques and threw the tool
  at 0.5-0.6 m/s, 13 mm in 5 ms; 0.01 rad moves it 2 mm at 0.04 m/s, about what a
  5 mm position step does.
- max_tool_speed (m/s), max_tool_angular_speed (rad/s): the tool's measured linear
  and angular speed.  Nothing else bounds a rotation under force control: a
  selection with rotational force axes leaves the orientation to eq. 4.
- max_joint_speed_ratio: each joint's measured speed as a fraction of its velocity
  limit in the robot description.  The tool's speed does not see the null space: a
  free-space torque axis swung Baxter's elbow to 7.5 rad/s (its limit: 1.5) while the
  tool moved at 0.6 m/s, and from there the saturated hold of the stop did not hold.
- max_force_overtravel (m): how far the tool may pass the setpoint along the desired
  force on a force-controlled axis, (1 - S_i) max(0, sign(F_d,i) (p - p_d)_i) in C's
  axes.  Pressing on a surface the tool stays short of the setpoint (the epsilon push
  leads it in); past it, nothing is pushing back: in free space eq. 4's integral winds
  up and the tool accelerates until a limit stops it.  The speed limit alone let a
  graph run with random selections carry the tool 58-75 mm.
- max_setpoint_speed (m/s), max_setpoint_acceleration (m/s^2),
  max_setpoint_angular_speed (rad/s), max_setpoint_angular_acceleration (rad/s^2): the
  setpoint's feedforward twist and acceleration, checked once per setpoint.  Eq. 2
  passes the acceleration straight to the torques: a setpoint at the tool with a huge
  acceleration is within every other limit, and its one tick of saturated torques threw
  the tool past 0.6 m/s before the speed limit could see it.

- workspace_margin, workspace_depth, workspace_height (m): a box about the scene's
  support surface (world.SceneConfig.support_surface: the table top, which the bowl
  stands on), from workspace_margin beyond its edges and workspace_depth below it to
  workspace_height above it, that the tool must stay in.  The host gives the surface
  (the simulator's /sim/workspace, or a robot's parameter); without one there is no box.
  The other limits bound steps and rates: a setpoint that walks slowly off the table's
  edge passes all of them.

What a stop does (the supervisor's SAFETY_STOP, for a violation and for the force limit
alike): it brakes the joints, with gravity compensated and `stop_damping` (N m s/rad)
taken implicitly (robot.Arm.braking_torque), until every joint is slower than
`stop_rest_speed` (rad/s), then holds the joints where they came to rest with
`stop_stiffness` (N m/rad) on top.  The damping saturates the torques at speed: the
stop brakes at the effort limits.  A joint-space stop is passive anywhere; the
Cartesian hold it replaces, stiff in rotation and saturated, threw the arm across its
workspace (1.3-1.7 m) after stops at 1.5 rad/s of one joint near a joint limit, and
stopped the tool 2-9 mm later than this one from free-space force pushes.

The defaults are a margin over what the paper's experiments reach here (every
condition of dmp_hfpc.experiments, seed 0): a position-controlled error of at most
15.5 mm (the slide, the high table), setpoint steps of at most 0.3 mm per tick, the tool
at most 0.29 m/s (the high table's PI baseline, bouncing) and turning at most 0.66 rad/s, the
joints at most 0.49 of their velocity limits (the bowl; seeds 0-2), orientation jumps between
setpoints of at most 0.05 mrad (1.6 mrad were the setpoints held, not extrapolated: 0.39
rad/s at 250 Hz), first setpoints exactly at the tool, the tool at most 7.5 mm past the setpoint along
the desired force (the bowl in the world frame; seeds 0-2), setpoints at most 0.26 m/s,
2.4 m/s^2, 0.39 rad/s and 6.3 rad/s^2 (the bowl), which the fastest tau allowed
(execution.executor.TAU_SCALE_RANGE, half the demonstrated time) doubles and quadruples.  A violation is a reason string; the supervisor then stops as for the force
limit (SAFETY_STOP: the stop above), and the DMP server ends the run with it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dmp_hfpc.parameters import check_fields, parameter, schema


@dataclass(frozen=True)
class MotionEnvelope:
    max_position_error: float = parameter(0.05,
                                          "m: the position-controlled setpoint's largest distance from the tool", 0.0, open_low=True)
    max_setpoint_step: float = parameter(0.005, "m: the setpoint's largest move per tick (5 m/s at 1 kHz)", 0.0, open_low=True)
    max_tool_speed: float = parameter(0.5, "m/s: the tool's largest linear speed", 0.0, open_low=True)
    max_tool_angular_speed: float = parameter(2.0, "rad/s: the tool's largest angular speed", 0.0, open_low=True)
    max_joint_speed_ratio: float = parameter(1.0,
                                             "each joint's largest speed, as a fraction of its velocity limit", 0.0, open_low=True)
    stop_damping: float = parameter(400.0, "N m s/rad: the safety stop's joint damping", 0.0, open_low=True)
    stop_stiffness: float = parameter(100.0, "N m/rad: the safety stop's joint stiffness, once at rest", 0.0, open_low=True)
    stop_rest_speed: float = parameter(0.01, "rad/s: below it the stopped arm counts as at rest", 0.0, open_low=True)
    max_force_overtravel: float = parameter(0.02,
                                            "m: how far the tool may pass the setpoint along the desired force", 0.0, open_low=True)
    workspace_margin: float = parameter(0.05, "m: the workspace box beyond the support surface's edges (x, y)", 0.0, open_low=True)
    workspace_depth: float = parameter(0.02, "m: the workspace box below the support surface", 0.0, open_low=True)
    workspace_height: float = parameter(0.6, "m: the workspace box above the support surface", 0.0, open_low=True)
    max_setpoint_angular_step: float = parameter(0.01, "rad: a new setpoint's largest orientation jump", 0.0, open_low=True)
    max_setpoint_speed: float = parameter(0.6, "m/s: the setpoint's largest feedforward speed", 0.0, open_low=True)
    max_setpoint_acceleration: float = parameter(20.0, "m/s^2: the setpoint's largest feedforward acceleration", 0.0, open_low=True)
    max_setpoint_angular_speed: float = parameter(2.0, "rad/s: the setpoint's largest feedforward angular speed", 0.0, open_low=True)
    max_setpoint_angular_acceleration: float = parameter(50.0,
                                                         "rad/s^2: the setpoint's largest feedforward angular acceleration", 0.0, open_low=True)

    def __post_init__(self) -> None:
        check_fields(self)           # every limit a finite positive number

    @classmethod
    def from_parameters(cls, params: dict) -> "MotionEnvelope":
        """The envelope from parameter names (config/controller.yaml) to values; missing
        names keep their defaults, unknown ones and bad values are a ValueError."""
        unknown = set(params) - set(ENVELOPE_NAMES)
        if unknown:
            raise ValueError(f"unknown envelope limit(s) {sorted(unknown)}; known: {list(ENVELOPE_NAMES)}")
        return cls(**{k: float(v) for k, v in params.items()})

    def violation(self, position_error: float, setpoint_step: float, tool_speed: float, ticks: int = 1,
                  angular_step: float = 0.0, starting: str = "", force_overtravel: float = 0.0,
                  tool_angular_speed: float = 0.0) -> str:
        """'' when within the envelope, else which limit was passed, with the value: the
        position-controlled error (m), the setpoint's step since the last tick checked (m),
        `ticks` of the control period ago, the tool's linear speed (m/s), the setpoint's
        orientation jump (rad); starting: if not '', the steps are from the measured
        tool, and this says since when ("hybrid mode started"); how far the tool is
        past the setpoint along the desired force (m); the tool's angular speed (rad/s)."""
        if not position_error <= self.max_position_error:       # NaN fails too
            return (f"motion envelope: setpoint {position_error * 1e3:.1f} mm from the tool along the "
                    f"position-controlled axes (limit {self.max_position_error * 1e3:.1f} mm)")
        if not setpoint_step <= self.max_setpoint_step * ticks:
            if starting:
                return (f"motion envelope: the first setpoint since {starting} is {setpoint_step * 1e3:.1f} mm "
                        f"from the tool (limit {self.max_setpoint_step * 1e3:.1f} mm: start where the arm is)")
            over = "in one tick" if ticks == 1 else f"in {ticks} ticks"
            return (f"motion envelope: setpoint moved {setpoint_step * 1e3:.1f} mm {over} "
                    f"(limit {self.max_setpoint_step * 1e3:.1f} mm a tick)")
        if not angular_step <= self.max_setpoint_angular_step:
            if starting:
                return (f"motion envelope: the first setpoint since {starting} is turned {angular_step * 1e3:.1f} "
                        f"mrad from the tool (limit {self.max_setpoint_angular_step * 1e3:.1f} mrad: start where "
                        f"the arm is)")
            return (f"motion envelope: setpoint orientation jumped {angular_step * 1e3:.1f} mrad "
                    f"(limit {self.max_setpoint_angular_step * 1e3:.1f} mrad)")
        if not tool_speed <= self.max_tool_speed:
            return f"motion envelope: tool at {tool_speed:.2f} m/s (limit {self.max_tool_speed:.2f} m/s)"
        if not tool_angular_speed <= self.max_tool_angular_speed:
            return (f"motion envelope: tool turning at {tool_angular_speed:.2f} rad/s "
                    f"(limit {self.max_tool_angular_speed:.2f} rad/s)")
        if not force_overtravel <= self.max_force_overtravel:
            return (f"motion envelope: tool {force_overtravel * 1e3:.1f} mm past the setpoint along the desired "
                    f"force, nothing pushing back (limit {self.max_force_overtravel * 1e3:.1f} mm)")
        return ""

    def workspace_box(self, support) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
        """The box's lower and upper corners (3 floats each, base, m) about the support
        surface `support` (its lower and upper corners (3,), base, m); None: no box."""
        if support is None:
            return None
        lower, upper = support
        return ((float(lower[0]) - self.workspace_margin, float(lower[1]) - self.workspace_margin,
                 float(lower[2]) - self.workspace_depth),
                (float(upper[0]) + self.workspace_margin, float(upper[1]) + self.workspace_margin,
                 float(upper[2]) + self.workspace_height))

    def workspace_violation(self, tool_position, box) -> str:
        """'' when the tool's position (3,), base (m), is inside the workspace box (from
        workspace_box; None: no box), else the axis and the value that left it."""
        if box is None:
            return ""
        low, high = box
        for axis, p, a, b in zip("xyz", tool_position, low, high):
            if not a <= p <= b:                                  # NaN fails too
                return (f"motion envelope: tool at {axis} = {p:.3f} m, outside the workspace "
                        f"[{a:.3f}, {b:.3f}] m about the support surface")
        return ""

    def joint_speed_violation(self, dq, velocity_limit, names) -> str:
        """'' when every joint's speed |dq| (rad/s) is within max_joint_speed_ratio of its
        velocity_limit (rad/s), else the fastest joint relative to its limit, by name."""
        ratios = np.abs(dq) / velocity_limit
        k = int(ratios.argmax())                   # NaN is the maximum, and fails too
        if not ratios[k] <= self.max_joint_speed_ratio:
            return (f"motion envelope: joint {names[k]} at {abs(dq[k]):.2f} rad/s (limit "
                    f"{self.max_joint_speed_ratio * velocity_limit[k]:.2f} rad/s: {self.max_joint_speed_ratio:g} "
                    f"of the robot description's {velocity_limit[k]:g})")
        return ""

    def feedforward_violation(self, twist, accel) -> str:
        """'' when a setpoint's twist and acceleration (6,), base (m/s, rad/s; m/s^2,
        rad/s^2), are within the envelope, else which limit was passed, with the value."""
        v, a = np.asarray(twist, dtype=float).tolist(), np.asarray(accel, dtype=float).tolist()
        for name, value, unit in (("speed", math.hypot(*v[:3]), "m/s"),
                                  ("acceleration", math.hypot(*a[:3]), "m/s^2"),
                                  ("angular_speed", math.hypot(*v[3:]), "rad/s"),
                                  ("angular_acceleration", math.hypot(*a[3:]), "rad/s^2")):
            limit = getattr(self, f"max_setpoint_{name}")
            if not value <= limit:
                return (f"motion envelope: setpoint {name.replace('_', ' ')} {value:.3g} {unit} "
                        f"(limit {limit:g} {unit})")
        return ""


# The parameter names of the limits (config/controller.yaml), in field order.
ENVELOPE_PARAMETERS = schema(MotionEnvelope)
ENVELOPE_NAMES = tuple(p.name for p in ENVELOPE_PARAMETERS)
