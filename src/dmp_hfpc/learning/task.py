"""A learned task (paper Sec. V): its ordered phases and their primitives, and
the versioned file format it is saved in.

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

File format (JSON, `FORMAT` / `VERSION` 1):
    {"format": "dmp_hfpc.task", "version": 1, "name": str,
     "parameters": {"alpha_z", "alpha_s", "n_basis", "ridge"},
     "contact": {"mu0": N, "window": samples},
     "metadata": {"source": str, "created": ISO 8601, ...free-form...},
     "phases": [{"name", "type", "start_time", "end_time", "samples", "tau",
                 "contact_direction": [3], "fit_rmse": {...},
                 "position":    {"y0": [3], "goal": [3], "weights": [n_basis][3]},
                 "orientation": {"y0": [4], "goal": [4], "weights": [n_basis][3]},
                 "frame":       {"y0": [4], "goal": [4], "weights": [n_basis][3]},
                 "force":       {"y0": [1], "goal": [1], "weights": [n_basis][1]}}]}
Quaternions are (w, x, y, z).  `load_task` checks every field's presence,
type, shape, finiteness and unit norm and raises `TaskFormatError` (a
ValueError) naming the first bad field.
"""
from __future__ import annotations

import datetime
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.signal import sosfiltfilt

from dmp_hfpc.primitives.cdmp import QuaternionDMP

from dmp_hfpc.geometry.quaternion import angle_between
from dmp_hfpc.learning.demonstration import Demonstration
from dmp_hfpc.learning.constraint_frame import MIN_FORCE, frame_quaternions, frames_from_forces
from dmp_hfpc.learning.contact import BREAKING_CONTACT, IN_CONTACT, MAKING_CONTACT, PHASE_TYPES, WINDOW, segment
from dmp_hfpc.robot.ft_sensor import LOWPASS_CUTOFF, LowPass
from dmp_hfpc.primitives.dmp import DMP, DMPParameters, MIN_SAMPLES, derivatives, fit_weights

FORMAT = "dmp_hfpc.task"         # the files' own name for the format, the same since the first one was written
VERSION = 1
SUPPORTED_VERSIONS = (1,)
QUAT_NORM_TOLERANCE = 1e-6


class TaskFormatError(ValueError):
    """A task file that is not a valid dmp_hfpc task."""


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


# --- file format -------------------------------------------------------------------------------

def _primitive_dict(p) -> dict:
    y0 = p.y0 if isinstance(p, DMP) else p.q0
    return {"y0": np.asarray(y0).tolist(), "goal": np.asarray(p.goal).tolist(), "weights": p.weights.tolist()}


def task_to_dict(task: Task) -> dict:
    p = task.params
    return {
        "format": FORMAT, "version": VERSION, "name": task.name,
        "parameters": {"alpha_z": p.alpha_z, "alpha_s": p.alpha_s, "n_basis": p.n_basis, "ridge": p.ridge},
        "contact": {"mu0": task.mu0, "window": task.window},
        "metadata": task.metadata,
        "phases": [{"name": ph.name, "type": ph.type, "start_time": ph.start_time, "end_time": ph.end_time,
                    "samples": ph.samples, "tau": ph.tau, "contact_direction": ph.contact_direction.tolist(),
                    "fit_rmse": ph.fit_rmse,
                    "position": _primitive_dict(ph.position), "orientation": _primitive_dict(ph.orientation),
                    "frame": _primitive_dict(ph.frame), "force": _primitive_dict(ph.force)}
                   for ph in task.phases],
    }


# A task's name in the library: its file's stem, a name on any file system and no path.
TASK_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


def task_file(task_dir: str | Path, name: str) -> Path:
    """The library file of the task `name`: task_dir/<name>.json.  ValueError unless the
    name is 1-64 letters, digits, '_' or '-' (no spaces, separators or control characters)."""
    if not isinstance(name, str) or TASK_NAME.fullmatch(name) is None:
        raise ValueError(f"bad task name {name!r}: use 1-64 letters, digits, '_' or '-'")
    return Path(task_dir) / f"{name}.json"


def save_task(task: Task, path: str | Path) -> Path:
    """Write the task as JSON, atomically (a temporary file renamed over the target)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(task_to_dict(task), indent=1))
    tmp.replace(path)
    return path


def _get(d: dict, key: str, where: str, kind=None):
    if not isinstance(d, dict) or key not in d:
        raise TaskFormatError(f"{where}: missing field {key!r}")
    value = d[key]
    if kind is not None and (not isinstance(value, kind) or isinstance(value, bool)):
        raise TaskFormatError(f"{where}.{key}: expected {getattr(kind, '__name__', kind)}, "
                              f"got {type(value).__name__}")
    return value


def _array(d: dict, key: str, where: str, shape: tuple) -> np.ndarray:
    raw = _get(d, key, where)
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise TaskFormatError(f"{where}.{key}: not an array of numbers") from None
    if arr.shape != shape:
        raise TaskFormatError(f"{where}.{key}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise TaskFormatError(f"{where}.{key}: contains NaN or inf")
    return arr


def _unit(q: np.ndarray, where: str) -> np.ndarray:
    if abs(np.linalg.norm(q) - 1.0) > QUAT_NORM_TOLERANCE:
        raise TaskFormatError(f"{where}: not a unit quaternion (norm {np.linalg.norm(q):.6f})")
    return q


def task_from_dict(d: dict) -> Task:
    if not isinstance(d, dict):
        raise TaskFormatError("task file: top level must be an object")
    fmt = d.get("format")
    if fmt != FORMAT:
        raise TaskFormatError(f"task file: format is {fmt!r}, expected {FORMAT!r}")
    version = _get(d, "version", "task", int)
    if version not in SUPPORTED_VERSIONS:
        raise TaskFormatError(f"task file: version {version} is not supported (supported: {SUPPORTED_VERSIONS})")
    name = _get(d, "name", "task", str)
    pd = _get(d, "parameters", "task", dict)
    n_basis = _get(pd, "n_basis", "parameters", int)
    if n_basis < 2:
        raise TaskFormatError(f"parameters.n_basis: must be at least 2, got {n_basis}")
    floats = {}
    for key in ("alpha_z", "alpha_s", "ridge"):
        value = _get(pd, key, "parameters", (int, float))
        if not math.isfinite(value) or value < 0 or (key != "ridge" and value == 0):
            raise TaskFormatError(f"parameters.{key}: must be finite and positive, got {value}")
        floats[key] = float(value)
    params = DMPParameters(n_basis=n_basis, **floats)
    cd = _get(d, "contact", "task", dict)
    mu0 = float(_get(cd, "mu0", "contact", (int, float)))
    window = _get(cd, "window", "contact", int)
    if not math.isfinite(mu0) or mu0 < 0 or window < 1:
        raise TaskFormatError(f"contact: mu0 must be finite and >= 0 and window >= 1, got {mu0}, {window}")
    metadata = d.get("metadata", {})
    if not isinstance(metadata, dict):
        raise TaskFormatError("task.metadata: expected an object")
    raw_phases = _get(d, "phases", "task", list)
    if not raw_phases:
        raise TaskFormatError("task.phases: a task needs at least one phase")
    phases = []
    for i, pd_ in enumerate(raw_phases):
        where = f"phases[{i}]"
        kind = _get(pd_, "type", where, str)
        if kind not in PHASE_TYPES:
            raise TaskFormatError(f"{where}.type: {kind!r} is not one of {PHASE_TYPES}")
        tau = float(_get(pd_, "tau", where, (int, float)))
        if not (math.isfinite(tau) and tau > 0):
            raise TaskFormatError(f"{where}.tau: must be finite and positive, got {tau}")
        prims = {}
        for key, n_dof, n_forcing in (("position", 3, 3), ("orientation", 4, 3), ("frame", 4, 3), ("force", 1, 1)):
            sub = _get(pd_, key, where, dict)
            w = f"{where}.{key}"
            y0 = _array(sub, "y0", w, (n_dof,))
            goal = _array(sub, "goal", w, (n_dof,))
            weights = _array(sub, "weights", w, (n_basis, n_forcing))
            if n_dof == 4:
                prims[key] = QuaternionDMP(weights, _unit(y0, f"{w}.y0"), _unit(goal, f"{w}.goal"), tau, params)
            else:
                prims[key] = DMP(weights, y0, goal, tau, params)
        direction = _array(pd_, "contact_direction", where, (3,))
        norm = np.linalg.norm(direction)
        if norm < 1e-9:
            raise TaskFormatError(f"{where}.contact_direction: must be non-zero")
        rmse = pd_.get("fit_rmse", {})
        if not isinstance(rmse, dict):
            raise TaskFormatError(f"{where}.fit_rmse: expected an object")
        if abs(norm - 1.0) > 1e-12:           # a saved unit vector loads bit for bit
            direction = direction / norm
        phases.append(Phase(_get(pd_, "name", where, str), kind, contact_direction=direction,
                            start_time=float(pd_.get("start_time", 0.0)), end_time=float(pd_.get("end_time", 0.0)),
                            samples=int(pd_.get("samples", 0)), fit_rmse=rmse, **prims))
    return Task(name, phases, params, mu0, window, metadata)


def load_task(path: str | Path) -> Task:
    """Read and validate a task file; TaskFormatError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise TaskFormatError(f"{path}: no such task file")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TaskFormatError(f"{path}: not valid JSON ({exc})") from None
    try:
        return task_from_dict(d)
    except TaskFormatError as exc:
        raise TaskFormatError(f"{path}: {exc}") from None
