"""Cut the sample streams into bridge crossings (pure Python/numpy, no ROS).

The live estimator node and bag replay both feed messages into one `CrossingSegmenter`, so the
two see exactly the same crossings. The position stream decides: a crossing starts when the
axle passes x = 0 (the entry joint) and ends when it passes x = L (the bridge length for that
bridge id); entry and exit times are interpolated between position samples. Body and axle
samples are kept while on the bridge only (plus a short rolling margin before entry, because the
position message that reveals the entry can arrive after the IMU samples that follow it), so
memory is bounded by the maximum crossing duration.

A finished crossing is checked before anyone computes a frequency from it: both streams present,
stamps strictly increasing, no duplicates, no gaps beyond the tolerance, all samples finite, the
crossing seen from entry to exit. Any failure gives `problems`, and the report built from the
segment is then invalid with that reason.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Deque, Dict, List, Mapping, Optional, Tuple

import numpy as np

STREAMS = ("body", "axle")


@dataclass(frozen=True)
class SegmenterConfig:
    """How crossings are cut and when their data is good enough to analyse."""

    bridge_lengths_m: Mapping[str, float] = field(default_factory=lambda: {"sim_bridge": 15.0})
    sample_rate_hz: float = 2000.0
    # IMU samples kept before the entry is known (position may lag the IMU stream).
    margin_s: float = 1.0
    # A crossing longer than this is abandoned (bounded memory) and reported invalid.
    max_crossing_s: float = 120.0
    # Missing samples tolerated in a crossing (fraction of the expected count).
    max_missing_fraction: float = 0.0
    # While on the bridge: no position for this long (in stamp time) means the crossing was cut short.
    position_timeout_s: float = 1.0
    # While on the bridge: x decreasing by more than this means the vehicle went back.
    backwards_tolerance_m: float = 0.05
    # After the exit, once one IMU stream has passed it, wait at most this long (stamp time)
    # for the other to catch up.
    exit_wait_s: float = 0.5
    # The IMU streams may arrive behind the position stream (10x the messages, one executor):
    # an exit is finalised without IMU data only once the position is this far past it.
    max_imu_lag_s: float = 5.0

    def __post_init__(self):
        if not self.bridge_lengths_m:
            raise ValueError("bridge_lengths_m: must name at least one bridge id")
        for bridge_id, length in self.bridge_lengths_m.items():
            if not (isinstance(length, (int, float)) and math.isfinite(length) and length > 0):
                raise ValueError(f"bridge length for '{bridge_id}'={length!r}: must be a positive number of metres")
        _positive("sample_rate_hz", self.sample_rate_hz)
        _positive("margin_s", self.margin_s)
        _positive("max_crossing_s", self.max_crossing_s)
        _positive("position_timeout_s", self.position_timeout_s)
        _positive("exit_wait_s", self.exit_wait_s)
        _positive("max_imu_lag_s", self.max_imu_lag_s)
        if not 0.0 <= self.max_missing_fraction < 1.0:
            raise ValueError(f"max_missing_fraction={self.max_missing_fraction}: must be in [0, 1)")
        if self.backwards_tolerance_m < 0:
            raise ValueError(f"backwards_tolerance_m={self.backwards_tolerance_m}: must be >= 0")


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r}: must be a positive number")


@dataclass(frozen=True)
class CrossingSegment:
    """One crossing's aligned samples and what was wrong with them, if anything."""

    bridge_id: str
    crossing_index: int
    t_enter_s: float
    t_exit_s: float
    speed_mps: float
    t_s: np.ndarray          # sample times from bridge entry, s
    body: np.ndarray         # as measured (REP-145 specific force, m/s^2)
    axle: np.ndarray
    problems: Tuple[str, ...] = ()
    stats: Mapping[str, int] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return not self.problems

    @property
    def reason(self) -> str:
        return "; ".join(self.problems)


class _Stream:
    """Samples of one IMU stream: a rolling margin off the bridge, everything while on it."""

    def __init__(self):
        self.samples: Deque[Tuple[int, float]] = deque()
        self.latest_ns: Optional[int] = None
        self.out_of_order = 0
        self.duplicates = 0

    def add(self, stamp_ns: int, value: float):
        if self.latest_ns is not None:
            if stamp_ns == self.latest_ns:
                self.duplicates += 1
            elif stamp_ns < self.latest_ns:
                self.out_of_order += 1
        if self.latest_ns is None or stamp_ns > self.latest_ns:
            self.latest_ns = stamp_ns
        self.samples.append((stamp_ns, value))

    def trim_before(self, stamp_ns: int):
        while self.samples and self.samples[0][0] < stamp_ns:
            self.samples.popleft()

    def reset_counters(self):
        self.out_of_order = 0
        self.duplicates = 0


@dataclass
class _Crossing:
    bridge_id: str
    index: int
    t_enter_ns: Optional[int]       # None: joined mid-crossing (no entry seen)
    length_m: float
    positions: List[Tuple[int, float]]
    t_exit_ns: Optional[int] = None
    problem: Optional[str] = None


class CrossingSegmenter:
    """Feed messages in; get `CrossingSegment`s out, each exactly once.

    `add_imu` and `add_position` take stamps in integer nanoseconds. `add_position` and `poll`
    return the crossings that became final; `flush` ends the data (end of a bag, node shutdown)
    and returns whatever was still open, marked incomplete.
    """

    def __init__(self, config: SegmenterConfig = SegmenterConfig()):
        self.config = config
        self.streams: Dict[str, _Stream] = {name: _Stream() for name in STREAMS}
        self.crossing: Optional[_Crossing] = None
        self.pending: List[_Crossing] = []      # exited, waiting for the IMU streams to catch up
        self.counters: Dict[str, int] = {}
        self.last_position: Optional[Tuple[int, str, float]] = None
        self._margin_ns = int(config.margin_s * 1e9)

    # ---- input ---------------------------------------------------------------------------------
    def add_imu(self, stream: str, stamp_ns: int, value: float) -> None:
        s = self.streams[stream]
        s.add(int(stamp_ns), float(value))
        if self.crossing is None and not self.pending:
            s.trim_before(s.latest_ns - self._margin_ns)
            s.reset_counters()

    def add_position(self, stamp_ns: int, bridge_id: str, x_m: float) -> List[CrossingSegment]:
        stamp_ns = int(stamp_ns)
        out: List[CrossingSegment] = []
        previous = self.last_position
        self.last_position = (stamp_ns, bridge_id, float(x_m))
        c = self.crossing
        if c is not None:
            if bridge_id != c.bridge_id or not math.isfinite(x_m):
                self._abandon(c, f"position stream changed bridge id or gave x={x_m} mid-crossing")
            elif previous is not None and stamp_ns <= previous[0]:
                self._abandon(c, "position stamps went back mid-crossing")
            elif c.positions and x_m < c.positions[-1][1] - self.config.backwards_tolerance_m:
                self._abandon(c, f"crossing cut short: position went back from "
                                 f"{c.positions[-1][1]:.2f} m to {x_m:.2f} m")
            elif x_m >= c.length_m:
                c.positions.append((stamp_ns, x_m))
                c.t_exit_ns = _interpolate_crossing_time(c.positions[-2:], c.length_m)
                self.pending.append(c)
                self.crossing = None
            else:
                c.positions.append((stamp_ns, x_m))
                start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
                if stamp_ns - start > self.config.max_crossing_s * 1e9:
                    self._abandon(c, f"crossing longer than max_crossing_s={self.config.max_crossing_s} s")
        if self.crossing is None and math.isfinite(x_m):
            self._maybe_enter(previous, stamp_ns, bridge_id, float(x_m), out)
        out.extend(self.poll())
        return out

    def _maybe_enter(self, previous, stamp_ns, bridge_id, x_m, out):
        """Start a crossing when x passes 0, or when we first see a vehicle already on the span."""
        if x_m < 0.0:
            return
        same_bridge = previous is not None and previous[1] == bridge_id
        if same_bridge and previous[2] >= 0.0:
            return  # on or past this bridge already: the crossing was handled (or is being)
        entered = same_bridge  # the previous position was before the entry joint
        length = self.config.bridge_lengths_m.get(bridge_id)
        if length is not None and x_m >= length and not entered:
            return  # first sight is already past the bridge: nothing to cut
        index = self.counters.get(bridge_id, 0)
        self.counters[bridge_id] = index + 1
        if length is None:
            known = ", ".join(sorted(self.config.bridge_lengths_m))
            out.append(self._empty_segment(bridge_id, index, stamp_ns,
                                           f"unknown bridge id '{bridge_id}' (known: {known})"))
            return
        if entered:
            t_enter = _interpolate_crossing_time([(previous[0], previous[2]), (stamp_ns, x_m)], 0.0)
            c = _Crossing(bridge_id, index, t_enter, length, [(t_enter, 0.0), (stamp_ns, x_m)])
            if x_m >= length:
                c.problem = "position jumped over the whole bridge between two samples"
        else:
            c = _Crossing(bridge_id, index, None, length, [(stamp_ns, x_m)],
                          problem="joined mid-crossing: no entry seen (estimator started or "
                                  "position stream resumed while on the bridge)")
        self.crossing = c
        for s in self.streams.values():
            s.reset_counters()
            if c.t_enter_ns is not None:
                s.trim_before(c.t_enter_ns)
        if x_m >= length:
            self._abandon(c, c.problem)

    def _abandon(self, c: _Crossing, problem: str):
        c.problem = problem
        c.t_exit_ns = c.positions[-1][0] if c.positions else c.t_enter_ns
        self.pending.append(c)
        self.crossing = None

    def _empty_segment(self, bridge_id, index, stamp_ns, problem):
        t = stamp_ns * 1e-9
        empty = np.zeros(0)
        return CrossingSegment(bridge_id, index, t, t, float("nan"), empty, empty, empty, (problem,), {})

    # ---- output --------------------------------------------------------------------------------
    def poll(self, idle: bool = False) -> List[CrossingSegment]:
        """Finalise exited crossings whose IMU data is in (or will not come: `idle`, or waited out)."""
        out = []
        if self.crossing is not None and self.last_position is not None:
            newest_imu = max((s.latest_ns or 0) for s in self.streams.values())
            if idle or newest_imu - self.last_position[0] > self.config.position_timeout_s * 1e9:
                self._abandon(self.crossing, "crossing cut short: the position stream stopped on the bridge")
        while self.pending:
            c = self.pending[0]
            latest = [s.latest_ns for s in self.streams.values() if s.latest_ns is not None]
            caught_up = len(latest) == len(self.streams) and min(latest) >= c.t_exit_ns
            # One stream is past the exit and the other did not follow in time (it is missing).
            waited_out = bool(latest) and max(latest) - c.t_exit_ns > self.config.exit_wait_s * 1e9
            # No IMU data is coming at all, while the vehicle has long left the bridge.
            abandoned = (self.last_position is not None
                         and self.last_position[0] - c.t_exit_ns > self.config.max_imu_lag_s * 1e9)
            if not (caught_up or waited_out or abandoned or idle):
                break
            self.pending.pop(0)
            out.append(self._finalise(c))
        return out

    def flush(self) -> List[CrossingSegment]:
        """End of data: finalise everything, marking an open crossing as cut short."""
        if self.crossing is not None:
            self._abandon(self.crossing, "crossing cut short: data ended on the bridge")
        return self.poll(idle=True)

    def _finalise(self, c: _Crossing) -> CrossingSegment:
        cfg = self.config
        t0 = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
        t1 = c.t_exit_ns
        problems = [c.problem] if c.problem else []
        stats: Dict[str, int] = {}
        columns = {}
        for name, s in self.streams.items():
            stats[f"n_{name}_out_of_order"] = s.out_of_order
            stats[f"n_{name}_duplicates"] = s.duplicates
            stamps = np.fromiter((p[0] for p in s.samples if t0 <= p[0] <= t1), dtype=np.int64)
            values = np.fromiter((p[1] for p in s.samples if t0 <= p[0] <= t1), dtype=float)
            order = np.argsort(stamps, kind="stable")
            columns[name] = (stamps[order], values[order])
            stats[f"n_{name}"] = int(stamps.size)
            if s.out_of_order:
                problems.append(f"{s.out_of_order} {name} stamps out of order")
            if s.duplicates:
                problems.append(f"{s.duplicates} duplicated {name} stamps")
            # What was used is dropped; later samples stay for the next crossing.
            s.trim_before(t1 + 1)
            s.reset_counters()
        body_stamps, body = columns["body"]
        axle_stamps, axle = columns["axle"]
        for name, (stamps, _) in columns.items():
            if stamps.size == 0:
                problems.append(f"no {name} samples on the bridge")
        common, ib, ia = np.intersect1d(body_stamps, axle_stamps, assume_unique=False, return_indices=True)
        body, axle = body[ib], axle[ia]
        expected = int(round((t1 - t0) * 1e-9 * cfg.sample_rate_hz))
        missing = max(0, expected - int(common.size))
        stats["n_expected"] = expected
        stats["n_missing"] = missing
        if common.size and (body_stamps.size and axle_stamps.size):
            unpaired = body_stamps.size + axle_stamps.size - 2 * common.size
            if unpaired:
                problems.append(f"{unpaired} body/axle samples without a partner at the same stamp")
        if expected and missing > cfg.max_missing_fraction * expected:
            gaps = _largest_gap_s(common, cfg.sample_rate_hz)
            problems.append(f"{missing} of {expected} samples missing (largest gap {gaps * 1e3:.1f} ms; "
                            f"tolerance {cfg.max_missing_fraction:.2%})")
        finite = np.isfinite(body) & np.isfinite(axle)
        if not finite.all():
            problems.append(f"{int((~finite).sum())} non-finite (NaN/Inf) samples")
        stats["n_nonfinite"] = int((~finite).sum())
        positions = np.array(c.positions, dtype=float)
        speed = float("nan")
        if len(positions) >= 2 and positions[-1, 0] > positions[0, 0]:
            speed = float(np.polyfit(positions[:, 0] * 1e-9, positions[:, 1], 1)[0])
        if not (math.isfinite(speed) and speed > 0):
            problems.append("no forward speed from the position stream")
        # Deduplicate problem strings but keep their order.
        problems = list(dict.fromkeys(p for p in problems if p))
        return CrossingSegment(
            bridge_id=c.bridge_id, crossing_index=c.index, t_enter_s=t0 * 1e-9, t_exit_s=t1 * 1e-9,
            speed_mps=speed, t_s=(common - t0) * 1e-9, body=body, axle=axle,
            problems=tuple(problems), stats=stats)


def _interpolate_crossing_time(two_positions, x_target) -> int:
    (ta, xa), (tb, xb) = two_positions
    if xb == xa:
        return int(tb)
    frac = min(1.0, max(0.0, (x_target - xa) / (xb - xa)))
    return int(round(ta + frac * (tb - ta)))


def _largest_gap_s(stamps_ns: np.ndarray, rate_hz: float) -> float:
    if stamps_ns.size < 2:
        return 0.0
    return float(np.max(np.diff(stamps_ns))) * 1e-9
