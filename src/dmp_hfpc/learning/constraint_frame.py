"""The learned dynamic constraint frame C_t (paper Sec. IV-A).

At each demo sample the frame's z axis is the observed force, normalised; the
tool's y axis is the candidate for y, and cross products complete a
right-handed frame:  z = F/|F|,  x = y_c x z / |y_c x z|,  y = z x x.
Force control acts on C's z (S(2,2) = 0) and position control on the rest.

Degenerate samples, and the rule chosen for each (it keeps C continuous):
- |F| below `min_force` (no contact, or a force lost in noise): the frame of
  the nearest valid sample is held (the last one before; at the start of the
  demo, the first valid one).
- the candidate y within `parallel_angle` of z (x = y_c x z is ill-conditioned):
  the y axis of the last valid frame is the candidate instead; where that one is
  within `parallel_angle` of z too (the force turned by ~90 degrees in a sample),
  or there is no valid frame, the tool's x axis (it is at least 90 degrees less
  parallel_angle from z, since the tool's y is near z).
A demo with no valid sample at all has no force to learn from: ValueError.

Frames: forces (T, 3) are the force the tool applies to the environment, in the
base frame; tool orientations are (T, 4) quaternions (w, x, y, z) of the tool in
base; the frames returned are (T, 3, 3) rotation matrices base_R_C (columns are
C's axes in base) and (T, 4) quaternions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmp_hfpc.geometry.quaternion import make_continuous, matrix_from_quat, quat_from_matrix
from dmp_hfpc.primitives.dmp import check_demo

MIN_FORCE = 0.5            # N; below this the force direction is noise
PARALLEL_ANGLE = np.deg2rad(10.0)


def _forward_fill(valid: np.ndarray) -> np.ndarray:
    """Index of the last valid sample at or before each sample (first valid before it)."""
    idx = np.where(valid, np.arange(len(valid)), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(valid))
    return np.where(idx < 0, first, idx)


def _frames(z: np.ndarray, candidate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.cross(candidate, z)
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    x = x / np.maximum(norm, 1e-12)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2), norm[:, 0]


def frames_from_forces(forces: np.ndarray, tool_quats: np.ndarray, min_force: float = MIN_FORCE,
                       parallel_angle: float = PARALLEL_ANGLE) -> tuple[np.ndarray, np.ndarray]:
    """Constraint frames (T, 3, 3) and a validity mask (T,) from forces and tool orientation."""
    forces = np.asarray(forces, dtype=float)
    tool_quats = np.asarray(tool_quats, dtype=float)
    if forces.ndim != 2 or forces.shape[1] != 3:
        raise ValueError(f"forces must be (T, 3), got {forces.shape}")
    if tool_quats.shape != (len(forces), 4):
        raise ValueError(f"tool orientations must be ({len(forces)}, 4), got {tool_quats.shape}")
    if not (np.all(np.isfinite(forces)) and np.all(np.isfinite(tool_quats))):
        raise ValueError("forces or tool orientations contain NaN or inf")
    magnitude = np.linalg.norm(forces, axis=1)
    valid = magnitude >= min_force
    if not np.any(valid):
        raise ValueError(f"no sample has a force of at least {min_force} N: the demo has no contact "
                         "to learn a constraint frame from")
    z = forces / np.maximum(magnitude, 1e-12)[:, None]
    tool_y = matrix_from_quat(tool_quats)[:, :, 1]
    frames, sin_angle = _frames(z, tool_y)
    limit = np.sin(parallel_angle)
    parallel = valid & (sin_angle < limit)
    if np.any(parallel):
        good = valid & ~parallel
        tool_x = matrix_from_quat(tool_quats)[:, :, 0]
        fallback = frames[_forward_fill(good), :, 1] if np.any(good) else tool_x
        candidate = np.where(parallel[:, None], fallback, tool_y)
        frames, sin_angle = _frames(z, candidate)
        still = parallel & (sin_angle < limit)
        if np.any(still):
            candidate = np.where(still[:, None], tool_x, candidate)
            frames, _ = _frames(z, candidate)
    frames = frames[_forward_fill(valid)]
    return frames, valid


def frame_quaternions(frames: np.ndarray) -> np.ndarray:
    """Sign-continuous (T, 4) quaternions (w, x, y, z) of (T, 3, 3) frames."""
    return make_continuous(quat_from_matrix(frames))


@dataclass
class ForceDemo:
    """What a constraint-frame CDMP and a force-magnitude DMP are learned from.

    times (T,) s; frames (T, 4) quaternions base->C; magnitude (T,) N; valid (T,).
    """

    times: np.ndarray
    frames: np.ndarray
    magnitude: np.ndarray
    valid: np.ndarray


def force_demo(times: np.ndarray, forces: np.ndarray, tool_quats: np.ndarray,
               min_force: float = MIN_FORCE) -> ForceDemo:
    """The constraint-frame and force-magnitude trajectories of one demo phase."""
    times, forces = check_demo(times, forces, "force demo")
    frames, valid = frames_from_forces(forces, tool_quats, min_force)
    return ForceDemo(times, frame_quaternions(frames), np.linalg.norm(forces, axis=1), valid)


def force_along_z(frame_quat: np.ndarray, force: np.ndarray) -> float:
    """Component (N) of a base-frame force (3,) along C's z axis."""
    return float(matrix_from_quat(frame_quat)[:, 2] @ force)
