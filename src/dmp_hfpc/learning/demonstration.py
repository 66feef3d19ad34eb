"""A demonstration as learning sees it, and how it is made from robot samples.

A kinesthetic demonstration is recorded as joint states and F/T readings (the
bag).  `from_robot_samples` turns those into the base-frame quantities the
task learner needs: the tool pose by forward kinematics (robot.Arm, the
same model the controller uses) and the contact force, i.e. the sensor reading
with the tool's weight removed and rotated into the base frame
(Arm.contact_wrench, as the controller and the task run compute it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmp_hfpc.geometry.quaternion import check_quaternions, make_continuous, quat_from_matrix
from dmp_hfpc.primitives.dmp import check_demo
from dmp_hfpc.io.bag import make_typestore, read_messages, recovery
from dmp_hfpc.robot.arm import Arm


@dataclass
class Demonstration:
    """A demonstration in the base frame, sampled at times (T,) s.

    positions (T, 3) m: tool (sphere centre); orientations (T, 4) (w, x, y, z):
    tool; forces (T, 3) N: the force the tool applies to the environment.
    """

    times: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    forces: np.ndarray
    source: str = ""
    recovered: str = ""      # what a bag rebuilt by reindex lost (bag.recovery); '' when whole

    def __post_init__(self) -> None:
        self.times, self.positions = check_demo(self.times, self.positions, "demonstration positions")
        _, self.forces = check_demo(self.times, self.forces, "demonstration forces")
        _, quats = check_demo(self.times, self.orientations, "demonstration orientations")
        if self.positions.shape[1] != 3 or self.forces.shape[1] != 3 or quats.shape[1] != 4:
            raise ValueError(f"demonstration needs positions (T, 3), orientations (T, 4) and forces (T, 3); got "
                             f"{self.positions.shape}, {quats.shape}, {self.forces.shape}")
        self.orientations = make_continuous(check_quaternions(quats, "demonstration orientations"))




def from_robot_samples(times: np.ndarray, joint_positions: np.ndarray, wrenches: np.ndarray,
                       arm: Arm | None = None, source: str = "") -> Demonstration:
    """times (T,) s, joint positions (T, nq) rad (the arm's joints, in its description's
    order; Baxter's right_s0..right_w2 by default), F/T readings (T, 6) in the sensor
    convention of ft_sensor.py -> a base-frame Demonstration."""
    times, joint_positions = check_demo(times, joint_positions, "joint positions")
    _, wrenches = check_demo(times, wrenches, "wrenches")
    arm = arm or Arm()
    if joint_positions.shape[1] != arm.nq or wrenches.shape[1] != 6:
        raise ValueError(f"need joint positions (T, {arm.nq}) and wrenches (T, 6), got {joint_positions.shape}, "
                         f"{wrenches.shape}")
    n = len(times)
    positions, rotations, forces = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    for k in range(n):
        arm.place(joint_positions[k])
        tool = arm.tool_pose()
        positions[k], rotations[k] = tool.translation, tool.rotation
        forces[k] = arm.contact_wrench(wrenches[k])[:3]
    return Demonstration(times, positions, quat_from_matrix(rotations), forces, source)


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


MAX_GAP_PERIODS = 20      # a longer gap between paired samples, in median sample periods, is lost data


def _check_continuous(bag, stamps: np.ndarray, start_ns: int | None) -> None:
    """ValueError when the paired samples (stamps, ns, sorted) have a gap of more than
    MAX_GAP_PERIODS sample periods, or begin that long after start_ns: data the
    demonstration produced is not in the bag, and learning from the rest would shift or
    join its phases."""
    gaps = np.diff(stamps)
    period = float(np.median(gaps))
    limit = MAX_GAP_PERIODS * period
    if start_ns is not None and stamps[0] - start_ns > limit:
        raise ValueError(f"bag {bag}: its samples begin {(stamps[0] - start_ns) * 1e-9:.3f} s after start_time: "
                         "the demonstration's start was not recorded (was the recorder receiving when it began?)")
    k = int(np.argmax(gaps))
    if gaps[k] > limit:
        raise ValueError(f"bag {bag}: no paired joint state and wrench for {gaps[k] * 1e-9:.3f} s from "
                         f"t = {(stamps[k] - stamps[0]) * 1e-9:.3f} s ({MAX_GAP_PERIODS} sample periods of "
                         f"{period * 1e-6:.1f} ms at most): messages were lost")


def load_bag(bag, joint_topic: str = "/joint_states", wrench_topic: str = "/ft_sensor/wrench",
             arm: Arm | None = None, start_time: float = 0.0, end_time: float = 0.0) -> Demonstration:
    """A Demonstration from a recorded bag: joint states and raw F/T readings paired
    by header stamp, from the first stamp at or after start_time (s of the stamps'
    clock; 0: the bag's start), which is then t = 0, to the last at or before end_time
    (0: the bag's end; a recording stopped by hand ends wherever the stop came).  What a bag holds before the
    demonstration (the arm at rest while the recorder started) would otherwise lengthen
    the first phase by however long that took.  BagError for unreadable bags,
    ValueError for missing topics, joints or NaN, a start_time that is negative, not
    finite or after the bag's end, or lost data (_check_continuous; each message names
    the problem)."""
    if not (math.isfinite(start_time) and start_time >= 0.0):
        raise ValueError(f"start_time must be finite and non-negative, got {start_time}")
    if not (math.isfinite(end_time) and (end_time == 0.0 or end_time > start_time)):
        raise ValueError(f"end_time must be 0 (the bag's end) or after start_time {start_time}, got {end_time}")
    start_ns = round(start_time * 1e9)
    arm = arm or Arm()
    arm_joints = arm.robot.joints
    joints: dict[int, np.ndarray] = {}
    wrenches: dict[int, np.ndarray] = {}
    for m in read_messages(bag, make_typestore(), [joint_topic, wrench_topic]):
        stamp = _ns(m.msg.header.stamp)
        if m.topic == joint_topic:
            names = list(m.msg.name)
            try:
                idx = [names.index(n) for n in arm_joints]
            except ValueError:
                raise ValueError(f"{joint_topic} in {bag} lacks the arm's joints {list(arm_joints)}") from None
            joints[stamp] = np.asarray(m.msg.position, float)[idx]
        else:
            f, t = m.msg.wrench.force, m.msg.wrench.torque
            wrenches[stamp] = np.array([f.x, f.y, f.z, t.x, t.y, t.z])
    for topic, got in ((joint_topic, joints), (wrench_topic, wrenches)):
        if not got:
            raise ValueError(f"bag {bag} has no messages on {topic}")
    stamps = sorted(set(joints) & set(wrenches))
    if stamps and start_ns > stamps[-1]:
        raise ValueError(f"bag {bag} ends at t = {stamps[-1] * 1e-9:.3f} s, before start_time {start_time:.3f} s")
    end_ns = round(end_time * 1e9) if end_time > 0 else math.inf
    stamps = [s for s in stamps if start_ns <= s <= end_ns]
    if len(stamps) < 10:
        raise ValueError(f"bag {bag}: only {len(stamps)} samples have both a joint state and a wrench "
                         "with the same stamp")
    _check_continuous(bag, np.array(stamps), start_ns if start_time > 0 else None)
    w = np.array([wrenches[s] for s in stamps])
    bad = ~np.all(np.isfinite(w), axis=1)
    if bad.any():
        raise ValueError(f"bag {bag}: NaN or inf in {bad.sum()} wrench sample(s), first at "
                         f"t = {(stamps[int(np.argmax(bad))] - stamps[0]) * 1e-9:.3f} s")
    times = (np.array(stamps) - stamps[0]) * 1e-9
    demo = from_robot_samples(times, np.array([joints[s] for s in stamps]), w, arm, str(bag))
    demo.recovered = recovery(bag)
    return demo


SEGMENTS_FILE = "segments.yaml"


def save_segments(bag, demo: Demonstration, segments, mu0: float, window: int) -> Path:
    """Write the phase boundaries next to the bag (inside its directory) as YAML:
    mu_0, window and per phase its name, type, sample range and times (s)."""
    import yaml
    bag = Path(bag)
    directory = bag if bag.is_dir() else bag.parent
    path = directory / SEGMENTS_FILE
    data = {"mu0": float(mu0), "window": int(window), "samples": int(len(demo.times)),
            "phases": [{"name": s.name, "type": s.type, "start_sample": int(s.start), "end_sample": int(s.end),
                        "start_time": float(demo.times[s.start]), "end_time": float(demo.times[s.end - 1])}
                       for s in segments]}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
