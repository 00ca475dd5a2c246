"""sensor_msgs/msg/NavSatFix on vehicle/fix: builders and parsers (contract v2).

A real vehicle knows where it is from a GNSS receiver (1-20 Hz, metres of error), not from a
distance past the joint; a bridge registry turns the fixes into the along-bridge distance
(cp_estimator). ``status.status`` follows sensor_msgs (-1 no fix, 0 fix, 1 SBAS, 2 GBAS);
``position_covariance_type`` 2 = diagonal known. Parsers take an rclpy message, a rosbags
message or raw CDR bytes (read at computed offsets, no full deserialisation).
"""
from __future__ import annotations

import struct
from typing import NamedTuple

from cp_msgs_py import _cdr, stamps

STATUS_NO_FIX, STATUS_FIX = -1, 0
SERVICE_GPS = 1
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2


class FixSample(NamedTuple):
    stamp_ns: int
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    status: int
    horizontal_variance_m2: float   # position_covariance[0] (east), nan if unknown
    frame_id: str


def build_fix(stamp_ns: int, lat_deg: float, lon_deg: float, alt_m: float = 0.0,
              frame_id: str = 'vehicle_gnss', horizontal_std_m: float | None = None,
              status: int = STATUS_FIX):
    """An rclpy NavSatFix."""
    from sensor_msgs.msg import NavSatFix, NavSatStatus
    msg = NavSatFix()
    msg.header.frame_id = frame_id
    stamps.set_stamp(msg.header, stamp_ns)
    msg.status = NavSatStatus(status=status, service=SERVICE_GPS)
    msg.latitude, msg.longitude, msg.altitude = float(lat_deg), float(lon_deg), float(alt_m)
    cov, kind = _covariance(horizontal_std_m)
    msg.position_covariance = cov
    msg.position_covariance_type = kind
    return msg


def _covariance(horizontal_std_m):
    if horizontal_std_m is None:
        return [0.0] * 9, 0
    v = float(horizontal_std_m) ** 2
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, 4.0 * v], COVARIANCE_TYPE_DIAGONAL_KNOWN


class FixCdrWriter:
    """Fast serialiser of NavSatFix CDR bytes (rclpy's layout, padding zeroed)."""

    def __init__(self, frame_id: str = 'vehicle_gnss', horizontal_std_m: float | None = None):
        frame_bytes, end = _cdr.encode_header_prefix(frame_id)
        self._head = _cdr.CDR_LE_HEADER
        self._frame = frame_bytes
        # status int8 at `end`, service uint16 at align(end+1, 2), then doubles at align 8
        status_at = end
        service_at = _cdr.align(status_at + 1, 2)
        lat_at = _cdr.align(service_at + 2, 8)
        self._pad_status = service_at - (status_at + 1)
        self._pad_lat = lat_at - (service_at + 2)
        cov, kind = _covariance(horizontal_std_m)
        self._tail = struct.pack('<9dB', *cov, kind)
        self._stamp = struct.Struct('<iI')

    def pack(self, stamp_ns: int, lat_deg: float, lon_deg: float, alt_m: float = 0.0,
             status: int = STATUS_FIX) -> bytes:
        sec, nanosec = divmod(stamp_ns, stamps.NS_PER_S)
        return b''.join((self._head, self._stamp.pack(sec, nanosec), self._frame,
                         struct.pack('<b', status), b'\x00' * self._pad_status,
                         struct.pack('<H', SERVICE_GPS), b'\x00' * self._pad_lat,
                         struct.pack('<3d', lat_deg, lon_deg, alt_m), self._tail))


def parse_fix_cdr(buf) -> FixSample:
    order, max_align, sec, nanosec, frame_id, end = _cdr.read_header(buf)
    status_at = 4 + end
    (status,) = struct.unpack_from(order + 'b', buf, status_at)
    service_at = 4 + _cdr.align(end + 1, 2)
    lat_at = 4 + _cdr.align(service_at - 4 + 2, min(8, max_align))
    if lat_at + 24 + 72 > len(buf):
        raise ValueError(f'NavSatFix CDR buffer too short ({len(buf)} bytes)')
    lat, lon, alt = struct.unpack_from(order + '3d', buf, lat_at)
    (var,) = struct.unpack_from(order + 'd', buf, lat_at + 24)
    (kind,) = struct.unpack_from(order + 'B', buf, lat_at + 24 + 72)
    return FixSample(sec * stamps.NS_PER_S + nanosec, lat, lon, alt, status,
                     var if kind else float('nan'), frame_id)


def parse_fix(msg) -> FixSample:
    """:class:`FixSample` of an rclpy / rosbags NavSatFix or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_fix_cdr(msg)
    kind = int(msg.position_covariance_type)
    return FixSample(stamps.stamp_to_ns(msg.header.stamp), float(msg.latitude), float(msg.longitude),
                     float(msg.altitude), int(msg.status.status),
                     float(msg.position_covariance[0]) if kind else float('nan'),
                     str(msg.header.frame_id))
