"""A Foxglove WebSocket client of the tests' own (the ``websockets`` package, subprotocol
``foxglove.sdk.v1``), written from the protocol, not from the server's code: it reads
``serverInfo`` and ``advertise``, subscribes, and yields the binary ``messageData`` frames
(opcode 1: uint32 subscription id, uint64 log time, payload; opcode 2: uint64 server time).

``decode_scene`` decodes a ``foxglove.SceneUpdate`` / ``foxglove.FrameTransforms`` payload with
``protobuf`` from the FileDescriptorSet the channel advertised (as the Foxglove app does);
``decode_cdr`` decodes a ROS 2 payload with ``rosbags``.
"""

from __future__ import annotations

import base64
import contextlib
import json
import struct
import time
from collections.abc import Iterable, Iterator
from typing import Any

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveClient:
    """One connection. ``channels``: topic -> the advertised channel (a dict, as sent)."""

    def __init__(self, url: str, timeout: float = 60.0) -> None:
        self.timeout = timeout
        self._stack = contextlib.ExitStack()  # (websockets wants its connection used as one)
        self.ws = self._stack.enter_context(
            connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=timeout)
        )
        assert self.ws.subprotocol == SUBPROTOCOL
        self.server_info: dict[str, Any] = {}
        self.channels: dict[str, dict[str, Any]] = {}
        self._subs: dict[int, str] = {}
        self.time_ns: int | None = None
        deadline = time.monotonic() + timeout
        while not (self.server_info and self.channels):
            self._handle(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))

    def _handle(self, frame: str | bytes) -> tuple[str, int, bytes] | None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
            elif msg["op"] == "unadvertise":
                gone = set(msg["channelIds"])
                self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
            return None
        if frame[0] == 1:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            return self._subs[sub], log_time, bytes(frame[13:])
        if frame[0] == 2:
            (self.time_ns,) = struct.unpack_from("<Q", frame, 1)
        return None

    def subscribe(self, topics: Iterable[str]) -> None:
        subs = []
        for topic in topics:
            sid = len(self._subs) + 1
            self._subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def messages(self, timeout: float | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, payload) of each message, until the server closes or ``timeout``
        s (default: the client's) pass without one."""
        from websockets.exceptions import ConnectionClosed

        while True:
            try:
                frame = self.ws.recv(timeout=timeout or self.timeout)
            except (ConnectionClosed, TimeoutError):
                return
            got = self._handle(frame)
            if got is not None:
                yield got

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_CLASSES: dict[tuple[str, str], Any] = {}


def decode_scene(channel: dict[str, Any], payload: bytes) -> Any:
    """The protobuf message of a channel advertised with ``schemaEncoding: protobuf``."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    key = (channel["schemaName"], channel["schema"])
    cls = _CLASSES.get(key)
    if cls is None:
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        cls = _CLASSES[key] = message_factory.GetMessageClass(
            pool.FindMessageTypeByName(channel["schemaName"])
        )
    return cls.FromString(payload)


def decode_cdr(type_name: str, payload: bytes) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(payload, type_name)
