"""The in-process experiment runner: real-time factor of whole trials, and where a
1 kHz tick's time goes (state, the run, kinematics, wrench, supervisor and control
law, physics), timed inside loop.session.execute_task.  Prints figures; asserts nothing.

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_runner [--workers N]
(--workers: also a sweep's wall time serial and in N processes)
"""
from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict

from dmp_hfpc.control import supervisor
from dmp_hfpc.execution import run as task_run
from dmp_hfpc.loop import session as simulation
from dmp_hfpc.experiments.catalogue import EXPERIMENTS
from dmp_hfpc.experiments.runner import Runner
from dmp_hfpc.experiments.sweep import run_experiments
from dmp_hfpc.robot.arm import Arm

# The loop's parts as simulation.execute_task calls them, timed in place (no copy of the loop).
PARTS = {"state": (simulation.SimSession, "state"), "run (DMP server's share)": (task_run.TaskRun, "tick"),
         "wrench": (Arm, "contact_wrench"), "kinematics (place)": (Arm, "place"),
         "supervisor: update, wrench, law": (supervisor.ControlSupervisor, "tick_sensed"),
         "physics": (simulation.SimSession, "step")}


def tick_breakdown(runner: Runner) -> tuple[dict[str, float], int]:
    """us per tick of each part over one slide on plastic, and the ticks."""
    spent: dict[str, float] = defaultdict(float)
    originals = {name: getattr(cls, attr) for name, (cls, attr) in PARTS.items()}

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t0
        return wrapper
    for name, (cls, attr) in PARTS.items():
        setattr(cls, attr, timed(name, originals[name]))
    try:
        result = runner.run(EXPERIMENTS["slide"].setups["plastic"], EXPERIMENTS["slide"].conditions[0])
    finally:
        for name, (cls, attr) in PARTS.items():
            setattr(cls, attr, originals[name])
    ticks = len(result.log["times"])
    # place and contact_wrench are called by both the run and the host: report them apart.
    return {k: v / ticks * 1e6 for k, v in spent.items()}, ticks


def sweep_speedup(workers: int) -> None:
    """The high table's nine conditions, seeds 0-2, serial and in `workers` processes:
    wall times in one run and their ratio (the processes' start and imports included)."""
    experiments = [EXPERIMENTS["high_table"]]
    walls = {}
    for n in (1, workers):
        runner = Runner()
        for setup in experiments[0].setups.values():
            runner.learned(setup)               # learning is not the sweep's to time
        t0 = time.perf_counter()
        sweeps = run_experiments(experiments, seeds=3, runner=runner, workers=n, progress=False)
        walls[n] = time.perf_counter() - t0
        print(f"sweep of {len(sweeps[0].trials)} trials with {n} worker(s): {walls[n]:.1f} s wall")
    print(f"speed-up with {workers} workers: {walls[1] / walls[workers]:.2f}x on {os.cpu_count()} cores")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=0,
                        help="also time a sweep serial against this many worker processes")
    args = parser.parse_args()
    runner = Runner()
    for name, setup, cond in (("slide", "sandpaper", "learned"), ("high_table", "table_0.80", "ours tau=4"),
                              ("bowl", "bowl", "learned")):
        exp = EXPERIMENTS[name]
        condition = next(c for c in exp.conditions if c.label == cond)
        runner.learned(exp.setups[setup])
        result = runner.run(exp.setups[setup], condition)
        print(f"{name}/{setup}/{cond}: {result.sim_time:.1f} s simulated in {result.wall_time:.1f} s wall: "
              f"real-time factor {result.real_time_factor:.1f}x ({result.status})")
    parts, ticks = tick_breakdown(runner)
    print(f"one tick of the slide on plastic ({ticks} ticks), us (the run's share includes its own "
          "kinematics and wrench, which are also counted on their lines):")
    for k, v in parts.items():
        print(f"  {k:28s} {v:7.1f}")
    if args.workers > 1:
        sweep_speedup(args.workers)


if __name__ == "__main__":
    main()
