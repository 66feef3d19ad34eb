"""The scene's support surface, for the motion envelope's workspace box: the node's
`support_surface` parameter ([x_min, y_min, z_min, x_max, y_max, z_max], m, base: a
robot's table), else the simulator's /sim/workspace (transient local)."""
from __future__ import annotations

from collections.abc import Callable

from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dmp_hfpc_msgs.msg import Workspace


def follow_support_surface(node, on_surface: Callable[[list, list, str], None]) -> None:
    """Declare `support_surface` and call on_surface(lower (3,), upper (3,), source) with
    the parameter's surface, or with each /sim/workspace message's; a ValueError that
    on_surface raises for a message is logged and the message ignored."""
    node.declare_parameter("support_surface", Parameter.Type.DOUBLE_ARRAY)
    support = node.get_parameter_or("support_surface", None).value
    if support is not None and len(support):
        if len(support) != 6:
            raise ValueError(f"support_surface needs 6 values [x_min, y_min, z_min, x_max, y_max, z_max] "
                             f"(m, base), got {list(support)}")
        on_surface(list(support[:3]), list(support[3:]), "parameter")
        node.get_logger().info(f"workspace about the support surface {list(support)} (parameter)")
        return

    def on_workspace(msg: Workspace) -> None:
        lo, hi = msg.support_min, msg.support_max
        try:
            on_surface([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z], f"the {msg.scene} scene")
        except ValueError as exc:
            node.get_logger().error(f"/sim/workspace ignored: {exc}")
            return
        node.get_logger().info(f"workspace about the {msg.scene} scene's support surface "
                               f"[{lo.x:.3f}, {lo.y:.3f}, {lo.z:.3f}]-[{hi.x:.3f}, {hi.y:.3f}, {hi.z:.3f}] m")
    node.create_subscription(Workspace, "/sim/workspace", on_workspace, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
