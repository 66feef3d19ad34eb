"""The live view (dmp_hfpc_viz foxglove) in its own process, read by a real Foxglove
WebSocket client (tests/support/foxglove_client.py).

First the test's node plays the graph (joint states, controller states, the workspace) with
known values, and the client checks what the view sends: the advertised channels, the
links' transforms (composed from the base they give the tool's pose that Pinocchio gives),
the constraint frame, the force arrows and the plot.  Then the view runs beside the real
1 kHz loop (scripts/loop.sh), and the tool and C it shows are those of the controller's
state with the same stamp."""
from __future__ import annotations

import time
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from dmp_hfpc.viz.live_view import CONSTRAINT_FRAME, DESCRIPTION_TOPIC, FORCES_TOPIC, PLOT_TOPIC, SCENE_TOPIC, TF_TOPIC
from dmp_hfpc.robot.arm import ARM_JOINTS, Arm

from tests.support.foxglove_client import FoxgloveClient, decode
from .conftest import STOP_BOUND
from .test_pipeline import ROOT

pytestmark = pytest.mark.graph

TOPICS = {DESCRIPTION_TOPIC, TF_TOPIC, SCENE_TOPIC, FORCES_TOPIC, PLOT_TOPIC}
WALL_LIMIT = 60.0
RATE = 20.0                 # the view's states per second of stamps: one every 50 ms
STEP_NS = 10_000_000        # the test's states, every 10 ms of stamps
Q = np.array([0.3, -0.4, 0.1, 1.5, -0.2, 0.8, 0.4])
FORCE_SCALE = 0.02          # m per N


def _start_view(start_node, log_name="viz", *params):
    view = start_node(["bash", str(ROOT / "scripts" / "viz.sh"), "-p", "port:=0", "-p", f"rate:={RATE}",
                       "-p", f"force_scale:={FORCE_SCALE}", *params], log_name)
    end = time.monotonic() + WALL_LIMIT
    while time.monotonic() < end:
        for line in view.output().splitlines():
            if "Foxglove WebSocket server on ws://" in line:
                return view, line.rsplit(" on ", 1)[1].split(";")[0].strip()
        assert view.alive(), f"the view exited:\n{view.output()}"
        time.sleep(0.05)
    pytest.fail(f"the view did not start its server within {WALL_LIMIT} s:\n{view.output()}")


def _tool_from_transforms(transforms: dict[str, tuple[str, pin.SE3]], frame: str = "tool") -> tuple[str, pin.SE3]:
    """The frame's pose in the root of the tree the transforms make, and that root's name."""
    pose = pin.SE3.Identity()
    while frame in transforms:
        parent, parent_T_child = transforms[frame]
        pose, frame = parent_T_child * pose, parent
    return frame, pose


def _se3(t) -> pin.SE3:
    q = t.rotation
    return pin.SE3(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(),
                   np.array([t.translation.x, t.translation.y, t.translation.z]))


class GraphPlayer:
    """The test's node as the graph: /joint_states, /hybrid_controller/state, /sim/workspace."""

    def __init__(self, node):
        from dmp_hfpc_msgs.msg import ControllerState, Workspace
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node = node
        self.pub_joints = node.create_publisher(JointState, "/joint_states", 100)
        self.pub_state = node.create_publisher(ControllerState, "/hybrid_controller/state", 100)
        self.pub_workspace = node.create_publisher(Workspace, "/sim/workspace", latched)
        self.JointState, self.ControllerState = JointState, ControllerState
        ws = Workspace(scene="bowl")
        ws.support_min.x, ws.support_min.y, ws.support_min.z = 0.35, -0.80, -0.16
        ws.support_max.x, ws.support_max.y, ws.support_max.z = 1.05, 0.10, -0.16
        self.pub_workspace.publish(ws)

    def joints(self, stamp_ns: int, q=Q) -> None:
        msg = self.JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        # Another joint first and the arm's reversed: the view must pick them by name.
        msg.name = ["head_pan", *reversed(ARM_JOINTS)]
        msg.position = [0.2, *(float(v) for v in reversed(q))]
        self.pub_joints.publish(msg)

    def state(self, stamp_ns: int, base_R_C: np.ndarray, force_base: np.ndarray, force_error: float,
              selection_z: float, position_error: np.ndarray, tool_position=(0.7, -0.3, 0.0)) -> None:
        msg = self.ControllerState()
        msg.state_stamp.sec, msg.state_stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.stamp = msg.state_stamp
        p = msg.tool_pose.position
        p.x, p.y, p.z = (float(v) for v in tool_position)
        x, y, z, w = Rotation.from_matrix(base_R_C).as_quat()
        c = msg.constraint_frame
        c.x, c.y, c.z, c.w = float(x), float(y), float(z), float(w)
        f = msg.wrench_base.force
        f.x, f.y, f.z = (float(v) for v in force_base)
        msg.wrench_constraint.force.z = float(base_R_C[:, 2] @ force_base)
        msg.force_error = float(force_error)
        msg.selection = [1.0, 1.0, float(selection_z), 1.0, 1.0, 1.0]
        msg.mode = self.ControllerState.MODE_HYBRID
        e = msg.position_error
        e.x, e.y, e.z = (float(v) for v in position_error)
        self.pub_state.publish(msg)

    def spin(self, seconds: float) -> None:
        import rclpy
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.01)


def _collect(client, until, what: str):
    """Messages by topic, decoded, until until(received) holds; fails at WALL_LIMIT."""
    received: dict[str, list] = {}
    end = time.monotonic() + WALL_LIMIT
    while not until(received):
        if time.monotonic() > end:
            pytest.fail(f"{what} did not arrive within {WALL_LIMIT} s; got {({t: len(m) for t, m in received.items()})}")
        message = client.receive(timeout=0.5)
        if message is not None:
            topic, log_time, payload = message
            received.setdefault(topic, []).append((log_time, decode(client.channels[topic], payload)))
    return received


def test_the_view_shows_the_graphs_values_to_a_foxglove_client(start_node, rclpy_node):
    view, url = _start_view(start_node)
    player = GraphPlayer(rclpy_node)
    client = FoxgloveClient(url)
    try:
        channels = client.wait_for_channels(TOPICS, WALL_LIMIT)
        assert channels[TF_TOPIC]["schemaName"] == "foxglove.FrameTransforms"
        assert channels[SCENE_TOPIC]["schemaName"] == channels[FORCES_TOPIC]["schemaName"] == "foxglove.SceneUpdate"
        assert channels[DESCRIPTION_TOPIC]["schemaName"] == "std_msgs/msg/String"
        client.subscribe(sorted(TOPICS))
        # Until the view shows what the player sends (discovery matched both ways), with
        # warm-up states before the measured ones: one per 50 ms bin, at most 19 of them.
        warm_up = iter(range(0, 950_000_000, 50_000_000))
        shown: set[str] = set()                 # "links" (a joint state shown), "plot" (a controller state)
        while shown != {"links", "plot"}:
            stamp = next(warm_up, None)
            assert stamp is not None, f"the view showed only {shown or 'nothing'} of 19 warm-up states"
            player.joints(stamp)
            player.state(stamp, np.eye(3), np.zeros(3), 0.0, 1.0, np.zeros(3))
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                player.spin(0.01)
                message = client.receive(timeout=0.01)
                if message is None:
                    continue
                topic, _, payload = message
                if topic == PLOT_TOPIC:
                    shown.add("plot")
                elif topic == TF_TOPIC and len(decode(client.channels[topic], payload).transforms) > 1:
                    shown.add("links")

        base_R_C = Rotation.from_euler("xyz", [2.6, 0.3, -0.4]).as_matrix()     # C's z points mostly down
        force_base = -6.0 * base_R_C[:, 2] + np.array([0.5, -0.3, 0.0])
        error = np.array([0.004, -0.003, 0.02])
        nan_q = Q.copy()
        nan_q[3] = np.nan
        stamps = [1_000_000_000 + k * STEP_NS for k in range(21)]       # 1.00 s .. 1.20 s
        for k, stamp in enumerate(stamps):
            player.joints(stamp, nan_q if k == 5 else Q)          # 1.05 s is NaN: not shown, nothing stops
            player.state(stamp, base_R_C, force_base, force_error=1.5, selection_z=0.0, position_error=error)
            player.spin(0.02)

        received = _collect(client, lambda r: any(t == stamps[-1] for t, _ in r.get(PLOT_TOPIC, []))
                            and any(t == stamps[-1] for t, _ in r.get(FORCES_TOPIC, []))
                            and any(t == stamps[-1] for t, m in r.get(TF_TOPIC, []) if len(m.transforms) > 1),
                            "the last state's plot, forces and links")
    finally:
        client.close()

    # The first state of each 50 ms of stamps, whatever the wall clock did: 1.00, 1.05, 1.10, 1.15,
    # 1.20 s; the NaN joint state at 1.05 s is skipped, so the links show 1.06 s in its place.
    plot_stamps = [t for t, _ in received[PLOT_TOPIC] if t >= stamps[0]]
    assert plot_stamps == stamps[::5]
    link_messages = [(t, m) for t, m in received[TF_TOPIC] if len(m.transforms) > 1 and t >= stamps[0]]
    assert [t for t, _ in link_messages] == [stamps[0], stamps[6], stamps[10], stamps[15], stamps[20]]
    assert view.alive()
    assert "non-finite position" in view.output()

    # The links: a tree rooted at the base, whose tool is where Pinocchio puts it at Q.
    transforms = {t.child_frame_id: (t.parent_frame_id, _se3(t)) for t in link_messages[-1][1].transforms}
    root, base_T_tool = _tool_from_transforms(transforms)
    arm = Arm()
    arm.place(Q)
    assert root == "base"
    np.testing.assert_allclose(base_T_tool.translation, arm.base_p_tool, atol=1e-9)
    np.testing.assert_allclose(base_T_tool.rotation, arm.base_R_tool, atol=1e-9)
    urdf = ET.fromstring(received[DESCRIPTION_TOPIC][-1][1]["data"])
    assert {j.get("name") for j in urdf.findall("joint")} >= set(ARM_JOINTS)
    assert {j.find("child").get("link") for j in urdf.findall("joint")} <= set(transforms)

    # C at the tool, as the state gave it.
    (c_stamp, c_message), = [(t, m) for t, m in received[TF_TOPIC] if len(m.transforms) == 1 and t == stamps[-1]]
    c = c_message.transforms[0]
    assert (c.parent_frame_id, c.child_frame_id) == ("base", CONSTRAINT_FRAME)
    np.testing.assert_allclose(_se3(c).rotation, base_R_C, atol=1e-9)
    np.testing.assert_allclose(_se3(c).translation, [0.7, -0.3, 0.0], atol=1e-12)

    # The arrows: the sensed force, and the desired force F_d = F_z + (F_d - F_z) along C's z.
    forces = [m for t, m in received[FORCES_TOPIC] if t == stamps[-1]][0]
    sensed, desired = forces.entities[0].arrows
    force_z = base_R_C[:, 2] @ force_base
    for arrow, vector in ((sensed, force_base), (desired, (force_z + 1.5) * base_R_C[:, 2])):
        o = arrow.pose.orientation
        direction = Rotation.from_quat([o.x, o.y, o.z, o.w]).apply([1.0, 0.0, 0.0])
        np.testing.assert_allclose(direction, vector / np.linalg.norm(vector), atol=1e-9)
        np.testing.assert_allclose(arrow.shaft_length + arrow.head_length, FORCE_SCALE * np.linalg.norm(vector),
                                   rtol=1e-9)

    # The plot: the force along C's z, F_d, S_z, and the position error without its part along
    # C's z (force-controlled there, S_z = 0).
    plot = received[PLOT_TOPIC][-1][1]
    assert plot["force_z"] == pytest.approx(force_z, abs=1e-12)
    assert plot["force_desired"] == pytest.approx(force_z + 1.5, abs=1e-12)
    assert plot["selection_z"] == 0.0
    along = error @ base_R_C[:, 2]
    assert plot["position_error"] == pytest.approx(np.linalg.norm(error - along * base_R_C[:, 2]), abs=1e-12)

    # The bowl's scene: the table top, the bowl's wire frame, the tool.
    scene = received[SCENE_TOPIC][-1][1]
    assert [e.id for e in scene.entities] == ["table", "bowl", "tool"]


def test_robot_description_is_latched_and_sigterm_stops_the_view_with_a_readable_recording(start_node, rclpy_node, tmp_path):
    import signal

    import rclpy
    from mcap.reader import make_reader
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    recording = tmp_path / "view.mcap"
    view, url = _start_view(start_node, "viz", "-p", f"mcap_path:={recording}")
    player = GraphPlayer(rclpy_node)
    client = FoxgloveClient(url)
    try:
        client.wait_for_channels(TOPICS, WALL_LIMIT)
        client.subscribe([TF_TOPIC])
        # Joint states until the view has shown one (discovery takes its time).
        end = time.monotonic() + WALL_LIMIT
        while client.receive(timeout=0.05) is None:
            assert time.monotonic() < end, f"the view showed no joint state in {WALL_LIMIT} s"
            player.joints(0)
            player.spin(0.05)
    finally:
        client.close()
    got: list[str] = []
    sub = rclpy_node.create_subscription(String, "/robot_description", lambda m: got.append(m.data), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    try:
        end = time.monotonic() + WALL_LIMIT
        while not got:
            assert time.monotonic() < end, f"no /robot_description within {WALL_LIMIT} s"
            rclpy.spin_once(rclpy_node, timeout_sec=0.05)
    finally:
        rclpy_node.destroy_subscription(sub)
    root = ET.fromstring(got[0])
    assert root.tag == "robot" and root.get("name") == "baxter"
    assert all(root.find(f"joint[@name='{j}']") is not None for j in ARM_JOINTS)
    # SIGTERM stops it within STOP_BOUND, cleanly, as every node (tests/graph/test_shutdown.py), and
    # the recording is closed.  Not among test_shutdown's loaded graph: five processes
    # stopping at once on 2 cores put the DMP server's own stop over its 2 s.
    sent = time.monotonic()
    assert view.stop(signal.SIGTERM) == 0
    assert time.monotonic() - sent <= STOP_BOUND
    assert "Traceback" not in view.output()
    with recording.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, "the recording has no summary: it was not closed"
    # Channels with messages: the description, the scene (the workspace) and the links (the joint state).
    assert {c.topic for c in summary.channels.values()} == {DESCRIPTION_TOPIC, SCENE_TOPIC, TF_TOPIC}


def test_the_view_beside_the_real_loop_shows_the_simulated_tool_and_the_sensed_force(start_node, rclpy_node, tmp_path):
    """With the 1 kHz loop (lockstep, gravity compensation), the tool the view's links give at a
    stamp is the simulator's (/sim/tool_pose, MuJoCo) at it, and the sensed-force arrow is the
    controller state's force at its stamp."""
    import rclpy
    from dmp_hfpc_msgs.msg import ControllerState
    from geometry_msgs.msg import PoseStamped
    start_node(["bash", str(ROOT / "scripts" / "loop.sh"), "-p", "surface:=sandpaper", "-p", "start_pose:=slide"],
               "loop", cwd=tmp_path)
    _, url = _start_view(start_node)

    def _key(stamp) -> int:
        return stamp.sec * 1_000_000_000 + stamp.nanosec
    poses: dict[int, object] = {}
    states: dict[int, object] = {}
    subs = [rclpy_node.create_subscription(PoseStamped, "/sim/tool_pose",
                                           lambda m: poses.__setitem__(_key(m.header.stamp), m.pose), 100),
            rclpy_node.create_subscription(ControllerState, "/hybrid_controller/state",
                                           lambda m: states.__setitem__(_key(m.state_stamp), m), 100)]
    client = FoxgloveClient(url)
    received: dict[str, list] = {}

    def matched():
        links = [(t, m) for t, m in received.get(TF_TOPIC, []) if len(m.transforms) > 1 and t in poses]
        forces = [(t, m) for t, m in received.get(FORCES_TOPIC, []) if t in states]
        return (links[-1], forces[-1]) if links and forces else None
    try:
        client.wait_for_channels(TOPICS, WALL_LIMIT)
        client.subscribe([TF_TOPIC, FORCES_TOPIC])
        end = time.monotonic() + WALL_LIMIT
        while matched() is None:
            assert time.monotonic() < end, (f"no shown links or forces matched the simulator's poses or the "
                                            f"controller's states in {WALL_LIMIT} s")
            rclpy.spin_once(rclpy_node, timeout_sec=0.0)
            message = client.receive(timeout=0.02)
            if message is not None:
                topic, log_time, payload = message
                received.setdefault(topic, []).append((log_time, decode(client.channels[topic], payload)))
    finally:
        client.close()
        for sub in subs:
            rclpy_node.destroy_subscription(sub)
    (link_stamp, link_message), (force_stamp, force_message) = matched()
    transforms = {t.child_frame_id: (t.parent_frame_id, _se3(t)) for t in link_message.transforms}
    _, base_T_tool = _tool_from_transforms(transforms)
    pose = poses[link_stamp]
    p, o = pose.position, pose.orientation
    # MuJoCo's tool and Pinocchio's agree to 1e-12 m (tests/unit/sim/test_world.py).
    np.testing.assert_allclose(base_T_tool.translation, [p.x, p.y, p.z], atol=1e-9)
    np.testing.assert_allclose(base_T_tool.rotation, Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix(), atol=1e-8)
    f = states[force_stamp].wrench_base.force
    force = np.array([f.x, f.y, f.z])
    arrows = force_message.entities[0].arrows
    if np.linalg.norm(force) * FORCE_SCALE < 1e-6:
        assert len(arrows) == 0
    else:
        (arrow,) = arrows                   # no command in gravity compensation: no desired force
        o = arrow.pose.orientation
        direction = Rotation.from_quat([o.x, o.y, o.z, o.w]).apply([1.0, 0.0, 0.0])
        np.testing.assert_allclose(direction, force / np.linalg.norm(force), atol=1e-6)
        np.testing.assert_allclose(arrow.shaft_length + arrow.head_length, FORCE_SCALE * np.linalg.norm(force),
                                   rtol=1e-6)
