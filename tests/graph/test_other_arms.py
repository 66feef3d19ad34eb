"""The graph on another arm: `-p robot:=panda` is every node's (the composed 1 kHz loop,
scripts/loop.sh), and a bad name stops a node with the known ones named."""
from __future__ import annotations

import time

import numpy as np
import pytest

from dmp_hfpc.robot.description import load_description

from .test_pipeline import ROOT
from .test_shutdown import _set_mode_once_a_state_came

pytestmark = pytest.mark.graph

WALL_LIMIT = 120.0


def test_the_loop_runs_the_panda_and_holds_it_still(start_node, rclpy_node, tmp_path):
    """The simulator publishes the Panda's joints, and the controller, on its Pinocchio
    model of the same description, holds the arm where hold found it: within 0.5 mm over
    1 s of sim time (the hold's gravity torques are the simulator's to 1e-9 N m,
    tests/unit/robot/test_description.py; what is left is the PD hold's settling)."""
    import rclpy
    from dmp_hfpc_msgs.msg import ControllerState
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    panda = load_description("panda")
    start_node(["bash", str(ROOT / "scripts" / "loop.sh"), "-p", "robot:=panda", "-p", "start_pose:=slide"],
               "loop", cwd=tmp_path)
    names: list = []
    poses: list = []
    subs = [rclpy_node.create_subscription(JointState, "/joint_states", lambda m: names.append(tuple(m.name)), 10),
            rclpy_node.create_subscription(PoseStamped, "/sim/tool_pose", lambda m: poses.append(
                (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                 np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]))), 100)]
    try:
        _set_mode_once_a_state_came(rclpy_node, ControllerState.MODE_HOLD)
        end = time.monotonic() + WALL_LIMIT
        held = None
        while True:
            assert time.monotonic() < end, f"no 1.5 s of sim time in hold within {WALL_LIMIT} s of wall time"
            rclpy.spin_once(rclpy_node, timeout_sec=0.05)
            if poses and held is None:
                held = poses[-1][0] + 0.5                   # the hold's first half second settles
            if held is not None and poses[-1][0] >= held + 1.0:
                break
    finally:
        for sub in subs:
            rclpy_node.destroy_subscription(sub)
    assert names and set(names) == {panda.joints}
    window = np.array([p for t, p in poses if held <= t <= held + 1.0])
    assert len(window) >= 50
    drift = np.linalg.norm(window - window[0], axis=1).max()
    assert drift < 5e-4, f"the held Panda's tool moved {drift * 1e3:.2f} mm in 1 s"


def test_an_unknown_robot_stops_the_node_naming_the_known_ones(start_node, tmp_path):
    node = start_node(["bash", str(ROOT / "scripts" / "controller.sh"), "-p", "robot:=kuka"], "controller",
                      cwd=tmp_path)
    node.proc.wait(timeout=WALL_LIMIT)
    assert node.proc.returncode != 0
    assert "no robot description 'kuka'" in node.output() and "'panda'" in node.output()
