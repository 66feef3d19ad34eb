"""Simulator benchmarks: the MuJoCo step alone, the world step with the sphere's
contact and sensor, the lockstep loop through ROS with a trivial controller
(real-time factor), and realtime-mode timing.  Prints figures; asserts nothing.

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_sim
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from dmp_hfpc.loop.session import SimSession
from dmp_hfpc.sim.world import World

HELPERS = Path(__file__).resolve().parents[1] / "tests" / "graph" / "helpers"


def per_call_us(fn, n=5000):
    for _ in range(200):
        fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def in_process() -> None:
    w = World()
    step_alone = per_call_us(lambda: mujoco.mj_step(w.model, w.data))
    w = World()
    tau = np.zeros(7)
    world_step = per_call_us(lambda: w.step(tau))
    s = SimSession()
    s.reset(start_pose="straight_down")
    session_step = per_call_us(lambda: (s.state(), s.step(s.safe_hold(2.0))))
    print(f"MuJoCo mj_step alone: {step_alone:.1f} us")
    print(f"World.step (contact model, wrist wrench, mj_step2/mj_step1): {world_step:.1f} us")
    print(f"SimSession state + safe hold + step (sensor pipeline, filter): {session_step:.1f} us "
          f"-> {1e6 / session_step:.0f} steps/s without ROS")


def through_ros(mode: str, seconds: float = 15.0) -> None:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64, Float64MultiArray
    procs = [subprocess.Popen(["ros2", "run", "dmp_hfpc_sim", "sim_bridge", "--ros-args", "-p", f"mode:={mode}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    if mode == "lockstep":
        procs.append(subprocess.Popen([sys.executable, str(HELPERS / "hold_controller.py")],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    rclpy.init()
    node = Node("bench_sim")
    rtf, timing = [], []
    node.create_subscription(Float64, "/sim/real_time_factor", lambda m: rtf.append(m.data), 10)
    node.create_subscription(Float64MultiArray, "/sim/timing", lambda m: timing.append(list(m.data)), 10)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()
    for p in procs:
        p.terminate()
        p.wait()
    settled = rtf[3:] or rtf
    if mode == "lockstep":
        print(f"lockstep through ROS with a trivial controller (2 processes): real-time factor "
              f"median {np.median(settled):.2f}x (min {np.min(settled):.2f}, max {np.max(settled):.2f}; target >= 1.0)")
    if timing:
        p50, p99, mx, missed = np.array(timing).mean(axis=0)
        print(f"{mode} step period: p50 {p50 * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us, max {mx * 1e6:.0f} us, "
              f"{missed:.0f} missed deadlines (> 1.5 ms) per 10,000 steps")


if __name__ == "__main__":
    in_process()
    through_ros("lockstep")
    through_ros("realtime")
