"""agrigraph: typed dataflow graphs over Zenoh for teams of agricultural robots."""

from agrigraph import msgs
from agrigraph.clock import Clock, SimClock, WallClock
from agrigraph.node import Input, Node, Output, Timer
from agrigraph.params import ParamError

__all__ = ["Clock", "Input", "Node", "Output", "ParamError", "SimClock", "Timer", "WallClock", "msgs"]
__version__ = "0.1.0"
