"""The task file: a learned Task as versioned JSON, and back.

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

import json
import math
import re
from pathlib import Path

import numpy as np

from dmp_hfpc.learning.contact import PHASE_TYPES
from dmp_hfpc.learning.task import Phase, Task
from dmp_hfpc.primitives.cdmp import QuaternionDMP
from dmp_hfpc.primitives.dmp import DMP, DMPParameters

FORMAT = "dmp_hfpc.task"         # the files' own name for the format, the same since the first one was written
VERSION = 1
SUPPORTED_VERSIONS = (1,)
QUAT_NORM_TOLERANCE = 1e-6


class TaskFormatError(ValueError):
    """A task file that is not a valid dmp_hfpc task."""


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
