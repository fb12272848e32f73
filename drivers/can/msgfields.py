"""Dotted field paths into ROS 2 message types: type resolution at load time, typed get/set at run time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from agrigraph import msgs

_NUMERIC = {
    "float32": np.float32, "float64": np.float64, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "byte": np.uint8, "char": np.uint8, "bool": np.bool_,
}
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4


@dataclass(frozen=True)
class FieldType:
    """The leaf type of a path: ``base`` ROS type, ``array`` or scalar, ``length`` for fixed arrays."""

    base: str
    array: bool = False
    length: int | None = None


def field_type(typename: str, path: str) -> FieldType:
    """Resolve ``a.b.c`` in ``typename``; raises KeyError naming the first missing part."""
    current = typename
    parts = path.split(".")
    for i, part in enumerate(parts):
        fields = dict(msgs.typestore.fielddefs[current][1])
        if part not in fields:
            raise KeyError(f"{current} has no field {part!r} (fields: {sorted(fields)})")
        kind, detail = fields[part]
        kind = int(kind)
        last = i == len(parts) - 1
        if kind == _NAME:
            if last:
                raise KeyError(f"{path!r} is a {detail} message, not a value field")
            current = detail
        elif last and kind == _BASE:
            return FieldType(detail[0])
        elif last and kind in (_ARRAY, _SEQUENCE) and int(detail[0][0]) == _BASE:
            return FieldType(detail[0][1][0], array=True, length=detail[1] if kind == _ARRAY else None)
        else:
            raise KeyError(f"{path!r}: {part!r} is not a plain value or array of values")
    raise KeyError(f"empty field path in {typename}")


def coerce(ftype: FieldType, value: Any) -> Any:
    """Convert a value to what the field holds (float, int, bool, str, numpy array, list of str)."""
    if ftype.array:
        if ftype.base in ("string", "wstring"):
            return [str(v) for v in value]
        out = np.asarray(value, dtype=_NUMERIC[ftype.base])
        if ftype.length is not None and out.shape != (ftype.length,):
            raise ValueError(f"needs {ftype.length} values, got {out.size}")
        return out
    if ftype.base in ("string", "wstring"):
        return str(value)
    if ftype.base == "bool":
        return bool(value)
    if ftype.base in ("float32", "float64"):
        return float(value)
    return round(float(value))


def get_path(message: Any, path: str) -> Any:
    """The value at a dotted path."""
    for part in path.split("."):
        message = getattr(message, part)
    return message


def set_path(message: Any, path: str, value: Any) -> None:
    """Set the value at a dotted path (the path was resolved with ``field_type`` at load time)."""
    *parents, leaf = path.split(".")
    for part in parents:
        message = getattr(message, part)
    setattr(message, leaf, value)
