"""The controller on a ros2_control robot's topics, with the test's node as the robot:
joint_state_broadcaster's /joint_states (every joint of the robot, in its own order),
force_torque_sensor_broadcaster's wrench, and the commands topic of an
effort_controllers/JointGroupEffortController, std_msgs/Float64MultiArray in that
controller's joint order.  The controller runs as on a robot: realtime (no lockstep),
the broadcasters' topics as its input."""
from __future__ import annotations

import time

import numpy as np
import pytest

from dmp_hfpc.robot.arm import ARM_JOINTS, Arm

from .test_watchdogs import READING, _base_wrench, _wrench_base

pytestmark = pytest.mark.graph

BROADCASTER = "/force_torque_sensor_broadcaster/wrench"
COMMANDS = "/effort_controller/commands"
EFFORT_JOINTS = list(reversed(ARM_JOINTS))        # the effort controller's order, not ours
Q = np.array([0.5, -0.2, 0.0, 1.9, 0.0, 0.9, 0.0])
OTHER_JOINTS = {"head_pan": 0.3, "left_s0": -0.4, "left_e1": 1.2}     # joints the arm's controller ignores
WALL_LIMIT = 60.0


class RobotInterface:
    """The test node as a ros2_control robot: broadcasters out, effort commands in."""

    def __init__(self, node, joints=ARM_JOINTS, q=Q, velocities: bool = True):
        """joints, q: the arm's joints and where they are; without velocities the joint
        states carry none (a broadcaster of an arm with position interfaces only)."""
        from dmp_hfpc_msgs.msg import ControllerState
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.node = node
        self.pub_state = node.create_publisher(JointState, "/joint_states", qos)
        self.pub_wrench = node.create_publisher(WrenchStamped, BROADCASTER, qos)
        self.commands: list[np.ndarray] = []
        self.states: list = []
        self.subs = [node.create_subscription(Float64MultiArray, COMMANDS,
                                              lambda m: self.commands.append(np.array(m.data)), qos),
                     node.create_subscription(ControllerState, "/hybrid_controller/state", self.states.append, qos)]
        self.js, self.wrench = JointState(), WrenchStamped()
        self.wrench.header.frame_id = "ft_sensor"
        # The broadcaster's order: the other joints first, the arm's shuffled among them.
        names = list(OTHER_JOINTS) + [joints[i] for i in np.random.default_rng(0).permutation(len(joints))]
        values = {**OTHER_JOINTS, **dict(zip(joints, q))}
        self.js.name = names
        self.js.position = [float(values[n]) for n in names]
        self.js.velocity = [0.0] * len(names) if velocities else []
        self.js.effort = [0.0] * len(names)
        f, t = self.wrench.wrench.force, self.wrench.wrench.torque
        f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in READING)
        self.k = 0

    def close(self) -> None:
        for sub in self.subs:
            self.node.destroy_subscription(sub)
        self.node.destroy_publisher(self.pub_state)
        self.node.destroy_publisher(self.pub_wrench)

    def publish(self) -> None:
        """One cycle of the controller manager: both broadcasters, stamped alike."""
        sec, nanosec = divmod(self.k * 1_000_000, 1_000_000_000)
        for msg in (self.wrench, self.js):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        self.pub_wrench.publish(self.wrench)
        self.pub_state.publish(self.js)
        self.k += 1

    def run_until(self, done, what: str) -> None:
        import rclpy
        end = time.monotonic() + WALL_LIMIT
        while not done():
            if time.monotonic() > end:
                pytest.fail(f"{what} did not happen within {WALL_LIMIT} s of wall time")
            self.publish()
            rclpy.spin_once(self.node, timeout_sec=0.005)


@pytest.fixture
def robot(rclpy_node):
    r = RobotInterface(rclpy_node)
    yield r
    r.close()


def test_the_controller_drives_a_ros2_control_effort_interface(start_node, robot):
    ctl = start_node(["ros2", "run", "dmp_hfpc_control", "hybrid_controller", "--ros-args",
                      "-p", "state_input:=joint_states", "-p", f"wrench_topic:={BROADCASTER}",
                      "-p", f"effort_command_topic:={COMMANDS}",
                      "-p", f"effort_command_joints:=[{', '.join(EFFORT_JOINTS)}]",
                      "-p", "sync_setpoints:=false", "-p", "state_decimation:=1"], "controller")
    # Gravity compensation (the initial mode): the holding torque at Q, in the effort
    # controller's joint order.
    holding = Arm().holding_torque(Q)
    expected = holding[[ARM_JOINTS.index(n) for n in EFFORT_JOINTS]]
    robot.run_until(lambda: len(robot.commands) >= 50, "50 effort commands")
    for command in robot.commands[-20:]:
        np.testing.assert_allclose(command, expected, atol=1e-9)
    assert not np.allclose(expected, holding)                # the order matters: it is not ours
    # The broadcaster's reading is the one the controller works on: its contact wrench in
    # base, as the in-process code computes it.
    robot.run_until(lambda: robot.states and np.allclose(_wrench_base(robot.states[-1]), _base_wrench(READING),
                                                         atol=1e-9), "the broadcaster's wrench in the controller state")
    assert ctl.alive()


def test_a_ur5_whose_joint_states_carry_no_velocities_is_held_in_gravity_compensation(start_node, rclpy_node):
    """Six joints, and joint states without velocities (taken as zero): the holding
    torque of the UR5's model, in the effort controller's order (a 7-joint zero velocity
    filled in for the missing ones broke the tick on any arm but a 7-joint one)."""
    from dmp_hfpc.robot.description import load_description
    ur5 = load_description("ur5")
    q = np.array(ur5.ik_seed, float)
    order = list(reversed(ur5.joints))
    robot = RobotInterface(rclpy_node, ur5.joints, q, velocities=False)
    try:
        ctl = start_node(["ros2", "run", "dmp_hfpc_control", "hybrid_controller", "--ros-args", "-p", "robot:=ur5",
                          "-p", "state_input:=joint_states", "-p", f"wrench_topic:={BROADCASTER}",
                          "-p", f"effort_command_topic:={COMMANDS}", "-p", f"effort_command_joints:=[{', '.join(order)}]",
                          "-p", "sync_setpoints:=false"], "ur5_controller")
        holding = Arm(ur5).holding_torque(q)
        robot.run_until(lambda: len(robot.commands) >= 50, "50 effort commands from the UR5's controller")
        for command in robot.commands[-20:]:
            assert command.shape == (6,)
            np.testing.assert_allclose(command, holding[[ur5.joints.index(n) for n in order]], atol=1e-9)
        assert ctl.alive()
    finally:
        robot.close()


def test_a_wrong_joint_list_is_refused(start_node):
    bad = start_node(["ros2", "run", "dmp_hfpc_control", "hybrid_controller", "--ros-args",
                      "-p", f"effort_command_topic:={COMMANDS}", "-p", "effort_command_joints:=[right_s0, right_s1]"],
                     "bad_controller")
    assert bad.proc.wait(timeout=60) != 0
    assert "effort_command_joints must name the arm's joints" in bad.output()
