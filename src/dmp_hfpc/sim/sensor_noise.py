"""The simulated F/T sensor's noise: white Gaussian, NOISE_FORCE = 0.1 N and
NOISE_TORQUE = 0.003 N m per axis, the order of a HEX-E 200 N's stated resolution,
with a constant bias that `tare` removes (readings in dmp_hfpc.robot.ft_sensor's
convention)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

NOISE_FORCE = 0.1                       # N, per axis
NOISE_TORQUE = 0.003                    # N m, per axis
NOISE_BLOCK = 1000                      # readings' noise drawn at once
_NO_OFFSET = np.zeros(6)


@dataclass
class SensorNoise:
    """Gaussian noise (N, N m per axis) and a constant bias (6,) on every reading."""

    force_sigma: float = NOISE_FORCE
    torque_sigma: float = NOISE_TORQUE
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    seed: int = 0

    def __post_init__(self) -> None:
        self.bias = np.asarray(self.bias, dtype=float).reshape(6)
        if self.force_sigma < 0 or self.torque_sigma < 0:
            raise ValueError("noise sigmas must be non-negative")
        self.reseed()
        self._sigma = np.array([self.force_sigma] * 3 + [self.torque_sigma] * 3)

    def reseed(self) -> None:
        """Restart the noise sequence (a scene reset makes runs repeatable)."""
        self._rng = np.random.default_rng(self.seed)
        self._draws = np.empty((0, 6))
        self._next = 0

    def apply(self, wrench: np.ndarray, scale: float = 1.0, offset: np.ndarray = _NO_OFFSET) -> np.ndarray:
        """(6,) wrench (6,) times scale, plus the bias and the next sample of the noise, less
        offset (6,) (a tare): one compiled call, as it runs every physics step."""
        if self._next == len(self._draws):
            # Drawn in blocks, the same sequence as one draw of 6 a reading (Generator fills in order).
            self._draws = self._rng.standard_normal((NOISE_BLOCK, 6))
            self._next = 0
        self._next += 1
        return _noisy(np.asarray(wrench, dtype=float), float(scale), self.bias, self._sigma,
                      self._draws[self._next - 1], offset)



@njit("float64[::1](float64[:], float64, float64[:], float64[:], float64[:], float64[:])", cache=True)
def _noisy(wrench, scale, bias, sigma, draw, offset):
    out = np.empty(6)
    for i in range(6):
        out[i] = wrench[i] * scale + bias[i] + sigma[i] * draw[i] - offset[i]
    return out
