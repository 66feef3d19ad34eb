"""rosbag2-compatible MCAP bags: writing raw CDR and reading it back.

A bag is what `ros2 bag record -s mcap` writes: a directory `<name>/` holding
`metadata.yaml` (rosbag2 version 9, storage_identifier mcap) and `<name>_0.mcap`.
The .mcap has the `ros2` profile, one `ros2msg` schema per message type with
the full definition text (dependencies included), `cdr` channels carrying
`offered_qos_profiles`, a Statistics record (written by the mcap library) and
a `rosbag2` metadata record with the same content as metadata.yaml.

Definitions and RIHS01 type hashes come from rosbags' typestore: the standard
Jazzy types are built in, and project types are registered from their .msg
files (`register_msg_dir`).  The writer never deserialises: it stores the CDR
bytes as received, so a 1 kHz recorder does no per-message parsing.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

ROSBAG2_VERSION = 9
_INFINITE = QosTime(sec=9223372036, nsec=854775807)


class BagError(ValueError):
    """A bag that is missing, unreadable, or lacks what was asked of it."""


def make_typestore(msg_dirs: dict[str, Path] | None = None) -> Typestore:
    """Jazzy typestore plus the .msg files of `msg_dirs` ({package: msg dir})."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for package, directory in (msg_dirs or {}).items():
        register_msg_dir(store, package, Path(directory))
    return store


def register_msg_dir(store: Typestore, package: str, directory: Path) -> list[str]:
    """Register every `<Type>.msg` in directory as `package/msg/<Type>`."""
    types: dict[str, Any] = {}
    for path in sorted(directory.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{package}/msg/{path.stem}"))
    store.register(types)
    return sorted(types)


def reliable_qos(depth: int = 1000) -> Qos:
    """The QoS the recorder offers: reliable, volatile, keep-last `depth`."""
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def _yaml_dump(data: Any) -> str:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


@dataclass
class _Topic:
    name: str
    msgtype: str
    channel_id: int
    rihs01: str
    qos: list[Qos]
    count: int = 0


@dataclass
class BagWriter:
    """Write one rosbag2 MCAP bag of raw CDR messages.  Thread-safe `write`.

    Use as a context manager, or call `close()`: either leaves a complete bag.
    """

    path: Path
    typestore: Typestore
    chunk_size: int = 1 << 20
    _topics: dict[str, _Topic] = field(default_factory=dict, init=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a recording never overwrites a bag")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._stream = self.mcap_path.open("xb")
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="dmp_hfpc")
        self._schemas: dict[str, int] = {}
        self._t_min, self._t_max = None, None
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, qos: list[Qos] | None = None) -> None:
        """Register a topic of `msgtype` ("pkg/msg/Type") before writing to it."""
        if topic in self._topics:
            raise BagError(f"topic {topic} added twice")
        if msgtype not in self.typestore.fielddefs:
            raise BagError(f"unknown message type {msgtype} for {topic}")
        qos = [reliable_qos()] if qos is None else qos
        with self._lock:
            if msgtype not in self._schemas:
                msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=msgdef.encode())
            qos_yaml = _yaml_dump(dump_qos_v9(qos)).strip()
            channel = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
                metadata={"offered_qos_profiles": qos_yaml})
            self._topics[topic] = _Topic(topic, msgtype, channel,
                                         self.typestore.hash_rihs01(msgtype), qos)

    def write(self, topic: str, log_time_ns: int, cdr: bytes) -> None:
        """Append the serialised message `cdr` received at `log_time_ns`."""
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f"topic {topic} was not added to the bag")
        with self._lock:
            if self.closed:
                raise BagError(f"bag {self.path} is closed")
            self._writer.add_message(channel_id=entry.channel_id, log_time=log_time_ns,
                                     data=bytes(cdr), publish_time=log_time_ns,
                                     sequence=entry.count)
            entry.count += 1
            self._t_min = log_time_ns if self._t_min is None else min(self._t_min, log_time_ns)
            self._t_max = log_time_ns if self._t_max is None else max(self._t_max, log_time_ns)

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self._topics.items()}

    def metadata(self) -> dict[str, Any]:
        """The `rosbag2_bagfile_information` mapping of metadata.yaml."""
        start = self._t_min or 0
        duration = (self._t_max - self._t_min) if self._t_min is not None else 0
        total = sum(t.count for t in self._topics.values())
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(t.qos),
                                    "type_description_hash": t.rihs01},
                 "message_count": t.count}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [{"path": self.mcap_path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": total}],
            "custom_data": None,
            "ros_distro": "jazzy",
        }

    def close(self) -> dict[str, int]:
        """Finish the MCAP file and write metadata.yaml; return counts per topic."""
        with self._lock:
            if self.closed:
                return self.counts
            info = self.metadata()
            self._writer.add_metadata("rosbag2", {"serialized_metadata": _yaml_dump(info)})
            self._writer.finish()
            self._stream.close()
            tmp = self.path / "metadata.yaml.tmp"
            tmp.write_text(_yaml_dump({"rosbag2_bagfile_information": info}))
            tmp.replace(self.path / "metadata.yaml")
            self.closed = True
        return self.counts

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def find_mcap(bag: Path | str) -> Path:
    """The .mcap file of a bag directory (or the file itself)."""
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"bag {bag} does not exist")
    if bag.is_file():
        return bag
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"bag {bag} holds no .mcap file")
    return files[0]


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any   # the message deserialised by the typestore (attribute access like rclpy)


def read_messages(bag: Path | str, typestore: Typestore,
                  topics: list[str] | None = None) -> Iterator[BagMessage]:
    """Yield every message of the bag (optionally only `topics`), in log-time order.

    Raises BagError for a missing, truncated or otherwise unreadable bag.
    """
    path = find_mcap(bag)
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise BagError(f"bag {path} has no summary section (was it finished?)")
            for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                if schema is None:
                    raise BagError(f"channel {channel.topic} of {path} has no schema")
                if schema.name not in typestore.fielddefs:
                    typestore.register(get_types_from_msg_bundle(schema.name, schema.data.decode()))
                msg = typestore.deserialize_cdr(message.data, schema.name)
                yield BagMessage(channel.topic, schema.name, message.log_time, msg)
    except BagError:
        raise
    except (McapError, EOFError, OSError, ValueError, KeyError, AssertionError) as exc:
        raise BagError(f"bag {path} is unreadable: {type(exc).__name__}: {exc}") from exc


def get_types_from_msg_bundle(msgtype: str, text: str) -> dict[str, Any]:
    """Types of a ros2msg schema: the main definition plus its `MSG:` sections."""
    sections = text.split("=" * 80 + "\n")
    types = dict(get_types_from_msg(sections[0], msgtype))
    for section in sections[1:]:
        head, _, body = section.partition("\n")
        name = head.removeprefix("MSG: ").strip()
        if "/msg/" not in name:
            name = name.replace("/", "/msg/", 1)
        types.update(get_types_from_msg(body, name))
    return types


def topic_counts(bag: Path | str) -> dict[str, int]:
    """Messages per topic, from the MCAP summary statistics."""
    path = find_mcap(bag)
    try:
        with path.open("rb") as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, EOFError, OSError, ValueError) as exc:
        raise BagError(f"bag {path} is unreadable: {type(exc).__name__}: {exc}") from exc
    if summary is None or summary.statistics is None:
        raise BagError(f"bag {path} has no statistics (was it finished?)")
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
