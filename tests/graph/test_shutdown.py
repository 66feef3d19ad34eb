"""SIGINT or SIGTERM stops every node of the graph within 2 s, cleanly: exit code 0,
no traceback in any log, and the recording that was open is a readable bag."""
from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from .conftest import NodeProcess, call

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
NODES = ("sim", "controller", "dmp_server", "recorder")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_every_node_stops_within_2_s_without_a_traceback(tmp_path, rclpy_node, sig):
    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import SetControlMode, StartRecording
    nodes = {name: NodeProcess(["bash", str(ROOT / "scripts" / f"{name}.sh")], tmp_path / f"{name}.log", cwd=tmp_path)
             for name in NODES}
    try:
        # The loop busy: the arm held in lockstep, a recording open.
        end = time.monotonic() + 60
        while not call(rclpy_node, SetControlMode, "/hybrid_controller/set_mode",
                       SetControlMode.Request(mode=ControllerState.MODE_HOLD), wait=60).success:
            assert time.monotonic() < end, "the controller never got a state to hold"
            time.sleep(0.2)
        bag = tmp_path / "open_bag"
        assert call(rclpy_node, StartRecording, "/recorder/start", StartRecording.Request(bag_path=str(bag)),
                    wait=60).success
        time.sleep(1.0)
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
        assert took[name] <= 2.0, f"{name} took {took[name]:.2f} s to stop:\n{log}"
        assert node.proc.returncode == 0, f"{name} exited with {node.proc.returncode}:\n{log}"
        assert "Traceback" not in log and "RCLError" not in log, f"{name}:\n{log}"
        assert "garbage collector" in log, f"{name} did not report its collector pauses:\n{log}"
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) > 500
