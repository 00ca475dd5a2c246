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
from itertools import islice
from dataclasses import dataclass, field
from typing import Deque, Dict, List, Mapping, Optional, Tuple

import numpy as np

STREAMS = ("body", "axle")


@dataclass(frozen=True)
class SegmenterConfig:
    """How crossings are cut and when their data is good enough to analyse."""

    bridge_lengths_m: Mapping[str, float] = field(default_factory=lambda: {"sim_bridge": 15.0})
    sample_rate_hz: float = 2000.0
    # IMU samples kept before the entry is known: the position stream may arrive seconds
    # behind the IMU streams under load (as much as the lag tolerated the other way round).
    margin_s: float = 5.0
    # A crossing longer than this is abandoned (bounded memory) and reported invalid.
    max_crossing_s: float = 120.0
    # Missing samples tolerated in a crossing (fraction of the expected count).
    max_missing_fraction: float = 0.0
    # Off the bridge: a stamp this far behind the newest one means the sender's clock started
    # again (a new simulator run, a restarted driver): the stream starts over. Less than this
    # counts as disorder.
    clock_reset_s: float = 0.5
    # While on the bridge: IMU stamps this far ahead of the last position mean the position
    # stream stopped and the crossing was cut short. Generous, because under CPU load one
    # executor delivers the IMU and position topics seconds apart (either way round).
    position_timeout_s: float = 5.0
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
        _positive("clock_reset_s", self.clock_reset_s)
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
    """Samples of one IMU stream: a rolling margin off the bridge, everything while on it.

    The samples, oldest first, are `_samples` (a deque of (stamp, value), what `add` appends
    to) followed by `_tail` (arrays of stamps and values, what batches become). Batches
    (`CrossingSegmenter.add_imu_batch`) are applied - with exactly the per-sample semantics
    of `add` - only when the samples or counters are looked at, or enough have piled up;
    `latest_ns` is always current.
    """

    _SETTLE_AFTER = 1 << 16     # samples held unapplied at most

    def __init__(self):
        self._samples: Deque[Tuple[int, float]] = deque()
        self._tail: Optional[Tuple[np.ndarray, np.ndarray]] = None
        self.latest_ns: Optional[int] = None
        self._out_of_order = 0
        self._duplicates = 0
        # (stamps int64, values float64, margin_ns if added off the bridge else None), in order
        self._batches: List[Tuple[np.ndarray, np.ndarray, Optional[int]]] = []
        self._batched = 0
        self._latest_before_batches: Optional[int] = None

    # ---- what the segmenter and tests look at --------------------------------------------------
    @property
    def samples(self) -> Deque[Tuple[int, float]]:
        self._settle()
        self._materialise()
        return self._samples

    @property
    def out_of_order(self) -> int:
        self._settle()
        return self._out_of_order

    @out_of_order.setter
    def out_of_order(self, value: int):
        self._settle()
        self._out_of_order = value

    @property
    def duplicates(self) -> int:
        self._settle()
        return self._duplicates

    @duplicates.setter
    def duplicates(self, value: int):
        self._settle()
        self._duplicates = value

    def columns(self) -> Tuple[np.ndarray, np.ndarray]:
        """(stamps int64, values float64) of all samples, oldest first."""
        self._settle()
        stamps, values = _columns(self._samples)
        if self._tail is not None:
            stamps = np.concatenate((stamps, self._tail[0]))
            values = np.concatenate((values, self._tail[1]))
        return stamps, values

    # ---- changes -------------------------------------------------------------------------------
    def add(self, stamp_ns: int, value: float):
        if self._batches:
            self._settle()
        if self._tail is not None:
            self._materialise()
        if self.latest_ns is not None:
            if stamp_ns == self.latest_ns:
                self._duplicates += 1
            elif stamp_ns < self.latest_ns:
                self._out_of_order += 1
        if self.latest_ns is None or stamp_ns > self.latest_ns:
            self.latest_ns = stamp_ns
        self._samples.append((stamp_ns, value))

    def add_batch(self, stamps: np.ndarray, values: np.ndarray, margin_ns: Optional[int]):
        """`add` of each sample, followed (margin_ns not None: off the bridge) after each one
        by ``trim_before(latest_ns - margin_ns)`` and ``reset_counters()``; deferred."""
        if not self._batches:
            self._latest_before_batches = self.latest_ns
        newest = max(stamps.tolist()) if stamps.size <= 64 else int(stamps.max())
        if self.latest_ns is None or newest > self.latest_ns:
            self.latest_ns = newest
        self._batches.append((stamps, values, margin_ns))
        self._batched += stamps.size
        if self._batched > self._SETTLE_AFTER:
            self._settle()

    def trim_before(self, stamp_ns: int):
        if self._batches:
            self._settle()
        samples = self._samples
        while samples and samples[0][0] < stamp_ns:
            samples.popleft()
        if not samples and self._tail is not None:
            stamps, values = self._tail
            if stamps[0] < stamp_ns:
                keep = np.flatnonzero(stamps >= stamp_ns)
                self._tail = (stamps[keep[0]:].copy(), values[keep[0]:].copy()) if keep.size else None

    def drop_first(self, n: int):
        """Drop the n oldest samples (`trim_before` when the caller knows how many go)."""
        self._settle()
        head = len(self._samples)
        if n >= head:
            self._samples.clear()
            if self._tail is not None:
                k = n - head
                if k >= self._tail[0].size:
                    self._tail = None
                elif k:
                    self._tail = (self._tail[0][k:].copy(), self._tail[1][k:].copy())
        elif n > 64:
            self._samples = deque(islice(self._samples, n, None))
        else:
            for _ in range(n):
                self._samples.popleft()

    def restart(self):
        """Forget everything: the sender's clock went back (a new run), old samples are void."""
        self._samples.clear()
        self._tail = None
        self._batches, self._batched = [], 0
        self.latest_ns = self._latest_before_batches = None
        self._out_of_order = self._duplicates = 0

    def reset_counters(self):
        if self._batches:
            self._settle()
        self._out_of_order = 0
        self._duplicates = 0

    # ---- deferred batches ----------------------------------------------------------------------
    def _settle(self):
        """Apply the deferred batches: each run of batches added in the same state at once."""
        if not self._batches:
            return
        batches, self._batches, self._batched = self._batches, [], 0
        latest = self._latest_before_batches
        i = 0
        while i < len(batches):
            margin = batches[i][2]
            j = i + 1
            while j < len(batches) and batches[j][2] == margin:
                j += 1
            if j - i == 1:
                stamps, values = batches[i][0], batches[i][1]
            else:
                stamps = np.concatenate([b[0] for b in batches[i:j]])
                values = np.concatenate([b[1] for b in batches[i:j]])
            i = j
            running = np.maximum.accumulate(stamps)
            newest = int(running[-1]) if latest is None else max(latest, int(running[-1]))
            if margin is None:
                # each stamp against the newest stamp before it
                if latest is None:
                    before, current = running[:-1], stamps[1:]
                else:
                    before = np.concatenate(([latest], np.maximum(running[:-1], latest)))
                    current = stamps
                self._duplicates += int(np.count_nonzero(current == before))
                self._out_of_order += int(np.count_nonzero(current < before))
                self._append(stamps, values)
            else:
                # Trimming to (newest so far - margin) after every sample leaves what one trim
                # to (newest - margin) after the last leaves: the thresholds only grow, and
                # every sample an earlier trim dropped is below the last threshold too.
                self._append(stamps, values)
                self.trim_before(newest - margin)
                self._out_of_order = 0
                self._duplicates = 0
            latest = newest

    def _append(self, stamps, values):
        if self._tail is None:
            self._tail = (stamps, values)
        else:
            self._tail = (np.concatenate((self._tail[0], stamps)),
                          np.concatenate((self._tail[1], values)))

    def _materialise(self):
        """Move the tail into the deque (for code that looks at the (stamp, value) pairs)."""
        if self._tail is not None:
            stamps, values = self._tail
            self._tail = None
            self._samples.extend(zip(stamps.tolist(), values.tolist()))


@dataclass
class _Crossing:
    bridge_id: str
    index: int
    t_enter_ns: Optional[int]       # None: joined mid-crossing (no entry seen)
    length_m: float
    positions: List[Tuple[int, float]]
    t_exit_ns: Optional[int] = None
    problem: Optional[str] = None
    max_x_m: float = -math.inf      # furthest the axle got: backing up is measured from here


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
        self._reset_ns = int(config.clock_reset_s * 1e9)
        # Crossings closed while IMU data was being added (position stream stopped, too long):
        # handed out by the next add_position / poll / flush, oldest first.
        self._ready: List[CrossingSegment] = []

    # ---- input ---------------------------------------------------------------------------------
    def add_imu(self, stream: str, stamp_ns: int, value: float) -> None:
        s = self.streams[stream]
        stamp_ns = int(stamp_ns)
        if self.crossing is None and not self.pending:
            if s.latest_ns is not None and stamp_ns < s.latest_ns - self._reset_ns:
                s.restart()  # the sender's clock went back (e.g. a new simulator run)
            s.add(stamp_ns, float(value))
            s.trim_before(s.latest_ns - self._margin_ns)
            s.reset_counters()
        else:
            s.add(stamp_ns, float(value))
            self._check_stalled(s.latest_ns)

    def add_imu_batch(self, stream: str, stamps_ns, values) -> None:
        """`add_imu` of each (stamp, value) in turn, in one call (bag replay).

        Exactly the per-sample semantics: out-of-order and duplicate stamps are counted
        against the newest stamp before each sample, and off the bridge (no crossing open or
        pending - which no IMU sample changes) the rolling margin is trimmed and the counters
        reset after every sample. The arrays are copied; the work is deferred and vectorised.
        """
        s = self.streams[stream]
        stamps = _copy_1d(stamps_ns, np.int64)
        vals = _copy_1d(values, np.float64)
        if stamps.size != vals.size:
            raise ValueError(f"add_imu_batch: {stamps.size} stamps but {vals.size} values")
        while stamps.size:
            idle = self.crossing is None and not self.pending
            if not idle:
                s.add_batch(stamps, vals, None)
                self._check_stalled(s.latest_ns)
                if self.crossing is None and not self.pending:
                    # closed by this batch: what add_imu's per-sample trimming would have left
                    s.trim_before(s.latest_ns - self._margin_ns)
                    s.reset_counters()
                break
            # Off the bridge a clock that goes back by more than clock_reset_s restarts the stream,
            # as in add_imu: split the batch there.
            before = np.maximum.accumulate(stamps)
            if s.latest_ns is not None:
                before = np.maximum(before, s.latest_ns)
            prior = np.concatenate(([s.latest_ns if s.latest_ns is not None else stamps[0]], before[:-1]))
            jumps = np.flatnonzero(stamps < prior - self._reset_ns)
            if jumps.size and jumps[0] == 0:
                s.restart()
                continue
            cut = int(jumps[0]) if jumps.size else stamps.size
            s.add_batch(stamps[:cut], vals[:cut], self._margin_ns)
            stamps, vals = stamps[cut:], vals[cut:]

    def add_position(self, stamp_ns: int, bridge_id: str, x_m: float) -> List[CrossingSegment]:
        stamp_ns = int(stamp_ns)
        out: List[CrossingSegment] = self._take_ready()
        previous = self.last_position
        self.last_position = (stamp_ns, bridge_id, float(x_m))
        c = self.crossing
        if c is not None:
            if bridge_id != c.bridge_id or not math.isfinite(x_m):
                self._abandon(c, f"position stream changed bridge id or gave x={x_m} mid-crossing")
            elif previous is not None and stamp_ns <= previous[0]:
                self._abandon(c, "position stamps went back mid-crossing")
            elif x_m < c.max_x_m - self.config.backwards_tolerance_m:
                self._abandon(c, f"crossing cut short: position went back from "
                                 f"{c.max_x_m:.2f} m to {x_m:.2f} m")
            elif x_m >= c.length_m:
                c.positions.append((stamp_ns, x_m))
                c.t_exit_ns = _interpolate_crossing_time(c.positions[-2:], c.length_m)
                self.pending.append(c)
                self.crossing = None
            else:
                c.positions.append((stamp_ns, x_m))
                c.max_x_m = max(c.max_x_m, x_m)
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
        c.max_x_m = x_m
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
        out = self._take_ready()
        c = self.crossing
        if c is not None and self.last_position is not None:
            newest_imu = max((s.latest_ns or 0) for s in self.streams.values())
            start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
            if idle or newest_imu - self.last_position[0] > self.config.position_timeout_s * 1e9:
                self._abandon(c, "crossing cut short: the position stream stopped on the bridge")
            elif newest_imu - start > self.config.max_crossing_s * 1e9:
                self._abandon(c, f"crossing longer than max_crossing_s={self.config.max_crossing_s} s")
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

    def _check_stalled(self, newest_imu_ns: int) -> None:
        """While IMU data keeps coming: close the open crossing if the position stream has
        stopped or the crossing runs too long, and, once positions have stopped, finalise what
        is pending. Nobody polls between position messages in replay, so without this the
        buffers would grow with the IMU stream; while positions flow, finalising stays with
        add_position / poll (one rule for the live node and replay)."""
        if self.last_position is None:
            return
        stalled = newest_imu_ns - self.last_position[0] > self.config.position_timeout_s * 1e9
        c = self.crossing
        if c is not None:
            start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
            if stalled:
                self._abandon(c, "crossing cut short: the position stream stopped on the bridge")
            elif newest_imu_ns - start > self.config.max_crossing_s * 1e9:
                self._abandon(c, f"crossing longer than max_crossing_s={self.config.max_crossing_s} s")
        if stalled and self.pending:
            self._ready.extend(self.poll())

    def _take_ready(self) -> List[CrossingSegment]:
        ready = list(self._ready)
        self._ready.clear()  # in place: add_imu extends this very list with poll()'s result
        return ready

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
            all_stamps, all_values = s.columns()
            on_bridge = (all_stamps >= t0) & (all_stamps <= t1)
            stamps, values = all_stamps[on_bridge], all_values[on_bridge]
            order = np.argsort(stamps, kind="stable")
            columns[name] = (stamps[order], values[order])
            stats[f"n_{name}"] = int(stamps.size)
            if s.out_of_order:
                problems.append(f"{s.out_of_order} {name} stamps out of order")
            if s.duplicates:
                problems.append(f"{s.duplicates} duplicated {name} stamps")
            # What was used is dropped; later samples stay for the next crossing.
            later = np.flatnonzero(all_stamps >= t1 + 1)     # trim_before(t1 + 1), at once
            s.drop_first(int(later[0]) if later.size else all_stamps.size)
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


def _copy_1d(values, dtype) -> np.ndarray:
    if type(values) is np.ndarray and values.dtype == dtype and values.ndim == 1:
        return values.copy()
    return np.array(values, dtype=dtype).reshape(-1)


def _columns(samples) -> Tuple[np.ndarray, np.ndarray]:
    """(stamps int64, values float64) of a stream's (stamp, value) samples."""
    if not samples:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=float)
    stamps, values = zip(*samples)
    return np.array(stamps, dtype=np.int64), np.array(values, dtype=float)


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
