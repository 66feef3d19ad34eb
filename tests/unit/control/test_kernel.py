"""The compiled control law (control_kernel) against the numpy reference (control.py).

Both evaluate the same equations in a different order of floating-point
operations, so they agree to rounding: 1e-9 in N m and m is a million times below
anything the law or the envelope resolves, and far above the ~1e-13 they differ by.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from dmp_hfpc.control import kernel as K
from dmp_hfpc.control.law import HybridCommandSet, HybridController, HybridGains
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.robot.description import load_description
from dmp_hfpc.control.supervisor import HOLD, HYBRID, SAFETY_STOP, ControlSupervisor

Q = np.array([0.3, -0.5, 0.1, 1.2, 0.0, 0.8, 0.1])
TOL = 1e-9


def random_rotation_vectors(rng, n):
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(0.0, np.pi, size=(n, 1))


def test_exp3_and_log3_match_pinocchio_from_zero_to_pi():
    rng = np.random.default_rng(0)
    angles = np.concatenate([[0.0, 1e-12, 1e-7, 1e-4, 2e-4, 0.5, np.pi - 2e-3, np.pi - 5e-4, np.pi - 1e-6],
                             rng.uniform(0.0, np.pi, 200)])
    for angle in angles:
        axis = rng.normal(size=3)
        w = axis / np.linalg.norm(axis) * angle
        R = np.empty((3, 3))
        K.exp3(w, R)
        np.testing.assert_allclose(R, pin.exp3(w), atol=1e-14)
        back = np.empty(3)
        K.log3(pin.exp3(w), back)
        # Near pi the angle comes from acos, whose slope there is infinite: 1e-8 rad is
        # what the matrix's rounding (1e-16) leaves of it, for pinocchio's log3 too.
        tol = 1e-8 if angle > np.pi - 1e-3 else 1e-12
        np.testing.assert_allclose(back, pin.log3(pin.exp3(w)), atol=tol)
        np.testing.assert_allclose(back, w, atol=tol)


def random_command(rng, pose: pin.SE3) -> HybridCommandSet:
    R = pin.exp3(random_rotation_vectors(rng, 1)[0])
    return HybridCommandSet(
        pose=pin.SE3(pin.exp3(rng.normal(0, 0.005, 3)) @ pose.rotation, pose.translation + rng.normal(0, 0.003, 3)),
        twist=rng.normal(0, 0.01, 6), accel=rng.normal(0, 0.05, 6), frame=R,
        selection=rng.choice([0.0, 0.3, 1.0], size=6), wrench=rng.normal(0, 1.0, 6),
        ies_beta=rng.choice([None, 0.001, 0.5]))


@pytest.mark.parametrize("robot, gains", [
    ("baxter", HybridGains(ies_beta=0.001)),
    ("baxter", HybridGains(integral_window=0.013, force_limit_window=0.004, force_limit=6.0)),
    ("ur5", HybridGains(ies_beta=0.001)),                       # six joints: tau is (6,)
], ids=["paper", "short-windows", "ur5"])
def test_the_compiled_law_matches_the_reference_tick_by_tick(robot, gains):
    """2,000 ticks: new setpoints every 7, evaluated at growing ages, random states and
    wrenches, the rings wrapping (short windows), resets, saturation and the stop."""
    rng = np.random.default_rng(1)
    description = load_description(robot)
    arms = Arm(description), Arm(description)
    q0 = Q if robot == "baxter" else np.array(description.ik_seed)
    n = len(q0)
    reference = HybridController(arms[0], gains, posture=q0)
    compiled = K.CompiledHybridController(arms[1], gains, posture=q0)
    arms[0].update(q0, np.zeros(n))
    cmd = random_command(rng, arms[0].tool_pose())
    saturated = stopped = 0
    for k in range(2000):
        if k % 7 == 0:
            cmd = random_command(rng, arms[0].tool_pose())
        if k % 500 == 499:
            reference.reset_integral(), compiled.reset_integral()
        if k % 900 == 899:
            reference.reset_force_limit(), compiled.reset_force_limit()
        q = q0 + rng.normal(0, 0.002, n)
        dq = rng.normal(0, 0.05, n)
        wrench = rng.normal(0, 1.0, 6) * (40.0 if k % 97 < 15 else 1.0)     # bursts trip the stop
        age = (k % 7) * 1e-3
        if k % 211 == 0:
            cmd = HybridCommandSet(pin.SE3(cmd.pose.rotation, cmd.pose.translation + 0.5), cmd.twist,  # saturates
                                   cmd.accel, cmd.frame, cmd.selection, cmd.wrench, cmd.ies_beta)
        a = reference.compute(q, dq, cmd, wrench, age=age)
        b = compiled.compute(q, dq, cmd, wrench, age=age)
        for name in ("tau", "error", "force_error", "tool_twist", "setpoint_position", "controlled_error"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=TOL, rtol=0, err_msg=f"{name} at {k}")
        assert (b.saturated, b.safety_stop) == (a.saturated, a.safety_stop), k
        np.testing.assert_allclose(compiled._integral, reference._integral, atol=TOL, rtol=0)
        assert compiled.mean_contact_force == pytest.approx(reference.mean_contact_force, abs=TOL)
        saturated += a.saturated
        stopped += a.safety_stop
    assert saturated > 5 and stopped > 5           # the branches were taken


def test_a_non_finite_state_is_refused_and_changes_nothing():
    arm = Arm()
    compiled = K.CompiledHybridController(arm, posture=Q)
    arm.update(Q, np.zeros(7))
    cmd = HybridCommandSet(pose=arm.tool_pose().copy(), selection=np.array([1, 1, 0, 1, 1, 1.0]),
                           wrench=np.array([0, 0, -5.0, 0, 0, 0]))
    compiled.compute(Q, np.zeros(7), cmd, np.zeros(6))
    integral = compiled._integral.copy()
    with pytest.raises(ValueError, match="not positive definite"):
        compiled.compute(np.full(7, np.nan), np.zeros(7), cmd, np.zeros(6))
    np.testing.assert_array_equal(compiled._integral, integral)


def test_supervisors_on_either_law_tick_alike_into_the_envelope_stop():
    """The hosts' path: hold, hybrid setpoints evaluated between their stamps, then a
    setpoint 10 cm away, which the motion envelope stops."""
    rng = np.random.default_rng(2)
    sups = [ControlSupervisor(Arm(), reference_law=ref) for ref in (True, False)]
    for sup in sups:
        sup.tick(0.0, Q, np.zeros(7), np.zeros(6))
        sup.set_mode(HOLD)
    arm = Arm()
    arm.update(Q, np.zeros(7))
    start = arm.tool_pose().copy()
    for k in range(1, 400):
        t = k * 1e-3
        if k == 100:
            for sup in sups:
                sup.set_mode(HYBRID)
        if k >= 100 and k % 10 == 0:
            offset = 0.1 if k == 300 else 1e-4 * (k - 100) / 10
            cmd = HybridCommandSet(pose=pin.SE3(start.rotation, start.translation + [offset, 0, 0]),
                                   twist=np.array([0.01, 0, 0, 0, 0, 0]))
            for sup in sups:
                sup.set_command(cmd, t, t + 0.01)
        q = Q + rng.normal(0, 1e-4, 7)
        dq = rng.normal(0, 1e-3, 7)
        reading = rng.normal(0, 0.1, 6)
        a, b = (sup.tick_sensed(t, q, dq, reading) for sup in sups)
        np.testing.assert_allclose(b.tau, a.tau, atol=TOL, rtol=0, err_msg=f"tick {k}")
        assert (b.mode, b.safety_reason) == (a.mode, a.safety_reason)
    assert a.mode == SAFETY_STOP and a.safety_reason.startswith("motion envelope")
