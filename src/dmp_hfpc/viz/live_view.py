"""A live view in Foxglove: a WebSocket server (the foxglove-sdk package) showing the arm,
the tool and the scene, the constraint frame C, and the sensed and desired force.

Channels (Foxglove topics) and what the layout (`layout()`, shipped as
config/foxglove_layout.json) does with them:
- /robot_description: the URDF (JSON std_msgs/msg/String), for the 3D panel's URDF
  layer; its meshes are served from package:// URIs by the asset handler.
- /tf: foxglove.FrameTransforms, parent_T_child for every URDF joint (as
  robot_state_publisher publishes them), the hand's "ft_sensor" and "tool" frames, and
  "constraint_frame": C's axes at the tool, base_R_C.
- /scene: foxglove.SceneUpdate, the table top (and the bowl's rim and wall) in "base",
  the tool's shaft and sphere in "ft_sensor".
- /forces: foxglove.SceneUpdate, the sensed force (red) and the desired force along C's
  z (green) as arrows from the tool, force_scale m per N.
- /plot: JSON, per shown controller state: the force along C's z and the desired force
  (N), S_z, and the position error on the position-controlled axes (m).

Everything is stamped with the state's stamp (sim time in simulation).  Of the joint
states, and of the controller states, the first in each `period` of stamps (k period <=
stamp < (k + 1) period) is shown: what is shown depends on the data, not on the CPU's load.
The view can also record its channels to an MCAP file, which the same layout opens.
No ROS here: dmp_hfpc_viz's node feeds it from the graph's topics.
"""
from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import foxglove
import foxglove.layouts as fl
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform,
                               FrameTransforms, LinePrimitive, LinePrimitiveLineType, Point3, Pose, Quaternion,
                               SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3)

from dmp_hfpc.geometry.quaternion import quat_from_matrix
from dmp_hfpc.execution.metrics import position_errors
from dmp_hfpc.robot.arm import DEFAULT_ROBOT, Arm, urdf_joints
from dmp_hfpc.robot.description import RobotDescription, load_description, resolve_package_uri, urdf_packages
from dmp_hfpc.sim.world import SceneConfig

CONSTRAINT_FRAME = "constraint_frame"
DESCRIPTION_TOPIC, TF_TOPIC, SCENE_TOPIC, FORCES_TOPIC, PLOT_TOPIC = (
    "/robot_description", "/tf", "/scene", "/forces", "/plot")
# Re-sent this often (s of stamps) for clients that connect later: channels keep no history.
RESEND_PERIOD = 1.0
PLOT_SCHEMA = {
    "type": "object",
    "properties": {
        "stamp": {"type": "number", "description": "s, the controller state's stamp"},
        "force_z": {"type": "number", "description": "N, sensed force along C's z"},
        "force_desired": {"type": "number", "description": "N, desired force along C's z"},
        "selection_z": {"type": "number", "description": "S_z: 1 position control, 0 force control"},
        "position_error": {"type": "number", "description": "m, |p_d - p| on the position-controlled axes"},
    },
}
PLOT_SCHEMA_NAME = "dmp_hfpc.LiveViewPlot"
STRING_SCHEMA = foxglove.Schema(name="std_msgs/msg/String", encoding="jsonschema", data=json.dumps(
    {"type": "object", "properties": {"data": {"type": "string"}}}).encode())
SENSED_COLOR, DESIRED_COLOR = Color(r=0.9, g=0.15, b=0.1, a=1.0), Color(r=0.1, g=0.75, b=0.2, a=1.0)


@dataclass(frozen=True)
class ControllerView:
    """One controller state as the view shows it; base frame, m, N.

    force (3,): the sensed force the tool applies.  tool_position (3,); None where the
    controller computed no pose (no hybrid command): the last shown links' tool is used.
    base_R_C (3, 3), force_z and force_desired along C's z, selection_z S_z and
    position_error (3,) p_d - p: the command's, None when there is none (C, the desired
    force and the plot are then not shown)."""

    stamp_ns: int
    force: np.ndarray
    tool_position: np.ndarray | None = None
    base_R_C: np.ndarray | None = None
    force_z: float = 0.0
    force_desired: float = 0.0
    selection_z: float = 1.0
    position_error: np.ndarray | None = None


def _timestamp(stamp_ns: int) -> Timestamp:
    return Timestamp(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def _pose(position=(0.0, 0.0, 0.0), quat_xyzw=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    x, y, z, w = (float(v) for v in quat_xyzw)
    return Pose(position=Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                orientation=Quaternion(x=x, y=y, z=z, w=w))


def _arrow(position: np.ndarray, vector: np.ndarray, scale: float, color: Color) -> ArrowPrimitive | None:
    """An arrow from `position` along `vector` (N), `scale` m per N; None for a zero vector."""
    length = float(np.linalg.norm(vector)) * scale
    if length < 1e-6:
        return None
    # The arrow points along its pose's x axis.
    rotation, _ = Rotation.align_vectors([vector], [[1.0, 0.0, 0.0]])
    head = min(0.02, 0.4 * length)
    return ArrowPrimitive(pose=_pose(position, rotation.as_quat()), shaft_length=length - head,
                          shaft_diameter=0.006, head_length=head, head_diameter=0.016, color=color)


class LiveView:
    """The Foxglove server and its channels; call the show_* methods with the graph's data.

    `period` (s of stamps): of the joint states and of the controller states, the first
    in each period is shown; `force_scale` is the arrows' m per N.  `mcap_path`, if given, records every
    channel into a new MCAP file as well (closed by close())."""

    def __init__(self, arm: Arm | None = None, host: str = "127.0.0.1", port: int = 8765,
                 period: float = 1 / 30, force_scale: float = 0.01, mcap_path: Path | None = None,
                 name: str = "dmp_hfpc"):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period}")
        if not (np.isfinite(force_scale) and force_scale > 0):
            raise ValueError(f"force_scale must be positive (m per N), got {force_scale}")
        if not 0 <= port <= 65535:
            raise ValueError(f"port must be in [0, 65535], got {port}")
        self.arm = arm if arm is not None else Arm()
        self.period_ns, self.force_scale = int(round(period * 1e9)), float(force_scale)
        self.description = self.arm.robot.urdf_text
        self.base_frame = self.arm.robot.base_frame
        self._package_dirs = urdf_packages()
        self.context = foxglove.Context()
        self._description_channel = foxglove.Channel(DESCRIPTION_TOPIC, schema=STRING_SCHEMA,
                                                     message_encoding="json", context=self.context)
        self._tf = FrameTransformsChannel(TF_TOPIC, context=self.context)
        self._scene_channel = SceneUpdateChannel(SCENE_TOPIC, context=self.context)
        self._forces = SceneUpdateChannel(FORCES_TOPIC, context=self.context)
        self._plot = foxglove.Channel(PLOT_TOPIC, schema=foxglove.Schema(
            name=PLOT_SCHEMA_NAME, encoding="jsonschema", data=json.dumps(PLOT_SCHEMA).encode()),
            message_encoding="json", context=self.context)
        self._links: list[FrameTransform] = []
        self._tool_position = np.zeros(3)           # base, m: of the last shown links
        # The stamps' bins of `period` last shown: one state shown per bin, the first in it.
        self._joints_bin = self._state_bin = None
        self._resend_ns: int | None = None          # the stamp of the last re-send of the slow channels
        self._scene: SceneUpdate | None = None
        self._resend = threading.Event()            # a client subscribed: send the slow channels now
        self._mcap = foxglove.open_mcap(mcap_path, context=self.context) if mcap_path is not None else None
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                            asset_handler=self._asset, server_listener=self)

    @property
    def port(self) -> int:
        return self.server.port

    def close(self) -> None:
        self.server.stop()
        if self._mcap is not None:
            self._mcap.close()

    # -- the server's callbacks (its threads) --------------------------------
    def on_subscribe(self, client, channel) -> None:
        self._resend.set()

    def on_unsubscribe(self, client, channel) -> None:
        pass

    def _asset(self, uri: str) -> bytes | None:
        path = resolve_package_uri(uri, self._package_dirs)
        return path.read_bytes() if path is not None else None

    # -- what the graph shows ------------------------------------------------
    def show_scene(self, stamp_ns: int, scene: str, support_min: np.ndarray, support_max: np.ndarray) -> None:
        """The scene the simulator built: its name (world.SCENES) and the table top's
        corners (3,) m, base frame; the bowl, if any, is the simulator's SceneConfig's."""
        support_min, support_max = np.asarray(support_min, float), np.asarray(support_max, float)
        top = support_max[2]
        centre = (support_min + support_max) / 2
        size = support_max - support_min
        table = SceneEntity(frame_id=self.base_frame, id="table", cubes=[CubePrimitive(
            pose=_pose((centre[0], centre[1], top - 0.01)), size=Vector3(x=size[0], y=size[1], z=0.02),
            color=Color(r=0.55, g=0.45, b=0.35, a=1.0))])
        entities = [table]
        if scene == "bowl":
            base_height = self.arm.robot.base_height
            cfg = SceneConfig(scene="bowl", base_height=base_height, table_height=top + base_height)
            bowl_centre, inner = cfg.bowl_sphere
            entities.append(SceneEntity(frame_id=self.base_frame, id="bowl", lines=self._bowl_lines(
                bowl_centre, inner, cfg.bowl_height)))
        entities.append(self._tool_entity())
        self._scene = SceneUpdate(entities=entities)
        self._send_slow(stamp_ns)

    def show_joints(self, stamp_ns: int, q: np.ndarray) -> bool:
        """The arm's links at q (nq,) rad, if the first state in its period. True if shown."""
        if stamp_ns // self.period_ns == self._joints_bin:
            return False
        self._joints_bin = stamp_ns // self.period_ns
        ts = _timestamp(stamp_ns)
        self._links = [FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                                      translation=Vector3(x=M.translation[0], y=M.translation[1], z=M.translation[2]),
                                      rotation=_quaternion(M.rotation))
                       for parent, child, M in self.arm.link_transforms(q)]
        self._tf.log(FrameTransforms(transforms=self._links), log_time=stamp_ns)
        self.arm.place(q)
        self._tool_position = self.arm.base_p_tool.copy()
        self._maybe_resend(stamp_ns)
        return True

    def show_controller(self, state: ControllerView) -> bool:
        """C at the tool, the force arrows and the plot's values, if the first state in its
        period. True if shown."""
        stamp_ns = state.stamp_ns
        if stamp_ns // self.period_ns == self._state_bin:
            return False
        self._state_bin = stamp_ns // self.period_ns
        ts = _timestamp(stamp_ns)
        p = np.asarray(state.tool_position, float) if state.tool_position is not None else self._tool_position
        arrows = [_arrow(p, np.asarray(state.force, float), self.force_scale, SENSED_COLOR)]
        if state.base_R_C is not None:
            base_R_C = np.asarray(state.base_R_C, float)
            self._tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=ts, parent_frame_id=self.base_frame, child_frame_id=CONSTRAINT_FRAME,
                translation=Vector3(x=p[0], y=p[1], z=p[2]), rotation=_quaternion(base_R_C))]), log_time=stamp_ns)
            arrows.append(_arrow(p, state.force_desired * base_R_C[:, 2], self.force_scale, DESIRED_COLOR))
            error = position_errors(np.asarray(state.position_error, float)[None], base_R_C[:, 2][None],
                                    np.array([state.selection_z]))[0]
            self._plot.log({"stamp": stamp_ns * 1e-9, "force_z": float(state.force_z),
                            "force_desired": float(state.force_desired), "selection_z": float(state.selection_z),
                            "position_error": float(error)}, log_time=stamp_ns)
        self._forces.log(SceneUpdate(entities=[SceneEntity(
            timestamp=ts, frame_id=self.base_frame, id="forces", arrows=[a for a in arrows if a is not None])]),
            log_time=stamp_ns)
        self._maybe_resend(stamp_ns)
        return True

    # -- parts ---------------------------------------------------------------
    def _maybe_resend(self, stamp_ns: int) -> None:
        if (self._resend.is_set() or self._resend_ns is None
                or not 0 <= stamp_ns - self._resend_ns < int(RESEND_PERIOD * 1e9)):
            self._send_slow(stamp_ns)

    def _send_slow(self, stamp_ns: int) -> None:
        """The description and the scene, which change seldom."""
        self._resend.clear()
        self._resend_ns = stamp_ns
        self._description_channel.log({"data": self.description}, log_time=stamp_ns)
        if self._scene is not None:
            self._scene_channel.log(self._scene, log_time=stamp_ns)

    def _tool_entity(self) -> SceneEntity:
        tool = self.arm.tool
        grey, white = Color(r=0.6, g=0.6, b=0.65, a=1.0), Color(r=0.95, g=0.95, b=0.9, a=1.0)
        d = 2 * tool.shaft_radius
        return SceneEntity(frame_id="ft_sensor", id="tool", frame_locked=True,
                           cylinders=[CylinderPrimitive(pose=_pose((0, 0, tool.shaft_length / 2)),
                                                        size=Vector3(x=d, y=d, z=tool.shaft_length),
                                                        bottom_scale=1.0, top_scale=1.0, color=grey)],
                           spheres=[SpherePrimitive(pose=_pose((0, 0, tool.tip_offset)),
                                                    size=Vector3(x=2 * tool.sphere_radius, y=2 * tool.sphere_radius,
                                                                 z=2 * tool.sphere_radius), color=white)])

    @staticmethod
    def _bowl_lines(centre: np.ndarray, radius: float, rim_height: float) -> list[LinePrimitive]:
        """The bowl's inner surface as a wire frame: circles of latitude from the bottom to
        the rim (rim_height above the sphere's centre) and meridians."""
        blue = Color(r=0.5, g=0.6, b=0.9, a=1.0)
        rim_angle = np.arcsin(np.clip(rim_height / radius, -1.0, 1.0))     # latitude of the rim
        latitudes = np.linspace(-np.pi / 2, rim_angle, 6)[1:]
        azimuths = np.linspace(0.0, 2 * np.pi, 49)

        def point(lat, az):
            return Point3(x=centre[0] + radius * np.cos(lat) * np.cos(az),
                           y=centre[1] + radius * np.cos(lat) * np.sin(az), z=centre[2] + radius * np.sin(lat))
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.003, color=blue,
                               points=[point(lat, az) for az in azimuths]) for lat in latitudes]
        meridian = np.linspace(-np.pi / 2, rim_angle, 12)
        lines += [LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.003, color=blue,
                                points=[point(lat, az) for lat in meridian]) for az in azimuths[:-1:6]]
        return lines


def _quaternion(R: np.ndarray) -> Quaternion:
    w, x, y, z = quat_from_matrix(R)
    return Quaternion(x=x, y=y, z=z, w=w)


def layout(robot: RobotDescription | None = None) -> fl.Layout:
    """The layout the view is made for (config/foxglove_layout.json, the default robot's):
    the 3D scene on the left, the force along C's z with the desired force, S_z and the
    position error plotted on the right."""
    robot = robot if robot is not None else load_description(DEFAULT_ROBOT)
    base_frame = robot.base_frame
    three_d = fl.ThreeDeePanel(title="arm, constraint frame and forces", config=fl.ThreeDeeConfig(
        follow_tf=base_frame,
        topics={DESCRIPTION_TOPIC: fl.BaseRendererUrdfTopicSettings(visible=True, display_mode="visual"),
                SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                FORCES_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
        # Axes for C and the tool only: the links' sixty frames would hide them.
        scene=fl.BaseRendererSceneSettings(transforms=fl.BaseRendererTransforms(show_label=True, axis_size=0.1)),
        transforms={f"frame:{child}": fl.BaseRendererLayerSettingsTransform(visible=child in (CONSTRAINT_FRAME, "tool"))
                    for _, child in urdf_joints(robot) + (("", "ft_sensor"), ("", "tool"), ("", CONSTRAINT_FRAME))}
        | {f"frame:{base_frame}": fl.BaseRendererLayerSettingsTransform(visible=False)},
    ))
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.PlotPanel(title="force along C z (N)", config=fl.PlotConfig(paths=[
            fl.PlotSeries(value=f"{PLOT_TOPIC}.force_z", label="F_z sensed"),
            fl.PlotSeries(value=f"{PLOT_TOPIC}.force_desired", label="F_z desired")]))),
        fl.SplitItem(content=fl.PlotPanel(title="S_z", config=fl.PlotConfig(paths=[
            fl.PlotSeries(value=f"{PLOT_TOPIC}.selection_z", label="S_z")]))),
        fl.SplitItem(content=fl.PlotPanel(title="position error (m)", config=fl.PlotConfig(paths=[
            fl.PlotSeries(value=f"{PLOT_TOPIC}.position_error", label="|p_d - p|, position axes")]))),
    ])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=plots)]))


def main(argv: list[str] | None = None) -> int:
    import argparse
    parser = argparse.ArgumentParser(description="Write the live view's Foxglove layout.")
    parser.add_argument("output", type=Path, help="the layout file to write (JSON)")
    parser.add_argument("--robot", default=DEFAULT_ROBOT,
                        help=f"the arm whose link frames it hides, a description in config/robots (default {DEFAULT_ROBOT})")
    args = parser.parse_args(argv)
    robot = load_description(args.robot)
    args.output.write_text(json.dumps(json.loads(layout(robot).to_json()), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
