"""Plots and markdown of executions (matplotlib, Agg backend: files only).

An execution log is the dict of ExecutionRecorder.arrays() (or the npz the DMP
server writes): times (T,), position and desired_position (T, 3), force and
desired_force (T, 3), frame_z (T, 3), selection_z (T,), phase_type (T,).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

AXES = ("x", "y", "z")


def load_log(path: str | Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def pose_error_norm(log: dict) -> np.ndarray:
    """(T,) m: position error on the position-controlled axes (C's z removed under force control)."""
    err = log["desired_position"] - log["position"]
    z = log["frame_z"]
    force_axis = log["selection_z"] < 0.5
    along = np.sum(err * z, axis=1)
    return np.linalg.norm(err - np.where(force_axis[:, None], along[:, None] * z, 0.0), axis=1)


def plot_runs(runs: dict[str, dict], path: str | Path, title: str = "") -> Path:
    """Pose-error norm and x/y/z forces (desired dashed, actual solid) of several runs."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    for k, (label, log) in enumerate(runs.items()):
        color = f"C{k}"
        t = log["times"]
        axes[0].plot(t, pose_error_norm(log) * 1e3, color=color, label=label)
        for i in range(3):
            axes[i + 1].plot(t, log["force"][:, i], color=color, label=f"{label} actual")
            axes[i + 1].plot(t, log["desired_force"][:, i], color=color, linestyle="--", label=f"{label} desired")
    axes[0].set_ylabel("pose error (mm)")
    for i, name in enumerate(AXES):
        axes[i + 1].set_ylabel(f"F{name} (N)")
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].legend(loc="upper right", fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def metrics_table(rows: dict[str, dict], keys: list[tuple[str, str, float]]) -> str:
    """Markdown table: one column per run; keys are (metric, label, scale)."""
    names = list(rows)
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label, scale in keys:
        cells = []
        for n in names:
            v = rows[n].get(key, float("nan"))
            cells.append("n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v * scale:.3f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
