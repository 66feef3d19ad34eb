"""The 1 kHz processes' CPU affinity and priority, by parameter (Linux).

Parameters (each node that hosts a 1 kHz loop declares them; the defaults change
nothing, and none needs root):
- `cpu_affinity` (int list): the CPUs the process may run on (os.sched_setaffinity);
  unset leaves it as it is.
- `nice` (int, -20..19): the process's niceness (os.setpriority); 0 leaves it.  A
  value under the current one needs CAP_SYS_NICE (or root).
- `realtime_priority` (int, 0..99): SCHED_FIFO at that priority
  (os.sched_setscheduler); 0 leaves the normal scheduler.  Needs CAP_SYS_NICE or an
  rtprio limit (ulimit -r).

A request the OS refuses is an error at start, with what it needs; the process does
not run on without what was asked.
"""
from __future__ import annotations

import os

from rclpy.parameter import Parameter


def declare_scheduling(node) -> None:
    node.declare_parameter("cpu_affinity", Parameter.Type.INTEGER_ARRAY)     # unset: leave it
    node.declare_parameter("nice", 0)
    node.declare_parameter("realtime_priority", 0)


def apply_scheduling(node) -> str:
    """Apply the node's scheduling parameters to this process; returns what was done
    ("" for nothing).  ValueError for a value out of range or one the OS refused."""
    cpus = [int(c) for c in node.get_parameter_or("cpu_affinity", Parameter("cpu_affinity", value=[])).value]
    nice = int(node.get_parameter("nice").value)
    priority = int(node.get_parameter("realtime_priority").value)
    done = []
    if cpus:
        available = os.sched_getaffinity(0)
        if not set(cpus) <= available:
            raise ValueError(f"cpu_affinity {cpus}: this machine's CPUs are {sorted(available)}")
        os.sched_setaffinity(0, cpus)
        done.append(f"CPUs {cpus}")
    if not -20 <= nice <= 19:
        raise ValueError(f"nice must be in -20..19, got {nice}")
    if nice:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
        except PermissionError as exc:
            raise ValueError(f"nice {nice} refused ({exc}): lowering the niceness needs CAP_SYS_NICE") from exc
        done.append(f"nice {nice:+d}")
    if not 0 <= priority <= 99:
        raise ValueError(f"realtime_priority must be in 0..99, got {priority}")
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError as exc:
            raise ValueError(f"realtime_priority {priority} refused ({exc}): SCHED_FIFO needs CAP_SYS_NICE "
                             "or an rtprio limit (ulimit -r)") from exc
        done.append(f"SCHED_FIFO priority {priority}")
    return ", ".join(done)
