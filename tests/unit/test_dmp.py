"""DMP (eq. 5-9): reproduction, tau scaling, goal change, rest after T, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.dmp import DMP, DMPParameters, derivatives

from .demos import min_jerk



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
])
def test_bad_demos_raise(times, values, match):
    with pytest.raises(ValueError, match=match):
        DMP.fit(times, values)


def test_constant_demo_stays_put():
    t = np.arange(1000) * 1e-3
    y = np.tile([0.1, 0.2, 0.3], (1000, 1))
    _, ys, _, _ = DMP.fit(t, y).rollout()
    assert np.abs(ys - y[0]).max() < 1e-9
