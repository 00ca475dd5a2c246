"""One `CrossingSegmenter` per vehicle (a ROS namespace), fed by the live node and by replay alike.

A vehicle's topics are cp_msgs_py.topics.vehicle_topic(stream, vehicle_id): body/axle (and
rear_body/rear_axle of a two-axle vehicle) IMUs, vehicle/position, or vehicle/fix with a bridge
registry (gnss.FixTracker turns the fixes into position samples; a vehicle that publishes
vehicle/position has its fixes ignored from then on). `Fleet.route(topic)` gives
(vehicle, stream) for a topic, creating the vehicle on first sight; segments come back tagged
with their vehicle_id.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, Dict, List, Optional, Tuple

from cp_msgs_py import topics

from cp_estimator.crossing.gnss import FixTracker
from cp_estimator.crossing.segmentation import CrossingSegment, CrossingSegmenter, SegmenterConfig


class StreamClock:
    """When each stream of each vehicle was last received, for the segmenters' silence rule
    (`CrossingSegmenter` silence_s; `Fleet(silence=clock.silence_of)`). The live node's clock is
    time.monotonic(); replay's is the bag's log time (when the recorder received each message), so
    a topic the recorder got late is late in replay too, not stopped.

    `now()` and the times in `of(vehicle_id)` share one unit, `unit_s` seconds (replay keeps the
    integer log nanoseconds: unit_s=1e-9, no rounding). Whoever receives a message writes its time
    into `of(vehicle_id)[stream]` directly: a plain dict, as the IMU callbacks run at 4 k msg/s.
    """

    def __init__(self, now: Callable[[], float], unit_s: float = 1.0):
        self.now = now
        self.unit_s = unit_s
        self.heard: Dict[str, Dict[str, float]] = {}   # vehicle_id -> {stream: time last heard}

    def of(self, vehicle_id: str) -> Dict[str, float]:
        """The vehicle's stream -> time last heard (created empty; the same dict every call)."""
        return self.heard.setdefault(vehicle_id, {})

    def silence_of(self, vehicle_id: str) -> Callable[[str], float]:
        """The vehicle's silence_s: seconds since its stream was last heard (inf: never)."""
        heard, now, unit_s = self.of(vehicle_id), self.now, self.unit_s

        def silence_s(stream: str) -> float:
            # never heard: now - (-inf) = inf
            return (now() - heard.get(stream, -math.inf)) * unit_s
        return silence_s


class Vehicle:
    def __init__(self, vehicle_id: str, config: SegmenterConfig, registry=None, silence_s=None):
        self.vehicle_id = vehicle_id
        self.segmenter = CrossingSegmenter(config, vehicle_id, silence_s)
        self.registry = registry
        self.tracker: Optional[FixTracker] = None
        self.position_heard = False
        self._hold_pad_ns = int((config.gravity_window_s + 1.0) * 1e9)

    def add_position(self, stamp_ns: int, bridge_id: str, x_m: float) -> List[CrossingSegment]:
        """A vehicle/position sample. From the first one on, this vehicle's fixes are not
        used: both streams would cut the same crossings (one position source per vehicle; a
        positioning system that names the bridge is the better of the two)."""
        if not self.position_heard:
            self.position_heard = True
            if self.tracker is not None:    # a GNSS zone open when the positions began: dropped
                self.tracker = None
                self.segmenter.hold(None)
        return self.segmenter.add_position(stamp_ns, bridge_id, x_m)

    def add_fix(self, stamp_ns: int, lat: float, lon: float, status: int = 0) -> List[CrossingSegment]:
        if not self.registry or self.position_heard:
            return []
        if self.tracker is None:
            two_axles = "rear_axle" in self.segmenter.streams or "rear_body" in self.segmenter.streams
            self.tracker = FixTracker(self.registry, max_zone_s=self.segmenter.config.max_crossing_s,
                                      extra_exit_m=self.segmenter.config.wheelbase_m if two_axles else 0.0)
        samples = self.tracker.add_fix(stamp_ns, lat, lon, status)
        out = self.segmenter.add_positions(samples) if samples else []
        self._update_hold()
        return out

    def _update_hold(self):
        since = self.tracker.hold_since_ns if self.tracker is not None else None
        self.segmenter.hold(None if since is None else since - self._hold_pad_ns)

    def poll(self, idle: bool = False) -> List[CrossingSegment]:
        """`CrossingSegmenter.poll`; when idle (no message for a while) a GNSS zone still open is
        closed first: the fixes stopped, the fit over what came is all there will be."""
        out: List[CrossingSegment] = []
        if idle and self.tracker is not None and self.tracker.zone is not None:
            samples = self.tracker.flush()
            if samples:
                out += self.segmenter.add_positions(samples)
            self._update_hold()
        return out + self.segmenter.poll(idle=idle)

    def flush(self) -> List[CrossingSegment]:
        out: List[CrossingSegment] = []
        if self.tracker is not None:
            samples = self.tracker.flush()
            if samples:
                out += self.segmenter.add_positions(samples)
            self._update_hold()
        return out + self.segmenter.flush()


class Fleet:
    """Vehicles by id, created as their topics appear. `silence`: vehicle_id -> that vehicle's
    `CrossingSegmenter` silence_s (`StreamClock.silence_of`; None: the stamps decide alone).
    `wheelbase_of`: vehicle_id -> its wheelbase in m (`registry.vehicles.VehicleRegistry
    .wheelbase_of`: a two-axle crossing ends when that vehicle's rear axle exits; None: the
    config's wheelbase_m for every vehicle)."""

    def __init__(self, config: SegmenterConfig, registry=None,
                 silence: Optional[Callable[[str], Callable[[str], float]]] = None,
                 wheelbase_of: Optional[Callable[[str], float]] = None):
        self.config = config
        self.registry = registry
        self.silence = silence
        self.wheelbase_of = wheelbase_of
        self.vehicles: Dict[str, Vehicle] = {}

    def vehicle(self, vehicle_id: str) -> Vehicle:
        v = self.vehicles.get(vehicle_id)
        if v is None:
            silence_s = self.silence(vehicle_id) if self.silence else None
            config = self.config
            if self.wheelbase_of is not None:
                config = dataclasses.replace(config, wheelbase_m=float(self.wheelbase_of(vehicle_id)))
            v = self.vehicles[vehicle_id] = Vehicle(vehicle_id, config, self.registry, silence_s)
        return v

    def route(self, topic: str) -> Optional[Tuple[Vehicle, str]]:
        parsed = topics.parse_vehicle_topic(topic)
        if parsed is None:
            return None
        return self.vehicle(parsed[0]), parsed[1]

    def poll(self, idle: bool = False) -> List[CrossingSegment]:
        return [s for v in self.vehicles.values() for s in v.poll(idle=idle)]

    def flush(self) -> List[CrossingSegment]:
        return [s for v in self.vehicles.values() for s in v.flush()]
