"""The in-process experiment runner: real-time factor of whole trials, and where a
1 kHz tick's time goes (state, kinematics, wrench, executor, command, control law,
recording, physics).  Prints figures; asserts nothing.

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_runner
"""
from __future__ import annotations

import time
from collections import defaultdict

from dmp_hfpc.cdmp import matrix_from_quat
from dmp_hfpc.control import HybridController
from dmp_hfpc.execution import ExecutionRecorder, command_from_setpoint
from dmp_hfpc.experiments.catalogue import EXPERIMENTS
from dmp_hfpc.experiments.runner import Condition, Runner
from dmp_hfpc.simulation import SimSession, contact_wrench_from_state, start_configuration
from dmp_hfpc.task_executor import TaskExecutor


def tick_breakdown(runner: Runner, ticks: int = 3000) -> dict[str, float]:
    setup = EXPERIMENTS["slide"].setups["plastic"]
    task, _ = runner.learned(setup)
    session = SimSession(setup.exec_scene)
    arm = session.arm
    first = task.phases[0]
    q0 = start_configuration(arm, first.position.y0, matrix_from_quat(first.orientation.q0))
    session.reset(joint_positions=q0)
    ctl = HybridController(arm, runner.gains, posture=q0)
    ex = TaskExecutor(task, Condition("ours").extensions(runner.params))
    rec = ExecutionRecorder()
    spent: dict[str, float] = defaultdict(float)
    clock = time.perf_counter
    for _ in range(ticks):
        t0 = clock()
        st = session.state()
        t1 = clock()
        arm.update(st.positions, st.velocities)
        t2 = clock()
        wrench = contact_wrench_from_state(arm, st, False)
        t3 = clock()
        sp = ex.step(wrench[:3])
        t4 = clock()
        cmd = command_from_setpoint(sp)
        t5 = clock()
        out = ctl.compute(st.positions, st.velocities, cmd, wrench, update=False)
        t6 = clock()
        tool = arm.tool_pose()
        rec.add(st.time, tool.translation, tool.rotation, wrench, sp)
        t7 = clock()
        session.step(out.tau)
        t8 = clock()
        for name, a, b in (("state", t0, t1), ("kinematics", t1, t2), ("wrench", t2, t3), ("executor", t3, t4),
                           ("command", t4, t5), ("control law", t5, t6), ("recording", t6, t7),
                           ("physics", t7, t8)):
            spent[name] += b - a
    return {k: v / ticks * 1e6 for k, v in spent.items()}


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
    parts = tick_breakdown(runner)
    total = sum(parts.values())
    print(f"one tick: {total:.0f} us (RTF {1e3 / total:.1f}x):",
          ", ".join(f"{k} {v:.0f} us ({v / total:.0%})" for k, v in parts.items()))


if __name__ == "__main__":
    main()
