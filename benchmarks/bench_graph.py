"""Graph benchmark, two parts; asserts nothing.

1. Hold: the four nodes in lockstep (scripts/graph.sh), the controller holding the
   arm.  Prints the controller's callback compute time (p50, p99, from
   /hybrid_controller/state) and the simulator's real-time factor.
2. Execution: sim, controller and DMP server in lockstep execute a slide on sandpaper
   (learned in process) at each setpoint rate given; prints the real-time factor
   during the execution, and the in-process loop's on the same task in the same run.

usage (repository root, after source scripts/env.sh):
    python -m benchmarks.bench_graph [--rates 1000 100] [--skip-hold]
"""
from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(seconds: float = 20.0) -> None:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import SetControlMode

    work = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    env = dict(os.environ, DMP_HFPC_GRAPH_LOGS=str(work / "logs"))
    graph = subprocess.Popen(["bash", str(ROOT / "scripts" / "graph.sh")], cwd=work, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    rclpy.init()
    node = Node("bench_graph")
    rtf, compute = [], []
    node.create_subscription(Float64, "/sim/real_time_factor", lambda m: rtf.append(m.data), 10)
    node.create_subscription(ControllerState, "/hybrid_controller/state", lambda m: compute.append(m.compute_time), 1000)
    client = node.create_client(SetControlMode, "/hybrid_controller/set_mode")
    try:
        client.wait_for_service(timeout_sec=60)
        future = client.call_async(SetControlMode.Request(mode=ControllerState.MODE_HOLD))
        rclpy.spin_until_future_complete(node, future, timeout_sec=20)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        os.killpg(graph.pid, signal.SIGTERM)
        graph.wait(timeout=30)
    c = np.array(compute[200:]) * 1e6
    settled = rtf[2:] or rtf
    print(f"controller callback (hold mode, control law + dynamics + messages): p50 {np.percentile(c, 50):.0f} us, "
          f"p99 {np.percentile(c, 99):.0f} us over {len(c)} ticks")
    print(f"lockstep real-time factor with sim, controller, DMP server and recorder running: median "
          f"{np.median(settled):.2f}x (min {np.min(settled):.2f}, max {np.max(settled):.2f})")


def _call(srv_type, name, request, timeout=600.0):
    from dmp_hfpc_ros.service_cli import call_service
    response = call_service(srv_type, name, request, timeout=timeout, wait=60.0)
    if response is None:
        raise RuntimeError(f"{name} did not answer")
    return response


def execution(rates: list[float]) -> None:
    import rclpy

    from dmp_hfpc.demonstrator import DemoScript
    from dmp_hfpc.experiments.runner import Condition, Runner
    from dmp_hfpc.ft_sensor import SensorNoise
    from dmp_hfpc.simulation import SimSession, execute_task, record_demonstration
    from dmp_hfpc.task import learn_task, save_task
    from dmp_hfpc.task_run import SETTLE_TIME
    from dmp_hfpc.world import SceneConfig
    from dmp_hfpc_msgs.srv import ExecuteTask, ResetScene, SetControlMode

    cfg = SceneConfig(surface="sandpaper")
    task = learn_task("slide", record_demonstration(DemoScript("slide"), cfg, noise=SensorNoise(seed=0))
                      .demonstration(), evaluate=False)
    joints = SimSession(cfg).start_configuration("slide")
    runner = Runner()
    rclpy.init()
    try:
        for rate in rates:
            work = Path(tempfile.mkdtemp(prefix="bench_graph_exec_"))
            save_task(task, work / "tasks" / "slide.json")
            procs = [subprocess.Popen(["bash", str(ROOT / "scripts" / f"{name}.sh"), *extra], cwd=work,
                                      stdout=(work / f"{name}.log").open("w"), stderr=subprocess.STDOUT,
                                      start_new_session=True)
                     for name, extra in (("sim", ["-p", "surface:=sandpaper"]), ("controller", []),
                                         ("dmp_server", ["-p", f"setpoint_rate:={rate}"]))]
            try:
                while not _call(SetControlMode, "/hybrid_controller/set_mode",
                                SetControlMode.Request(mode=1)).success:
                    time.sleep(0.2)
                _call(ResetScene, "/sim/reset_scene", ResetScene.Request(initial_joint_positions=joints.tolist()))
                wall = time.monotonic()
                r = _call(ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name="slide"))
                wall = time.monotonic() - wall
            finally:
                for p in procs:
                    os.killpg(p.pid, signal.SIGTERM)
                for p in procs:
                    p.wait(timeout=30)
            sim = r.metrics.duration + SETTLE_TIME
            start = time.perf_counter()
            outcome = execute_task(SimSession(cfg, SensorNoise(seed=0)), task, Condition("ours").extensions(runner.params),
                                   gains=runner.gains, start_joints=joints, setpoint_rate=rate,
                                   evaluation=runner.evaluation, command_timeout=runner.command_timeout)
            in_process = (outcome.recorder.times[-1] + SETTLE_TIME) / (time.perf_counter() - start)
            print(f"(node logs in {work})")
            print(f"setpoints at {rate:6.0f} Hz: graph execution {r.message!r}: {sim:.2f} s of sim time in "
                  f"{wall:.1f} s of wall, real-time factor {sim / wall:.2f}x; in process {in_process:.2f}x "
                  f"(graph / in process = {sim / wall / in_process:.2f})", flush=True)
    finally:
        rclpy.shutdown()


if __name__ == "__main__":
    import argparse
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_graph")
    parser.add_argument("--rates", type=float, nargs="*", default=[1000.0, 100.0], help="setpoint rates (Hz)")
    parser.add_argument("--skip-hold", action="store_true", help="only the execution part")
    args = parser.parse_args()
    if not args.skip_hold:
        main()
    execution(args.rates)
