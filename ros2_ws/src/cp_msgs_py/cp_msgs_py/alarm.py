"""/cp/alarm_command: an operator's command on a bridge alarm (std_msgs/msg/String, JSON).

    {"bridge_id": "sim_bridge", "action": "acknowledge"}      (or "action": "clear")

``parse_alarm_command`` takes an rclpy / rosbags String, raw CDR bytes or the JSON text and
returns (bridge_id, action), or raises a one-line ValueError that says what is wrong. What the
action does (and whether the bridge's alarm allows it) is the estimator's
(cp_estimator.fusion.alarm).
"""
from __future__ import annotations

import json
import struct

from cp_msgs_py import _cdr

ACTIONS = ('acknowledge', 'clear')


def build_alarm_command(bridge_id: str, action: str):
    """An rclpy String carrying the command's JSON."""
    from std_msgs.msg import String
    return String(data=json.dumps({'bridge_id': bridge_id, 'action': action}))


def _text(msg) -> str:
    if isinstance(msg, str):
        return msg
    if _cdr.is_raw(msg):
        order, _ = _cdr.encapsulation(msg)
        if len(msg) < 8:
            raise ValueError(f'alarm command: CDR buffer too short ({len(msg)} bytes)')
        (n,) = struct.unpack_from(order + 'I', msg, 4)
        if n == 0 or 8 + n > len(msg):
            raise ValueError('alarm command: malformed CDR string')
        return bytes(msg[8:8 + n - 1]).decode('utf-8', 'replace')
    return str(msg.data)


def parse_alarm_command(msg) -> tuple[str, str]:
    """(bridge_id, action) of a command; ValueError (one line) for a bad one."""
    text = _text(msg)
    try:
        data = json.loads(text)
    except ValueError:
        raise ValueError(f'alarm command {text[:80]!r}: not JSON (expected '
                         '{"bridge_id": ..., "action": "acknowledge" | "clear"})') from None
    if not isinstance(data, dict):
        raise ValueError(f'alarm command {text[:80]!r}: expected a JSON object with bridge_id and action')
    bridge_id, action = data.get('bridge_id'), data.get('action')
    if not isinstance(bridge_id, str) or not bridge_id:
        raise ValueError(f'alarm command {text[:80]!r}: "bridge_id" must be a non-empty string')
    if action not in ACTIONS:
        raise ValueError(f'alarm command {text[:80]!r}: "action" must be one of {", ".join(ACTIONS)}')
    return bridge_id, action
