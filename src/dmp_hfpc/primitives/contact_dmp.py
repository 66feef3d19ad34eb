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
  1 at contact and falling to 0 as the goal reaches the state, along the
  dimension i that moves to force control (the contact direction).

Vectors are (n,) sequences over the DMP's DoFs (positions in m, base frame);
sigma and f are the contact classifier's output and the sensed force per DoF
(N).  They are read as Python floats and returned as lists: the executor calls
these units every 1 kHz tick, where numpy's per-call overhead on 3-vectors
would cost more than the arithmetic.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import math

ALPHA_F = 10.0
ALPHA_C = 5.0
ALPHA_NC = 5.0
EPSILON = 0.0005
CONVERGED_DISTANCE = 1e-3     # m; |g - y| below this counts as converged
CONVERGED_SPEED = 2e-3        # m/s
MIN_CONTACT_DISTANCE = 1e-5   # m; floor of |y_c - g_c| in eq. 14 (only to keep it finite)


def _per_dim(x, n: int) -> tuple:
    """A scalar or a length-n sequence as n floats."""
    if isinstance(x, (int, float)):
        return (float(x),) * n
    return tuple(float(v) for v in x)


@dataclass
class Halting:
    """eq. 11 divisor of dy/dt; dims (n,) bool chooses the halted dimensions."""

    dims: tuple
    alpha_f: float = ALPHA_F

    def __post_init__(self) -> None:
        self.dims = tuple(bool(d) for d in self.dims)

    def divisor(self, sigma, f) -> list:
        """(n,) divisors for sigma (n,) in {0, 1} and sensed forces f (n,) N."""
        a = self.alpha_f
        return [1.0 + a * s * abs(fi) if d else 1.0 for d, s, fi in zip(self.dims, sigma, f)]


@dataclass
class PhaseHalting:
    """Halting through the phase variable: one divisor for ds/dt, from the largest
    sigma |f| among the selected dimensions."""

    dims: tuple
    alpha_f: float = ALPHA_F

    def __post_init__(self) -> None:
        self.dims = tuple(bool(d) for d in self.dims)

    def divisor(self, sigma, f) -> float:
        worst = max([s * abs(fi) for d, s, fi in zip(self.dims, sigma, f) if d], default=0.0)
        return 1.0 + self.alpha_f * worst


@dataclass
class DynamicGoal:
    """eq. 13, integrated with explicit Euler over dt; sigma is a scalar or (n,)."""

    alpha_c: float = ALPHA_C
    alpha_nc: float = ALPHA_NC

    def step(self, g, y, g0, sigma, dt: float) -> list:
        ac, anc = self.alpha_c, self.alpha_nc
        if isinstance(sigma, (int, float)):
            sigma = _per_dim(sigma, len(g))
        return [gi + (ac * si * (yi - gi) + anc * (1.0 - si) * (g0i - gi)) * dt
                for gi, yi, g0i, si in zip(g, y, g0, sigma)]


@dataclass
class EpsilonPush:
    """Move the goal epsilon (m) ahead of the converged state along direction (n,)."""

    direction: tuple
    epsilon: float = EPSILON
    converged_distance: float = CONVERGED_DISTANCE
    converged_speed: float = CONVERGED_SPEED
    active: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        d = _per_dim(self.direction, len(self.direction))
        norm = math.sqrt(sum(v * v for v in d))
        if not math.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"epsilon push needs a non-zero direction, got {self.direction}")
        self.direction = tuple(v / norm for v in d)

    def goal(self, g, y, yd, in_contact: bool):
        """The goal to use this tick: pushed once converged without contact (g itself otherwise)."""
        if in_contact:
            self.active = False
            return g
        if not self.active:
            self.active = (math.dist(g, y) < self.converged_distance
                           and math.hypot(*yd) < self.converged_speed)
        if self.active:
            return [yi + self.epsilon * di for yi, di in zip(y, self.direction)]
        return g


@dataclass
class IncrementalSelection:
    """eq. 14 for the dimension that moves to force control: y and g are read along
    `direction` (unit (n,), the expected contact direction, i.e. C's z), the paper's
    "Cartesian dimension i"; None reads the whole vector's distance."""

    direction: tuple | None = None
    min_distance: float = MIN_CONTACT_DISTANCE
    contact_distance: float | None = field(default=None, init=False)

    def _gap(self, y, g) -> float:
        if self.direction is None:
            return _distance(y, g)
        return abs(sum(d * (yi - gi) for d, yi, gi in zip(self.direction, y, g)))

    def on_contact(self, y_c, g_c) -> None:
        """Record |y_c - g_c| at the moment contact is first classified."""
        self.contact_distance = max(self._gap(y_c, g_c), self.min_distance)

    def value(self, y, g) -> float:
        """S(i,i) in [0, 1]; 1 before contact."""
        if self.contact_distance is None:
            return 1.0
        distance = self._gap(y, g)
        if distance <= 1e-12:
            return 0.0
        return min(1.0, math.exp(1.0 - self.contact_distance / distance))


def _distance(a, b) -> float:
    return math.dist(tuple(a), tuple(b))
