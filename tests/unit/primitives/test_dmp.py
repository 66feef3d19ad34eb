"""DMP (eq. 5-9): reproduction, tau scaling, goal change, rest after T, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.primitives.dmp import (ALPHA_S, DMP, MIN_SAMPLES, TAIL_EXTENT, Basis, DMPParameters, check_demo, derivatives,
                          fit_weights, ridge_fit, smooth_derivative)

from tests.support.demos import min_jerk



def rmse(a, b):
    """m: RMS of the 3-D distance between two (T, 3) paths."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@pytest.fixture(scope="module")
def demo():
    return min_jerk()


def reference_rmse(t, y, truth):
    """The reference library's reproduction error of the demo (t, y) against the path
    truth, same basis count (movement_primitives' DMP, 50 weights per dimension)."""
    from movement_primitives.dmp import DMP as ReferenceDMP
    ref = ReferenceDMP(n_dims=3, execution_time=t[-1], dt=1e-3, n_weights_per_dim=50)
    ref.imitate(t, y)
    _, ys = ref.open_loop()
    n = min(len(ys), len(truth))
    return rmse(ys[:n], truth[:n])


@pytest.fixture(scope="module")
def dmp(demo):
    return DMP.fit(*demo)


def test_critically_damped_defaults():
    p = DMPParameters()
    assert p.beta_v == pytest.approx(2 * np.sqrt(p.alpha_v))
    assert p.alpha_v == pytest.approx(p.alpha_z * p.alpha_z / 4)


def test_reproduces_min_jerk_demo_at_half_the_reference_librarys_error(demo, dmp):
    t, y = demo
    _, ys, yds, _ = dmp.rollout(dt=1e-3)
    assert ys.shape == y.shape
    assert rmse(ys, y) < 0.5 * reference_rmse(t, y, y)     # measured 0.020 mm vs 0.092 mm
    assert np.abs(ys[-1] - y[-1]).max() < 1e-4


def test_tau_scales_duration_not_path(demo, dmp):
    t, y = demo
    _, slow, slow_v, _ = dmp.rollout(dt=1e-3, tau=2 * dmp.tau)
    _, fast, fast_v, _ = dmp.rollout(dt=1e-3)
    assert len(slow) == 2 * len(fast) - 1
    assert np.abs(slow[::2] - fast).max() < 2e-5          # same path
    assert np.abs(slow_v[::2] * 2 - fast_v).max() < 2e-3  # half the speed


def test_goal_change_converges_to_new_goal(dmp):
    goal = dmp.goal + np.array([0.05, -0.05, 0.02])
    _, ys, _, _ = dmp.rollout(duration=2 * dmp.tau, goal=goal)
    assert np.abs(ys[-1] - goal).max() < 1e-4


def test_no_drift_after_T(demo, dmp):
    t, y = demo
    _, ys, yds, _ = dmp.rollout(duration=3 * dmp.tau)
    after = ys[len(t) - 1:]
    assert np.abs(after - y[-1]).max() < 0.5e-3
    assert np.abs(yds[-1]).max() < 1e-4


def test_noisy_sensor_rate_demo_still_reproduces(demo):
    t, y = demo
    # 10 um of white noise per sample at 1 kHz (the simulated demos carry
    # joint-encoder noise of this order at the tool); the fit must keep the
    # reproduction within the same goal as for a clean demo.
    noisy = y + np.random.default_rng(1).normal(0.0, 1e-5, y.shape)
    _, ys, _, _ = DMP.fit(t, noisy).rollout()
    # Measured 0.073 mm against the clean path; the reference, fitting the same noisy
    # samples by finite differences, 1.13 mm.
    assert rmse(ys, y) < 0.5 * reference_rmse(t, noisy, y)
    assert rmse(ys, y) < 0.1e-3


def test_derivatives_are_smooth_at_1khz(demo):
    t, y = demo
    noisy = y + np.random.default_rng(2).normal(0.0, 1e-5, y.shape)
    _, _, acc = derivatives(t, noisy)
    true_acc = np.gradient(np.gradient(y, t, axis=0), t, axis=0)
    # np.diff twice would amplify 1e-5 m noise to ~20 m/s^2 at 1 kHz.
    assert np.abs(acc - true_acc)[50:-50].max() < 0.2


@pytest.mark.parametrize("times,values,match", [
    (np.arange(5) * 1e-3, np.zeros((5, 3)), "too short"),
    (np.arange(100) * 1e-3, np.zeros((99, 3)), "mismatched lengths"),
    (np.arange(100) * 1e-3, np.full((100, 3), np.nan), "NaN"),
    (np.zeros(100), np.zeros((100, 3)), "increase"),
    (np.zeros((100, 2)), np.zeros((100, 3)), r"times must be \(T,\)"),
    (np.arange(100) * 1e-3, np.zeros((100, 3, 2)), r"values \(T, n\)"),
])
def test_bad_demos_raise(times, values, match):
    with pytest.raises(ValueError, match=match):
        DMP.fit(times, values)


def test_constant_demo_stays_put():
    t = np.arange(1000) * 1e-3
    y = np.tile([0.1, 0.2, 0.3], (1000, 1))
    _, ys, _, _ = DMP.fit(t, y).rollout()
    assert np.abs(ys - y[0]).max() < 1e-9


def test_the_fit_does_not_depend_on_when_the_demo_started(demo, dmp):
    """Demos cut from a recording start at any time: the fit sees only t - t[0]."""
    t, y = demo
    later = DMP.fit(t + 123.4, y)
    assert later.tau == pytest.approx(dmp.tau, rel=1e-12)
    np.testing.assert_allclose(later.weights, dmp.weights, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(later.y0, dmp.y0)


def test_start_and_goal_are_the_demos_ends_even_when_it_moves_there():
    """A ramp y = 0.1 t (moving at both ends): Savitzky-Golay smoothing is exact on it."""
    t = np.arange(0.0, 1.0, 1e-3)
    y = np.stack([0.1 * t, -0.2 * t, 0.05 + 0 * t], 1)
    dmp = DMP.fit(t, y)
    np.testing.assert_allclose(dmp.y0, y[0], atol=1e-12)
    np.testing.assert_allclose(dmp.goal, y[-1], atol=1e-12)
    assert dmp.tau == pytest.approx(t[-1])


def test_the_basis_spans_the_phase_evenly_in_time():
    """Eq. 9: centres at s = exp(-alpha_s k / (n - 1)), widths 1 / spacing^2 (the last
    one's spacing repeated); features are s psi / sum psi."""
    b = Basis(5, ALPHA_S)
    np.testing.assert_allclose(b.centers, np.exp(-ALPHA_S * np.array([0, 0.25, 0.5, 0.75, 1.0])), rtol=1e-15)
    spacing = -np.diff(b.centers)
    np.testing.assert_allclose(b.widths, 1.0 / np.append(spacing, spacing[-1]) ** 2, rtol=1e-15)
    s = np.array([1.0, 0.3, 0.01])
    psi = np.exp(-b.widths * (s[:, None] - b.centers) ** 2)
    np.testing.assert_allclose(b.features(s), s[:, None] * psi / psi.sum(axis=1, keepdims=True), rtol=1e-13)
    w = np.random.default_rng(0).normal(size=(5, 2))
    for si in s:
        np.testing.assert_allclose(b.forcing_at(si, w), b.features(si) @ w, rtol=1e-13)
    # Far from every centre (beyond the phase's start, where sum psi < 1) the normalisation still holds.
    for far in (1.3, 2.0):
        np.testing.assert_allclose(b.forcing_at(far, w), b.features(far) @ w, rtol=1e-12)
    with pytest.raises(ValueError, match="n_basis must be at least 2"):
        Basis(1)
    assert Basis(2).centers.tolist() == [1.0, pytest.approx(0.01)]


def test_rollout_velocity_and_acceleration_are_the_paths_derivatives(dmp):
    times, ys, yds, ydds = dmp.rollout(dt=1e-3)
    assert yds[0].tolist() == [0.0, 0.0, 0.0]
    # Semi-implicit Euler: y_k - y_{k-1} = yd_k dt exactly; yd_k - yd_{k-1} = ydd_k dt.
    np.testing.assert_allclose(np.diff(ys, axis=0), yds[1:] * 1e-3, atol=1e-15)
    np.testing.assert_allclose(np.diff(yds, axis=0), ydds[1:] * 1e-3, atol=1e-12)
    state = dmp.start()
    np.testing.assert_allclose(ydds[0], dmp.acceleration(state, 1.0, dmp.forcing(1.0), dmp.tau, dmp.y0) / dmp.tau)


def test_halting_divides_velocity_and_acceleration(dmp):
    a, b = dmp.start(), dmp.start()
    for _ in range(300):
        dmp.step(a, 0.7, 1e-3)
        dmp.step(b, 0.7, 1e-3, halt=np.array([1.0, 4.0, 1.0]))
    c = dmp.start()
    c.v = np.array([0.01, -0.02, 0.03])
    vd = dmp.acceleration(c, 0.7, dmp.forcing(0.7), dmp.tau, dmp.y0)
    dmp.step(c, 0.7, 1e-3, halt=4.0)
    np.testing.assert_allclose(c.yd * 4.0 * dmp.tau, c.v, rtol=1e-12)
    np.testing.assert_allclose(c.ydd * 4.0 * dmp.tau, vd, rtol=1e-12)
    assert b.y[0] == a.y[0] and abs(b.y[1] - dmp.y0[1]) < abs(a.y[1] - dmp.y0[1])


def test_a_rollout_from_another_start_and_the_check_of_weights(dmp):
    start = dmp.y0 + np.array([0.02, 0.0, -0.01])
    _, ys, _, _ = dmp.rollout(y0=start, duration=2 * dmp.tau)
    np.testing.assert_allclose(ys[0], start)
    assert np.abs(ys[-1] - dmp.goal).max() < 1e-4
    with pytest.raises(ValueError, match=r"weights must be \(50, 3\)"):
        DMP(np.zeros((50, 2)), dmp.y0, dmp.goal, dmp.tau)


def test_ridge_regularises_towards_zero_weights():
    rng = np.random.default_rng(1)
    features, targets = rng.normal(size=(200, 5)), rng.normal(size=(200, 2))
    exact = np.linalg.lstsq(features, targets, rcond=None)[0]
    np.testing.assert_allclose(ridge_fit(features, targets, 0.0), exact, rtol=1e-10)
    strong = ridge_fit(features, targets, 1e3)
    assert np.abs(strong).max() < 0.01 * np.abs(exact).max()
    gram = features.T @ features
    lam = 0.5 * np.trace(gram) / 5
    np.testing.assert_allclose(ridge_fit(features, targets, 0.5),
                               np.linalg.solve(gram + lam * np.eye(5), features.T @ targets), rtol=1e-10)


def test_the_shortest_demo_that_fits_has_min_samples():
    t = np.arange(MIN_SAMPLES) * 1e-3
    y = np.stack([t, -t, 2 * t], 1)
    assert DMP.fit(t, y).tau == pytest.approx(t[-1])
    with pytest.raises(ValueError, match="too short"):
        DMP.fit(t[:-1], y[:-1])


def test_rollout_is_the_step_loop_of_eq_5_from_its_own_start_tau_and_goal(dmp):
    """The -(g - y0) s term uses the rollout's start, and tau its tau, not the demo's."""
    start, goal, tau = dmp.y0 + [0.02, -0.01, 0.03], dmp.goal + [0.01, 0.0, -0.02], 1.3 * dmp.tau
    times, ys, yds, ydds = dmp.rollout(tau=tau, y0=start, goal=goal)
    state = dmp.start(start, goal)
    for k in range(1, len(times)):
        dmp.step(state, float(np.exp(-ALPHA_S * times[k - 1] / tau)), 1e-3, tau, start)
        if k in (1, len(times) // 3, len(times) - 1):
            np.testing.assert_allclose(ys[k], state.y, rtol=1e-12)
            np.testing.assert_allclose(ydds[k], state.ydd, rtol=1e-9, atol=1e-12)


def test_moving_start_and_goal_together_translates_the_path(demo, dmp):
    """Eq. 5 depends on y only through g - y and g - y0, so the path is translation-invariant."""
    shift = np.array([0.1, -0.05, 0.2])
    _, ys, _, _ = dmp.rollout()
    _, moved, _, _ = dmp.rollout(y0=dmp.y0 + shift, goal=dmp.goal + shift)
    np.testing.assert_allclose(moved - shift, ys, atol=1e-12)


def test_other_parameters_are_used_by_the_fit_and_the_rollout(demo):
    """A fit with 20 basis functions and a slower phase (s(tau) = 5 %) keeps them, and
    reproduces the demo with its own basis (the default one would not even fit the weights)."""
    t, y = demo
    params = DMPParameters(alpha_z=30.0, alpha_s=3.0, n_basis=20)
    dmp = DMP.fit(t, y, params)
    assert dmp.params == params and dmp.weights.shape == (20, 3)
    assert dmp.basis.alpha_s == 3.0 and dmp.basis.centers[-1] == pytest.approx(np.exp(-3.0))
    _, ys, _, _ = dmp.rollout()
    assert rmse(ys, y) < 0.5e-3
    # The weights are eq. 8's for this basis: the forcing they give is the demo's residual.
    y0, goal, residual = DMP.residual_targets(t, y, params)
    s = np.exp(-3.0 * t / t[-1])
    forcing = dmp.forcing(s) - (goal - y0) * s[:, None]
    assert np.sqrt(np.mean((forcing - residual)[: int(0.8 * len(t))] ** 2)) < 0.02 * np.abs(residual).max()


def test_fit_weights_recovers_the_weights_of_a_sampled_forcing_term():
    """Residual targets made from known weights at s = exp(-alpha_s t / tau) come back out,
    on a demo of 120 samples (one sample fewer in tau would shift s by 0.8 %)."""
    params = DMPParameters(n_basis=8, ridge=1e-12)
    basis = Basis(params.n_basis, params.alpha_s)
    t = 0.5 + np.linspace(0.0, 1.19, 120)
    true = np.random.default_rng(3).normal(size=(8, 2))
    true[-2:] = 0.0          # rests after tau, as the fit's tail asks
    residual = basis.features(np.exp(-params.alpha_s * (t - t[0]) / 1.19)) @ true
    # Measured 0.2 % of the largest weight; with tau one sample short, 5 %.
    np.testing.assert_allclose(fit_weights(t, residual, params), true, atol=1e-2 * np.abs(true).max())


def test_the_fitted_forcing_rests_after_the_demo(demo):
    """Eq. 8's weights are fitted with zero targets from s(tau) to s(tau)^1.5: past the
    demo's end the forcing is two orders below its peak.  (Fitted here, not taken from the
    module's fixture, so that mutation testing sees this test call the fit.)"""
    dmp = DMP.fit(*demo)
    peak = np.abs(dmp.forcing(np.linspace(1.0, np.exp(-ALPHA_S), 200)) - (dmp.goal - dmp.y0)
                  * np.linspace(1.0, np.exp(-ALPHA_S), 200)[:, None]).max()
    tail = np.exp(-ALPHA_S * np.linspace(1.05, TAIL_EXTENT, 50))
    residual_after = dmp.forcing(tail) - (dmp.goal - dmp.y0) * tail[:, None]
    assert np.abs(residual_after).max() < 0.01 * peak


@pytest.mark.parametrize("n", [30, 31, 32])
def test_derivatives_of_a_demo_shorter_than_the_window_are_exact_on_a_cubic(n):
    """Under 80 samples the Savitzky-Golay window is the whole demo (odd): a cubic is fitted exactly."""
    t = np.arange(n) * 1e-3
    y = (1.0 + 2.0 * t - 3.0 * t ** 2 + 40.0 * t ** 3)[:, None]
    np.testing.assert_allclose(smooth_derivative(t, y, 0), y, atol=1e-12)
    np.testing.assert_allclose(smooth_derivative(t, y, 1)[:, 0], 2.0 - 6.0 * t + 120.0 * t ** 2, atol=1e-8)
    np.testing.assert_allclose(smooth_derivative(t, y, 2)[:, 0], -6.0 + 240.0 * t, atol=1e-5)


def test_a_coarsely_sampled_demo_gets_the_smallest_window_that_fits_a_cubic():
    """20 samples 50 ms apart: 80 ms rounds to 3 samples, too few for order 3, so 5 are used."""
    t = np.arange(20) * 0.05
    y = (2.0 * t - 3.0 * t ** 2 + 4.0 * t ** 3)[:, None]
    np.testing.assert_allclose(smooth_derivative(t, y, 1)[:, 0], 2.0 - 6.0 * t + 12.0 * t ** 2, atol=1e-9)


def test_check_demo_takes_one_dimensional_values_as_one_column():
    times, values = check_demo(np.arange(12) * 1e-3, np.arange(12))
    assert values.shape == (12, 1) and values.dtype == float


def test_the_residual_is_eq_5_solved_for_f_on_a_coarse_ramp():
    """y = 0.1 t sampled 120 times 10 ms apart: y'' = 0, so f' = beta_v tau y' / alpha_v
    - (g - y), with tau the demo's whole duration (one sample less is 0.8 % off)."""
    t = np.linspace(0.0, 1.19, 120)
    y = np.stack([0.1 * t, -0.3 * t], 1)
    p = DMPParameters()
    y0, goal, residual = DMP.residual_targets(t, y, p)
    expected = p.beta_v * 1.19 * np.array([0.1, -0.3]) / p.alpha_v - (goal - y)
    np.testing.assert_allclose(residual, expected, atol=1e-9)


def test_the_residual_uses_the_kinematics_it_is_given():
    """Phases cut from one recording are differentiated once, over the whole recording."""
    t = np.arange(200) * 1e-3
    y = np.stack([0.1 * t, 0.2 + 0 * t], 1)
    given = (y + 0.01, np.full_like(y, 0.5), np.zeros_like(y))
    p = DMPParameters()
    y0, goal, residual = DMP.residual_targets(t, y, p, kinematics=given)
    np.testing.assert_array_equal(y0, given[0][0])
    np.testing.assert_allclose(residual, p.beta_v * t[-1] * 0.5 / p.alpha_v - (goal - given[0]), atol=1e-15)
