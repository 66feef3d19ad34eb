"""Robot descriptions (config/robots/*.yaml): for every one, Pinocchio's model (the
controller's) and MuJoCo's (the simulator's, built from the same URDF through MjSpec)
agree; a bad description names its field."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml

from dmp_hfpc.geometry.quaternion import matrix_from_quat
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.robot.description import ROBOTS_DIR, DescriptionError, load_description
from dmp_hfpc.sim.world import SceneConfig, World

DESCRIPTIONS = sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


def test_the_shipped_descriptions_are_baxter_panda_and_ur5():
    assert DESCRIPTIONS == ["baxter", "panda", "ur5"]


@pytest.mark.parametrize("name", DESCRIPTIONS)
def test_pinocchio_and_mujoco_agree_for_every_description(name):
    """Mass matrix, holding torque (gravity less any spring) and the tool's pose over random
    configurations: the same model twice, so to round-off (1e-10 of the mass matrix's
    entries of up to ~3 kg m^2, 1e-9 N m of gravity torques up to ~60 N m)."""
    robot = load_description(name)
    arm, world = Arm(robot), World(SceneConfig(), robot)
    n = len(robot.joints)
    assert arm.nq == n
    np.testing.assert_array_equal(world.effort_limit, arm.effort_limit)
    rng = np.random.default_rng(11)
    for _ in range(15):
        q = rng.uniform(arm.lower, arm.upper)
        world.reset(q)
        arm.update(q, np.zeros(n))
        M = np.zeros((n, n))
        mujoco.mj_fullM(world.model, world.data, M)
        np.testing.assert_allclose(M, arm.mass_matrix(), atol=1e-10)
        np.testing.assert_allclose(world.data.qfrc_bias - world.data.qfrc_passive, arm.holding_torque(q), atol=1e-9)
        p, quat = world.tool_pose()
        np.testing.assert_allclose(p, arm.tool_pose().translation, atol=1e-12)
        np.testing.assert_allclose(matrix_from_quat(quat), arm.tool_pose().rotation, atol=1e-9)


@pytest.mark.parametrize("name", DESCRIPTIONS)
def test_the_tool_hangs_below_the_flange_at_the_sensor_mount(name):
    """The tool's centre is tip_offset along the sensor's z from the flange (mount at 0)."""
    robot = load_description(name)
    arm = Arm(robot)
    q = np.array(robot.ik_seed)
    arm.place(q)
    base_T = {}                          # the links' poses in the base, from the root down (the URDF's order)
    for parent, child, parent_T_child in arm.link_transforms(q):
        base_T[child] = base_T.get(parent, pin.SE3.Identity()) * parent_T_child
    offset = base_T[robot.flange_frame].actInv(arm.tool_pose()).translation
    np.testing.assert_allclose(offset, [0.0, 0.0, robot.tool.tip_offset], atol=1e-12)


def _write(tmp_path: Path, changes: dict, drop: tuple[str, ...] = ()) -> Path:
    data = yaml.safe_load((ROBOTS_DIR / "baxter.yaml").read_text())
    data.update(changes)
    for key in drop:
        del data[key]
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


URDF = "package://example-robot-data/robots/baxter_description/urdf/baxter.urdf"


@pytest.mark.parametrize("changes, drop, field, why", [
    ({"joints": ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w9"]}, (),
     "joints", "'right_w9' is not a revolute joint"),
    ({"joints": ["right_s1", "right_s0", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]}, (),
     "joints", "in the URDF's order"),
    ({"flange_frame": "right_paw"}, (), "flange_frame", "not a link of the URDF"),
    ({"base_frame": "torso"}, (), "base_frame", "not the URDF's root"),
    ({"tool": {"sensor_mass": 0.0}}, (), "tool.sensor_mass", "must be positive"),
    ({"tool": {"sphere_radius": -0.01}}, (), "tool.sphere_radius", "must be positive"),
    ({"tool": {"sensor_weight": 0.3}}, (), "tool.sensor_weight", "unknown"),
    ({}, ("flange_frame",), "flange_frame", "missing"),
    ({"ik_seed": [0.0, 0.0]}, (), "ik_seed", "must have 7 values"),
    ({"base_height": float("nan")}, (), "base_height", "must be finite"),
    ({"spring": {"joint": "left_s1", "stiffness": 24.0, "reference": -2.35}}, (), "spring.joint", "not one of"),
    ({"urdf": "package://no_such_package/robot.urdf"}, (), "urdf", "unknown package"),
    ({"urdf": "missing.urdf"}, (), "urdf", "names no file"),
    ({"remove_links": ["right_claw"]}, (), "remove_links", "not a link"),
    ({"colour": "red"}, (), "colour", "unknown field"),
])
def test_a_bad_description_names_its_field(tmp_path, changes, drop, field, why):
    path = _write(tmp_path, {"urdf": URDF, **changes}, drop)
    with pytest.raises(DescriptionError, match=f"robot.yaml: {field}: .*{why}".replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        Arm(load_description(path))


def test_an_unknown_robot_lists_the_known_ones():
    with pytest.raises(DescriptionError, match=r"no robot description 'kuka'.*\['baxter', 'panda', 'ur5'\]"):
        load_description("kuka")


def test_a_file_that_is_not_yaml_is_refused(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("name: [unclosed")
    with pytest.raises(DescriptionError, match="cannot be read as YAML"):
        load_description(path)
