"""The MuJoCo world: agreement with the Pinocchio model, sensor convention,
physics sanity (holding still, static press, sliding friction) and scenes."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dmp_hfpc.learning.contact import segment
from dmp_hfpc.sim.demonstrator import SCRIPTS, DemoScript
from dmp_hfpc.robot.ft_sensor import contact_wrench, weight_reading
from dmp_hfpc.sim.sensor_noise import NOISE_FORCE, SensorNoise
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.loop.session import record_demonstration, start_configuration
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.sim.world import BASE_HEIGHT, SURFACES, TABLE_HEIGHTS, SceneConfig, World


@pytest.fixture(scope="module")
def arm():
    return Arm()


@pytest.fixture(scope="module")
def world():
    return World()


def test_a_torque_vector_of_the_wrong_length_is_refused(world):
    """The compiled step does not check its indices: a length that is not the arm's joints'
    is refused before anything is written to MuJoCo's controls."""
    before = world.data.ctrl.copy()
    for n in (6, 8):
        with pytest.raises(ValueError, match="one per actuated joint"):
            world.step(np.zeros(n))
    np.testing.assert_array_equal(world.data.ctrl, before)


def test_effort_limits_come_from_the_urdf(arm, world):
    np.testing.assert_array_equal(world.effort_limit, arm.effort_limit)
    np.testing.assert_array_equal(world.effort_limit, [50, 50, 50, 50, 15, 15, 15])


def test_a_step_applies_the_torques_clipped_to_the_effort_limits(arm):
    world = World()
    world.reset(start_configuration(arm, np.array([0.7, -0.35, 0.1])))
    tau = np.array([80.0, -80.0, 49.5, -50.0, 15.0001, -3.0, np.nan])
    applied = world.step(tau)
    expected = [50.0, -50.0, 49.5, -50.0, 15.0, -3.0, np.nan]
    np.testing.assert_array_equal(applied, expected)
    np.testing.assert_array_equal(world.data.ctrl, expected)          # what MuJoCo was given
    assert tau[0] == 80.0                                               # the input is left alone


def test_free_space_reading_is_minus_the_tools_weight(arm, world):
    q = start_configuration(arm, np.array([0.7, -0.35, world.cfg.surface_z + 0.2]))
    world.reset(q)
    for _ in range(10):
        arm.update(world.joint_positions(), world.joint_velocities())
        world.step(arm.holding_torque(world.joint_positions()))
    reading = world.sensor_reading()
    mass, com, _ = arm.tool.below_sensor()
    np.testing.assert_allclose(reading, weight_reading(world.sensor_rotation(), mass, com), atol=1e-6)
    # Tool pointing down: the weight reads upwards in base, i.e. along the sensor's -z.
    assert reading[2] == pytest.approx(-mass * 9.81, rel=1e-6)
    np.testing.assert_allclose(contact_wrench(reading, world.sensor_rotation(), mass, com), 0.0, atol=1e-6)


def test_a_reset_reads_the_arm_held_still(arm, world):
    """Before any step, the sensor reads the tool's weight at the new pose, not the tool
    falling under zero torques (0.6 N sideways and -0.38 N of -1.05 N at the slide's start)."""
    rng = np.random.default_rng(5)
    for q in [start_configuration(arm, np.array([0.7, -0.35, world.cfg.surface_z + 0.05]))] + \
             [rng.uniform(arm.lower, arm.upper) for _ in range(5)]:
        world.reset(q)
        np.testing.assert_allclose(world.sensor_reading(), world.free_space_reading(), atol=1e-9)


def _hold(world, arm, steps, wrench=None):
    for _ in range(steps):
        arm.update(world.joint_positions(), world.joint_velocities())
        world.step(arm.holding_torque(world.joint_positions()), wrench)


def test_gravity_compensation_holds_the_arm_still(arm, world):
    target = np.array([0.7, -0.35, world.cfg.surface_z + 0.2])
    world.reset(start_configuration(arm, target))
    _hold(world, arm, 2000)
    assert np.linalg.norm(world.tool_pose()[0] - target) < 1e-3


def test_static_press_reads_the_pressing_force_within_noise(arm):
    world = World(noise=SensorNoise(seed=1))
    on_table = np.array([0.7, -0.35, world.cfg.surface_z + world.tool.sphere_radius])
    world.reset(start_configuration(arm, on_table))
    push = np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])
    _hold(world, arm, 1000, push)
    mass, com, _ = arm.tool.below_sensor()
    samples = []
    for _ in range(500):
        arm.update(world.joint_positions(), world.joint_velocities())
        world.step(arm.holding_torque(world.joint_positions()), push)
        samples.append(contact_wrench(world.sensor_reading(), world.sensor_rotation(), mass, com)[:3])
    mean = np.mean(samples, axis=0)
    # Mean of 500 samples with sigma = 0.1 N: 4 sigma / sqrt(500) ~ 0.02 N.
    np.testing.assert_allclose(mean, [0.0, 0.0, -5.0], atol=4 * NOISE_FORCE / np.sqrt(500))
    assert np.std(np.array(samples)[:, 2]) == pytest.approx(NOISE_FORCE, rel=0.15)


@pytest.mark.parametrize("scene", ["table", "bowl"])
def test_the_steps_contact_is_the_contact_model_on_the_tools_site(arm, scene):
    """World.step's compiled contact (world._push_contact) against the reference: the
    contact model at mj_objectVelocity's sphere centre and velocity, its force applied at
    the tool's centre of mass; tick by tick while the sphere is pushed along in contact."""
    from dmp_hfpc.robot.ft_sensor import cross3
    world = World(SceneConfig(scene=scene))
    if scene == "bowl":
        centre, radius = world.cfg.bowl_sphere
        # 3 cm off the bottom, 2 mm into the wall.
        offset = np.array([0.03, 0.0, -np.sqrt((radius - world.tool.sphere_radius + 0.002) ** 2 - 0.03 ** 2)])
        start = centre + offset
    else:
        start = np.array([0.7, -0.35, world.cfg.surface_z + world.tool.sphere_radius])
    world.reset(start_configuration(arm, start))
    body = world._tool_body
    touching = 0
    for k in range(300):
        p, v = world.tool_position_velocity()
        force, point = world.contact.force(p, v)
        com = world.data.xipos[body] - world._base
        q = world.joint_positions()
        arm.update(q, world.joint_velocities())
        world.step(arm.holding_torque(q), np.array([6.0, 0.0, -8.0, 0.0, 0.0, 0.0]) if k < 200 else None)
        np.testing.assert_array_equal(world.data.xfrc_applied[body, :3], force)
        np.testing.assert_allclose(world.data.xfrc_applied[body, 3:], cross3(point - com, force), atol=1e-15)
        np.testing.assert_array_equal(world.contact_force(), -force)
        touching += bool(np.any(force))
    assert touching > 150


@pytest.mark.parametrize("surface", ["plastic", "sandpaper"])
def test_sliding_reads_mu_times_the_normal_force(arm, surface):
    rec = record_demonstration(DemoScript("slide"), SceneConfig(surface=surface))
    demo = rec.demonstration(arm)
    speed = np.linalg.norm(np.gradient(demo.positions, demo.times, axis=0), axis=1)
    sliding = (np.linalg.norm(demo.forces, axis=1) > 1.0) & (speed > 0.02)
    assert sliding.sum() > 1000
    f = demo.forces[sliding]
    ratio = np.linalg.norm(f[:, :2], axis=1).mean() / np.abs(f[:, 2]).mean()
    assert ratio == pytest.approx(SURFACES[surface]["friction"], abs=0.03)
    # And it presses with the script's force (less what the arm's own dynamics take).
    assert np.abs(f[:, 2]).mean() == pytest.approx(DemoScript().push_force, rel=0.1)


@pytest.mark.parametrize("task", SCRIPTS)
def test_every_demonstration_segments_and_learns(arm, task):
    cfg = SceneConfig(scene="bowl") if task == "bowl" else SceneConfig()
    demo = record_demonstration(DemoScript(task), cfg).demonstration(arm, source=task)
    segments, mu0, _ = segment(demo.times, demo.forces)
    assert [s.type for s in segments][:2] == ["making_contact", "in_contact"]
    assert 0.05 < mu0 < 0.6                         # N: the noise, not the contact
    script = DemoScript(task)
    learned = learn_task(task, demo, evaluate=False, allow_ending_in_contact=script.ends_in_contact)
    assert len(learned.phases) == len(segments)
    # Only the scripts that end pressing end in contact; the others break it.
    assert (segments[-1].type == "in_contact") == script.ends_in_contact


def test_bowl_forces_span_all_three_axes(arm):
    demo = record_demonstration(DemoScript("bowl"), SceneConfig(scene="bowl")).demonstration(arm)
    contact = np.linalg.norm(demo.forces, axis=1) > 1.0
    f = demo.forces[contact]
    assert contact.sum() > 2000
    for axis in range(3):
        assert np.ptp(f[:, axis]) > 1.0            # each base axis sees over 1 N of variation


@pytest.mark.parametrize("height", TABLE_HEIGHTS)
def test_table_heights(height):
    cfg = SceneConfig(table_height=height)
    assert cfg.surface_z == pytest.approx(height - BASE_HEIGHT)
    w = World(cfg)
    top = w.model.geom("table")
    assert w.data.geom_xpos[top.id][2] + w.model.geom_size[top.id][2] == pytest.approx(height)


@pytest.mark.parametrize("kwargs, match", [
    ({"scene": "kitchen"}, "unknown scene"),
    ({"surface": "ice"}, "unknown surface"),
    ({"table_height": 3.0}, "table_height"),
    ({"table_height": float("nan")}, "table_height"),
])
def test_bad_scene_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SceneConfig(**kwargs)


def test_bad_initial_configuration(world):
    with pytest.raises(ValueError, match="7 finite"):
        world.reset(np.array([0.0, np.nan, 0, 0, 0, 0, 0]))


def test_renders_a_png_of_each_scene(arm, tmp_path):
    import os
    # setup.sh writes DMP_HFPC_RENDERING=0 into env.sh when it could not install EGL
    # (DMP_HFPC_NO_APT=1, not root, or apt failing), and says so in its log.
    if os.environ.get("DMP_HFPC_RENDERING") != "1":
        pytest.skip("setup found no EGL for offscreen rendering (DMP_HFPC_RENDERING is not 1)")
    import matplotlib.image
    from dmp_hfpc.sim.render import render_png
    for scene in ("table", "bowl"):
        w = World(SceneConfig(scene=scene))
        w.reset(start_configuration(arm, np.array([0.62, -0.45, w.cfg.surface_z + 0.1])))
        path = render_png(w, tmp_path / f"{scene}.png", width=320, height=240)
        image = matplotlib.image.imread(path)
        assert image.shape[:2] == (240, 320)
        assert image[..., :3].std() > 0.05          # a picture, not a blank frame


@pytest.mark.parametrize("damping", [2.0, 20.0])
def test_the_safe_hold_only_takes_energy_at_any_damping(damping):
    """The safe hold's damping is implicit: the kinetic energy of a kicked arm never
    grows (gravity is held, the damper only dissipates), also with the light wrist roll
    (~1e-3 kg m^2, under damping * dt / 2, where an explicit damper would be unstable)."""
    from dmp_hfpc.loop.session import SimSession
    s = SimSession()
    s.reset(start_pose="slide")
    s.world.data.qvel[:] = [0.05, -0.05, 0.05, -0.05, 0.1, -0.1, 0.1]
    m, d = s.world.model, s.world.data
    M = np.zeros((m.nv, m.nv))
    energy = []
    for _ in range(300):
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        energy.append(0.5 * d.qvel @ M @ d.qvel)
        s.step(s.safe_hold(damping))
    energy = np.array(energy)
    assert np.all(np.diff(energy) <= 1e-9 * energy[0])
    assert energy[-1] < 0.75 * energy[0]


def test_a_state_without_the_monitors_reads_the_same_and_restarts_the_low_pass():
    """state(monitor=False): the same time, joints and reading as a full state of the same
    run, no low-passed reading or ground truth; the next full state's low-pass starts
    again at its reading (steady state), as after a reset."""
    from dmp_hfpc.loop.session import SimSession
    full, lean = SimSession(), SimSession()
    for s in (full, lean):
        s.reset(start_pose="slide")
    for k in range(30):
        a, b = full.state(), lean.state(monitor=False)
        assert a.time == b.time
        for name in ("positions", "velocities", "efforts", "wrench"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert b.wrench_filtered is None and b.tool_position is None and b.contact_force is None
        for s in (full, lean):
            s.step(s.safe_hold(2.0))
    st = full.state()
    assert not np.allclose(st.wrench_filtered, st.wrench, atol=1e-3)     # the full one filters the noise
    again = lean.state()
    np.testing.assert_allclose(again.wrench_filtered, again.wrench, rtol=1e-12, atol=1e-12)


def test_a_demonstration_tells_its_time_and_lets_go_when_stopped():
    """SimSession.demonstration_elapsed counts the sim time since the hand took the arm;
    stop_demonstration lets go: no push on the wrist from the next step on."""
    from dmp_hfpc.loop.session import SimSession
    s = SimSession()
    assert s.demonstration_elapsed() is None
    duration = s.start_demonstration("slide")
    assert s.demonstrating and s.demonstration_elapsed() == 0.0
    wrist = s.world._wrist
    for _ in range(1000):
        q = s.world.joint_positions()
        s.arm.update(q, s.world.joint_velocities())
        s.step(s.arm.holding_torque(q))
    assert s.demonstration_elapsed() == pytest.approx(1.0, abs=1e-9) and 1.0 < duration
    assert np.linalg.norm(s.world.data.xfrc_applied[wrist, :3]) > 0.1          # the hand pushes
    s.stop_demonstration()
    assert not s.demonstrating and s.demonstration_elapsed() is None
    s.step(s.arm.holding_torque(s.world.joint_positions()))
    np.testing.assert_array_equal(s.world.data.xfrc_applied[wrist], 0.0)


def _rest(s, seconds: float) -> None:
    """Step the session with gravity compensation, reading each state as a host does: the
    arm at rest, or pushed by a demonstrator."""
    for _ in range(round(seconds / 1e-3)):
        st = s.state()
        s.arm.update(st.positions, st.velocities)
        s.step(s.arm.holding_torque(st.positions))


def test_a_scheduled_demonstration_tares_over_the_hold_and_is_the_same_after_every_reset():
    """schedule_demonstration after a reset: the hand takes the arm at the given time, and
    the motion is the same from every reset, however long the session ran before; each
    tare (over the hold's readings) finds the bias, the second with the first applied."""
    from dmp_hfpc.loop.session import SimSession
    from dmp_hfpc.sim.sensor_noise import SensorNoise
    s = SimSession(noise=SensorNoise(bias=np.array([2.0, -1.0, 3.0, 0.0, 0.0, 0.0]), seed=3))
    runs = []
    for before in (0.3, 1.7):
        _rest(s, before)                                  # a different history each time
        s.reset(start_pose="slide")
        at = s.world.time + 0.5
        duration = s.schedule_demonstration("slide", 0.0, at)
        assert s.demonstration_elapsed() == pytest.approx(-0.5) and not s.demonstrating
        _rest(s, 0.5)
        assert s.demonstrating and s.demonstration_elapsed() == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(s.offset[:3], [2.0, -1.0, 3.0], atol=0.05)    # the bias, tared
        _rest(s, 0.2)
        runs.append((duration, s.offset.copy(), s.state().wrench.copy(), s.world.joint_positions().copy()))
    (d1, o1, w1, q1), (d2, o2, w2, q2) = runs
    assert d1 == d2 and 1.0 < d1
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_allclose(o2, o1, rtol=0, atol=1e-12)          # round-off of one mean
    np.testing.assert_allclose(w2, w1, rtol=0, atol=1e-12)


def test_a_scheduled_demonstration_that_cannot_tare_says_why_and_never_starts():
    from dmp_hfpc.loop.session import SimSession
    s = SimSession()
    s.reset(start_pose="slide")
    s.schedule_demonstration("slide", 0.0, s.world.time + 0.01)     # too few readings to tare by then
    _rest(s, 0.05)
    assert not s.demonstrating and s.demonstration_elapsed() is None
    assert "the scheduled start failed: not enough readings yet to tare" in s.schedule_failure


def test_a_demonstration_from_a_reset_is_bit_identical_at_any_sim_time():
    """The demonstrator's clock counts steps: the same push at sim time 0.017 s or 2.311 s
    (a float difference of sim times would differ in its last bits, and so every joint)."""
    from dmp_hfpc.loop.session import SimSession

    def joints_and_readings(rest: float) -> np.ndarray:
        s = SimSession()
        _rest(s, rest)
        s.reset(start_pose="slide")
        s.schedule_demonstration("slide", 0.0, s.world.time + 0.3)
        out = []
        for _ in range(3000):
            st = s.state()
            out.append(np.r_[st.positions, st.wrench])
            s.arm.update(st.positions, st.velocities)
            s.step(s.arm.holding_torque(st.positions))
        return np.array(out)
    np.testing.assert_array_equal(joints_and_readings(0.017), joints_and_readings(2.311))
