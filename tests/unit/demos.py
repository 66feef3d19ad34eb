"""Synthetic demonstrations shared by the unit tests."""
from __future__ import annotations

import numpy as np

from dmp_hfpc.cdmp import qexp, qmul

DT = 1e-3


def min_jerk(duration: float = 5.0, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Times (T,) and a 3-D min-jerk reach with a sideways bump (T, 3), m."""
    t = np.arange(0.0, duration + dt / 2, dt)
    u = t / duration
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    y = np.stack([0.5 + 0.3 * mj, -0.2 + 0.1 * mj + 0.05 * np.sin(np.pi * u) ** 2, 0.9 - 0.2 * mj], 1)
    return t, y


def rotation(times: np.ndarray, total_deg: float, axis=(0.3, -0.5, 0.8)) -> np.ndarray:
    """(T, 4) quaternions turning total_deg about axis with a min-jerk profile."""
    u = (times - times[0]) / (times[-1] - times[0])
    mj = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    start = np.array([0.9, 0.1, 0.3, -0.3]) / np.linalg.norm([0.9, 0.1, 0.3, -0.3])
    return qmul(qexp(0.5 * np.deg2rad(total_deg) * mj[:, None] * axis), start)
