"""Properties, where examples are thin: the quaternion algebra, the constraint frame's
orthonormality, and DMP goal and tau generalisation (Hypothesis)."""
from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between, matrix_from_quat, qdist, qdist1, qexp, qintegrate1, qlog, qmul
from dmp_hfpc.learning.constraint_frame import MIN_FORCE, frames_from_forces
from dmp_hfpc.primitives.dmp import DMP

from tests.support.demos import min_jerk, rotation

finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)
vectors = arrays(np.float64, 3, elements=finite)


@st.composite
def unit_axes(draw):
    v = draw(vectors)
    n = np.linalg.norm(v)
    return v / n if n > 1e-3 else np.array([0.0, 0.0, 1.0])


@st.composite
def rotation_vectors(draw, max_half_angle=np.pi - 1e-6):
    """Pure quaternions r with |r| < pi: qexp(r) turns by 2 |r|, up to a full turn."""
    return draw(unit_axes()) * draw(st.floats(0.0, max_half_angle))


@st.composite
def quaternions(draw):
    q = qexp(draw(rotation_vectors()))
    return q if draw(st.booleans()) else -q


@given(rotation_vectors())
def test_log_inverts_exp_for_half_angles_below_pi(r):
    np.testing.assert_allclose(qlog(qexp(r)), r, atol=1e-9)
    assert abs(np.linalg.norm(qexp(r)) - 1.0) < 1e-12


@given(unit_axes(), st.sampled_from([0.0, 1e-14, 1e-9, 1e-6, np.pi / 2 - 1e-9, np.pi / 2, np.pi / 2 + 1e-9]))
def test_log_exp_near_0_and_180_degrees(axis, half_angle):
    """Rotations of 0 and 180 degrees (|r| = 0 and pi / 2) and their neighbours."""
    r = axis * half_angle
    np.testing.assert_allclose(qlog(qexp(r)), r, atol=1e-8)
    assert np.rad2deg(angle_between(qexp(r), qexp(-r))) == __import__("pytest").approx(
        np.rad2deg(min(4 * half_angle, 2 * np.pi - 4 * half_angle)), abs=1e-5)


def _not_opposite(q1, q2) -> bool:
    """q2 = -q1 is a turn of exactly 2 pi, about no particular axis: delta is 0 there
    (cdmp.qlog), the one point where it loses the double cover."""
    return abs(float(q1 @ q2) + 1.0) > 1e-9


@given(quaternions(), quaternions())
def test_distance_is_the_rotation_that_maps_one_onto_the_other(q1, q2):
    assume(_not_opposite(q1, q2))
    d = qdist(q1, q2)
    np.testing.assert_allclose(qmul(qexp(0.5 * d), q1), q2, atol=1e-9)
    np.testing.assert_allclose(qdist1(q1, q2), d, atol=1e-9)          # the float fast path


@given(quaternions(), quaternions())
def test_orientation_is_sign_invariant_and_distance_keeps_the_sign(q1, q2):
    np.testing.assert_allclose(matrix_from_quat(-q1), matrix_from_quat(q1), atol=1e-12)
    assert angle_between(q1, -q1) < 1e-6
    assert abs(angle_between(-q1, q2) - angle_between(q1, q2)) < 1e-6
    assume(_not_opposite(q1, q2) and _not_opposite(q1, -q2))
    # delta keeps the double cover: q2 and -q2 are reached by turning the short and the
    # long way round, 2 pi apart in angle.
    a, b = np.linalg.norm(qdist(q1, q2)), np.linalg.norm(qdist(q1, -q2))
    assert abs(a + b - 2 * np.pi) < 1e-6


@given(quaternions(), arrays(np.float64, 3, elements=st.floats(-20.0, 20.0)), st.floats(1e-4, 1e-2))
def test_integrating_omega_turns_by_omega_dt(q, omega, dt):
    q2 = np.array(qintegrate1(q, *omega, dt))
    assert abs(np.linalg.norm(q2) - 1.0) < 1e-12
    np.testing.assert_allclose(qdist(q, q2), omega * dt, atol=1e-9)


@given(arrays(np.float64, (6, 3), elements=st.floats(-30.0, 30.0)), st.lists(quaternions(), min_size=6, max_size=6))
def test_constraint_frames_are_right_handed_with_z_along_the_force(forces, tools):
    strong = np.linalg.norm(forces, axis=1) >= MIN_FORCE
    if not strong.any():
        forces[0] = [0.0, 0.0, -1.0]
        strong[0] = True
    frames, valid = frames_from_forces(forces, np.array(tools))
    np.testing.assert_array_equal(valid, strong)
    for R in frames:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert abs(np.linalg.det(R) - 1.0) < 1e-9
    z = forces[valid] / np.linalg.norm(forces[valid], axis=1, keepdims=True)
    np.testing.assert_allclose(frames[valid][:, :, 2], z, atol=1e-9)


_T, _Y = min_jerk(2.0)
_POSITION = DMP.fit(_T, _Y)
_ORIENTATION = QuaternionDMP.fit(_T, rotation(_T, 120.0))


# After tau the phase has decayed to 1 % and the spring-damper (critically damped,
# alpha_z = 25) closes the rest: by 3 tau the error left is ~3e-6 of the goal's move.
@settings(max_examples=20, deadline=None)
@given(arrays(np.float64, 3, elements=st.floats(-0.3, 0.3)), st.floats(0.5, 3.0))
def test_a_rollout_ends_at_any_new_goal_at_any_tau(offset, tau_scale):
    """The DMP reaches a moved goal, with the duration scaled by tau."""
    goal = _POSITION.goal + offset
    tau = _POSITION.tau * tau_scale
    _, ys, yds, _ = _POSITION.rollout(tau=tau, duration=3.0 * tau, goal=goal)
    assert np.abs(ys[-1] - goal).max() < 1e-4 * np.abs(offset).max() + 1e-5
    assert len(ys) == round(3.0 * tau / 1e-3) + 1
    # The path is the demo's, stretched in time by tau: the same point at the same s.
    if not offset.any():
        _, fast, _, _ = _POSITION.rollout()
        k = np.arange(0, len(fast), 100)
        # At the same s: time k * tau_scale ms of the stretched rollout, interpolated (rounding
        # it to a sample would add up to 0.5 ms at 0.3 m/s).
        same_s = np.stack([np.interp(k * tau_scale, np.arange(len(ys)), ys[:, i]) for i in range(3)], 1)
        np.testing.assert_allclose(same_s, fast[k], atol=2e-3 * abs(tau_scale - 1) + 1e-9)


@settings(max_examples=20, deadline=None)
@given(rotation_vectors(max_half_angle=np.pi / 3), st.floats(0.5, 3.0))
def test_a_quaternion_rollout_ends_at_any_new_goal_at_any_tau(turn, tau_scale):
    goal = qmul(qexp(turn), _ORIENTATION.goal)
    tau = _ORIENTATION.tau * tau_scale
    _, qs, _ = _ORIENTATION.rollout(tau=tau, duration=3.0 * tau, goal=goal)
    moved_deg = np.rad2deg(2 * np.linalg.norm(turn))
    assert np.rad2deg(angle_between(qs[-1], goal)) < 1e-4 * moved_deg + 1e-3
