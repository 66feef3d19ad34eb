"""DMP trajectory / constraint-frame server: learns tasks from bags and executes them.

Services (/dmp_server/...): learn (LearnTask), execute (ExecuteTask), list_tasks (ListTasks).
While executing it publishes /hybrid_controller/command (HybridCommand) once per
/joint_states message (1 kHz of sim time), stepping dmp_hfpc.task_executor with the
contact wrench from /ft_sensor/wrench, and switches the controller to hybrid
mode for the run and to hold afterwards.

Threads: the 1 kHz path (subscriptions, publisher, the controller client) is one
node on an EventsExecutor in the main thread; the services are a second node on
a multi-threaded executor, so that `execute` can wait for its run to end while
other requests are answered.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import pinocchio as pin
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from dmp_hfpc.demonstration import load_bag
from dmp_hfpc.dmp import DMPParameters
from dmp_hfpc.execution import ExecutionRecorder, metrics
from dmp_hfpc.ft_sensor import contact_wrench
from dmp_hfpc.robot import ARM_JOINTS, BaxterArm
from dmp_hfpc.task import TaskFormatError, learn_task, load_task, save_task
from dmp_hfpc.task_executor import (EXTENSION_PARAMETERS, SETTLE_TIME, Extensions, TaskExecutor,
                                    configured_extensions)
from dmp_hfpc_msgs.msg import ControllerState, ExecutionMetrics, HybridCommand, PhaseInfo
from dmp_hfpc_msgs.srv import ExecuteTask, LearnTask, ListTasks, SetControlMode
from dmp_hfpc_ros.conversions import PHASE_TYPE_CODES, fill_command, stamp_ns, wrench_values
from dmp_hfpc_ros.service_guard import guarded
from dmp_hfpc_ros.spinning import spin_events

def phase_infos(task) -> list[PhaseInfo]:
    out = []
    for p in task.phases:
        info = PhaseInfo(name=p.name, type=PHASE_TYPE_CODES[p.type], start_time=p.start_time, end_time=p.end_time,
                         samples=p.samples)
        for key in ("position_rmse", "orientation_rmse", "frame_rmse", "force_rmse"):
            setattr(info, key, float(p.fit_rmse.get(key, 0.0)))
        out.append(info)
    return out


@dataclass
class Run:
    make_executor: object              # (start position (3,), orientation (4,) w,x,y,z) -> TaskExecutor
    recorder: ExecutionRecorder
    done: threading.Event
    limit: float                       # s of sim time
    t0: float | None = None
    executor: TaskExecutor | None = None
    settle: list | None = None         # |F| (N) while holding the start pose before the run
    status: str = "running"
    message: str = ""


class DmpServer(Node):
    """The 1 kHz half: streams setpoints while a run is active."""

    def __init__(self) -> None:
        super().__init__("dmp_server")
        self.declare_parameter("task_dir", "tasks")
        self.declare_parameter("log_dir", "logs")
        self.declare_parameter("wrench_topic", "/ft_sensor/wrench")
        self.declare_parameter("timeout_factor", 3.0)
        for name, value in (("alpha_f", 10.0), ("alpha_c", 5.0), ("alpha_nc", 5.0), ("epsilon", 0.0005),
                            ("pi_ies_beta", 0.001), ("n_basis", 50), ("alpha_z", 25.0)):
            self.declare_parameter(name, value)
        self.declare_parameter("halting_dimensions", ["z"])
        self.task_dir = Path(str(self.get_parameter("task_dir").value))
        self.log_dir = Path(str(self.get_parameter("log_dir").value))
        self.arm = BaxterArm()
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(HybridCommand, "/hybrid_controller/command", qos)
        self.create_subscription(JointState, "/joint_states", self._on_state, qos)
        self.create_subscription(WrenchStamped, str(self.get_parameter("wrench_topic").value), self._on_wrench, qos)
        self.create_subscription(ControllerState, "/hybrid_controller/state", self._on_controller, qos)
        self.mode_client = self.create_client(SetControlMode, "/hybrid_controller/set_mode")
        self.lock = threading.Lock()
        self.run: Run | None = None
        self._reading = np.zeros(6)
        self._index = None
        self._msg = HybridCommand()

    def param(self, name: str):
        return self.get_parameter(name).value

    def extensions(self, mode: str, halting: list[str]) -> Extensions:
        return configured_extensions(mode, {n: self.param(n) for n in EXTENSION_PARAMETERS}, halting)

    def set_mode(self, mode: int, wait: float = 5.0) -> tuple[bool, str]:
        """Ask the controller for a mode; safe to call from the services thread."""
        if not self.mode_client.wait_for_service(timeout_sec=wait):
            return False, "the hybrid controller's set_mode service is not available"
        done = threading.Event()
        future = self.mode_client.call_async(SetControlMode.Request(mode=mode))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(wait):
            return False, "the hybrid controller did not answer set_mode"
        result = future.result()
        return bool(result.success), result.message

    # -- 1 kHz path -------------------------------------------------------------------------------

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._reading = wrench_values(msg.wrench)

    def _on_controller(self, msg: ControllerState) -> None:
        run = self.run
        if run is not None and msg.mode == ControllerState.MODE_SAFETY_STOP and run.status == "running":
            self._finish(run, "safety_stop", f"controller safety stop: {msg.safety_reason}")

    def _on_state(self, msg: JointState) -> None:
        run = self.run
        if run is None or run.status != "running":
            return
        if self._index is None:
            try:
                self._index = [list(msg.name).index(n) for n in ARM_JOINTS]
            except ValueError:
                self._finish(run, "error", "joint states lack the right-arm joints")
                return
        q = np.array(msg.position)[self._index]
        t = stamp_ns(msg.header.stamp) * 1e-9
        run.t0 = t if run.t0 is None else run.t0
        pin.forwardKinematics(self.arm.model, self.arm.data, q)
        pin.updateFramePlacements(self.arm.model, self.arm.data)
        sensor_R = self.arm.data.oMf[self.arm.sensor_frame].rotation
        if not np.all(np.isfinite(self._reading)):
            self._finish(run, "error", "the F/T sensor sent NaN or inf: run aborted, controller set to hold")
            return
        wrench = contact_wrench(self._reading, sensor_R, self.arm.tool.mass_below_sensor,
                                self.arm.tool.com_below_sensor)
        tool = self.arm.data.oMf[self.arm.tool_frame]
        if run.executor is None:
            # The task starts from where the arm is: a DMP generalises its start.
            quat = pin.Quaternion(tool.rotation)
            run.executor = run.make_executor(tool.translation.copy(), np.array([quat.w, quat.x, quat.y, quat.z]))
        if run.settle is not None:
            run.settle.append(float(np.linalg.norm(wrench[:3])))
            self._publish(msg.header.stamp, run.executor.current_setpoint())
            if t - run.t0 >= SETTLE_TIME:
                run.executor.calibrate_noise(run.settle)
                run.settle, run.t0 = None, t
            return
        sp = run.executor.step(wrench[:3])
        run.recorder.add(t - run.t0, tool.translation, tool.rotation, wrench, sp)
        self._publish(msg.header.stamp, sp)
        if sp.done:
            self._finish(run, "done", f"finished {len(run.executor.task.phases)} phase(s) in {t - run.t0:.2f} s")
        elif t - run.t0 > run.limit:
            self._finish(run, "timeout", f"stopped after {run.limit:.1f} s of sim time in phase "
                         f"{sp.phase_name!r} (no contact reached?)")

    def _publish(self, stamp, sp) -> None:
        self.pub.publish(fill_command(self._msg, stamp, sp))

    def _finish(self, run: Run, status: str, message: str) -> None:
        run.status, run.message = status, message
        run.done.set()


class DmpServices(Node):
    """The services half (own thread): learn, execute, list_tasks."""

    def __init__(self, server: DmpServer) -> None:
        super().__init__("dmp_server_services")
        self.server = server
        # Reentrant, on a multi-threaded executor: while one execute waits for its run,
        # a second execute (refused) or a list_tasks is still answered.
        group = ReentrantCallbackGroup()
        self.create_service(LearnTask, "/dmp_server/learn", guarded(self, self._on_learn), callback_group=group)
        self.create_service(ExecuteTask, "/dmp_server/execute", guarded(self, self._on_execute), callback_group=group)
        self.create_service(ListTasks, "/dmp_server/list_tasks", guarded(self, self._on_list), callback_group=group)

    def _task_path(self, name: str) -> Path:
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"bad task name {name!r}: use letters, digits, '_' or '-'")
        return self.server.task_dir / f"{name}.json"

    def _on_learn(self, request: LearnTask.Request, response: LearnTask.Response):
        s = self.server
        try:
            path = self._task_path(request.task_name)
            demo = load_bag(request.bag_path, wrench_topic=str(s.param("wrench_topic")), arm=s.arm)
            params = DMPParameters(alpha_z=float(s.param("alpha_z")), n_basis=int(s.param("n_basis")))
            task = learn_task(request.task_name, demo, params, metadata={"source": request.bag_path})
            save_task(task, path)
        except (ValueError, OSError) as exc:       # BagError and TaskFormatError are ValueErrors
            response.success, response.message = False, f"learn failed: {exc}"
            return response
        response.success = True
        response.task_path = str(path)
        response.phases = phase_infos(task)
        response.message = (f"learned {request.task_name!r}: " + ", ".join(
            f"{p.type} {p.tau:.2f} s" for p in task.phases) + f" -> {path}")
        s.get_logger().info(response.message)
        return response

    def _on_list(self, request: ListTasks.Request, response: ListTasks.Response):
        names, sources = [], []
        for path in sorted(self.server.task_dir.glob("*.json")):
            try:
                task = load_task(path)
            except TaskFormatError:
                continue
            names.append(task.name)
            sources.append(str(task.metadata.get("source", "")))
        response.success, response.task_names, response.source_bags = True, names, sources
        response.message = f"{len(names)} task(s) in {self.server.task_dir}"
        return response

    def _on_execute(self, request: ExecuteTask.Request, response: ExecuteTask.Response):
        s = self.server
        with s.lock:
            if s.run is not None:
                response.success, response.message = False, (
                    "refused: another execute is running; wait for it to answer")
                return response
            try:
                path = self._task_path(request.task_name)
                if not path.is_file():
                    raise ValueError(f"unknown task {request.task_name!r}: learn it first "
                                     f"(known: {[p.stem for p in sorted(s.task_dir.glob('*.json'))]})")
                task = load_task(path)
                tau_scale = 1.0
                if request.tau > 0:
                    tau_scale = request.tau / task.phases[0].tau
                offset = np.array([request.goal_offset.x, request.goal_offset.y, request.goal_offset.z])
                ext = s.extensions(request.force_mode, list(request.halting_dimensions))
                frame_mode = request.frame_mode or "learned"
                TaskExecutor(task, ext, frame_mode, 1e-3, tau_scale, goal_offset=offset)   # validates now

                def make_executor(position, orientation, task=task, ext=ext, frame_mode=frame_mode,
                                  tau_scale=tau_scale, offset=offset):
                    return TaskExecutor(task, ext, frame_mode, 1e-3, tau_scale, start_position=position,
                                        start_orientation=orientation, goal_offset=offset)
            except ValueError as exc:
                response.success, response.message = False, f"execute refused: {exc}"
                return response
            limit = float(s.param("timeout_factor")) * tau_scale * sum(p.tau for p in task.phases) + 1.0
            run = Run(make_executor, ExecutionRecorder(), threading.Event(), limit, settle=[])
            s.run = run
        try:
            ok, message = s.set_mode(ControllerState.MODE_HYBRID)
            if not ok:
                response.success, response.message = False, f"execute refused: {message}"
                return response
            # Sim time can run slower than wall time; allow a generous wall budget.
            if not run.done.wait(timeout=max(60.0, 20.0 * limit)):
                s._finish(run, "timeout", "no joint states arrived: is the simulator running?")
            s.set_mode(ControllerState.MODE_HOLD)
            response.success = run.status == "done"
            response.message = run.message
            if len(run.recorder.times) >= 2:
                response.metrics = self._metrics(run)
                response.log_path = str(self._save_log(request.task_name, run))
            s.get_logger().info(f"execute {request.task_name!r}: {run.status}: {run.message}")
            return response
        finally:
            with s.lock:
                s.run = None

    def _metrics(self, run: Run) -> ExecutionMetrics:
        m = metrics(run.recorder)
        out = ExecutionMetrics(
            position_error_rms=m["pose_error_rms"], position_error_max=m["pose_error_max"],
            orientation_error_rms=m["orientation_error_rms"], orientation_error_max=m["orientation_error_max"],
            force_error_rms=np.nan_to_num(m["force_error_rms"], nan=-1.0),
            peak_impact_force=m["peak_impact_force"],
            steady_state_force_error=np.nan_to_num(m["steady_state_force_error"], nan=-1.0),
            contact_losses=m["contact_losses"], safety_stop=run.status == "safety_stop", duration=m["duration"])
        return out

    def _save_log(self, name: str, run: Run) -> Path:
        d = self.server.log_dir
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}_{datetime.now().strftime('%Y%m%d_%H%M%S_%f')}.npz"
        np.savez_compressed(path, status=run.status, **run.recorder.arrays())
        return path


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    server = DmpServer()
    services = DmpServices(server)
    service_executor = MultiThreadedExecutor(num_threads=3)
    service_executor.add_node(services)
    threading.Thread(target=service_executor.spin, daemon=True).start()
    try:
        spin_events(server)
    finally:
        run = server.run
        if run is not None:
            server._finish(run, "error", "server shutting down")


if __name__ == "__main__":
    main()
