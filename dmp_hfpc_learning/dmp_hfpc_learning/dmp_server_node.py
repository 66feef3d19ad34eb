"""DMP trajectory / constraint-frame server: learns tasks from bags and executes them.

Services (/dmp_server/...): learn (LearnTask), execute (ExecuteTask), list_tasks (ListTasks).
Action: /dmp_server/execute_task (dmp_hfpc_msgs/action/ExecuteTask), the primary way to
execute: feedback at FEEDBACK_PERIOD s of wall time (TaskRun.progress), and cancel, which
ends the run and holds the arm where it is.  The execute service is the same execution
without them, answering when it ends.  One run at a time: a second goal or request is
answered at once, refused, with the reason in its message.
While executing it hosts a dmp_hfpc.execution.run.TaskRun: each arm state with the
F/T reading of the same step (`state_input`, as the controller's: /arm_state, or
/joint_states paired with `wrench_topic`) is one tick of the run, and on the run's
setpoint ticks (`setpoint_rate` Hz of sim time) it publishes a HybridCommand (stamped
with the state, announcing the next, carrying the run's id) on the run's own topic
(dmp_hfpc_ros.command_gate.command_topic), from which alone the controller takes it,
and, when something subscribes there (a recorder, a view), on /hybrid_controller/command.  It switches the controller to hybrid mode for the run (at the request's
start_time, if given) and to hold afterwards; the controller's safety stop, or
the controller leaving hybrid mode, ends the run.

Threads: the 1 kHz path (subscriptions, publisher, the controller client) is one
node on an EventsExecutor in the main thread; the services are a second node on
a multi-threaded executor, so that `execute` can wait for its run to end while
other requests are answered.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import secrets
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from pathlib import Path

import numpy as np
from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dmp_hfpc.learning.contact import BREAKING_CONTACT
from dmp_hfpc.learning.demonstration import load_bag
from dmp_hfpc.parameters import ParameterSpec
from dmp_hfpc.primitives.dmp import DMP_PARAMETERS, DMPParameters
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.robot.description import RobotDescription
from dmp_hfpc.control.supervisor import MODE_NAMES
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.learning.task_file import load_task, save_task, task_file
from dmp_hfpc.execution.executor import (EXTENSION_NAMES, EXTENSION_PARAMETERS, Extensions, configured_extensions,
                                         tau_scale_for)
from dmp_hfpc.execution.plausibility import arm_reach, check_plausible
from dmp_hfpc.execution.run import SETPOINT_RATE, Handoff, TIMEOUT_FACTOR, RunProgress, TaskRun, write_log
from dmp_hfpc_msgs.action import ExecuteTask as ExecuteTaskAction
from dmp_hfpc_msgs.msg import ControllerState, ExecutionMetrics, HybridCommand, PhaseInfo
from dmp_hfpc_msgs.srv import ExecuteTask, LearnTask, ListTasks, SetControlMode
from dmp_hfpc_ros.command_gate import COMMAND_TOPIC, command_topic
from dmp_hfpc_ros.conversions import PHASE_TYPE_CODES, fill_command, stamp_from_ns, stamp_from_seconds
from dmp_hfpc_ros.liveliness import LEASE, announcing
from dmp_hfpc_ros.parameters import declare_parameters
from dmp_hfpc_ros.pairing import STATE_INPUTS
from dmp_hfpc_ros.robot_parameter import declare_robot
from dmp_hfpc_ros.service_guard import Answers
from dmp_hfpc_ros.spinning import STOP_POLL, init, running, spin_events
from dmp_hfpc_ros.workspace import follow_support_surface

from dmp_hfpc_learning.topic_inputs import InProcessSeam, ServerTopics


def learn_from_bag(bag_path: str, name: str, params: DMPParameters, wrench_topic: str,
                   start_time: float = 0.0, robot: RobotDescription | None = None,
                   allow_ending_in_contact: bool = False):
    """Segment the bag's demonstration (from start_time, s of its stamps) on the described
    arm, learn the task (dmp_hfpc.learning.task.Task; allow_ending_in_contact: learn_task's) and
    check its rollout (ImplausibleTask); in the worker."""
    demo = load_bag(bag_path, wrench_topic=wrench_topic, arm=Arm(robot), start_time=start_time)
    task = learn_task(name, demo, params, metadata={"source": bag_path, "start_time": start_time},
                      allow_ending_in_contact=allow_ending_in_contact)
    check_plausible(task, reach=arm_reach(robot))
    return task


@lru_cache(maxsize=None)
def _worker_arm(robot: RobotDescription | None) -> Arm:
    return Arm(robot)


def warm_checks(robot: RobotDescription | None) -> None:
    """Build what check_task needs (the arm model, its reach) once, when the worker starts:
    an execute's check must fit between its request and its start_time."""
    _worker_arm(robot)
    arm_reach(robot)


def check_task(task, tau_scale: float, name: str, robot: RobotDescription | None = None,
               q: np.ndarray | None = None, goal_offset: np.ndarray | None = None, support=None) -> None:
    """check_plausible of a run from the arm at joints q (nq,) (None: the demonstrated
    start), with goal_offset (3,) m, base, within the described arm's reach and the
    workspace box about `support` (the support surface's corners, or None); in the worker."""
    start = None
    if q is not None:
        arm = _worker_arm(robot)
        arm.place(np.asarray(q, float))
        start = arm.base_p_tool.copy()
    check_plausible(task, tau_scale, name, start=start, goal_offset=goal_offset, reach=arm_reach(robot),
                    support=support)


PARENT_POLL = 0.2        # s between the worker's looks at whether its server still lives
MATCH_TIMEOUT = 10.0     # s of wall time an execute waits for the controller's command subscription


def new_run_id() -> int:
    """A run id (HybridCommand.run_id) no other run has: 63 random bits, never 0."""
    return secrets.randbits(63) + 1


def leave_loop_scheduling(cpus: set[int], parent: int) -> None:
    """The worker's start: learning and a task's rollout check take seconds and tenths
    of a second of CPU, which in the composed loop's process would hold the GIL that the
    1 kHz loop needs.  The worker leaves the loop's scheduling (dmp_hfpc_ros.scheduling),
    which it inherits: the normal scheduler, the CPUs the server started with, and a
    lower priority, so that the loop keeps its core.  It dies with the server (pid
    `parent`), however that ends: see die_with_parent."""
    die_with_parent(parent)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.sched_setaffinity(0, cpus)
    os.nice(10)


def die_with_parent(parent: int) -> None:
    """End this process when `parent` ends, a SIGKILL included: a daemon thread sees us
    reparented (another parent pid) within PARENT_POLL.  (The kernel's parent-death
    signal would fire when the thread that started us ends, not the process.)  With the
    worker gone, multiprocessing's resource tracker, which waits for its last user,
    exits too."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(1)
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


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
    """A TaskRun hosted here: it starts at the first state at or after start (s, sim)."""

    task_run: TaskRun
    done: threading.Event
    start: float = 0.0
    hybrid_seen: bool = False
    first_tick: float | None = None   # s, sim: the stamp of the first state the run ticked
    pub: object = None                # its setpoints' publisher, on its own topic (None in process)


# The node's parameters (config/dmp_server.yaml), declared once: its own, the contact terms', the DMPs'.
PARAMETERS = (
    ParameterSpec("task_dir", "tasks", "where learned tasks are kept (tasks/<name>.json)"),
    ParameterSpec("log_dir", "logs", "where each run's log (.npz) is written"),
    ParameterSpec("state_input", STATE_INPUTS[0], "the 1 kHz input: /arm_state, or /joint_states with wrench_topic",
                  choices=STATE_INPUTS),
    ParameterSpec("wrench_topic", "/ft_sensor/wrench", "the F/T reading's topic (state_input joint_states)"),
    ParameterSpec("timeout_factor", TIMEOUT_FACTOR, "a run stops after this many times the task's duration (plus 1 s)",
                  1e-3, 1000.0),
    ParameterSpec("setpoint_rate", SETPOINT_RATE, "Hz of sim time: setpoints per second of a run", 1.0, 1000.0),
    *EXTENSION_PARAMETERS,
    *DMP_PARAMETERS,
)

class DmpServer(Node):
    """The 1 kHz half: ticks the active run and publishes its setpoints."""

    def __init__(self) -> None:
        """Each state comes by tick_state, which returns the new setpoint for the controller,
        and the controller's mode by controller_mode: composed, from the simulator's loop
        (dmp_hfpc.loop.tick.TickOrder); separate, from the topics ServerTopics subscribes
        to (main), which also publishes each run's setpoints."""
        super().__init__("dmp_server")
        declare_parameters(self, PARAMETERS)
        self.cpus = os.sched_getaffinity(0)      # before a composed loop pins the process
        self.task_dir = Path(str(self.get_parameter("task_dir").value))
        self.log_dir = Path(str(self.get_parameter("log_dir").value))
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        # With a liveliness lease: execute clients learn that this node left.
        self.pub = self.create_publisher(HybridCommand, COMMAND_TOPIC, announcing(qos))
        self.seam = InProcessSeam()               # setpoint topics and the controller's watch (ServerTopics)
        self.mode_client = self.create_client(SetControlMode, "/hybrid_controller/set_mode")
        self.lock = threading.Lock()
        self.run: Run | None = None
        # The runs' arm model, built once: parsing the URDF holds the GIL ~13 ms, a stall
        # of the composed 1 kHz loop if it were done at each execute.
        self.robot = declare_robot(self)
        self.arm = Arm(self.robot)
        self.latest_time = 0.0                    # s, the newest state's stamp
        self._latest_q = None                     # the newest state's joints (nq,), None: lacking the arm's
        self.support = None                       # the support surface's corners (3,), (3,), base, m; None: unknown
        follow_support_surface(self, lambda lower, upper, _: setattr(self, "support", (lower, upper)))
        self._msg = HybridCommand()

    def param(self, name: str):
        return self.get_parameter(name).value

    def extensions(self, mode: str, halting: list[str]) -> Extensions:
        return configured_extensions(mode, {n: self.param(n) for n in EXTENSION_NAMES}, halting)

    def set_mode(self, mode: int, start_time: float = 0.0, wait: float = 5.0, run_id: int = 0) -> tuple[bool, str]:
        """Ask the controller for a mode (from start_time, s of sim time), taking from now
        the commands of run_id (0 in a mode other than hybrid: none); safe to call from
        the services thread."""
        if self.seam.controller_gone():
            return False, f"the hybrid controller left the graph (no liveliness for {LEASE:.1f} s)"
        if not self.mode_client.wait_for_service(timeout_sec=wait):
            return False, "the hybrid controller's set_mode service is not available"
        done = threading.Event()
        future = self.mode_client.call_async(SetControlMode.Request(mode=mode, start_time=start_time, run_id=run_id))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(wait):
            return False, "the hybrid controller did not answer set_mode"
        result = future.result()
        return bool(result.success), result.message

    # -- 1 kHz path -------------------------------------------------------------------------------

    def controller_mode(self, mode: int, safety_reason: str) -> None:
        """The controller's mode (ControllerState.MODE_*): a safety stop, or leaving
        hybrid mode once in it, ends the run."""
        run = self.run
        if run is None or run.task_run.finished:
            return
        if mode == ControllerState.MODE_SAFETY_STOP:
            self._finish(run, "safety_stop", f"controller safety stop: {safety_reason}")
        elif mode == ControllerState.MODE_HYBRID:
            run.hybrid_seen = True
        elif run.hybrid_seen:
            self._finish(run, "aborted", f"aborted: the controller left hybrid mode for "
                                         f"{MODE_NAMES.get(mode, mode)} during the run (set_mode)")

    def controller_left(self) -> None:
        run = self.run
        if run is not None and not run.task_run.finished:
            self._finish(run, "aborted", f"aborted: the hybrid controller left the graph (no liveliness for "
                                         f"{LEASE:.1f} s: its process died?)")

    def tick_state(self, t_ns: int, q: np.ndarray | None, reading: np.ndarray | None) -> Handoff | None:
        """The state stamped t_ns (ns): joints q (nq,) in the robot's joint order (None: the
        state lacks the arm's joints), the raw F/T reading (6,), sensor axes (None: none
        yet); the run's new setpoint for the controller, or None."""
        self.latest_time = t_ns * 1e-9
        self._latest_q = q
        run = self.run
        if run is None or run.task_run.finished or self.latest_time < run.start:
            return None
        if q is None:
            self._finish(run, "error", f"joint states lack the arm's joints {list(self.robot.joints)}")
            return None
        return None if reading is None else self._tick(run, t_ns, q, reading)

    def latest_q(self) -> np.ndarray | None:
        """The newest state's joints (nq,) rad in the robot's order, or None before one (or
        when it lacks the robot's joints)."""
        return None if self._latest_q is None else self._latest_q.copy()

    def _tick(self, run: Run, stamp: int, q: np.ndarray, reading: np.ndarray) -> Handoff | None:
        """One tick of the run for the state stamped `stamp` (ns); its new setpoint (the
        command, its stamp, the next one's, s) or None."""
        if run.first_tick is None:
            run.first_tick = stamp * 1e-9
        task_run = run.task_run
        sp = task_run.tick(self.latest_time, q, reading)
        handoff = None
        if sp is not None:
            nxt = task_run.next_time
            handoff = task_run.command, self.latest_time, nxt
            observed = self.pub.get_subscription_count()
            if run.pub is not None or observed:
                fill_command(self._msg, stamp_from_ns(stamp), sp)
                self._msg.next_stamp = stamp_from_seconds(nxt) if nxt is not None else stamp_from_seconds(0.0)
                if run.pub is not None:
                    run.pub.publish(self._msg)
                if observed:                       # recorders and views
                    self.pub.publish(self._msg)
        if task_run.finished:
            run.done.set()
        return handoff

    def _finish(self, run: Run, status: str, message: str) -> None:
        run.task_run.stop(status, message)
        run.done.set()


WORKER_START_TIMEOUT = 30.0    # s
FEEDBACK_PERIOD = 0.1          # s of wall time between an execute action's feedback messages
REFUSED = "refused"            # the result's status of a goal that never ran
CANCELLED = "aborted: cancelled by the client"
ANSWER_LINGER = 0.2          # s a shutdown waits, after an aborted run's answer was sent, for DDS to deliver it


class DmpServices(Node):
    """The services half (own thread): learn, execute, list_tasks."""

    def __init__(self, server: DmpServer) -> None:
        # Not on sim time: with use_sim_time the node would take every /clock message
        # (1 kHz) on this thread's executor, which kept it at 100 % CPU and starved the
        # 1 kHz path of the GIL.  Nothing here reads the node's clock.
        super().__init__("dmp_server_services", parameter_overrides=[Parameter("use_sim_time", value=False)])
        self.server = server
        # Reentrant, on a multi-threaded executor: while one execute waits for its run,
        # a second execute (refused) or a list_tasks is still answered.
        group = ReentrantCallbackGroup()
        self.answers = Answers()
        self.answers.serve(self, LearnTask, "/dmp_server/learn", self._on_learn, callback_group=group)
        self.answers.serve(self, ExecuteTask, "/dmp_server/execute", self._on_execute, callback_group=group)
        self.execute_action = ActionServer(self, ExecuteTaskAction, "/dmp_server/execute_task", self._on_execute_goal,
                                           cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=group)
        self.answers.serve(self, ListTasks, "/dmp_server/list_tasks", self._on_list, callback_group=group)
        self._worker: ProcessPoolExecutor | None = None
        self._worker_lock = threading.Lock()
        self._plausible: set[tuple] = set()      # check_task's arguments (the file's version) found plausible

    def warm_worker(self) -> None:
        """Start the worker and wait for its imports (2-3 s), before the services answer
        and before the 1 kHz path spins: an execute's check must fit between its request
        and its start_time, and a composed lockstep loop runs 4x real time.  What the 1 kHz
        subscriptions lose meanwhile is old states (StatePairing hands those out without
        a reading)."""
        try:
            self._start_worker().submit(warm_checks, self.server.robot).result(timeout=WORKER_START_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - any failure to start is reported the same way
            self.get_logger().error(f"the worker process did not start within {WORKER_START_TIMEOUT:.0f} s "
                                    f"({type(exc).__name__}: {exc}): learn and execute will fail until it does")

    def _start_worker(self) -> ProcessPoolExecutor:
        with self._worker_lock:
            if self._worker is None:
                self._worker = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                                   initializer=leave_loop_scheduling,
                                                   initargs=(self.server.cpus, os.getpid()))
            return self._worker

    def check_run(self, path: Path, task, tau_scale: float, name: str, q, offset: np.ndarray) -> None:
        """check_task in the worker, once per version of the task file, tau, offset, start
        (joints to 1 mrad) and support surface."""
        info = path.stat()
        support = None if self.server.support is None else tuple(map(tuple, self.server.support))
        key = (str(path), info.st_mtime_ns, info.st_size, tau_scale, tuple(offset),
               None if q is None else tuple(np.round(q, 3)), support)
        if key not in self._plausible:
            self.run_in_worker(check_task, task, tau_scale, name, self.server.robot, q, offset, self.server.support)
            self._plausible.add(key)

    def run_in_worker(self, fn, *args):
        """fn(*args) in the worker process (leave_loop_scheduling), started at the first
        call and again after it died; its exceptions are raised here."""
        worker = self._start_worker()
        try:
            return worker.submit(fn, *args).result()
        except BrokenProcessPool:          # raised by submit or result: not fn's own
            with self._worker_lock:
                if self._worker is worker:
                    self._worker = None
            raise OSError("the server's worker process died (killed?); the next request starts a new one") from None
        except RuntimeError:
            if self._worker is not worker:     # stop_worker came first (a shutdown)
                raise OSError("the server's worker process was stopped (shutdown)") from None
            raise

    def stop_worker(self) -> None:
        """End the worker process (a learn already running ends with it), then shut the
        pool down, cancelling what waits for it.  Terminated, not left to exit: its
        interpreter's teardown takes seconds on busy cores.  The shutdown waits for the
        pool's manager thread, so that no thread still writes to its wake-up pipe at exit."""
        with self._worker_lock:
            if self._worker is not None:
                for child in multiprocessing.active_children():      # the worker is our only child
                    child.terminate()
                self._worker.shutdown(wait=True, cancel_futures=True)
                self._worker = None

    def _task_path(self, name: str) -> Path:
        return task_file(self.server.task_dir, name)

    def _on_learn(self, request: LearnTask.Request, response: LearnTask.Response):
        s = self.server
        try:
            path = self._task_path(request.task_name)
            if path.exists() and not request.overwrite:
                raise ValueError(f"a task named {request.task_name!r} exists ({path}): ask to overwrite it "
                                 "(LearnTask.overwrite, learn --overwrite) or choose another name")
            params = DMPParameters(alpha_z=float(s.param("alpha_z")), n_basis=int(s.param("n_basis")))
            task = self.run_in_worker(learn_from_bag, request.bag_path, request.task_name, params,
                                      str(s.param("wrench_topic")), float(request.start_time), s.robot,
                                      bool(request.allow_ending_in_contact))
            save_task(task, path)
        except (ValueError, OSError) as exc:       # BagError and TaskFormatError are ValueErrors
            response.success, response.message = False, f"learn failed: {exc}"
            return response
        response.success = True
        response.task_path = str(path)
        response.phases = phase_infos(task)
        response.message = (f"learned {request.task_name!r}: " + ", ".join(
            f"{p.type} {p.tau:.2f} s" for p in task.phases) + f" -> {path}")
        if task.phases[-1].type != BREAKING_CONTACT:
            response.message += " (it ends in contact, as asked: a run of it ends with the tool pressing)"
        if recovered := task.metadata.get("recovered"):
            response.message += f"; the bag was {recovered}"
        s.get_logger().info(response.message)
        return response

    def _on_list(self, request: ListTasks.Request, response: ListTasks.Response):
        names, sources, bad = [], [], []
        for path in sorted(self.server.task_dir.glob("*.json")):
            try:
                task_file(self.server.task_dir, path.stem)     # what execute can name
                task = load_task(path)
            except ValueError as exc:                         # TaskFormatError is a ValueError
                bad.append(f"{path.name}: {exc}")
                continue
            names.append(path.stem)                           # the library's key, as execute takes it
            sources.append(str(task.metadata.get("source", "")))
        response.success, response.task_names, response.source_bags = True, names, sources
        response.message = f"{len(names)} task(s) in {self.server.task_dir}" + (
            f"; {len(bad)} file(s) not loadable: " + "; ".join(bad) if bad else "")
        return response

    def _on_execute(self, request: ExecuteTask.Request, response: ExecuteTask.Response):
        self._execute(request, response)
        return response

    def _on_execute_goal(self, goal_handle):
        """The execute action: the service's execution with feedback and cancel; owed
        (self.answers) until its result goes, so that a shutdown sends it."""
        with self.answers.owing():
            return self._run_goal(goal_handle)

    def _run_goal(self, goal_handle):
        result = ExecuteTaskAction.Result()

        def feedback(p: RunProgress) -> None:
            goal_handle.publish_feedback(ExecuteTaskAction.Feedback(
                stamp=stamp_from_seconds(p.time), status=p.status, phase_index=p.phase_index,
                phase_count=p.phase_count, phase_name=p.phase_name, phase_type=p.phase_type, phase_s=p.phase_s,
                force=p.force, desired_force=p.desired_force, selection_z=p.selection_z,
                position_error=p.position_error))
        try:
            result.status = self._execute(goal_handle.request, result, feedback,
                                          lambda: goal_handle.is_cancel_requested)
        except Exception as exc:  # noqa: BLE001 - as guarded() does for the services
            self.get_logger().error(f"execute_task failed:\n{traceback.format_exc()}")
            result.success, result.status = False, "error"
            result.message = f"internal error in execute_task: {type(exc).__name__}: {exc}"
        if goal_handle.is_cancel_requested and result.message.startswith(CANCELLED):
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _execute(self, request, response, feedback=None, cancelled=None) -> str:
        """Run the task a request or goal names (ExecuteTask's fields) and fill response
        (success, message, metrics, log_path); feedback(RunProgress) is called every
        FEEDBACK_PERIOD s while it runs, and cancelled() asked as often (True ends the run,
        aborted, and the arm is held).  Returns the run's status, or REFUSED."""
        s = self.server
        with s.lock:
            if s.run is not None:
                response.success, response.message = False, (
                    "refused: another execute is running; wait for it to answer")
                return REFUSED
            try:
                path = self._task_path(request.task_name)
                if not path.is_file():
                    raise ValueError(f"unknown task {request.task_name!r}: learn it first "
                                     f"(known: {[p.stem for p in sorted(s.task_dir.glob('*.json'))]})")
                task = load_task(path)
                tau_scale = tau_scale_for(task, float(request.tau))
                offset = np.array([request.goal_offset.x, request.goal_offset.y, request.goal_offset.z])
                # The run's rollout, from where the arm is, with its offset, before anything moves.
                self.check_run(path, task, tau_scale, request.task_name, s.latest_q(), offset)
                ext = s.extensions(request.force_mode, list(request.halting_dimensions))
                task_run = TaskRun(task, ext, request.frame_mode or "learned", tau_scale, offset,
                                   float(s.param("setpoint_rate")), float(s.param("timeout_factor")), arm=s.arm)
                start = float(request.start_time)
                if start > 0 and start <= s.latest_time:
                    raise ValueError(f"start_time {start:.3f} s has passed (the simulator is at "
                                     f"{s.latest_time:.3f} s)")
            except (ValueError, OSError) as exc:          # ImplausibleTask is a ValueError
                response.success, response.message = False, f"execute refused: {exc}"
                return REFUSED
            run_id = new_run_id()                   # the controller takes only this run's commands
            s._msg.run_id = run_id
            # It ticks once the controller takes its commands.
            run = Run(task_run, threading.Event(), math.inf, pub=s.seam.run_publisher(run_id))
            s.run = run
        limit = task_run.limit
        try:
            # The run's id first (the arm held; the controller subscribes to the run's
            # topic), its subscription matched, then its ticks, then hybrid mode: the
            # first hybrid tick waits for a setpoint, which the run has sent by then.
            ok, message = s.set_mode(ControllerState.MODE_HOLD, run_id=run_id)
            if ok and not s.seam.setpoints_matched(run.pub, MATCH_TIMEOUT):
                response.success, response.message = False, (
                    f"execute refused: the hybrid controller did not subscribe to {command_topic(run_id)} (waited "
                    f"{MATCH_TIMEOUT:.0f} s)")
                return REFUSED
            if ok:
                run.start = max(start, 0.0)
                ok, message = s.set_mode(ControllerState.MODE_HYBRID, run.start, run_id=run_id)
            if not ok:
                response.success, response.message = False, f"execute refused: {message}"
                return REFUSED
            # Sim time can run slower than wall time; allow a generous wall budget.
            budget = time.monotonic() + max(60.0, 20.0 * limit)
            while not run.done.wait(timeout=FEEDBACK_PERIOD):
                if cancelled is not None and cancelled():
                    s._finish(run, "aborted", CANCELLED)
                elif time.monotonic() > budget:
                    s._finish(run, "timeout", "no joint states arrived: is the simulator running?")
                elif feedback is not None and (progress := task_run.progress()) is not None:
                    feedback(progress)
            if running() and not s.seam.controller_gone():   # at shutdown it may be gone already
                s.set_mode(ControllerState.MODE_HOLD)      # run id 0 in hold: commands of none taken
            response.success = task_run.status == "done"
            response.message = task_run.message
            if len(log := task_run.log()) >= 2:
                self._report_log(request.task_name, task_run.status, log, response)
            said = task_run.message if task_run.message.startswith(task_run.status) else (
                f"{task_run.status}: {task_run.message}")
            s.get_logger().info(f"execute {request.task_name!r}: {said}")
            return task_run.status
        finally:
            with s.lock:
                s.run = None

    def _report_log(self, name: str, status: str, log, response) -> None:
        """Replay the run's log, save it and fill the response's metrics, in the worker
        process: in this one the replay's half second of Python would starve the
        composed 1 kHz loop of the GIL (it measured a 0.5 s step)."""
        path = self.server.log_dir / f"{name}_{datetime.now().strftime('%Y%m%d_%H%M%S_%f')}.npz"
        try:
            # At shutdown the worker is going and the loop has stopped: replay here.
            robot = self.server.robot
            m = (self.run_in_worker(write_log, log, status, path, robot) if running()
                 else write_log(log, status, path, robot))
        except (OSError, ValueError) as exc:
            response.message += f" (its log and metrics were not computed: {exc})"
            return
        response.metrics = ExecutionMetrics(
            position_error_rms=m["pose_error_rms"], position_error_max=m["pose_error_max"],
            orientation_error_rms=m["orientation_error_rms"], orientation_error_max=m["orientation_error_max"],
            force_error_rms=np.nan_to_num(m["force_error_rms"], nan=-1.0),
            peak_impact_force=m["peak_impact_force"],
            steady_state_force_error=np.nan_to_num(m["steady_state_force_error"], nan=-1.0),
            contact_losses=m["contact_losses"], safety_stop=status == "safety_stop", duration=m["duration"])
        response.log_path = str(path)


def start_services(server: DmpServer):
    """Serve the server's services on their own thread (a multi-threaded executor);
    returns the function that stops them (it ends a running execute first)."""
    services = DmpServices(server)
    services.warm_worker()
    service_executor = MultiThreadedExecutor(num_threads=3)
    service_executor.add_node(services)

    def spin_services() -> None:
        while running():
            service_executor.spin_once(timeout_sec=STOP_POLL)
    thread = threading.Thread(target=spin_services, daemon=True)
    thread.start()

    def stop_services() -> None:
        run = server.run
        if run is not None:
            server._finish(run, "aborted", "aborted: shutdown")
        services.stop_worker()
        # The aborted execute answers (its log saved, its metrics) before the service goes.
        if owed := services.answers.wait_sent(timeout=1.0):
            services.get_logger().error(f"shutdown: {owed} request(s) still unanswered after 1 s (a learn "
                                        "running?): their callers get no answer")
        thread.join(timeout=1.0)
        if run is not None and not owed:
            # An action's result goes out in a task the executor runs after the goal's
            # callback returned; and sent is not delivered: a reliable response still
            # unacknowledged goes with its writer.  Spin for both.
            end = time.monotonic() + ANSWER_LINGER
            while time.monotonic() < end:
                service_executor.spin_once(timeout_sec=0.02)
        service_executor.shutdown(timeout_sec=0.0)
        services.execute_action.destroy()
        services.destroy_node()
    return stop_services


def main(args: list[str] | None = None) -> None:
    init(args)
    server = DmpServer()
    ServerTopics(server, str(server.param("state_input")), str(server.param("wrench_topic")))
    spin_events(server, on_exit=start_services(server))


if __name__ == "__main__":
    main()
