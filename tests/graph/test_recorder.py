"""The recorder node: lossless raw recording at 1 kHz, and SIGTERM leaves a bag."""
from __future__ import annotations

import signal
import sys
import time

import pytest
from rosbags.highlevel import AnyReader

from dmp_hfpc.io.bag import topic_counts

from .conftest import HELPERS, call

pytestmark = pytest.mark.graph

TOPICS = ["/joint_states", "/ft_sensor/wrench"]


def _start_recorder(start_node, work, name):
    return start_node(["ros2", "run", "dmp_hfpc_learning", "recorder", "--ros-args",
                       "-r", f"__node:={name}"], name, cwd=work)


def _recording_a_stream(start_node, rclpy_node, tmp_path, name, bag_name):
    """A recorder `name` recording TOPICS into tmp_path/bag_name from a 1 kHz publisher
    that runs on, once data reaches the file: (recorder, bag)."""
    from dmp_hfpc_msgs.srv import StartRecording
    recorder = _start_recorder(start_node, tmp_path, name)
    bag = tmp_path / bag_name
    assert call(rclpy_node, StartRecording, f"/{name}/start",
                StartRecording.Request(bag_path=str(bag), topics=TOPICS)).success
    start_node([sys.executable, str(HELPERS / "publish_burst.py"), "0", "1000", "--forever"], "pub")
    deadline = time.monotonic() + 30
    while (bag / f"{bag_name}_0.mcap").stat().st_size < 20_000:       # flushed chunks: data flows
        assert time.monotonic() < deadline, "no data reached the recorder"
        time.sleep(0.2)
    return recorder, bag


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


def _received(rclpy_node, n: int, wall_limit: float = 60.0) -> None:
    """Spin until this node has taken n more messages of the wrench stream (reliable, as
    the recorder takes it): that much has been published to the recorder too."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    got = [0]
    sub = rclpy_node.create_subscription(WrenchStamped, "/ft_sensor/wrench", lambda _: got.__setitem__(0, got[0] + 1),
                                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        deadline = time.monotonic() + wall_limit
        while got[0] < n:
            assert time.monotonic() < deadline, f"only {got[0]} of {n} messages in {wall_limit:.0f} s"
            rclpy.spin_once(rclpy_node, timeout_sec=0.05)
    finally:
        rclpy_node.destroy_subscription(sub)


def _advertised(rclpy_node, topics, wall_limit=30.0):
    deadline = time.monotonic() + wall_limit
    while not set(topics) <= {name for name, _ in rclpy_node.get_topic_names_and_types()}:
        assert time.monotonic() < deadline, f"{topics} were not advertised"
        time.sleep(0.05)


def test_start_answers_once_the_stream_reaches_the_bag(start_node, rclpy_node, tmp_path):
    """A publisher that streams before anyone listens (a simulator): the bag holds a
    message logged before start answered, so a demonstration begun on the answer is
    recorded from its first step; and from there on nothing is lost or reordered,
    although the start took the first messages itself while it waited."""
    from dmp_hfpc_msgs.srv import StartRecording, StopRecording
    start_node([sys.executable, str(HELPERS / "publish_burst.py"), "0", "1000", "--forever", "--at-once"], "pub")
    _advertised(rclpy_node, TOPICS)
    _start_recorder(start_node, tmp_path, "rec_ready")
    bag = tmp_path / "ready"
    started = call(rclpy_node, StartRecording, "/rec_ready/start", StartRecording.Request(bag_path=str(bag), topics=TOPICS))
    answered_ns = time.time_ns()               # the recorder logs by the system clock here
    assert started.success and "no message yet" not in started.message, started.message
    _received(rclpy_node, 500)
    assert call(rclpy_node, StopRecording, "/rec_ready/stop", StopRecording.Request()).success
    with AnyReader([bag]) as reader:
        logged = {t: [(stamp, reader.deserialize(raw, c.msgtype)) for c, stamp, raw in reader.messages()
                      if c.topic == t] for t in TOPICS}
    for topic, messages in logged.items():
        assert messages[0][0] < answered_ns, f"{topic}: the bag starts after start answered"
    forces = [m.wrench.force.z for _, m in logged["/ft_sensor/wrench"]]
    assert forces == [float(k) for k in range(int(forces[0]), int(forces[0]) + len(forces))], "lost or reordered"
    assert len(forces) > 300


def test_start_names_a_ready_topic_that_sends_nothing(start_node, rclpy_node, tmp_path):
    from dmp_hfpc_msgs.srv import StartRecording, StopRecording
    start_node([sys.executable, str(HELPERS / "publish_burst.py"), "0", "1000", "--silent"], "pub")
    _advertised(rclpy_node, TOPICS)
    start_node(["ros2", "run", "dmp_hfpc_learning", "recorder", "--ros-args", "-r", "__node:=rec_silent",
                "-p", "ready_timeout:=0.5"], "rec_silent", cwd=tmp_path)
    t0 = time.monotonic()
    started = call(rclpy_node, StartRecording, "/rec_silent/start",
                   StartRecording.Request(bag_path=str(tmp_path / "silent"), topics=TOPICS))
    assert time.monotonic() - t0 >= 0.5
    assert started.success, started.message           # it records: the messages may still come
    assert "no message yet from /ft_sensor/wrench, /joint_states" in started.message, started.message
    assert call(rclpy_node, StopRecording, "/rec_silent/stop", StopRecording.Request()).success


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_recording_leaves_a_readable_bag(start_node, rclpy_node, tmp_path, sig):
    recorder, bag = _recording_a_stream(start_node, rclpy_node, tmp_path, f"rec_sig{int(sig)}", "killed")
    assert recorder.stop(sig) == 0, recorder.output()
    assert (bag / "metadata.yaml").is_file()
    counts = topic_counts(bag)
    assert counts["/joint_states"] > 100
    with AnyReader([bag]) as reader:
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype) is not None)
    assert n == sum(counts.values())


def test_sigkill_mid_recording_loses_under_0_2_s_and_reindex_rebuilds_the_bag(start_node, rclpy_node, tmp_path):
    """kill -9 leaves no metadata.yaml and no MCAP summary.  `reindex` rebuilds both; the
    recovered messages reach to within 0.2 s of the kill (the writer flushes every 0.1 s)."""
    import subprocess
    recorder, bag = _recording_a_stream(start_node, rclpy_node, tmp_path, "rec_kill", "killed9")
    _received(rclpy_node, 1500)
    killed_ns = time.time_ns()                 # the recorder logs by the system clock here
    recorder.stop(signal.SIGKILL)
    assert not (bag / "metadata.yaml").exists()
    done = subprocess.run(["ros2", "run", "dmp_hfpc_learning", "reindex", "--bag", str(bag)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    with AnyReader([bag]) as reader:
        stamps = [t for c, t, raw in reader.messages() if c.topic == "/ft_sensor/wrench"]
        forces = [reader.deserialize(raw, c.msgtype).wrench.force.z
                  for c, _, raw in reader.messages() if c.topic == "/ft_sensor/wrench"]
    assert len(stamps) > 1000
    assert killed_ns - stamps[-1] < 0.2e9, f"the bag ends {(killed_ns - stamps[-1]) * 1e-9:.3f} s before the kill"
    assert forces == [float(k) for k in range(len(forces))], "messages lost or reordered before the kill"
