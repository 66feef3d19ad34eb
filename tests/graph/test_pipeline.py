"""End to end through the four real nodes in separate processes: record a slide
on sandpaper, learn it, execute it with the learned and the world frame; bad
input on every service; the setpoint watchdog when the server dies mid-run.
(That the graph computes what the in-process loop computes: test_lockstep.py.)"""
from __future__ import annotations

import shutil
import signal
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from dmp_hfpc.bag import BagWriter, make_typestore, reliable_qos

from .conftest import NodeProcess, call

pytestmark = pytest.mark.graph

# The four nodes in lockstep run at 0.3-0.5x real time on 2 cores (benchmarks/bench_graph.py),
# and CI machines run this suite about 1.8x slower still: a 9 s task costs up to ~150 s of wall.
ONE_RUN = 400

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
TASK = "slide"


class Graph:
    def __init__(self, work):
        self.work = work
        self.nodes = {}
        self.start("sim", ["-p", "surface:=sandpaper", "-p", "start_pose:=slide"])
        self.start("controller")
        self.start("dmp_server")
        self.start("recorder")

    def start(self, name, extra=()):
        self.nodes[name] = NodeProcess(["bash", str(ROOT / "scripts" / f"{name}.sh"), *extra],
                                       self.work / f"{name}.log", cwd=self.work)
        return self.nodes[name]

    def stop(self):
        for node in self.nodes.values():
            node.stop()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    g = Graph(tmp_path_factory.mktemp("graph"))
    yield g
    g.stop()


@pytest.fixture(scope="module")
def node():
    import rclpy
    from rclpy.node import Node
    rclpy.init()
    n = Node("pipeline_test")
    yield n
    n.destroy_node()
    rclpy.shutdown()


def _sim_time(node, seconds_of_sim, wall_limit=120.0):
    """Spin until the simulator's clock has advanced by seconds_of_sim."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    now = {}
    sub = node.create_subscription(Clock, "/clock", lambda m: now.__setitem__("t", m.clock.sec + m.clock.nanosec * 1e-9), 10)
    end = time.monotonic() + wall_limit
    start = None
    try:
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if "t" in now:
                start = now["t"] if start is None else start
                if now["t"] - start >= seconds_of_sim:
                    return
    finally:
        node.destroy_subscription(sub)
    assert start is not None, f"no /clock in {wall_limit} s of wall time"
    pytest.fail(f"the simulator advanced {now['t'] - start:.3f} s of the {seconds_of_sim} s of sim time "
                f"asked for in {wall_limit} s of wall time")


def _record(graph, node, bag, demo_task="slide", seconds=None, topics=()):
    """Record a demonstration (or `seconds` of sim time); returns (stop response, demo response or None)."""
    from std_srvs.srv import Trigger
    from dmp_hfpc_msgs.srv import ResetScene, RunDemonstration, SetControlMode, StartRecording, StopRecording
    assert call(node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide"), wait=60).success
    assert call(node, SetControlMode, "/hybrid_controller/set_mode", SetControlMode.Request(mode=0), wait=60).success
    _sim_time(node, 0.3)
    tared = call(node, Trigger, "/ft_sensor/tare", Trigger.Request())     # as before any demonstration
    assert tared.success, tared.message
    started = call(node, StartRecording, "/recorder/start", StartRecording.Request(bag_path=str(bag), topics=list(topics)),
                   wait=60)
    assert started.success, started.message
    demo = None
    if demo_task:
        # Refused until the controller's commands arrive (the sim's safe hold would resist the hand).
        end = time.monotonic() + 30.0
        while not (demo := call(node, RunDemonstration, "/sim/run_demonstration",
                                RunDemonstration.Request(task=demo_task))).success and time.monotonic() < end:
            time.sleep(0.1)
        assert demo.success, demo.message
        seconds = demo.duration + 0.3
    _sim_time(node, seconds)
    stopped = call(node, StopRecording, "/recorder/stop", StopRecording.Request())
    assert stopped.success, stopped.message
    return stopped, demo


@pytest.fixture(scope="module")
def demo_bag(graph, node):
    bag = graph.work / "bags" / "slide"
    stopped, demo = _record(graph, node, bag)
    return bag, dict(zip(stopped.topics, stopped.message_counts)), demo


def test_bag_opens_with_rosbags_and_counts_match(demo_bag):
    bag, counts, demo = demo_bag
    seen, stamps = {}, []
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            seen[connection.topic] = seen.get(connection.topic, 0) + 1
            if connection.topic == "/joint_states":
                stamps.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
    assert seen == {t: c for t, c in counts.items() if c}
    # Nothing lost: the joint states step by 1 ms of sim time from first to last; the
    # one 2 ms step is the demonstrator's reset, which moves the clock on by a step.
    steps = np.diff(stamps)
    assert np.all((steps == 1_000_000) | (steps == 2_000_000)) and np.sum(steps == 2_000_000) <= 1
    # The bag runs to the demonstration's end plus 0.3 s, without a gap.
    start = demo.start.sec * 10 ** 9 + demo.start.nanosec
    assert stamps[-1] >= start + round((demo.duration + 0.3) * 1e9) - 1_000_000
    assert counts["/joint_states"] == len(stamps)


@pytest.mark.xfail(strict=False, reason="known limit: /recorder/start waits until its subscriptions have "
                   "matched the publishers it sees, but cannot see whether each publisher has matched them "
                   "(before the wait: seen 1.05 s into the demonstration under load)")
def test_the_bag_starts_before_the_demonstration(demo_bag):
    bag, _, demo = demo_bag
    with AnyReader([bag]) as reader:
        first = next(reader.deserialize(raw, c.msgtype).header.stamp for c, _, raw in reader.messages()
                     if c.topic == "/joint_states")
    assert first.sec * 10 ** 9 + first.nanosec < demo.start.sec * 10 ** 9 + demo.start.nanosec


def test_segment_writes_the_boundaries_next_to_the_bag(demo_bag, node):
    import yaml
    from dmp_hfpc_msgs.srv import SegmentDemonstration
    bag = demo_bag[0]
    r = call(node, SegmentDemonstration, "/recorder/segment", SegmentDemonstration.Request(bag_path=str(bag)))
    assert r.success, r.message
    assert [p.type for p in r.phases] == [1, 2, 3]
    saved = yaml.safe_load(open(r.segments_path))
    assert [p["type"] for p in saved["phases"]] == ["making_contact", "in_contact", "breaking_contact"]


@pytest.fixture(scope="module")
def learned(demo_bag, node):
    from dmp_hfpc_msgs.srv import LearnTask
    bag = demo_bag[0]
    r = call(node, LearnTask, "/dmp_server/learn", LearnTask.Request(bag_path=str(bag), task_name=TASK), timeout=120)
    assert r.success, r.message
    return r


def _reset_to_start(node):
    """Teleport to the demonstration's start with the controller limp, then hold there."""
    from dmp_hfpc_msgs.srv import ResetScene, SetControlMode
    assert call(node, SetControlMode, "/hybrid_controller/set_mode", SetControlMode.Request(mode=0)).success
    assert call(node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide")).success
    assert call(node, SetControlMode, "/hybrid_controller/set_mode", SetControlMode.Request(mode=1)).success


def _execute(node, frame="learned", **kw):
    from dmp_hfpc_msgs.srv import ExecuteTask
    _reset_to_start(node)
    return call(node, ExecuteTask, "/dmp_server/execute",
                ExecuteTask.Request(task_name=TASK, frame_mode=frame, force_mode="ours", **kw), timeout=ONE_RUN)


@pytest.fixture(scope="module")
def runs(learned, node):
    return {frame: _execute(node, frame) for frame in ("learned", "world")}


@pytest.mark.timeout(2 * ONE_RUN + 100)
def test_learned_frame_beats_the_world_frame_on_sandpaper(learned, runs):
    assert [p.type for p in learned.phases] == [1, 2, 3]
    for frame, r in runs.items():
        assert r.success, f"{frame}: {r.message} (log {r.log_path})"
        assert not r.metrics.safety_stop
    learned_m, world_m = runs["learned"].metrics, runs["world"].metrics
    # The paper's claim: friction on sandpaper costs the world frame pose accuracy
    # that the learned frame keeps (measured here: about 2 mm vs 8 mm).
    assert learned_m.position_error_rms < 0.5 * world_m.position_error_rms
    assert learned_m.position_error_rms < 0.004
    # Force tracking along C's z: sensor noise (0.1 N per axis), stick-slip bursts on
    # sandpaper (+-0.6 N, visible in the demo's plot) and the 1 ms setpoint latency;
    # 1 N RMS is a third of the 3 N pressed (measured 0.4-0.65 N).
    assert learned_m.force_error_rms < 1.0
    assert runs["learned"].log_path.endswith(".npz")


def test_bad_bags_are_refused_and_the_server_keeps_running(graph, node, demo_bag, tmp_path):
    from dmp_hfpc_msgs.srv import LearnTask
    bag = demo_bag[0]
    truncated = tmp_path / "truncated"
    shutil.copytree(bag, truncated)
    mcap = next(truncated.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    free = graph.work / "bags" / "free"
    _record(graph, node, free, demo_task="", seconds=1.5)
    only_joints = graph.work / "bags" / "only_joints"
    _record(graph, node, only_joints, demo_task="", seconds=0.5, topics=["/joint_states"])
    nan_bag = tmp_path / "nan"
    _write_nan_bag(nan_bag)
    cases = {str(tmp_path / "missing"): "does not exist", str(truncated): "unreadable", str(free): "no contact",
             str(only_joints): "no messages on /ft_sensor/wrench", str(nan_bag): "NaN"}
    for path, match in cases.items():
        r = call(node, LearnTask, "/dmp_server/learn", LearnTask.Request(bag_path=path, task_name="bad"), timeout=60)
        assert not r.success and match in r.message, (path, r.message)
    assert graph.nodes["dmp_server"].alive()


def _write_nan_bag(path):
    from rosbags.typesys.stores.ros2_jazzy import (builtin_interfaces__msg__Time as Time,
                                                   geometry_msgs__msg__Vector3 as Vector3,
                                                   geometry_msgs__msg__Wrench as Wrench,
                                                   geometry_msgs__msg__WrenchStamped as WrenchStamped,
                                                   sensor_msgs__msg__JointState as JointState,
                                                   std_msgs__msg__Header as Header)
    store = make_typestore()
    names = ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]
    with BagWriter(path, store) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [reliable_qos()])
        bag.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped", [reliable_qos()])
        for k in range(200):
            header = Header(stamp=Time(sec=0, nanosec=k * 1_000_000), frame_id="")
            js = JointState(header=header, name=names, position=np.array([0.3, -0.6, 0, 1.6, 0, 1.0, 0]),
                            velocity=np.zeros(7), effort=np.zeros(7))
            fz = float("nan") if k == 120 else -2.0
            w = WrenchStamped(header=header, wrench=Wrench(force=Vector3(x=0.0, y=0.0, z=fz),
                                                          torque=Vector3(x=0.0, y=0.0, z=0.0)))
            bag.write("/joint_states", k * 1_000_000, store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            bag.write("/ft_sensor/wrench", k * 1_000_000, store.serialize_cdr(w, "geometry_msgs/msg/WrenchStamped"))


def test_execute_errors(learned, node):
    from dmp_hfpc_msgs.srv import ExecuteTask
    r = call(node, ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name="never_learned"))
    assert not r.success and "unknown task" in r.message and "learn it first" in r.message
    r = call(node, ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name=TASK, force_mode="magic"))
    assert not r.success and "unknown force mode" in r.message
    r = call(node, ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name=TASK, frame_mode="sideways"))
    assert not r.success and "unknown frame mode" in r.message


@pytest.mark.timeout(ONE_RUN + 100)
def test_second_execute_is_refused_while_one_runs(learned, node):
    import rclpy
    from dmp_hfpc_msgs.srv import ExecuteTask
    _reset_to_start(node)
    client = node.create_client(ExecuteTask, "/dmp_server/execute")
    assert client.wait_for_service(timeout_sec=20)
    first = client.call_async(ExecuteTask.Request(task_name=TASK))
    _sim_time(node, 0.5)
    second = call(node, ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name=TASK))
    assert not second.success and "another execute is running" in second.message
    rclpy.spin_until_future_complete(node, first, timeout_sec=ONE_RUN)
    assert first.done() and first.result().success, first.result().message if first.done() else "no answer"
    node.destroy_client(client)


@pytest.mark.timeout(ONE_RUN)
def test_controller_holds_when_the_server_dies_mid_run(graph, learned, node):
    import rclpy
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import ExecuteTask
    from geometry_msgs.msg import WrenchStamped
    _reset_to_start(node)
    client = node.create_client(ExecuteTask, "/dmp_server/execute")
    assert client.wait_for_service(timeout_sec=20)
    client.call_async(ExecuteTask.Request(task_name=TASK))
    _sim_time(node, 4.5)                                  # into the slide, pressing on sandpaper
    graph.nodes["dmp_server"].stop(signal.SIGKILL)
    states, forces = [], []
    s1 = node.create_subscription(ControllerState, "/hybrid_controller/state", states.append, 1000)
    s2 = node.create_subscription(WrenchStamped, "/sim/contact_wrench",
                                  lambda m: forces.append(np.linalg.norm([m.wrench.force.x, m.wrench.force.y,
                                                                          m.wrench.force.z])), 1000)
    # The next setpoint never comes: the controller's watchdog (sync_timeout) holds the
    # arm.  100 held states (0.5 s of sim time at the state decimation of 5), however long
    # the subscriptions take to match on a loaded machine.
    def holding(s):
        return s.mode == ControllerState.MODE_HOLD or s.command_stale
    end = time.monotonic() + 120.0
    while sum(map(holding, states)) <= 100:
        assert time.monotonic() < end, f"only {sum(map(holding, states))} held states in 120 s"
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(s1)
    node.destroy_subscription(s2)
    node.destroy_client(client)
    assert "watchdog fault" in graph.nodes["controller"].output() and "for its setpoint" in graph.nodes[
        "controller"].output()
    held = [s for s in states if holding(s)]
    p = np.array([[s.tool_pose.position.x, s.tool_pose.position.y, s.tool_pose.position.z] for s in held])
    assert np.linalg.norm(p - p[0], axis=1).max() < 0.005
    assert max(forces) < 40.0
    graph.start("dmp_server")                             # for any later test
