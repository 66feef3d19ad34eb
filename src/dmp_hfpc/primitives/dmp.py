"""Discrete DMPs in the Pastor et al. formulation (paper eq. 5-9), vectorised over DoFs.

    tau * dv/dt = alpha_v (g - y) - beta_v v - alpha_v (g - y0) s + alpha_v f(s)   (5)
    tau * dy/dt = v                                                                 (6)
    tau * ds/dt = -alpha_s s                                                        (7)
    f(s) = s * sum_i w_i psi_i(s) / sum_i psi_i(s)                                  (8)
    psi_i(s) = exp(-h_i (s - c_i)^2)                                                (9)

Parameters (defaults after Ijspeert et al. 2013): the 2013 paper writes the
transformation system as tau z' = alpha_z (beta_z (g - y) - z) + f with
beta_z = alpha_z / 4, which is critically damped.  In the notation above that is
alpha_v = alpha_z * beta_z = alpha_z^2 / 4 and beta_v = alpha_z, i.e.
beta_v = 2 sqrt(alpha_v).  Defaults: alpha_z = 25 (alpha_v = 156.25, beta_v = 25);
alpha_s = -ln(0.01) so that s falls to 1 % at t = tau; tau is the duration in
seconds (as in the paper, "tau approximately corresponds to trajectory duration").

Arrays: a DMP over n DoFs holds weights of shape (n_basis, n); states y, v, g of
shape (n,); demos of shape (T, n) sampled at times (T,).  Units are those of the
demonstrated quantity (m for positions, N for force magnitudes).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from dmp_hfpc.parameters import parameter, schema

ALPHA_Z = 25.0
ALPHA_S = float(-np.log(0.01))
N_BASIS = 50
RIDGE = 1e-9
# Savitzky-Golay smoothing window for derivatives of sensor-rate demos (s).
DERIVATIVE_WINDOW = 0.08
DERIVATIVE_ORDER = 3
MIN_SAMPLES = 10
# Rest period appended to every fit, as a multiple of the phase decay (see DMP.fit).
TAIL_EXTENT = 1.5
# The regression keeps at least this many samples per basis function and drops
# the rest (a stride): 1 kHz demos carry far more samples than 50 weights need.
FIT_SAMPLES_PER_BASIS = 40


@dataclass(frozen=True)
class DMPParameters:
    """Gains of the transformation and canonical systems (see module docstring)."""

    alpha_z: float = parameter(ALPHA_Z, "the transformation system's gain (critically damped)", 1.0, 1000.0)
    alpha_s: float = ALPHA_S
    n_basis: int = parameter(N_BASIS, "basis functions per DMP dimension", 2, 1000)
    ridge: float = RIDGE

    @property
    def alpha_v(self) -> float:
        return self.alpha_z ** 2 / 4.0

    @property
    def beta_v(self) -> float:
        return self.alpha_z


DMP_PARAMETERS = schema(DMPParameters)       # what a node configures (alpha_z, n_basis)


class Basis:
    """Gaussian basis in phase s, centres spaced evenly in time (eq. 9)."""

    def __init__(self, n_basis: int = N_BASIS, alpha_s: float = ALPHA_S):
        if n_basis < 2:
            raise ValueError(f"n_basis must be at least 2, got {n_basis}")
        self.alpha_s = alpha_s
        self.centers = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
        spacing = np.abs(np.diff(self.centers))
        spacing = np.append(spacing, spacing[-1])
        self.widths = 1.0 / spacing ** 2
        self._neg_widths = -self.widths

    def features(self, s: np.ndarray | float) -> np.ndarray:
        """s * psi(s) / sum(psi(s)); shape (T, n_basis) for s of shape (T,), or (n_basis,)."""
        s_arr = np.asarray(s, dtype=float)
        psi = np.exp(-self.widths * (s_arr[..., None] - self.centers) ** 2)
        return psi * (s_arr[..., None] / np.maximum(psi.sum(axis=-1, keepdims=True), 1e-300))

    def forcing_at(self, s: float, weights: np.ndarray) -> np.ndarray:
        """features(s) @ weights for one phase value: (k,) for weights (n_basis, k).

        The online path: the fewest numpy calls (each costs ~0.5 us at this size)."""
        d = s - self.centers
        psi = np.exp(self._neg_widths * d * d)
        return (psi @ weights) * (s / max(float(psi.sum()), 1e-300))


def check_demo(times: np.ndarray, values: np.ndarray, name: str = "demo") -> tuple[np.ndarray, np.ndarray]:
    """Validate a demo: finite, at least MIN_SAMPLES, strictly increasing times.

    values may be (T,) or (T, n); returns (times (T,), values (T, n)).
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if times.ndim != 1 or values.ndim != 2:
        raise ValueError(f"{name}: times must be (T,) and values (T, n); got {times.shape} and {values.shape}")
    if len(times) != len(values):
        raise ValueError(f"{name}: mismatched lengths, {len(times)} times but {len(values)} samples")
    if len(times) < MIN_SAMPLES:
        raise ValueError(f"{name}: too short, {len(times)} samples (need at least {MIN_SAMPLES})")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.any(np.diff(times) <= 0):
        raise ValueError(f"{name}: times must increase strictly")
    return times, values


def _savgol_length(times: np.ndarray, window: float, order: int) -> tuple[float, int]:
    dt = float(np.mean(np.diff(times)))
    n = len(times)
    length = int(round(window / dt)) | 1
    return dt, max(order + 2 | 1, min(length, n - (1 - n % 2)))


def smooth_derivative(times: np.ndarray, values: np.ndarray, deriv: int, window: float = DERIVATIVE_WINDOW,
                      order: int = DERIVATIVE_ORDER) -> np.ndarray:
    """The deriv-th time derivative (0 = smoothed values) of (T, n) samples.

    A Savitzky-Golay fit over `window` seconds, so that 1 kHz sensor noise does
    not blow up in the second derivative as it would with np.diff.  Assumes
    (nearly) uniform sampling; the mean step is used.
    """
    dt, length = _savgol_length(times, window, order)
    return savgol_filter(values, length, order, deriv=deriv, delta=dt, axis=0, mode="interp")


def derivatives(times: np.ndarray, values: np.ndarray, window: float = DERIVATIVE_WINDOW,
                order: int = DERIVATIVE_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed values, first and second time derivatives of (T, n) samples (see smooth_derivative)."""
    return tuple(smooth_derivative(times, values, k, window, order) for k in range(3))


def ridge_fit(features: np.ndarray, targets: np.ndarray, ridge: float) -> np.ndarray:
    """Weights (n_basis, n) minimising |features @ W - targets|^2 + ridge |W|^2."""
    gram = features.T @ features
    gram[np.diag_indices_from(gram)] += ridge * max(1.0, float(np.trace(gram)) / len(gram))
    return np.linalg.solve(gram, features.T @ targets)


def fit_weights(times: np.ndarray, residual: np.ndarray, params: DMPParameters = DMPParameters()) -> np.ndarray:
    """Ridge regression of forcing weights W' (n_basis, n) on residual targets (T, n).

    Several DMPs that share a phase (a task phase's position, orientation,
    constraint-frame and force systems) are fitted in one call by stacking
    their residual columns, so the basis features are computed once.

    The last basis functions sit at the very end of the demo, where few samples
    constrain them; targets of zero over a rest period after t = tau (phase
    s(tau) down to s(tau)^TAIL_EXTENT) pin them.  That states that the system
    rests at its goal after the demo, and removes drift after T.
    """
    tau = float(times[-1] - times[0])
    stride = max(1, len(times) // (FIT_SAMPLES_PER_BASIS * params.n_basis))
    times, residual = times[::stride], residual[::stride]
    s = np.exp(-params.alpha_s * (times - times[0]) / tau)
    n_tail = max(params.n_basis, len(times) // 10)
    s_tail = np.exp(-params.alpha_s * np.linspace(1.0, TAIL_EXTENT, n_tail + 1)[1:])
    features = Basis(params.n_basis, params.alpha_s).features(np.concatenate([s, s_tail]))
    targets = np.vstack([residual, np.zeros((n_tail, residual.shape[1]))])
    return ridge_fit(features, targets, params.ridge)


@dataclass
class DMPState:
    """Online state of an n-DoF DMP: y, v (= tau dy/dt), goal g; shapes (n,)."""

    y: np.ndarray
    v: np.ndarray
    g: np.ndarray
    yd: np.ndarray = field(default=None)   # dy/dt of the last step
    ydd: np.ndarray = field(default=None)  # d2y/dt2 of the last step


class Primitive:
    """What every primitive on the shared phase holds: forcing weights (n_basis, k),
    tau (s), parameters and the basis; `forcing(s)` is f(s) of eq. 8, shape (k,)."""

    def __init__(self, weights: np.ndarray, n_forcing: int, tau: float, params: DMPParameters):
        self.weights = np.asarray(weights, dtype=float)
        self.tau = float(tau)
        self.params = params
        self.basis = Basis(params.n_basis, params.alpha_s)
        if self.weights.shape != (params.n_basis, n_forcing):
            raise ValueError(f"weights must be ({params.n_basis}, {n_forcing}), got {self.weights.shape}")

    def forcing(self, s: float | np.ndarray) -> np.ndarray:
        return self.basis.features(s) @ self.weights


class DMP(Primitive):
    """An n-DoF discrete DMP sharing one phase variable."""

    def __init__(self, weights: np.ndarray, y0: np.ndarray, goal: np.ndarray, tau: float,
                 params: DMPParameters = DMPParameters()):
        self.y0 = np.asarray(y0, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        super().__init__(weights, len(self.y0), tau, params)

    @property
    def n_dofs(self) -> int:
        return len(self.y0)

    @staticmethod
    def residual_targets(times: np.ndarray, values: np.ndarray, params: DMPParameters = DMPParameters(),
                         name: str = "demo", kinematics: tuple | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y0, goal, residual (T, n)) of a demo, ready for `fit_weights`.

        Solves eq. 5 for f(s) with v = tau dy/dt and tau dv/dt = tau^2 d2y/dt2:
          f = (tau^2 y'' + beta_v tau y') / alpha_v - (g - y) + (g - y0) s.
        The features sum to s, so W = (g - y0) + W' reproduces the last term
        exactly and the regression is for W' against the residual
          (tau^2 y'' + beta_v tau y') / alpha_v - (g - y).
        kinematics = (smoothed, velocity, acceleration), each (T, n), when the
        caller has differentiated a longer recording once (learning several
        phases of one demo) instead of each slice at its own edges.
        """
        times, values = check_demo(times, values, name)
        smooth, vel, acc = derivatives(times, values) if kinematics is None else kinematics
        tau = float(times[-1] - times[0])
        y0, goal = smooth[0], smooth[-1]
        residual = (tau ** 2 * acc + params.beta_v * tau * vel) / params.alpha_v - (goal - smooth)
        return y0, goal, residual

    @classmethod
    def fit(cls, times: np.ndarray, values: np.ndarray, params: DMPParameters = DMPParameters(),
            name: str = "demo") -> "DMP":
        """Learn from a demo: times (T,) s, values (T, n) or (T,)."""
        y0, goal, residual = cls.residual_targets(times, values, params, name)
        tau = float(times[-1] - times[0])
        weights = (goal - y0) + fit_weights(np.asarray(times, float), residual, params)
        return cls(weights, y0, goal, tau, params)

    def start(self, y0: np.ndarray | None = None, goal: np.ndarray | None = None) -> DMPState:
        y = self.y0.copy() if y0 is None else np.asarray(y0, dtype=float).copy()
        g = self.goal.copy() if goal is None else np.asarray(goal, dtype=float).copy()
        zero = np.zeros(self.n_dofs)
        return DMPState(y, zero.copy(), g, zero.copy(), zero.copy())

    def acceleration(self, state: DMPState, s: float, f: np.ndarray, tau: float,
                     y0: np.ndarray) -> np.ndarray:
        """dv/dt of eq. 5 for the forcing value f (n,)."""
        p = self.params
        return (p.alpha_v * (state.g - state.y) - p.beta_v * state.v
                - p.alpha_v * (state.g - y0) * s + p.alpha_v * f) / tau

    def step(self, state: DMPState, s: float, dt: float, tau: float | None = None,
             y0: np.ndarray | None = None, halt: np.ndarray | float = 1.0,
             f: np.ndarray | None = None) -> DMPState:
        """Advance the state by dt (s) at phase s, in place, and return it.

        halt (n,) or scalar divides dy/dt (paper eq. 11: 1 + alpha_f sigma |f|);
        f is the forcing value when the caller computed it for several DMPs at once.
        Semi-implicit Euler: v first, then y with the new v.
        """
        tau = self.tau if tau is None else tau
        y0 = self.y0 if y0 is None else y0
        f = self.forcing(s) if f is None else f
        vd = self.acceleration(state, s, f, tau, y0)
        state.v = state.v + vd * dt
        yd = state.v / (tau * halt)
        state.y = state.y + yd * dt
        state.ydd = vd / (tau * halt)
        state.yd = yd
        return state

    def rollout(self, dt: float = 1e-3, tau: float | None = None, duration: float | None = None,
                y0: np.ndarray | None = None, goal: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Open-loop integration: times (T,), y, dy/dt, d2y/dt2 (T, n)."""
        tau = self.tau if tau is None else tau
        duration = tau if duration is None else duration
        state = self.start(y0, goal)
        y_start = state.y.copy()
        n = int(round(duration / dt)) + 1
        times = np.arange(n) * dt
        s_all = np.exp(-self.params.alpha_s * times / tau)
        f_all = self.forcing(s_all)
        ys, yds, ydds = np.empty((n, self.n_dofs)), np.empty((n, self.n_dofs)), np.empty((n, self.n_dofs))
        ys[0], yds[0], ydds[0] = state.y, 0.0, self.acceleration(state, 1.0, f_all[0], tau, y_start) / tau
        for k in range(1, n):
            self.step(state, s_all[k - 1], dt, tau, y_start, f=f_all[k - 1])
            ys[k], yds[k], ydds[k] = state.y, state.yd, state.ydd
        return times, ys, yds, ydds
