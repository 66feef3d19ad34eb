"""The controller's command gate (dmp_hfpc_ros.command_gate): the run id read from a
real HybridCommand's CDR bytes, foreign commands counted and reported once per period."""
from __future__ import annotations

import pytest

rclpy_serialization = pytest.importorskip("rclpy.serialization")


def _cdr(run_id: int, **fields) -> bytes:
    from dmp_hfpc_msgs.msg import HybridCommand
    msg = HybridCommand(run_id=run_id, phase_name="in_contact", **fields)
    msg.header.frame_id = "a frame name of some length"
    return rclpy_serialization.serialize_message(msg)


@pytest.mark.parametrize("run_id", [0, 1, 2**40 + 7, 2**64 - 1])
def test_the_run_id_is_read_from_the_serialised_message(run_id):
    from dmp_hfpc_ros.command_gate import run_id_of
    assert run_id_of(_cdr(run_id)) == run_id
    assert run_id_of(b"\x00\x01\x00\x00") is None                        # too short to hold one


def test_only_the_runs_commands_pass_and_the_others_are_counted_and_reported_once_per_period(monkeypatch):
    from dmp_hfpc_ros import command_gate
    now = [1000.0]
    monkeypatch.setattr(command_gate.time, "monotonic", lambda: now[0])
    gate = command_gate.CommandGate(run_id=42)
    assert gate.admit(_cdr(42)) and gate.report() == ""
    assert not any(gate.admit(_cdr(0)) for _ in range(5000))
    said = gate.report()
    assert said.startswith("dropped 5000 HybridCommand(s) of another run than the running execution's "
                           "(run_id 0, not 42)") and said.endswith("5000 in all"), said
    gate.admit(_cdr(7))
    assert gate.report() == ""                                           # within the period: not again
    now[0] += command_gate.REPORT_PERIOD
    assert "dropped 1 HybridCommand(s)" in gate.report() and gate.dropped == 5001


def test_outside_a_run_no_command_passes():
    from dmp_hfpc_ros.command_gate import CommandGate
    gate = CommandGate(None)
    assert not gate.admit(_cdr(0)) and gate.dropped == 1
    assert "(run_id 0, none is taken outside a run)" in gate.report()


def test_each_run_has_a_command_topic_of_its_own_and_run_id_0_the_public_one():
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from dmp_hfpc_ros.command_gate import COMMAND_TOPIC, command_topic
    assert command_topic(0) == COMMAND_TOPIC == "/hybrid_controller/command"
    topics = {command_topic(r) for r in (1, 2, 2**63)}
    assert len(topics) == 3 and COMMAND_TOPIC not in topics
    for topic in topics:
        validate_full_topic_name(topic)                                  # raises on a name ROS refuses
        assert topic.startswith(COMMAND_TOPIC + "/run_")
