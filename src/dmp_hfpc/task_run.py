"""One execution of a learned task, whoever hosts it: the DMP server node on the ROS
graph, or the in-process loop of the experiments (simulation.execute_task).

A run is a state machine over the states of the arm (one `tick` per control step,
1 kHz of sim time):

    settling --(settle_time held at the start pose; mu_0 measured)--> running
    running  --> done | timeout | safety_stop (told by the host) | error

Each tick takes the state's time (s), the joint positions (7,) rad and the raw
(tared) F/T reading (6,) in sensor axes; the contact wrench is computed here.
Setpoints come at `setpoint_rate` Hz of the states' clock: on a setpoint tick the
executor advances by as many of its steps (1 / setpoint_rate s each) as are due by
then, so a late or missing state never stretches the trajectory, and `tick` returns
the setpoint to send, stamped with this tick, announcing `next_time` for the next.
Between setpoint ticks nothing is computed.  While settling, the
setpoint holds the start pose.

Every tick of the run is logged (execution.ExecutionRecorder) with the setpoint
as the controller evaluates it at that tick (control.command_at); a tick between
setpoints only stores its joints and reading, and the log's kinematics are computed
when it is read (`recorder`).  Times inside
are integers of nanoseconds, so a run computes the same at any absolute time.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from .control import SETPOINT_EVALUATIONS, HybridCommandSet, command_at
from .execution import ExecutionRecorder, command_from_setpoint
from .robot import BaxterArm
from .task import Task
from .task_executor import FORCE_MODES, Extensions, Setpoint, TaskExecutor

SETPOINT_RATE = 250.0           # Hz of sim time (see README, "The schedule"; config/dmp_server.yaml)
SETTLE_TIME = 0.3               # s of holding the start pose before a run (mu_0 calibration)
TIMEOUT_FACTOR = 3.0            # a run stops after this many times the task's duration (plus 1 s)
# How a run ends; "aborted": its host ended it (the controller left hybrid mode, a shutdown).
FINISHED = ("done", "timeout", "safety_stop", "error", "aborted")
SETPOINT_FIELDS = tuple(f.name for f in dataclasses.fields(Setpoint))


def to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds, as a ROS stamp holds them."""
    return int(round(t * 1e9))


class TaskRun:
    """One run of `task`; see the module docstring.  Raises ValueError for bad
    parameters at construction, before anything moves."""

    def __init__(self, task: Task, extensions: Extensions = FORCE_MODES["ours"], frame_mode: str = "learned",
                 tau_scale: float = 1.0, goal_offset: np.ndarray | None = None,
                 setpoint_rate: float = SETPOINT_RATE, timeout_factor: float = TIMEOUT_FACTOR,
                 settle_time: float = SETTLE_TIME, evaluation: str = "extrapolate", arm: BaxterArm | None = None):
        if not (math.isfinite(setpoint_rate) and 0.0 < setpoint_rate <= 1e4):
            raise ValueError(f"setpoint_rate must be in (0, 10000] Hz, got {setpoint_rate}")
        if not (math.isfinite(timeout_factor) and timeout_factor > 0):
            raise ValueError(f"timeout_factor must be positive, got {timeout_factor}")
        if evaluation not in SETPOINT_EVALUATIONS:
            raise ValueError(f"setpoint evaluation must be one of {SETPOINT_EVALUATIONS}, got {evaluation!r}")
        self.period_ns = int(round(1e9 / setpoint_rate))
        self.dt = self.period_ns * 1e-9
        self.task, self.evaluation = task, evaluation
        self._make = lambda position=None, orientation=None: TaskExecutor(
            task, extensions, frame_mode, self.dt, tau_scale, start_position=position,
            start_orientation=orientation, goal_offset=goal_offset)
        self._make()                                  # validates every parameter now
        self.limit = timeout_factor * tau_scale * sum(p.tau for p in task.phases) + 1.0
        self.settle_ns = to_ns(settle_time)
        self.arm = arm or BaxterArm()
        self._recorder = ExecutionRecorder()
        # Ticks logged but not yet computed (see recorder), one list per field, and each
        # setpoint as a row of plain values (_row, made in _send): a tuple per tick, or a
        # Setpoint and its command kept per setpoint, would be objects for the garbage
        # collector to scan in the loop (a row of floats, strings and arrays it stops tracking).
        self._pending: dict[str, list] = {k: [] for k in ("elapsed", "t_ns", "q", "reading", "row", "cmd_ns")}
        self._row: tuple | None = None
        self.executor: TaskExecutor | None = None
        self.status, self.message = "settling", ""
        self.free_space: list[float] = []             # |F| (N) while settling
        self._start_ns = self._run_ns = self._next_ns = 0
        self._steps = 0
        self._sp: Setpoint | None = None
        self._cmd: HybridCommandSet | None = None
        self._cmd_ns = 0

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    @property
    def next_time(self) -> float | None:
        """s: when the next setpoint is due, or None when none will come."""
        return None if self.finished or self.executor is None else self._next_ns * 1e-9

    def stop(self, status: str, message: str) -> None:
        """End the run from outside (the controller's safety stop, an error of the host)."""
        if status not in FINISHED:
            raise ValueError(f"a run ends as one of {FINISHED}, got {status!r}")
        if not self.finished:
            self.status, self.message = status, message

    def tick(self, t: float, q: np.ndarray, reading: np.ndarray) -> Setpoint | None:
        """One state: time t (s), joints q (7,) rad, F/T reading (6,) sensor axes.
        Returns the setpoint to send now (stamped t), or None; `command` is then the
        control law's form of it."""
        if self.finished:
            return None
        if not np.all(np.isfinite(reading)):
            self.stop("error", "the F/T sensor sent NaN or inf: run aborted")
            return None
        t_ns = to_ns(t)
        if self.status == "running" and t_ns < self._next_ns:
            self._log(t_ns, q, reading)        # a tick between setpoints computes nothing else
            return None
        arm = self.arm
        arm.place(q)
        wrench = arm.contact_wrench(reading)
        tool = arm.tool_pose()
        if self.executor is None:
            # The task starts from where the arm is: a DMP generalises its start.
            quat = pin.Quaternion(tool.rotation)
            self.executor = self._make(tool.translation.copy(), np.array([quat.w, quat.x, quat.y, quat.z]))
            self._start_ns = self._next_ns = t_ns
        if self.status == "settling":
            self.free_space.append(float(np.linalg.norm(wrench[:3])))
            if t_ns - self._start_ns < self.settle_ns:
                if t_ns < self._next_ns:
                    return None
                self._next_ns += self.period_ns * (1 + (t_ns - self._next_ns) // self.period_ns)
                return self._send(self.executor.current_setpoint(), t_ns)
            self.executor.calibrate_noise(self.free_space)
            self.status, self._run_ns, self._next_ns = "running", t_ns, t_ns
        sp = None
        if t_ns >= self._next_ns:
            due = (t_ns - self._run_ns) // self.period_ns + 1 - self._steps
            force = wrench[:3]
            for _ in range(due):
                sp = self.executor.step(force)
            self._steps += due
            self._next_ns = self._run_ns + self._steps * self.period_ns
            self._send(sp, t_ns)
        self._log(t_ns, q, reading)
        return sp

    def _log(self, t_ns: int, q: np.ndarray, reading: np.ndarray) -> None:
        """Log the tick (its kinematics are computed when the log is read: `recorder`)
        and end the run when the task is done or the time is up."""
        elapsed = (t_ns - self._run_ns) * 1e-9
        for key, value in (("elapsed", elapsed), ("t_ns", t_ns), ("q", np.array(q, float)),
                           ("reading", np.array(reading, float)), ("row", self._row), ("cmd_ns", self._cmd_ns)):
            self._pending[key].append(value)
        if self._sp.done:
            self.status = "done"
            self.message = f"finished {len(self.task.phases)} phase(s) in {elapsed:.2f} s"
        elif elapsed > self.limit:
            self.status = "timeout"
            self.message = (f"stopped after {self.limit:.1f} s of sim time in phase {self._sp.phase_name!r} "
                            "(no contact reached?)")

    @property
    def recorder(self) -> ExecutionRecorder:
        """The log of every running tick so far (execution.ExecutionRecorder): the tool
        pose and contact wrench from each tick's joints and reading, and the setpoint as
        the controller evaluated it there.  Computed here, when read, so that the 1 kHz
        ticks between setpoints do no kinematics."""
        arm = self.arm
        row = sp = cmd = None
        for elapsed, t_ns, q, reading, this_row, cmd_ns in zip(*self._pending.values()):
            if this_row is not row:
                row = this_row
                sp = Setpoint(*row[0])
                cmd = HybridCommandSet(pin.SE3(row[1][1], row[1][0]), row[1][2], row[1][3])
            arm.place(q)
            tool = arm.tool_pose()
            desired = command_at(cmd, (t_ns - cmd_ns) * 1e-9, self.evaluation)
            self._recorder.add(elapsed, tool.translation, tool.rotation, arm.contact_wrench(reading), sp, desired.pose)
        for column in self._pending.values():
            column.clear()
        return self._recorder

    @property
    def command(self) -> HybridCommandSet | None:
        """The last setpoint `tick` returned, as the control law takes it (base frame)."""
        return self._cmd

    def _send(self, sp: Setpoint, t_ns: int) -> Setpoint:
        self._sp, self._cmd, self._cmd_ns = sp, command_from_setpoint(sp), t_ns
        pose = self._cmd.pose
        # What the log needs: the setpoint's fields, and the command's pose, twist and accel.
        self._row = (tuple(getattr(sp, name) for name in SETPOINT_FIELDS),
                     (pose.translation.copy(), pose.rotation.copy(), self._cmd.twist, self._cmd.accel))
        return sp
