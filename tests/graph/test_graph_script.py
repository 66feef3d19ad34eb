"""scripts/graph.sh as a user runs it: a crashed recorder is started again while the
1 kHz loop goes on, each run keeps its logs, a clean stop still answers the execute
client with the server's result, and the demonstration client names a simulator
that died instead of waiting out its timeout."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from .conftest import call
from .test_shutdown import _alive, _children, _set_mode_once_a_state_came, _spin_states

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]


class GraphScript:
    """graph.sh (composed) in `work`, its own output in graph.out."""

    def __init__(self, work: Path):
        self.out = work / f"graph_{time.monotonic_ns()}.out"
        self._file = self.out.open("w")
        self.proc = subprocess.Popen(["bash", str(ROOT / "scripts" / "graph.sh"), "-p", "surface:=sandpaper",
                                      "-p", "start_pose:=slide"], cwd=work, stdout=self._file,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def node(self, name: str) -> int:
        """The pid of graph.sh's child process running `name` (its command line)."""
        for pid in _children(self.proc.pid):
            try:
                if name in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                    return pid
            except OSError:
                continue
        pytest.fail(f"no {name} under graph.sh: {self.output()}")

    def output(self) -> str:
        self._file.flush()
        return self.out.read_text()

    def wait_for(self, text: str, limit: float = 60.0) -> None:
        end = time.monotonic() + limit
        while text not in self.output():
            assert time.monotonic() < end and self.proc.poll() is None, self.output()
            time.sleep(0.05)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._file.close()
        return self.proc.returncode


@pytest.mark.timeout(600)
def test_graph_script_restarts_a_recorder_keeps_each_runs_logs_and_names_what_left(tmp_path, rclpy_node):
    from dmp_hfpc.sim.demonstrator import DemoScript
    from dmp_hfpc.loop.session import record_demonstration
    from dmp_hfpc.learning.task import learn_task
    from dmp_hfpc.learning.task_file import save_task
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import ListTasks, ResetScene, SetControlMode, StartRecording, StopRecording
    from std_srvs.srv import Trigger
    import rclpy
    rec = record_demonstration(DemoScript("slide"))
    save_task(learn_task("slide", rec.demonstration(), evaluate=False), tmp_path / "tasks" / "slide.json")
    graph = GraphScript(tmp_path)
    try:
        graph.wait_for("[graph] recorder")
        assert call(rclpy_node, ListTasks, "/dmp_server/list_tasks", ListTasks.Request(), wait=60).success
        loop = graph.node("bringup/loop")
        # 1. A recorder killed outright is started again, once, and the loop goes on.
        os.kill(graph.node("recorder"), signal.SIGKILL)
        graph.wait_for("the recorder exited (code 137): starting it again, once")
        started = call(rclpy_node, StartRecording, "/recorder/start",
                       StartRecording.Request(bag_path=str(tmp_path / "after_restart")), wait=60)
        assert started.success, started.message
        assert call(rclpy_node, StopRecording, "/recorder/stop", StopRecording.Request()).success
        assert _alive(loop) and graph.node("bringup/loop") == loop
        # 2. A clean stop mid-run: the execute client prints the server's result.
        states = []
        sub = rclpy_node.create_subscription(ControllerState, "/hybrid_controller/state", states.append, 100)
        _set_mode_once_a_state_came(rclpy_node, ControllerState.MODE_GRAVITY_COMPENSATION)
        assert call(rclpy_node, Trigger, "/ft_sensor/tare", Trigger.Request()).success
        assert call(rclpy_node, ResetScene, "/sim/reset_scene", ResetScene.Request(start_pose="slide")).success
        assert call(rclpy_node, SetControlMode, "/hybrid_controller/set_mode",
                    SetControlMode.Request(mode=ControllerState.MODE_HOLD)).success
        _spin_states(rclpy_node, states, 50)
        cli = subprocess.Popen(["ros2", "run", "dmp_hfpc_learning", "execute", "--task", "slide", "--no-progress"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        end = time.monotonic() + 120
        while sum(s.mode == ControllerState.MODE_HYBRID for s in states) < 100:
            assert time.monotonic() < end and cli.poll() is None, "the run did not start"
            rclpy.spin_once(rclpy_node, timeout_sec=0.05)
        rclpy_node.destroy_subscription(sub)
        graph.stop()
        out, _ = cli.communicate(timeout=30)
        assert cli.returncode == 1 and "message: aborted: shutdown" in out and "left the graph" not in out, out
    finally:
        graph.stop()
    first = (tmp_path / "graph_logs" / "latest").resolve()
    # 3. A second run in the same folder: its own logs, the first's kept, `latest` the newest.
    graph = GraphScript(tmp_path)
    try:
        graph.wait_for("[graph] recorder")
        assert call(rclpy_node, ListTasks, "/dmp_server/list_tasks", ListTasks.Request(), wait=60).success
        second = (tmp_path / "graph_logs" / "latest").resolve()
        assert second != first and (first / "loop.log").stat().st_size > 0
        assert (first / "recorder_restarted.log").is_file() and (first / "recorder.log").is_file()
        # 4. The simulator dies during a demonstration: its client says so at once.
        _set_mode_once_a_state_came(rclpy_node, ControllerState.MODE_GRAVITY_COMPENSATION)
        demo = subprocess.Popen(["ros2", "run", "dmp_hfpc_sim", "run_demonstration", "slide", "--no-progress"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        _wait_for_goal_accepted(rclpy_node)
        os.kill(graph.node("bringup/loop"), signal.SIGKILL)
        killed = time.monotonic()
        try:
            out, _ = demo.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            demo.kill()
            pytest.fail(f"the demonstration client still waits 30 s after the simulator died: {demo.communicate()[0]}")
        took = time.monotonic() - killed
        assert demo.returncode == 3 and "the simulator (sim_bridge) left the graph" in out, out
        assert took < 5.0, (took, out)
        graph.wait_for("a node exited")
    finally:
        graph.stop()


def _wait_for_goal_accepted(node, limit: float = 60.0) -> None:
    """Until the demonstrate action reports a running goal (its status topic)."""
    import rclpy
    from action_msgs.msg import GoalStatus, GoalStatusArray
    seen = []
    sub = node.create_subscription(GoalStatusArray, "/sim/demonstrate/_action/status", seen.append, 10)
    end = time.monotonic() + limit
    try:
        while not any(s.status == GoalStatus.STATUS_EXECUTING for m in seen for s in m.status_list):
            assert time.monotonic() < end, "the demonstration did not start"
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_subscription(sub)
