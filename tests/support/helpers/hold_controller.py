"""A trivial controller for graph tests and the lockstep benchmark: answers every
/joint_states with the holding torque (gravity less the shoulder spring, from the
core's Pinocchio model) stamped with the state it answers."""
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

import numpy as np

from dmp_hfpc.robot.arm import ARM_JOINTS, Arm
from dmp_hfpc_msgs.msg import JointEffortCommand
from dmp_hfpc_ros.spinning import spin_events


def main() -> None:
    rclpy.init()
    node = Node("hold_controller")
    arm = Arm()
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointEffortCommand, "/hybrid_controller/effort_command", qos)
    cmd = JointEffortCommand()
    cmd.name = list(ARM_JOINTS)

    def answer(js: JointState) -> None:
        q = np.array(js.position)
        arm.update(q, np.array(js.velocity))
        cmd.header.stamp = js.header.stamp
        cmd.state_stamp = js.header.stamp
        cmd.effort = arm.holding_torque(q).tolist()
        pub.publish(cmd)

    node.create_subscription(JointState, "/joint_states", answer, qos)
    spin_events(node)


if __name__ == "__main__":
    main()
