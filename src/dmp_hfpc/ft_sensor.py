"""The wrist force/torque sensor: its sign convention, noise model, tool-weight
compensation and the paper's 1.5 Hz low-pass filter.

Sign convention (stated here once; the simulator, the controller and learning
all use it): a wrench on /ft_sensor/wrench is the wrench the tool applies to
its environment, as transmitted through the sensor, at the sensor origin, in
sensor axes (frame "ft_sensor"; z along the shaft towards the sphere), in N and
N m.  It is *uncompensated*: in free space it reads minus the tool's weight,
w = -m g_s (so +m|g| along -g_s).  Pressing the sphere down onto a table with
N newtons reads +N along the direction the tool pushes (downwards in base).

`contact_wrench` removes the tool's weight (mass and centre of mass below the
sensing plane, from robot.ToolSpec) and rotates into the base frame: the result
is the wrench the tool applies to the environment, base axes, the quantity the
constraint frame, the contact classifier and the force controller work on.
The tool's own inertia (shaft + sphere, ~0.1 kg) is neglected: at the paper's
accelerations (< 1 m/s^2) it is below the sensor noise.

Noise: white Gaussian, NOISE_FORCE = 0.1 N and NOISE_TORQUE = 0.003 N m per axis,
the order of a HEX-E 200 N's stated resolution, with a constant bias that
`tare` removes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, sosfilt_zi

GRAVITY = np.array([0.0, 0.0, -9.81])   # m/s^2, base frame
NOISE_FORCE = 0.1                       # N, per axis
NOISE_TORQUE = 0.003                    # N m, per axis
LOWPASS_CUTOFF = 1.5                    # Hz, the paper's online filter
LOWPASS_ORDER = 2


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (np.cross costs ~15 us a call; this runs every tick)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def weight_reading(base_R_sensor: np.ndarray, mass: float, com: np.ndarray) -> np.ndarray:
    """(6,) the uncompensated reading of a tool of mass (kg) with centre of mass com (3,)
    (sensor frame, m) in free space, for sensor orientation base_R_sensor (3, 3)."""
    g_s = base_R_sensor.T @ GRAVITY
    force = -mass * g_s
    return np.concatenate([force, cross3(com, force)])


def contact_wrench(reading: np.ndarray, base_R_sensor: np.ndarray, mass: float, com: np.ndarray) -> np.ndarray:
    """(6,) tool-on-environment wrench in base axes (at the sensor origin) from a
    sensor reading (6,) in sensor axes, with the tool's weight removed:
    blockdiag(R, R) (reading - weight_reading), R = base_R_sensor.  Computed per tick as
    the rotated reading plus the weight's wrench in base, m g and m (R com) x g, as
    R (com x (-m R^T g)) = -m (R com) x g: half the array operations."""
    out = (np.asarray(reading, dtype=float).reshape(2, 3) @ base_R_sensor.T).reshape(6)
    out[:3] += mass * GRAVITY
    out[3:] += mass * cross3(base_R_sensor @ com, GRAVITY)
    return out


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

    def apply(self, wrench: np.ndarray) -> np.ndarray:
        return wrench + self.bias + self._sigma * self._rng.standard_normal(6)


class LowPass:
    """Online Butterworth low-pass over k channels, one sample at a time.

    The filter is designed by scipy.signal.butter as second-order sections;
    the per-sample update is the sections' transposed direct form II written
    out here, because scipy's sosfilt costs ~120 us per single-sample call at
    1 kHz (it equals sosfilt with carried state, see the unit test).  The first
    sample initialises the state at steady state (sosfilt_zi).
    """

    def __init__(self, rate: float, cutoff: float = LOWPASS_CUTOFF, order: int = LOWPASS_ORDER,
                 channels: int = 6):
        if not 0 < cutoff < rate / 2:
            raise ValueError(f"cutoff {cutoff} Hz must lie in (0, {rate / 2}) for rate {rate} Hz")
        self.sos = butter(order, cutoff, btype="low", fs=rate, output="sos")
        self._zi0 = sosfilt_zi(self.sos)                         # (n_sections, 2)
        self.channels = channels
        self._z = None                                           # (n_sections, 2, channels)

    def reset(self) -> None:
        self._z = None

    def __call__(self, sample: np.ndarray) -> np.ndarray:
        x = np.asarray(sample, dtype=float).reshape(self.channels)
        if self._z is None:
            self._z = self._zi0[:, :, None] * x[None, None, :]
        z = self._z
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            y = b0 * x + z[i, 0]
            z[i, 0] = b1 * x - a1 * y + z[i, 1]
            z[i, 1] = b2 * x - a2 * y
            x = y
        return x
