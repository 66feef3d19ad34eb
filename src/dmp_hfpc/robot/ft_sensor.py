"""The wrist force/torque sensor: its sign convention, tool-weight compensation
and the paper's 1.5 Hz low-pass filter (the simulated noise is dmp_hfpc.sim.sensor_noise's).

Sign convention (stated here once; the simulator, the controller and learning
all use it): a wrench on /ft_sensor/wrench is the wrench the tool applies to
its environment, as transmitted through the sensor, at the sensor origin, in
sensor axes (frame "ft_sensor"; z along the shaft towards the sphere), in N and
N m.  It is *uncompensated*: in free space it reads minus the tool's weight,
w = -m g_s (so +m|g| along -g_s).  Pressing the sphere down onto a table with
N newtons reads +N along the direction the tool pushes (downwards in base).

`contact_wrench` removes the tool's weight (mass and centre of mass below the
sensing plane, from robot.description.ToolSpec) and rotates into the base frame: the result
is the wrench the tool applies to the environment, base axes, the quantity the
constraint frame, the contact classifier and the force controller work on.
The tool's own inertia (shaft + sphere, ~0.1 kg) is neglected: at the paper's
accelerations (< 1 m/s^2) it is below the sensor noise.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy.signal import butter, sosfilt_zi

GRAVITY = np.array([0.0, 0.0, -9.81])   # m/s^2, base frame
LOWPASS_CUTOFF = 1.5                    # Hz, the paper's online filter
LOWPASS_ORDER = 2


@njit("float64[::1](float64[:], float64[:])", cache=True)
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
    blockdiag(R, R) (reading - weight_reading), R = base_R_sensor.  Computed as the
    rotated reading plus the weight's wrench in base, m g and m (R com) x g, as
    R (com x (-m R^T g)) = -m (R com) x g (compiled: it runs once or twice a tick)."""
    return _contact_wrench(np.asarray(reading, dtype=float), np.asarray(base_R_sensor, dtype=float),
                           float(mass), np.asarray(com, dtype=float))


@njit("float64[::1](float64[:], float64[:, :], float64, float64[:])", cache=True)
def _contact_wrench(reading, R, mass, com):
    gx, gy, gz = GRAVITY[0], GRAVITY[1], GRAVITY[2]
    c = np.empty(3)                                            # R com, base
    for i in range(3):
        c[i] = R[i, 0] * com[0] + R[i, 1] * com[1] + R[i, 2] * com[2]
    out = np.empty(6)
    for i in range(3):
        out[i] = R[i, 0] * reading[0] + R[i, 1] * reading[1] + R[i, 2] * reading[2]
        out[3 + i] = R[i, 0] * reading[3] + R[i, 1] * reading[4] + R[i, 2] * reading[5]
    out[0] += mass * gx
    out[1] += mass * gy
    out[2] += mass * gz
    out[3] += mass * (c[1] * gz - c[2] * gy)
    out[4] += mass * (c[2] * gx - c[0] * gz)
    out[5] += mass * (c[0] * gy - c[1] * gx)
    return out


def contact_wrenches(readings: np.ndarray, base_R_sensor: np.ndarray, mass: float, com: np.ndarray) -> np.ndarray:
    """contact_wrench for each row: readings (n, 6), base_R_sensor (n, 3, 3) -> (n, 6)."""
    readings, base_R_sensor = np.asarray(readings, dtype=float), np.asarray(base_R_sensor, dtype=float)
    if readings.ndim != 2 or readings.shape[1] != 6 or base_R_sensor.shape != (len(readings), 3, 3):
        raise ValueError(f"readings (n, 6) and rotations (n, 3, 3), got {readings.shape} and {base_R_sensor.shape}")
    return _contact_wrenches(readings, base_R_sensor, float(mass), np.asarray(com, dtype=float))


@njit("float64[:, ::1](float64[:, :], float64[:, :, :], float64, float64[:])", cache=True)
def _contact_wrenches(readings, R, mass, com):
    out = np.empty((readings.shape[0], 6))
    for k in range(readings.shape[0]):
        out[k] = _contact_wrench(readings[k], R[k], mass, com)
    return out


class LowPass:
    """Online Butterworth low-pass over k channels, one sample at a time.

    The filter is designed by scipy.signal.butter as second-order sections;
    the per-sample update is the sections' transposed direct form II written
    out here and compiled (`_sos_step`), because scipy's sosfilt costs ~120 us per
    single-sample call at 1 kHz (it equals sosfilt with carried state, see the unit test).  The first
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
        return _sos_step(self.sos, self._z, x)


@njit("float64[::1](float64[:, :], float64[:, :, :], float64[:])", cache=True)
def _sos_step(sos, z, x):
    """One sample x (k,) through the sections sos (n, 6) in transposed direct form II,
    updating their state z (n, 2, k) in place; the output (k,)."""
    y = x.copy()
    for i in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[i, 0], sos[i, 1], sos[i, 2], sos[i, 4], sos[i, 5]
        for c in range(y.shape[0]):
            xc = y[c]
            yc = b0 * xc + z[i, 0, c]
            z[i, 0, c] = b1 * xc - a1 * yc + z[i, 1, c]
            z[i, 1, c] = b2 * xc - a2 * yc
            y[c] = yc
    return y
