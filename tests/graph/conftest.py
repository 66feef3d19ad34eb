"""Fixtures that start real ROS nodes as separate processes."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

HELPERS = Path(__file__).resolve().parents[1] / "support" / "helpers"
# s a node may take to stop on SIGINT/SIGTERM: ros2 launch's sigterm_timeout, after
# which launch escalates (to SIGTERM, then SIGKILL), so a slower node is killed mid-cleanup.
STOP_BOUND = 5.0


class NodeProcess:
    """A node in its own process, output kept in a log file for failure reports."""

    def __init__(self, cmd: list[str], log: Path, cwd: Path | None = None):
        self.cmd, self.log_path = cmd, log
        self._log = log.open("w")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     cwd=cwd, start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        if self.alive():
            if sig == signal.SIGKILL:
                os.killpg(self.proc.pid, signal.SIGKILL)     # the node, not just its wrapper
            else:
                self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class TimedProcess:
    """A client process whose output lines are kept with the monotonic time each was
    read: when it *said* something, apart from how long its exit then took."""

    def __init__(self, cmd: list[str]):
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)   # a test can signal its group alone
        self.pid = self.proc.pid
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line))

    def poll(self) -> int | None:
        return self.proc.poll()

    def kill(self) -> None:
        self.proc.kill()

    @property
    def returncode(self) -> int | None:
        return self.proc.returncode

    def communicate(self, timeout: float) -> tuple[str, None]:
        """Wait for the exit (and the last line); all the output."""
        self.proc.wait(timeout)
        self._reader.join(timeout)
        return "".join(line for _, line in self.lines), None

    def said_at(self, text: str) -> float | None:
        """The monotonic time the first line holding `text` was read, or None."""
        return next((t for t, line in self.lines if text in line), None)


@pytest.fixture
def start_node(tmp_path):
    started: list[NodeProcess] = []

    def start(cmd: list[str], name: str = "node", cwd: Path | None = None) -> NodeProcess:
        node = NodeProcess(cmd, tmp_path / f"{name}_{len(started)}.log", cwd)
        started.append(node)
        return node

    yield start
    for node in started:
        node.stop()


@pytest.fixture(scope="module")
def rclpy_node():
    """An rclpy node in the test process (for clients, publishers, subscribers)."""
    import rclpy
    from rclpy.node import Node
    rclpy.init()
    node = Node(f"test_client_{os.getpid()}")
    yield node
    node.destroy_node()
    rclpy.shutdown()


def call(node, srv_type, name: str, request, wait: float = 20.0, timeout: float = 20.0):
    """Call a service from the test's node; fail the test if it never answers.

    One client per (node, service) for the node's life: a client created just before
    its call can lose the response, when the server has not yet matched the client's
    response reader (Fast DDS: "failed to send response"), and a new client per call
    made every call a first one."""
    import rclpy
    clients = node.__dict__.setdefault("_test_clients", {})       # they go with the node
    client = clients.get((srv_type, name))
    first = client is None
    if first:
        client = clients[(srv_type, name)] = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=wait), f"service {name} did not appear"
    for _ in range(2):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        # A new client's first response can still be lost to the match race above (the
        # server logs "failed to send response"); that one request is sent once more.
        if not first:
            break
    pytest.fail(f"service {name} did not answer within {timeout} s")


def ros2(*args: str, timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    """Run the `ros2` on PATH (real ros2cli or the project's fallback)."""
    return subprocess.run(["ros2", *args], capture_output=True, text=True, timeout=timeout, **kw)
