"""Lockstep makes the ROS graph the experiment: the nodes, in separate processes or
the 1 kHz loop's three composed in one (scripts/loop.sh), compute exactly what the
in-process loop computes, whatever the CPU's load.

A task is learned in process (a slide on sandpaper) and executed three times by the
graph with `ros2 run dmp_hfpc_learning execute --reset slide` (the server resets the
scene and starts the run reset_hold s after it): twice on a quiet machine and once
with two CPU hogs.  The three execution logs must be identical, and equal the
in-process run of the same task from the same reset."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from .conftest import NodeProcess

pytestmark = pytest.mark.graph

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
ONE_RUN = 400                 # s of wall: a 6.5 s task at 0.2x real time under load, and CI's slower cores

def _server_default(name: str):
    from dmp_hfpc_learning.dmp_server_node import PARAMETERS
    return next(p.default for p in PARAMETERS if p.name == name)


HOLD = _server_default("reset_hold")  # s of sim time from the reset to the run's start
# A bias-free sensor, so that no tare (which averages what it read before) enters.
SIM = ["-p", "surface:=sandpaper", "-p", "start_pose:=slide", "-p", "bias:=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"]


@pytest.fixture(scope="module")
def task():
    from dmp_hfpc.sim.demonstrator import DemoScript
    from dmp_hfpc.sim.sensor_noise import SensorNoise
    from dmp_hfpc.loop.session import record_demonstration
    from dmp_hfpc.learning.task import learn_task
    from dmp_hfpc.sim.world import SceneConfig
    rec = record_demonstration(DemoScript("slide"), SceneConfig(surface="sandpaper"), noise=SensorNoise(seed=0))
    return learn_task("slide", rec.demonstration(), evaluate=False)


# The processes of each topology, with their extra arguments.
TOPOLOGIES = {"separate": (("sim", SIM), ("controller", ()), ("dmp_server", ())), "composed": (("loop", SIM),)}


@pytest.fixture(scope="module", params=list(TOPOLOGIES))
def graph(request, tmp_path_factory, task):
    from dmp_hfpc.learning.task_file import save_task
    work = tmp_path_factory.mktemp(f"lockstep_{request.param}")
    save_task(task, work / "tasks" / "slide.json")
    nodes = {name: NodeProcess(["bash", str(ROOT / "scripts" / f"{name}.sh"), *extra], work / f"{name}.log", work)
             for name, extra in TOPOLOGIES[request.param]}
    yield work, nodes
    for n in nodes.values():
        n.stop()


@pytest.fixture(scope="module")
def node(rclpy_node):
    return rclpy_node


def _start_joints():
    from dmp_hfpc.loop.session import SimSession
    from dmp_hfpc.sim.world import SceneConfig
    return SimSession(SceneConfig(surface="sandpaper")).start_configuration("slide")


def _graph_run(work, node) -> dict:
    """`execute --reset slide` from the command line; returns the execution log."""
    import re
    from dmp_hfpc.viz.report import load_log
    out = subprocess.run(["ros2", "run", "dmp_hfpc_learning", "execute", "--task", "slide", "--reset", "slide",
                          "--no-progress", "--wait", "60"], capture_output=True, text=True, timeout=ONE_RUN, cwd=work)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return load_log(work / re.search(r"^log_path: (.+)$", out.stdout, re.M).group(1))


@pytest.fixture(scope="module")
def runs(graph, node):
    work, nodes = graph
    quiet = [_graph_run(work, node), _graph_run(work, node)]
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]    # one per core
    try:
        loaded = _graph_run(work, node)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    for name, n in nodes.items():
        assert n.alive(), f"{name} died:\n{n.output()[-3000:]}"
        assert "watchdog fault" not in n.output(), f"{name}:\n{n.output()[-3000:]}"
    return quiet, loaded


def _assert_identical(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].shape == b[key].shape, (key, a[key].shape, b[key].shape)
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.timeout(4 * ONE_RUN)
def test_two_lockstep_executions_from_the_same_reset_are_identical(runs):
    (first, second), _ = runs
    assert len(first["times"]) > 6000
    _assert_identical(first, second)


@pytest.mark.timeout(4 * ONE_RUN)
def test_two_cpu_hogs_change_nothing(runs):
    (first, _), loaded = runs
    _assert_identical(first, loaded)


@pytest.mark.timeout(4 * ONE_RUN)
def test_the_graph_computes_what_the_in_process_loop_computes(graph, runs):
    from dmp_hfpc.experiments.runner import Condition, Runner
    from dmp_hfpc.sim.sensor_noise import SensorNoise
    from dmp_hfpc.loop.session import SimSession, execute_task
    from dmp_hfpc.learning.task_file import load_task
    from dmp_hfpc.sim.world import SceneConfig
    (graph_log, _), _ = runs
    task = load_task(graph[0] / "tasks" / "slide.json")       # the very file the server executed
    runner = Runner()
    sim = runner.sim
    session = SimSession(SceneConfig(surface="sandpaper"),
                         SensorNoise(float(sim["noise_force"]), float(sim["noise_torque"]), np.zeros(6), int(sim["seed"])))
    outcome = execute_task(session, task, Condition("ours").extensions(runner.params), "learned", gains=runner.gains,
                           start_joints=_start_joints(), setpoint_rate=runner.setpoint_rate,
                           evaluation=runner.evaluation, command_timeout=runner.command_timeout, hold_time=HOLD)
    assert outcome.status == "done", outcome.message
    here = outcome.recorder.arrays()
    assert len(here["times"]) == len(graph_log["times"])
    np.testing.assert_array_equal(here["phase"], graph_log["phase"])
    np.testing.assert_allclose(here["position"], graph_log["position"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(here["force"], graph_log["force"], rtol=0, atol=1e-9)
