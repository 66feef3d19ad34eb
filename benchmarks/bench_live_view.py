"""What the live view costs the composed 1 kHz loop in lockstep: the real-time factor
(sim time over wall time) of the loop holding the arm, without the view and with it,
in one run, and the view's CPU time per simulated second.  Asserts nothing.

With the view subscribed, the loop publishes /joint_states every step (1 kHz) and the
controller's state every state_decimation steps; without a subscriber it publishes
neither (dmp_hfpc_bringup/loop.py).

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_live_view [--seconds 10]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from benchmarks.bench_graph import cpu_seconds

ROOT = Path(__file__).resolve().parents[1]


def _sim_clock(node, seconds_of_wall: float) -> tuple[float, float]:
    """(sim seconds, wall seconds) the /clock advanced over about seconds_of_wall."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    latest = {}
    sub = node.create_subscription(Clock, "/clock", lambda m: latest.__setitem__(
        "t", m.clock.sec + m.clock.nanosec * 1e-9), 10)
    try:
        while "t" not in latest:
            rclpy.spin_once(node, timeout_sec=0.05)
        t0, w0 = latest["t"], time.monotonic()
        while time.monotonic() - w0 < seconds_of_wall:
            rclpy.spin_once(node, timeout_sec=0.05)
        return latest["t"] - t0, time.monotonic() - w0
    finally:
        node.destroy_subscription(sub)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds per measurement")
    args = parser.parse_args()
    import rclpy
    from rclpy.node import Node
    os.environ.setdefault("ROS_DOMAIN_ID", "142")
    rclpy.init()
    node = Node("bench_live_view")
    work = Path(tempfile.mkdtemp(prefix="bench_live_view_"))
    loop = subprocess.Popen(["bash", str(ROOT / "scripts" / "loop.sh")], cwd=work, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)
    view = None
    try:
        _sim_clock(node, 3.0)                                  # start-up: the worker, the first states
        sim, wall = _sim_clock(node, args.seconds)
        print(f"without the view: real-time factor {sim / wall:.2f} ({sim:.1f} s of sim in {wall:.1f} s)")
        view = subprocess.Popen(["bash", str(ROOT / "scripts" / "viz.sh"), "-p", "port:=0"], cwd=work,
                                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
        _sim_clock(node, 5.0)                                  # the view's start and subscriptions
        cpu0 = cpu_seconds(view.pid) + sum(cpu_seconds(int(p)) for p in _children(view.pid))
        with_sim, with_wall = _sim_clock(node, args.seconds)
        cpu = cpu_seconds(view.pid) + sum(cpu_seconds(int(p)) for p in _children(view.pid)) - cpu0
        print(f"with the view:    real-time factor {with_sim / with_wall:.2f} ({with_sim:.1f} s of sim in "
              f"{with_wall:.1f} s); the view's CPU {cpu / with_sim:.3f} s per s of sim")
        print(f"ratio (with / without): {(with_sim / with_wall) / (sim / wall):.2f}")
    finally:
        for proc in (view, loop):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=20)
        node.destroy_node()
        rclpy.shutdown()


def _children(pid: int) -> list[str]:
    """Every descendant's pid (ros2 run starts the node as a child)."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return out + [c for p in out for c in _children(int(p))]


if __name__ == "__main__":
    main()
