"""Pairing each joint state with the F/T reading of the same simulator step.

The simulator publishes a step's wrench, then its joint state, on two topics; DDS
orders messages within a topic, not across topics, so a node may see a state
before its reading.  A node that used "the latest reading" would then compute
with the previous step's, and what it computes would depend on the CPU's load.
`StatePairing` hands out states in order (`first_ready`, then `pop_first`), each with the reading stamped like it
(or, where that reading was lost, the newest one before it).

The simulator also publishes both in one dmp_hfpc_msgs/ArmState; a node that takes
that (`state_input` "arm_state", the default) gets each state with its reading and
waits for nothing.  "joint_states" is for a robot whose drivers publish the two
topics apart (ros2_control's joint_state_broadcaster and
force_torque_sensor_broadcaster).  `subscribe_state_input` subscribes a node either way.
"""
from __future__ import annotations

from collections import deque
from typing import Callable

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from dmp_hfpc_msgs.msg import ArmState

from .conversions import decode, stamp_ns, wrench_values

KEEP = 64         # readings kept waiting for their state (64 ms at 1 kHz)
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


class StatePairing:
    def __init__(self) -> None:
        self._readings: dict[int, np.ndarray] = {}
        self._order: deque[int] = deque()
        self._states: deque = deque()
        self.newest_reading_ns = -1

    def add_reading(self, stamp_ns: int, values: np.ndarray) -> None:
        self._readings[stamp_ns] = values
        self._order.append(stamp_ns)
        self.newest_reading_ns = max(self.newest_reading_ns, stamp_ns)
        while len(self._order) > KEEP:
            self._readings.pop(self._order.popleft(), None)

    def add_state(self, stamp_ns: int, state) -> None:
        self._states.append((stamp_ns, state))

    @property
    def waiting(self) -> int:
        return len(self._states)

    def first_ready(self):
        """(stamp ns, state, reading) of the first waiting state if its reading is in
        (a state whose reading was lost gets the newest earlier one), else None.  Until
        the first reading arrives, states come with reading None: at start-up the
        reading topic may match after the states' topic, and nothing is waited for.
        A state older than every reading kept comes with reading None too: readings
        arrive in order, so its own is lost, and one of a later step is no reading of
        its (a node whose queues overflowed waited for it for ever)."""
        if not self._states:
            return None
        stamp, state = self._states[0]
        reading = self._readings.get(stamp)
        if reading is None and self.newest_reading_ns < 0:
            return stamp, state, None          # no reading yet at all (the topic is still matching)
        if reading is None:
            if self.newest_reading_ns < stamp:
                return None
            earlier = [s for s in self._order if s < stamp]
            if not earlier:
                return stamp, state, None
            reading = self._readings[max(earlier)]
        return stamp, state, reading

    def pop_first(self) -> None:
        self._states.popleft()

    def take_oldest(self, fallback: np.ndarray):
        """Give up waiting for the first state's reading (a watchdog): (stamp, state, reading)."""
        stamp, state = self._states.popleft()
        return stamp, state, self._readings.get(stamp, fallback)
