"""A GPS-like source: a seeded random walk published as NavSatFix on a timer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agrigraph import Node, Output, Timer, msgs


@dataclass
class GpsWalkParams:
    rate_hz: float = 10.0
    seed: int = 0
    latitude: float = 50.7753
    longitude: float = 7.0737
    step_m: float = 0.05

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")


class GpsWalk(Node):
    """Publishes ``fix`` at ``rate_hz``: a random walk around (latitude, longitude)."""

    Params = GpsWalkParams
    fix = Output("sensor_msgs/msg/NavSatFix")
    tick = Timer(rate_param="rate_hz")

    def setup(self) -> None:
        self.rng = np.random.default_rng(self.params.seed)
        self.east = self.north = 0.0

    def on_tick(self) -> None:
        self.east += self.rng.normal(0.0, self.params.step_m)
        self.north += self.rng.normal(0.0, self.params.step_m)
        lat = self.params.latitude + self.north / 111_320.0
        lon = self.params.longitude + self.east / (111_320.0 * np.cos(np.radians(self.params.latitude)))
        cov = np.zeros(9)
        cov[[0, 4, 8]] = self.params.step_m ** 2
        self.fix.publish(msgs.new("sensor_msgs/msg/NavSatFix", header=msgs.header(self.clock.now_ns(), "gps"),
                                  latitude=lat, longitude=lon, position_covariance=cov,
                                  position_covariance_type=2))
