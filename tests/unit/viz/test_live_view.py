"""The live view's core (dmp_hfpc.viz.live_view): the layout file, package:// assets, its
errors, and its MCAP recording (read back with the mcap package)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from dmp_hfpc.viz.live_view import CONSTRAINT_FRAME, FORCES_TOPIC, PLOT_TOPIC, TF_TOPIC, ControllerView, LiveView, layout
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.robot.description import resolve_package_uri, urdf_packages

ROOT = Path(__file__).resolve().parents[3]


def test_the_shipped_layout_is_the_one_the_view_is_made_for():
    shipped = json.loads((ROOT / "config" / "foxglove_layout.json").read_text())
    assert shipped == json.loads(layout().to_json()), \
        "config/foxglove_layout.json is stale: python -m dmp_hfpc.viz.live_view config/foxglove_layout.json"
    panels = shipped["content"]["items"]
    plotted = {series["value"] for item in panels[1]["content"]["items"] for series in item["content"]["config"]["paths"]}
    assert plotted == {f"{PLOT_TOPIC}.{field}" for field in ("force_z", "force_desired", "selection_z", "position_error")}


def test_package_uris_resolve_inside_their_package_only(tmp_path):
    dirs = urdf_packages()
    mesh = "package://example-robot-data/robots/baxter_description/meshes/base/PEDESTAL.DAE"
    assert resolve_package_uri(mesh, dirs).read_bytes().startswith(b"<?xml")
    assert resolve_package_uri("package://example-robot-data/../../../../etc/passwd", dirs) is None
    assert resolve_package_uri("package://no_such_package/a.dae", dirs) is None
    assert resolve_package_uri("package://example-robot-data/robots/missing.dae", dirs) is None
    assert resolve_package_uri("file:///etc/passwd", dirs) is None
    outside = tmp_path / "secret.txt"
    outside.write_text("x")
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "link").symlink_to(outside)
    assert resolve_package_uri("package://pkg/link", {"pkg": tmp_path / "pkg"}) is None


@pytest.mark.parametrize("kwargs, message", [({"period": 0.0}, "period"), ({"period": float("nan")}, "period"),
                                             ({"force_scale": -1.0}, "force_scale"), ({"port": 70000}, "port")])
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LiveView(port=kwargs.pop("port", 0), **kwargs)


def test_the_recording_holds_the_first_state_of_each_period(tmp_path):
    path = tmp_path / "view.mcap"
    arm = Arm()
    view = LiveView(arm, port=0, period=0.05, mcap_path=path)
    q = np.array([0.3, -0.4, 0.1, 1.5, -0.2, 0.8, 0.4])
    base_R_C = np.diag([1.0, -1.0, -1.0])             # C's z straight down
    shown = []
    for k in range(25):                                # 0 .. 240 ms of stamps
        stamp = k * 10_000_000
        joints = view.show_joints(stamp, q)
        commanded = k >= 12                           # gravity compensation first, then a command
        state = ControllerView(stamp, force=np.array([0.0, 0.0, -4.0]), tool_position=np.array([0.7, -0.3, 0.0]),
                               base_R_C=base_R_C, force_z=4.0, force_desired=5.0, selection_z=0.0,
                               position_error=np.array([0.01, 0.0, 0.03])) if commanded else \
            ControllerView(stamp, force=np.array([0.0, 0.0, -4.0]))
        shown.append((joints, view.show_controller(state)))
    view.close()
    assert [k for k, (joints, _) in enumerate(shown) if joints] == [0, 5, 10, 15, 20]
    assert [k for k, (_, state) in enumerate(shown) if state] == [0, 5, 10, 15, 20]
    with path.open("rb") as f:
        messages = [(channel.topic, message.log_time, message.data)
                    for _, channel, message in make_reader(f).iter_messages()]
    plots = [json.loads(data) for topic, _, data in messages if topic == PLOT_TOPIC]
    # Plotted only under a command: 150 and 200 ms; the error without its part along C's z.
    assert [p["stamp"] for p in plots] == pytest.approx([0.15, 0.2])
    assert plots[0]["position_error"] == pytest.approx(0.01)
    assert plots[0]["force_desired"] == 5.0
    forces = [t for topic, t, _ in messages if topic == FORCES_TOPIC]
    assert forces == [0, 50_000_000, 100_000_000, 150_000_000, 200_000_000]
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    frames = [FrameTransforms.FromString(data) for topic, _, data in messages if topic == TF_TOPIC]
    c_frames = [f.transforms[0] for f in frames if f.transforms[0].child_frame_id == CONSTRAINT_FRAME]
    assert len(c_frames) == 2 and c_frames[0].rotation.x == pytest.approx(1.0)


def test_another_arms_layout_hides_its_link_frames_and_follows_its_base(tmp_path):
    from dmp_hfpc.viz.live_view import main
    out = tmp_path / "panda.json"
    assert main([str(out), "--robot", "panda"]) == 0
    config = json.loads(out.read_text())["content"]["items"][0]["content"]["config"]
    assert config["followTf"] == "panda_link0"
    hidden = {k for k, v in config["transforms"].items() if v == {"visible": False}}
    assert {"frame:panda_link3", "frame:panda_link8", "frame:panda_link0"} <= hidden
    assert config["transforms"]["frame:constraint_frame"] == {"visible": True}
