"""geometry_msgs/msg/PointStamped on /vehicle/position: builders and parsers.

``header.frame_id`` = bridge id; ``point.x`` = distance of the axle past the bridge
entry joint in m (negative before the bridge, > bridge length after it); y = z = 0.
The stamp is on the IMU sample grid of the simulation clock (see :mod:`topics`).
Parsers take an rclpy message, a rosbags message or raw CDR bytes.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from cp_msgs_py import _cdr, stamps


class PositionSample(NamedTuple):
    stamp_ns: int
    x_m: float
    bridge_id: str


def build_position(stamp_ns: int, x_m: float, bridge_id: str):
    """An rclpy PointStamped for one position sample."""
    from geometry_msgs.msg import PointStamped
    msg = PointStamped()
    msg.header.frame_id = bridge_id
    stamps.set_stamp(msg.header, stamp_ns)
    msg.point.x = float(x_m)
    return msg


class PositionCdrWriter:
    """Fast serialiser of PointStamped CDR bytes (as rclpy serialises them, padding zeroed)."""

    def __init__(self, bridge_id: str):
        self.bridge_id = bridge_id
        frame_bytes, end = _cdr.encode_header_prefix(bridge_id)
        self._mid = frame_bytes + b'\x00' * (_cdr.align(end, 8) - end)
        self._stamp = struct.Struct('<iI')
        self._xyz = struct.Struct('<3d')

    def pack(self, stamp_ns: int, x_m: float) -> bytes:
        sec, nanosec = divmod(stamp_ns, stamps.NS_PER_S)
        return b''.join((_cdr.CDR_LE_HEADER, self._stamp.pack(sec, nanosec), self._mid,
                         self._xyz.pack(x_m, 0.0, 0.0)))


def _layout(buf) -> tuple[str, int, int, str, int]:
    """(byte order, sec, nanosec, frame_id, offset of point.x) of PointStamped CDR bytes."""
    order, max_align, sec, nanosec, frame_id, end = _cdr.read_header(buf)
    base = 4 + _cdr.align(end, max_align)
    if base + 24 > len(buf):
        raise ValueError(f'PointStamped CDR buffer too short ({len(buf)} bytes)')
    return order, sec, nanosec, frame_id, base


def parse_position_cdr(buf) -> PositionSample:
    order, sec, nanosec, frame_id, base = _layout(buf)
    (x,) = struct.unpack_from(order + 'd', buf, base)
    return PositionSample(sec * stamps.NS_PER_S + nanosec, x, frame_id)


def parse_position_run(bufs) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(stamps_ns, x_m, bridge_id) of raw PointStamped CDR messages that are laid out alike:
    the same length and the same bytes outside stamp and point (one frame_id, one byte
    order) - what a recorded position stream is. The same numbers as `parse_position_cdr`
    message by message, at ~1/20 of the time; None when the run is not alike (then parse
    them one by one, which names the bad one)."""
    if not bufs:
        return None
    try:
        order, _, _, bridge_id, base = _layout(bufs[0])
    except Exception:  # noqa: BLE001 - the caller's one-by-one path reports it
        return None
    size = len(bufs[0])
    if any(len(b) != size for b in bufs):
        return None
    rows = np.frombuffer(b''.join(bufs), dtype=np.uint8).reshape(len(bufs), size)
    fixed = np.r_[0:4, 12:base, base + 8:size]      # all but stamp and point.x
    if not (rows[:, fixed] == rows[0, fixed]).all():
        return None
    sec = rows[:, 4:8].copy().view(order + 'i4')[:, 0].astype(np.int64)
    nanosec = rows[:, 8:12].copy().view(order + 'u4')[:, 0].astype(np.int64)
    x = rows[:, base:base + 8].copy().view(order + 'f8')[:, 0].astype(float)
    return sec * stamps.NS_PER_S + nanosec, x, bridge_id


def parse_position(msg) -> PositionSample:
    """:class:`PositionSample` of an rclpy / rosbags PointStamped or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_position_cdr(msg)
    return PositionSample(stamps.stamp_to_ns(msg.header.stamp), float(msg.point.x),
                          str(msg.header.frame_id))
