"""std_msgs/msg/Float64MultiArray on /sim/bridge_modes (latched): true bridge frequencies.

``data`` = natural frequencies in Hz, ascending; ``layout.dim[0]`` is labelled
``mode_hz`` with size = stride = number of modes. Parsers take an rclpy message, a
rosbags message or raw CDR bytes.
"""
from __future__ import annotations

from cp_msgs_py import _cdr, topics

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
        msg = _cdr.deserialize(msg, topics.BRIDGE_MODES_TYPE)
    return [float(v) for v in msg.data]
