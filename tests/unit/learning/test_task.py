"""Task model: learning a segmented demo, the versioned file format and its validation."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dmp_hfpc.geometry.quaternion import matrix_from_quat
from dmp_hfpc.learning.task import Demonstration, learn_task
from dmp_hfpc.learning.task_file import FORMAT, VERSION, TaskFormatError, load_task, save_task, task_to_dict
from dmp_hfpc.execution.executor import TaskExecutor

from tests.support.demos import contact_demo


@pytest.fixture(scope="module")
def demo():
    return contact_demo()


@pytest.fixture(scope="module")
def task(demo):
    return learn_task("slide", demo)


def test_learns_three_phases_in_order_with_demo_durations(task):
    assert [p.type for p in task.phases] == ["making_contact", "in_contact", "breaking_contact"]
    # Contact is classified within a classifier window (20 ms) of the true onset and release.
    assert task.phases[0].tau == pytest.approx(2.0, abs=0.03)
    assert task.phases[1].tau == pytest.approx(3.0, abs=0.05)
    assert task.phases[2].tau == pytest.approx(1.5, abs=0.03)


def test_fit_errors_are_small(task):
    for phase in task.phases:
        assert phase.fit_rmse["position_rmse"] < 5e-4                 # m
        assert phase.fit_rmse["force_rmse"] < 0.3                      # N, noise 0.05 N per axis
        assert np.rad2deg(phase.fit_rmse["frame_rmse"]) < 5.0


def test_making_contact_goal_force_is_initial_contact_force(task):
    # The demo presses 2 N at onset (plus the first 20 ms of the sine), with noise.
    assert task.phases[0].force.goal[0] == pytest.approx(2.0 * np.hypot(1.0, 0.3), abs=0.1)
    assert task.metadata["onset_force"] == pytest.approx(task.phases[0].force.goal[0])


def test_contact_direction_is_tilted_by_friction(task):
    d = task.phases[0].contact_direction
    assert np.linalg.norm(d) == pytest.approx(1.0)
    assert np.rad2deg(np.arctan2(d[0], -d[2])) == pytest.approx(np.rad2deg(np.arctan(0.3)), abs=3.0)


def test_learned_frame_z_follows_the_force_in_contact(task):
    c = task.phases[1].frame.goal
    z = matrix_from_quat(c)[:, 2]
    expected = np.array([0.3, 0.0, -1.0]) / np.hypot(0.3, 1.0)
    assert np.rad2deg(np.arccos(np.clip(z @ expected, -1, 1))) < 3.0


def test_save_load_round_trip_is_exact(task, tmp_path):
    path = save_task(task, tmp_path / "lib" / "slide.json")
    loaded = load_task(path)
    assert loaded.name == task.name and loaded.mu0 == task.mu0 and loaded.window == task.window
    for a, b in zip(task.phases, loaded.phases):
        assert a.type == b.type and a.name == b.name
        for key in ("position", "orientation", "frame", "force"):
            pa, pb = getattr(a, key), getattr(b, key)
            np.testing.assert_array_equal(pa.weights, pb.weights)
            np.testing.assert_array_equal(pa.goal, pb.goal)
    e1, e2 = TaskExecutor(task), TaskExecutor(loaded)
    rng = np.random.default_rng(1)
    for _ in range(500):
        f = rng.normal(0, 0.5, 3)
        s1, s2 = e1.step(f), e2.step(f)
        assert s1.position == s2.position and s1.frame == s2.frame and s1.selection == s2.selection


def test_no_contact_is_a_clear_error(demo):
    free = Demonstration(demo.times, demo.positions, demo.orientations, np.zeros_like(demo.forces) + 0.01)
    with pytest.raises(ValueError, match="no contact"):
        learn_task("free", free)


@pytest.mark.parametrize("bad, match", [
    (lambda d: Demonstration(d.times, d.positions[:-5], d.orientations, d.forces), "mismatched lengths"),
    (lambda d: Demonstration(d.times, np.where(np.arange(len(d.times))[:, None] == 7, np.nan, d.positions),
                             d.orientations, d.forces), "NaN"),
    (lambda d: Demonstration(d.times[:5], d.positions[:5], d.orientations[:5], d.forces[:5]), "too short"),
    (lambda d: Demonstration(d.times, d.positions, d.orientations * 2.0, d.forces), "unit length"),
])
def test_bad_demonstrations_raise(demo, bad, match):
    with pytest.raises(ValueError, match=match):
        bad(demo)


def test_demo_starting_in_contact_has_no_making_contact_phase(demo):
    # Contact from the first samples on: the 3-sample free run is shorter than the
    # minimum duration and merges into contact (mu_0 configured: no free space to estimate it).
    forces = demo.forces.copy()
    forces[:3, 2] = 0.0
    forces[3:2200, 2] = -2.0
    task = learn_task("pressed", Demonstration(demo.times, demo.positions, demo.orientations, forces),
                      mu0=0.5, evaluate=False)
    assert [p.type for p in task.phases] == ["in_contact", "breaking_contact"]
    assert task.phases[0].tau == pytest.approx(5.0, abs=0.03)      # the demo slides on until 5 s


def _write(tmp_path, d):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(format="something.else"), "format"),
    (lambda d: d.update(version=VERSION + 1), "version 2 is not supported"),
    (lambda d: d.pop("phases"), "missing field 'phases'"),
    (lambda d: d["phases"][1]["position"].update(weights=[[0.0] * 3] * 7), r"phases\[1\].position.weights: expected shape"),
    (lambda d: d["phases"][0]["frame"].update(goal=[1.0, 1.0, 0.0, 0.0]), r"phases\[0\].frame.goal: not a unit quaternion"),
    (lambda d: d["phases"][2].update(type="hovering"), r"phases\[2\].type: 'hovering' is not one of"),
    (lambda d: d["phases"][0].update(tau=-1.0), r"phases\[0\].tau: must be finite and positive"),
    (lambda d: d["phases"][0]["force"].update(goal=[float("nan")]), "NaN"),
    (lambda d: d["contact"].update(window="20"), r"contact.window: expected int"),
    (lambda d: d.update(phases=[]), "at least one phase"),
])
def test_load_rejects_invalid_files(task, tmp_path, edit, match):
    d = task_to_dict(task)
    edit(d)
    with pytest.raises(TaskFormatError, match=match):
        load_task(_write(tmp_path, d))


def test_load_rejects_missing_and_corrupt_files(tmp_path):
    with pytest.raises(TaskFormatError, match="no such task file"):
        load_task(tmp_path / "absent.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "dmp_hfpc.task", "vers')
    with pytest.raises(TaskFormatError, match="not valid JSON"):
        load_task(bad)


def test_file_states_format_and_version(task, tmp_path):
    d = json.loads(save_task(task, tmp_path / "x.json").read_text())
    assert d["format"] == FORMAT and d["version"] == VERSION
    assert len(d["phases"][0]["position"]["weights"]) == task.params.n_basis


def test_a_task_name_is_a_plain_file_stem():
    from dmp_hfpc.learning.task_file import task_file
    assert task_file("tasks", "slide_sandpaper-2") == Path("tasks") / "slide_sandpaper-2.json"
    for bad in ("", "a b", "a\\b", "../x", "x/y", "tab\there", "new\nline", ".hidden", "x" * 65):
        with pytest.raises(ValueError, match="bad task name"):
            task_file("tasks", bad)


def _cut(demo, fraction: float, recovered: str = ""):
    n = int(len(demo.times) * fraction)
    return type(demo)(demo.times[:n], demo.positions[:n], demo.orientations[:n], demo.forces[:n], "cut", recovered)


def test_a_demonstration_that_ends_in_contact_is_refused_unless_asked_for():
    """A recording cut mid-slide (its recorder killed) has no breaking-contact phase:
    learned silently, it ran as a task that ended pressing on the table mid-slide."""
    cut = _cut(contact_demo(), 0.6)
    with pytest.raises(ValueError, match=r"the demonstration ends in contact, \d+\.\d\d s into in_contact, with no "
                                         r"breaking-contact phase: .*cut short\? Ask for it explicitly.*"
                                         r"allow_ending_in_contact"):
        learn_task("cut", cut, evaluate=False)
    task = learn_task("cut", cut, evaluate=False, allow_ending_in_contact=True)
    assert [p.type for p in task.phases] == ["making_contact", "in_contact"] and "recovered" not in task.metadata


def test_a_recovered_bags_loss_is_named_when_learning_from_it():
    note = "recovered by reindex from a recording its recorder never finished (killed?): it ends 5.800 s ..."
    with pytest.raises(ValueError, match=r"no breaking-contact phase.*\(the bag was recovered by reindex .*5\.800 s"):
        learn_task("cut", _cut(contact_demo(), 0.6, note), evaluate=False)
    # Cut before contact: "no contact", and that the recording was cut short.
    with pytest.raises(ValueError, match=r"demo has no contact: .*\(the bag was recovered by reindex"):
        learn_task("cut", _cut(contact_demo(), 0.15, note), evaluate=False)
    task = learn_task("whole", type(contact_demo())(*[getattr(contact_demo(), f) for f in
                                                      ("times", "positions", "orientations", "forces")], "b", note))
    assert task.metadata["recovered"] == note


def test_a_task_file_written_by_an_earlier_release_loads_and_saves_back_the_same(tmp_path):
    """tests/support/data/task_format_1.json was saved by the release before the core's
    move into layers: its format name ("dmp_hfpc.task") is the files', not a module path."""
    import json
    from pathlib import Path
    from dmp_hfpc.learning.task_file import task_to_dict
    old = Path(__file__).resolve().parents[2] / "support" / "data" / "task_format_1.json"
    task = load_task(old)
    assert task.name == "written_by_0_1" and len(task.phases) == 3
    assert task_to_dict(task) == json.loads(old.read_text())
