"""The DMP server's worker process, where learning and a run's rollout check take their
seconds of CPU away from the 1 kHz loop's process (and its GIL).

`Worker` starts one spawned process at the first call and again after it died, and
ends it with the server; the functions here are what runs in it.
"""
from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from functools import lru_cache

import numpy as np

from dmp_hfpc.execution.plausibility import arm_reach, check_plausible
from dmp_hfpc.learning.demonstration import load_bag
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.primitives.dmp import DMPParameters
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.robot.description import RobotDescription

PARENT_POLL = 0.2              # s between the worker's looks at whether its server still lives
WORKER_START_TIMEOUT = 30.0    # s


def learn_from_bag(bag_path: str, name: str, params: DMPParameters, wrench_topic: str,
                   start_time: float = 0.0, robot: RobotDescription | None = None,
                   allow_ending_in_contact: bool = False, end_time: float = 0.0):
    """Segment the bag's demonstration (from start_time to end_time, s of its stamps; 0:
    its end) on the described arm, learn the task (dmp_hfpc.learning.task.Task;
    allow_ending_in_contact: learn_task's) and check its rollout (ImplausibleTask); in the worker."""
    demo = load_bag(bag_path, wrench_topic=wrench_topic, arm=Arm(robot), start_time=start_time, end_time=end_time)
    task = learn_task(name, demo, params, metadata={"source": bag_path, "start_time": start_time,
                                                    "end_time": end_time},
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


class Worker:
    """One worker process for the server (its CPUs `cpus`, which the worker returns to)."""

    def __init__(self, cpus: set[int], log) -> None:
        self.cpus, self.log = cpus, log
        self._worker: ProcessPoolExecutor | None = None
        self._worker_lock = threading.Lock()

    def warm(self, robot: RobotDescription | None) -> None:
        """Start the worker and wait for its imports (2-3 s), before the services answer
        and before the 1 kHz path spins: an execute's check must fit between its request
        and its start_time, and a composed lockstep loop runs 4x real time.  What the 1 kHz
        subscriptions lose meanwhile is old states (StatePairing hands those out without
        a reading)."""
        try:
            self._start().submit(warm_checks, robot).result(timeout=WORKER_START_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - any failure to start is reported the same way
            self.log.error(f"the worker process did not start within {WORKER_START_TIMEOUT:.0f} s "
                                    f"({type(exc).__name__}: {exc}): learn and execute will fail until it does")

    def _start(self) -> ProcessPoolExecutor:
        with self._worker_lock:
            if self._worker is None:
                self._worker = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                                   initializer=leave_loop_scheduling,
                                                   initargs=(self.cpus, os.getpid()))
            return self._worker

    def run(self, fn, *args):
        """fn(*args) in the worker process (leave_loop_scheduling), started at the first
        call and again after it died; its exceptions are raised here."""
        worker = self._start()
        try:
            return worker.submit(fn, *args).result()
        except BrokenProcessPool:          # raised by submit or result: not fn's own
            with self._worker_lock:
                if self._worker is worker:
                    self._worker = None
            raise OSError("the server's worker process died (killed?); the next request starts a new one") from None
        except RuntimeError:
            if self._worker is not worker:     # stop came first (a shutdown)
                raise OSError("the server's worker process was stopped (shutdown)") from None
            raise

    def stop(self) -> None:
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
