"""Send times of periodic CAN frames."""

from __future__ import annotations


def next_due(due: int | None, now_ns: int, period_ns: int) -> int:
    """Next send time of a periodic frame: keeps the phase (due + period), resets after a missed period."""
    if due is None or due + period_ns <= now_ns:
        return now_ns + period_ns
    return due + period_ns
