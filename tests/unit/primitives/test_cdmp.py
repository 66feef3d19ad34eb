"""Quaternion DMP (eq. 10-11): reproduction, sign flips, beyond 180 degrees."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between, check_quaternions, make_continuous, qdist, qdist1, qexp, qintegrate1, qlog, qmul
from dmp_hfpc.primitives.dmp import DMPParameters

from tests.support.demos import min_jerk, rotation



def _rmse_deg(a, b):
    return float(np.sqrt(np.mean(np.rad2deg(angle_between(a, b)) ** 2)))


def _reference_rmse_deg(t, positions, q):
    """movement_primitives' CartesianDMP on the same demo, 50 weights per dimension."""
    from movement_primitives.dmp import CartesianDMP
    ref = CartesianDMP(execution_time=t[-1], dt=1e-3, n_weights_per_dim=50)
    ref.imitate(t, np.hstack([positions, q]))
    _, Y = ref.open_loop()
    n = min(len(Y), len(q))
    return _rmse_deg(Y[:n, 3:], q[:n])


# Measured: ours 0.0016 / 0.0063 / 0.0127 deg, the reference 0.0081 / 0.032 / 0.19 deg.
@pytest.mark.parametrize("total_deg", [30.0, 120.0, 240.0])
def test_reproduces_rotation_at_half_the_reference_librarys_error(total_deg):
    t, positions = min_jerk()
    q = rotation(t, total_deg)
    _, qs, _ = QuaternionDMP.fit(t, q).rollout()
    assert _rmse_deg(qs, q) < 0.5 * _reference_rmse_deg(t, positions, q)
    assert np.rad2deg(angle_between(qs[-1], q[-1])) < 0.02


def test_240_degrees_goes_the_demonstrated_way():
    t, _ = min_jerk()
    q = rotation(t, 240.0)
    _, qs, _ = QuaternionDMP.fit(t, q).rollout()
    mid = len(t) // 2
    assert np.rad2deg(angle_between(qs[mid], q[mid])) < 0.05   # not the 120-degree short cut


def test_sign_flipped_demo_equals_clean_demo():
    t, _ = min_jerk()
    q = rotation(t, 90.0)
    flips = np.where((np.arange(len(t)) // 377) % 2 == 0, 1.0, -1.0)[:, None]
    clean = QuaternionDMP.fit(t, q)
    flipped = QuaternionDMP.fit(t, q * flips)
    _, a, _ = clean.rollout()
    _, b, _ = flipped.rollout()
    assert np.rad2deg(angle_between(a, b)).max() < 1e-4   # float round-off only


def test_rotation_near_identity():
    t, _ = min_jerk(2.0)
    q = rotation(t, 0.01)
    _, qs, _ = QuaternionDMP.fit(t, q).rollout()
    assert np.all(np.isfinite(qs))
    assert _rmse_deg(qs, q) < 1e-3


def test_log_exp_and_distance():
    r = np.array([[0.0, 0.0, 0.0], [1e-9, 0.0, 0.0], [0.3, -0.2, 0.1], [2.0, 0.5, -0.4]])
    assert np.allclose(qlog(qexp(r)), r, atol=1e-12)
    q1, q2 = qexp(r[2]), qexp(r[3])
    d = qdist(q1, q2)
    assert np.allclose(qmul(qexp(0.5 * d), q1), q2, atol=1e-12)


def test_make_continuous_removes_every_flip():
    t, _ = min_jerk(1.0)
    q = rotation(t, 200.0) * np.random.default_rng(0).choice([-1.0, 1.0], size=(len(t), 1))
    c = make_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) > 0)


def test_non_unit_quaternions_raise():
    t = np.arange(100) * 1e-3
    with pytest.raises(ValueError, match="unit length"):
        QuaternionDMP.fit(t, np.tile([2.0, 0, 0, 0], (100, 1)))


def test_the_fit_does_not_depend_on_when_the_demo_started():
    t, _ = min_jerk(2.0)
    q = rotation(t, 120.0)
    a, b = QuaternionDMP.fit(t, q), QuaternionDMP.fit(t + 50.0, q)
    assert b.tau == pytest.approx(a.tau, rel=1e-12)
    np.testing.assert_allclose(b.weights, a.weights, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(b.q0, a.q0)


def test_start_and_goal_are_the_demos_ends_even_when_it_turns_there():
    """A constant-rate turn, 1 rad/s about z from t = 0: q0 and the goal are its ends."""
    t = np.arange(0.0, 1.0, 1e-3)
    q = qexp(0.5 * t[:, None] * np.array([0.0, 0.0, 1.0]))
    dmp = QuaternionDMP.fit(t, q)
    assert np.rad2deg(angle_between(dmp.q0, q[0])) < 1e-6
    assert np.rad2deg(angle_between(dmp.goal, q[-1])) < 1e-6
    _, omega, _ = QuaternionDMP.kinematics(t, q)
    np.testing.assert_allclose(omega, np.tile([0.0, 0.0, 1.0], (len(t), 1)), atol=1e-9)
    # A demo sampled slightly off unit length (sensor round-off) is normalised.
    smooth, _, _ = QuaternionDMP.kinematics(t, q * 1.0005)
    np.testing.assert_allclose(np.linalg.norm(smooth, axis=1), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match=r"\(T, 4\)"):
        QuaternionDMP.kinematics(t, q[:, :3])


def test_one_step_is_eq_10_and_11_with_its_defaults():
    t, _ = min_jerk(2.0)
    dmp = QuaternionDMP.fit(t, rotation(t, 120.0))
    eta = np.array([0.1, -0.2, 0.05])
    s, dt = 0.6, 1e-3
    q1, eta1, omega1, omega_dot1 = dmp.step(dmp.q0, eta, dmp.goal, s, dt)
    explicit = dmp.step(dmp.q0, eta, dmp.goal, s, dt, dmp.tau, dmp.q0, dmp.forcing(s))
    for a, b in zip((q1, eta1, omega1, omega_dot1), explicit):
        np.testing.assert_array_equal(a, b)
    p = dmp.params
    d, d0 = qdist(dmp.q0, dmp.goal), qdist(dmp.q0, dmp.goal)
    eta_dot = (p.alpha_v * (d - d0 * s + dmp.forcing(s)) - p.beta_v * eta) / dmp.tau
    np.testing.assert_allclose(eta1, eta + eta_dot * dt, rtol=1e-12)
    np.testing.assert_allclose(omega1, eta1 / dmp.tau, rtol=1e-12)
    np.testing.assert_allclose(omega_dot1, eta_dot / dmp.tau, rtol=1e-12)
    np.testing.assert_allclose(qdist(dmp.q0, q1), omega1 * dt, atol=1e-12)
    # Another tau and start: the same equations with those.
    q2, eta2, _, _ = dmp.step(dmp.q0, eta, dmp.goal, s, dt, tau=2 * dmp.tau, q0=dmp.goal)
    eta_dot2 = (p.alpha_v * (d - 0.0 * s + dmp.forcing(s)) - p.beta_v * eta) / (2 * dmp.tau)
    np.testing.assert_allclose(eta2, eta + eta_dot2 * dt, rtol=1e-12)


def test_a_rollout_from_another_start_reaches_the_goal():
    t, _ = min_jerk(2.0)
    dmp = QuaternionDMP.fit(t, rotation(t, 120.0))
    start = qmul(qexp(np.array([0.1, 0.0, -0.05])), dmp.q0)
    times, qs, ws = dmp.rollout(q0=start, duration=3 * dmp.tau)
    np.testing.assert_allclose(qs[0], start)
    assert np.rad2deg(angle_between(qs[-1], dmp.goal)) < 1e-3
    assert len(times) == round(3 * dmp.tau / 1e-3) + 1 and ws[0].tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(qdist(qs[:-1], qs[1:]), ws[1:] * 1e-3, atol=1e-12)


def test_angle_between_is_per_row_and_zero_for_a_quaternion_with_itself():
    q = rotation(np.linspace(0, 1, 5), 90.0)
    np.testing.assert_allclose(angle_between(q, q[::-1]),
                               [np.pi / 2, angle_between(q[1], q[3]), 0.0, angle_between(q[1], q[3]), np.pi / 2],
                               atol=1e-7)            # arccos near 1: sqrt of the round-off
    slightly_long = q[2] * (1 + 1e-15)          # |q1 . q2| rounds above 1
    assert angle_between(slightly_long, slightly_long) == 0.0


def test_the_small_angle_branches_are_first_order_exact():
    """Below 1e-12 rad the closed forms are replaced by their limits: log, exp, delta and
    one integration step are still linear in the angle there."""
    tiny = np.array([4e-13, -2e-13, 1e-13])
    np.testing.assert_allclose(qlog(np.concatenate([[1.0], tiny])), tiny, rtol=1e-9)
    np.testing.assert_allclose(qexp(tiny), np.concatenate([[1.0], tiny]), rtol=1e-9)
    q1 = np.array([0.9, 0.1, 0.3, -0.3]) / np.linalg.norm([0.9, 0.1, 0.3, -0.3])
    q2 = qmul(qexp(tiny), q1)
    np.testing.assert_allclose(qdist1(q1, q2), 2.0 * tiny, rtol=1e-3)   # the product's round-off
    np.testing.assert_allclose(qintegrate1((1.0, 0.0, 0.0, 0.0), 4e-10, -2e-10, 1e-10, 1e-3),
                               [1.0, *(0.5e-3 * np.array([4e-10, -2e-10, 1e-10]))], rtol=1e-9)


def test_one_integration_step_returns_a_unit_quaternion_from_a_drifted_one():
    q = np.array([0.9, 0.1, 0.3, -0.3]) / np.linalg.norm([0.9, 0.1, 0.3, -0.3])
    step = qintegrate1(q * 1.01, 0.4, -0.2, 0.3, 1e-3)
    np.testing.assert_allclose(np.linalg.norm(step), 1.0, rtol=1e-14)
    np.testing.assert_allclose(step, qintegrate1(q, 0.4, -0.2, 0.3, 1e-3), rtol=1e-14)
    np.testing.assert_allclose(step, qmul(qexp(0.5e-3 * np.array([0.4, -0.2, 0.3])), q), rtol=1e-12)


def test_check_quaternions_normalises_round_off():
    q = rotation(np.linspace(0.0, 1.0, 10), 90.0) * np.linspace(0.9995, 1.0005, 10)[:, None]
    np.testing.assert_allclose(np.linalg.norm(check_quaternions(q, "q"), axis=1), 1.0, rtol=1e-14)


def test_the_residual_is_eq_10_solved_for_f_on_a_coarse_constant_rate_turn():
    """1 rad/s about z, 120 samples 10 ms apart: omega' = 0, so f' = beta_v tau omega / alpha_v
    - delta(q, g), with tau the demo's whole duration (one sample less is 0.8 % off)."""
    t = np.linspace(0.0, 1.19, 120)
    q = qexp(0.5 * t[:, None] * np.array([0.0, 0.0, 1.0]))
    p = DMPParameters()
    q0, goal, d0, residual = QuaternionDMP.residual_targets(t, q, p)
    expected = p.beta_v * 1.19 * np.array([0.0, 0.0, 1.0]) / p.alpha_v - qdist(q, goal)
    np.testing.assert_allclose(residual, expected, atol=1e-4)
    np.testing.assert_allclose(d0, [0.0, 0.0, 1.19], atol=1e-6)


def test_rollout_is_the_step_loop_from_its_own_start_and_tau():
    t, _ = min_jerk(2.0)
    dmp = QuaternionDMP.fit(t, rotation(t, 120.0))
    start, tau = qmul(qexp(np.array([0.1, 0.0, -0.05])), dmp.q0), 1.4 * dmp.tau
    times, qs, ws = dmp.rollout(tau=tau, q0=start)
    q, eta = start.copy(), np.zeros(3)
    for k in range(1, len(times)):
        q, eta, omega, _ = dmp.step(q, eta, dmp.goal, float(np.exp(-dmp.params.alpha_s * times[k - 1] / tau)),
                                    1e-3, tau, start)
    np.testing.assert_allclose(qs[-1], q, atol=1e-12)
    np.testing.assert_allclose(ws[-1], omega, atol=1e-12)


def test_other_parameters_are_used_by_the_fit():
    t, _ = min_jerk(2.0)
    q = rotation(t, 120.0)
    params = DMPParameters(alpha_z=30.0, alpha_s=3.0, n_basis=20)
    dmp = QuaternionDMP.fit(t, q, params)
    assert dmp.params == params and dmp.weights.shape == (20, 3) and dmp.basis.alpha_s == 3.0
    _, qs, _ = dmp.rollout()
    assert _rmse_deg(qs, q) < 0.05
