"""Echo every dmp_hfpc_msgs message type: /rt/<Type>/ping -> /rt/<Type>/pong.

A separate process, so that a round trip crosses DDS between two processes.
"""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

import dmp_hfpc_msgs.msg as msgs

TYPES = ["HybridCommand", "JointEffortCommand", "ControllerState", "PhaseInfo", "ExecutionMetrics"]


def main() -> None:
    rclpy.init()
    node = Node("message_echo")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    keep = []
    for name in TYPES:
        cls = getattr(msgs, name)
        pub = node.create_publisher(cls, f"/rt/{name}/pong", qos)
        keep.append(node.create_subscription(cls, f"/rt/{name}/ping", pub.publish, qos))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
