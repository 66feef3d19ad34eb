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

Crash safety: the writer ends its chunk and flushes the file every `flush_period`
(0.1 s of log time), so a recorder killed outright (SIGKILL, power) leaves at most
that much in memory.  Such a bag has neither the MCAP summary nor metadata.yaml,
which rosbag2 writes at the end too; `reindex` rebuilds both from the records on
disk, as `ros2 bag reindex` does, and marks the bag as recovered in metadata.yaml's
`custom_data` (RECOVERED_KEY: what was lost), which `recovery` reads back.
"""
from __future__ import annotations

import shutil
import threading
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

ROSBAG2_VERSION = 9
MCAP_MAGIC = b"\x89MCAP0\r\n"        # opens and closes every finished MCAP file
FLUSH_PERIOD = 0.1                    # s of log time: BagWriter's default, what a killed recorder loses at most
RECOVERED_KEY = "dmp_hfpc.recovered"  # metadata.yaml custom_data: set by reindex, what the bag lost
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
    flush_period (s of log time; None: chunks end by size only): how often what is
    written reaches the file, hence the most a crash of the writer loses.  custom_data:
    metadata.yaml's custom_data (str -> str), e.g. reindex's RECOVERED_KEY.
    """

    path: Path
    typestore: Typestore
    chunk_size: int = 1 << 20
    flush_period: float | None = FLUSH_PERIOD
    custom_data: dict[str, str] | None = None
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
        self._flushed_ns: int | None = None        # log time of the last flush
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
            if self.flush_period is not None:
                if self._flushed_ns is None:
                    self._flushed_ns = log_time_ns
                elif log_time_ns - self._flushed_ns >= self.flush_period * 1e9:
                    self._writer.flush()               # ends the chunk, writes and flushes the file
                    self._flushed_ns = log_time_ns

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
            "custom_data": dict(self.custom_data) if self.custom_data else None,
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




def _check_magic(path: Path, stream) -> None:
    """BagError unless the file opens with MCAP's magic bytes (an empty one is unfinished)."""
    head = stream.read(len(MCAP_MAGIC))
    if head and head != MCAP_MAGIC[:len(head)]:
        raise BagError(f"{path} is not an MCAP file (it does not begin with MCAP's magic bytes): nothing to "
                       "read or rebuild")


def _finished_mcap(bag: Path | str) -> Path:
    """find_mcap, with BagError unless the file is MCAP and ends as a finished one does
    (`unfinished`)."""
    path = find_mcap(bag)
    try:
        with path.open("rb") as stream:
            _check_magic(path, stream)
            size = stream.seek(0, 2)
            stream.seek(max(0, size - len(MCAP_MAGIC)))
            tail = stream.read()
    except OSError as exc:
        raise BagError(f"bag {path} is unreadable: {exc}") from exc
    if size > len(MCAP_MAGIC) and tail != MCAP_MAGIC:
        raise BagError(unfinished(path))
    return path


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
    path = _finished_mcap(bag)
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise BagError(unfinished(path))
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
    path = _finished_mcap(bag)
    try:
        with path.open("rb") as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, EOFError, OSError, ValueError) as exc:
        raise BagError(f"bag {path} is unreadable: {type(exc).__name__}: {exc}") from exc
    if summary is None or summary.statistics is None:
        raise BagError(unfinished(path))
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}


def unfinished(path: Path) -> str:
    """The error for a bag whose writer never finished it."""
    bag = path.parent if path.suffix == ".mcap" else path
    return (f"bag {path} was not finished (was its recorder killed?): rebuild it with "
            f"`ros2 run dmp_hfpc_learning reindex --bag {bag}`")


def recovery(bag: Path | str) -> str:
    """What reindex said a recovered bag lost (metadata.yaml's custom_data), '' for a bag
    its recorder finished."""
    directory = Path(bag)
    directory = directory if directory.is_dir() else directory.parent
    try:
        info = YAML(typ="safe").load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, ValueError):
        return ""
    return str((info.get("custom_data") or {}).get(RECOVERED_KEY, ""))


@dataclass
class Reindexed:
    counts: dict[str, int]         # messages per topic in the rebuilt bag
    first_ns: int | None           # log time of the first and last recovered message
    last_ns: int | None
    note: str                      # where the records ended ('' if the file was whole)


def reindex(bag: Path | str) -> Reindexed:
    """Rebuild a bag that its writer did not finish: read the .mcap's records in order
    up to the first incomplete one (a killed writer can leave half a record), write
    them to a finished .mcap with its summary and metadata.yaml, and keep the original
    beside it as `<file>.unfinished`.  A bag that is complete is left as it is.
    BagError if the directory holds no .mcap or nothing in it can be read."""
    directory = Path(bag)
    if not directory.is_dir():
        raise BagError(f"bag {directory} is not a directory")
    path = find_mcap(directory)
    if (directory / "metadata.yaml").exists():
        try:
            counts = topic_counts(path)
            return Reindexed(counts, None, None, "complete already: left as it is")
        except BagError:
            pass
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    note = ""
    size = path.stat().st_size
    whole = 0                               # bytes up to the end of the last whole record
    with path.open("rb") as stream:
        _check_magic(path, stream)
        stream.seek(0)
        try:
            for record in StreamReader(stream, record_size_limit=1 << 30).records:
                whole = stream.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception as exc:         # noqa: BLE001 - any defect ends the readable part
            if whole < size:
                note = f"the last {size - whole} of {size} bytes were not a whole record ({type(exc).__name__})"
    if not channels:
        raise BagError(f"bag {path} holds no readable channel: nothing to recover ({note or 'empty'})")
    typestore = make_typestore()
    scratch = directory / ".reindex"
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir()
    try:
        kept = [m for m in messages if m.channel_id in {cid for cid, ch in channels.items()
                                                         if ch.schema_id in schemas}]
        times = [m.log_time for m in kept]
        lost = (f"recovered by reindex from a recording its recorder never finished (killed?): it ends "
                + (f"{(max(times) - min(times)) * 1e-9:.3f} s after its first message, " if times else "with no message, ")
                + f"where the recorder stopped; {size - whole} byte(s) after the last whole record were dropped, "
                f"and the recorder can lose up to its flush period ({FLUSH_PERIOD:g} s) of messages before that: "
                "what the demonstration did after it is not in the bag")
        writer = BagWriter(scratch / directory.name, typestore, flush_period=None, custom_data={RECOVERED_KEY: lost})
        topics = {}
        for cid, channel in channels.items():
            schema = schemas.get(channel.schema_id)
            if schema is None:
                continue                       # its messages cannot be decoded by anyone
            if schema.name not in typestore.fielddefs:
                typestore.register(get_types_from_msg_bundle(schema.name, schema.data.decode()))
            qos = parse_qos(channel.metadata.get("offered_qos_profiles", "")) or [reliable_qos()]
            writer.add_topic(channel.topic, schema.name, qos)
            topics[cid] = channel.topic
        for m in kept:
            writer.write(topics[m.channel_id], m.log_time, m.data)
        counts = writer.close()
        original = path.with_name(path.name + ".unfinished")
        if not original.exists():
            path.replace(original)
        writer.mcap_path.replace(path.with_name(writer.mcap_path.name))
        (writer.path / "metadata.yaml").replace(directory / "metadata.yaml")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return Reindexed(counts, min(times) if times else None, max(times) if times else None, note)
