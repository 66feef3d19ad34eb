"""The run state machine (task_run.TaskRun) without ROS and without physics: the test
feeds it states (time, joints, F/T reading) as a host would."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from dmp_hfpc.robot.ft_sensor import weight_reading
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.execution.executor import FORCE_MODES
from dmp_hfpc.execution.run import SETTLE_TIME, TaskRun, to_ns

from tests.support.demos import contact_demo

Q = np.array([0.3, -0.6, 0.0, 1.6, 0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def task():
    return learn_task("slide", contact_demo(), evaluate=False)


@pytest.fixture(scope="module")
def free():
    """The reading of the tool in free space at Q: a contact wrench of zero."""
    arm = Arm()
    arm.place(Q)
    return weight_reading(arm.data.oMf[arm.sensor_frame].rotation, arm.tool.mass_below_sensor,
                          arm.tool.com_below_sensor)


def _feed(run, times, reading):
    """Tick the run at each time; returns {tick index: setpoint} of the ticks that sent one."""
    sent = {}
    for k, t in enumerate(times):
        sp = run.tick(t, Q, reading(k) if callable(reading) else reading)
        if sp is not None:
            sent[k] = sp
        if run.finished:
            break
    return sent


def test_it_settles_holding_where_the_arm_is_then_runs_on_the_setpoint_schedule(task, free):
    run = TaskRun(task, setpoint_rate=100.0)
    times = 100.0 + np.arange(1000) * 1e-3
    sent = _feed(run, times[:300], free)
    assert run.status == "settling" and len(run.recorder.times) == 0
    assert sorted(sent) == list(range(0, 300, 10))                   # every 10 ms from the first state
    run.arm.place(Q)
    for sp in sent.values():                                          # the start pose, held
        np.testing.assert_allclose(sp.position, run.arm.tool_pose().translation, atol=1e-12)
        assert sp.linear_velocity == (0.0, 0.0, 0.0) and sp.selection == (1.0,) * 6
    assert run.next_time == pytest.approx(times[300])
    sent = _feed(run, times[300:], free)
    assert run.status == "running"
    assert sorted(sent) == list(range(0, 700, 10))                   # from the settle's end, every 10 ms
    assert run.executor.dt == pytest.approx(0.01)
    # The phase variable is eq. 7's at the run's time (steps of 10 ms, semi-implicit Euler).
    elapsed = 70 * 0.01
    assert run.executor.s == pytest.approx(math.exp(-task.params.alpha_s * elapsed / task.phases[0].tau), rel=2e-2)
    assert len(run.recorder.times) == 700 and run.recorder.times[1] == pytest.approx(1e-3)


def test_mu0_is_calibrated_from_the_settle(task, free):
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.4, (400, 6)) * [1, 1, 1, 0.05, 0.05, 0.05]     # torques do not count
    run = TaskRun(task)
    _feed(run, np.arange(400) * 1e-3, lambda k: free + noise[k])
    assert run.status == "running"
    assert len(run.free_space) == round(SETTLE_TIME / 1e-3) + 1
    # |F| of the contact wrench is the force noise's norm (a rotation keeps it); torques do not enter.
    level = np.linalg.norm(noise[:len(run.free_space), :3], axis=1)
    np.testing.assert_allclose(run.free_space, level, rtol=1e-9)
    from dmp_hfpc.learning.contact import estimate_mu0
    assert run.executor.classifier.mu0[0] == pytest.approx(max(task.mu0, estimate_mu0(level[len(level) // 2:])))
    assert run.executor.classifier.mu0[0] > task.mu0          # 0.4 N of noise is above the demo's


def test_a_missed_state_does_not_stretch_the_trajectory(task, free):
    """States 1 ms apart, then a 37 ms gap: the executor catches up by the steps due."""
    run = TaskRun(task, setpoint_rate=1000.0)
    times = list(np.arange(400) * 1e-3) + [0.399 + 0.037 + k * 1e-3 for k in range(5)]
    _feed(run, times, free)
    run_start = 0.300
    assert run.executor is not None and run._steps == round((times[-1] - run_start) / 1e-3) + 1


def test_the_run_computes_the_same_at_any_absolute_time(task, free):
    a, b = TaskRun(task, setpoint_rate=250.0), TaskRun(task, setpoint_rate=250.0)
    t = np.arange(900) * 1e-3
    sa, sb = _feed(a, t, free), _feed(b, 12345.678 + t, free)
    assert sa == sb
    np.testing.assert_array_equal(a.recorder.arrays()["desired_position"], b.recorder.arrays()["desired_position"])


def test_a_run_without_contact_times_out_in_sim_time(task, free):
    run = TaskRun(task, timeout_factor=0.05)
    limit = 0.05 * sum(p.tau for p in task.phases) + 1.0
    _feed(run, np.arange(int((SETTLE_TIME + limit + 0.1) / 1e-3)) * 1e-3, free)
    assert run.status == "timeout" and run.next_time is None
    assert f"stopped after {limit:.1f} s of sim time in phase 'making_contact' (no contact reached?)" in run.message
    assert TaskRun(task, timeout_factor=0.05, tau_scale=2.0).limit == pytest.approx(2 * (limit - 1.0) + 1.0)
    assert run.recorder.times[-1] == pytest.approx(limit, abs=2e-3)


def test_open_loop_runs_every_phase_to_done(task, free):
    run = TaskRun(task, FORCE_MODES["open_loop"], setpoint_rate=100.0)
    sent = _feed(run, np.arange(20000) * 1e-3, free)
    assert run.status == "done", run.message
    assert run.message.startswith(f"finished {len(task.phases)} phase(s) in ")
    last = sent[max(sent)]
    assert last.done and run.next_time is None
    assert run.recorder.times[-1] == pytest.approx(sum(p.tau for p in task.phases), abs=3 * 0.01)   # steps of 10 ms
    assert run.tick(100.0, Q, free) is None                     # finished: nothing more


def test_nan_in_the_reading_is_an_error_and_a_stop_ends_the_run(task, free):
    run = TaskRun(task)
    _feed(run, np.arange(350) * 1e-3, lambda k: free if k < 340 else np.full(6, np.nan))
    assert run.status == "error" and "NaN or inf" in run.message and run.finished
    for axis, bad in ((5, np.inf), (0, -np.inf), (3, np.nan)):        # one component is enough
        run = TaskRun(task)
        _feed(run, np.arange(350) * 1e-3, lambda k: free if k < 340 else np.where(np.arange(6) == axis, bad, free))
        assert run.status == "error" and "NaN or inf" in run.message, (axis, bad)
    run = TaskRun(task)
    _feed(run, np.arange(350) * 1e-3, free)
    run.stop("safety_stop", "contact force 45.0 N above the limit")
    assert run.finished and run.status == "safety_stop" and run.tick(0.351, Q, free) is None
    run.stop("error", "later")                                  # the first end stays
    assert run.status == "safety_stop"
    with pytest.raises(ValueError, match="a run ends as one of"):
        run.stop("paused", "")


@pytest.mark.parametrize("kwargs,match", [
    (dict(setpoint_rate=0.0), "setpoint_rate"), (dict(setpoint_rate=float("nan")), "setpoint_rate"),
    (dict(setpoint_rate=10000.5), "setpoint_rate"), (dict(timeout_factor=0.0), "timeout_factor"),
    (dict(timeout_factor=-1.0), "timeout_factor"), (dict(evaluation="spline"), "setpoint evaluation"),
    (dict(tau_scale=-1.0), "tau_scale"), (dict(frame_mode="sideways"), "unknown frame mode"),
])
def test_bad_parameters_are_refused_before_anything_moves(task, kwargs, match):
    with pytest.raises(ValueError, match=match):
        TaskRun(task, **kwargs)


def test_to_ns_rounds_to_whole_nanoseconds():
    assert to_ns(1.0000000004) == 1_000_000_000 and to_ns(0.0015) == 1_500_000


def test_the_rate_bounds_are_inclusive_and_the_period_is_whole_nanoseconds(task):
    assert TaskRun(task, setpoint_rate=1.0).period_ns == 1_000_000_000
    assert TaskRun(task, setpoint_rate=1e4).period_ns == 100_000
    assert TaskRun(task, setpoint_rate=0.5).period_ns == 2_000_000_000


def test_it_starts_at_the_tools_pose_with_the_goal_offset(task, free):
    offset = np.array([0.01, -0.02, 0.0])
    run = TaskRun(task, goal_offset=offset)
    sp = run.tick(0.0, Q, free)
    run.arm.place(Q)
    tool = run.arm.tool_pose()
    import pinocchio as pin
    q = pin.Quaternion(tool.rotation)
    np.testing.assert_allclose(sp.orientation, (q.w, q.x, q.y, q.z), atol=1e-12)
    np.testing.assert_allclose(sp.position, tool.translation, atol=1e-12)
    np.testing.assert_array_equal(run.executor.goal_offset, offset)


def test_a_late_state_while_settling_moves_the_hold_schedule_to_the_next_period(task, free):
    run = TaskRun(task, setpoint_rate=100.0)
    assert run.tick(0.0, Q, free) is not None and run.next_time == pytest.approx(0.01)
    assert run.tick(0.034, Q, free) is not None                # 24 ms late: sent, and the next is at 40 ms
    assert run.next_time == pytest.approx(0.04)
    assert run.tick(0.039, Q, free) is None and run.tick(0.040, Q, free) is not None


def test_the_log_holds_the_tool_and_the_setpoint_as_the_controller_evaluates_it(task, free):
    """Between two setpoints (100 Hz) the logged desired position is the last one moved on
    along its twist and acceleration, as control.command_at gives the controller."""
    run = TaskRun(task, FORCE_MODES["open_loop"], setpoint_rate=100.0)
    times = np.arange(1500) * 1e-3
    sent = _feed(run, times, free)
    log = run.recorder.arrays()
    run.arm.place(Q)
    np.testing.assert_allclose(log["position"], np.tile(run.arm.tool_pose().translation, (len(log["times"]), 1)),
                               atol=1e-12)
    k = max(i for i in sent if i < 1490)                        # a setpoint sent while running
    sp, row = sent[k], k - 300                                 # the log starts at the settle's end (tick 300)
    for d in range(1, 10):
        dt = d * 1e-3
        expected = (np.array(sp.position) + np.array(sp.linear_velocity) * dt
                    + 0.5 * np.array(sp.linear_acceleration) * dt * dt)
        np.testing.assert_allclose(log["desired_position"][row + d], expected, atol=1e-12)
    assert np.abs(np.array(sp.linear_velocity)).max() > 1e-3      # it moves, so the test can tell
    held = TaskRun(task, FORCE_MODES["open_loop"], setpoint_rate=100.0, evaluation="hold")
    sent_h = _feed(held, times, free)
    np.testing.assert_allclose(held.recorder.arrays()["desired_position"][row + 5], sent_h[k].position, atol=1e-12)


def test_the_log_holds_each_ticks_contact_force_between_setpoints_too(task, free):
    """Every logged tick, a setpoint tick or not, holds the contact force of its own
    reading (robot.contact_wrench at the tick's joints): here free space plus a known push."""
    run = TaskRun(task, FORCE_MODES["open_loop"], setpoint_rate=100.0)
    times = np.arange(600) * 1e-3
    push = lambda k: np.array([0.0, 0.0, -0.01 * k, 0.0, 0.0, 0.0])   # N, sensor axes
    _feed(run, times, lambda k: free + push(k))
    log = run.recorder.arrays()
    arm = Arm()
    arm.place(Q)
    expected = np.array([arm.contact_wrench(free + push(k))[:3] for k in range(300, 300 + len(log["times"]))])
    np.testing.assert_allclose(log["force"], expected, atol=1e-12)
    assert np.ptp(log["force"][:, 2]) > 1.0 or np.ptp(np.linalg.norm(log["force"], axis=1)) > 1.0


def test_the_log_is_arrays_that_replay_to_the_recorder_in_another_process(task, free, tmp_path):
    """The recorded log (RunLog) pickles as arrays and replays on a new arm model to what
    the run's own recorder holds, whether that was read once or along the way; write_log
    saves it and gives the metrics of the same recorder.  5.3 s at 250 Hz outgrow the
    log's first arrays (4096 ticks, 1024 commands)."""
    import pickle

    from dmp_hfpc.execution.metrics import metrics
    from dmp_hfpc.execution.run import RunLog, replay, write_log
    run = TaskRun(task, FORCE_MODES["open_loop"], setpoint_rate=250.0)
    push = lambda k: free + np.array([0.0, 0.0, -2e-3 * (k % 1000), 0.0, 0.0, 0.0])
    times = np.arange(5600) * 1e-3
    _feed(run, times[:3000], push)
    early = len(run.recorder.times)                           # read along the way
    _feed(run, times[3000:], lambda k: push(k + 3000))
    log = run.log()
    assert len(log) == 5600 - 300 and len(log.commands) > 1024 and early == 2700
    sent = pickle.dumps(log)
    assert len(sent) < 1.2 * sum(v.nbytes for v in vars(log).values() if isinstance(v, np.ndarray)) + 1000
    assert all(isinstance(v, (np.ndarray, tuple, str)) for v in vars(log).values())
    there = replay(pickle.loads(sent), Arm()).arrays()
    here = run.recorder.arrays()
    assert set(there) == set(here)
    for key in here:
        np.testing.assert_array_equal(there[key], here[key], err_msg=key)
    assert np.ptp(here["force"][:, 2]) > 1.0 and np.ptp(here["desired_position"][:, 0]) > 1e-3
    assert isinstance(log, RunLog) and log.phase_types == tuple(p.type for p in task.phases[:len(log.phase_types)])
    m = write_log(log, "done", tmp_path / "logs" / "run.npz")
    np.testing.assert_equal(m, metrics(run.recorder))            # NaN where nothing touched, in both
    saved = np.load(tmp_path / "logs" / "run.npz")
    assert str(saved["status"]) == "done"
    for key in here:
        np.testing.assert_array_equal(saved[key], here[key], err_msg=key)


def test_a_settle_that_saw_too_few_states_ends_the_run_with_an_error(task, free):
    """A host that lost the settle's states (one state, then one a settle later): the run
    ends as an error naming why, instead of raising inside the host's 1 kHz callback."""
    run = TaskRun(task)
    assert run.tick(10.0, Q, free) is not None and run.status == "settling"
    assert run.tick(10.0 + SETTLE_TIME + 0.01, Q, free) is None
    assert run.status == "error" and run.finished
    assert run.message.startswith("the free-space noise could not be measured while settling (2 state(s) in 0.3 s)")


def test_progress_tells_the_phase_the_force_and_the_error_at_the_newest_setpoint(task, free):
    """progress(): none before a setpoint; while settling, the start pose held (no error,
    s = 1); running, the phase variable falls as eq. 7 has it, and a push of 3 N down
    reads as the force along C's z (the learned frame's z points into the table)."""
    run = TaskRun(task, setpoint_rate=100.0)
    assert run.progress() is None
    times = 100.0 + np.arange(1000) * 1e-3
    _feed(run, times[:100], free)
    p = run.progress()
    assert p.status == "settling" and p.time == pytest.approx(times[90]) and p.phase_index == 0
    assert p.phase_count == len(task.phases) and p.phase_name == task.phases[0].name
    assert p.phase_type == task.phases[0].type and p.phase_s == 1.0
    assert p.position_error < 1e-12 and abs(p.force) < 1e-9 and p.selection_z == 1.0
    run.arm.place(Q)
    push = free.copy()
    push[:3] += run.arm.data.oMf[run.arm.sensor_frame].rotation.T @ np.array([0.0, 0.0, -3.0])
    _feed(run, times[100:800], lambda k: free if k < 200 else push)
    p = run.progress()
    assert p.status == "running" and p.time == pytest.approx(times[790])
    assert p.phase_index == 0
    steps = (790 - 300) // 10 + 1                                       # the one of this setpoint included
    assert p.phase_s == pytest.approx(math.exp(-task.params.alpha_s * steps * 0.01 / task.phases[0].tau), rel=1e-9)
    z = run.command.frame[:, 2]
    assert p.force == pytest.approx(-3.0 * z[2], abs=1e-9)          # the push, along C's z
    assert p.desired_force == run._sp.force and p.selection_z == run._sp.selection[2]
    # The setpoint moves on, the arm (at Q) does not: the error is the setpoint's distance
    # from the tool on the position-controlled axes.
    error = run.command.pose.translation - run.arm.tool_pose().translation
    if p.selection_z < 0.5:
        error = error - (error @ z) * z
    assert p.position_error == pytest.approx(np.linalg.norm(error), abs=1e-12)


def test_a_run_that_ends_with_the_tool_pressing_says_so(free):
    """A task learned from a demonstration cut mid-contact (asked for explicitly) ends
    in contact: its result names the force still on the tool; a task that breaks
    contact, ending in free space, says nothing of it."""
    demo = contact_demo()
    n = int(len(demo.times) * 0.6)                         # cut in the middle of the slide
    cut = learn_task("cut", type(demo)(demo.times[:n], demo.positions[:n], demo.orientations[:n], demo.forces[:n]),
                     evaluate=False, allow_ending_in_contact=True)
    assert cut.phases[-1].type == "in_contact"
    pressing = free + np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])        # 5 N on the sensor after the settle
    run = TaskRun(cut, FORCE_MODES["open_loop"], setpoint_rate=100.0)
    _feed(run, np.arange(20000) * 1e-3, lambda k: free if k * 1e-3 < SETTLE_TIME else pressing)
    assert run.status == "done" and re.search(
        r"finished 2 phase\(s\) in \d+\.\d\d s, with the tool still in contact \(\|F\| 5\.00 N\): the task's last "
        r"phase, in_contact, does not break contact", run.message), run.message
    whole = TaskRun(learn_task("slide", demo, evaluate=False), FORCE_MODES["open_loop"], setpoint_rate=100.0)
    _feed(whole, np.arange(20000) * 1e-3, free)
    assert whole.status == "done" and "still in contact" not in whole.message
