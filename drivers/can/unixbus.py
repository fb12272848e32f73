"""A python-can bus over Unix datagram sockets: many processes, one host, no network and no root.

Every bus on channel ``NAME`` binds ``<root>/NAME/<pid>-<n>.sock`` and sends each frame to every
other socket in that directory (fan-out by the sender, so there is no broker). Frames never
touch a network interface. A socket whose owner died is skipped and its file removed. Like a
CAN controller, a bus does not receive its own frames.

Wire format of one datagram: ``<d I B B`` (send time s, arbitration id, flags, DLC) + data; the
receiver stamps frames with its own receive time, as a CAN controller does. The kernel queues
only ``net.unix.max_dgram_qlen`` (often 10) datagrams per socket, so a reader thread moves them
into a large in-process queue at once, and a sender waits up to ``send_timeout_s`` for room in a
full peer queue. A peer that stays full is dropped like a frame on a busy bus, counted in the
sender's ``tx_dropped``, and not waited for again during the next second.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import select
import socket
import struct
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import can

DEFAULT_ROOT = Path(tempfile.gettempdir()) / "agrigraph-can"
_HEADER = struct.Struct("<dIBB")
_EXTENDED, _REMOTE, _ERROR, _FD = 1, 2, 4, 8
_sequence = itertools.count()


def pack_frame(frame: can.Message) -> bytes:
    """Datagram bytes of a frame."""
    flags = (_EXTENDED * frame.is_extended_id) | (_REMOTE * frame.is_remote_frame) | \
        (_ERROR * frame.is_error_frame) | (_FD * frame.is_fd)
    data = bytes(frame.data or b"")
    return _HEADER.pack(frame.timestamp or time.time(), frame.arbitration_id, flags, frame.dlc) + data


def unpack_frame(datagram: bytes, channel: str, timestamp: float) -> can.Message:
    """A frame from datagram bytes, stamped ``timestamp``; raises ValueError on a malformed datagram."""
    if len(datagram) < _HEADER.size or len(datagram) > _HEADER.size + 64:
        raise ValueError(f"datagram of {len(datagram)} bytes is not a frame")
    _, arbitration_id, flags, dlc = _HEADER.unpack_from(datagram)
    data = datagram[_HEADER.size:]
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=bool(flags & _EXTENDED),
                       is_remote_frame=bool(flags & _REMOTE), is_error_frame=bool(flags & _ERROR),
                       is_fd=bool(flags & _FD), dlc=dlc, data=None if flags & _REMOTE else data,
                       channel=channel, is_rx=True, check=True)


class UnixDatagramBus(can.BusABC):
    """python-can bus shared by every process that opens the same channel name on this host."""

    def __init__(self, channel: str = "agrigraph", root: str | os.PathLike | None = None,
                 queue_frames: int = 100_000, send_timeout_s: float = 0.01, **kwargs: object) -> None:
        if not channel or "/" in channel or channel.startswith("."):
            raise can.CanInitializationError(f"unix bus channel must be a plain name, got {channel!r}")
        self.directory = Path(root or DEFAULT_ROOT) / channel
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / f"{os.getpid()}-{next(_sequence)}.sock"
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(self.path))
        self.sock.setblocking(False)
        self._tx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)  # blocking, waits SO_SNDTIMEO for room
        usec = int(send_timeout_s * 1e6)
        self._tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, struct.pack("ll", usec // 1_000_000,
                                                                               usec % 1_000_000))
        self._congested: dict[str, float] = {}
        self.channel_info = f"unix datagram bus {self.directory}"
        self._peers: list[str] = []
        self._peers_at = 0.0
        self.malformed = 0
        self.tx_dropped = 0
        self.rx_overflow = 0
        self._queue: deque[can.Message] = deque()
        self._queue_frames = queue_frames
        self._ready = threading.Condition()
        self._closing = False
        self._reader = threading.Thread(target=self._read_loop, name=f"unixbus-{channel}", daemon=True)
        self._reader.start()
        super().__init__(channel=channel, **kwargs)

    def _read_loop(self) -> None:
        while not self._closing:
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.1)
            except (OSError, ValueError):  # closed under us by shutdown
                return
            if not ready:
                continue
            while True:
                try:
                    datagram = self.sock.recv(_HEADER.size + 64 + 1)
                except BlockingIOError:
                    break
                except OSError:
                    return
                try:
                    frame = unpack_frame(datagram, self.channel_info, time.time())
                except ValueError:
                    self.malformed += 1  # not a frame: skip it
                    continue
                with self._ready:
                    if len(self._queue) >= self._queue_frames:
                        self._queue.popleft()
                        self.rx_overflow += 1
                    self._queue.append(frame)
                    self._ready.notify()

    def _refresh_peers(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._peers_at > 0.2:
            self._peers = [str(p) for p in self.directory.glob("*.sock") if p != self.path]
            self._peers_at = now

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send to every other bus on the channel; dead peers are dropped."""
        self._refresh_peers()
        datagram = pack_frame(msg)
        now = time.monotonic()
        for peer in self._peers:
            flags = socket.MSG_DONTWAIT if self._congested.get(peer, 0.0) > now else 0
            try:
                self._tx.sendto(datagram, flags, peer)
            except FileNotFoundError:
                self._refresh_peers(force=True)
            except ConnectionRefusedError:  # bound by a process that died: nobody will read it
                Path(peer).unlink(missing_ok=True)
                self._refresh_peers(force=True)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.ENOBUFS):
                    raise can.CanOperationError(f"unix bus send to {peer} failed: {exc}") from exc
                self.tx_dropped += 1  # the peer's queue stayed full: lost, like on a busy bus
                self._congested[peer] = now + 1.0

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        with self._ready:
            if not self._queue:
                self._ready.wait(timeout)
            return (self._queue.popleft() if self._queue else None), False

    def shutdown(self) -> None:
        """Stop the reader, close the socket and remove its file."""
        super().shutdown()
        self._closing = True
        self._reader.join(1.0)
        self.sock.close()
        self._tx.close()
        self.path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # the last bus on the channel removes the directory
            self.directory.rmdir()
