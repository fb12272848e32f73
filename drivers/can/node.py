"""The generic CAN driver node: DBC + mapping YAML; frames in -> messages out, commands in -> frames out.

All translation lives in ``drivers.can.translate``; this module only wires ports, the bus and
the poll timer. Counters in the node status: see docs/can.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from agrigraph import Input, Node, Output, Timer
from drivers.can import ROVER_MAPPING
from drivers.can.bus import BACKENDS, UDP_MULTICAST_PORT, ReopeningBus, open_bus
from drivers.can.mapping import load_mapping
from drivers.can.translate import CommandEncoder, FrameDecoder


@dataclass
class CanDriverParams:
    """Where the DBC/mapping live, which bus to open, how often to poll it."""

    mapping: str = str(ROVER_MAPPING)
    dbc: str = ""                  # overrides the mapping's ``dbc`` when set
    interface: str = "virtual"     # virtual | unix | udp_multicast | socketcan
    channel: str = "agrigraph"     # virtual/unix channel name, IPv4 multicast group, or can0
    port: int = UDP_MULTICAST_PORT
    bitrate: int = 500_000
    poll_rate_hz: float = 200.0
    watchdog_s: float = 0.0        # > 0 overrides every input's watchdog_s of the mapping
    backoff_initial_s: float = 0.1
    backoff_max_s: float = 5.0

    def __post_init__(self) -> None:
        if self.interface not in BACKENDS:
            raise ValueError(f"interface must be one of {BACKENDS}, got {self.interface!r}")
        for name in ("poll_rate_hz", "backoff_initial_s", "backoff_max_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.watchdog_s < 0:
            raise ValueError(f"watchdog_s must be >= 0, got {self.watchdog_s!r}")


class CanDriver(Node):
    """DBC-driven CAN driver of the ground robot (odometry, wheels, battery, status; cmd_vel, e-stop)."""

    Params = CanDriverParams
    cmd_vel = Input("geometry_msgs/msg/TwistStamped", queue=1, policy="latest")
    estop = Input("std_msgs/msg/Bool")
    odom = Output("nav_msgs/msg/Odometry")
    joint_states = Output("sensor_msgs/msg/JointState")
    battery = Output("sensor_msgs/msg/BatteryState")
    diagnostics = Output("diagnostic_msgs/msg/DiagnosticArray")
    poll = Timer(rate_param="poll_rate_hz")

    def setup(self) -> None:
        """Load and check the DBC and mapping (clear error on a bad file), then open the bus."""
        p = self.params
        ports = {name: port.typename for name, port in {**self.inputs, **self.outputs}.items()}
        self.mapping = load_mapping(p.mapping, ports, p.dbc or None)
        if p.watchdog_s > 0:
            self.mapping.inputs = {name: dataclasses.replace(spec, watchdog_s=p.watchdog_s)
                                   if spec.watchdog_s is not None else spec
                                   for name, spec in self.mapping.inputs.items()}
        self.decoder = FrameDecoder(self.mapping, self.count)
        self.encoder = CommandEncoder(self.mapping, self.count)
        self.bus = ReopeningBus(lambda: open_bus(p.interface, p.channel, port=p.port, bitrate=p.bitrate),
                                self.clock.now_ns, self.count, initial_backoff_s=p.backoff_initial_s,
                                max_backoff_s=p.backoff_max_s)
        self.bus.ensure_open()

    def _command(self, port: str, message: object) -> None:
        if port not in self.mapping.inputs:
            self.count("unmapped_input")
            return
        frame = self.encoder.encode(port, message, self.clock.now_ns())
        if frame is not None:
            self.bus.send(frame)

    def on_cmd_vel(self, message: object) -> None:
        """A velocity command: sent at once, then repeated until the watchdog expires."""
        self._command("cmd_vel", message)

    def on_estop(self, message: object) -> None:
        """Software e-stop request."""
        self._command("estop", message)

    def on_poll(self) -> None:
        """Drain the bus, publish what the frames complete, send due command frames."""
        now = self.clock.now_ns()
        for frame in self.bus.recv_all():
            for port, message in self.decoder.decode_frame(frame, now):
                getattr(self, port).publish(message)
        for frame in self.encoder.tick(now):
            self.bus.send(frame)

    def teardown(self) -> None:
        """Close the bus."""
        self.bus.close()
