"""Pinocchio model of a described arm with the wrist F/T sensor and the tool.

The arm comes from its description (dmp_hfpc.robot.description, config/robots/):
Baxter's right arm by default, from the real Baxter URDF shipped in the
`example-robot-data` wheel.  `pin.buildReducedModel` locks every joint but the
description's.  The tool is appended to the flange's joint at the sensor mount: a
6-axis F/T sensor (Optoforce HEX-E class), a steel shaft and a hard plastic sphere
at its tip (the paper's end effector).  The description is the single source the
simulator also builds from, so both models carry the same masses and frames.

Frames: the base frame is the URDF's root (Baxter's "base"), "ft_sensor" the
sensing frame of the F/T sensor (z along the shaft), "tool" the centre of the
sphere with the same axes.  Jacobians are 6 x nq in LOCAL_WORLD_ALIGNED
convention: linear velocity of the tool point and angular velocity, both in base
axes.
"""
from __future__ import annotations

import functools
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from dmp_hfpc.robot.ft_sensor import _contact_wrench
from dmp_hfpc.robot.description import DescriptionError, RobotDescription, load_description

DEFAULT_ROBOT = "baxter"
# The default description's joints (the tests that play Baxter's graph name them).
ARM_JOINTS = load_description(DEFAULT_ROBOT).joints


@functools.cache
def urdf_joints(robot: RobotDescription) -> tuple[tuple[str, str], ...]:
    """(parent link, child link) of every joint of the robot's URDF, in the file's order."""
    root = ET.fromstring(robot.urdf_text)
    return tuple((j.find("parent").get("link"), j.find("child").get("link")) for j in root.findall("joint"))


@functools.cache
def _arm_model(robot: RobotDescription) -> pin.Model:
    """The description's joints of its URDF (the others locked at neutral), built once per
    process and description (~13 ms for Baxter) and copied by each Arm, which adds its tool."""
    full = pin.buildModelFromXML(robot.urdf_text)
    keep = [full.getJointId(name) for name in robot.joints]
    if keep != sorted(keep):
        order = [full.names[j] for j in sorted(keep)]
        raise DescriptionError(f"{robot.source}: joints: must be in the URDF's order from the base, {order}")
    locked = [j for j in range(1, full.njoints) if j not in keep]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def sensor_placement(robot: RobotDescription) -> pin.SE3:
    """flange_T_sensor: where the description mounts the F/T sensor on the flange."""
    return pin.SE3(pin.rpy.rpyToMatrix(*robot.sensor_rpy), np.array(robot.sensor_xyz))


class Arm:
    """The described arm + tool: model and data kept apart, frames named once.

    Built from a RobotDescription (config/robots/<name>.yaml; Baxter's right arm by
    default): its joints, the F/T sensor at its mount on the flange, the tool below it,
    and its gravity spring, if any."""

    def __init__(self, robot: RobotDescription | None = None):
        self.robot = robot if robot is not None else load_description(DEFAULT_ROBOT)
        self.model = _arm_model(self.robot).copy()
        self.tool = tool = self.robot.tool
        self.spring = spring = self.robot.spring
        self._spring_index = self.robot.joints.index(spring.joint) if spring is not None else None
        flange = self.model.frames[self.model.getFrameId(self.robot.flange_frame)]
        joint = flange.parentJoint
        sensor = flange.placement * sensor_placement(self.robot)       # in the joint's frame
        for mass, com, inertia in tool.bodies():
            placement = sensor * pin.SE3(np.eye(3), com)
            body = pin.Inertia(mass, np.zeros(3), placement.rotation @ inertia @ placement.rotation.T)
            self.model.appendBodyToJoint(joint, body, pin.SE3(np.eye(3), placement.translation))
        self.sensor_frame = self.model.addFrame(pin.Frame("ft_sensor", joint, sensor, pin.FrameType.OP_FRAME))
        self.tool_frame = self.model.addFrame(
            pin.Frame("tool", joint, sensor * pin.SE3(np.eye(3), np.array([0, 0, tool.tip_offset])),
                      pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        # Views into data.oMf (a vector of fixed size): they read each update() or place().
        base_T_tool, base_T_sensor = self.data.oMf[self.tool_frame], self.data.oMf[self.sensor_frame]
        self.base_R_tool, self.base_p_tool = base_T_tool.rotation, base_T_tool.translation
        self.base_R_sensor = base_T_sensor.rotation
        # Views too: M with its upper triangle filled (update()), and C dq + g with the spring left in.
        self.mass_matrix_upper, self._nle = self.data.M, self.data.nle
        self._q = pin.neutral(self.model)                       # update()'s
        self._lower = np.tril_indices(self.model.nq, -1)      # Pinocchio fills the upper triangles
        self.effort_limit = self.model.effortLimit.copy()
        # ft_sensor.contact_wrench's tool arguments, converted once: it runs every tick.
        self._mass_below_sensor, self._com_below_sensor = float(tool.mass_below_sensor), \
            np.asarray(tool.com_below_sensor, dtype=float)
        self.velocity_limit = self.model.velocityLimit.copy()        # rad/s, the URDF's
        self.lower, self.upper = self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()
        self.update(self._q, np.zeros(self.model.nv))

    @property
    def nq(self) -> int:
        return self.model.nq

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Kinematics, the tool's and sensor's frames, Jacobians, mass matrix and C dq + g for
        (q, dq) (nq,) rad, rad/s: what the control law reads each tick.  M^-1 and g alone
        are computed when asked for."""
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, dq)
        pin.updateFramePlacement(m, d, self.tool_frame)
        pin.updateFramePlacement(m, d, self.sensor_frame)
        self._q = q
        # The law's terms, read as attributes (the accessors below return them).
        self.tool_jacobian = pin.getFrameJacobian(m, d, self.tool_frame, pin.LOCAL_WORLD_ALIGNED)
        self.tool_jdot_qdot = pin.getFrameClassicalAcceleration(m, d, self.tool_frame, pin.LOCAL_WORLD_ALIGNED).vector
        self.coriolis_gravity = self.coriolis_gravity_torque(q)

    def place(self, q: np.ndarray) -> None:
        """The tool's and sensor's frames only (the only ones read: tool_pose and
        contact_wrench), for q (nq,) rad."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacement(m, d, self.tool_frame)
        pin.updateFramePlacement(m, d, self.sensor_frame)

    def tool_pose(self) -> pin.SE3:
        """base_T_tool after update() or place()."""
        return self.data.oMf[self.tool_frame]

    def placements(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each row of qs (n, 7) rad: the tool's position (n, 3) m and rotation
        (n, 3, 3), and base_R_sensor (n, 3, 3), base frame (place() at each)."""
        n = len(qs)
        position, rotation, sensor = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3, 3))
        m, d, tool_frame, sensor_frame = self.model, self.data, self.tool_frame, self.sensor_frame
        base_p_tool, base_R_tool, base_R_sensor = self.base_p_tool, self.base_R_tool, self.base_R_sensor
        for k in range(n):
            pin.forwardKinematics(m, d, qs[k])
            pin.updateFramePlacement(m, d, tool_frame)
            pin.updateFramePlacement(m, d, sensor_frame)
            position[k], rotation[k], sensor[k] = base_p_tool, base_R_tool, base_R_sensor
        return position, rotation, sensor

    def link_transforms(self, q: np.ndarray) -> list[tuple[str, str, pin.SE3]]:
        """(parent, child, parent_T_child) for every joint of the URDF, as robot_state_publisher
        publishes them on /tf, then the flange's "ft_sensor" and "tool" frames, at q (nq,) rad.
        Uses its own Pinocchio data: the controller's update() is left as it was."""
        if not hasattr(self, "_link_pairs"):
            frame = self.model.getFrameId
            flange_name = self.robot.flange_frame
            flange = frame(flange_name)
            self._link_pairs = [(parent, child, frame(parent, pin.BODY), frame(child, pin.BODY))
                                for parent, child in urdf_joints(self.robot)]
            self._link_pairs += [(flange_name, "ft_sensor", flange, self.sensor_frame),
                                 (flange_name, "tool", flange, self.tool_frame)]
            self._link_data = self.model.createData()
        d = self._link_data
        pin.framesForwardKinematics(self.model, d, np.asarray(q, dtype=float))
        return [(parent, child, d.oMf[i].actInv(d.oMf[j])) for parent, child, i, j in self._link_pairs]

    def contact_wrench(self, reading: np.ndarray) -> np.ndarray:
        """(6,) tool-on-environment wrench, base axes, from a tared F/T reading (6,) in
        sensor axes, after update() or place(): the tool's weight below the sensor removed."""
        return _contact_wrench(np.asarray(reading, dtype=float), self.base_R_sensor, self._mass_below_sensor,
                               self._com_below_sensor)

    def jacobian(self) -> np.ndarray:
        """(6, 7) tool Jacobian, LOCAL_WORLD_ALIGNED, at update()'s q (tool_jacobian; not to be changed)."""
        return self.tool_jacobian

    def jdot_qdot(self) -> np.ndarray:
        """(6,) dJ/dt dq of the tool point (classical acceleration at zero ddq), at update()'s
        q, dq (tool_jdot_qdot; not to be changed)."""
        return self.tool_jdot_qdot

    def mass_matrix(self) -> np.ndarray:
        return self._symmetric(self.data.M)

    def mass_matrix_inverse(self) -> np.ndarray:
        """M^-1 (nq, nq) by Pinocchio's ABA-based algorithm, at update()'s q."""
        pin.computeMinverse(self.model, self.data, self._q)
        return self._symmetric(self.data.Minv)

    def _symmetric(self, upper: np.ndarray) -> np.ndarray:
        """The symmetric matrix whose upper triangle `upper` holds (a copy)."""
        out = upper.copy()
        out[self._lower] = out.T[self._lower]
        return out

    def spring_torque(self, q: np.ndarray) -> np.ndarray:
        """(nq,) passive torque of the gravity spring, if any, at q (N m)."""
        tau = np.zeros(self.nq)
        if self.spring is not None:
            tau[self._spring_index] = self._spring_moment(q)
        return tau

    def _spring_moment(self, q: np.ndarray) -> float:
        """N m on the spring's joint at q (nq,) rad (a spring must be set)."""
        return -self.spring.stiffness * (q[self._spring_index] - self.spring.reference)

    def holding_torque(self, q: np.ndarray) -> np.ndarray:
        """(nq,) motor torque that holds the arm still at q: g(q) minus the spring."""
        return pin.computeGeneralizedGravity(self.model, self.data, q) - self.spring_torque(q)

    def braking_torque(self, q: np.ndarray, dq: np.ndarray, damping: float, dt: float) -> np.ndarray:
        """(nq,) N m: the holding torque at q plus joint damping `damping` (N m s/rad) taken
        implicitly over a step of dt s, -C v+ with v+ = (I + dt M^-1 C)^-1 dq, after
        update(q, dq).  Stable at any damping, where the explicit -C dq is not once
        C dt exceeds twice a joint's inertia (~1e-3 kg m^2 at the wrist roll); passive
        anywhere, near a singularity or a joint limit too."""
        C = damping * np.eye(self.nq)
        v_next = np.linalg.solve(np.eye(self.nq) + dt * self.mass_matrix_inverse() @ C, dq)
        return self.holding_torque(q) - C @ v_next

    def coriolis_gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """(nq,) N m: C(q, dq) dq + g(q) less the spring, after update(q, dq)."""
        tau = self._nle.copy()
        if self.spring is not None:        # spring_torque's one joint, without its vector of zeros
            tau[self._spring_index] -= self._spring_moment(q)
        return tau

    def inverse_kinematics(self, position: np.ndarray, rotation: np.ndarray, q0: np.ndarray,
                           tolerance: float = 1e-6, max_iterations: int = 500) -> np.ndarray:
        """Joint angles (nq,) putting the tool at position (3,) m and rotation (3, 3), base.

        Damped least squares from q0, clipped to the joint limits; ValueError if
        it does not converge (unreachable pose).  Leaves the data updated at the
        solution."""
        q = np.clip(np.asarray(q0, float).copy(), self.lower, self.upper)
        target = pin.SE3(np.asarray(rotation, float), np.asarray(position, float))
        err = np.full(6, np.inf)
        for _ in range(max_iterations):
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            x = self.data.oMf[self.tool_frame]
            err = np.concatenate([target.translation - x.translation, pin.log3(target.rotation @ x.rotation.T)])
            if np.linalg.norm(err) < tolerance:
                self.update(q, np.zeros(self.nq))
                return q
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tool_frame, pin.LOCAL_WORLD_ALIGNED)
            step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
            q = np.clip(q + step, self.lower, self.upper)
        raise ValueError(f"inverse kinematics did not converge for tool at {np.round(position, 3)}: "
                         f"residual {np.linalg.norm(err):.2e}")

    def tool_twist(self) -> np.ndarray:
        """(6,) linear and angular velocity of the tool in base axes, after update()."""
        return pin.getFrameVelocity(self.model, self.data, self.tool_frame, pin.LOCAL_WORLD_ALIGNED).vector
