"""The live view's node: a Foxglove WebSocket server (dmp_hfpc.viz.live_view.LiveView) fed
from the graph, and the robot's URDF on /robot_description.

Subscriptions (raw, decoded by rosbags: the first two come at 1 kHz and 200 Hz):
  /joint_states (sensor_msgs/JointState): the arm's links;
  /hybrid_controller/state (dmp_hfpc_msgs/ControllerState): the constraint frame at the
    tool, the sensed and desired force, S_z and the position error;
  /sim/workspace (dmp_hfpc_msgs/Workspace, transient local): the table and the bowl.
Publishes /robot_description (std_msgs/String, transient local), as robot_state_publisher
does, so that any viewer of the graph can draw the arm.

Parameters (config/viz.yaml): host, port, rate (shown states per second of their stamps),
force_scale (m per N), mcap_path (also record the view; "" does not).
A joint state without the arm's joints, or with a non-finite position, and a controller
state with a non-finite value are not shown: a warning says why, once per cause.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from dmp_hfpc.viz.live_view import ControllerView, LiveView
from dmp_hfpc.parameters import ParameterSpec
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc_msgs.msg import ControllerState, Workspace
from dmp_hfpc_ros.conversions import decode, rotation_matrix, stamp_ns, wrench_values
from dmp_hfpc_ros.parameters import declare_parameters
from dmp_hfpc_ros.robot_parameter import declare_robot
from dmp_hfpc_ros.spinning import init, spin_events


# The node's parameters (config/viz.yaml), declared once.
PARAMETERS = (
    ParameterSpec("host", "127.0.0.1", "the WebSocket server's address (0.0.0.0: every interface)"),
    ParameterSpec("port", 8765, "the WebSocket server's port (0: any free one)", 0, 65535),
    ParameterSpec("rate", 30.0, "states per second sent to the app", 0.1, 1000.0),
    ParameterSpec("force_scale", 0.01, "m of arrow per N of force", 0.0),
    ParameterSpec("mcap_path", "", "also record the view into this new MCAP file ('' none)"),
)


def _latched() -> QoSProfile:
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FoxgloveView(Node):
    def __init__(self) -> None:
        super().__init__("live_view")
        values = declare_parameters(self, PARAMETERS)
        host, port, rate = values["host"], values["port"], values["rate"]
        force_scale, mcap_path = values["force_scale"], values["mcap_path"]
        if mcap_path and Path(mcap_path).exists():
            raise ValueError(f"parameter mcap_path: {mcap_path} exists; the view records into a new file")
        self.robot = declare_robot(self)
        self.view = LiveView(Arm(self.robot), host=host, port=port, period=1.0 / rate, force_scale=force_scale,
                             mcap_path=Path(mcap_path) if mcap_path else None)
        self._warned: set[str] = set()
        self._joint_index: dict[str, int] | None = None
        self._names: tuple[str, ...] = ()
        self.pub_description = self.create_publisher(String, "/robot_description", _latched())
        self.pub_description.publish(String(data=self.view.description))
        qos = QoSProfile(depth=10)
        self.create_subscription(JointState, "/joint_states", self._on_joint_state, qos, raw=True)
        self.create_subscription(ControllerState, "/hybrid_controller/state", self._on_controller, qos, raw=True)
        self.create_subscription(Workspace, "/sim/workspace", self._on_workspace, _latched())
        where = f"ws://{host}:{self.view.port}"
        self.get_logger().info(f"Foxglove WebSocket server on {where}"
                               + (f"; recording the view into {mcap_path}" if mcap_path else ""))

    def _warn_once(self, cause: str, text: str) -> None:
        if cause not in self._warned:
            self._warned.add(cause)
            self.get_logger().warning(text)

    def _on_joint_state(self, data: bytes) -> None:
        msg = decode(data, JointState)
        names = tuple(msg.name)
        if names != self._names:
            index = {name: i for i, name in enumerate(names)}
            missing = [j for j in self.robot.joints if j not in index]
            self._names, self._joint_index = names, None if missing else index
            if missing:
                self._warn_once("joints", f"/joint_states lacks the arm's joints {missing}: the links are not shown")
        if self._joint_index is None:
            return
        q = np.array([msg.position[self._joint_index[j]] for j in self.robot.joints])
        if not np.all(np.isfinite(q)):
            self._warn_once("nan joints", "a /joint_states message has a non-finite position: not shown")
            return
        self.view.show_joints(stamp_ns(msg.header.stamp), q)

    def _on_controller(self, data: bytes) -> None:
        msg = decode(data, ControllerState)
        force = wrench_values(msg.wrench_base)[:3]
        if not np.all(np.isfinite(force)):
            self._warn_once("nan state", "a /hybrid_controller/state has a non-finite force: not shown")
            return
        stamp = stamp_ns(msg.state_stamp)
        if msg.mode != ControllerState.MODE_HYBRID:
            # No command: the pose, C and the errors are placeholders (ControllerState.msg).
            self.view.show_controller(ControllerView(stamp_ns=stamp, force=force))
            return
        try:
            base_R_C = rotation_matrix(msg.constraint_frame)
        except ValueError as exc:
            self._warn_once("frame", f"a /hybrid_controller/state has a bad constraint frame: {exc}; not shown")
            return
        p, e = msg.tool_pose.position, msg.position_error
        tool_position, position_error = np.array([p.x, p.y, p.z]), np.array([e.x, e.y, e.z])
        force_z = float(msg.wrench_constraint.force.z)
        values = np.concatenate([tool_position, position_error, [force_z, msg.force_error, msg.selection[2]]])
        if not np.all(np.isfinite(values)):
            self._warn_once("nan state", "a /hybrid_controller/state has a non-finite value: not shown")
            return
        self.view.show_controller(ControllerView(
            stamp_ns=stamp, force=force, tool_position=tool_position, base_R_C=base_R_C,
            # force_error is F_d - F along C's z.
            force_z=force_z, force_desired=force_z + float(msg.force_error), selection_z=float(msg.selection[2]),
            position_error=position_error))

    def _on_workspace(self, msg: Workspace) -> None:
        lo, hi = msg.support_min, msg.support_max
        self.view.show_scene(stamp_ns(msg.header.stamp), msg.scene, np.array([lo.x, lo.y, lo.z]),
                             np.array([hi.x, hi.y, hi.z]))

    def shutdown(self) -> None:
        self.view.close()


def main(args: list[str] | None = None) -> None:
    init(args)
    node = FoxgloveView()
    spin_events(node, on_exit=node.shutdown)


if __name__ == "__main__":
    main()
