"""A task's rollout checked against the arm's reach, the controller's envelope and its
force limit before it is learned or run (weights of 1e9, a goal 2 m up, goal offsets
that fling the arm)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from dmp_hfpc.control.envelope import MotionEnvelope
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.execution.executor import TAU_SCALE_RANGE
from dmp_hfpc.execution.plausibility import ImplausibleTask, arm_reach, check_plausible, phase_violation

from tests.support.demos import contact_demo


@pytest.fixture(scope="module")
def task():
    return learn_task("slide", contact_demo())


def test_the_reach_bounds_every_configuration():
    """No joint configuration puts the tool centre outside the ball (random q within
    the joint limits), and the bound is not loose by more than the straight arm."""
    reach = arm_reach()
    arm = Arm()
    rng = np.random.default_rng(0)
    distances = []
    for _ in range(500):
        arm.place(rng.uniform(arm.lower, arm.upper))
        distances.append(np.linalg.norm(arm.tool_pose().translation - reach.centre))
    assert max(distances) <= reach.radius
    assert max(distances) > 0.75 * reach.radius


def test_the_learned_task_is_plausible_at_every_tau_allowed(task):
    for scale in TAU_SCALE_RANGE + (1.0,):
        check_plausible(task, scale)


def _with(task, phase: int, **changes):
    bad = copy.deepcopy(task)
    for name, value in changes.items():
        primitive, field = name.split("__")
        setattr(getattr(bad.phases[phase], primitive), field, value)
    return bad


def test_huge_weights_are_refused_naming_the_phase_and_time(task):
    bad = _with(task, 1, position__weights=task.phases[1].position.weights * 1e9)
    with pytest.raises(ImplausibleTask, match=r"phase 'in_contact' \(in_contact\) at t = \d+\.\d\d s: tool centre "
                                              r".* beyond the arm's reach of 1\.\d\d m"):
        check_plausible(bad)


def test_a_goal_2_m_up_is_refused(task):
    goal = task.phases[2].position.goal + np.array([0.0, 0.0, 2.0])
    with pytest.raises(ImplausibleTask, match=r"phase 'breaking_contact'.*beyond the arm's reach"):
        check_plausible(_with(task, 2, position__goal=goal))


def test_a_nan_weight_is_refused(task):
    w = task.phases[0].position.weights.copy()
    w[3, 1] = np.nan
    with pytest.raises(ImplausibleTask, match="phase 'making_contact'.*nan m from the shoulder"):
        check_plausible(_with(task, 0, position__weights=w))


def test_a_force_above_the_controllers_limit_is_refused(task):
    with pytest.raises(ImplausibleTask, match=r"desired force .* N outside \[0, 40\] N"):
        check_plausible(_with(task, 1, force__goal=np.array([100.0])))


def test_a_fast_orientation_is_refused_by_the_envelopes_own_check(task):
    """Weights that spin the tool: the reason is MotionEnvelope.feedforward_violation's."""
    spin = _with(task, 1, orientation__weights=np.full_like(task.phases[1].orientation.weights, 5.0))
    reason = phase_violation(spin.phases[1])
    assert "motion envelope: setpoint angular" in reason
    # A limit raised above what the rollout reaches lets it pass.
    assert phase_violation(spin.phases[1], envelope=MotionEnvelope(max_setpoint_angular_speed=1e6,
                                                                   max_setpoint_angular_acceleration=1e9)) == ""


def test_half_the_duration_is_checked_at_twice_the_speed(task):
    """A phase within the speed limit as demonstrated, but not at tau x 0.5: the rollout
    is checked at the run's tau."""
    _, _, v, _ = task.phases[0].position.rollout(1e-3)
    peak = np.linalg.norm(v, axis=1).max()
    envelope = MotionEnvelope(max_setpoint_speed=1.5 * peak, max_setpoint_acceleration=1e6)
    assert phase_violation(task.phases[0], 1.0, envelope=envelope) == ""
    assert "setpoint speed" in phase_violation(task.phases[0], 0.5, envelope=envelope)


# The demo's table for the workspace box: its top 14 mm (the sphere's radius) below the
# pressing tool centre, z = 0.8 m (tests/support/demos.contact_demo).
SUPPORT = (np.array([0.3, -0.6, 0.786]), np.array([1.0, 0.0, 0.786]))


@pytest.mark.parametrize("offset, reason", [((5.0, 0.0, 0.0), "beyond the arm's reach"),
                                            ((0.0, 0.0, -5.0), "beyond the arm's reach")])
def test_a_goal_offset_that_flings_the_arm_is_refused(task, offset, reason):
    """The probe's offsets (5 m along x, 5 m down): the run's rollout, with the offset on
    every goal, is checked, not the demonstrated one."""
    with pytest.raises(ImplausibleTask, match=rf"phase 'making_contact' \(making_contact\) at t = \d+\.\d\d s: "
                                              rf".*{reason}.*goal offset \[{offset[0]}, 0\.0, {offset[2]}\] m"):
        check_plausible(task, goal_offset=np.array(offset), support=SUPPORT)


def test_a_goal_offset_is_refused_just_past_the_workspace_box_and_allowed_just_inside(task):
    """The box's floor is workspace_depth below the support surface: an offset down to
    1 mm above it passes, 1 mm below it is refused, naming the axis and the value."""
    lowest = min(ph.position.rollout(5e-3, tau=ph.tau)[1][:, 2].min() for ph in task.phases)
    floor = SUPPORT[0][2] - MotionEnvelope().workspace_depth
    check_plausible(task, goal_offset=np.array([0.0, 0.0, floor - lowest + 1e-3]), support=SUPPORT)
    with pytest.raises(ImplausibleTask, match=r"tool at z = 0\.76\d m, outside the workspace \[0\.766, 1\.386\] m"):
        check_plausible(task, goal_offset=np.array([0.0, 0.0, floor - lowest - 1e-3]), support=SUPPORT)
    # Without a known surface there is no box, as in the controller.
    check_plausible(task, goal_offset=np.array([0.0, 0.0, floor - lowest - 1e-3]))


def test_the_run_starts_from_the_arm_not_the_demonstration(task):
    """A start pose far from the demonstrated one: the first phase is rolled out from it
    (and refused when it is outside the arm's reach); the later phases from their own."""
    far = task.phases[0].position.y0 + np.array([0.0, 0.0, 2.0])
    with pytest.raises(ImplausibleTask, match=r"phase 'making_contact' \(making_contact\) at t = 0\.00 s: .*beyond the arm's reach"
                                              r".*from the tool at"):
        check_plausible(task, start=far)
    check_plausible(task, start=task.phases[0].position.y0 + np.array([0.0, 0.0, 0.05]), support=SUPPORT)


def test_a_goal_offset_that_is_not_3_finite_numbers_is_refused(task):
    with pytest.raises(ImplausibleTask, match="goal_offset must be 3 finite numbers"):
        check_plausible(task, goal_offset=np.array([0.0, np.nan, 0.0]))
