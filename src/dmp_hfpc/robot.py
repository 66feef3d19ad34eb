"""Pinocchio model of Baxter's right arm with the wrist F/T sensor and the tool.

The arm comes from the real Baxter URDF shipped in the `example-robot-data`
wheel; `pin.buildReducedModel` locks every joint but right_s0..right_w2.  The
tool is appended to right_w2 at the `right_hand_link` frame: a 6-axis F/T sensor
(Optoforce HEX-E class), a steel shaft and a hard plastic sphere at its tip
(the paper's end effector).  `ToolSpec` is the single description the
simulator also builds from, so both models carry the same masses and frames.

Frames: "base" is the URDF's root (Baxter's base), "ft_sensor" the sensing
frame of the F/T sensor (z along the shaft), "tool" the centre of the sphere
with the same axes.  Jacobians are 6 x 7 in LOCAL_WORLD_ALIGNED convention:
linear velocity of the tool point and angular velocity, both in base axes.
"""
from __future__ import annotations

import functools
import importlib.metadata
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from .ft_sensor import _contact_wrench

ARM_JOINTS = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
HAND_FRAME = "right_hand_link"
STEEL_DENSITY = 7850.0     # kg/m^3
PLASTIC_DENSITY = 1050.0   # kg/m^3, ABS


@dataclass(frozen=True)
class ToolSpec:
    """F/T sensor, steel shaft and plastic sphere, stacked along the hand's z axis (m, kg)."""

    sensor_mass: float = 0.35
    sensor_radius: float = 0.04
    sensor_height: float = 0.035
    shaft_radius: float = 0.005
    shaft_length: float = 0.15
    sphere_radius: float = 0.015

    @property
    def shaft_mass(self) -> float:
        return STEEL_DENSITY * np.pi * self.shaft_radius ** 2 * self.shaft_length

    @property
    def sphere_mass(self) -> float:
        return PLASTIC_DENSITY * 4.0 / 3.0 * np.pi * self.sphere_radius ** 3

    @property
    def tip_offset(self) -> float:
        """Distance (m) from the sensor frame to the sphere's centre along z."""
        return self.shaft_length + self.sphere_radius

    def bodies(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(mass, centre of mass in the sensor frame (3,), inertia about it (3, 3)) per part."""
        r, h = self.sensor_radius, self.sensor_height
        sensor_I = self.sensor_mass * np.diag([(3 * r ** 2 + h ** 2) / 12] * 2 + [r ** 2 / 2])
        rs, L = self.shaft_radius, self.shaft_length
        shaft_I = self.shaft_mass * np.diag([(3 * rs ** 2 + L ** 2) / 12] * 2 + [rs ** 2 / 2])
        sphere_I = self.sphere_mass * 0.4 * self.sphere_radius ** 2 * np.eye(3)
        return [(self.sensor_mass, np.array([0, 0, -h / 2]), sensor_I),
                (self.shaft_mass, np.array([0, 0, L / 2]), shaft_I),
                (self.sphere_mass, np.array([0, 0, self.tip_offset]), sphere_I)]

    @cached_property
    def mass_below_sensor(self) -> float:
        """What the sensor carries (kg): shaft and sphere, for gravity compensation of F/T."""
        return self.shaft_mass + self.sphere_mass

    @cached_property
    def com_below_sensor(self) -> np.ndarray:
        """Centre of mass (3,) m of shaft and sphere in the sensor frame (read every tick)."""
        return self.below_sensor()[1]

    def below_sensor(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass kg, centre of mass (3,) m, inertia about it (3, 3)) of shaft + sphere, sensor frame."""
        parts = self.bodies()[1:]
        mass = sum(m for m, _, _ in parts)
        com = sum(m * c for m, c, _ in parts) / mass
        inertia = np.zeros((3, 3))
        for m, c, I in parts:
            d = c - com
            inertia += I + m * (d @ d * np.eye(3) - np.outer(d, d))
        return mass, com, inertia


@dataclass(frozen=True)
class GravitySpring:
    """Baxter's shoulder springs on right_s1, which the URDF leaves out.

    A linear torsional spring, tau = -stiffness (q_s1 - reference) (N m), fitted
    to the arm's gravity torque on s1 over the table workspace (tool 0.55-0.85 m
    ahead, 0.15-0.55 m right, table height to 0.25 m above it; residual under
    6 N m).  Without it g_s1 reaches 54 N m there, beyond s1's 50 N m effort
    limit.  The simulator builds it as a joint spring, the controller subtracts it.
    """

    joint: str = "right_s1"
    stiffness: float = 24.0        # N m / rad
    reference: float = -2.35       # rad


# The paper's Baxter carries the F/T sensor and tool in place of the electric
# gripper, so the right gripper's links (0.36 kg) are removed from the URDF.
REMOVED_LINKS = ("right_gripper_base_link", "r_gripper_l_finger", "r_gripper_l_finger_tip",
                 "r_gripper_r_finger", "r_gripper_r_finger_tip", "right_gripper")


def baxter_urdf_text(remove: tuple[str, ...] = REMOVED_LINKS) -> str:
    """The Baxter URDF as text, without the links in `remove` and their joints."""
    root = ET.fromstring(baxter_urdf().read_text())
    for link in list(root.findall("link")):
        if link.get("name") in remove:
            root.remove(link)
    for joint in list(root.findall("joint")):
        if joint.find("child").get("link") in remove:
            root.remove(joint)
    return ET.tostring(root, encoding="unicode")


@functools.cache
def baxter_urdf() -> Path:
    """Path of baxter.urdf inside the installed example-robot-data wheel."""
    dist = importlib.metadata.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith("baxter_description/urdf/baxter.urdf"):
            return Path(dist.locate_file(f))
    raise FileNotFoundError("baxter.urdf not found in the example-robot-data package")


@functools.cache
def urdf_joints() -> tuple[tuple[str, str], ...]:
    """(parent link, child link) of every joint of baxter_urdf_text(), in the file's order."""
    root = ET.fromstring(baxter_urdf_text())
    return tuple((j.find("parent").get("link"), j.find("child").get("link")) for j in root.findall("joint"))


def urdf_package_dirs() -> dict[str, Path]:
    """Where the URDF's package:// mesh URIs point: package name -> its directory."""
    return {"example-robot-data": baxter_urdf().parents[3]}


@functools.cache
def _arm_model() -> pin.Model:
    """The right arm's joints of the URDF (the others locked at neutral), built once per
    process (~13 ms) and copied by each BaxterArm, which adds its tool."""
    full = pin.buildModelFromXML(baxter_urdf_text())
    keep = {full.getJointId(name) for name in ARM_JOINTS}
    locked = [j for j in range(1, full.njoints) if j not in keep]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


class BaxterArm:
    """The 7-DoF right arm + tool: model and data kept apart, frames named once."""

    def __init__(self, tool: ToolSpec = ToolSpec(), spring: GravitySpring | None = GravitySpring()):
        self.model = _arm_model().copy()
        self.tool = tool
        self.spring = spring
        self._spring_index = ARM_JOINTS.index(spring.joint) if spring is not None else None
        hand = self.model.frames[self.model.getFrameId(HAND_FRAME)]
        joint = hand.parentJoint
        for mass, com, inertia in tool.bodies():
            placement = hand.placement * pin.SE3(np.eye(3), com)
            body = pin.Inertia(mass, np.zeros(3), placement.rotation @ inertia @ placement.rotation.T)
            self.model.appendBodyToJoint(joint, body, pin.SE3(np.eye(3), placement.translation))
        self.sensor_frame = self.model.addFrame(
            pin.Frame("ft_sensor", joint, hand.placement, pin.FrameType.OP_FRAME))
        self.tool_frame = self.model.addFrame(
            pin.Frame("tool", joint, hand.placement * pin.SE3(np.eye(3), np.array([0, 0, tool.tip_offset])),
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
        (q, dq) (7,) rad, rad/s: what the control law reads each tick.  M^-1 and g alone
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
        contact_wrench), for q (7,) rad."""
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
        publishes them on /tf, then the hand's "ft_sensor" and "tool" frames, at q (7,) rad.
        Uses its own Pinocchio data: the controller's update() is left as it was."""
        if not hasattr(self, "_link_pairs"):
            frame = self.model.getFrameId
            hand = frame(HAND_FRAME)
            self._link_pairs = [(parent, child, frame(parent, pin.BODY), frame(child, pin.BODY))
                                for parent, child in urdf_joints()]
            self._link_pairs += [(HAND_FRAME, "ft_sensor", hand, self.sensor_frame),
                                 (HAND_FRAME, "tool", hand, self.tool_frame)]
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
        """M^-1 (7, 7) by Pinocchio's ABA-based algorithm, at update()'s q."""
        pin.computeMinverse(self.model, self.data, self._q)
        return self._symmetric(self.data.Minv)

    def _symmetric(self, upper: np.ndarray) -> np.ndarray:
        """The symmetric matrix whose upper triangle `upper` holds (a copy)."""
        out = upper.copy()
        out[self._lower] = out.T[self._lower]
        return out

    def spring_torque(self, q: np.ndarray) -> np.ndarray:
        """(7,) passive torque of the shoulder spring at q (N m)."""
        tau = np.zeros(self.nq)
        if self.spring is not None:
            tau[self._spring_index] = self._spring_moment(q)
        return tau

    def _spring_moment(self, q: np.ndarray) -> float:
        """N m on the spring's joint at q (7,) rad (a spring must be set)."""
        return -self.spring.stiffness * (q[self._spring_index] - self.spring.reference)

    def holding_torque(self, q: np.ndarray) -> np.ndarray:
        """(7,) motor torque that holds the arm still at q: g(q) minus the spring."""
        return pin.computeGeneralizedGravity(self.model, self.data, q) - self.spring_torque(q)

    def braking_torque(self, q: np.ndarray, dq: np.ndarray, damping: float, dt: float) -> np.ndarray:
        """(7,) N m: the holding torque at q plus joint damping `damping` (N m s/rad) taken
        implicitly over a step of dt s, -C v+ with v+ = (I + dt M^-1 C)^-1 dq, after
        update(q, dq).  Stable at any damping, where the explicit -C dq is not once
        C dt exceeds twice a joint's inertia (~1e-3 kg m^2 at the wrist roll); passive
        anywhere, near a singularity or a joint limit too."""
        C = damping * np.eye(self.nq)
        v_next = np.linalg.solve(np.eye(self.nq) + dt * self.mass_matrix_inverse() @ C, dq)
        return self.holding_torque(q) - C @ v_next

    def coriolis_gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """(7,) N m: C(q, dq) dq + g(q) less the spring, after update(q, dq)."""
        tau = self._nle.copy()
        if self.spring is not None:        # spring_torque's one joint, without its vector of zeros
            tau[self._spring_index] -= self._spring_moment(q)
        return tau

    def inverse_kinematics(self, position: np.ndarray, rotation: np.ndarray, q0: np.ndarray,
                           tolerance: float = 1e-6, max_iterations: int = 500) -> np.ndarray:
        """Joint angles (7,) putting the tool at position (3,) m and rotation (3, 3), base.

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
