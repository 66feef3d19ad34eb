"""The controller's modes and watchdogs (supervisor.py) on the Pinocchio arm alone."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.control import HybridCommandSet
from dmp_hfpc.robot import BaxterArm
from dmp_hfpc.supervisor import (GRAVITY_COMPENSATION, HOLD, HYBRID, JOINT_JUMP, SAFETY_STOP,
                                 ControlSupervisor)

Q = np.array([0.5, -0.2, 0.0, 1.9, 0.0, 0.9, 0.0])
ZERO = np.zeros(7)


@pytest.fixture()
def sup():
    return ControlSupervisor(BaxterArm())


def _pose(arm, q):
    arm.update(q, ZERO)
    return arm.tool_pose().copy()


def test_gravity_compensation_sends_the_holding_torque(sup):
    r = sup.tick(0.0, Q, ZERO, np.zeros(6))
    np.testing.assert_allclose(r.tau, sup.arm.holding_torque(Q))
    assert r.output is None and r.mode == GRAVITY_COMPENSATION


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


def test_stale_setpoint_holds_and_a_fresh_one_resumes(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    target = _pose(sup.arm, Q)
    target.translation += np.array([0.0, 0.0, 0.01])
    sup.set_command(HybridCommandSet(pose=target), 0.0)
    assert not sup.tick(0.01, Q, ZERO, np.zeros(6)).command_stale
    r = sup.tick(0.01 + 2 * sup.command_timeout, Q, ZERO, np.zeros(6))
    assert r.command_stale and np.abs(r.output.error).max() < 1e-9
    sup.set_command(HybridCommandSet(pose=target), 0.2)
    assert not sup.tick(0.2, Q, ZERO, np.zeros(6)).command_stale


def test_force_limit_stops_and_holds_until_a_mode_is_set(sup):
    sup.tick(0.0, Q, ZERO, np.zeros(6))
    sup.set_mode(HYBRID)
    sup.set_command(HybridCommandSet(pose=_pose(sup.arm, Q)), 0.0)
    push = np.array([0.0, 0.0, -60.0, 0.0, 0.0, 0.0])
    results = [sup.tick(k * 1e-3, Q, ZERO, push) for k in range(15)]
    assert results[-1].mode == SAFETY_STOP and "above the limit" in results[-1].safety_reason
    assert sup.tick(0.02, Q, ZERO, push).mode == SAFETY_STOP
    sup.set_mode(HOLD)
    assert sup.tick(0.03, Q, ZERO, np.zeros(6)).mode == HOLD
    with pytest.raises(ValueError, match="mode must be"):
        sup.set_mode(SAFETY_STOP)
