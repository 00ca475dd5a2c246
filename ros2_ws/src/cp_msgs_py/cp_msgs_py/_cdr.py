"""Private helpers for reading and writing CDR (the rmw wire format of ROS 2).

A serialised message is a 4-byte encapsulation header followed by the body; alignment is
relative to the start of the body. Plain CDR (XCDR1, what rmw_fastrtps sends in Jazzy)
aligns 8-byte primitives to 8; plain XCDR2 aligns them to 4. Both byte orders are read.
"""
from __future__ import annotations

import struct

_ENCAPSULATIONS = {  # encapsulation id -> (struct byte-order prefix, max alignment)
    0x0000: ('>', 8), 0x0001: ('<', 8),   # CDR_BE, CDR_LE
    0x0006: ('>', 4), 0x0007: ('<', 4),   # CDR2_BE, CDR2_LE (final types)
}
#: encapsulation header written by our serialisers: CDR_LE, options 0 (same as rmw_fastrtps).
CDR_LE_HEADER = b'\x00\x01\x00\x00'

RAW_TYPES = (bytes, bytearray, memoryview)


def is_raw(obj) -> bool:
    """True if obj is serialised bytes (as a ``raw=True`` subscription or a bag gives)."""
    return isinstance(obj, RAW_TYPES)


def encapsulation(buf) -> tuple[str, int]:
    """(byte order, max alignment) of a CDR buffer, ValueError if not plain CDR."""
    if len(buf) < 4:
        raise ValueError(f'CDR buffer too short ({len(buf)} bytes)')
    enc = (buf[0] << 8) | buf[1]
    try:
        return _ENCAPSULATIONS[enc]
    except KeyError:
        raise ValueError(f'unsupported CDR encapsulation 0x{enc:04x}') from None


def align(offset: int, n: int) -> int:
    """offset rounded up to a multiple of n."""
    return (offset + n - 1) // n * n


def read_header(buf) -> tuple[str, int, int, int, str, int]:
    """Parse a leading std_msgs/Header.

    Returns (byte order, max alignment, sec, nanosec, frame_id, body offset just past
    frame_id, relative to the start of the body).
    """
    order, max_align = encapsulation(buf)
    sec, nanosec, n = struct.unpack_from(order + 'iII', buf, 4)
    if n == 0 or 16 + n > len(buf):
        raise ValueError('malformed CDR header: bad frame_id length')
    frame_id = bytes(buf[16:16 + n - 1]).decode('utf-8')
    return order, max_align, sec, nanosec, frame_id, 12 + n


def encode_header_prefix(frame_id: str) -> tuple[bytes, int]:
    """CDR_LE bytes of the frame_id part of a Header (length + string + NUL).

    Returns (bytes, body offset after them). The stamp (8 bytes) goes before them.
    """
    raw = frame_id.encode('utf-8') + b'\x00'
    return struct.pack('<I', len(raw)) + raw, 12 + len(raw)


def deserialize(buf, type_name: str):
    """Full deserialisation of CDR bytes into an rclpy message."""
    from rclpy.serialization import deserialize_message
    from cp_msgs_py.topics import message_class
    return deserialize_message(bytes(buf), message_class(type_name))
