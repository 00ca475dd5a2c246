"""The recorder's ``geofence``: IMU messages into the bag only inside the bridge zones.

No ROS here: the recorder hands each message (topic index, log time, CDR bytes) to the
function ``Geofence.push_for(topic)`` gives it. Low-rate topics (position, fix, temperature,
results, modes, anything not an IMU) go straight to the bag. A vehicle's IMU topics (body,
axle, rear_*) go to the bag while that vehicle is in a zone, else into its rolling buffer of
the last ``buffer_s`` seconds (log time), which is flushed into the bag when a zone starts:
the samples that came before the fix that says "in zone" are not lost. The zone is decided by
``crossing.zones.ZoneGate`` (the product's map-matching, ``cp_msgs_py.geo.along_track_m``)
from each vehicle's own vehicle/fix or vehicle/position, whichever it sends; the defaults of
the margin and of buffer_s and why: crossing/zones.py.

The buffer is trimmed to buffer_s at each position/fix of the vehicle, and never holds more
than ``MAX_BUFFERED_PER_S`` x buffer_s messages (a vehicle whose fixes stopped).
"""
from __future__ import annotations

import collections
from typing import Callable, Dict, Optional

from cp_msgs_py import topics
from cp_msgs_py.navsat import parse_fix
from cp_msgs_py.position import parse_position

from cp_estimator.crossing.zones import ZoneGate

#: the buffer's bound in messages per second of buffer_s: 4 IMUs at 2 kHz, and some
MAX_BUFFERED_PER_S = 10_000
_IMU = frozenset(topics.IMU_STREAMS)


class _Vehicle:
    def __init__(self, sink_append, buffer_ns: int, maxlen: int):
        self.sink_append = sink_append
        self.buffer = collections.deque(maxlen=maxlen)
        self.buffer_ns = buffer_ns
        self.zone: Optional[str] = None
        self.target = [self.buffer.append]    # where this vehicle's IMU messages go now
        self.zones_started = 0

    def judge(self, log_ns: int, in_zone: bool) -> None:
        if self.zone is None:             # the buffer: the last buffer_s of log time
            old = log_ns - self.buffer_ns
            buf = self.buffer
            while buf and buf[0][1] < old:
                buf.popleft()
        if in_zone and self.zone is None:
            self.zone = 'in'
            self.zones_started += 1
            for item in self.buffer:          # the seconds before the fix that opened it
                self.sink_append(item)
            self.buffer.clear()
            self.target[0] = self.sink_append
        elif not in_zone and self.zone is not None:
            self.zone = None
            self.target[0] = self.buffer.append


class Geofence:
    """Per vehicle zone state and IMU buffer; ``push_for(topic)`` -> the message sink."""

    def __init__(self, gate: ZoneGate, sink_append: Callable, buffer_s: float = 5.0):
        if not buffer_s >= 0.0:
            raise ValueError(f'geofence_buffer_s={buffer_s!r}: must be >= 0 s')
        self.gate = gate
        self.sink_append = sink_append
        self.buffer_ns = int(buffer_s * 1e9)
        self.maxlen = max(int(MAX_BUFFERED_PER_S * buffer_s), 1)
        self.vehicles: Dict[str, _Vehicle] = {}
        self.dropped_problems = 0

    def vehicle(self, vehicle_id: str) -> _Vehicle:
        v = self.vehicles.get(vehicle_id)
        if v is None:
            v = self.vehicles[vehicle_id] = _Vehicle(self.sink_append, self.buffer_ns, self.maxlen)
        return v

    def push_for(self, topic: str) -> Callable:
        parsed = topics.parse_vehicle_topic(topic)
        if parsed is None:
            return self.sink_append
        vehicle_id, stream = parsed
        v = self.vehicle(vehicle_id)
        if stream in _IMU:
            target = v.target

            def push_imu(item):
                target[0](item)
            return push_imu
        if stream not in ('position', 'fix'):
            return self.sink_append
        judge = self._judge_position if stream == 'position' else self._judge_fix

        def push_low(item):
            self.sink_append(item)
            judge(v, item)
        return push_low

    def _judge_position(self, v: _Vehicle, item) -> None:
        try:
            p = parse_position(item[2])
        except Exception:  # noqa: BLE001 - a bad message is recorded, it decides nothing
            self.dropped_problems += 1
            return
        v.judge(item[1], bool(self.gate.at_positions(p.bridge_id, [p.x_m])[0]))

    def _judge_fix(self, v: _Vehicle, item) -> None:
        try:
            f = parse_fix(item[2])
        except Exception:  # noqa: BLE001
            self.dropped_problems += 1
            return
        if f.status < 0:
            return      # no solution: the zone stays as it was (an outage on the bridge)
        v.judge(item[1], bool(self.gate.at_fixes([f.latitude_deg], [f.longitude_deg])[0]))
