"""Interfaces across processes: every message type, a service, bad requests."""
from __future__ import annotations

import sys
import time

import numpy as np
import pytest

from .conftest import HELPERS, call

pytestmark = pytest.mark.graph

MESSAGE_TYPES = ["HybridCommand", "JointEffortCommand", "ControllerState", "PhaseInfo",
                 "ExecutionMetrics"]


def _filled(cls, seed: int):
    """An instance of cls with every field set to a distinct non-default value."""
    from rosidl_parser.definition import (AbstractNestedType, BasicType, NamespacedType,
                                          AbstractString)
    msg = cls()
    for i, (field, slot) in enumerate(zip(msg.get_fields_and_field_types(), cls.SLOT_TYPES)):
        value = seed * 100 + i + 1

        def scalar(t, k):
            if isinstance(t, AbstractString):
                return f"value-{k}"
            if isinstance(t, NamespacedType):
                module = __import__(".".join(t.namespaces), fromlist=[t.name])
                return _filled(getattr(module, t.name), k)
            name = t.typename
            if name == "boolean":
                return True
            if name in ("float", "double"):
                return float(k) + 0.25
            if name in ("octet", "uint8", "char"):
                return k % 200 + 1
            return k
        if isinstance(slot, AbstractNestedType):
            size = getattr(slot, "size", 3) or 3
            items = [scalar(slot.value_type, value + j) for j in range(size)]
            if isinstance(slot.value_type, BasicType) and slot.value_type.typename in ("float", "double"):
                items = np.array(items) if hasattr(slot, "size") and slot.size else items
            setattr(msg, field, items)
        else:
            setattr(msg, field, scalar(slot, value))
    return msg


def test_every_message_type_round_trips_between_processes(start_node, rclpy_node):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    import dmp_hfpc_msgs.msg as msgs

    echo = start_node([sys.executable, str(HELPERS / "echo_messages.py")], "echo")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    sent, received, pubs, subs = {}, {}, {}, []
    for k, name in enumerate(MESSAGE_TYPES):
        cls = getattr(msgs, name)
        sent[name] = _filled(cls, k + 1)
        pubs[name] = rclpy_node.create_publisher(cls, f"/rt/{name}/ping", qos)
        subs.append(rclpy_node.create_subscription(
            cls, f"/rt/{name}/pong", lambda m, n=name: received.setdefault(n, m), qos))
    deadline = time.monotonic() + 30.0
    while len(received) < len(MESSAGE_TYPES) and time.monotonic() < deadline:
        for name in MESSAGE_TYPES:
            if name not in received:
                pubs[name].publish(sent[name])
        rclpy.spin_once(rclpy_node, timeout_sec=0.1)
    assert echo.alive(), echo.output()
    assert sorted(received) == sorted(MESSAGE_TYPES), f"no echo for {set(MESSAGE_TYPES) - set(received)}"
    for name in MESSAGE_TYPES:
        assert received[name] == sent[name], f"{name} changed in transit"
        assert received[name] != getattr(msgs, name)(), f"{name} filler left defaults"


@pytest.fixture(scope="module")
def recorder(tmp_path_factory, rclpy_node):
    """The real recorder node, started with ros2 run (the fallback where no ros2cli)."""
    from .conftest import NodeProcess
    work = tmp_path_factory.mktemp("recorder")
    node = NodeProcess(["ros2", "run", "dmp_hfpc_learning", "recorder", "--ros-args",
                        "-r", "__node:=rt_recorder", "-p", f"output_dir:={work}"],
                       work / "recorder.log", cwd=work)
    yield node, work
    node.stop()


def test_service_round_trip_and_ros_args(recorder, rclpy_node):
    """start/stop served by another process; --ros-args renamed the node."""
    from dmp_hfpc_msgs.srv import StartRecording, StopRecording
    node, work = recorder
    bag = work / "roundtrip"
    started = call(rclpy_node, StartRecording, "/rt_recorder/start",
                   StartRecording.Request(bag_path=str(bag), topics=["/rt/none"]))
    assert started.success, started.message
    assert started.bag_path == str(bag)
    stopped = call(rclpy_node, StopRecording, "/rt_recorder/stop", StopRecording.Request())
    assert stopped.success, stopped.message
    assert (bag / "metadata.yaml").is_file() and (bag / "roundtrip_0.mcap").is_file()
    assert node.alive(), node.output()


@pytest.mark.parametrize("case", ["stop_idle", "existing_bag", "bad_topic", "second_start"])
def test_bad_request_answers_failure_and_node_survives(recorder, rclpy_node, case):
    from dmp_hfpc_msgs.srv import StartRecording, StopRecording
    node, work = recorder
    if case == "stop_idle":
        answer = call(rclpy_node, StopRecording, "/rt_recorder/stop", StopRecording.Request())
        expected = "not recording"
    elif case == "existing_bag":
        (work / "taken").mkdir(exist_ok=True)
        answer = call(rclpy_node, StartRecording, "/rt_recorder/start",
                      StartRecording.Request(bag_path=str(work / "taken")))
        expected = "exists already"
    elif case == "bad_topic":
        answer = call(rclpy_node, StartRecording, "/rt_recorder/start",
                      StartRecording.Request(bag_path=str(work / "b"), topics=["not a topic!"]))
        expected = "bad topic name"
    else:
        first = call(rclpy_node, StartRecording, "/rt_recorder/start",
                     StartRecording.Request(bag_path=str(work / "first")))
        assert first.success, first.message
        answer = call(rclpy_node, StartRecording, "/rt_recorder/start",
                      StartRecording.Request(bag_path=str(work / "second")))
        expected = "already recording"
        assert call(rclpy_node, StopRecording, "/rt_recorder/stop", StopRecording.Request()).success
        assert not (work / "second").exists()
    assert answer.success is False
    assert expected in answer.message
    assert node.alive(), node.output()
    # ...and it still serves a good request afterwards.
    again = call(rclpy_node, StopRecording, "/rt_recorder/stop", StopRecording.Request())
    assert again.success is False and again.message == "not recording"
