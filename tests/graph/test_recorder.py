"""The recorder node: lossless raw recording at 1 kHz, and SIGTERM leaves a bag."""
from __future__ import annotations

import signal
import sys
import time

import pytest
from rosbags.highlevel import AnyReader

from dmp_hfpc.bag import topic_counts

from .conftest import HELPERS, call

pytestmark = pytest.mark.graph

TOPICS = ["/joint_states", "/ft_sensor/wrench"]


def _start_recorder(start_node, work, name):
    return start_node(["ros2", "run", "dmp_hfpc_learning", "recorder", "--ros-args",
                       "-r", f"__node:={name}"], name, cwd=work)


def test_records_every_message_at_1khz(start_node, rclpy_node, tmp_path):
    from dmp_hfpc_msgs.srv import StartRecording, StopRecording
    recorder = _start_recorder(start_node, tmp_path, "rec_lossless")
    bag = tmp_path / "burst"
    started = call(rclpy_node, StartRecording, "/rec_lossless/start",
                   StartRecording.Request(bag_path=str(bag), topics=TOPICS))
    assert started.success, started.message
    n = 3000
    pub = start_node([sys.executable, str(HELPERS / "publish_burst.py"), str(n), "1000"], "pub")
    assert pub.proc.wait(timeout=60) == 0, pub.output()
    stopped = call(rclpy_node, StopRecording, "/rec_lossless/stop", StopRecording.Request())
    assert stopped.success, stopped.message
    assert dict(zip(stopped.topics, stopped.message_counts)) == {t: n for t in TOPICS}
    assert topic_counts(bag) == {t: n for t in TOPICS}
    with AnyReader([bag]) as reader:
        forces = [reader.deserialize(raw, c.msgtype).wrench.force.z
                  for c, _, raw in reader.messages() if c.topic == "/ft_sensor/wrench"]
    assert forces == [float(k) for k in range(n)], "messages lost, duplicated or reordered"
    assert recorder.alive()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_recording_leaves_a_readable_bag(start_node, rclpy_node, tmp_path, sig):
    from dmp_hfpc_msgs.srv import StartRecording
    name = f"rec_sig{int(sig)}"
    recorder = _start_recorder(start_node, tmp_path, name)
    bag = tmp_path / "killed"
    assert call(rclpy_node, StartRecording, f"/{name}/start",
                StartRecording.Request(bag_path=str(bag), topics=TOPICS)).success
    start_node([sys.executable, str(HELPERS / "publish_burst.py"), "0", "1000", "--forever"], "pub")
    deadline = time.monotonic() + 30
    # Wait until the bag holds at least one flushed chunk, i.e. data is flowing.
    while (bag / "killed_0.mcap").stat().st_size < 20_000:
        assert time.monotonic() < deadline, "no data reached the recorder"
        time.sleep(0.2)
    assert recorder.stop(sig) == 0, recorder.output()
    assert (bag / "metadata.yaml").is_file()
    counts = topic_counts(bag)
    assert counts["/joint_states"] > 100
    with AnyReader([bag]) as reader:
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
    assert n == sum(counts.values())
