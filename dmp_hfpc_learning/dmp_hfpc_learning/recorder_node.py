"""Demonstration recorder: raw CDR from the graph into rosbag2 MCAP bags.

Services (relative to the node, default /recorder/...):
  start (dmp_hfpc_msgs/StartRecording), stop (dmp_hfpc_msgs/StopRecording).

Subscriptions are `raw=True`, so each message is stored as the bytes that came
over the wire; the bag format lives in dmp_hfpc.io.bag.  The node subscribes only
while it records: to the recorded topics and, when /clock has a publisher at the
start (a simulator), to /clock, whose newest time (sim time) is then each message's
log time; messages that come before the first /clock wait for it and get its time.
Without a /clock publisher (a robot), the log time is the node's clock.  SIGINT and SIGTERM finish the open bag before
the process exits.
"""
from __future__ import annotations

import time
from datetime import datetime
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_topic_name import validate_topic_name
from rosgraph_msgs.msg import Clock

from dmp_hfpc.io.bag import BagError, BagWriter, make_typestore, register_msg_dir, reliable_qos
from dmp_hfpc_msgs.srv import SegmentDemonstration, StartRecording, StopRecording
from dmp_hfpc.parameters import ParameterSpec

from dmp_hfpc.learning.contact import WINDOW, segment
from dmp_hfpc.learning.demonstration import load_bag, save_segments
from dmp_hfpc.robot.arm import Arm
from dmp_hfpc_msgs.msg import PhaseInfo
from dmp_hfpc_ros.parameters import declare_parameters
from dmp_hfpc_ros.robot_parameter import declare_robot
from dmp_hfpc_ros.service_guard import guarded
from dmp_hfpc_ros.spinning import init, spin_events


DISCOVERY_POLL = 0.02     # s between graph queries while start waits for its topics
# The node's parameters (config/recorder.yaml), declared once.
PARAMETERS = (
    ParameterSpec("topics", ["/joint_states", "/ft_sensor/wrench", "/ft_sensor/wrench_filtered"],
                  "the topics a recording takes when the request names none"),
    ParameterSpec("output_dir", "bags", "where a bag without a path goes (bags/<date>_<time>)"),
    ParameterSpec("queue_depth", 1000, "messages each subscription keeps while the bag writes", 1, 1_000_000),
    ParameterSpec("discovery_period", 0.1, "s between looks for the recorded topics' publishers", 0.01, 10.0),
    ParameterSpec("ready_topics", ["/joint_states", "/ft_sensor/wrench"],
                  "start waits until each of these has delivered a message"),
    ParameterSpec("ready_timeout", 2.0, "s start waits for them", 0.0, 60.0),
    ParameterSpec("window", WINDOW, "samples of the contact classifier's window (segment)", 2, 10_000),
    ParameterSpec("wrench_topic", "/ft_sensor/wrench", "the F/T reading's topic in the bags (segment)"),
)


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        declare_parameters(self, PARAMETERS)
        self._depth = int(self.get_parameter("queue_depth").value)
        self._typestore = make_typestore()
        self._bag: BagWriter | None = None
        self._wanted: list[str] = []
        self._recorded: dict[str, object] = {}
        self._clock_sub = None
        self._clock_ns: int | None = None       # the newest /clock while recording
        self._early: list[tuple[str, bytes]] = []   # received before the first /clock
        self.create_service(StartRecording, "~/start", guarded(self, self._on_start))
        self.create_service(StopRecording, "~/stop", guarded(self, self._on_stop))
        self.create_service(SegmentDemonstration, "~/segment", guarded(self, self._on_segment))
        self.arm = Arm(declare_robot(self))        # the segmentation's forces, from the joints and readings
        self.create_timer(float(self.get_parameter("discovery_period").value), self._discover)

    # -- services ---------------------------------------------------------
    def _on_start(self, request: StartRecording.Request, response: StartRecording.Response):
        if self._bag is not None:
            response.success, response.message = False, (
                f"already recording into {self._bag.path}; call stop first")
            return response
        topics = list(request.topics) or list(self.get_parameter("topics").value)
        for topic in topics:
            try:
                validate_topic_name(topic)
            except Exception as exc:  # rclpy raises its own InvalidTopicNameException
                response.success, response.message = False, f"bad topic name {topic!r}: {exc}"
                return response
        path = Path(request.bag_path) if request.bag_path else (
            Path(str(self.get_parameter("output_dir").value))
            / datetime.now().strftime("demo_%Y%m%d_%H%M%S"))
        try:
            self._bag = BagWriter(path, self._typestore)
        except (BagError, OSError) as exc:
            response.success, response.message = False, f"cannot create bag: {exc}"
            return response
        self._wanted = topics
        self._clock_ns, self._early = None, []
        sim_time = self.count_publishers("/clock") > 0
        if sim_time:
            self._clock_sub = self.create_subscription(Clock, "/clock", self._on_clock, 10)
        unmatched, silent = self._wait_until_ready(float(self.get_parameter("ready_timeout").value))
        pending = [t for t in topics if t not in self._recorded]
        response.success = True
        response.bag_path = str(path)
        response.message = f"recording {len(topics)} topic(s) into {path}, " + (
            "log times from /clock" if sim_time else "log times from the wall clock (no /clock)") + (
            f"; waiting for {', '.join(pending)} to appear" if pending else "") + (
            f"; not yet matched by every publisher: {', '.join(unmatched)}" if unmatched else "") + (
            f"; no message yet from {', '.join(silent)}: what they publish until their publishers match "
            "this recorder is not in the bag" if silent else "")
        if unmatched or silent:
            self.get_logger().warning(response.message)
        else:
            self.get_logger().info(response.message)
        return response

    def _wait_until_ready(self, timeout: float) -> tuple[list[str], list[str]]:
        """Wait, at most timeout s (wall), until each recording subscription (and /clock's)
        has matched every publisher the graph knows on its topic, and each of the
        ready_topics recorded has been advertised (a recorder just started may not have
        discovered it yet) and has delivered a message; returns the topics unmatched and
        the ready topics still silent.

        A subscription sees its publisher before the publisher sees it, and what is
        published in between never arrives (a demonstration started on start's answer
        lost its first 0.4 s under load, after the subscriptions had matched): only a
        message received proves the publisher's side.  The callbacks cannot run while
        this one waits, so it takes what arrives itself and hands it to them: nothing is
        lost or reordered, and the executor finds those messages taken."""
        silent = {t for t in self.get_parameter("ready_topics").value if t in self._wanted}
        end = time.monotonic() + timeout
        discovered = 0.0
        while True:
            if time.monotonic() - discovered > DISCOVERY_POLL:     # a ready topic not yet advertised may appear
                self._discover()
                discovered = time.monotonic()
            subs = {t: sub for t, sub in self._recorded.items() if sub is not None}
            if self._clock_sub is not None:
                subs["/clock"] = self._clock_sub
            for topic, sub in subs.items():
                while (taken := _take(sub)) is not None:
                    sub.callback(taken)
                    silent.discard(topic)
            unmatched = [t for t, sub in subs.items() if sub.get_publisher_count() < self.count_publishers(t)]
            if not (unmatched or silent) or time.monotonic() > end:
                return unmatched, sorted(silent)
            time.sleep(0.001)

    def _on_stop(self, request: StopRecording.Request, response: StopRecording.Response):
        if self._bag is None:
            response.success, response.message = False, "not recording"
            return response
        bag = self._finish()
        counts = bag.counts
        response.success = True
        response.bag_path = str(bag.path)
        response.topics = list(counts)
        response.message_counts = [counts[t] for t in counts]
        info = bag.metadata()
        response.duration = info["duration"]["nanoseconds"] * 1e-9
        missing = [t for t in self._wanted if counts.get(t, 0) == 0]
        response.message = f"wrote {sum(counts.values())} messages to {bag.path}" + (
            f"; no messages on {', '.join(missing)}" if missing else "")
        self.get_logger().info(response.message)
        return response

    def _on_segment(self, request: SegmentDemonstration.Request, response: SegmentDemonstration.Response):
        try:
            demo = load_bag(request.bag_path, wrench_topic=str(self.get_parameter("wrench_topic").value), arm=self.arm)
            window = int(request.window) if request.window > 0 else int(self.get_parameter("window").value)
            segments, mu0, _ = segment(demo.times, demo.forces, request.mu_0 if request.mu_0 > 0 else None, window)
            path = save_segments(request.bag_path, demo, segments, mu0, window)
        except (ValueError, OSError) as exc:
            response.success, response.message = False, f"segment failed: {exc}"
            return response
        kinds = {"making_contact": 1, "in_contact": 2, "breaking_contact": 3}
        response.phases = [PhaseInfo(name=s.name, type=kinds[s.type], start_time=float(demo.times[s.start]),
                                     end_time=float(demo.times[s.end - 1]), samples=s.end - s.start)
                           for s in segments]
        response.segments_path = str(path)
        response.success = True
        response.message = (f"{len(segments)} phase(s), mu_0 = {mu0:.3f} N: " + ", ".join(
            f"{s.type} {demo.times[s.start]:.2f}-{demo.times[s.end - 1]:.2f} s" for s in segments) + f" -> {path}")
        return response

    # -- recording --------------------------------------------------------
    def _discover(self) -> None:
        if self._bag is None:
            return
        advertised = dict(self.get_topic_names_and_types())
        for topic in self._wanted:
            if topic in self._recorded or topic not in advertised:
                continue
            msgtype = advertised[topic][0]
            if not self._ensure_type(msgtype):
                self.get_logger().error(f"cannot record {topic}: no definition of {msgtype}")
                self._recorded[topic] = None
                continue
            self._bag.add_topic(topic, msgtype, [reliable_qos(self._depth)])
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                             reliability=ReliabilityPolicy.RELIABLE)
            msg_class = _import_message(msgtype)
            self._recorded[topic] = self.create_subscription(
                msg_class, topic, lambda data, t=topic: self._store(t, data), qos, raw=True)

    def _ensure_type(self, msgtype: str) -> bool:
        if msgtype in self._typestore.fielddefs:
            return True
        package = msgtype.split("/")[0]
        try:
            register_msg_dir(self._typestore, package,
                             Path(get_package_share_directory(package)) / "msg")
        except (PackageNotFoundError, ValueError):
            return False
        return msgtype in self._typestore.fielddefs

    def _on_clock(self, msg: Clock) -> None:
        self._clock_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self._bag is not None:
            self._flush_early(self._bag, self._clock_ns)

    def _flush_early(self, bag: BagWriter, log_ns: int) -> None:
        early, self._early = self._early, []
        for topic, data in early:
            bag.write(topic, log_ns, data)

    def _store(self, topic: str, data: bytes) -> None:
        bag = self._bag
        if bag is None or bag.closed:
            return
        if self._clock_sub is None:
            bag.write(topic, self.get_clock().now().nanoseconds, data)
        elif self._clock_ns is None:
            self._early.append((topic, data))
        else:
            bag.write(topic, self._clock_ns, data)

    def _finish(self) -> BagWriter:
        bag, self._bag = self._bag, None
        for sub in self._recorded.values():
            if sub is not None:
                self.destroy_subscription(sub)
        self._recorded.clear()
        if self._clock_sub is not None:
            self.destroy_subscription(self._clock_sub)
            self._clock_sub = None
        self._flush_early(bag, self.get_clock().now().nanoseconds)    # no /clock came at all
        bag.close()
        return bag

    def shutdown(self) -> None:
        """Finish an open bag; called on SIGINT/SIGTERM."""
        if self._bag is not None:
            bag = self._finish()
            print(f"[recorder] finished {bag.path} on shutdown: {bag.counts}", flush=True)


def _take(sub):
    """The subscription's next message (raw bytes for a raw one), or None, as rclpy's
    executors take it."""
    with sub.handle:
        taken = sub.handle.take_message(sub.msg_type, sub.raw)
    return None if taken is None else taken[0]


def _import_message(msgtype: str):
    package, kind, name = msgtype.split("/")
    module = __import__(f"{package}.{kind}", fromlist=[name])
    return getattr(module, name)


def main(args: list[str] | None = None) -> None:
    init(args)
    node = Recorder()
    # The EventsExecutor dispatches several times faster than rclpy.spin: at 3-6
    # topics of 1 kHz the default executor fell behind under load and lost messages.
    spin_events(node, on_exit=node.shutdown)


if __name__ == "__main__":
    main()
