"""Synthetic demonstrations shared by the unit tests."""
from __future__ import annotations

import numpy as np

from dmp_hfpc.geometry.quaternion import qexp, qmul

DT = 1e-3


def min_jerk(duration: float = 5.0, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Times (T,) and a 3-D min-jerk reach with a sideways bump (T, 3), m."""
    t = np.arange(0.0, duration + dt / 2, dt)
    u = t / duration
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    y = np.stack([0.5 + 0.3 * mj, -0.2 + 0.1 * mj + 0.05 * np.sin(np.pi * u) ** 2, 0.9 - 0.2 * mj], 1)
    return t, y


def rotation(times: np.ndarray, total_deg: float, axis=(0.3, -0.5, 0.8), start=None) -> np.ndarray:
    """(T, 4) quaternions turning total_deg about axis (base) from start with a min-jerk profile."""
    u = (times - times[0]) / (times[-1] - times[0])
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    if start is None:
        start = np.array([0.9, 0.1, 0.3, -0.3]) / np.linalg.norm([0.9, 0.1, 0.3, -0.3])
    return qmul(qexp(0.5 * np.deg2rad(total_deg) * mj[:, None] * axis), start)


TABLE_Z = 0.80   # m, the demonstrated surface height
TURN_AXIS = (0.2, -0.1, 1.0)   # base: mostly about the vertical, tilting the tool a little


def contact_demo(seed: int = 0, dt: float = DT, noise: float = 0.05, friction: float = 0.3,
                 duration_scale: float = 1.0, press_bump: float = 0.5, turn_deg: float = 0.0):
    """A kinesthetic-style demo, base frame: 2 s approach (0.1 m straight down onto a
    surface at TABLE_Z), 3 s slide of 0.2 m in +x pressing 2 to 2 + press_bump N (a
    half sine) with Coulomb friction, 1.5 s lift; duration_scale stretches all three.
    Forces are what the tool applies, with Gaussian noise (N).  The tool points down
    and turns by turn_deg about a tilted axis, min-jerk over the whole demo."""
    from dmp_hfpc.geometry.quaternion import quat_from_matrix
    from dmp_hfpc.learning.task import Demonstration

    rng = np.random.default_rng(seed)

    def mj(u):
        u = np.clip(u, 0.0, 1.0)
        return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5

    t = np.arange(0.0, 6.5 * duration_scale + dt / 2, dt)
    t_demo = t
    t = t / duration_scale
    x = 0.6 + 0.2 * mj((t - 2.0) / 3.0)
    z = np.where(t < 2.0, TABLE_Z + 0.1 * (1 - mj(t / 2.0)),
                 np.where(t < 5.0, TABLE_Z, TABLE_Z + 0.1 * mj((t - 5.0) / 1.5)))
    y = np.full_like(t, -0.3)
    forces = np.zeros((len(t), 3))
    inside = (t >= 2.0) & (t < 5.0)
    forces[inside, 2] = -2.0 - press_bump * np.sin(np.pi * (t[inside] - 2.0) / 3.0)
    forces[inside, 0] = friction * np.abs(forces[inside, 2])
    forces += rng.normal(0.0, noise, forces.shape)
    tool = np.tile(quat_from_matrix(np.diag([1.0, -1.0, -1.0])), (len(t), 1))   # tool z points down
    if turn_deg:
        tool = rotation(t_demo, turn_deg, axis=TURN_AXIS, start=tool[0])
    return Demonstration(t_demo, np.stack([x, y, z], 1), tool, forces, "synthetic")
