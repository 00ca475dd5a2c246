"""The columnar fast path under `bag_io`: a chunk's messages as numpy columns, IMU rows parsed
vectorised (stamp and the linear_acceleration vector), the rest left as CDR bytes.

`Bag.columns` (bag_io) builds `MessageColumns` blocks with these; replay feeds them to the
segmenter in batches. Offsets are cp_msgs_py.imu's fixed Imu layout.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from cp_msgs_py import imu as _imu
from cp_msgs_py.imu import imu_stamp_xyz_cdr

from cp_estimator.bags.mcap_scan import _at

# offset of linear_acceleration (x; y, z follow) after the Header's 8-aligned end
_IMU_LIN_ACC = _imu._LIN_ACC
_IMU_LIN_ACC_Z = _imu._LIN_ACC + 16


def imu_stamp_xyz_columns(data, starts: np.ndarray, lengths: np.ndarray):
    """Vectorised ``imu_stamp_xyz_cdr`` of Imu messages at ``data[start:start + length]``.

    Returns (stamp_ns int64, xyz float64 (n, 3), ok bool); rows that are not plain
    little-endian CDR with room for the fields (``ok`` False) are left for the per-message
    parser. The three components are one gather of 3 x n doubles: reading the vector instead
    of z costs little next to the row bookkeeping (bench/bench_replay.py).
    """
    n = starts.size
    stamp = np.zeros(n, np.int64)
    xyz = np.full((n, 3), np.nan)
    ok = lengths >= 16
    rows = np.flatnonzero(ok)
    if not rows.size:
        return stamp, xyz, ok
    s = starts[rows]
    good = _at(data, '>u2')[s] == 0x0001          # CDR_LE (8-byte alignment)
    frame_len = _at(data, '<u4')[s + 12].astype(np.int64)
    x_off = 4 + (12 + frame_len + 7) // 8 * 8 + _IMU_LIN_ACC
    good &= x_off + 24 <= lengths[rows]
    ok[rows] = good
    rows, s, x_off = rows[good], s[good], x_off[good]
    sec = _at(data, '<i4')[s + 4].astype(np.int64)
    stamp[rows] = sec * 1_000_000_000 + _at(data, '<u4')[s + 8].astype(np.int64)
    at = s + x_off
    f8 = _at(data, '<f8')            # element i = the double at byte offset i
    xyz[rows, 0] = f8[at]
    xyz[rows, 1] = f8[at + 8]
    xyz[rows, 2] = f8[at + 16]
    return stamp, xyz, ok


def imu_stamp_z_columns(data, starts: np.ndarray, lengths: np.ndarray):
    """Vectorised ``imu_stamp_z_cdr`` of Imu messages at ``data[start:start + length]``.

    Returns (stamp_ns int64, z float64, ok bool); rows that are not plain little-endian
    CDR with room for the fields (``ok`` False) are left for the per-message parser.
    """
    n = starts.size
    stamp = np.zeros(n, np.int64)
    z = np.full(n, np.nan)
    ok = lengths >= 16
    rows = np.flatnonzero(ok)
    if not rows.size:
        return stamp, z, ok
    s = starts[rows]
    good = _at(data, '>u2')[s] == 0x0001          # CDR_LE (8-byte alignment)
    frame_len = _at(data, '<u4')[s + 12].astype(np.int64)
    z_off = 4 + (12 + frame_len + 7) // 8 * 8 + _IMU_LIN_ACC_Z
    good &= z_off + 8 <= lengths[rows]
    ok[rows] = good
    rows, s, z_off = rows[good], s[good], z_off[good]
    sec = _at(data, '<i4')[s + 4].astype(np.int64)
    stamp[rows] = sec * 1_000_000_000 + _at(data, '<u4')[s + 8].astype(np.int64)
    z[rows] = _at(data, '<f8')[s + z_off]
    return stamp, z, ok


class MessageColumns(NamedTuple):
    """A block of messages as columns, rows in :meth:`Bag.messages` order.

    ``topic`` indexes ``topics``. IMU rows with ``parsed`` True carry ``stamp_ns`` and
    ``z`` (linear_acceleration.z as sent, what ``imu_stamp_z_cdr`` gives) and ``xyz``
    (the whole vector, (n, 3); ``z`` is its last column) and no data; every other row (other
    topics, IMU messages the vectorised parser left alone) carries its CDR bytes in ``data``.
    """

    topics: tuple
    topic: np.ndarray          # int64 index into topics
    log_time_ns: np.ndarray    # uint64 (as in the MCAP)
    stamp_ns: np.ndarray       # int64 (parsed rows)
    z: np.ndarray              # float64 (parsed rows)
    parsed: np.ndarray         # bool
    data: np.ndarray           # object: bytes, or None for parsed rows
    xyz: np.ndarray = None     # float64 (n, 3) (parsed rows)

    @property
    def rows(self) -> int:
        """Messages in the block."""
        return int(self.topic.size)


def _object_array(items: list) -> np.ndarray:
    out = np.empty(len(items), object)
    out[:] = items
    return out


def _columns_of(topic, log_times, fidx, offsets, imu, parse_imu, raw_of):
    """Column dict of one source's rows (in its order): IMU rows parsed, others as bytes."""
    n = topic.size
    stamp = np.zeros(n, np.int64)
    xyz = np.full((n, 3), np.nan)
    parsed = np.zeros(n, bool)
    data = np.empty(n, object)
    is_imu = np.isin(topic, list(imu)) if imu else np.zeros(n, bool)
    rows = np.flatnonzero(is_imu)
    if rows.size:
        s, v, ok = parse_imu(rows)
        stamp[rows], xyz[rows], parsed[rows] = s, v, ok
        odd = rows[~ok]
        for i, raw in zip(odd.tolist(), raw_of(odd)):   # irregular: the per-message parser
            try:
                stamp[i], xyz[i, 0], xyz[i, 1], xyz[i, 2] = imu_stamp_xyz_cdr(raw)
                parsed[i] = True
            except (struct.error, ValueError, OverflowError):
                data[i] = raw
    rows = np.flatnonzero(~is_imu)
    if rows.size:
        data[rows] = raw_of(rows)
    return {'lt': log_times, 'fidx': np.full(n, fidx, np.int64), 'off': offsets,
            'topic': topic, 'stamp': stamp, 'xyz': xyz, 'parsed': parsed, 'data': data}


_COLS = ('lt', 'fidx', 'off', 'topic', 'stamp', 'xyz', 'parsed', 'data')


def _split_before(parts, start, fidx):
    """(rows with merge key < (start, fidx, -1) sorted by key or None, the other rows)."""
    parts = [p for p in parts if p['lt'].size]
    if not parts:
        return None, []
    cat = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts])
                                            for k in _COLS}
    lt = cat['lt']
    if start is None:
        before = np.ones(lt.size, bool)
    else:
        before = (lt < start) | ((lt == start) & (cat['fidx'] < fidx))
    if not before.any():
        return None, [cat]
    if before.all():
        taken, rest = cat, []
    else:
        taken = {k: v[before] for k, v in cat.items()}
        rest = [{k: v[~before] for k, v in cat.items()}]
    order = np.lexsort((taken['off'], taken['fidx'], taken['lt']))
    if not (order[1:] > order[:-1]).all():
        taken = {k: v[order] for k, v in taken.items()}
    return taken, rest


def _as_columns(names, d):
    xyz = d['xyz']
    return MessageColumns(names, d['topic'], d['lt'], d['stamp'], xyz[:, 2], d['parsed'], d['data'], xyz)
