"""Header stamps <-> integer nanoseconds (see the clock convention in :mod:`topics`).

Works for rclpy ``builtin_interfaces.msg.Time`` and rosbags' deserialised Time alike
(both have ``sec`` and ``nanosec``).
"""
from __future__ import annotations

NS_PER_S = 1_000_000_000


def ns_to_stamp(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative or negative integer ns time (nanosec in [0, 1e9))."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return sec, nanosec


def stamp_to_ns(stamp) -> int:
    """Integer ns of a Time-like object with ``sec`` and ``nanosec``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(header, stamp_ns: int) -> None:
    """Write an integer ns time into ``header.stamp`` (rclpy message)."""
    header.stamp.sec, header.stamp.nanosec = ns_to_stamp(stamp_ns)


def ns_to_s(stamp_ns: int) -> float:
    """Seconds (float) of an integer ns time."""
    return stamp_ns / NS_PER_S


def s_to_ns(t_s: float) -> int:
    """Integer ns of a time in seconds, rounded to the nearest ns."""
    return int(round(t_s * NS_PER_S))
