"""The learned constraint frame (Sec. IV-A)."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between, matrix_from_quat, quat_from_matrix
from dmp_hfpc.learning.constraint_frame import force_along_z, force_demo, frame_quaternions, frames_from_forces

DOWN_TOOL = np.array([0.0, 1.0, 0.0, 0.0])   # tool z pointing down (180 deg about x)


def _check_right_handed(frames):
    assert np.allclose(np.einsum("tij,tik->tjk", frames, frames), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(frames), 1.0, atol=1e-9)


def test_constant_force_gives_constant_frame_along_it():
    n = 500
    forces = np.tile([0.0, 0.0, -3.0], (n, 1))      # pressing down into a table
    frames, valid = frames_from_forces(forces, np.tile(DOWN_TOOL, (n, 1)))
    assert valid.all()
    _check_right_handed(frames)
    assert np.allclose(frames[:, :, 2], [0, 0, -1])
    assert np.allclose(frames, frames[0])
    # y follows the tool's y axis when it is orthogonal to the force.
    tool_y = matrix_from_quat(DOWN_TOOL)[:, 1]
    assert np.allclose(frames[0][:, 1], tool_y)


def test_friction_tilts_z_into_the_motion():
    n = 200
    mu = 0.5
    # Sliding along +x on sandpaper: the tool pushes down and forward (it drags the surface).
    forces = np.tile([mu * 3.0, 0.0, -3.0], (n, 1))
    frames, _ = frames_from_forces(forces, np.tile(DOWN_TOOL, (n, 1)))
    z = frames[0][:, 2]
    assert np.degrees(np.arctan2(z[0], -z[2])) == pytest.approx(np.degrees(np.arctan(mu)), abs=1e-6)
    _check_right_handed(frames)


def test_frames_stay_continuous_through_no_force_and_parallel_candidate():
    n = 1000
    t = np.linspace(0, 1, n)
    angle = np.pi / 2 * t       # force turns from -z to +y, the tool's y axis
    forces = 4.0 * np.stack([np.zeros(n), np.sin(angle), -np.cos(angle)], 1)
    forces[:100] = 0.01        # no contact at first
    tools = np.tile(DOWN_TOOL, (n, 1))
    frames, valid = frames_from_forces(forces, tools)
    assert not valid[:100].any() and valid[100:].all()
    _check_right_handed(frames)
    assert np.allclose(frames[:100], frames[100])           # held before the first contact
    steps = np.degrees(np.arccos(np.clip((np.einsum("tij,tij->t", frames[1:], frames[:-1]) - 1) / 2, -1, 1)))
    assert steps.max() < 1.0                                # no jump where y_c becomes parallel to z
    assert np.allclose(frames[-1][:, 2], forces[-1] / 4.0, atol=1e-9)


def test_no_force_anywhere_is_an_error():
    with pytest.raises(ValueError, match="no contact"):
        frames_from_forces(np.zeros((50, 3)), np.tile(DOWN_TOOL, (50, 1)))


def test_learned_frame_cdmp_tracks_a_rotating_force():
    n = 3000
    t = np.arange(n) * 1e-3
    ang = 0.5 * np.sin(np.pi * t / t[-1]) ** 2   # starts and ends at rest, like a demo phase
    forces = 3.0 * np.stack([np.sin(ang), np.zeros(n), -np.cos(ang)], 1)
    demo = force_demo(t, forces, np.tile(DOWN_TOOL, (n, 1)))
    _, qs, _ = QuaternionDMP.fit(demo.times, demo.frames).rollout(dt=1e-3)
    assert np.degrees(angle_between(qs, demo.frames)).max() < 0.2
    assert np.allclose(demo.magnitude, 3.0)


def test_a_force_along_the_tools_y_still_gives_a_right_handed_frame():
    """Found by the property test: the force turning 90 degrees onto the last frame's y
    in one sample, and a press along the tool's y throughout, left x = 0."""
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    for forces in (np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 1.0, 0]]), np.array([[0, 2.0, 0]] * 3)):
        frames, valid = frames_from_forces(forces, identity)
        assert valid.all()
        for R, f in zip(frames, forces):
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(R[:, 2], f / np.linalg.norm(f), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0)


def test_a_weak_valid_force_still_gives_a_unit_z_and_the_force_along_it():
    forces = np.array([[0.0, 0.3, -0.6], [0.0, 0.0, -0.2], [3.0, 0.0, -4.0]])   # 0.67 N, noise, 5 N
    tool = np.tile(quat_from_matrix(np.diag([1.0, -1.0, -1.0])), (3, 1))
    frames, valid = frames_from_forces(forces, tool)
    np.testing.assert_array_equal(valid, [True, False, True])
    np.testing.assert_allclose(frames[0][:, 2], forces[0] / np.linalg.norm(forces[0]), atol=1e-12)
    np.testing.assert_array_equal(frames[1], frames[0])                  # the last valid one held
    q = frame_quaternions(frames)
    assert force_along_z(q[2], forces[2]) == pytest.approx(5.0)
    assert force_along_z(q[2], np.array([4.0, 0.0, 3.0])) == pytest.approx(0.0, abs=1e-12)
    t = np.arange(12) * 1e-3
    fd = force_demo(t, np.repeat(forces, 4, axis=0), np.repeat(tool, 4, axis=0), min_force=0.1)
    assert fd.valid.all() and fd.magnitude[4] == pytest.approx(0.2)
    np.testing.assert_array_equal(force_demo(t, np.repeat(forces, 4, axis=0), np.repeat(tool, 4, axis=0)).valid,
                                  np.repeat([True, False, True], 4))


@pytest.mark.parametrize("forces, tools, match", [
    (np.zeros((4, 2)), np.tile([1.0, 0, 0, 0], (4, 1)), r"\(T, 3\)"),
    (np.zeros((4, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), r"\(4, 4\)"),
    (np.full((4, 3), np.nan), np.tile([1.0, 0, 0, 0], (4, 1)), "NaN or inf"),
    (np.ones((4, 3)), np.full((4, 4), np.nan), "NaN or inf"),
    (np.zeros((4, 3)), np.tile([1.0, 0, 0, 0], (4, 1)), "no contact"),
])
def test_bad_force_demos_raise(forces, tools, match):
    with pytest.raises(ValueError, match=match):
        frames_from_forces(forces, tools)


def test_a_force_of_exactly_min_force_is_valid():
    """min_force is the least valid magnitude (below it the direction is noise)."""
    forces = np.array([[0.0, 0.0, -0.5], [0.0, 0.0, -0.25], [0.0, 0.0, -2.0]])     # 0.5 N is exact in binary
    frames, valid = frames_from_forces(forces, np.tile(DOWN_TOOL, (3, 1)), min_force=0.5)
    np.testing.assert_array_equal(valid, [True, False, True])


def test_every_force_near_the_tools_y_takes_the_tools_x_as_candidate():
    """No valid frame has a usable y (each force is within parallel_angle of the tool's y):
    the tool's x is the candidate, so C's y is the tool's x wherever it is orthogonal to z."""
    n = 20
    tilt = np.deg2rad(5.0)              # toward the tool's z: inside the 10 degree cone
    tool_R = matrix_from_quat(DOWN_TOOL)
    tool_x, tool_y, tool_z = tool_R.T
    forces = 3.0 * np.tile(np.cos(tilt) * tool_y + np.sin(tilt) * tool_z, (n, 1))
    frames, valid = frames_from_forces(forces, np.tile(DOWN_TOOL, (n, 1)))
    assert valid.all()
    _check_right_handed(frames)
    np.testing.assert_allclose(frames[:, :, 1], np.tile(tool_x, (n, 1)), atol=1e-12)
    np.testing.assert_allclose(frames[:, :, 2], forces / 3.0, atol=1e-12)
