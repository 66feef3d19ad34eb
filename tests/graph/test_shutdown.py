"""The nodes' lives: SIGINT or SIGTERM stops every process of the graph (one per node,
or the composed loop and the recorder) within ros2 launch's sigterm_timeout (STOP_BOUND),
cleanly (exit code 0, no traceback in any log, the open recording a readable bag),
and an idle DMP server stays idle on a loaded machine."""
from __future__ import annotations

import ast
import signal
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from benchmarks.bench_graph import cpu_seconds

from .conftest import STOP_BOUND, NodeProcess, call

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
PROCESSES = {"separate": ("sim", "controller", "dmp_server", "recorder"), "composed": ("loop", "recorder")}


@pytest.mark.parametrize("topology", list(PROCESSES))
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_every_node_stops_promptly_without_a_traceback(tmp_path, rclpy_node, sig, topology):
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import StartRecording
    nodes = _start(tmp_path, PROCESSES[topology])
    try:
        # The loop busy: the arm held in lockstep, a recording open.
        end = _set_mode_once_a_state_came(rclpy_node, ControllerState.MODE_HOLD)
        bag = tmp_path / "open_bag"
        assert call(rclpy_node, StartRecording, "/recorder/start", StartRecording.Request(bag_path=str(bag)),
                    wait=60).success
        # Until the bag holds a flushed chunk: then data is flowing (the subscriptions matched).
        while not (bag / "open_bag_0.mcap").is_file() or (bag / "open_bag_0.mcap").stat().st_size < 20_000:
            assert time.monotonic() < end + 60, "no data reached the recorder"
            time.sleep(0.2)
        for node in nodes.values():
            node.proc.send_signal(sig)
        sent = time.monotonic()
        took = {}
        for name, node in nodes.items():
            node.proc.wait(timeout=10)
            took[name] = time.monotonic() - sent
    finally:
        for node in nodes.values():
            node.stop(signal.SIGKILL)
    for name, node in nodes.items():
        log = node.output()
        assert took[name] <= STOP_BOUND, f"{name} took {took[name]:.2f} s to stop:\n{log}"
        assert node.proc.returncode == 0, f"{name} exited with {node.proc.returncode}:\n{log}"
        assert "Traceback" not in log and "RCLError" not in log, f"{name}:\n{log}"
        assert "garbage collector" in log, f"{name} did not report its collector pauses:\n{log}"
    # Nothing lost: the bag holds every message the recorder says it wrote as it stopped.
    written = ast.literal_eval(nodes["recorder"].output().split("on shutdown: ", 1)[1].splitlines()[0])
    with AnyReader([bag]) as reader:
        read = {}
        for connection, _, _ in reader.messages():
            read[connection.topic] = read.get(connection.topic, 0) + 1
    assert read == {t: n for t, n in written.items() if n} and sum(read.values()) > 0


def test_an_idle_dmp_server_stays_idle_under_load(start_node, rclpy_node, tmp_path):
    """With the simulator stepping (states and /clock at 1 kHz) and two CPU hogs, a DMP
    server that executes nothing takes one state message per step and nothing else:
    about a fifth of a core (measured 21-23 %).  Its services thread once took every
    /clock message on sim time and sat at 100 % of a core; the bound, half a core, sits
    between the two."""
    import subprocess
    import sys
    from dmp_hfpc_msgs.srv import ListTasks
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]    # one per core
    try:
        start_node(["bash", str(ROOT / "scripts" / "sim.sh")], "sim", cwd=tmp_path)
        server = start_node(["bash", str(ROOT / "scripts" / "dmp_server.sh")], "server", cwd=tmp_path)
        assert call(rclpy_node, ListTasks, "/dmp_server/list_tasks", ListTasks.Request(), wait=60).success
        time.sleep(1.0)
        before, wall = cpu_seconds(server.proc.pid), time.monotonic()
        time.sleep(4.0)
        share = (cpu_seconds(server.proc.pid) - before) / (time.monotonic() - wall)
    finally:
        for h in hogs:
            h.kill()
    assert share < 0.5, f"the idle server used {share:.0%} of a core"
    assert server.alive()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_run_aborts_it_saves_its_log_and_leaves_no_traceback(tmp_path, rclpy_node, sig):
    """The server stopped 1 s into a slide: the execute answers success false, "aborted:
    shutdown", with its metrics and the log of what ran saved; the server exits within STOP_BOUND."""
    import rclpy
    from dmp_hfpc.sim.demonstrator import DemoScript
    from dmp_hfpc.viz.report import load_log
    from dmp_hfpc.loop.session import record_demonstration
    from dmp_hfpc.learning.task import learn_task
    from dmp_hfpc.learning.task_file import save_task
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import ExecuteTask, ResetScene, SetControlMode
    from std_srvs.srv import Trigger
    rec = record_demonstration(DemoScript("slide"))
    save_task(learn_task("slide", rec.demonstration(), evaluate=False), tmp_path / "tasks" / "slide.json")
    nodes = _start(tmp_path, ("sim", "controller", "dmp_server"))
    client = rclpy_node.create_client(ExecuteTask, "/dmp_server/execute")
    states = []
    sub = rclpy_node.create_subscription(ControllerState, "/hybrid_controller/state", states.append, 100)
    try:
        end = _set_mode_once_a_state_came(rclpy_node, ControllerState.MODE_GRAVITY_COMPENSATION)
        # The demo pipeline's protocol: limp, tared, reset to the start, held there.
        _spin_states(rclpy_node, states, 100)
        assert call(rclpy_node, Trigger, "/ft_sensor/tare", Trigger.Request()).success
        assert call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide")).success
        assert call(rclpy_node, SetControlMode, "/hybrid_controller/set_mode",
                    SetControlMode.Request(mode=ControllerState.MODE_HOLD)).success
        _spin_states(rclpy_node, states, 100)
        assert client.wait_for_service(timeout_sec=60)
        answer = client.call_async(ExecuteTask.Request(task_name="slide"))
        del states[:]
        while sum(s.mode == ControllerState.MODE_HYBRID for s in states) < 200:    # 1 s at the decimation of 5
            assert time.monotonic() < end + 120, "the run did not start"
            assert not answer.done(), f"the run ended early: {answer.result().message}"
            rclpy.spin_once(rclpy_node, timeout_sec=0.05)
        server = nodes["dmp_server"]
        server.proc.send_signal(sig)
        sent = time.monotonic()
        rclpy.spin_until_future_complete(rclpy_node, answer, timeout_sec=10)
        server.proc.wait(timeout=10)
        took = time.monotonic() - sent
    finally:
        rclpy_node.destroy_subscription(sub)
        rclpy_node.destroy_client(client)
        for node in nodes.values():
            node.stop()           # SIGINT: killed, their services would stay listed for the next test (20 s)
    log = server.output()
    assert answer.done(), f"no answer:\n{log}"
    r = answer.result()
    assert not r.success and r.message == "aborted: shutdown", r.message
    # What ran is kept: a second of hybrid states, less the run's settling before its
    # first setpoint is logged, and the log holds that span to the tick.
    assert r.metrics.duration > 0.5
    ran = load_log(tmp_path / r.log_path)
    assert ran["times"][-1] - ran["times"][0] == pytest.approx(r.metrics.duration, abs=2e-3)
    assert took <= STOP_BOUND and server.proc.returncode == 0, (took, server.proc.returncode, log)
    assert "Traceback" not in log and "RCLError" not in log, log


def _spin_states(node, states: list, n: int, limit: float = 60.0) -> None:
    """Spin until n more ControllerStates have come into `states`."""
    import rclpy
    want, end = len(states) + n, time.monotonic() + limit
    while len(states) < want:
        assert time.monotonic() < end, f"only {len(states) - want + n} of {n} controller states in {limit} s"
        rclpy.spin_once(node, timeout_sec=0.05)


def _start(tmp_path: Path, names) -> dict[str, NodeProcess]:
    """The scripts/<name>.sh processes, in tmp_path, logging to <name>.log."""
    return {name: NodeProcess(["bash", str(ROOT / "scripts" / f"{name}.sh")], tmp_path / f"{name}.log", cwd=tmp_path)
            for name in names}


def _set_mode_once_a_state_came(node, mode: int, limit: float = 60.0) -> float:
    """Set the controller's mode, retrying until it has a state to act on; returns the
    monotonic time the wait was allowed until."""
    from dmp_hfpc_msgs.srv import SetControlMode
    end = time.monotonic() + limit
    while not call(node, SetControlMode, "/hybrid_controller/set_mode", SetControlMode.Request(mode=mode),
                   wait=60).success:
        assert time.monotonic() < end, "the controller never got a state"
        time.sleep(0.2)
    return end


def _children(pid: int) -> list[int]:
    """The live processes whose parent is pid (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue                                          # gone meanwhile
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_the_servers_worker_dies_with_it_on_sigkill(start_node, rclpy_node, tmp_path):
    """kill -9 of the DMP server's process alone (not its group): its learning worker
    (about 300 MB) and multiprocessing's resource tracker end too, instead of running
    on without a parent until killed by hand."""
    import os
    from dmp_hfpc_msgs.srv import ListTasks
    server = start_node(["bash", str(ROOT / "scripts" / "dmp_server.sh")], "server", cwd=tmp_path)
    assert call(rclpy_node, ListTasks, "/dmp_server/list_tasks", ListTasks.Request(), wait=60).success
    pid = server.proc.pid                                     # the wrappers exec the node
    children = _children(pid)
    assert len(children) == 2, (children, server.output())   # the worker, warmed, and the tracker
    os.kill(pid, signal.SIGKILL)
    end = time.monotonic() + 20.0
    while any(map(_alive, children)):
        assert time.monotonic() < end, f"still running 20 s after their server's SIGKILL: {list(filter(_alive, children))}"
        time.sleep(0.05)
