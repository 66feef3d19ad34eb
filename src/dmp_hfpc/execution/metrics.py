"""Executing a learned task: the task executor's setpoints through the hybrid
control law, and the log and metrics of a run.  ROS-free: the server node and
the in-process experiment runner both use it.

`ExecutionRecorder` collects per-tick samples; `metrics` turns them into the
figures the ExecuteTask service answers with.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from dmp_hfpc.control.law import HybridCommandSet
from dmp_hfpc.execution.executor import Setpoint

# A contact phase's last STEADY_WINDOW seconds define its steady-state force error.
STEADY_WINDOW = 0.5
CONTACT_FORCE = 0.5       # N, |F| above which a sample counts as in contact for the metrics
IMPACT_WINDOW = 0.5       # s after the first contact in which the peak is the impact force


def _matrix(q: tuple) -> np.ndarray:
    """Rotation (3, 3) of a unit quaternion (w, x, y, z); per tick, where scipy's
    Rotation costs ~40 us a call and Pinocchio's ~2 us."""
    w, x, y, z = q
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def command_from_values(position, orientation, twist, accel, frame, selection, wrench,
                        ies_beta: float) -> HybridCommandSet:
    """The control law's setpoint from plain values, base frame: position (3,) m,
    orientation and frame (4,) (w, x, y, z), twist and accel (6,), selection (6,) in C,
    wrench (6,).  The one conversion both hosts use, so that they compute alike."""
    return HybridCommandSet(
        pose=pin.SE3(_matrix(orientation), np.array(position, dtype=float)),
        twist=np.array(twist, dtype=float), accel=np.array(accel, dtype=float), frame=_matrix(frame),
        selection=np.array(selection, dtype=float), wrench=np.array(wrench, dtype=float), ies_beta=ies_beta)


def command_from_setpoint(sp: Setpoint) -> HybridCommandSet:
    """The control law's setpoint (base frame) from the executor's."""
    return command_from_values(sp.position, sp.orientation, sp.linear_velocity + sp.angular_velocity,
                               sp.linear_acceleration + sp.angular_acceleration, sp.frame, sp.selection,
                               sp.wrench, sp.ies_beta)


# An execution log's columns, per tick: shape and dtype.
LOG_COLUMNS = {"times": ((), float), "position": ((3,), float), "desired_position": ((3,), float),
               "rotation": ((3, 3), float), "rotation_error": ((), float), "force": ((3,), float),
               "desired_force": ((3,), float), "frame": ((3, 3), float), "frame_z": ((3,), float),
               "selection_z": ((), float), "phase": ((), np.int64), "phase_type": ((), str)}


class ExecutionRecorder:
    """An execution log, per tick (n ticks): times (n,) s; actual and desired tool
    position (n, 3) m; tool rotation base_R_tool (n, 3, 3) and the rotation error
    (n,) rad; actual and desired force (n, 3) N, base, tool on environment; C as
    base_R_C (n, 3, 3) and its z (n, 3); S_z (n,); phase index and type (n,).
    Filled by blocks of ticks (`extend`); each column reads as one array."""

    def __init__(self) -> None:
        self._blocks: dict[str, list[np.ndarray]] = {name: [] for name in LOG_COLUMNS}
        self._arrays: dict[str, np.ndarray] | None = None

    def extend(self, times: np.ndarray, position: np.ndarray, rotation: np.ndarray, force: np.ndarray,
               desired_position: np.ndarray, desired_rotation: np.ndarray, desired_force: np.ndarray,
               frame: np.ndarray, selection_z: np.ndarray, phase: np.ndarray, phase_type: np.ndarray) -> None:
        """n ticks: the tool's position (n, 3) m and base_R_tool (n, 3, 3), the contact
        force (n, 3) N; the pose the controller was given at each tick (the setpoint
        evaluated there: position (n, 3), rotation (n, 3, 3)), the desired force (n, 3) N
        and base_R_C (n, 3, 3) of the setpoint; S_z (n,) and the phase (n,), index and type."""
        frame = np.asarray(frame, dtype=float)
        # |log3(R_d R^T)|, the angle of the rotation error.
        error = Rotation.from_matrix(np.asarray(desired_rotation) @ np.swapaxes(rotation, 1, 2)).magnitude() \
            if len(times) else np.zeros(0)
        block = {"times": times, "position": position, "desired_position": desired_position, "rotation": rotation,
                 "rotation_error": error, "force": force, "desired_force": desired_force, "frame": frame,
                 "frame_z": frame[:, :, 2], "selection_z": selection_z, "phase": phase, "phase_type": phase_type}
        n = len(times)
        for name, (shape, dtype) in LOG_COLUMNS.items():
            column = np.array(block[name], dtype=dtype)
            if column.shape[1:] != shape or len(column) != n:
                raise ValueError(f"{name}: expected ({n}, {shape}), got {column.shape}")
            self._blocks[name].append(column)
        self._arrays = None

    def arrays(self) -> dict[str, np.ndarray]:
        """Every column, (n, ...) each; the arrays are shared: copy them to change them."""
        if self._arrays is None:
            self._arrays = {name: np.concatenate(blocks) if blocks else np.empty((0, *shape), dtype)
                            for (name, blocks), (shape, dtype) in zip(self._blocks.items(), LOG_COLUMNS.values())}
            self._blocks = {name: [array] for name, array in self._arrays.items()}
        return self._arrays

    def __len__(self) -> int:
        return sum(len(b) for b in self._blocks["times"])

    @property
    def times(self) -> np.ndarray:
        return self.arrays()["times"]


def position_errors(error: np.ndarray, frame_z: np.ndarray, selection_z: np.ndarray) -> np.ndarray:
    """(n,) m: |p_d - p| on the position-controlled axes, for errors p_d - p (n, 3), C's
    z (n, 3) and S_z (n,), base: the component along C's z left out where S_z < 0.5
    (force control there)."""
    along = np.sum(error * frame_z, axis=1)
    on_position_axes = error - np.where((selection_z < 0.5)[:, None], along[:, None] * frame_z, 0.0)
    return np.linalg.norm(on_position_axes, axis=1)


def metrics(rec: ExecutionRecorder) -> dict[str, float]:
    """Pose error RMS and max (m; the position error on the position-controlled axes,
    i.e. with its component along C's z removed where S_z < 1), orientation error
    RMS and max (rad), force error RMS along C's z while in contact (N), peak
    contact force and peak impact force (N, within IMPACT_WINDOW of the first
    contact), contact losses during in-contact phases, steady-state force error
    (N, mean over the last STEADY_WINDOW s of the in-contact phase), duration (s)."""
    a = rec.arrays()
    if len(a["times"]) < 2:
        raise ValueError("nothing was executed")
    z = a["frame_z"]
    force_axis = a["selection_z"] < 0.5
    pos_norm = position_errors(a["desired_position"] - a["position"], z, a["selection_z"])
    f_act = np.sum(a["force"] * z, axis=1)
    f_des = np.sum(a["desired_force"] * z, axis=1)
    magnitude = np.linalg.norm(a["force"], axis=1)
    contact = force_axis & (magnitude > CONTACT_FORCE)
    f_err = (f_des - f_act)[contact]
    steady = np.nan
    in_contact = np.flatnonzero(a["phase_type"] == "in_contact")
    if len(in_contact):
        t_end = a["times"][in_contact[-1]]
        window = in_contact[a["times"][in_contact] >= t_end - STEADY_WINDOW]
        steady = float(np.mean(np.abs(f_des[window] - f_act[window])))
    touching = magnitude > CONTACT_FORCE
    first = int(np.argmax(touching)) if touching.any() else None
    impact = 0.0
    if first is not None:
        window = a["times"] <= a["times"][first] + IMPACT_WINDOW
        impact = float(magnitude[first:][window[first:]].max())
    in_phase = a["phase_type"] == "in_contact"
    lost = np.flatnonzero(in_phase[1:] & touching[:-1] & ~touching[1:])
    return {
        "pose_error_rms": float(np.sqrt(np.mean(pos_norm ** 2))),
        "pose_error_max": float(pos_norm.max()),
        "orientation_error_rms": float(np.sqrt(np.mean(a["rotation_error"] ** 2))),
        "orientation_error_max": float(np.max(a["rotation_error"])),
        "peak_impact_force": impact,
        "contact_losses": int(len(lost)),
        "force_error_rms": float(np.sqrt(np.mean(f_err ** 2))) if len(f_err) else float("nan"),
        "peak_force": float(magnitude.max()),
        "steady_state_force_error": steady,
        "duration": float(a["times"][-1] - a["times"][0]),
    }
