"""Quaternion DMP (eq. 10-11): reproduction, sign flips, beyond 180 degrees."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.cdmp import QuaternionDMP, angle_between, make_continuous, qdist, qexp, qlog, qmul

from .demos import min_jerk, rotation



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
