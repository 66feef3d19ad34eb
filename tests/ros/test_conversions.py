"""The nodes' message conversions (dmp_hfpc_ros.conversions), pinned to the core's
in-process conversions: a setpoint that travels as a serialized HybridCommand gives
the control law the same command as the in-process runner's."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from dmp_hfpc.learning.contact import PHASE_TYPES
from dmp_hfpc.execution.metrics import command_from_setpoint
from dmp_hfpc.robot.arm import ARM_JOINTS
from dmp_hfpc.control.supervisor import MODE_NAMES, SETTABLE_MODES
from dmp_hfpc.learning.task import learn_task
from dmp_hfpc.execution.executor import FORCE_MODES, TaskExecutor
from dmp_hfpc_msgs.msg import ControllerState, HybridCommand, PhaseInfo
from dmp_hfpc_ros.conversions import (PHASE_TYPE_CODES, command_from_msg, decode, efforts_in_order, fill_command,
                                      set_wrench, stamp_from_seconds, stamp_ns, wrench_values)
from geometry_msgs.msg import Wrench

from tests.support.demos import contact_demo


@pytest.fixture(scope="module")
def setpoints():
    """Setpoints of every phase of a turning, pressing slide (one per 50 ms)."""
    task = learn_task("turn", contact_demo(turn_deg=90.0, press_bump=2.0), evaluate=False)
    ex = TaskExecutor(task, FORCE_MODES["ours"])
    rng = np.random.default_rng(0)
    out = []
    for k in range(7000):
        sp = ex.step(rng.normal(0.0, 0.05, 3) + (np.array([0.6, 0.0, -2.0]) if 2000 < k < 5000 else 0.0))
        if k % 50 == 0:
            out.append(sp)
    assert {sp.phase_type for sp in out} == set(PHASE_TYPES)
    return out


# The nodes decode raw CDR with conversions.decode (rosbags); rclpy's own decoding must agree.
@pytest.mark.parametrize("decoder", [deserialize_message, decode], ids=["rclpy", "conversions.decode"])
def test_a_setpoint_through_a_hybrid_command_is_the_in_process_command(setpoints, decoder):
    for k, sp in enumerate(setpoints):
        stamp = stamp_from_seconds(12.345 + k * 0.05)
        wire = serialize_message(fill_command(HybridCommand(), stamp, sp))
        msg = decoder(wire, HybridCommand)
        got, want = command_from_msg(msg), command_from_setpoint(sp)
        assert stamp_ns(msg.header.stamp) == round((12.345 + k * 0.05) * 1e9)
        np.testing.assert_allclose(got.pose.translation, want.pose.translation, rtol=0, atol=0)
        np.testing.assert_allclose(got.pose.rotation, want.pose.rotation, atol=1e-14)
        np.testing.assert_allclose(got.frame, want.frame, atol=1e-14)
        for name in ("twist", "accel", "selection", "wrench"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        assert got.ies_beta == want.ies_beta
        assert msg.phase_name == sp.phase_name and msg.force_desired == sp.force
        assert msg.phase_type == PHASE_TYPE_CODES[sp.phase_type]


def test_message_constants_match_the_core():
    assert PHASE_TYPE_CODES == {"making_contact": PhaseInfo.TYPE_MAKING_CONTACT,
                                "in_contact": PhaseInfo.TYPE_IN_CONTACT,
                                "breaking_contact": PhaseInfo.TYPE_BREAKING_CONTACT}
    for mode, name in MODE_NAMES.items():
        assert getattr(ControllerState, f"MODE_{name.upper()}") == mode
    assert set(SETTABLE_MODES) == {"gravity_compensation", "hold", "hybrid"}


def _command(setpoint):
    return fill_command(HybridCommand(), stamp_from_seconds(1.0), setpoint)


@pytest.mark.parametrize("spoil, match", [
    (lambda m: setattr(m.pose.orientation, "w", 0.0) or setattr(m.pose.orientation, "x", 0.0)
     or setattr(m.pose.orientation, "y", 0.0) or setattr(m.pose.orientation, "z", 0.0), "not a rotation"),
    (lambda m: setattr(m.constraint_frame, "x", float("nan")), "not a rotation"),
    (lambda m: setattr(m.pose.position, "z", float("inf")), "NaN or inf"),
    (lambda m: setattr(m.twist.angular, "y", float("nan")), "NaN or inf"),
    (lambda m: m.selection.__setitem__(2, float("nan")), "NaN or inf"),
    (lambda m: setattr(m.wrench_desired.force, "z", float("nan")), "NaN or inf"),
    (lambda m: setattr(m, "ies_beta", float("nan")), "NaN or inf"),
    (lambda m: setattr(m.pose.orientation, "w", 7.0), "not a rotation"),
    (lambda m: m.selection.__setitem__(2, 1.5), r"outside \[0, 1\]"),
    (lambda m: m.selection.__setitem__(0, -0.2), r"outside \[0, 1\]"),
    (lambda m: setattr(m, "ies_beta", 1e9), r"ies_beta 1000000000.0 outside \[0, 1\]"),
    (lambda m: setattr(m, "ies_beta", -0.5), r"ies_beta -0.5 outside \[0, 1\]"),
])
def test_bad_commands_are_refused_with_the_reason(setpoints, spoil, match):
    msg = _command(setpoints[0])
    spoil(msg)
    with pytest.raises(ValueError, match=match):
        command_from_msg(msg)


def test_efforts_are_reordered_by_name_and_refused_when_incomplete():
    index = {name: i for i, name in enumerate(ARM_JOINTS)}
    names = list(reversed(ARM_JOINTS))
    efforts = [float(i) for i in range(7)]
    np.testing.assert_array_equal(efforts_in_order(names, efforts, index, 7), np.arange(7.0)[::-1])
    assert efforts_in_order(names[:6], efforts[:6], index, 7) is None                 # a joint missing
    assert efforts_in_order(names[:6] + names[:1], efforts, index, 7) is None         # one named twice
    assert efforts_in_order(names[:6] + ["left_s0"], efforts, index, 7) is None       # a stranger
    assert efforts_in_order(names, efforts[:6] + [float("nan")], index, 7) is None    # NaN effort
    assert efforts_in_order(names, efforts[:6], index, 7) is None                     # lengths differ


def test_wrench_and_stamp_round_trip():
    w = Wrench()
    set_wrench(w, np.array([1.0, -2.0, 3.5, 0.1, -0.2, 0.3]))
    np.testing.assert_array_equal(wrench_values(w), [1.0, -2.0, 3.5, 0.1, -0.2, 0.3])
    set_wrench(w, (4.0, 5.0, 6.0))                      # force only: the torque is kept
    np.testing.assert_array_equal(wrench_values(w), [4.0, 5.0, 6.0, 0.1, -0.2, 0.3])
    for t in (0.0, 0.001, 1.999999999, 12345.678901234):
        assert stamp_ns(stamp_from_seconds(t)) == round(t * 1e9)


def test_an_arm_state_decodes_to_the_joint_state_and_reading_it_carries():
    from dmp_hfpc_msgs.msg import ArmState
    m = ArmState()
    m.header.stamp = stamp_from_seconds(3.25)
    m.name = list(ARM_JOINTS)
    m.position, m.velocity, m.effort = [0.1 * i for i in range(7)], [-0.2 * i for i in range(7)], [1.5] * 7
    set_wrench(m.wrench, [1.0, -2.0, 3.5, 0.01, -0.02, 0.03])
    got = decode(serialize_message(m), ArmState)
    assert stamp_ns(got.header.stamp) == 3_250_000_000
    assert list(got.name) == list(ARM_JOINTS)
    np.testing.assert_array_equal(got.position, m.position)
    np.testing.assert_array_equal(got.velocity, m.velocity)
    np.testing.assert_array_equal(wrench_values(got.wrench), [1.0, -2.0, 3.5, 0.01, -0.02, 0.03])
