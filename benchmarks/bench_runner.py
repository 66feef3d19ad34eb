"""The in-process experiment runner: real-time factor of whole trials, and where a
1 kHz tick's time goes (state, the run, kinematics, wrench, supervisor and control
law, physics), timed inside simulation.execute_task.  Prints figures; asserts nothing.

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_runner
"""
from __future__ import annotations

import time
from collections import defaultdict

from dmp_hfpc import simulation, supervisor, task_run
from dmp_hfpc.experiments.catalogue import EXPERIMENTS
from dmp_hfpc.experiments.runner import Runner
from dmp_hfpc.robot import BaxterArm

# The loop's parts as simulation.execute_task calls them, timed in place (no copy of the loop).
PARTS = {"state": (simulation.SimSession, "state"), "run (DMP server's share)": (task_run.TaskRun, "tick"),
         "wrench": (BaxterArm, "contact_wrench"), "kinematics (place)": (BaxterArm, "place"),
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


def main() -> None:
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


if __name__ == "__main__":
    main()
