"""Bus opening: backends, the loopback-only rule for udp_multicast, reopening with back-off."""

import socket
from collections import Counter

import can
import pytest

from drivers.can import bus as canbus
from drivers.can.bus import CanBusUnavailable, ReopeningBus, open_bus, socketcan_available


class Clock:
    def __init__(self):
        self.t = 0

    def now_ns(self):
        return self.t


def flaky_opener(failures: int, channel: str):
    calls = []

    def opener():
        calls.append(1)
        if len(calls) <= failures:
            raise can.CanInitializationError("interface not up")
        return can.Bus(interface="virtual", channel=channel)
    return opener, calls


def test_open_fails_then_recovers_with_doubling_backoff():
    clock, counts = Clock(), Counter()
    opener, calls = flaky_opener(4, "backoff-test")
    bus = ReopeningBus(opener, clock.now_ns, lambda n: counts.update([n]),
                       initial_backoff_s=0.1, max_backoff_s=0.3)
    attempts = []
    for t_ms in range(0, 2000, 10):
        clock.t = t_ms * 1_000_000
        before = len(calls)
        if bus.ensure_open():
            break
        if len(calls) > before:
            attempts.append(t_ms)
    assert attempts == [0, 100, 300, 600]          # waits 0.1, 0.2, 0.3 (capped), 0.3
    assert clock.t == 900_000_000 and len(calls) == 5
    assert counts["bus_open_failures"] == 4 and counts["bus_opened"] == 1
    bus.close()


class VanishingBus(can.BusABC):
    """A bus whose device disappears after ``ok`` operations (like an unplugged USB adapter)."""

    def __init__(self, channel: str, ok: int):
        self.inner = can.Bus(interface="virtual", channel=channel)
        self.ok = ok
        super().__init__(channel=channel)

    def _tick(self):
        self.ok -= 1
        if self.ok < 0:
            raise can.CanOperationError("device went away")

    def send(self, msg, timeout=None):
        self._tick()
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        self._tick()
        return self.inner.recv(timeout), False

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


def test_a_bus_that_goes_away_is_reopened_and_traffic_resumes():
    clock, counts = Clock(), Counter()
    peer = can.Bus(interface="virtual", channel="vanish-test")
    opened = []

    def opener():
        opened.append(VanishingBus("vanish-test", ok=3 if not opened else 1000))
        return opened[-1]
    bus = ReopeningBus(opener, clock.now_ns, lambda n: counts.update([n]), initial_backoff_s=0.05)
    frame = can.Message(arbitration_id=0x221, data=b"\x01" * 8, is_extended_id=False)
    received = []
    for step in range(40):
        clock.t = step * 10_000_000
        peer.send(frame)
        received += bus.recv_all()
    assert counts["bus_errors"] == 1 and counts["bus_reopened"] == 1 and len(opened) == 2
    assert len(received) >= 30  # frames flow again after the 50 ms back-off
    assert bus.send(frame) and counts["frames_sent"] == 1
    bus.close()
    peer.shutdown()


def test_send_while_down_is_counted_not_raised():
    clock, counts = Clock(), Counter()
    opener, _ = flaky_opener(100, "down-test")
    bus = ReopeningBus(opener, clock.now_ns, lambda n: counts.update([n]))
    assert not bus.send(can.Message(arbitration_id=1, data=b""))
    assert bus.recv_all() == []
    assert counts["frames_not_sent"] == 1 and counts["bus_open_failures"] == 1


def test_unavailable_backend_is_raised_not_retried():
    with pytest.raises(CanBusUnavailable, match="unknown CAN interface 'pcan'"):
        open_bus("pcan", "x")
    bus = ReopeningBus(lambda: open_bus("pcan", "x"), Clock().now_ns, lambda n: None)
    with pytest.raises(CanBusUnavailable):
        bus.ensure_open()


def test_udp_multicast_is_refused_outside_a_loopback_only_namespace(monkeypatch):
    monkeypatch.setattr(socket, "if_nameindex", lambda: [(1, "lo"), (2, "eth0")])
    with pytest.raises(CanBusUnavailable, match=r"loopback-only network namespace .*'eth0'"):
        open_bus("udp_multicast", canbus.UDP_MULTICAST_GROUP)
    with pytest.raises(CanBusUnavailable, match="not an IPv4 multicast group"):
        open_bus("udp_multicast", "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173")
    with pytest.raises(CanBusUnavailable, match="must be an IPv4 multicast group"):
        open_bus("udp_multicast", "can0")


def test_socketcan_without_kernel_support_is_a_clear_error():
    if socketcan_available():
        pytest.skip("this kernel has CAN support; the missing-CAN error cannot be provoked")
    with pytest.raises(CanBusUnavailable, match="this kernel has no CAN support"):
        open_bus("socketcan", "can0")


@pytest.mark.skipif(not socketcan_available(), reason="SocketCAN: this kernel has no CAN support (no AF_CAN)")
def test_socketcan_vcan_round_trip():
    sender, receiver = open_bus("socketcan", "vcan0"), open_bus("socketcan", "vcan0")
    try:
        sender.send(can.Message(arbitration_id=0x111, data=b"\x01\x02", is_extended_id=False))
        frame = receiver.recv(1.0)
        assert frame is not None and frame.arbitration_id == 0x111 and bytes(frame.data) == b"\x01\x02"
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_virtual_bus_round_trip():
    a, b = open_bus("virtual", "rt-test"), open_bus("virtual", "rt-test")
    a.send(can.Message(arbitration_id=0x311, data=b"\x05" * 8, is_extended_id=False))
    frame = b.recv(1.0)
    assert frame.arbitration_id == 0x311 and bytes(frame.data) == b"\x05" * 8
    a.shutdown()
    b.shutdown()
