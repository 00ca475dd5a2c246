"""std_msgs/msg/Float64MultiArray on /sim/bridge_modes (latched): true bridge frequencies.

``data`` = natural frequencies in Hz, ascending; ``layout.dim[0]`` is labelled
``mode_hz`` with size = stride = number of modes. A route (bridge_pass ``route_file``) has
one message per bridge, its label ``mode_hz:<bridge id>`` (``MODES_DIM_LABEL`` + ``:`` + the
id, the vehicle/position frame_id), all latched (qos.BRIDGE_MODES_DEPTH); a single-bridge run
keeps the bare ``mode_hz`` (bridge id ''). Parsers take an rclpy message, a rosbags message
or raw CDR bytes; ``parse_bridge_modes_by_id`` gives (bridge id, frequencies).
"""
from __future__ import annotations

import struct

from cp_msgs_py import _cdr

MODES_DIM_LABEL = 'mode_hz'


def modes_label(bridge_id: str = '') -> str:
    """The dim label of a bridge's modes: ``mode_hz``, or ``mode_hz:<id>`` on a route."""
    return f'{MODES_DIM_LABEL}:{bridge_id}' if bridge_id else MODES_DIM_LABEL


def bridge_id_of_label(label: str) -> str:
    """The bridge id a dim label names ('' for the bare ``mode_hz`` of a single bridge)."""
    head, sep, tail = label.partition(':')
    return tail if sep and head == MODES_DIM_LABEL else ''


def build_bridge_modes(frequencies_hz, bridge_id: str = ''):
    """Float64MultiArray of a bridge's natural frequencies (Hz); ``bridge_id`` labels them
    (a route's bridges; '' = the single bridge of a run, the bare label)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    values = [float(f) for f in frequencies_hz]
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=modes_label(bridge_id), size=len(values),
                                          stride=len(values))]
    msg.layout.data_offset = 0
    msg.data = values
    return msg


def parse_bridge_modes(msg) -> list[float]:
    """Frequencies (Hz) from an rclpy / rosbags Float64MultiArray or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_bridge_modes_cdr(msg)
    return [float(v) for v in msg.data]


def parse_bridge_modes_by_id(msg) -> tuple[str, list[float]]:
    """(bridge id, frequencies in Hz) of a message (id '' for a single bridge's)."""
    if _cdr.is_raw(msg):
        return _parse_cdr(msg)
    dims = msg.layout.dim
    label = dims[0].label if len(dims) else ''
    return bridge_id_of_label(label), [float(v) for v in msg.data]


def parse_bridge_modes_cdr(buf) -> list[float]:
    """``data`` of a CDR Float64MultiArray (``_parse_cdr``)."""
    return _parse_cdr(buf)[1]


def _parse_cdr(buf) -> tuple[str, list[float]]:
    """(bridge id of the label, ``data``) of a CDR Float64MultiArray, read directly: no rclpy
    or rosbags typestore (a replay's first /sim/bridge_modes message cost ~0.12 s of start-up
    through rosbags' Jazzy typestore, which imports the stores of every older distribution).

    Body: layout.dim (uint32 count; per dim a string label = uint32 length with its NUL,
    uint32 size, uint32 stride), layout.data_offset (uint32), data (uint32 count, then
    float64 aligned to 8 in CDR, 4 in XCDR2); the id is the first dim's label's
    (``bridge_id_of_label``). ValueError on a truncated buffer.
    """
    order, max_align = _cdr.encapsulation(buf)
    u32 = struct.Struct(order + 'I')
    label = ''
    try:
        (n_dim,), off = u32.unpack_from(buf, 4), 4
        for i in range(n_dim):
            (n_label,) = u32.unpack_from(buf, 4 + off)
            if i == 0 and n_label > 1:   # the string's bytes include its NUL
                label = bytes(buf[8 + off:8 + off + n_label - 1]).decode('utf-8', 'replace')
            off = _cdr.align(off + 4 + n_label, 4) + 8          # label, then size and stride
        (n,) = u32.unpack_from(buf, 4 + off + 4)                # past data_offset
        off = _cdr.align(off + 8, min(8, max_align))
        values = struct.unpack_from(f"{order}{n}d", buf, 4 + off)
    except struct.error as exc:
        raise ValueError(f"malformed CDR Float64MultiArray: {exc}") from None
    return bridge_id_of_label(label), [float(v) for v in values]
