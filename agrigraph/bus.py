"""Typed publish/subscribe over one Zenoh session per process.

Defaults keep traffic on this host: peer mode, multicast scouting off, a listener on a random
``tcp/127.0.0.1`` port, and one loopback *rendezvous* endpoint (held by the launcher) through
which peers learn each other by gossip and then connect directly. Reliable publishers use
congestion control BLOCK (Zenoh's default DROP silently loses data under load). Payloads from
``SHM_THRESHOLD`` bytes up go through Zenoh shared memory when both ends are local.

Every sample carries the rmw_zenoh attachment: sequence number (i64 LE), source timestamp
(i64 LE, ns, the publisher's clock), GID length (1 byte, 16) and the 16-byte publisher GID;
during a lockstep replay an 8-byte replay token (u64 LE) follows.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.shm

from agrigraph import keys, msgs

log = logging.getLogger("agrigraph.bus")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENDPOINT_ENV = "AGRIGRAPH_ZENOH_ENDPOINT"
NAMESPACE_ENV = "AGRIGRAPH_NAMESPACE"
SHM_THRESHOLD = 64 * 1024
_ATTACHMENT = struct.Struct("<qqB16s")
_TOKEN = struct.Struct("<Q")


@dataclass
class BusConfig:
    """How a process joins the bus."""

    namespace: str = keys.DEFAULT_NAMESPACE
    rendezvous: str = DEFAULT_ENDPOINT  # loopback endpoint that the launcher listens on
    listen: bool | str = False  # True: hold the rendezvous; "auto": hold it if nobody does
    connect: list[str] = field(default_factory=list)  # extra endpoints (routers of other hosts)
    shm_pool_bytes: int = 64 << 20
    extra: dict[str, Any] = field(default_factory=dict)  # raw Zenoh config keys from the graph

    @classmethod
    def from_env(cls, **overrides: Any) -> BusConfig:
        """Defaults, with the rendezvous and namespace taken from the environment when set."""
        cfg = cls(namespace=os.environ.get(NAMESPACE_ENV, keys.DEFAULT_NAMESPACE),
                  rendezvous=os.environ.get(ENDPOINT_ENV, DEFAULT_ENDPOINT))
        for key, value in overrides.items():
            setattr(cfg, key, value)
        return cfg

    def zenoh_config(self) -> zenoh.Config:
        """The Zenoh configuration: peer, no multicast scouting, loopback endpoints only."""
        if self.listen is True or (self.listen == "auto" and endpoint_free(self.rendezvous)):
            listen, connect = [self.rendezvous], list(self.connect)
        else:
            listen, connect = ["tcp/127.0.0.1:0"], [self.rendezvous, *self.connect]
        conf: dict[str, Any] = {
            "mode": "peer",
            "listen": {"endpoints": listen},
            "connect": {"endpoints": connect},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
            "transport": {"shared_memory": {"enabled": True}},
        }
        _merge(conf, self.extra)
        return zenoh.Config.from_json5(json.dumps(conf))


def endpoint_free(endpoint: str) -> bool:
    """True when nothing listens on a ``tcp/HOST:PORT`` endpoint (so this process may hold it)."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or not port.isdigit():
        return False
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        return sock.connect_ex((host, int(port))) != 0


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> None:
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value


@dataclass
class Received:
    """One sample off the wire, decoded or not."""

    topic: str
    typename: str
    data: bytes
    seq: int
    source_ns: int
    gid: bytes
    token: int  # lockstep replay token, 0 outside lockstep


def parse_attachment(raw: bytes | None) -> tuple[int, int, bytes, int]:
    """``(seq, source_ns, gid, token)`` of an attachment; zeros where absent or malformed."""
    if raw is None or len(raw) < _ATTACHMENT.size:
        return 0, 0, b"", 0
    seq, ts, _, gid = _ATTACHMENT.unpack_from(raw, 0)
    token = _TOKEN.unpack_from(raw, _ATTACHMENT.size)[0] if len(raw) >= _ATTACHMENT.size + 8 else 0
    return seq, ts, gid, token


class Publisher:
    """A typed publisher on one topic."""

    def __init__(self, bus: Bus, topic: str, typename: str, *, reliable: bool = True) -> None:
        self.bus, self.topic, self.typename = bus, topic, typename
        self.key = keys.topic_key(bus.config.namespace, topic, typename)
        self._pub = bus.session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE, express=True)
        self._seq = 0
        self._scratch = bytearray()  # Zenoh copies it (into SHM or its own buffer) on put
        self._msgdef = msgs.typestore.get_msgdef(typename)

    def _attachment(self, source_ns: int, token: int) -> bytes:
        self._seq += 1
        att = _ATTACHMENT.pack(self._seq, source_ns, 16, self.bus.gid)
        return att + _TOKEN.pack(token) if token else att

    def publish(self, message: Any, source_ns: int, token: int = 0) -> None:
        """Serialize and send ``message``; large payloads are written into shared memory."""
        size = 4 + self._msgdef.getsize_cdr(0, message, msgs.typestore)
        if len(self._scratch) != size:  # fixed-size streams (images) reuse one buffer
            self._scratch = bytearray(size)
        data = self._scratch
        msgs.serialize_into(memoryview(data), message, self.typename)
        payload = self.bus.shm_payload(data, size) if size >= SHM_THRESHOLD and self.bus.shm_enabled else data
        self._pub.put(payload, attachment=self._attachment(source_ns, token))

    def publish_cdr(self, data: bytes, source_ns: int, token: int = 0) -> None:
        """Send already encoded CDR bytes (replay)."""
        payload = self.bus.shm_payload(data, len(data)) if (
            len(data) >= SHM_THRESHOLD and self.bus.shm_enabled) else data
        self._pub.put(payload, attachment=self._attachment(source_ns, token))

    def close(self) -> None:
        """Undeclare the publisher."""
        self._pub.undeclare()


class Subscriber:
    """A typed subscriber: samples of any other type on the topic are logged, counted, dropped."""

    def __init__(self, bus: Bus, topic: str, typename: str | None, on_sample: Callable[[Received], None],
                 *, pattern: str | None = None) -> None:
        self.bus, self.topic, self.typename = bus, topic, typename
        self.wrong_type = 0
        self._warned: set[str] = set()
        self._parsed: dict[str, tuple[str, str]] = {}
        self._on_sample = on_sample
        key = pattern or keys.topic_pattern(bus.config.namespace, topic)
        self._sub = bus.session.declare_subscriber(key, self._callback)

    def _callback(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        parsed = self._parsed.get(key)
        if parsed is None:
            parsed = self._parsed[key] = keys.parse_topic_key(self.bus.config.namespace, key) or ("", "")
        if not parsed[0]:
            return
        topic, typename = parsed
        if self.typename is not None and typename != self.typename:
            self.wrong_type += 1
            if key not in self._warned:
                self._warned.add(key)
                log.error("topic %s: got %s, expected %s; dropping (counted as wrong_type)",
                          topic, typename, self.typename)
            return
        seq, source_ns, gid, token = parse_attachment(
            sample.attachment.to_bytes() if sample.attachment is not None else None)
        self._on_sample(Received(topic, typename, sample.payload.to_bytes(), seq, source_ns, gid, token))

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._sub.undeclare()


class Bus:
    """One Zenoh session with typed publishers/subscribers, liveliness and queryables."""

    def __init__(self, config: BusConfig | None = None) -> None:
        self.config = config or BusConfig.from_env()
        self.session = zenoh.open(self.config.zenoh_config())
        self.gid = bytes.fromhex(str(self.session.info.zid()).rjust(32, "0"))[-16:]
        self.shm: zenoh.shm.ShmProvider | None = None
        self._shm_lock = threading.Lock()
        self._declared: list[Any] = []

    def _provider(self) -> zenoh.shm.ShmProvider:
        with self._shm_lock:
            if self.shm is None:
                self.shm = zenoh.shm.ShmProvider.default_backend(self.config.shm_pool_bytes)
            return self.shm

    @property
    def shm_enabled(self) -> bool:
        """Whether large payloads go through shared memory (``shm_pool_bytes > 0``)."""
        return self.config.shm_pool_bytes > 0

    def shm_payload(self, data: Any, size: int) -> Any:
        """Copy ``data`` once into a shared-memory buffer and wrap it as a payload."""
        buf = self._provider().alloc(size, policy=zenoh.shm.BlockOn(zenoh.shm.GarbageCollect()))
        buf[:size] = data
        return zenoh.ZBytes(buf)

    def publisher(self, topic: str, typename: str, *, reliable: bool = True) -> Publisher:
        """Declare a typed publisher."""
        return Publisher(self, topic, typename, reliable=reliable)

    def subscribe(self, topic: str, typename: str | None, on_sample: Callable[[Received], None]) -> Subscriber:
        """Subscribe to ``topic`` expecting ``typename`` (None: any type)."""
        return Subscriber(self, topic, typename, on_sample)

    def subscribe_all(self, on_sample: Callable[[Received], None]) -> Subscriber:
        """Subscribe to every topic of the namespace, any type (recorders, introspection)."""
        return Subscriber(self, "", None, on_sample, pattern=keys.all_topics_pattern(self.config.namespace))

    def token(self, key: str) -> Any:
        """Declare a liveliness token (undeclared when the session closes or the process dies)."""
        token = self.session.liveliness().declare_token(key)
        self._declared.append(token)
        return token

    def liveliness(self, pattern: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens alive now that match ``pattern``."""
        replies = self.session.liveliness().get(pattern, timeout=timeout_s)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

    def queryable(self, key: str, answer: Callable[[], Any]) -> Any:
        """Serve ``answer()`` as JSON on ``key``."""
        def reply(query: zenoh.Query) -> None:
            query.reply(key, json.dumps(answer(), default=str))
        q = self.session.declare_queryable(key, reply)
        self._declared.append(q)
        return q

    def query(self, selector: str, timeout_s: float = 1.0) -> dict[str, Any]:
        """``{key: decoded JSON}`` of every reply to ``selector``."""
        out = {}
        for reply in self.session.get(selector, timeout=timeout_s):
            if reply.ok is not None:
                out[str(reply.ok.key_expr)] = json.loads(reply.ok.payload.to_bytes())
        return out

    def put_json(self, key: str, value: Any) -> None:
        """Send a small JSON control message (lockstep acks)."""
        self.session.put(key, json.dumps(value), congestion_control=zenoh.CongestionControl.BLOCK)

    def close(self) -> None:
        """Close the session (undeclares everything it declared)."""
        for item in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                item.undeclare()
        self._declared.clear()
        self.session.close()
