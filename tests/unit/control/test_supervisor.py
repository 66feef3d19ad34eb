"""The controller's modes and watchdogs (supervisor.py) on the Pinocchio arm alone."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.control.law import HybridCommandSet
from dmp_hfpc.control.envelope import MotionEnvelope
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.control.supervisor import (GRAVITY_COMPENSATION, HOLD, HYBRID, JOINT_JUMP, SAFETY_STOP,
                                 ControlSupervisor)

Q = np.array([0.5, -0.2, 0.0, 1.9, 0.0, 0.9, 0.0])
ZERO = np.zeros(7)


@pytest.fixture()
def sup():
    # Posture = Q: at Q the null-space PD adds nothing, so a hold torque is the holding torque.
    return ControlSupervisor(Arm(), posture=Q)


def _pose(arm, q):
    arm.update(q, ZERO)
    return arm.tool_pose().copy()


def test_gravity_compensation_sends_the_holding_torque(sup):
    r = sup.tick(0.0, Q, ZERO, np.zeros(6))
    np.testing.assert_allclose(r.tau, sup.arm.holding_torque(Q))
    assert r.output is None and r.command is None and r.mode == GRAVITY_COMPENSATION
    assert r.command_stale is False and r.safety_reason == ""


def test_hold_latches_the_next_state_and_refuses_before_any(sup):
    with pytest.raises(ValueError, match="no joint state"):
        sup.set_mode(HOLD)
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    q1 = Q + 0.01
    r = sup.tick(0.001, q1, ZERO, np.zeros(6))
    assert np.allclose(r.command.pose.translation, _pose(sup.arm, q1).translation)
    assert np.abs(r.output.error).max() < 1e-9


def test_a_joint_jump_relatches_the_hold_where_the_arm_now_is(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    sup.tick(0.001, Q, ZERO, np.zeros(6))
    teleported = Q + np.array([0.3, -0.2, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert np.abs(teleported - Q).max() > JOINT_JUMP
    r = sup.tick(0.002, teleported, ZERO, np.zeros(6))
    # Held here, not dragged back 0.3 rad to the old pose.
    assert np.abs(r.output.error).max() < 1e-9
    small = teleported + 0.5 * JOINT_JUMP
    r = sup.tick(0.003, small, ZERO, np.zeros(6))
    assert np.abs(r.output.error).max() > 1e-4          # ordinary motion is corrected


@pytest.fixture()
def wide(sup):
    """sup with setpoint steps up to 10 cm: these tests set setpoints centimetres from an
    arm that stands still (the envelope's own steps: test_envelope.py)."""
    sup.envelope = MotionEnvelope(max_setpoint_step=0.1)
    return sup


def test_stale_setpoint_holds_and_a_fresh_one_resumes(wide):
    sup = wide
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    target = _pose(sup.arm, Q)
    target.translation += np.array([0.0, 0.0, 0.01])
    sup.set_command(HybridCommandSet(pose=target), 0.0)
    r = sup.tick(0.01, Q, ZERO, np.zeros(6))
    assert r.command_stale is False and r.safety_reason == ""
    np.testing.assert_allclose(r.output.error[:3], [0.0, 0.0, 0.01], atol=1e-12)
    r = sup.tick(0.01 + 2 * sup.command_timeout, Q, ZERO, np.zeros(6))
    assert r.command_stale and np.abs(r.output.error).max() < 1e-9
    # The stale hold is position control of the pose here: no push towards the old target.
    np.testing.assert_allclose(r.tau, sup.arm.holding_torque(Q), atol=1e-9)
    farther = _pose(sup.arm, Q)
    farther.translation += np.array([0.02, 0.0, 0.0])
    sup.set_command(HybridCommandSet(pose=farther), 0.2)
    r = sup.tick(0.2, Q, ZERO, np.zeros(6))
    assert not r.command_stale and r.command.pose == farther
    np.testing.assert_allclose(r.output.error[:3], [0.02, 0.0, 0.0], atol=1e-12)
    # The watchdog fires at command_timeout of the state's clock, not before.
    assert not sup.tick(0.2 + 0.99 * sup.command_timeout, Q, ZERO, np.zeros(6)).command_stale
    assert sup.tick(0.2 + 1.01 * sup.command_timeout, Q, ZERO, np.zeros(6)).command_stale


def _stop(sup, push):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    target = _pose(sup.arm, Q)
    target.translation += np.array([0.0, 0.0, -0.004])      # pressing down into the surface
    sup.set_command(HybridCommandSet(pose=target), 0.0)
    return [sup.tick(k * 1e-3, Q, ZERO, push) for k in range(15)]


def test_force_limit_stops_and_holds_the_joints_of_the_stop(sup):
    push = np.array([0.0, 0.0, -60.0, 0.0, 0.0, 0.0])
    results = _stop(sup, push)
    window = round(sup.controller.gains.force_limit_window / 1e-3)
    modes = [r.mode for r in results]
    # 60 N averaged over a 10 ms window passes the 40 N limit on the 7th tick (7 x 60 / 10 = 42).
    assert modes.index(SAFETY_STOP) + 1 == int(np.ceil(40.0 / 60.0 * window))
    assert results[modes.index(SAFETY_STOP)].safety_reason == \
        "contact force 42.0 N (mean over 10 ms) above the limit 40.0 N"
    stopped = results[-1]
    # At rest, the stop holds the joints where they were: no setpoint, no force command,
    # the torque that only holds the arm up, and a joint pushed off pulled back with
    # stop_stiffness.
    assert stopped.command is None
    np.testing.assert_allclose(stopped.tau, sup.arm.holding_torque(Q), atol=1e-9)
    off = Q + np.array([0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    pushed = sup.tick(0.018, off, ZERO, push)
    np.testing.assert_allclose(pushed.tau, sup.arm.holding_torque(off) + sup.envelope.stop_stiffness * (Q - off),
                               atol=1e-9)
    assert sup.tick(0.02, Q, ZERO, push).mode == SAFETY_STOP
    # A new setpoint does not leave the stop: only setting a mode does.
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q + 0.01)), 0.02)
    assert sup.tick(0.021, Q, ZERO, np.zeros(6)).mode == SAFETY_STOP
    sup.set_mode(HOLD)
    assert sup.tick(0.03, Q, ZERO, np.zeros(6)).mode == HOLD
    with pytest.raises(ValueError, match="mode must be"):
        sup.set_mode(SAFETY_STOP)


def test_rearming_after_a_safety_stop_starts_from_zero_force(sup):
    results = _stop(sup, np.array([0.0, 0.0, -60.0, 0.0, 0.0, 0.0]))
    assert results[-1].mode == SAFETY_STOP
    sup.set_mode(HYBRID)
    target = _pose(sup.arm, Q)
    sup.set_command(HybridCommandSet(pose=target), 0.1)
    # The 60 N of before the stop are forgotten: 0 N keeps it in hybrid mode...
    rearmed = [sup.tick(0.1 + k * 1e-3, Q, ZERO, np.zeros(6)) for k in range(20)]
    assert all(r.mode == HYBRID for r in rearmed), rearmed[0].safety_reason
    # ...and a fresh sustained 60 N stops it again after the same 7 ticks.
    again = [sup.tick(0.2 + k * 1e-3, Q, ZERO, np.array([0.0, 0.0, -60.0, 0, 0, 0])) for k in range(10)]
    assert [r.mode for r in again].index(SAFETY_STOP) == 6


def test_a_setpoint_is_extrapolated_along_its_twist_and_acceleration_or_held():
    import pinocchio as pin
    from dmp_hfpc.control.law import command_at
    arm = Arm()
    pose = _pose(arm, Q)
    cmd = HybridCommandSet(pose=pose, twist=np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1]),
                           accel=np.array([1.0, 0.5, -2.0, 0.0, 2.0, 0.0]), selection=np.array([1, 1, 0, 1, 1, 1.0]))
    dt = 0.004
    at = command_at(cmd, dt)
    np.testing.assert_allclose(at.pose.translation, pose.translation + cmd.twist[:3] * dt + 0.5 * cmd.accel[:3] * dt ** 2,
                               atol=1e-15)
    np.testing.assert_allclose(at.pose.rotation, pin.exp3(cmd.twist[3:] * dt + 0.5 * cmd.accel[3:] * dt ** 2)
                               @ pose.rotation, atol=1e-15)
    np.testing.assert_allclose(at.twist, cmd.twist + cmd.accel * dt, atol=1e-15)
    assert at.selection is cmd.selection and at.frame is cmd.frame and at.wrench is cmd.wrench
    assert at.accel is cmd.accel and at.ies_beta == cmd.ies_beta
    assert command_at(cmd, dt, "hold") is cmd and command_at(cmd, 0.0) is cmd
    beta = HybridCommandSet(pose=pose, twist=cmd.twist, ies_beta=0.3)
    assert command_at(beta, dt).ies_beta == 0.3
    # The orientation alone, as the envelope's turn and the replay evaluate it.
    from dmp_hfpc.control.law import rotation_at
    np.testing.assert_array_equal(rotation_at(cmd, dt), at.pose.rotation)
    np.testing.assert_array_equal(rotation_at(cmd, dt, "hold"), pose.rotation)
    np.testing.assert_array_equal(rotation_at(cmd, 0.0), pose.rotation)
    np.testing.assert_allclose(rotation_at(cmd, 1.0), pin.exp3(cmd.twist[3:] + 0.5 * cmd.accel[3:]) @ pose.rotation,
                               atol=1e-14)


def test_poses_at_is_command_at_for_many_setpoints():
    """The replay's batch evaluation against command_at, setpoint by setpoint, turning
    fast (up to 3 rad/s) and at ages up to a setpoint period and beyond."""
    from scipy.spatial.transform import Rotation
    from dmp_hfpc.control.law import command_at, poses_at
    import pinocchio as pin
    rng = np.random.default_rng(11)
    n = 40
    rotation = Rotation.random(n, random_state=11).as_matrix()
    translation, twist, accel = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 1.0, (n, 6)), rng.normal(0, 3.0, (n, 6))
    twist[:, 3:] *= 3.0
    dt = np.concatenate([[0.0], rng.uniform(0, 0.05, n - 1)])
    for evaluation in ("extrapolate", "hold"):
        position, turned = poses_at(translation, rotation, twist, accel, dt, evaluation)
        for k in range(n):
            at = command_at(HybridCommandSet(pose=pin.SE3(rotation[k], translation[k]), twist=twist[k],
                                             accel=accel[k]), dt[k], evaluation)
            np.testing.assert_allclose(position[k], at.pose.translation, atol=1e-14)
            np.testing.assert_allclose(turned[k], at.pose.rotation, atol=1e-14)
    with pytest.raises(ValueError, match="evaluation"):
        poses_at(translation, rotation, twist, accel, dt, "linear")
    np.testing.assert_array_equal(poses_at(translation, rotation, twist, accel, dt)[1],       # extrapolates by default
                                  poses_at(translation, rotation, twist, accel, dt, "extrapolate")[1])


def test_the_turn_between_setpoints_is_log3_of_their_orientations_at_the_tick():
    """supervisor._turn (compiled, at each new setpoint) against control.rotation_at and
    pin.log3: random setpoints apart by 1e-5 to 3 rad, at ages 0 to 20 ms."""
    import pinocchio as pin
    from scipy.spatial.transform import Rotation
    from dmp_hfpc.control.law import rotation_at
    from dmp_hfpc.control.supervisor import _turn
    rng = np.random.default_rng(2)
    for k in range(200):
        Ra = Rotation.random(random_state=k).as_matrix()
        Rb = pin.exp3(rng.normal(size=3) * 10.0 ** rng.uniform(-5, 0.4)) @ Ra
        a = HybridCommandSet(pose=pin.SE3(Ra, np.zeros(3)), twist=rng.normal(0, 1, 6), accel=rng.normal(0, 5, 6))
        b = HybridCommandSet(pose=pin.SE3(Rb, np.zeros(3)), twist=rng.normal(0, 1, 6), accel=rng.normal(0, 5, 6))
        age_a, age_b = (0.0, 0.0) if k % 10 == 0 else rng.uniform(0, 0.02, 2)
        expected = np.linalg.norm(pin.log3(rotation_at(a, age_a) @ rotation_at(b, age_b).T))
        got = _turn(a.pose.rotation, a.twist, a.accel, age_a, b.pose.rotation, b.twist, b.accel, age_b)
        assert got == pytest.approx(expected, rel=1e-7, abs=1e-11)


def test_the_supervisor_follows_the_setpoint_between_setpoints(sup):
    """Setpoints 10 ms apart: each tick in between is controlled towards the setpoint
    evaluated at that tick; with 'hold', towards the setpoint as it is."""
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    here = _pose(sup.arm, Q)
    cmd = HybridCommandSet(pose=here.copy(), twist=np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]))
    sup.set_mode(HYBRID)
    sup.set_command(cmd, 0.1, 0.11)
    for k in range(10):
        r = sup.tick(0.1 + k * 1e-3, Q, ZERO, np.zeros(6))
        np.testing.assert_allclose(r.output.error[:3], [0.1 * k * 1e-3, 0.0, 0.0], atol=1e-12)
    held = ControlSupervisor(Arm(), posture=Q, evaluation="hold", mode=HYBRID)
    held.set_command(cmd, 0.1, 0.11)
    np.testing.assert_allclose(held.tick(0.105, Q, ZERO, np.zeros(6)).output.error[:3], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="setpoint evaluation"):
        ControlSupervisor(Arm(), evaluation="linear")


def test_a_setpoint_is_due_on_the_first_hybrid_tick_then_when_announced(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    assert not sup.setpoint_due(0.001)                     # gravity compensation needs none
    sup.set_mode(HYBRID)
    assert sup.setpoint_due(0.001)                          # nothing since the mode was set
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.001, 0.011)
    assert not sup.setpoint_due(0.002) and not sup.setpoint_due(0.0109) and sup.setpoint_due(0.011)
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.011, None)     # the last one
    assert not sup.setpoint_due(5.0)
    sup.set_mode(HOLD)
    assert not sup.setpoint_due(5.0)


def test_a_mode_set_for_a_later_time_switches_at_the_first_tick_at_or_after_it(wide):
    sup = wide
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    assert sup.set_mode(HYBRID, at=0.005) == "hybrid from t = 0.005 s"
    for t in (0.001, 0.004):
        assert sup.tick(t, Q, ZERO, np.zeros(6)).mode == HOLD and not sup.setpoint_due(t + 1e-4)
    # The switching tick waits for its setpoint; one stamped with it counts as received.
    assert sup.setpoint_due(0.005)
    target = _pose(sup.arm, Q)
    target.translation += np.array([0.0, 0.01, 0.0])
    sup.set_command(HybridCommandSet(pose=target), 0.005, 0.015)
    assert not sup.setpoint_due(0.005)
    r = sup.tick(0.005, Q, ZERO, np.zeros(6))
    assert r.mode == HYBRID and not r.command_stale
    np.testing.assert_allclose(r.output.error[:3], [0.0, 0.01, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        sup.set_mode(HOLD, at=float("nan"))


def test_the_held_pose_becomes_the_null_space_posture(sup):
    q1 = Q + np.array([0.1, 0.0, 0.0, -0.1, 0.0, 0.0, 0.2])
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    sup.tick(0.001, q1, ZERO, np.zeros(6))
    np.testing.assert_array_equal(sup.controller.posture, q1)


def test_a_watchdog_fault_stops_a_run_with_its_reason_and_holds_the_next_joints(sup):
    """A setpoint that never came (the host's sync watchdog): due or running, HYBRID
    ends in SAFETY_STOP naming it, so the DMP server ends the run with the reason; in HOLD it changes nothing."""
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    sup.fault("watchdog fault: nothing")
    assert sup.tick(0.001, Q, ZERO, np.zeros(6)).mode == HOLD
    sup.set_mode(HYBRID, at=0.005)
    assert sup.setpoint_due(0.005)
    sup.fault("watchdog fault: the state at t = 0.005 s waited 2.0 s for its setpoint")
    assert not sup.setpoint_due(0.005)                  # the waiting state is answered now
    q = Q + 0.01
    r = sup.tick(0.005, q, ZERO, np.zeros(6))
    assert r.mode == SAFETY_STOP and r.safety_reason.startswith("watchdog fault: the state at t = 0.005 s")
    assert r.command is None                                    # the joints of the stop, held
    np.testing.assert_allclose(r.tau, sup.arm.holding_torque(q), atol=1e-9)
    assert sup.tick(0.006, q, ZERO, np.zeros(6)).mode == SAFETY_STOP      # until a mode is set
    sup.set_mode(HYBRID)
    sup.fault("watchdog fault: mid-run")
    assert sup.tick(0.007, q, ZERO, np.zeros(6)).safety_reason == "watchdog fault: mid-run"


# -- what mutation testing found unchecked ------------------------------------------------------

def test_tick_sensed_is_tick_on_the_contact_wrench_of_the_reading(sup):
    reading = np.array([1.0, -2.0, 3.0, 0.1, -0.05, 0.02])
    other = ControlSupervisor(Arm(), posture=Q)
    for s in (sup, other):
        s.tick(0.0, Q, ZERO, np.zeros(6))
        s.set_mode(HYBRID)
        s.set_command(HybridCommandSet(pose=_pose(s.arm, Q)), 0.0005)
    dq = np.full(7, 0.01)
    sensed = sup.tick_sensed(0.001, Q + 0.001, dq, reading)
    other.arm.update(Q + 0.001, dq)
    wrench = other.arm.contact_wrench(reading)
    direct = other.tick(0.001, Q + 0.001, dq, wrench)
    np.testing.assert_array_equal(sensed.wrench, wrench)
    np.testing.assert_allclose(sensed.tau, direct.tau, atol=1e-12)
    np.testing.assert_allclose(sensed.output.error, direct.output.error, atol=1e-15)
    assert sensed.mode == direct.mode == HYBRID and np.abs(sensed.output.error).max() > 1e-5


def test_the_stops_output_reports_the_tool_and_no_errors(sup):
    stopped = _stop(sup, np.array([0.0, 0.0, -60.0, 0.0, 0.0, 0.0]))[-1]
    assert stopped.mode == SAFETY_STOP and stopped.command_stale is False
    out = stopped.output
    np.testing.assert_array_equal(out.tau, stopped.tau)
    for value, n in ((out.error, 6), (out.force_error, 6), (out.controlled_error, 3)):
        assert value.shape == (n,) and not value.any()
    sup.arm.update(Q, ZERO)
    np.testing.assert_allclose(out.setpoint_position, sup.arm.tool_pose().translation, atol=1e-12)
    np.testing.assert_allclose(out.tool_twist, sup.arm.tool_twist(), atol=1e-12)
    assert out.safety_stop is False and out.saturated is False
    # Braking hard, the torques saturate, and the output says so.
    fast = sup.tick(0.02, Q, np.full(7, 0.5), np.zeros(6))
    assert fast.output.saturated is True and np.all(np.abs(fast.tau) <= sup.arm.effort_limit)


@pytest.mark.parametrize("axis", range(6))
def test_the_tool_speed_limits_see_every_axis(axis):
    """A joint velocity that moves the tool along (or about) one base axis alone, at 1.2
    times the envelope's limit, is stopped on the right limit."""
    envelope = MotionEnvelope()
    sup = ControlSupervisor(Arm(), posture=Q, envelope=envelope)
    sup.arm.update(Q, ZERO)
    J = sup.arm.jacobian()
    limit = envelope.max_tool_speed if axis < 3 else envelope.max_tool_angular_speed
    twist = np.zeros(6)
    twist[axis] = 1.2 * limit
    dq = np.linalg.lstsq(J, twist, rcond=None)[0]
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.001)
    r = sup.tick(0.001, Q, dq, np.zeros(6))
    expected = "motion envelope: tool at" if axis < 3 else "motion envelope: tool turning at"
    assert r.mode == SAFETY_STOP and r.safety_reason.startswith(expected), r.safety_reason


def test_the_posture_given_is_the_null_space_posture():
    posture = Q + np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    sup = ControlSupervisor(Arm(), posture=posture)
    np.testing.assert_array_equal(sup.controller.posture, posture)


def test_a_new_supervisor_has_no_safety_reason(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    assert sup.tick(0.001, Q, ZERO, np.zeros(6)).safety_reason == ""


def test_a_joint_jump_while_stale_or_stopped_holds_where_the_arm_now_is(sup):
    teleported = Q + np.array([0.3, -0.2, 0.0, 0.1, 0.0, 0.0, 0.0])
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    assert sup.tick(0.001, Q, ZERO, np.zeros(6)).command_stale          # no setpoint: the stale hold
    r = sup.tick(0.002, teleported, ZERO, np.zeros(6))
    assert r.command_stale and np.abs(r.output.error).max() < 1e-9      # held at the new pose
    s2 = ControlSupervisor(Arm(), posture=Q)
    assert _stop(s2, np.array([0.0, 0.0, -60.0, 0.0, 0.0, 0.0]))[-1].mode == SAFETY_STOP
    r = s2.tick(0.02, teleported, ZERO, np.zeros(6))
    # The stop holds the joints where they are after the jump: no pull back to the old ones.
    np.testing.assert_allclose(r.tau, s2.arm.holding_torque(teleported), atol=1e-9)


def test_hold_set_again_latches_the_new_pose(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    sup.tick(0.001, Q, ZERO, np.zeros(6))
    moved = Q + 0.01
    sup.tick(0.002, moved, ZERO, np.zeros(6))
    sup.set_mode(HOLD)
    r = sup.tick(0.003, moved, ZERO, np.zeros(6))
    assert np.abs(r.output.error).max() < 1e-9


def test_a_setpoint_stamped_for_the_switching_tick_is_not_due_again(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.0, next_time=0.004)
    sup.set_mode(HYBRID)
    assert not sup.setpoint_due(0.001) and sup.setpoint_due(0.004)
    # A switch to hold pending: nothing is due for it.
    sup.set_mode(HOLD, at=0.002)
    assert not sup.setpoint_due(0.002)


def test_the_turn_between_held_setpoints_is_not_extrapolated():
    """evaluation "hold": a new setpoint with the old one's orientation is no turn, however
    fast the old one's angular velocity (extrapolated, 8 rad/s over 4-6 ms would be 32-48
    mrad, past the 10 mrad limit)."""
    envelope = MotionEnvelope(max_setpoint_angular_speed=10.0)
    sup = ControlSupervisor(Arm(), posture=Q, evaluation="hold", envelope=envelope)
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    here = _pose(sup.arm, Q)
    spinning = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 8.0])
    sup.set_command(HybridCommandSet(pose=here, twist=spinning), 0.001)
    assert sup.tick(0.001, Q, ZERO, np.zeros(6)).mode == HYBRID
    sup.set_command(HybridCommandSet(pose=here, twist=spinning), 0.005)
    r = sup.tick(0.007, Q, ZERO, np.zeros(6))               # a state skipped: 2 ms after its stamp
    assert r.mode == HYBRID and r.safety_reason == "", r.safety_reason


def test_a_supervisor_made_in_hold_or_hybrid_works_from_its_first_tick():
    held = ControlSupervisor(Arm(), posture=Q, mode=HOLD)
    r = held.tick(0.0, Q, ZERO, np.zeros(6))
    assert r.mode == HOLD and np.abs(r.output.error).max() < 1e-9 and r.safety_reason == ""
    hybrid = ControlSupervisor(Arm(), posture=Q, mode=HYBRID)
    assert hybrid.setpoint_due(0.0)
    fresh = ControlSupervisor(Arm(), posture=Q)
    assert fresh.set_mode(HYBRID) == "hybrid"             # before any state: nothing to latch, nothing refused
    assert fresh.setpoint_due(0.0)


def test_a_support_surface_needs_two_corners_of_three(sup):
    with pytest.raises(ValueError, match="needs two finite corners"):
        sup.set_support_surface([0.0, 0.0], [1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="needs two finite corners"):
        sup.set_support_surface([0.0, 0.0, 0.0], [1.0, 1.0])
    sup.set_support_surface([0, 0, 0], [1, 1, 0])          # integers are metres too
    assert sup._box == ((-0.05, -0.05, -0.02), (1.05, 1.05, 0.6))


def test_after_a_fault_rearming_waits_for_a_fresh_setpoint(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.001, next_time=0.005)
    sup.tick(0.001, Q, ZERO, np.zeros(6))
    sup.fault("watchdog fault: test")
    assert sup.tick(0.001, Q, ZERO, np.zeros(6)).mode == SAFETY_STOP
    sup.set_mode(HYBRID)
    assert sup.setpoint_due(0.001)


def _overtravel_reference(error, base_R_C, selection, wrench):
    """force_overtravel's docstring in numpy: max over C's axes of (1 - S_i) max(0, -sign(F_i) e_i)."""
    error_C, force_C = base_R_C.T @ error, base_R_C.T @ wrench[:3]
    return float(max(0.0, *((1.0 - selection[:3]) * np.maximum(0.0, -error_C * np.sign(force_C)))))


def test_force_overtravel_reads_the_frame_columns_as_cs_axes_in_tilted_frames():
    from scipy.spatial.transform import Rotation
    from dmp_hfpc.control.supervisor import _force_overtravel
    rng = np.random.default_rng(0)
    transposed_differs = 0
    for _ in range(200):
        base_R_C = Rotation.random(random_state=rng).as_matrix()
        selection = np.r_[rng.choice([0.0, 0.5, 1.0], 3), np.ones(3)]
        error, wrench = rng.normal(0, 0.02, 3), np.r_[rng.normal(0, 5, 3), np.zeros(3)]
        expected = _overtravel_reference(error, base_R_C, selection, wrench)
        assert _force_overtravel(error, base_R_C, selection, wrench) == pytest.approx(expected, abs=1e-15)
        transposed_differs += abs(_overtravel_reference(error, base_R_C.T, selection, wrench) - expected) > 1e-6
    assert transposed_differs > 50          # the samples tell a frame from its transpose


def test_largest_change_is_numpys_max_abs_difference_nan_included():
    from dmp_hfpc.control.supervisor import _largest_change
    rng = np.random.default_rng(1)
    for _ in range(200):
        a, b = rng.normal(size=7), rng.normal(size=7)
        for i in rng.choice(7, rng.integers(0, 3), replace=False):
            (a if rng.random() < 0.5 else b)[i] = np.nan
        expected = np.max(np.abs(a - b))
        got = _largest_change(a, b)
        assert (np.isnan(got) and np.isnan(expected)) or got == expected, (a, b, got, expected)
    assert np.isnan(_largest_change(np.r_[0.0, np.nan, 0.0], np.zeros(3)))     # a NaN after a smaller change
    assert np.isnan(_largest_change(np.r_[5.0, np.nan], np.zeros(2)))          # and after a larger one
