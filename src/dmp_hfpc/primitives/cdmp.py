"""Cartesian (unit-quaternion) DMP (paper eq. 10-11, after Ude et al. 2014).

    tau * deta/dt = alpha_v delta(q, g) - beta_v eta - alpha_v delta(q0, g) s + alpha_v f(s)   (10)
    tau * dq/dt   = 1/2 eta * q                                                                  (11)
    delta(q1, q2) = 2 log(q2 * conj(q1))

eta = tau * omega, with omega the angular velocity in the base frame (rad/s).
Gains, phase and basis are those of dmp.DMP, shared through DMPParameters.
Quaternions are dmp_hfpc.geometry.quaternion's (w, x, y, z).
"""
from __future__ import annotations

import numpy as np

from dmp_hfpc.primitives.dmp import DMPParameters, Primitive, check_demo, fit_weights, smooth_derivative
from dmp_hfpc.geometry.quaternion import qmul, qconj, qdist1, qdist, qintegrate1, make_continuous, check_quaternions


class QuaternionDMP(Primitive):
    """Orientation DMP over one unit quaternion, sharing the DMP phase and basis."""

    def __init__(self, weights: np.ndarray, q0: np.ndarray, goal: np.ndarray, tau: float,
                 params: DMPParameters = DMPParameters()):
        self.q0 = np.asarray(q0, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        super().__init__(weights, 3, tau, params)

    @staticmethod
    def kinematics(times: np.ndarray, quats: np.ndarray, name: str = "orientation demo"
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Smoothed unit quaternions (T, 4), angular velocity and acceleration (T, 3), base.

        A Savitzky-Golay fit of the sign-continuous quaternion components gives
        omega = 2 (dq/dt * conj(q)), and a second one its derivative.
        """
        times, quats = check_demo(times, quats, name)
        if quats.shape[1] != 4:
            raise ValueError(f"{name}: quaternions must be (T, 4), got {quats.shape}")
        quats = make_continuous(check_quaternions(quats, name))
        smooth = smooth_derivative(times, quats, 0)
        qd = smooth_derivative(times, quats, 1)
        smooth = smooth / np.linalg.norm(smooth, axis=1, keepdims=True)
        omega = 2.0 * qmul(qd, qconj(smooth))[:, 1:]
        return smooth, omega, smooth_derivative(times, omega, 1)

    @staticmethod
    def residual_targets(times: np.ndarray, quats: np.ndarray, params: DMPParameters = DMPParameters(),
                         name: str = "orientation demo", kinematics: tuple | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q0, goal, offset (3,), residual (T, 3)) for `fit_weights`; weights = offset + W'.

        kinematics: `QuaternionDMP.kinematics` of a longer recording, sliced, if
        the caller computed it once for several phases.
        """
        if kinematics is None:
            kinematics = QuaternionDMP.kinematics(times, quats, name)
        else:
            check_demo(times, quats, name)
        smooth, omega, omega_d = kinematics
        tau = float(times[-1] - times[0])
        q0, goal = smooth[0], smooth[-1]
        d0 = qdist(q0, goal)
        residual = ((tau ** 2 * omega_d + params.beta_v * tau * omega) / params.alpha_v
                    - qdist(smooth, goal))
        return q0, goal, d0, residual

    @classmethod
    def fit(cls, times: np.ndarray, quats: np.ndarray, params: DMPParameters = DMPParameters(),
            name: str = "orientation demo") -> "QuaternionDMP":
        """Learn from times (T,) s and quaternions (T, 4) (w, x, y, z), any signs."""
        q0, goal, d0, residual = cls.residual_targets(times, quats, params, name)
        weights = d0 + fit_weights(np.asarray(times, float), residual, params)
        return cls(weights, q0, goal, float(times[-1] - times[0]), params)

    def step(self, q: np.ndarray, eta: np.ndarray, goal: np.ndarray, s: float, dt: float,
             tau: float | None = None, q0: np.ndarray | None = None,
             f: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One step from (q (4,), eta (3,)); returns (q, eta, omega, omega_dot) in base frame."""
        tau = self.tau if tau is None else tau
        q0 = self.q0 if q0 is None else q0
        f = self.forcing(s) if f is None else f
        p = self.params
        d = np.array(qdist1(q, goal))
        d0 = np.array(qdist1(q0, goal))
        eta_d = (p.alpha_v * (d - d0 * s + f) - p.beta_v * eta) / tau
        eta = eta + eta_d * dt
        omega = eta / tau
        q = np.array(qintegrate1(q, omega[0], omega[1], omega[2], dt))
        return q, eta, omega, eta_d / tau

    def rollout(self, dt: float = 1e-3, tau: float | None = None, duration: float | None = None,
                q0: np.ndarray | None = None, goal: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Open loop: times (T,), quaternions (T, 4), angular velocities (T, 3)."""
        tau = self.tau if tau is None else tau
        duration = tau if duration is None else duration
        q = (self.q0 if q0 is None else np.asarray(q0, float)).copy()
        g = (self.goal if goal is None else np.asarray(goal, float)).copy()
        q_start, eta = q.copy(), np.zeros(3)
        n = int(round(duration / dt)) + 1
        times = np.arange(n) * dt
        s_all = np.exp(-self.params.alpha_s * times / tau)
        f_all = self.forcing(s_all)
        qs, ws = np.empty((n, 4)), np.zeros((n, 3))
        qs[0] = q
        for k in range(1, n):
            q, eta, ws[k], _ = self.step(q, eta, g, s_all[k - 1], dt, tau, q_start, f_all[k - 1])
            qs[k] = q
        return times, qs, ws
