"""A simulated kinesthetic demonstrator: a virtual hand that moves the arm held
in gravity compensation, as a person does for the paper's demonstrations.

The hand is a spring-damper between a scripted path and the tool, applied to
the wrist above the F/T sensor, plus a scripted pushing force; the sensor hence
measures only what the tool meets (contact force and friction), as on the real
robot.  Per tick:

    F = K (p_path - p) + D (v_path - v) + f_push(t) n(t)          (base, N)
    T = K_r log(R_path R^T) - D_r omega                             (base, N m)

p, v are the sphere centre's position and velocity, R the tool orientation;
n(t) is the direction of the push (into the surface) and f_push its magnitude.

Scripts (one per paper task, `SCRIPTS`), all in the base frame, with the tool
kept perpendicular to the table (tool z pointing down):
- "slide": approach from `approach_height` above the surface, slide
  `slide_length` along `slide_direction` pressing `push_force`, lift off;
- "bowl": descend into the bowl and circle its inner wall pressing outwards
  against the curved surface;
- "straight_down": from `drop_height` (0.20 m) straight down onto the
  contact point, hold there pressing;
- "angled": from 0.25 m above, along a slanted line to the contact point, hold.
Segments are minimum-jerk in time.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])   # base_R_tool with z pointing down
SCRIPTS = ("slide", "bowl", "straight_down", "angled")
ENDS_IN_CONTACT = ("straight_down", "angled")    # the contact experiments' scripts hold, pressing, to their end


@dataclass(frozen=True)
class HandGains:
    stiffness: float = 400.0          # N/m
    damping: float = 40.0             # N s/m
    rot_stiffness: float = 8.0        # N m/rad
    rot_damping: float = 0.8          # N m s/rad


@dataclass(frozen=True)
class DemoScript:
    """A task script's parameters (m, s, N; base frame)."""

    task: str = "slide"
    contact_point: tuple[float, float, float] = (0.62, -0.45, 0.0)   # z replaced by the surface + radius
    approach_height: float = 0.10
    drop_height: float = 0.20           # straight_down: start above the contact point
    approach_time: float = 2.5
    slide_length: float = 0.30
    slide_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    slide_time: float = 4.0
    lift_time: float = 1.5
    hold_time: float = 1.5
    push_force: float = 3.0
    push_ramp: float = 0.3
    rest_time: float = 0.5              # still, in free space, at the start (mu_0 estimation)
    angled_offset: tuple[float, float] = (-0.12, 0.10)                 # x, y of the start from the contact
    bowl_circle_radius: float = 0.08
    bowl_laps: float = 1.0

    def __post_init__(self) -> None:
        if self.task not in SCRIPTS:
            raise ValueError(f"unknown demonstration {self.task!r}; known: {SCRIPTS}")
        for name in ("approach_time", "slide_time", "lift_time", "hold_time", "push_ramp"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.push_force < 0:
            raise ValueError("push_force must be non-negative")

    @property
    def ends_in_contact(self) -> bool:
        """Whether the demonstration ends pressing (no breaking-contact phase), as the
        paper's contact experiments do: learning it must allow that (task.learn_task)."""
        return self.task in ENDS_IN_CONTACT

    def stretched(self, factor: float) -> "DemoScript":
        """The same script with its motions `factor` times slower (rest and ramps kept)."""
        if not factor > 0:
            raise ValueError(f"stretch factor must be positive, got {factor}")
        return replace(self, approach_time=self.approach_time * factor, slide_time=self.slide_time * factor,
                       lift_time=self.lift_time * factor, hold_time=self.hold_time * factor)


def _min_jerk(u: float) -> tuple[float, float]:
    """s(u), ds/du of the quintic 10u^3 - 15u^4 + 6u^5 on [0, 1]."""
    u = min(max(u, 0.0), 1.0)
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5, 30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4


@dataclass
class Segment:
    """Min-jerk line from a to b over duration s; push ramps from push0 to push1 (N)."""

    a: np.ndarray
    b: np.ndarray
    duration: float
    push0: float = 0.0
    push1: float = 0.0
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))


class Demonstrator:
    """Gives the virtual hand's wrench (6,) each tick for a script in a scene.

    surface_z: the table top (base z, m); bowl: (centre (3,) of the bowl's sphere,
    base frame, and the radius of its inner surface, m) for the bowl script;
    sphere_radius: the tool's."""

    def __init__(self, script: DemoScript, surface_z: float, sphere_radius: float,
                 bowl: tuple[np.ndarray, float] | None = None, gains: HandGains = HandGains()):
        self.script, self.gains = script, gains
        self.surface_z, self.radius = surface_z, sphere_radius
        self.bowl = bowl
        self.segments = self._build()
        self.duration = sum(s.duration for s in self.segments)

    def _build(self) -> list[Segment]:
        sc = self.script
        contact = np.array([sc.contact_point[0], sc.contact_point[1], self.surface_z + self.radius])
        up = np.array([0.0, 0.0, 1.0])
        F = sc.push_force
        if sc.task == "bowl":
            if self.bowl is None:
                raise ValueError("the bowl demonstration needs a bowl scene")
            return self._bowl_segments()
        if sc.task == "slide":
            start = contact + sc.approach_height * up
            d = np.asarray(sc.slide_direction, float)
            end = contact + sc.slide_length * d / np.linalg.norm(d)
            return [Segment(start, start, sc.rest_time),
                    Segment(start, contact, sc.approach_time),
                    Segment(contact, contact, sc.push_ramp, 0.0, F),
                    Segment(contact, end, sc.slide_time, F, F),
                    Segment(end, end, sc.push_ramp, F, 0.0),
                    Segment(end, end + sc.approach_height * up, sc.lift_time)]
        if sc.task == "straight_down":
            start = contact + sc.drop_height * up
        else:
            start = contact + np.array([sc.angled_offset[0], sc.angled_offset[1], 0.25])
        return [Segment(start, start, sc.rest_time),
                Segment(start, contact, sc.approach_time),
                Segment(contact, contact, sc.push_ramp, 0.0, F),
                Segment(contact, contact, sc.hold_time, F, F)]

    def _bowl_segments(self) -> list[Segment]:
        """Down into the bowl, laps along a horizontal circle on its inner wall, out.

        The sphere centre stays at inner radius - tool radius from the bowl's
        sphere centre; the push is along the wall's outward normal."""
        sc = self.script
        centre, inner = self.bowl
        rho = sc.bowl_circle_radius
        reach = inner - self.radius
        if rho >= reach:
            raise ValueError(f"bowl circle radius {rho} m does not fit a bowl of inner radius {inner} m")
        z = centre[2] - np.sqrt(reach ** 2 - rho ** 2)
        above = np.array([centre[0], centre[1] - rho, centre[2] + 0.08])
        first = np.array([centre[0], centre[1] - rho, z])
        segs = [Segment(above, above, sc.rest_time), Segment(above, first, sc.approach_time),
                Segment(first, first, sc.push_ramp, 0.0, sc.push_force, None)]
        n_arcs = max(8, int(round(16 * sc.bowl_laps)))
        prev = first
        for k in range(1, n_arcs + 1):
            a = -np.pi / 2 + 2 * np.pi * sc.bowl_laps * k / n_arcs
            p = np.array([centre[0] + rho * np.cos(a), centre[1] + rho * np.sin(a), z])
            segs.append(Segment(prev, p, sc.slide_time / n_arcs, sc.push_force, sc.push_force, None))
            prev = p
        segs.append(Segment(prev, prev, sc.push_ramp, sc.push_force, 0.0, None))
        segs.append(Segment(prev, np.array([prev[0], prev[1], centre[2] + 0.08]), sc.lift_time))
        return segs

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """(position (3,), velocity (3,), push force N, push direction (3,)) at time t (s)."""
        for seg in self.segments:
            if t <= seg.duration:
                s, ds = _min_jerk(t / seg.duration)
                p = seg.a + s * (seg.b - seg.a)
                v = ds / seg.duration * (seg.b - seg.a)
                push = seg.push0 + (seg.push1 - seg.push0) * min(t / seg.duration, 1.0)
                normal = seg.normal if seg.normal is not None else self._bowl_normal(p)
                return p, v, push, normal
            t -= seg.duration
        last = self.segments[-1]
        return last.b.copy(), np.zeros(3), last.push1, last.normal if last.normal is not None else self._bowl_normal(last.b)

    def _bowl_normal(self, p: np.ndarray) -> np.ndarray:
        """Into the bowl's wall (outward normal): from the bowl's sphere centre through p."""
        centre, _ = self.bowl
        d = p - centre
        return d / max(np.linalg.norm(d), 1e-9)

    def wrench(self, t: float, position: np.ndarray, velocity: np.ndarray, rotation: np.ndarray,
               omega: np.ndarray) -> np.ndarray:
        """(6,) the hand's wrench on the wrist (base axes) at time t for the tool state."""
        g = self.gains
        p, v, push, n = self.target(t)
        force = g.stiffness * (p - position) + g.damping * (v - velocity) + push * n
        torque = g.rot_stiffness * pin.log3(TOOL_DOWN @ rotation.T) - g.rot_damping * omega
        return np.concatenate([force, torque])

    @property
    def start_position(self) -> np.ndarray:
        return self.segments[0].a.copy()
