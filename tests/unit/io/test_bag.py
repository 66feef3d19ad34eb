"""rosbag2 MCAP bags written by dmp_hfpc.io.bag, read back by rosbags, mcap and us."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from dmp_hfpc.io.bag import (MCAP_MAGIC, BagError, BagWriter, make_typestore, read_messages, recovery, reindex,
                          topic_counts)

MSG_DIR = Path(__file__).resolve().parents[3] / "dmp_hfpc_msgs" / "msg"


@pytest.fixture(scope="module")
def store():
    return make_typestore({"dmp_hfpc_msgs": MSG_DIR})


def _joint_state(store, k: int) -> bytes:
    T = store.types
    stamp = T["builtin_interfaces/msg/Time"](sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="base"),
        name=["right_s0", "right_s1"], position=np.array([0.1 * k, -0.2]),
        velocity=np.array([0.0, 0.0]), effort=np.array([1.0, 2.0]))
    return store.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def _command(store, k: int) -> bytes:
    msg = store.types["dmp_hfpc_msgs/msg/HybridCommand"]
    default = store.types
    cmd = msg(
        run_id=7,
        header=default["std_msgs/msg/Header"](stamp=default["builtin_interfaces/msg/Time"](sec=0, nanosec=k), frame_id="base"),
        next_stamp=default["builtin_interfaces/msg/Time"](sec=0, nanosec=k + 10_000_000),
        pose=default["geometry_msgs/msg/Pose"](position=default["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=float(k)),
                                                orientation=default["geometry_msgs/msg/Quaternion"](x=0.0, y=1.0, z=0.0, w=0.0)),
        twist=default["geometry_msgs/msg/Twist"](linear=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                  angular=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
        accel=default["geometry_msgs/msg/Accel"](linear=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                  angular=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
        constraint_frame=default["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        selection=np.array([1, 1, 0, 1, 1, 1], dtype=float), force_desired=2.0,
        wrench_desired=default["geometry_msgs/msg/Wrench"](force=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-2.0),
                                                            torque=default["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
        ies_beta=1.0, phase_name="in_contact_0", phase_type=2)
    return store.serialize_cdr(cmd, "dmp_hfpc_msgs/msg/HybridCommand")


@pytest.fixture
def bag(tmp_path, store):
    path = tmp_path / "demo"
    with BagWriter(path, store) as writer:
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/hybrid_controller/command", "dmp_hfpc_msgs/msg/HybridCommand")
        for k in range(500):
            writer.write("/joint_states", 1_000_000 * k, _joint_state(store, k))
            if k % 2 == 0:
                writer.write("/hybrid_controller/command", 1_000_000 * k, _command(store, k))
    return path


def test_layout_is_rosbag2(bag):
    assert sorted(p.name for p in bag.iterdir()) == ["demo_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["demo_0.mcap"]
    assert info["message_count"] == 750
    assert info["duration"]["nanoseconds"] == 499_000_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/joint_states"]["message_count"] == 500
    assert topics["/hybrid_controller/command"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert topics["/joint_states"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"


def test_mcap_records_match_the_ros2_profile(bag):
    with (bag / "demo_0.mcap").open("rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas["dmp_hfpc_msgs/msg/HybridCommand"].encoding == "ros2msg"
        text = schemas["dmp_hfpc_msgs/msg/HybridCommand"].data.decode()
        assert "MSG: geometry_msgs/Pose" in text and "float64[6] selection" in text
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
        assert summary.statistics.message_count == 750
        meta = list(reader.iter_metadata())
        assert [m.name for m in meta] == ["rosbag2"]
        assert "serialized_metadata" in meta[0].metadata


def test_rosbags_anyreader_deserialises_every_message(bag):
    with AnyReader([bag]) as reader:
        seen = {"/joint_states": 0, "/hybrid_controller/command": 0}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen[conn.topic] += 1
            if conn.topic == "/hybrid_controller/command":
                assert msg.phase_name == "in_contact_0"
                assert msg.selection.tolist() == [1, 1, 0, 1, 1, 1]
    assert seen == {"/joint_states": 500, "/hybrid_controller/command": 250}


def test_mcap_ros2_decoder_reads_custom_messages(bag):
    with (bag / "demo_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        forces = [m.force_desired for _, _, _, m in
                  reader.iter_decoded_messages(topics=["/hybrid_controller/command"])]
    assert forces == [2.0] * 250


def test_read_messages_in_time_order(bag, store):
    msgs = list(read_messages(bag, store, topics=["/joint_states"]))
    assert len(msgs) == 500
    assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
    assert msgs[10].msg.position[0] == pytest.approx(1.0)
    assert topic_counts(bag) == {"/joint_states": 500, "/hybrid_controller/command": 250}


def test_truncated_bag_is_a_clear_error(bag, store):
    mcap = bag / "demo_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="unreadable|not finished"):
        list(read_messages(bag, store))


def test_missing_bag_and_overwrite_are_errors(tmp_path, store, bag):
    with pytest.raises(BagError, match="does not exist"):
        list(read_messages(tmp_path / "nope", store))
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag, store)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        list(read_messages(empty, store))


def test_unknown_topic_or_type_is_refused(tmp_path, store):
    with BagWriter(tmp_path / "b", store) as writer:
        with pytest.raises(BagError, match="unknown message type"):
            writer.add_topic("/x", "nope_msgs/msg/Nothing")
        with pytest.raises(BagError, match="not added"):
            writer.write("/x", 0, b"")


def _crashed_bag(tmp_path, store, seconds: float = 2.0, cut: int = 0):
    """A bag as a SIGKILL leaves it: 1 kHz joint states and 500 Hz custom commands
    written for `seconds` of log time, the writer never closed; the bytes on disk
    (less `cut` of them: a record half written) copied aside."""
    live = tmp_path / "live"
    writer = BagWriter(live, store)
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    writer.add_topic("/hybrid_controller/command", "dmp_hfpc_msgs/msg/HybridCommand")
    n = int(seconds * 1000)
    for k in range(n):
        writer.write("/joint_states", 1_000_000 * k, _joint_state(store, k))
        if k % 2 == 0:
            writer.write("/hybrid_controller/command", 1_000_000 * k, _command(store, k))
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    data = (live / "live_0.mcap").read_bytes()
    (crashed / "crashed_0.mcap").write_bytes(data[: len(data) - cut])
    writer.close()
    return crashed, (n - 1) * 1_000_000


@pytest.mark.parametrize("cut", [0, 7], ids=["whole-records", "half-a-record"])
def test_a_killed_writer_loses_under_flush_period_and_reindex_rebuilds_the_bag(tmp_path, store, cut):
    bag, last_written_ns = _crashed_bag(tmp_path, store, cut=cut)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="reindex --bag"):               # what learn and segment say
        list(read_messages(bag, store))
    result = reindex(bag)
    # Flushed every 0.1 s of log time; a record cut short loses at most one more flush.
    assert last_written_ns - result.last_ns <= (0.1 if cut == 0 else 0.2) * 1e9 + 1_000_000
    assert result.first_ns == 0 and bool(result.note) == (cut > 0)
    assert (bag / "crashed_0.mcap.unfinished").is_file()                 # the original, kept
    with AnyReader([bag]) as reader:                                     # rosbags, from metadata.yaml
        states = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                  if c.topic == "/joint_states"]
        commands = [c for c in reader.connections if c.topic == "/hybrid_controller/command"]
    assert [m.position[0] for m in states] == pytest.approx([0.1 * k for k in range(len(states))])
    assert commands and commands[0].msgtype == "dmp_hfpc_msgs/msg/HybridCommand"
    assert topic_counts(bag) == result.counts and result.counts["/joint_states"] == len(states)
    assert [m.msg.position[0] for m in read_messages(bag, store, ["/joint_states"])][:3] == \
        pytest.approx([0.0, 0.1, 0.2])
    assert reindex(bag).note == "complete already: left as it is"


def test_reindex_of_nothing_is_a_clear_error(tmp_path):
    with pytest.raises(BagError, match="does not exist|not a directory"):
        reindex(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        reindex(empty)
    # Random bytes named .mcap: neither learn nor reindex calls them an unfinished bag.
    (empty / "empty_0.mcap").write_bytes(np.random.default_rng(0).bytes(5000))
    for read in (reindex, lambda bag: list(read_messages(bag, make_typestore())), topic_counts):
        with pytest.raises(BagError, match=r"empty_0.mcap is not an MCAP file \(it does not begin with MCAP's "
                                           r"magic bytes\)"):
            read(empty)
    # Half of the magic, as a writer killed at once leaves it: unfinished, and nothing in it.
    (empty / "empty_0.mcap").write_bytes(MCAP_MAGIC[:4])
    with pytest.raises(BagError, match="nothing to recover"):
        reindex(empty)


def test_a_reindexed_bag_says_it_was_recovered_and_what_it_lost(tmp_path, store):
    """reindex marks the bag (metadata.yaml's custom_data, which rosbag2 keeps), and a
    demonstration loaded from it carries the note; a finished bag has none."""
    bag, _ = _crashed_bag(tmp_path, store, cut=7)
    result = reindex(bag)
    note = recovery(bag)
    span = (result.last_ns - result.first_ns) * 1e-9
    assert note.startswith("recovered by reindex from a recording its recorder never finished") and (
        f"it ends {span:.3f} s after its first message" in note
        and f"{result.note.split()[2]} byte(s) after the last whole record were dropped" in note
        and "flush period (0.1 s)" in note), note
    with AnyReader([bag]) as reader:
        assert reader.topics                                           # rosbags still reads it
    assert recovery(tmp_path / "live") == ""                           # the writer finished that one
