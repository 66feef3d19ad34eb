"""A learned task (paper Sec. V): its ordered phases and their primitives.

Learning.  `learn_task` segments a `Demonstration` with the contact classifier
(contact.segment) and fits, per phase, on one shared phase variable:
- `position`: a 3-DoF DMP of the tool centre (m, base frame);
- `orientation`: a quaternion DMP of the tool orientation (base frame);
- `frame`: a quaternion DMP of the constraint frame C (base -> C), whose z is
  the demonstrated force (constraint_frame.frames_from_forces);
- `force`: a 1-DoF DMP of the force magnitude along C's z (N).
The four residuals are stacked into one ridge regression (dmp.fit_weights) so
the basis features are computed once per phase.

Making-contact phases carry no force to learn from: their frame is the frame at
the first in-contact sample (frames_from_forces holds the nearest valid frame)
and their force goal is the initial in-contact force (the mean over the first
classifier window), as in the paper.  `contact_direction` (3,) is C's z at the
onset of contact: where the epsilon push moves the goal.

The file it is saved in: task_file.py.
"""
from __future__ import annotations

import datetime
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import sosfiltfilt

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between
from dmp_hfpc.learning.demonstration import Demonstration
from dmp_hfpc.learning.constraint_frame import MIN_FORCE, frame_quaternions, frames_from_forces
from dmp_hfpc.learning.contact import BREAKING_CONTACT, IN_CONTACT, MAKING_CONTACT, WINDOW, segment
from dmp_hfpc.robot.ft_sensor import LOWPASS_CUTOFF, LowPass
from dmp_hfpc.primitives.dmp import DMP, DMPParameters, MIN_SAMPLES, derivatives, fit_weights

@dataclass
class Phase:
    """One learned phase: its primitives share tau (s) and the phase variable."""

    name: str
    type: str
    position: DMP
    orientation: QuaternionDMP
    frame: QuaternionDMP
    force: DMP
    contact_direction: np.ndarray          # (3,) base, unit
    start_time: float = 0.0                # s, in the demonstration
    end_time: float = 0.0
    samples: int = 0
    fit_rmse: dict = field(default_factory=dict)

    @property
    def tau(self) -> float:
        return self.position.tau


@dataclass
class Task:
    name: str
    phases: list[Phase]
    params: DMPParameters
    mu0: float                             # N, contact classifier threshold
    window: int = WINDOW                   # samples, contact classifier window
    metadata: dict = field(default_factory=dict)

    def phase_summary(self) -> list[dict]:
        return [{"name": p.name, "type": p.type, "start_time": p.start_time, "end_time": p.end_time,
                 "samples": p.samples, **p.fit_rmse} for p in self.phases]


def _fit_phase(name: str, kind: str, t: np.ndarray, pos: np.ndarray, quat: np.ndarray, frames: np.ndarray,
               magnitude: np.ndarray, params: DMPParameters, kinematics: dict | None = None) -> Phase:
    """Fit the four primitives of one phase in one regression; t starts at 0.

    kinematics: the phase's slices of whole-demo derivatives for "position",
    "orientation" and "frame" (the force magnitude, which jumps at contact, is
    always differentiated within its phase)."""
    if len(t) < MIN_SAMPLES:
        raise ValueError(f"phase {name!r} is too short to learn: {len(t)} samples (need {MIN_SAMPLES})")
    k = kinematics or {}
    tau = float(t[-1] - t[0])
    y0, g, r_pos = DMP.residual_targets(t, pos, params, f"{name} positions", k.get("position"))
    q0, qg, d0, r_ori = QuaternionDMP.residual_targets(t, quat, params, f"{name} orientations", k.get("orientation"))
    c0, cg, dc, r_cf = QuaternionDMP.residual_targets(t, frames, params, f"{name} constraint frames", k.get("frame"))
    f0, fg, r_f = DMP.residual_targets(t, magnitude, params, f"{name} force magnitude")
    W = fit_weights(t, np.hstack([r_pos, r_ori, r_cf, r_f]), params)
    return Phase(
        name, kind,
        position=DMP(W[:, 0:3] + (g - y0), y0, g, tau, params),
        orientation=QuaternionDMP(W[:, 3:6] + d0, q0, qg, tau, params),
        frame=QuaternionDMP(W[:, 6:9] + dc, c0, cg, tau, params),
        force=DMP(W[:, 9:10] + (fg - f0), f0, fg, tau, params),
        contact_direction=np.zeros(3))


def _rollout_rmse(phase: Phase, pos: np.ndarray, quat: np.ndarray, frames: np.ndarray,
                  magnitude: np.ndarray, dt: float) -> dict:
    """Open-loop reproduction errors of a phase against its demo samples."""
    _, ys, _, _ = phase.position.rollout(dt)
    _, qs, _ = phase.orientation.rollout(dt)
    _, cs, _ = phase.frame.rollout(dt)
    _, fs, _, _ = phase.force.rollout(dt)
    idx = np.linspace(0, len(ys) - 1, len(pos)).round().astype(int)
    return {"position_rmse": float(np.sqrt(np.mean(np.sum((ys[idx] - pos) ** 2, axis=1)))),
            "orientation_rmse": float(np.sqrt(np.mean(angle_between(qs[idx], quat) ** 2))),
            "frame_rmse": float(np.sqrt(np.mean(angle_between(cs[idx], frames) ** 2))),
            "force_rmse": float(np.sqrt(np.mean((fs[idx, 0] - magnitude) ** 2)))}


def _smoothed_per_segment(forces: np.ndarray, segments, sos: np.ndarray) -> np.ndarray:
    """(T, 3) forces low-passed with zero phase within each segment (scipy's padded
    forward-backward filter); segments too short to pad are kept raw."""
    out = forces.copy()
    pad = 3 * (2 * len(sos) + 1)              # sosfiltfilt's default padlen
    for seg in segments:
        if seg.end - seg.start > pad:
            out[seg.start:seg.end] = sosfiltfilt(sos, forces[seg.start:seg.end], axis=0)
    return out


def learn_task(name: str, demo: Demonstration, params: DMPParameters = DMPParameters(),
               mu0: float | None = None, window: int = WINDOW, min_force: float = MIN_FORCE,
               evaluate: bool = True, metadata: dict | None = None, allow_ending_in_contact: bool = False) -> Task:
    """Segment `demo` and learn every phase.  Raises ValueError for a demo without
    contact, one that ends in contact (no breaking-contact phase: a recording cut short
    would be learned as a task that ends pressing) unless allow_ending_in_contact, or a
    phase too short to learn; each names what a recovered bag lost (demo.recovered).
    evaluate=False skips the rollout RMSEs."""
    if not name or not isinstance(name, str):
        raise ValueError("a task needs a non-empty name")
    cut = f" (the bag was {demo.recovered})" if demo.recovered else ""
    try:
        segments, mu0, sigma = segment(demo.times, demo.forces, mu0, window)
    except ValueError as exc:
        raise ValueError(f"{exc}{cut}") from None
    if segments[-1].type != BREAKING_CONTACT and not allow_ending_in_contact:
        raise ValueError(f"the demonstration ends in contact, {demo.times[-1] - demo.times[segments[-1].start]:.2f} s "
                         f"into {segments[-1].type}, with no breaking-contact phase: a task learned from it would end "
                         f"with the tool pressing; was the recording cut short?{cut} Ask for it explicitly to learn "
                         "it anyway (LearnTask.allow_ending_in_contact, learn --allow-ending-in-contact)")
    # Only in-contact samples define the frame: a noise spike in free space must not
    # tilt the approach's frame.  The hold rule of frames_from_forces then gives the
    # making-contact phase the onset frame and the breaking-contact phase the release frame.
    # Frame and force DMPs learn the intended force: the paper learns from its 1.5 Hz
    # filtered sensor state; here the same Butterworth runs forwards and backwards (zero
    # phase), so forces keep their timing against positions.  Raw, the bowl's 10 N
    # touch-down spike at the phase start made weights of +-2e4 and a 44 N rollout.
    # Each phase is filtered on its own, so the step of touching down stays a step.
    dt = float(np.median(np.diff(demo.times)))
    smooth = _smoothed_per_segment(demo.forces, segments, LowPass(1.0 / dt, LOWPASS_CUTOFF).sos)
    contact = next(s for s in segments if s.type == IN_CONTACT)
    contact_forces = np.zeros_like(demo.forces)
    contact_forces[contact.start:contact.end] = smooth[contact.start:contact.end]
    frames = frame_quaternions(frames_from_forces(contact_forces, demo.orientations, min_force)[0])
    magnitude = np.linalg.norm(smooth, axis=1)
    # The onset force from the raw samples (the filter smears the step of touching down
    # over both sides), their median so that a touch-down spike does not count.
    onset_force = float(np.median(np.linalg.norm(demo.forces[contact.start:contact.start + window], axis=1)))
    direction = demo.forces[contact.start:contact.start + window].mean(axis=0)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    # Pose and frame are continuous across phase boundaries: differentiate them once.
    whole = {"position": derivatives(demo.times, demo.positions),
             "orientation": QuaternionDMP.kinematics(demo.times, demo.orientations),
             "frame": QuaternionDMP.kinematics(demo.times, frames)}
    phases = []
    for seg in segments:
        sl = slice(seg.start, seg.end)
        t = demo.times[sl] - demo.times[seg.start]
        mag = magnitude[sl].copy()
        if seg.type == MAKING_CONTACT:
            # The phase must end pressing with the force the contact phase starts with.
            mag = np.linspace(mag[0], onset_force, len(mag))
        phase = _fit_phase(seg.name, seg.type, t, demo.positions[sl], demo.orientations[sl], frames[sl],
                           mag, params, {key: tuple(a[sl] for a in arrays) for key, arrays in whole.items()})
        phase.contact_direction = direction.copy()
        phase.start_time = float(demo.times[seg.start])
        phase.end_time = float(demo.times[seg.end - 1])
        phase.samples = seg.end - seg.start
        if evaluate:
            phase.fit_rmse = _rollout_rmse(phase, demo.positions[sl], demo.orientations[sl], frames[sl], mag, dt)
        phases.append(phase)
    meta = {"source": demo.source, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
            "onset_force": onset_force, **(metadata or {})}
    if demo.recovered:
        meta["recovered"] = demo.recovered
    return Task(name, phases, params, float(mu0), window, meta)
