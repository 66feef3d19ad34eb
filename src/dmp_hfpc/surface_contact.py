"""Compliant contact between the tool's sphere and the scene's surfaces.

Why not MuJoCo's own contacts: MuJoCo's convex (Anitescu-type) soft contact
makes a sliding body separate from the surface at a rate of about
mu * |v_tangential|; a gravity-compensated arm dragging its sphere at 0.1 m/s
then hops along the table with impacts of ~40 N (measured here: 21 % contact
time, 8 N std on a 3 N press).  The paper's experiments are about exactly that
sliding contact, so the sphere's contact is a penalty model instead, applied to
the tool body as an external force each step; MuJoCo's force/torque sensors
measure it through the sensor like any other load.

Model, per step, for the sphere centre p with velocity v (base frame):
    delta = r - d(p)   (penetration, d the distance of p to the surface)
    N     = max(0, stiffness delta + damping d(delta)/dt)                 normal
    F_t   = -mu N v_t / sqrt(|v_t|^2 + slip_speed^2)                     friction
Coulomb friction mu N while sliding, regularised below `slip_speed` so the
explicit update stays stable (mu N / slip_speed * dt is well below the arm's
tangential effective mass).  Stiffness 3e4 N/m puts 0.1 mm of penetration
under the paper's 3 N; the damping is near critical for the ~6 kg normal
effective mass of the arm at the table.

Surfaces: `Plane` (a table top, bounded in x, y) and `SphericalBowl` (the inside
of a spherical shell below its rim).  Normals point out of the surface,
towards the sphere.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STIFFNESS = 3.0e4          # N/m
DAMPING = 500.0            # N s/m
SLIP_SPEED = 0.01          # m/s


@dataclass(frozen=True)
class Plane:
    """z = height (base frame) for |x - cx| <= hx and |y - cy| <= hy."""

    height: float
    center: tuple[float, float]
    half_size: tuple[float, float]
    friction: float

    def distance(self, p: np.ndarray) -> tuple[float, np.ndarray] | None:
        if abs(p[0] - self.center[0]) > self.half_size[0] or abs(p[1] - self.center[1]) > self.half_size[1]:
            return None
        return float(p[2] - self.height), np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SphericalBowl:
    """Inside of a sphere of `radius` about `center` (3,), below z = center_z + rim."""

    center: tuple[float, float, float]
    radius: float
    rim: float
    friction: float

    def distance(self, p: np.ndarray) -> tuple[float, np.ndarray] | None:
        c = np.asarray(self.center)
        r = p - c
        n = float(np.linalg.norm(r))
        if r[2] > self.rim or n < 1e-9:
            return None
        return self.radius - n, -r / n


@dataclass
class ContactModel:
    """Penalty contact of a sphere (radius m) against a list of surfaces."""

    surfaces: list
    sphere_radius: float
    stiffness: float = STIFFNESS
    damping: float = DAMPING
    slip_speed: float = SLIP_SPEED

    def force(self, p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(force (3,) N on the sphere, contact point (3,)) for centre p and velocity v, base.

        The force is the sum over the surfaces the sphere penetrates; zero if none."""
        total = np.zeros(3)
        point = p.copy()
        for surface in self.surfaces:
            hit = surface.distance(p)
            if hit is None:
                continue
            d, n = hit
            delta = self.sphere_radius - d
            if delta <= 0.0:
                continue
            vn = float(v @ n)
            normal = max(0.0, self.stiffness * delta - self.damping * vn)
            vt = v - vn * n
            friction = -surface.friction * normal * vt / np.sqrt(vt @ vt + self.slip_speed ** 2)
            total += normal * n + friction
            point = p - self.sphere_radius * n
        return total, point
