"""Realtime, end to end: the composed loop (scripts/loop.sh, mode:=realtime) and the
recorder record a slide on sandpaper, learn it and execute it at 1 kHz of wall time.
The demonstration segments as the in-process recording does, within 0.1 s per phase.
The execution finishes; its force error RMS along C z is within 1.5x of the same
task's lockstep run (the in-process loop: test_lockstep shows the two are one).  The
share of late steps (the simulator's /sim/timing, every 1,000 steps) is printed, not
bounded: it follows the host (0.3-2 % here, 16 % on one loaded CI run, which still
tracked the force as lockstep does); its targets live in the benchmark
(benchmarks/bench_graph.py --mode realtime).  No step
from the run's start to its answer takes LONGEST_STEP (100 periods): what the server
does around a run (building it, replaying its log) must not hold the loop's GIL.  As the
realtime demo does, the loop asks for SCHED_FIFO and polling idle CPUs where the
machine grants them (dmp_hfpc_ros.scheduling.permitted_realtime_arguments)."""
from __future__ import annotations

import time

import numpy as np
import pytest

from dmp_hfpc_ros.scheduling import permitted_realtime_arguments

from .conftest import NodeProcess, call

pytestmark = pytest.mark.graph

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
TIMING_WINDOW = 1000           # steps per /sim/timing report
LONGEST_STEP = 0.1             # s of wall
HOLD = 2.0                     # s of sim time from the reset to the run's start, in the graph and in process


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    work = tmp_path_factory.mktemp("realtime")
    loop = NodeProcess(["bash", str(ROOT / "scripts" / "loop.sh"), "-p", "mode:=realtime", "-p",
                        "sync_setpoints:=false", "-p", "surface:=sandpaper", "-p", "start_pose:=slide",
                        "-p", f"timing_window:={TIMING_WINDOW}", *permitted_realtime_arguments()],
                       work / "loop.log", work)
    recorder = NodeProcess(["bash", str(ROOT / "scripts" / "recorder.sh")], work / "recorder.log", work)
    yield work, {"loop": loop, "recorder": recorder}
    for n in (loop, recorder):
        n.stop()


def _sim_time(node, state: dict, until: float, wall_limit: float = 120.0) -> None:
    import rclpy
    end = time.monotonic() + wall_limit
    while state.get("t", 0.0) < until:
        rclpy.spin_once(node, timeout_sec=0.05)
        assert time.monotonic() < end, f"sim time stopped at {state.get('t')} s, short of {until} s"


@pytest.mark.timeout(600)
def test_the_realtime_pipeline_records_learns_and_executes(graph, rclpy_node):
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from dmp_hfpc.experiments.runner import Condition, Runner
    from dmp_hfpc.sim.sensor_noise import SensorNoise
    from dmp_hfpc.loop.session import SimSession, execute_task
    from dmp_hfpc.learning.task_file import load_task
    from dmp_hfpc.sim.world import SceneConfig
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import (ExecuteTask, LearnTask, ResetScene, RunDemonstration, SetControlMode,
                                   StartRecording, StopRecording)
    work, nodes = graph
    node = rclpy_node
    state, timing = {}, []
    node.create_subscription(ControllerState, "/hybrid_controller/state",
                             lambda m: state.__setitem__("t", m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), 10)
    node.create_subscription(Float64MultiArray, "/sim/timing", lambda m: timing.append(list(m.data)), 10)

    assert call(node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide"), wait=60).success
    assert call(node, SetControlMode, "/hybrid_controller/set_mode",
                SetControlMode.Request(mode=ControllerState.MODE_GRAVITY_COMPENSATION), wait=60).success
    _sim_time(node, state, 0.0)
    _sim_time(node, state, state["t"] + 0.5)
    assert call(node, Trigger, "/ft_sensor/tare", Trigger.Request()).success
    bag = work / "bags" / "slide"
    assert call(node, StartRecording, "/recorder/start", StartRecording.Request(bag_path=str(bag)), wait=60).success
    demo = call(node, RunDemonstration, "/sim/run_demonstration", RunDemonstration.Request(task="slide"))
    assert demo.success, demo.message
    _sim_time(node, state, demo.start.sec + demo.start.nanosec * 1e-9 + demo.duration + 0.3)
    assert call(node, StopRecording, "/recorder/stop", StopRecording.Request()).success
    learned = call(node, LearnTask, "/dmp_server/learn",
                   LearnTask.Request(bag_path=str(bag), task_name="slide",
                                     start_time=demo.start.sec + demo.start.nanosec * 1e-9), timeout=120)
    assert learned.success, learned.message
    assert call(node, SetControlMode, "/hybrid_controller/set_mode",
                SetControlMode.Request(mode=ControllerState.MODE_GRAVITY_COMPENSATION)).success
    reset = call(node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide"))
    assert reset.success, reset.message
    assert call(node, SetControlMode, "/hybrid_controller/set_mode",
                SetControlMode.Request(mode=ControllerState.MODE_HOLD)).success
    windows = len(timing)
    start = reset.stamp.sec + reset.stamp.nanosec * 1e-9 + HOLD     # both runs start HOLD s after their reset
    r = call(node, ExecuteTask, "/dmp_server/execute", ExecuteTask.Request(task_name="slide", start_time=start),
             timeout=300)
    answered = len(timing)
    end = time.monotonic() + 10.0
    while len(timing) < answered + 2 and time.monotonic() < end:    # the window that holds the answer's steps
        rclpy.spin_once(node, timeout_sec=0.05)
    during = timing[windows:]                         # the windows reported while it ran and answered
    assert r.success, r.message                       # finished: no safety stop
    for name, n in nodes.items():
        assert n.alive(), f"{name} died:\n{n.output()[-3000:]}"

    # The same learned task in lockstep (in process), from the same start pose.
    runner = Runner()
    sim = runner.sim
    session = SimSession(SceneConfig(surface="sandpaper"),
                         SensorNoise(float(sim["noise_force"]), float(sim["noise_torque"]), np.zeros(6), int(sim["seed"])))
    task = load_task(work / "tasks" / "slide.json")
    outcome = execute_task(session, task, Condition("ours").extensions(runner.params), "learned", gains=runner.gains,
                           start_joints=session.start_configuration("slide"), setpoint_rate=runner.setpoint_rate,
                           evaluation=runner.evaluation, command_timeout=runner.command_timeout, hold_time=HOLD)
    assert outcome.status == "done", outcome.message
    from dmp_hfpc.execution.metrics import metrics
    lockstep_rms = metrics(outcome.recorder)["force_error_rms"]
    assert r.metrics.force_error_rms <= 1.5 * lockstep_rms, (r.metrics.force_error_rms, lockstep_rms)

    # The segmentation: the learned phases end where the in-process recording's do (the
    # same script, scene and sensor noise; the tare leaves no bias), within 0.1 s.  The
    # breaking-contact phase ends with the bag, so its end is not compared.
    from dmp_hfpc.sim.demonstrator import DemoScript
    from dmp_hfpc.loop.session import record_demonstration
    from dmp_hfpc.learning.task import learn_task
    rec = record_demonstration(DemoScript("slide"), SceneConfig(surface="sandpaper"),
                               noise=SensorNoise(float(sim["noise_force"]), float(sim["noise_torque"]), np.zeros(6),
                                                 int(sim["seed"])))
    reference = learn_task("slide", rec.demonstration(), evaluate=False).phases
    assert [p.name for p in learned.phases] == [p.name for p in reference]
    ends = [p.end_time - learned.phases[0].start_time for p in learned.phases[:-1]]
    reference_ends = [p.end_time - reference[0].start_time for p in reference[:-1]]
    print(f"realtime: phase ends {np.round(ends, 3)} s from the demonstration's start, in process "
          f"{np.round(reference_ends, 3)} s")
    np.testing.assert_allclose(ends, reference_ends, atol=0.1)

    late = [w[3] for w in during]
    before = [w[3] for w in timing[:windows]]
    print(f"realtime: force error RMS along C z {r.metrics.force_error_rms:.3f} N (lockstep {lockstep_rms:.3f} N); "
          f"steps over 1.5 ms per 10,000, per 1,000-step window, executing: {late}, recording and learning: "
          f"{before}; phases {[round(p.end_time - p.start_time, 2) for p in learned.phases]} s")
    assert len(late) >= 5, f"only {len(late)} /sim/timing window(s) reported during a 10 s execution"
    longest = max(w[2] for w in during)
    print(f"realtime: the longest step while executing and answering {longest * 1e3:.1f} ms, while recording and "
          f"learning {max(w[2] for w in timing[:windows]) * 1e3:.1f} ms")
    assert longest < LONGEST_STEP, f"a step of the loop took {longest * 1e3:.0f} ms while the run went or answered"
