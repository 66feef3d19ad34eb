"""The simulator bridge as a real node: 1 kHz sim-time topics, lockstep determinism,
realtime pacing, and bad service input answered without dying."""
from __future__ import annotations

import sys
import time

import numpy as np
import pytest

from .conftest import HELPERS, call

pytestmark = pytest.mark.graph


def _sim(start_node, *params):
    args = ["ros2", "run", "dmp_hfpc_sim", "sim_bridge", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return start_node(args, "sim")


def _controller(start_node):
    return start_node([sys.executable, str(HELPERS / "hold_controller.py")], "hold")


class Collector:
    """Subscribes the test's node to a topic and keeps (wall time, message)."""

    def __init__(self, node, msg_type, topic):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.items = []
        self.sub = node.create_subscription(msg_type, topic, lambda m: self.items.append((time.monotonic(), m)),
                                            QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))


def _spin(node, seconds):
    import rclpy
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _wait_for_lockstep(node, sim, seconds=20.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        _spin(node, 0.2)
        if "stepping in lockstep" in sim.output():
            return
    pytest.fail("the simulator never saw the controller:\n" + sim.output())


def test_publishes_every_topic_at_1khz_sim_time(start_node, rclpy_node):
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    sim = _sim(start_node)
    _controller(start_node)
    _wait_for_lockstep(rclpy_node, sim)
    js = Collector(rclpy_node, JointState, "/joint_states")
    w = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench")
    wf = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench_filtered")
    clock = Collector(rclpy_node, Clock, "/clock")
    _spin(rclpy_node, 3.0)
    for c in (js, w, wf, clock):
        rclpy_node.destroy_subscription(c.sub)
    stamps = np.array([_ns(m.header.stamp) for _, m in js.items])
    assert len(stamps) > 500
    steps = np.diff(stamps)
    assert np.all(steps == 1_000_000), f"sim-time steps other than 1 ms: {set(steps.tolist())}"
    # The other topics carry the same 1 ms grid (a few messages may straddle the window's edges).
    for c in (w, wf):
        s = np.array([_ns(m.header.stamp) for _, m in c.items])
        assert np.all(np.diff(s) == 1_000_000)
    assert abs(len(clock.items) - len(js.items)) < 50
    names = js.items[0][1].name
    assert list(names) == ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]
    assert sim.alive()


def _trajectory(start_node, rclpy_node):
    from dmp_hfpc_msgs.srv import ResetScene, RunDemonstration
    from sensor_msgs.msg import JointState
    sim = _sim(start_node, "noise_force:=0.1", "seed:=7")
    ctl = _controller(start_node)
    _wait_for_lockstep(rclpy_node, sim)
    reset = call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide"))
    assert reset.success, reset.message
    demo = call(rclpy_node, RunDemonstration, "/sim/run_demonstration", RunDemonstration.Request(task="slide"))
    assert demo.success, demo.message
    js = Collector(rclpy_node, JointState, "/joint_states")
    _spin(rclpy_node, 3.0)
    rclpy_node.destroy_subscription(js.sub)
    sim.stop()
    ctl.stop()
    t0 = _ns(demo.start)
    return {_ns(m.header.stamp) - t0: np.array(m.position) for _, m in js.items if _ns(m.header.stamp) >= t0}


def test_lockstep_is_deterministic(start_node, rclpy_node):
    a = _trajectory(start_node, rclpy_node)
    b = _trajectory(start_node, rclpy_node)
    common = sorted(set(a) & set(b))
    assert len(common) > 300, "the two runs share too few sim-time stamps to compare"
    moved = max(np.abs(a[t] - a[common[0]]).max() for t in common)
    assert moved > 1e-3, "the demonstrator did not move the arm"
    # Identical up to rounding: across processes, Eigen inside Pinocchio may take
    # differently vectorised paths (buffer alignment), which moves the last bit
    # (measured: 1e-16 rad after 0.9 s, nothing growing).  A lost or mismatched
    # command would show as 1e-4 rad or more.
    worst = max(np.abs(a[t] - b[t]).max() for t in common)
    assert worst < 1e-12


def test_realtime_mode_keeps_1khz_of_wall_time(start_node, rclpy_node):
    from sensor_msgs.msg import JointState
    sim = _sim(start_node, "mode:=realtime")
    _spin(rclpy_node, 3.0)
    js = Collector(rclpy_node, JointState, "/joint_states")
    _spin(rclpy_node, 4.0)
    rclpy_node.destroy_subscription(js.sub)
    wall = js.items[-1][0] - js.items[0][0]
    sim_span = (_ns(js.items[-1][1].header.stamp) - _ns(js.items[0][1].header.stamp)) * 1e-9
    # Sim time follows wall time; the reported jitter figures are in benchmarks/bench_sim.py.
    assert sim_span / wall == pytest.approx(1.0, abs=0.1)
    assert sim.alive()


@pytest.mark.parametrize("request_kwargs, match", [
    (dict(scene="kitchen"), "unknown scene"),
    (dict(surface="ice"), "unknown surface"),
    (dict(table_height=5.0), "table_height"),
    (dict(start_pose="upside_down"), "unknown start pose"),
    (dict(initial_joint_positions=[0.0, 1.0]), "7 finite"),
    (dict(initial_joint_positions=[9.0, 0, 0, 0, 0, 0, 0]), "joint limits"),
    (dict(scene="table", start_pose="bowl"), "bowl"),
])
def test_bad_reset_is_refused_and_the_node_keeps_running(start_node, rclpy_node, request_kwargs, match):
    from dmp_hfpc_msgs.srv import ResetScene, RunDemonstration
    sim = _sim(start_node)
    response = call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(**request_kwargs))
    assert not response.success and match in response.message, response.message
    bad_demo = call(rclpy_node, RunDemonstration, "/sim/run_demonstration", RunDemonstration.Request(task="juggle"))
    assert not bad_demo.success and "unknown demonstration" in bad_demo.message
    ok = call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(surface="sandpaper"))
    assert ok.success, ok.message
    assert sim.alive()


def test_tare_removes_the_bias(start_node, rclpy_node):
    from geometry_msgs.msg import WrenchStamped
    from std_srvs.srv import Trigger
    sim = _sim(start_node, "bias:=[0.5, -0.5, 1.0, 0.0, 0.0, 0.0]", "noise_force:=0.02")
    # Tare averages recent readings, so it needs the simulator to have stepped: wait
    # for readings (a loaded machine takes seconds to start a node), then tare.
    before = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench")
    end = time.monotonic() + 60.0
    while len(before.items) < 500 and time.monotonic() < end:
        _spin(rclpy_node, 0.1)
    rclpy_node.destroy_subscription(before.sub)
    assert len(before.items) >= 500, "the simulator published no wrench:\n" + sim.output()
    tared = call(rclpy_node, Trigger, "/ft_sensor/tare", Trigger.Request())
    assert tared.success, tared.message
    w = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench")
    end = time.monotonic() + 60.0
    while len(w.items) < 400 and time.monotonic() < end:
        _spin(rclpy_node, 0.1)
    rclpy_node.destroy_subscription(w.sub)
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in w.items[-200:]])
    # Tared: the free tool reads its own weight only (x, y ~ 0 with the tool pointing down).
    np.testing.assert_allclose(f.mean(axis=0)[:2], 0.0, atol=0.02)
    assert sim.alive()
