"""The unix datagram bus: fan-out to every other bus on a channel, no own frames, garbage skipped."""

import os
import socket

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
