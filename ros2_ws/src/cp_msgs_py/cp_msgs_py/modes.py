"""std_msgs/msg/Float64MultiArray on /sim/bridge_modes (latched): true bridge frequencies.

``data`` = natural frequencies in Hz, ascending; ``layout.dim[0]`` is labelled
``mode_hz`` with size = stride = number of modes. Parsers take an rclpy message, a
rosbags message or raw CDR bytes.
"""
from __future__ import annotations

import struct

from cp_msgs_py import _cdr

MODES_DIM_LABEL = 'mode_hz'


def build_bridge_modes(frequencies_hz):
    """Float64MultiArray of the bridge's natural frequencies (Hz)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    values = [float(f) for f in frequencies_hz]
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=MODES_DIM_LABEL, size=len(values),
                                          stride=len(values))]
    msg.layout.data_offset = 0
    msg.data = values
    return msg


def parse_bridge_modes(msg) -> list[float]:
    """Frequencies (Hz) from an rclpy / rosbags Float64MultiArray or raw CDR bytes."""
    if _cdr.is_raw(msg):
        return parse_bridge_modes_cdr(msg)
    return [float(v) for v in msg.data]


def parse_bridge_modes_cdr(buf) -> list[float]:
    """``data`` of a CDR Float64MultiArray, read directly: no rclpy or rosbags typestore
    (a replay's first /sim/bridge_modes message cost ~0.12 s of start-up through rosbags'
    Jazzy typestore, which imports the stores of every older distribution).

    Body: layout.dim (uint32 count; per dim a string label = uint32 length with its NUL,
    uint32 size, uint32 stride), layout.data_offset (uint32), data (uint32 count, then
    float64 aligned to 8 in CDR, 4 in XCDR2). ValueError on a truncated buffer.
    """
    order, max_align = _cdr.encapsulation(buf)
    u32 = struct.Struct(order + 'I')
    try:
        (n_dim,), off = u32.unpack_from(buf, 4), 4
        for _ in range(n_dim):
            (n_label,) = u32.unpack_from(buf, 4 + off)
            off = _cdr.align(off + 4 + n_label, 4) + 8          # label, then size and stride
        (n,) = u32.unpack_from(buf, 4 + off + 4)                # past data_offset
        off = _cdr.align(off + 8, min(8, max_align))
        values = struct.unpack_from(f"{order}{n}d", buf, 4 + off)
    except struct.error as exc:
        raise ValueError(f"malformed CDR Float64MultiArray: {exc}") from None
    return [float(v) for v in values]
