"""sensor_msgs/msg/Temperature on vehicle/temperature: builders and parsers (contract v3).

The ambient air temperature at the vehicle, deg C (``temperature``), with its ``variance``
(0 = unknown, as sensor_msgs has it). Any rate: the estimator takes the readings of each
crossing (cp_estimator.crossing.temperature). Parsers take an rclpy message, a rosbags
message or raw CDR bytes (read at computed offsets, no full deserialisation).
"""
from __future__ import annotations

import struct
from typing import NamedTuple

from cp_msgs_py import _cdr, stamps


class TemperatureSample(NamedTuple):
    stamp_ns: int
    temperature_c: float
    variance_c2: float
    frame_id: str


def build_temperature(stamp_ns: int, temperature_c: float, frame_id: str = 'vehicle_thermometer',
                      variance_c2: float = 0.0):
    """An rclpy Temperature."""
    from sensor_msgs.msg import Temperature
    msg = Temperature()
    msg.header.frame_id = frame_id
    stamps.set_stamp(msg.header, stamp_ns)
    msg.temperature, msg.variance = float(temperature_c), float(variance_c2)
    return msg


class TemperatureCdrWriter:
    """Fast serialiser of Temperature CDR bytes (rclpy's layout, padding zeroed)."""

    def __init__(self, frame_id: str = 'vehicle_thermometer'):
        frame_bytes, end = _cdr.encode_header_prefix(frame_id)
        self._mid = frame_bytes + b'\x00' * (_cdr.align(end, 8) - end)
        self._stamp = struct.Struct('<iI')

    def pack(self, stamp_ns: int, temperature_c: float, variance_c2: float = 0.0) -> bytes:
        sec, nanosec = divmod(stamp_ns, stamps.NS_PER_S)
        return b''.join((_cdr.CDR_LE_HEADER, self._stamp.pack(sec, nanosec), self._mid,
                         struct.pack('<2d', temperature_c, variance_c2)))


def parse_temperature_cdr(buf) -> TemperatureSample:
    order, max_align, sec, nanosec, frame_id, end = _cdr.read_header(buf)
    at = 4 + _cdr.align(end, max_align)
    if at + 16 > len(buf):
        raise ValueError(f'Temperature CDR buffer too short ({len(buf)} bytes)')
    value, variance = struct.unpack_from(order + '2d', buf, at)
    return TemperatureSample(sec * stamps.NS_PER_S + nanosec, value, variance, frame_id)


def parse_temperature(msg) -> TemperatureSample:
    """:class:`TemperatureSample` of an rclpy / rosbags Temperature or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_temperature_cdr(msg)
    return TemperatureSample(stamps.stamp_to_ns(msg.header.stamp), float(msg.temperature),
                             float(msg.variance), str(msg.header.frame_id))
