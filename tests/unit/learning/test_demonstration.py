"""Loading a demonstration from a bag: a bag that lost data is refused, not learned."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.io.bag import BagWriter, make_typestore
from dmp_hfpc.learning.demonstration import MAX_GAP_PERIODS, load_bag
from dmp_hfpc.robot.arm import ARM_JOINTS

Q = np.array([0.3, -0.6, 0.0, 1.6, 0.0, 1.0, 0.0])     # rad, any reachable posture


def _bag(path, stamps_ms):
    """Joint states and wrenches, paired, at the given stamps (ms)."""
    store = make_typestore()
    T = store.types
    with BagWriter(path, store) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
        for k in stamps_ms:
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=k // 1000,
                                                                                   nanosec=(k % 1000) * 1_000_000),
                                              frame_id="")
            js = T["sensor_msgs/msg/JointState"](header=header, name=list(ARM_JOINTS), position=Q,
                                                 velocity=np.zeros(7), effort=np.zeros(7))
            v = T["geometry_msgs/msg/Vector3"]
            w = T["geometry_msgs/msg/WrenchStamped"](header=header, wrench=T["geometry_msgs/msg/Wrench"](
                force=v(x=0.0, y=0.0, z=-1.0), torque=v(x=0.0, y=0.0, z=0.0)))
            bag.write("/joint_states", k * 1_000_000, store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            bag.write("/ft_sensor/wrench", k * 1_000_000, store.serialize_cdr(w, "geometry_msgs/msg/WrenchStamped"))
    return path


def test_a_whole_bag_loads_from_its_start_time(tmp_path):
    bag = _bag(tmp_path / "whole", range(100, 600))
    demo = load_bag(bag, start_time=0.2)
    assert demo.times[0] == 0.0 and demo.times[-1] == pytest.approx(0.399, abs=1e-12)
    assert len(load_bag(bag, start_time=0.1 - 0.5 * MAX_GAP_PERIODS * 1e-3).times) == 500   # within the bound


def test_a_bag_loads_up_to_its_end_time_and_a_bad_one_is_refused(tmp_path):
    bag = _bag(tmp_path / "window", range(100, 600))
    demo = load_bag(bag, start_time=0.2, end_time=0.45)
    assert demo.times[0] == 0.0 and demo.times[-1] == pytest.approx(0.25, abs=1e-12) and len(demo.times) == 251
    for end in (0.15, float("nan")):
        with pytest.raises(ValueError, match="end_time must be 0 .* or after start_time 0.2"):
            load_bag(bag, start_time=0.2, end_time=end)


def test_a_bag_that_begins_after_the_demonstration_is_refused(tmp_path):
    """The recorder was not receiving when the demonstration began: learning from the
    rest would move every phase boundary by the part lost (0.39 s, once, in realtime)."""
    bag = _bag(tmp_path / "late", range(490, 900))
    with pytest.raises(ValueError, match=r"begin 0\.390 s after start_time: the demonstration's start was not recorded"):
        load_bag(bag, start_time=0.1)


def test_a_gap_is_refused_and_a_short_one_is_not(tmp_path):
    stamps = list(range(0, 300)) + list(range(300 + 2 * MAX_GAP_PERIODS, 600))
    with pytest.raises(ValueError, match=r"for 0\.041 s from t = 0\.299 s .*messages were lost"):
        load_bag(_bag(tmp_path / "gap", stamps))
    short = list(range(0, 300)) + list(range(300 + MAX_GAP_PERIODS // 2, 600))
    assert len(load_bag(_bag(tmp_path / "short", short)).times) == len(short)
