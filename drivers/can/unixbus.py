"""A python-can bus over Unix datagram sockets: many processes, one host, no network and no root.

Every bus on channel ``NAME`` binds ``<root>/NAME/<pid>-<n>.sock`` and sends each frame to every
other socket in that directory (fan-out by the sender, so there is no broker). Frames never
touch a network interface. A socket whose owner died is skipped and its file removed. Like a
CAN controller, a bus does not receive its own frames.

Wire format of one datagram: ``<d I B B`` (send time s, arbitration id, flags, DLC) + data; the
receiver stamps frames with its own receive time, as a CAN controller does.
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
import time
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

    def __init__(self, channel: str = "agrigraph", root: str | os.PathLike | None = None, **kwargs: object) -> None:
        if not channel or "/" in channel or channel.startswith("."):
            raise can.CanInitializationError(f"unix bus channel must be a plain name, got {channel!r}")
        self.directory = Path(root or DEFAULT_ROOT) / channel
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / f"{os.getpid()}-{next(_sequence)}.sock"
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(self.path))
        self.sock.setblocking(False)
        self.channel_info = f"unix datagram bus {self.directory}"
        self._peers: list[str] = []
        self._peers_at = 0.0
        self.malformed = 0
        super().__init__(channel=channel, **kwargs)

    def _refresh_peers(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._peers_at > 0.2:
            self._peers = [str(p) for p in self.directory.glob("*.sock") if p != self.path]
            self._peers_at = now

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send to every other bus on the channel; dead peers are dropped."""
        self._refresh_peers()
        datagram = pack_frame(msg)
        for peer in self._peers:
            try:
                self.sock.sendto(datagram, peer)
            except FileNotFoundError:
                self._refresh_peers(force=True)
            except ConnectionRefusedError:  # bound by a process that died: nobody will read it
                Path(peer).unlink(missing_ok=True)
                self._refresh_peers(force=True)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.ENOBUFS):  # a full peer queue drops, like a busy bus
                    raise can.CanOperationError(f"unix bus send to {peer} failed: {exc}") from exc

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        while True:
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if not ready:
                return None, False
            try:
                datagram = self.sock.recv(_HEADER.size + 64 + 1)
            except BlockingIOError:
                return None, False
            try:
                return unpack_frame(datagram, self.channel_info, time.time()), False
            except ValueError:
                self.malformed += 1  # not a frame: skip it and keep reading
                timeout = 0

    def fileno(self) -> int:
        """The socket, for select-based notifiers."""
        return self.sock.fileno()

    def shutdown(self) -> None:
        """Close the socket and remove its file."""
        super().shutdown()
        self.sock.close()
        self.path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):  # the last bus on the channel removes the directory
            self.directory.rmdir()
