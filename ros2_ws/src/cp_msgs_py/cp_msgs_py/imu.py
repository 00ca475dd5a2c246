"""sensor_msgs/msg/Imu for the body and axle accelerometers: builders and parsers.

Conventions (DESIGN.md contract, REP-145):

* ``linear_acceleration`` is the specific force *including gravity*: a sensor at rest
  reads ``+STANDARD_GRAVITY`` on z (REP-103, z up). The simulator's accelerations
  exclude gravity; :func:`build_imu` and :class:`ImuCdrWriter` take the measured
  *dynamic* z acceleration plus ``gravity_mps2`` (default ``STANDARD_GRAVITY``).
  The parsers return the field as sent (incl. gravity); subtract
  ``STANDARD_GRAVITY`` yourself to get the dynamic acceleration.
* A level mount reads the vertical on z (x and y then carry only noise or 0). A real mount is
  tilted: the estimator takes the whole ``linear_acceleration`` vector (:func:`imu_stamp_xyz_cdr`)
  and projects it on the gravity direction it estimates before the bridge.
* Orientation and angular velocity are not provided: ``orientation_covariance[0]`` and
  ``angular_velocity_covariance[0]`` are -1.
* ``linear_acceleration_covariance`` is all zeros ("unknown") unless the noise variance
  of z is known, then only element [8] (zz) carries it.
* The header stamp is the sample time on the simulation clock, identical for the body
  and axle samples of the same instant (see :mod:`cp_msgs_py.topics`).

Parsers accept three inputs alike: an rclpy message, raw CDR bytes (as a ``raw=True``
subscription or a bag delivers them; read at computed offsets, no full
deserialisation) and a rosbags-deserialised message.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from cp_msgs_py import _cdr, stamps, topics

# Body layout after the Header (offsets relative to the first 8-aligned byte after it):
# orientation 4 d (0), orientation_covariance 9 d (32), angular_velocity 3 d (104),
# angular_velocity_covariance 9 d (128), linear_acceleration 3 d (200),
# linear_acceleration_covariance 9 d (224), end (296).
_LIN_ACC = 200
_BODY_AFTER_HEADER = 296


class ImuSample(NamedTuple):
    """One parsed IMU sample; accelerations in m/s^2 as sent (z incl. gravity)."""

    stamp_ns: int
    acc_x_mps2: float
    acc_y_mps2: float
    acc_z_mps2: float
    frame_id: str


def _covariances(acc_z_variance):
    orientation_cov = [-1.0] + [0.0] * 8
    angular_velocity_cov = [-1.0] + [0.0] * 8
    acc_cov = [0.0] * 9
    if acc_z_variance is not None:
        acc_cov[8] = float(acc_z_variance)
    return orientation_cov, angular_velocity_cov, acc_cov


def build_imu(stamp_ns: int, acc_z_dynamic_mps2: float, frame_id: str,
              acc_z_variance: float | None = None,
              gravity_mps2: float = topics.STANDARD_GRAVITY):
    """An rclpy Imu for one sample.

    :param stamp_ns: sample time, integer ns on the sim clock.
    :param acc_z_dynamic_mps2: measured vertical acceleration *without* gravity.
    :param acc_z_variance: noise variance of z in (m/s^2)^2, None if unknown.
    """
    from sensor_msgs.msg import Imu
    msg = Imu()
    msg.header.frame_id = frame_id
    stamps.set_stamp(msg.header, stamp_ns)
    o_cov, w_cov, a_cov = _covariances(acc_z_variance)
    msg.orientation_covariance = o_cov
    msg.angular_velocity_covariance = w_cov
    msg.linear_acceleration_covariance = a_cov
    msg.linear_acceleration.z = float(acc_z_dynamic_mps2) + gravity_mps2
    return msg


class ImuCdrWriter:
    """Fast serialiser: raw CDR bytes of an Imu, for ``Publisher.publish(bytes)``.

    The bytes equal what rclpy serialises for the equivalent :func:`build_imu`
    message except for alignment padding (which Fast CDR leaves uninitialised; we
    write zeros) - checked in tests/test_contract.py. Only the stamp and z change
    between samples, so everything else is precomputed (~0.3 us per sample against
    ~7 us to fill and serialise an rclpy message, plus the publish call's own cost).
    """

    def __init__(self, frame_id: str, acc_z_variance: float | None = None,
                 gravity_mps2: float = topics.STANDARD_GRAVITY):
        self.frame_id = frame_id
        self.gravity_mps2 = gravity_mps2
        frame_bytes, end = _cdr.encode_header_prefix(frame_id)
        pad = _cdr.align(end, 8) - end
        o_cov, w_cov, a_cov = _covariances(acc_z_variance)
        self._head = _cdr.CDR_LE_HEADER
        # frame_id, padding, orientation (0,0,0,1), covariances, angular velocity 0,
        # then linear_acceleration x, y (0) and z goes between _mid and _tail.
        self._mid = (frame_bytes + b'\x00' * pad
                     + struct.pack('<4d', 0.0, 0.0, 0.0, 1.0)
                     + struct.pack('<9d', *o_cov)
                     + struct.pack('<3d', 0.0, 0.0, 0.0)
                     + struct.pack('<9d', *w_cov)
                     + struct.pack('<2d', 0.0, 0.0))
        self._tail = struct.pack('<9d', *a_cov)
        self._mid_xy = self._mid[:-16]       # the same bytes without x, y
        self._stamp = struct.Struct('<iI')
        self._z = struct.Struct('<d')
        self._xyz = struct.Struct('<3d')

    def pack(self, stamp_ns: int, acc_z_dynamic_mps2: float) -> bytes:
        """CDR bytes of one sample (z given *without* gravity, like build_imu)."""
        sec, nanosec = divmod(stamp_ns, stamps.NS_PER_S)
        return b''.join((self._head, self._stamp.pack(sec, nanosec), self._mid,
                         self._z.pack(acc_z_dynamic_mps2 + self.gravity_mps2),
                         self._tail))

    def pack_vector(self, stamp_ns: int, fx_mps2: float, fy_mps2: float, fz_mps2: float) -> bytes:
        """CDR bytes of one sample with the whole specific-force vector AS SENT (gravity
        included, in the sensor's own axes: a tilted mount)."""
        sec, nanosec = divmod(stamp_ns, stamps.NS_PER_S)
        return b''.join((self._head, self._stamp.pack(sec, nanosec), self._mid_xy,
                         self._xyz.pack(fx_mps2, fy_mps2, fz_mps2), self._tail))


def imu_stamp_z_cdr(buf) -> tuple[int, float]:
    """(stamp_ns, linear_acceleration.z) straight from Imu CDR bytes. The fast path."""
    order, max_align = _cdr.encapsulation(buf)
    sec, nanosec, n = struct.unpack_from(order + 'iII', buf, 4)
    base = 4 + _cdr.align(12 + n, max_align)
    # with XCDR2 (align 4) the same fixed layout holds: all fields are 8-byte doubles
    (z,) = struct.unpack_from(order + 'd', buf, base + _LIN_ACC + 16)
    return sec * stamps.NS_PER_S + nanosec, z


def imu_stamp_xyz_cdr(buf) -> tuple[int, float, float, float]:
    """(stamp_ns, linear_acceleration x, y, z) straight from Imu CDR bytes (as sent, incl.
    gravity). The fast path for tilted mounts: one unpack of three doubles."""
    order, max_align = _cdr.encapsulation(buf)
    sec, nanosec, n = struct.unpack_from(order + 'iII', buf, 4)
    base = 4 + _cdr.align(12 + n, max_align)
    x, y, z = struct.unpack_from(order + '3d', buf, base + _LIN_ACC)
    return sec * stamps.NS_PER_S + nanosec, x, y, z


def parse_imu_cdr(buf) -> ImuSample:
    """:class:`ImuSample` from raw Imu CDR bytes (offsets computed from frame_id)."""
    order, max_align, sec, nanosec, frame_id, end = _cdr.read_header(buf)
    base = 4 + _cdr.align(end, max_align)
    if base + _BODY_AFTER_HEADER > len(buf):
        raise ValueError(f'Imu CDR buffer too short ({len(buf)} bytes)')
    x, y, z = struct.unpack_from(order + '3d', buf, base + _LIN_ACC)
    return ImuSample(sec * stamps.NS_PER_S + nanosec, x, y, z, frame_id)


def parse_imu(msg) -> ImuSample:
    """:class:`ImuSample` of an rclpy Imu, a rosbags Imu or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_imu_cdr(msg)
    a = msg.linear_acceleration
    return ImuSample(stamps.stamp_to_ns(msg.header.stamp), float(a.x), float(a.y),
                     float(a.z), str(msg.header.frame_id))


def imu_stamp_z(msg) -> tuple[int, float]:
    """(stamp_ns, linear_acceleration.z incl. gravity) of any of the three inputs."""
    if _cdr.is_raw(msg):
        return imu_stamp_z_cdr(msg)
    s = msg.header.stamp
    return int(s.sec) * stamps.NS_PER_S + int(s.nanosec), float(msg.linear_acceleration.z)


def imu_stamp_xyz(msg) -> tuple[int, float, float, float]:
    """(stamp_ns, x, y, z of linear_acceleration, as sent) of any of the three inputs."""
    if _cdr.is_raw(msg):
        return imu_stamp_xyz_cdr(msg)
    s, a = msg.header.stamp, msg.linear_acceleration
    return int(s.sec) * stamps.NS_PER_S + int(s.nanosec), float(a.x), float(a.y), float(a.z)


def imu_arrays(msgs, remove_gravity: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(stamps int64 ns, z float64 m/s^2) of a sequence of messages of any input kind.

    ``remove_gravity=True`` subtracts STANDARD_GRAVITY (gives the dynamic acceleration).
    """
    pairs = [imu_stamp_z(m) for m in msgs]
    t = np.fromiter((p[0] for p in pairs), dtype=np.int64, count=len(pairs))
    z = np.fromiter((p[1] for p in pairs), dtype=np.float64, count=len(pairs))
    if remove_gravity:
        z -= topics.STANDARD_GRAVITY
    return t, z
