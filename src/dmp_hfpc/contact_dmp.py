"""Contact-aware DMP extensions (paper Sec. IV-B), each a small switchable unit.

- `Halting`, eq. 11: tau dy/dt = v / (1 + alpha_f sigma(f) |f|), per dimension.
  `dims` selects the dimensions it acts on; all of them is the paper's
  "applied to all dimensions" baseline.
- `PhaseHalting`: the same divisor on the phase variable instead
  (tau ds/dt = -alpha_s s / (1 + alpha_f sigma |f|)), the prior-art baseline
  that synchronises, and so halts, every dimension.
- `DynamicGoal`, eq. 13: dg/dt = alpha_c sigma (y - g) + alpha_nc (1 - sigma) (g0 - g).
- `EpsilonPush`: once the DMP has converged without contact, the goal leads the
  state by epsilon along the expected contact direction, g = y + epsilon d.
  Near convergence eq. 5 reduces to tau dv/dt = alpha_v (g - y) - beta_v v,
  whose steady state is dy/dt = alpha_v epsilon / (beta_v tau): a constant
  approach speed (1.6 mm/s for epsilon = 0.0005 m, tau = 2 s).
- `IncrementalSelection`, eq. 14: S(i,i) = exp(1 - |y_c - g_c| / |y - g|),
  1 at contact and falling to 0 as the goal reaches the state.

Arrays are (n,) over the DMP's DoFs (positions in m, base frame); sigma and f
are the contact classifier's output and the sensed force per DoF (N).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ALPHA_F = 10.0
ALPHA_C = 5.0
ALPHA_NC = 5.0
EPSILON = 0.0005
CONVERGED_DISTANCE = 1e-3     # m; |g - y| below this counts as converged
CONVERGED_SPEED = 2e-3        # m/s
MIN_CONTACT_DISTANCE = 1e-3   # m; floor of |y_c - g_c| in eq. 14


@dataclass
class Halting:
    """eq. 11 divisor of dy/dt; dims (n,) bool chooses the halted dimensions."""

    dims: np.ndarray
    alpha_f: float = ALPHA_F

    def divisor(self, sigma: np.ndarray, f: np.ndarray) -> np.ndarray:
        return 1.0 + self.alpha_f * np.where(self.dims, sigma * np.abs(f), 0.0)


@dataclass
class PhaseHalting:
    """Halting through the phase variable: one divisor for ds/dt."""

    dims: np.ndarray
    alpha_f: float = ALPHA_F

    def divisor(self, sigma: np.ndarray, f: np.ndarray) -> float:
        return 1.0 + self.alpha_f * float(np.max(np.where(self.dims, sigma * np.abs(f), 0.0)))


@dataclass
class DynamicGoal:
    """eq. 13, integrated with explicit Euler over dt."""

    alpha_c: float = ALPHA_C
    alpha_nc: float = ALPHA_NC

    def step(self, g: np.ndarray, y: np.ndarray, g0: np.ndarray, sigma: np.ndarray | float,
             dt: float) -> np.ndarray:
        gd = self.alpha_c * sigma * (y - g) + self.alpha_nc * (1.0 - sigma) * (g0 - g)
        return g + gd * dt


@dataclass
class EpsilonPush:
    """Move the goal epsilon (m) ahead of the converged state along direction (n,)."""

    direction: np.ndarray
    epsilon: float = EPSILON
    converged_distance: float = CONVERGED_DISTANCE
    converged_speed: float = CONVERGED_SPEED
    active: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        norm = np.linalg.norm(self.direction)
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"epsilon push needs a non-zero direction, got {self.direction}")
        self.direction = np.asarray(self.direction, dtype=float) / norm

    def goal(self, g: np.ndarray, y: np.ndarray, yd: np.ndarray, in_contact: bool) -> np.ndarray:
        """The goal to use this tick: pushed once converged without contact."""
        if in_contact:
            self.active = False
            return g
        converged = (np.linalg.norm(g - y) < self.converged_distance + (self.epsilon if self.active else 0.0)
                     and np.linalg.norm(yd) < self.converged_speed)
        if converged or self.active:
            self.active = True
            return y + self.epsilon * self.direction
        return g


@dataclass
class IncrementalSelection:
    """eq. 14 for the dimension that moves to force control."""

    min_distance: float = MIN_CONTACT_DISTANCE
    contact_distance: float | None = field(default=None, init=False)

    def on_contact(self, y_c: np.ndarray, g_c: np.ndarray) -> None:
        """Record |y_c - g_c| at the moment contact is first classified."""
        self.contact_distance = max(float(np.linalg.norm(np.asarray(y_c) - np.asarray(g_c))),
                                    self.min_distance)

    def value(self, y: np.ndarray, g: np.ndarray) -> float:
        """S(i,i) in [0, 1]; 1 before contact."""
        if self.contact_distance is None:
            return 1.0
        distance = float(np.linalg.norm(np.asarray(y) - np.asarray(g)))
        if distance <= 1e-12:
            return 0.0
        return float(min(1.0, np.exp(1.0 - self.contact_distance / distance)))
