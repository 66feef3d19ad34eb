"""Graph benchmark: the four nodes in lockstep (scripts/graph.sh), the controller
holding the arm in hybrid-capable hold mode.  Prints the controller's callback
compute time (p50, p99, from /hybrid_controller/state) and the simulator's
real-time factor with all four nodes running.  Asserts nothing.

usage (repository root, after source scripts/env.sh): python -m benchmarks.bench_graph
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


if __name__ == "__main__":
    main()
