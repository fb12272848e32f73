"""The unix datagram bus: fan-out to every other bus on a channel, no own frames, garbage skipped."""

import os
import socket
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.can.bus import open_bus
from drivers.can.unixbus import UnixDatagramBus, pack_frame, unpack_frame


@pytest.fixture
def buses(tmp_path):
    opened = []

    def make(channel="c"):
        opened.append(UnixDatagramBus(channel, root=tmp_path))
        return opened[-1]
    yield make
    for bus in opened:
        bus.shutdown()


def test_fan_out_to_every_other_bus_and_not_to_itself(buses):
    a, b, c = buses(), buses(), buses()
    other = buses("other-channel")
    a.send(can.Message(arbitration_id=0x18FE4800, is_extended_id=True, data=b"\x01\x02\x03"))
    for bus in (b, c):
        frame = bus.recv(1.0)
        assert (frame.arbitration_id, frame.is_extended_id, bytes(frame.data)) == (0x18FE4800, True, b"\x01\x02\x03")
    assert a.recv(0.05) is None and other.recv(0.05) is None


@settings(max_examples=100, deadline=None)
@given(arbitration_id=st.integers(0, 0x7FF), data=st.binary(max_size=8), remote=st.booleans())
def test_pack_unpack_round_trip(arbitration_id, data, remote):
    frame = can.Message(arbitration_id=arbitration_id, is_extended_id=False, is_remote_frame=remote,
                        data=None if remote else data, dlc=len(data))
    back = unpack_frame(pack_frame(frame), "x", 1.5)
    assert back.equals(frame, timestamp_delta=None, check_channel=False)


def test_garbage_datagrams_are_skipped_and_counted(buses, tmp_path):
    a, b = buses(), buses()
    raw = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    for junk in (b"", b"\x00" * 5, b"\xff" * 200, pack_frame(can.Message(arbitration_id=1, data=b"\x01"))[:-1]
                 + b"\x01\x02\x03"):  # DLC 1 but 3 data bytes
        raw.sendto(junk, str(b.path))
    raw.close()
    a.send(can.Message(arbitration_id=0x311, data=b"\x05" * 8, is_extended_id=False))
    frame = b.recv(1.0)
    assert frame.arbitration_id == 0x311 and b.malformed == 4


def test_a_dead_peer_is_removed_and_sending_goes_on(buses, tmp_path):
    a, b = buses(), buses()
    dead = tmp_path / "c" / "999999-0.sock"
    ghost = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    ghost.bind(str(dead))
    ghost.close()  # the file stays, nobody reads: connection refused
    a.send(can.Message(arbitration_id=0x221, data=b"\x00" * 8, is_extended_id=False))
    assert not dead.exists()
    assert b.recv(1.0).arbitration_id == 0x221


def test_channel_must_be_a_plain_name(tmp_path):
    for bad in ("", "../x", "a/b", ".hidden"):
        with pytest.raises(can.CanInitializationError, match="plain name"):
            UnixDatagramBus(bad, root=tmp_path)


def test_open_bus_unix_backend_and_directory_cleanup():
    channel = f"openbus-{os.getpid()}"
    a, b = open_bus("unix", channel), open_bus("unix", channel)
    a.send(can.Message(arbitration_id=0x111, data=b"\x01" * 8, is_extended_id=False))
    assert b.recv(1.0).arbitration_id == 0x111
    directory = a.directory
    a.shutdown()
    b.shutdown()
    assert not directory.exists()


def test_a_burst_beyond_the_kernel_queue_is_received_or_counted_as_dropped(buses):
    a, b = buses(), buses()
    sent = 500  # the kernel queues only net.unix.max_dgram_qlen (often 10) datagrams per socket
    for i in range(sent):
        a.send(can.Message(arbitration_id=0x231, data=i.to_bytes(8, "little"), is_extended_id=False))
    received = []
    while (frame := b.recv(0.3)) is not None:
        received.append(int.from_bytes(frame.data, "little"))
    assert len(received) + a.tx_dropped == sent
    assert received == sorted(received)  # in order
    assert len(received) > sent // 2  # the reader thread drains the kernel queue while the burst goes on


def test_a_stalled_peer_loses_frames_counted_and_does_not_hold_up_the_others(buses, tmp_path):
    a, b = buses(), buses()
    stalled = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    stalled.bind(str(tmp_path / "c" / "424242-0.sock"))  # bound, never read
    qlen_file = Path("/proc/sys/net/unix/max_dgram_qlen")
    qlen = int(qlen_file.read_text()) if qlen_file.exists() else None
    for i in range(100):
        a.send(can.Message(arbitration_id=0x311, data=i.to_bytes(8, "little"), is_extended_id=False))
    received = 0
    while b.recv(0.3) is not None:
        received += 1
    assert received == 100
    if qlen is not None:
        assert 100 - (qlen + 1) <= a.tx_dropped <= 100 - qlen  # the kernel queued qlen (+1) of them
    stalled.close()
