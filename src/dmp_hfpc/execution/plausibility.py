"""Whether a task's rollout is one the arm may be asked to follow: checked when a task
is learned and before it runs, so that a task file that would throw the arm (weights
of 1e9, a goal 2 m up) is refused with the phase, the time and the value named,
instead of meeting the controller's envelope mid-run.

Each phase's primitives are integrated open loop (as TaskExecutor steps them in free
space, at the run's tau, from the run's start position for the first phase, with the
run's goal offset added to every start and goal that the executor moves by it) and
every sample must keep:
- the tool centre within the arm's reach: |p - p_shoulder| <= arm_reach() (base frame);
- the tool centre within the controller's workspace box about the support surface
  (MotionEnvelope.workspace_box), when the host knows the surface;
- the setpoint's feedforward within the controller's envelope
  (MotionEnvelope.feedforward_violation, the check the controller makes of every
  setpoint: linear and angular speed and acceleration);
- the desired force magnitude finite and within [0, HybridGains.force_limit] N.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dmp_hfpc.control.law import HybridGains
from dmp_hfpc.control.envelope import MotionEnvelope
from dmp_hfpc.robot.description import RobotDescription
from dmp_hfpc.learning.task import Phase, Task

# s: five of the executor's steps.  The DMPs' slowest time constant (tau / 12.5 for
# alpha_z 25) is over 40 of these at the shortest tau allowed, and the check must fit
# between an execute's request and its start_time.
DT = 5e-3


class ImplausibleTask(ValueError):
    """A task whose rollout leaves what the arm may do; the message names the phase,
    the time into it and the value."""


@dataclass(frozen=True)
class Reach:
    """A ball the tool centre cannot leave: centre (3,) base frame, radius (m)."""
    centre: np.ndarray
    radius: float


@lru_cache(maxsize=None)
def arm_reach(robot: RobotDescription | None = None) -> Reach:
    """The described arm's reach (the default robot's if None), from its model: a ball
    about the first joint (Baxter's right_s0) whose radius is the sum of the
    joint-to-joint offsets down to the tool centre, a bound no configuration can pass."""
    import pinocchio as pin
    from dmp_hfpc.robot.arm import Arm
    arm = Arm(robot)
    model = arm.model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    radius = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in range(2, model.njoints))
    radius += np.linalg.norm(model.frames[arm.tool_frame].placement.translation)
    return Reach(data.oMi[1].translation.copy(), float(radius))


def _first(bad: np.ndarray) -> int | None:
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


def phase_violation(phase: Phase, tau_scale: float = 1.0, reach: Reach | None = None,
                    envelope: MotionEnvelope = MotionEnvelope(),
                    force_limit: float = HybridGains().force_limit, start: np.ndarray | None = None,
                    goal_offset: np.ndarray | None = None, support=None) -> str:
    """'' if the phase's rollout at tau = phase.tau * tau_scale keeps every limit, else
    what it passes first: 't = 1.23 s: <what>'.  start (3,) m, base: where the rollout
    begins (None: the phase's y0 plus goal_offset); goal_offset (3,) m, base: added to
    the goal; support: the support surface's corners for envelope.workspace_box (None:
    no box)."""
    reach = arm_reach() if reach is None else reach
    tau = phase.tau * tau_scale
    offset = np.zeros(3) if goal_offset is None else np.asarray(goal_offset, float)
    y0 = phase.position.y0 + offset if start is None else np.asarray(start, float)
    times, p, v, a = phase.position.rollout(DT, tau=tau, y0=y0, goal=phase.position.goal + offset)
    _, _, w = phase.orientation.rollout(DT, tau=tau)
    _, f, _, _ = phase.force.rollout(DT, tau=tau)
    w_dot = np.gradient(w, DT, axis=0) if len(w) > 1 else np.zeros_like(w)
    distance = np.linalg.norm(p - reach.centre, axis=1)
    if (k := _first(~(distance <= reach.radius))) is not None:                 # NaN fails too
        return (f"t = {times[k]:.2f} s: tool centre {distance[k]:.3g} m from the shoulder, beyond the arm's "
                f"reach of {reach.radius:.2f} m")
    box = envelope.workspace_box(support)
    if box is not None:
        inside = np.all((p >= np.array(box[0])) & (p <= np.array(box[1])), axis=1)
        if (k := _first(~inside)) is not None:
            return f"t = {times[k]:.2f} s: {envelope.workspace_violation(p[k], box).removeprefix('motion envelope: ')}"
    magnitude = f[:, 0]
    if (k := _first(~((magnitude >= 0.0) & (magnitude <= force_limit)))) is not None:
        return (f"t = {times[k]:.2f} s: desired force {magnitude[k]:.3g} N outside [0, {force_limit:g}] N "
                "(the controller's force limit)")
    twist, accel = np.hstack([v, w]), np.hstack([a, w_dot])
    for k in range(len(times)):
        if reason := envelope.feedforward_violation(twist[k], accel[k]):
            return f"t = {times[k]:.2f} s: {reason}"
    return ""


def check_plausible(task: Task, tau_scale: float = 1.0, name: str | None = None,
                    start: np.ndarray | None = None, goal_offset: np.ndarray | None = None, **limits) -> None:
    """ImplausibleTask naming the task (name, else task.name: a library's file may hold
    another) and the first phase whose rollout (phase_violation) passes a limit, for a
    run that starts at `start` (3,) m, base (None: as demonstrated) with goal_offset
    (3,) m, base; limits: phase_violation's reach, envelope, force_limit, support."""
    offset = np.zeros(3) if goal_offset is None else np.asarray(goal_offset, float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ImplausibleTask(f"goal_offset must be 3 finite numbers (m, base), got {goal_offset}")
    said = "".join([f" (tau x {tau_scale:g})" if tau_scale != 1.0 else "",
                    f" (goal offset {np.round(offset, 4).tolist()} m)" if np.any(offset) else "",
                    f" (from the tool at {np.round(start, 3).tolist()} m)" if start is not None else ""])
    for k, phase in enumerate(task.phases):
        if reason := phase_violation(phase, tau_scale, start=start if k == 0 else None, goal_offset=offset,
                                     **limits):
            raise ImplausibleTask(f"task {name or task.name!r} is not plausible: phase {phase.name!r} ({phase.type}) at "
                                  f"{reason}{said}")
