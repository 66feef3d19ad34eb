"""A Foxglove WebSocket protocol client for the live view's tests (the `websockets`
package; messages decoded with foxglove-schemas-protobuf or json).

Protocol (docs.foxglove.dev, ws-protocol): the server sends JSON text frames
("serverInfo", "advertise") and binary frames; opcode 1 is a message: uint32
subscription id, uint64 log time (ns), then the payload, little-endian.
"""
from __future__ import annotations

import json
import struct
import time

from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


class FoxgloveClient:
    def __init__(self, url: str, open_timeout: float = 10.0):
        self._connection = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=open_timeout, max_size=None)
        self.ws = self._connection.__enter__()
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}              # topic -> the advertised channel
        self._topic_of: dict[int, str] = {}              # subscription id -> topic

    def close(self) -> None:
        self._connection.__exit__(None, None, None)

    def _handle_text(self, frame: str) -> None:
        message = json.loads(frame)
        if message["op"] == "serverInfo":
            self.server_info = message
        elif message["op"] == "advertise":
            for channel in message["channels"]:
                self.channels[channel["topic"]] = channel

    def wait_for_channels(self, topics: set[str], timeout: float) -> dict[str, dict]:
        end = time.monotonic() + timeout
        while not topics <= set(self.channels):
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"channels {sorted(topics - set(self.channels))} not advertised "
                                   f"within {timeout} s; advertised: {sorted(self.channels)}")
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                self._handle_text(frame)
        return self.channels

    def subscribe(self, topics: list[str]) -> None:
        subscriptions = []
        for topic in topics:
            sub_id = len(self._topic_of) + 1
            self._topic_of[sub_id] = topic
            subscriptions.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def receive(self, timeout: float) -> tuple[str, int, bytes] | None:
        """The next message on a subscribed channel: (topic, log time ns, payload); None at the timeout."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                self._handle_text(frame)
            elif frame[0] == MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                return self._topic_of[sub_id], log_time, bytes(frame[13:])
        return None


def decode(channel: dict, payload: bytes):
    """A message of an advertised channel as a protobuf object (foxglove schemas) or a dict (json)."""
    if channel["encoding"] == "json":
        return json.loads(payload)
    if channel["encoding"] == "protobuf":
        import importlib
        name = channel["schemaName"].rsplit(".", 1)[-1]
        module = importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2")
        message = getattr(module, name)()
        message.ParseFromString(payload)
        return message
    raise ValueError(f"unknown encoding {channel['encoding']!r}")
