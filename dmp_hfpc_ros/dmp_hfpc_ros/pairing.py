"""A node's 1 kHz input: each joint state and the F/T reading of its step.

The simulator publishes both in one dmp_hfpc_msgs/ArmState; a node that takes
that (`state_input` "arm_state", the default) gets each state with its reading and
waits for nothing.  The two topics apart are paired by dmp_hfpc.loop.pairing.StatePairing.  "joint_states" is for a robot whose drivers publish the two
topics apart (ros2_control's joint_state_broadcaster and
force_torque_sensor_broadcaster).  `subscribe_state_input` subscribes a node either way.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from dmp_hfpc_msgs.msg import ArmState

from .conversions import decode, stamp_ns, wrench_values

STATE_INPUTS = ("arm_state", "joint_states")
ARM_STATE_TOPIC = "/arm_state"


def subscribe_state_input(node, state_input: str, wrench_topic: str, qos,
                          on_reading: Callable[[int, np.ndarray], None], on_state: Callable[[int, object], None]):
    """Subscribe `node` to its 1 kHz input (raw CDR, decoded here): on_reading(stamp ns,
    (6,) F/T reading, sensor axes) and on_state(stamp ns, decoded message with header,
    name, position, velocity) are called as the data come; for an ArmState, the reading
    first.  ValueError for an unknown state_input."""
    if state_input not in STATE_INPUTS:
        raise ValueError(f"state_input must be one of {STATE_INPUTS}, got {state_input!r}")
    if state_input == "arm_state":
        def on_arm_state(data: bytes) -> None:
            msg = decode(data, ArmState)
            stamp = stamp_ns(msg.header.stamp)
            on_reading(stamp, wrench_values(msg.wrench))
            on_state(stamp, msg)
        node.create_subscription(ArmState, ARM_STATE_TOPIC, on_arm_state, qos, raw=True)
        return

    def on_wrench(data: bytes) -> None:
        msg = decode(data, WrenchStamped)
        on_reading(stamp_ns(msg.header.stamp), wrench_values(msg.wrench))

    def on_joint_state(data: bytes) -> None:
        msg = decode(data, JointState)
        on_state(stamp_ns(msg.header.stamp), msg)
    node.create_subscription(WrenchStamped, wrench_topic, on_wrench, qos, raw=True)
    node.create_subscription(JointState, "/joint_states", on_joint_state, qos, raw=True)
