"""The simulator bridge as a real node: 1 kHz sim-time topics, lockstep determinism,
realtime pacing, and bad service input answered without dying."""
from __future__ import annotations

import subprocess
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


def _spin_until(node, done, what: str, wall_limit: float = 120.0):
    """Spin until done() holds; fail, saying what never happened, after wall_limit s."""
    import rclpy
    end = time.monotonic() + wall_limit
    while not done():
        if time.monotonic() > end:
            pytest.fail(f"{what} did not happen within {wall_limit} s of wall time")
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


def test_publishes_the_loop_topics_at_1khz_and_the_monitor_topics_decimated(start_node, rclpy_node):
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from dmp_hfpc_msgs.msg import ArmState
    sim = _sim(start_node, "monitor_decimation:=10")
    _controller(start_node)
    _wait_for_lockstep(rclpy_node, sim)
    arm = Collector(rclpy_node, ArmState, "/arm_state")
    js = Collector(rclpy_node, JointState, "/joint_states")
    w = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench")
    wf = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench_filtered")
    clock = Collector(rclpy_node, Clock, "/clock")
    # 2 s of sim time on every 1 kHz topic, however slowly this machine runs it.
    _spin_until(rclpy_node, lambda: min(len(c.items) for c in (arm, js, w, clock)) >= 2000 and len(wf.items) >= 200,
                "2000 messages on each 1 kHz topic")
    for c in (arm, js, w, wf, clock):
        rclpy_node.destroy_subscription(c.sub)
    stamps = np.array([_ns(m.header.stamp) for _, m in js.items])
    steps = np.diff(stamps)
    assert np.all(steps == 1_000_000), f"sim-time steps other than 1 ms: {set(steps.tolist())}"
    # The other 1 kHz topics carry the same 1 ms grid, the filtered wrench every 10th step.
    for c, step in ((arm, 1_000_000), (w, 1_000_000), (wf, 10_000_000)):
        s = np.array([_ns(m.header.stamp) for _, m in c.items])
        assert np.all(np.diff(s) == step)
    assert abs(len(clock.items) - len(js.items)) < 50
    # /arm_state is /joint_states and /ft_sensor/wrench of the same step, in one message.
    by_stamp = {_ns(m.header.stamp): m for _, m in js.items}
    wrench_by_stamp = {_ns(m.header.stamp): m.wrench for _, m in w.items}
    common = [m for _, m in arm.items if _ns(m.header.stamp) in by_stamp and _ns(m.header.stamp) in wrench_by_stamp]
    assert len(common) > 1000
    for m in common:
        j, f = by_stamp[_ns(m.header.stamp)], wrench_by_stamp[_ns(m.header.stamp)]
        assert list(m.position) == list(j.position) and list(m.velocity) == list(j.velocity)
        assert (m.wrench.force.x, m.wrench.force.z, m.wrench.torque.y) == (f.force.x, f.force.z, f.torque.y)
    names = js.items[0][1].name
    assert list(names) == ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]
    assert list(arm.items[0][1].name) == list(names)
    assert sim.alive()


def _start_demonstration(node, task="slide", wall_limit=30.0):
    """Call run_demonstration until the simulator accepts it: it refuses until the
    controller's first commands have come."""
    from dmp_hfpc_msgs.srv import RunDemonstration
    end = time.monotonic() + wall_limit
    while True:
        demo = call(node, RunDemonstration, "/sim/run_demonstration", RunDemonstration.Request(task=task))
        if demo.success or time.monotonic() > end:
            return demo
        assert "no controller is answering" in demo.message, demo.message
        _spin(node, 0.1)


def _collect_demonstration(node, msg_type, topic, demo, seconds):
    """The messages of topic over the first `seconds` of sim time of the demonstration."""
    c = Collector(node, msg_type, topic)
    t0, span = _ns(demo.start), int(seconds * 1e9)
    _spin_until(node, lambda: bool(c.items) and _ns(c.items[-1][1].header.stamp) - t0 >= span,
                f"{seconds} s of sim time after the demonstration's start")
    node.destroy_subscription(c.sub)
    return [m for _, m in c.items if t0 <= _ns(m.header.stamp) <= t0 + span]


def _trajectory(start_node, rclpy_node):
    from dmp_hfpc_msgs.srv import ResetScene
    from sensor_msgs.msg import JointState
    sim = _sim(start_node, "noise_force:=0.1", "seed:=7")
    ctl = _controller(start_node)
    _wait_for_lockstep(rclpy_node, sim)
    reset = call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide"))
    assert reset.success, reset.message
    demo = _start_demonstration(rclpy_node)
    assert demo.success, demo.message
    states = _collect_demonstration(rclpy_node, JointState, "/joint_states", demo, 0.9)
    sim.stop()
    ctl.stop()
    return {_ns(m.header.stamp) - _ns(demo.start): np.array(m.position) for m in states}


def test_lockstep_is_deterministic(start_node, rclpy_node):
    a = _trajectory(start_node, rclpy_node)
    b = _trajectory(start_node, rclpy_node)
    common = sorted(set(a) & set(b))
    # Both runs hold every 1 ms stamp of the first 0.9 s (the subscription may join late).
    assert len(common) >= 800, "the two runs share too few sim-time stamps to compare"
    moved = max(np.abs(a[t] - a[common[0]]).max() for t in common)
    assert moved > 1e-3, "the demonstrator did not move the arm"
    # Identical up to rounding: across processes, Eigen inside Pinocchio may take
    # differently vectorised paths (buffer alignment), which moves the last bit
    # (measured: 1e-16 rad after 0.9 s, nothing growing).  A lost or mismatched
    # command would show as 1e-4 rad or more.
    worst = max(np.abs(a[t] - b[t]).max() for t in common)
    assert worst < 1e-12


def test_a_demonstration_waits_for_the_controller_and_reads_no_phantom_push_under_load(start_node, rclpy_node):
    """With no controller answering, the simulator holds the arm in its safe hold, which
    resists the demonstrator's hand: the sensor then reads the push (~8 N, the old
    "phantom wrench").  So run_demonstration is refused until commands arrive, and a
    demonstration started on a loaded machine reads, over its first 2 s (free motion above
    the table: the hand pushes the wrist, not the tool), the tool's weight as at its start
    plus noise (0.1 N per axis) and the tool's inertia (~0.1 kg times ~1 m/s^2)."""
    from geometry_msgs.msg import WrenchStamped
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]    # one per core
    try:
        sim = _sim(start_node, "start_pose:=slide")
        refused = _start_demonstration(rclpy_node, wall_limit=0.0)
        assert not refused.success and "no controller is answering" in refused.message, refused.message
        _controller(start_node)
        demo = _start_demonstration(rclpy_node)
        assert demo.success, demo.message
        readings = _collect_demonstration(rclpy_node, WrenchStamped, "/ft_sensor/wrench", demo, 2.0)
    finally:
        for h in hogs:
            h.kill()
    forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in readings])
    assert len(forces) > 1500
    assert np.linalg.norm(forces - forces[:20].mean(axis=0), axis=1).max() < 1.0
    assert sim.alive()


def test_realtime_mode_never_runs_ahead_of_wall_time(start_node, rclpy_node):
    """Realtime mode is paced by the wall clock: sim time never gets ahead of it (how
    far a loaded machine falls behind is a benchmark's figure, benchmarks/bench_sim.py),
    and the stamps stay on the 1 ms grid, late steps included."""
    from sensor_msgs.msg import JointState
    sim = _sim(start_node, "mode:=realtime")
    js = Collector(rclpy_node, JointState, "/joint_states")
    _spin_until(rclpy_node, lambda: len(js.items) >= 2000, "2000 joint states")
    rclpy_node.destroy_subscription(js.sub)
    (wall0, first), (wall1, last) = js.items[0], js.items[-1]
    sim_span = (_ns(last.header.stamp) - _ns(first.header.stamp)) * 1e-9
    # Slack for the delivery latency of the first message (received late, it shortens
    # the wall span).
    assert sim_span <= (wall1 - wall0) + 0.05
    assert np.all(np.diff([_ns(m.header.stamp) for _, m in js.items]) % 1_000_000 == 0)
    assert sim.alive()


def test_the_timing_report_describes_the_steps_wall_periods(start_node, rclpy_node):
    """/sim/timing, every timing_window steps: [p50, p99, max] of the step period (s,
    wall) and the steps over 1.5 ms per 10,000.  In realtime the steps average 1 ms, so
    the median period is near it; the statistics are ordered and the count a share."""
    from std_msgs.msg import Float64MultiArray
    sim = _sim(start_node, "mode:=realtime", "timing_window:=200")
    timing = Collector(rclpy_node, Float64MultiArray, "/sim/timing")
    _spin_until(rclpy_node, lambda: len(timing.items) >= 5, "5 timing reports")
    for _, msg in timing.items[1:]:                 # the first window holds the start-up
        p50, p99, worst, late = msg.data
        assert 0.8e-3 <= p50 <= 1.2e-3, msg.data
        assert p50 <= p99 <= worst, msg.data
        assert 0.0 <= late <= 10_000 and late % 50 == 0, msg.data    # whole steps of 200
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
    biased = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in before.items[-200:]])
    tared = call(rclpy_node, Trigger, "/ft_sensor/tare", Trigger.Request())
    assert tared.success, tared.message
    w = Collector(rclpy_node, WrenchStamped, "/ft_sensor/wrench")
    end = time.monotonic() + 60.0
    while len(w.items) < 400 and time.monotonic() < end:
        _spin(rclpy_node, 0.1)
    rclpy_node.destroy_subscription(w.sub)
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in w.items[-200:]])
    # Tared: the free tool reads its own weight only (x, y ~ 0 with the tool pointing
    # down), and exactly the configured bias is gone on every axis, z's 1.0 N included.
    # Tolerance: 4 sigma of a 200-sample mean of 0.02 N noise is 0.006 N.
    np.testing.assert_allclose(f.mean(axis=0)[:2], 0.0, atol=0.02)
    np.testing.assert_allclose(biased.mean(axis=0) - f.mean(axis=0), [0.5, -0.5, 1.0], atol=0.01)
    assert sim.alive()


def test_the_demonstrate_action_gives_feedback_and_a_cancel_lets_go_of_the_arm(start_node, rclpy_node):
    """The demonstrate action: aborted, saying why, while no controller answers; then
    feedback at about 10 Hz of wall time, its elapsed sim time growing; while it runs the
    run_demonstration service is refused; a cancel while the hand presses the tool onto
    the table (the slide's 3 N) ends it CANCELED and lets go of the arm: in gravity
    compensation the contact force falls below 1 N within 0.5 s of sim time."""
    from action_msgs.msg import GoalStatus
    from geometry_msgs.msg import WrenchStamped
    from rclpy.action import ActionClient
    from dmp_hfpc_msgs.action import RunDemonstration as Demonstrate
    from dmp_hfpc_msgs.srv import RunDemonstration
    sim = _sim(start_node, "start_pose:=slide")
    client = ActionClient(rclpy_node, Demonstrate, "/sim/demonstrate")
    assert client.wait_for_server(timeout_sec=30)
    feedback = []

    def send():
        sent = client.send_goal_async(Demonstrate.Goal(task="slide"),
                                      feedback_callback=lambda m: feedback.append((time.monotonic(), m.feedback)))
        _spin_until(rclpy_node, sent.done, "the goal's answer")
        return sent.result()

    def result_of(goal):
        done = goal.get_result_async()
        _spin_until(rclpy_node, done.done, "the goal's result")
        return done.result()
    alone = result_of(send())
    assert alone.status == GoalStatus.STATUS_ABORTED and "no controller is answering" in alone.result.message
    ctl = _controller(start_node)
    _wait_for_lockstep(rclpy_node, sim)
    contact = Collector(rclpy_node, WrenchStamped, "/sim/contact_wrench")
    end = time.monotonic() + 30.0
    while True:                           # until the controller's first commands have come
        goal = send()
        if goal.accepted and not feedback and time.monotonic() < end:
            _spin(rclpy_node, 0.3)
            if not feedback:
                r = result_of(goal)
                assert "no controller is answering" in r.result.message, r.result.message
                continue
        break
    assert goal.accepted and feedback, "no demonstration started"

    def pressing():
        recent = [np.linalg.norm([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]) for _, m in contact.items[-20:]]
        return len(recent) == 20 and min(recent) > 2.0
    _spin_until(rclpy_node, pressing, "the hand pressing the tool onto the table")
    refused = call(rclpy_node, RunDemonstration, "/sim/run_demonstration", RunDemonstration.Request(task="slide"))
    assert not refused.success and "a demonstration goal (/sim/demonstrate) is running" in refused.message
    goal.cancel_goal_async()
    r = result_of(goal)
    assert r.status == GoalStatus.STATUS_CANCELED and not r.result.success
    assert r.result.message.startswith("cancelled: the demonstrator let go of the arm"), r.result.message
    let_go = _ns(r.result.end)
    _spin_until(rclpy_node, lambda: _ns(contact.items[-1][1].header.stamp) > let_go + 1_000_000_000,
                "1 s of sim time after the cancel")
    after = [np.linalg.norm([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]) for _, m in contact.items
             if _ns(m.header.stamp) > let_go + 500_000_000]
    assert after and max(after) < 1.0, max(after)
    times = np.array([t for t, _ in feedback])
    assert 5.0 < (len(times) - 1) / (times[-1] - times[0]) < 15.0
    elapsed = [f.elapsed for _, f in feedback]
    assert elapsed == sorted(elapsed) and elapsed[-1] > 3.0 and feedback[0][1].duration == r.result.duration
    client.destroy()
    ctl.stop()
    sim.stop()
