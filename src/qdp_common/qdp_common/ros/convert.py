"""Conversions shared by every node: sim time in integer nanoseconds <-> builtin_interfaces/Time, and the error
every converter raises on a message that breaks the graph's contract."""

from __future__ import annotations

from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000
WORLD_FRAME = "world"
"""The frame of every pose and point in the graph: the robot's base, z up, the table top at z = 0."""


class MessageError(ValueError):
    """A message that does not fit the graph's contract; the text says what is wrong."""


def time_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time of `ns` nanoseconds."""
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def ns_from_time(stamp: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time (exact: lockstep compares stamps for equality)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)
