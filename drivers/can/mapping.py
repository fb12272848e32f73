"""The YAML mapping between DBC signals and ROS 2 message fields, validated against the DBC at load time.

Format (see docs/can.md)::

    dbc: rover.dbc                      # relative to this file
    integrity: {algorithm: crc8_sae_j1850, counter: Counter, checksum: Checksum,
                messages: [MotionCommand, MotionFeedback]}
    outputs:
      odom:                             # port of the driver node
        type: nav_msgs/msg/Odometry
        trigger: MotionFeedback         # published when this frame arrives
        frame_id: odom
        set: {child_frame_id: base_link}           # constants
        fields: {twist.twist.linear.x: MotionFeedback.LinearVelocity}
        dead_reckoning: {distance: OdometryFeedback.Distance, heading: OdometryFeedback.Heading}
    inputs:
      cmd_vel:
        type: geometry_msgs/msg/TwistStamped
        message: MotionCommand
        signals: {LinearVelocity: twist.linear.x, AngularVelocity: twist.angular.z}
        watchdog_s: 0.25
        safe: {LinearVelocity: 0.0, AngularVelocity: 0.0}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from cantools.database.can import Database, Message

from agrigraph import msgs
from drivers.can.dbc import CanConfigError, load_dbc
from drivers.can.integrity import FrameProtection
from drivers.can.msgfields import FieldType, coerce, field_type

DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
ODOMETRY = "nav_msgs/msg/Odometry"
ALGORITHMS = ("crc8_sae_j1850",)


@dataclass(frozen=True)
class SignalRef:
    """``Message.Signal`` in the DBC."""

    message: str
    signal: str


@dataclass(frozen=True)
class Source:
    """How one value is computed: ``scale * signal + offset``, negated while ``negate_if`` holds, or a constant."""

    ref: SignalRef | None = None
    constant: float | None = None
    scale: float = 1.0
    offset: float = 0.0
    negate_if: tuple[SignalRef, float] | None = None


@dataclass(frozen=True)
class DiagnosticSpec:
    """One DiagnosticStatus built from a frame: level from a signal through a table, values listed."""

    name: str
    hardware_id: str
    level_signal: SignalRef
    levels: dict[float, int]
    values: tuple[SignalRef, ...]


@dataclass(frozen=True)
class OutputSpec:
    """A message published when the ``trigger`` frame arrives."""

    port: str
    type: str
    trigger: str
    frame_id: str
    constants: dict[str, Any]
    fields: dict[str, tuple[FieldType, Source | tuple[Source, ...]]]
    dead_reckoning: tuple[SignalRef, SignalRef] | None = None
    diagnostic: DiagnosticSpec | None = None

    def references(self) -> set[str]:
        """Names of every DBC message the output reads."""
        refs = {self.trigger}
        for _, src in self.fields.values():
            for s in src if isinstance(src, tuple) else (src,):
                refs |= {r.message for r in (s.ref, s.negate_if[0] if s.negate_if else None) if r}
        if self.dead_reckoning:
            refs |= {r.message for r in self.dead_reckoning}
        if self.diagnostic:
            refs |= {self.diagnostic.level_signal.message} | {r.message for r in self.diagnostic.values}
        return refs


@dataclass(frozen=True)
class InputSpec:
    """A message turned into the ``message`` frame; stale for longer than ``watchdog_s`` -> ``safe``."""

    port: str
    type: str
    message: str
    paths: dict[str, str]
    constants: dict[str, float]
    watchdog_s: float | None
    safe: dict[str, float]


@dataclass
class Mapping:
    """A validated mapping: the DBC database, outputs, inputs and per-message frame protection."""

    path: Path
    db: Database
    outputs: dict[str, OutputSpec]
    inputs: dict[str, InputSpec]
    protections: dict[str, FrameProtection] = field(default_factory=dict)

    def message(self, name: str) -> Message:
        """The DBC message called ``name``."""
        return self.db.get_message_by_name(name)


class _Checker:
    """Error helper: every problem names the mapping file and the key path."""

    def __init__(self, path: Path, db: Database | None = None) -> None:
        self.path = path
        self.db = db
        self.protection_names: tuple[str, ...] = ()
        self.dbc_path: Path | None = None

    def fail(self, where: str, problem: str) -> CanConfigError:
        return CanConfigError(f"{self.path}: {where}: {problem}")

    def table(self, value: Any, where: str, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a mapping, got {type(value).__name__} {value!r}")
        unknown = set(value) - allowed
        if unknown:
            raise self.fail(where, f"unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
        missing = required - set(value)
        if missing:
            raise self.fail(where, f"missing key(s) {sorted(missing)}")
        return value

    def any_keys(self, value: Any, where: str) -> dict:
        """``value`` as a mapping with free keys (a clear error when it is not a mapping)."""
        return self.table(value, where, set(value) if isinstance(value, dict) else set())

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r}")
        return float(value)

    def dbc_message(self, name: Any, where: str) -> Message:
        try:
            return self.db.get_message_by_name(name)
        except (KeyError, TypeError):
            names = sorted(m.name for m in self.db.messages)
            raise self.fail(where, f"no message {name!r} in {self.dbc_path} (messages: {names})") from None

    def signal(self, text: Any, where: str) -> SignalRef:
        if not isinstance(text, str) or text.count(".") != 1:
            raise self.fail(where, f"expected 'Message.Signal', got {text!r}")
        message_name, signal = text.split(".")
        message = self.dbc_message(message_name, where)
        if signal not in {s.name for s in message.signals}:
            raise self.fail(where, f"message {message_name} has no signal {signal!r}")
        return SignalRef(message_name, signal)

    def choice_value(self, ref: SignalRef, value: Any, where: str) -> float:
        """A number, or a choice name of the signal (``Reverse``)."""
        if isinstance(value, str):
            choices = self.db.get_message_by_name(ref.message).get_signal_by_name(ref.signal).choices or {}
            by_name = {str(v): k for k, v in choices.items()}
            if value not in by_name:
                raise self.fail(where, f"{ref.message}.{ref.signal} has no choice {value!r} ({sorted(by_name)})")
            return float(by_name[value])
        return self.number(value, where)

    def source(self, value: Any, where: str) -> Source:
        if isinstance(value, str):
            return Source(ref=self.signal(value, where))
        if isinstance(value, int | float) and not isinstance(value, bool):
            return Source(constant=self.number(value, where))
        spec = self.table(value, where, {"signal", "scale", "offset", "negate_if"}, {"signal"})
        negate = None
        if "negate_if" in spec:
            cond = self.table(spec["negate_if"], f"{where}.negate_if", {"signal", "equals"}, {"signal", "equals"})
            ref = self.signal(cond["signal"], f"{where}.negate_if.signal")
            negate = (ref, self.choice_value(ref, cond["equals"], f"{where}.negate_if.equals"))
        return Source(
            ref=self.signal(spec["signal"], f"{where}.signal"),
            scale=self.number(spec.get("scale", 1.0), f"{where}.scale"),
            offset=self.number(spec.get("offset", 0.0), f"{where}.offset"),
            negate_if=negate,
        )

    def field(self, typename: str, path: Any, where: str) -> FieldType:
        if not isinstance(path, str):
            raise self.fail(where, f"expected a field path string, got {path!r}")
        try:
            return field_type(typename, path)
        except KeyError as exc:
            raise self.fail(where, str(exc.args[0])) from None

    def port_type(self, port: str, typename: Any, ports: dict[str, str] | None, where: str) -> str:
        if not isinstance(typename, str) or not msgs.known(typename):
            raise self.fail(f"{where}.type", f"unknown message type {typename!r}")
        if ports is not None:
            if port not in ports:
                raise self.fail(where, f"the driver has no port {port!r} (ports: {sorted(ports)})")
            if ports[port] != typename:
                raise self.fail(f"{where}.type", f"port {port!r} carries {ports[port]}, not {typename}")
        return typename


def _load_yaml(path: Path) -> dict:
    if not path.is_file():
        raise CanConfigError(f"{path}: mapping file not found")
    try:
        data = yaml.load(path.read_text(), Loader=yaml.CSafeLoader)  # libyaml: ~6x faster than safe_load
    except yaml.YAMLError as exc:
        raise CanConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise CanConfigError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def _diagonal(c: _Checker, ftype: FieldType, value: dict, where: str) -> list[float]:
    """A square fixed-size array (a covariance) from its diagonal."""
    if not ftype.array or not ftype.length or round(math.sqrt(ftype.length)) ** 2 != ftype.length:
        raise c.fail(where, "'diagonal' needs a square fixed-size array field")
    n = round(math.sqrt(ftype.length))
    diag = value["diagonal"]
    if not isinstance(diag, list) or len(diag) != n:
        raise c.fail(f"{where}.diagonal", f"needs {n} numbers, got {diag!r}")
    return [c.number(diag[i // n], where) if i % (n + 1) == 0 else 0.0 for i in range(ftype.length)]


def _constants(c: _Checker, typename: str, raw: Any, where: str) -> dict[str, Any]:
    constants = {}
    for path, value in c.any_keys(raw, where).items():
        ftype = c.field(typename, path, f"{where}.{path}")
        if isinstance(value, dict) and set(value) == {"diagonal"}:
            value = _diagonal(c, ftype, value, f"{where}.{path}")
        try:
            constants[path] = coerce(ftype, value)
        except (TypeError, ValueError) as exc:
            raise c.fail(f"{where}.{path}", f"cannot hold {value!r}: {exc}") from None
    return constants


def _fields(c: _Checker, typename: str, raw: Any, where: str) -> dict[str, tuple[FieldType, Any]]:
    fields: dict[str, tuple[FieldType, Source | tuple[Source, ...]]] = {}
    for path, value in c.any_keys(raw, where).items():
        fwhere = f"{where}.{path}"
        ftype = c.field(typename, path, fwhere)
        if ftype.base in ("string", "wstring"):
            raise c.fail(fwhere, "signals fill numeric fields; put strings under 'set'")
        if isinstance(value, list) != ftype.array:
            raise c.fail(fwhere, "an array field takes a list of sources, a scalar field one source")
        if ftype.array:
            if ftype.length is not None and len(value) != ftype.length:
                raise c.fail(fwhere, f"needs {ftype.length} sources, got {len(value)}")
            fields[path] = (ftype, tuple(c.source(v, f"{fwhere}[{i}]") for i, v in enumerate(value)))
        else:
            fields[path] = (ftype, c.source(value, fwhere))
    return fields


def _output(c: _Checker, port: str, raw: Any, ports: dict[str, str] | None) -> OutputSpec:
    where = f"outputs.{port}"
    keys = {"type", "trigger", "frame_id", "set", "fields", "dead_reckoning", "status"}
    spec = c.table(raw, where, keys, {"type", "trigger"})
    typename = c.port_type(port, spec["type"], ports, where)
    trigger = c.dbc_message(spec["trigger"], f"{where}.trigger").name
    constants = _constants(c, typename, spec.get("set", {}), f"{where}.set")
    fields = _fields(c, typename, spec.get("fields", {}), f"{where}.fields")
    dead = None
    if "dead_reckoning" in spec:
        dr = c.table(spec["dead_reckoning"], f"{where}.dead_reckoning", {"distance", "heading"},
                     {"distance", "heading"})
        if typename != ODOMETRY:
            raise c.fail(f"{where}.dead_reckoning", f"only {ODOMETRY} outputs integrate a pose")
        dead = (c.signal(dr["distance"], f"{where}.dead_reckoning.distance"),
                c.signal(dr["heading"], f"{where}.dead_reckoning.heading"))
        if dead[0].message != dead[1].message:
            raise c.fail(f"{where}.dead_reckoning", "distance and heading must come from one message")
    diagnostic = None
    if "status" in spec:
        if typename != DIAGNOSTIC_ARRAY:
            raise c.fail(f"{where}.status", f"'status' builds a {DIAGNOSTIC_ARRAY}")
        diagnostic = _diagnostic(c, spec["status"], f"{where}.status")
    elif typename == DIAGNOSTIC_ARRAY:
        raise c.fail(where, f"a {DIAGNOSTIC_ARRAY} output needs a 'status' block")
    return OutputSpec(port, typename, trigger, str(spec.get("frame_id", "")), constants, fields, dead, diagnostic)


def _diagnostic(c: _Checker, raw: Any, where: str) -> DiagnosticSpec:
    spec = c.table(raw, where, {"name", "hardware_id", "level", "values"}, {"name", "level", "values"})
    level = c.table(spec["level"], f"{where}.level", {"signal", "map"}, {"signal", "map"})
    ref = c.signal(level["signal"], f"{where}.level.signal")
    levels = {}
    for key, lvl in c.any_keys(level["map"], f"{where}.level.map").items():
        if lvl not in (0, 1, 2, 3):
            raise c.fail(f"{where}.level.map.{key}", f"level must be 0 OK, 1 WARN, 2 ERROR or 3 STALE, got {lvl!r}")
        levels[c.choice_value(ref, key, f"{where}.level.map.{key}")] = int(lvl)
    if not isinstance(spec["values"], list):
        raise c.fail(f"{where}.values", "expected a list of 'Message.Signal'")
    values = tuple(c.signal(v, f"{where}.values[{i}]") for i, v in enumerate(spec["values"]))
    return DiagnosticSpec(str(spec["name"]), str(spec.get("hardware_id", "")), ref, levels, values)


def _input(c: _Checker, port: str, raw: Any, ports: dict[str, str] | None,
           protected: set[str]) -> InputSpec:
    where = f"inputs.{port}"
    spec = c.table(raw, where, {"type", "message", "signals", "watchdog_s", "safe"}, {"type", "message", "signals"})
    typename = c.port_type(port, spec["type"], ports, where)
    message = c.dbc_message(spec["message"], f"{where}.message")
    signals = c.table(spec["signals"], f"{where}.signals", {s.name for s in message.signals})
    paths, constants = {}, {}
    for name, value in signals.items():
        if isinstance(value, str):
            ftype = c.field(typename, value, f"{where}.signals.{name}")
            if ftype.array or ftype.base in ("string", "wstring"):
                raise c.fail(f"{where}.signals.{name}", f"{value!r} is not a numeric scalar field")
            paths[name] = value
        else:
            constants[name] = c.number(value, f"{where}.signals.{name}")
    protection = set(c.protection_names) if message.name in protected else set()
    unmapped = {s.name for s in message.signals} - set(paths) - set(constants) - protection
    if unmapped:
        raise c.fail(f"{where}.signals", f"signals of {message.name} not mapped: {sorted(unmapped)}")
    watchdog = None
    safe = {}
    if "watchdog_s" in spec:
        watchdog = c.number(spec["watchdog_s"], f"{where}.watchdog_s")
        if watchdog <= 0:
            raise c.fail(f"{where}.watchdog_s", f"must be > 0, got {watchdog}")
        raw_safe = c.table(spec.get("safe"), f"{where}.safe", set(paths), set(paths))
        safe = {k: c.number(v, f"{where}.safe.{k}") for k, v in raw_safe.items()}
    elif "safe" in spec:
        raise c.fail(f"{where}.safe", "'safe' values need a 'watchdog_s'")
    return InputSpec(port, typename, message.name, paths, constants, watchdog, safe)


def load_mapping(path: str | Path, ports: dict[str, str] | None = None,
                 dbc_override: str | Path | None = None) -> Mapping:
    """Load a mapping YAML and its DBC; ``ports`` (name -> type) restricts the port names and types."""
    path = Path(path)
    data = _load_yaml(path)
    c = _Checker(path)
    c.table(data, "top level", {"dbc", "integrity", "outputs", "inputs"}, {"dbc"})
    if not dbc_override and not (isinstance(data["dbc"], str) and data["dbc"]):
        raise c.fail("dbc", f"expected a DBC file name, got {data['dbc']!r}")
    dbc_path = Path(dbc_override) if dbc_override else path.parent / data["dbc"]
    try:
        c.db, c.dbc_path = load_dbc(dbc_path), dbc_path
    except CanConfigError as exc:
        raise c.fail("dbc", str(exc)) from None
    protections: dict[str, FrameProtection] = {}
    if "integrity" in data:
        integ = c.table(data["integrity"], "integrity", {"algorithm", "counter", "checksum", "messages"},
                        {"algorithm", "counter", "checksum", "messages"})
        if integ["algorithm"] not in ALGORITHMS:
            raise c.fail("integrity.algorithm", f"unknown algorithm {integ['algorithm']!r} (known: {ALGORITHMS})")
        if not isinstance(integ["messages"], list):
            raise c.fail("integrity.messages", "expected a list of DBC message names")
        c.protection_names = (str(integ["counter"]), str(integ["checksum"]))
        for i, name in enumerate(integ["messages"]):
            message = c.dbc_message(name, f"integrity.messages[{i}]")
            try:
                protections[message.name] = FrameProtection(message, *c.protection_names)
            except ValueError as exc:
                raise c.fail(f"integrity.messages[{i}]", str(exc)) from None
    for section in ("outputs", "inputs"):
        if not isinstance(data.get(section) or {}, dict):
            raise c.fail(section, f"expected a mapping of ports, got {type(data[section]).__name__}")
    outputs = {port: _output(c, str(port), raw, ports) for port, raw in (data.get("outputs") or {}).items()}
    inputs = {port: _input(c, str(port), raw, ports, set(protections))
              for port, raw in (data.get("inputs") or {}).items()}
    if not outputs and not inputs:
        raise c.fail("top level", "the mapping has neither outputs nor inputs")
    tx = {spec.message for spec in inputs.values()}
    for spec in outputs.values():
        clash = spec.references() & tx
        if clash:
            raise c.fail(f"outputs.{spec.port}", f"reads {sorted(clash)}, which this driver sends")
    return Mapping(path, c.db, outputs, inputs, protections)
