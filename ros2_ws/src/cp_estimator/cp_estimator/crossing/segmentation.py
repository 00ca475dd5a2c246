"""Cut the sample streams into bridge crossings (pure Python/numpy, no ROS).

The live estimator node and bag replay both feed messages into one `CrossingSegmenter` per
vehicle, so the two see exactly the same crossings. The position stream decides: a crossing
starts when the (front) axle passes x = 0 (the entry joint) and ends when it passes x = L (the
bridge length for that bridge id) - or, for a two-axle vehicle (rear_* IMU streams present),
when the rear axle exits (front x = L + wheelbase_m); entry and exit times are interpolated
between position samples. IMU samples are kept while on the bridge only (plus a rolling margin
before entry, because the position message that reveals the entry can arrive after the IMU
samples that follow it, and the gravity window before the entry), so memory is bounded by the
maximum crossing duration. `hold` keeps more while a GNSS fit is pending (see gnss.py).

Each IMU stream is its own time series: samples are (stamp, x, y, z of linear_acceleration).
At the end of a crossing every stream goes through `ingest` (clock offset, gravity direction
and projection, gaps, anti-aliasing) onto ONE uniform analysis grid (`sample_rate_hz`, or the
slowest stream's median rate when 0). Stamps are never paired.

A finished crossing is checked before anyone computes a frequency from it: body and axle
present, stamps strictly increasing, no duplicates, no gap over `max_gap_s` (or over
`max_gap_periods` of the stream's own period, if that is longer) and no more than
`max_missing_fraction` of a stream lost (shorter gaps are bridged and counted: `n_filled`,
`largest_gap_s`), all samples finite, the crossing seen from entry to exit. Any failure gives
`problems`, and the report built from the segment is then invalid with that reason.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from cp_estimator.crossing import ingest

STREAMS = ("body", "axle")                          # always expected
SILENCE_NOTE_NS = 1_000_000_000                     # IMU silences noted for imu_silence_s
ALL_STREAMS = ("body", "axle", "rear_body", "rear_axle")


@dataclass(frozen=True)
class SegmenterConfig:
    """How crossings are cut and when their data is good enough to analyse."""

    bridge_lengths_m: Mapping[str, float] = field(default_factory=lambda: {"sim_bridge": 15.0})
    # Rate of the analysis grid every IMU stream is resampled onto; 0 = from the data (the
    # slowest stream's median rate, so nothing is upsampled).
    sample_rate_hz: float = 0.0
    # IMU samples kept before the entry is known: the position stream may arrive seconds
    # behind the IMU streams under load (as much as the lag tolerated the other way round).
    # While the position stream is still heard (see silence_s), more is kept when it lags further.
    margin_s: float = 5.0
    # A crossing longer than this is abandoned (bounded memory) and reported invalid.
    max_crossing_s: float = 120.0
    # Lost samples tolerated per stream (fraction of its expected count over the crossing),
    # bridged by interpolation and counted (n_filled) ...
    max_missing_fraction: float = 0.01
    # ... as long as no gap (time without a sample) is longer than this: a few IMU periods.
    # A longer gap makes the crossing invalid (interpolating over it would invent data).
    max_gap_s: float = 0.005
    # ... or than this many of the stream's own periods, if that is longer: one lost sample
    # (a gap of 2 periods, plus jitter) is bridged at any rate, also where 2 periods of a
    # slow IMU (400 Hz: 5 ms) already exceed max_gap_s.
    max_gap_periods: float = 2.5
    # Samples before the entry over which each IMU's gravity direction is estimated (the
    # vehicle at constant speed: the mean specific force is gravity, in the sensor's axes).
    gravity_window_s: float = 1.0
    # Distance between the front and the rear axle, m: a two-axle crossing lasts until the rear
    # axle exits (front x = L + wheelbase_m). Parameter vehicle.wheelbase_m.
    wheelbase_m: float = 4.0
    # Per IMU: how far its clock is BEHIND the position clock, s (added to its stamps before
    # resampling). Keys: stream name ('axle'), or 'vehicle_id/stream' for one vehicle.
    clock_offsets_s: Mapping[str, float] = field(default_factory=dict)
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
    # for the others to catch up. A stream that is merely late costs nothing (the crossing is
    # cut when it arrives); live, a DDS retransmission under load can hold one IMU topic
    # more than a second of stamps behind the others (seen at real-time factor 3), and cutting
    # then would lose its last samples and make the live result differ from replay.
    exit_wait_s: float = 2.0
    # The IMU streams may arrive behind the position stream (10x the messages, one executor):
    # an exit is finalised without IMU data only once the position is this far past it.
    max_imu_lag_s: float = 5.0

    def __post_init__(self):
        if not self.bridge_lengths_m:
            raise ValueError("bridge_lengths_m: must name at least one bridge id")
        for bridge_id, length in self.bridge_lengths_m.items():
            if not (isinstance(length, (int, float)) and math.isfinite(length) and length > 0):
                raise ValueError(f"bridge length for '{bridge_id}'={length!r}: must be a positive number of metres")
        if not (isinstance(self.sample_rate_hz, (int, float)) and math.isfinite(self.sample_rate_hz)
                and self.sample_rate_hz >= 0):
            raise ValueError(f"sample_rate_hz={self.sample_rate_hz!r}: must be >= 0 Hz (0 = from the data)")
        _positive("max_gap_s", self.max_gap_s)
        _positive("max_gap_periods", self.max_gap_periods)
        _positive("gravity_window_s", self.gravity_window_s)
        if not (isinstance(self.wheelbase_m, (int, float)) and math.isfinite(self.wheelbase_m)
                and self.wheelbase_m >= 0):
            raise ValueError(f"wheelbase_m={self.wheelbase_m!r}: must be >= 0 m")
        for key, offset in self.clock_offsets_s.items():
            if key.rsplit("/", 1)[-1] not in ALL_STREAMS:
                raise ValueError(f"clock offset key {key!r}: must be an IMU stream "
                                 f"({', '.join(ALL_STREAMS)}), optionally 'vehicle_id/stream'")
            if not (isinstance(offset, (int, float)) and math.isfinite(offset) and abs(offset) < 1.0):
                raise ValueError(f"clock offset of {key!r}={offset!r}: must be a number of seconds, |x| < 1")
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
    """One crossing's samples on one grid and what was wrong with them, if anything.

    t_s/body/axle cover the front axle on the bridge (x from 0 to L). A two-axle crossing also
    carries `window_t_s` and `window` (stream -> array on the same grid) from the front
    axle's entry to the rear axle's exit, all four streams; else `window` is empty. It also
    carries the road before the entry (`approach_t_s`, negative, and `approach`: all four
    streams, vertical, on the grid's own phase; up to ``margin_s``, empty when a stream has a
    gap there): both axles off the bridge, what the self-calibration learns from."""

    bridge_id: str
    crossing_index: int
    t_enter_s: float
    t_exit_s: float
    speed_mps: float
    t_s: np.ndarray          # sample times from bridge entry, s
    body: np.ndarray         # as measured (REP-145 specific force, m/s^2)
    axle: np.ndarray
    problems: Tuple[str, ...] = ()
    stats: Mapping[str, float] = field(default_factory=dict)
    vehicle_id: str = ""
    notes: Tuple[str, ...] = ()
    window_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    window: Mapping[str, np.ndarray] = field(default_factory=dict)
    approach_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    approach: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return not self.problems

    @property
    def reason(self) -> str:
        return "; ".join(self.problems)


class _Stream:
    """Samples of one IMU stream: a rolling margin off the bridge, everything while on it.

    Storage is one pair of arrays (stamps int64, values float64 (n, 3)) used as a sliding
    window: trimming the front moves a start index, appending writes past the end, and the
    arrays are reallocated (never overwritten in place) only when the end is reached, so
    cutting a crossing is a slice and `columns` hands out views that stay valid. Samples added
    one at a time (the live node) are staged in two lists first and moved into the arrays
    in blocks: a list append is cheaper per message than a numpy element store.

    Trims are applied lazily: "drop the leading samples below t" after every sample leaves
    what one drop to the last threshold, over the samples there at that time, leaves (the
    thresholds only rise). Counters (out of order, duplicates) are counted at `add`.
    """

    # staged samples moved into the arrays at a time; at a crossing's exit the cut converts
    # what is staged (up to this many per stream), so small blocks keep the cut short
    _STAGE = 1024
    _MIN_CAPACITY = 8192

    def __init__(self):
        self._t = np.zeros(0, np.int64)
        self._v = np.zeros((0, 3))
        self._lo = self._hi = 0              # the samples are _t[_lo:_hi], then the staged ones
        self._base = 0                       # how many samples came before _t[0]
        self._st: List[int] = []
        self._sv: List[Tuple[float, float, float]] = []
        # pending trim: leading samples below _trim_ns, among the first _trim_upto ever added
        self._trim_ns: Optional[int] = None
        self._trim_upto = 0
        self.latest_ns: Optional[int] = None
        self.out_of_order = 0
        self.duplicates = 0

    # ---- what the segmenter and tests look at --------------------------------------------------
    def columns(self) -> Tuple[np.ndarray, np.ndarray]:
        """(stamps int64 (n,), values float64 (n, 3): x, y, z) of all samples, oldest first.
        Views into the buffer: valid until the caller changes the stream."""
        self._settle()
        return self._t[self._lo:self._hi], self._v[self._lo:self._hi]

    @property
    def samples(self) -> List[Tuple[int, Tuple[float, float, float]]]:
        """The (stamp, (x, y, z)) pairs, oldest first (for inspection and tests)."""
        stamps, values = self.columns()
        return list(zip(stamps.tolist(), map(tuple, values.tolist())))

    # ---- changes -------------------------------------------------------------------------------
    def add(self, stamp_ns: int, value: Tuple[float, float, float]):
        latest = self.latest_ns
        if latest is None or stamp_ns > latest:
            self.latest_ns = stamp_ns
        elif stamp_ns == latest:
            self.duplicates += 1
        else:
            self.out_of_order += 1
        self._st.append(stamp_ns)
        self._sv.append(value)
        if len(self._st) >= self._STAGE:
            self._unstage()

    def add_rolling(self, stamp_ns: int, value: Tuple[float, float, float], margin_ns: int):
        """``add``, ``trim_before(latest_ns - margin_ns)`` and ``reset_counters()`` in one
        call: a sample off the bridge (the live node's most frequent call)."""
        latest = self.latest_ns
        if latest is None or stamp_ns > latest:
            self.latest_ns = latest = stamp_ns
        self._st.append(stamp_ns)
        self._sv.append(value)
        self.trim_before(latest - margin_ns)
        self.out_of_order = self.duplicates = 0
        if len(self._st) >= self._STAGE:
            self._unstage()

    def add_batch(self, stamps: np.ndarray, values: np.ndarray, margin_ns: Optional[int]):
        """`add` of each sample, followed (margin_ns not None: off the bridge) after each one
        by ``trim_before(latest_ns - margin_ns)`` and ``reset_counters()``."""
        if not stamps.size:
            return
        latest = self.latest_ns
        running = np.maximum.accumulate(stamps)
        if latest is not None:
            running = np.maximum(running, latest)
        newest = int(running[-1])
        if margin_ns is None:
            # each stamp against the newest stamp before it
            if latest is None:
                before, current = running[:-1], stamps[1:]
            else:
                before, current = np.concatenate(([latest], running[:-1])), stamps
            self.duplicates += int(np.count_nonzero(current == before))
            self.out_of_order += int(np.count_nonzero(current < before))
        self.latest_ns = newest
        self._unstage()
        self._append(stamps, values)
        if margin_ns is not None:
            self.trim_before(newest - margin_ns)
            self.reset_counters()

    def trim_before(self, stamp_ns: int):
        if self._trim_ns is not None and stamp_ns < self._trim_ns:
            self._settle()  # a lower threshold: the pending one first (it covers fewer samples)
        if self._trim_ns is None or stamp_ns >= self._trim_ns:
            self._trim_ns = stamp_ns
            self._trim_upto = self._base + self._hi + len(self._st)

    def drop_first(self, n: int):
        """Drop the n oldest samples (`trim_before` when the caller knows how many go)."""
        self._settle()
        self._lo = min(self._hi, self._lo + int(n))

    def restart(self):
        """Forget everything: the sender's clock went back (a new run), old samples are void."""
        self.__init__()

    def reset_counters(self):
        self.out_of_order = 0
        self.duplicates = 0

    # ---- storage -------------------------------------------------------------------------------
    def _settle(self):
        """Staged samples into the arrays, then the pending trim."""
        self._unstage()
        self._apply_trim()

    def _apply_trim(self):
        if self._trim_ns is None:
            return
        upto = max(self._lo, min(self._hi, self._trim_upto - self._base))
        below = self._t[self._lo:upto] < self._trim_ns
        run = int(np.argmin(below)) if not below.all() else below.size
        self._lo += run
        if self._lo < upto or upto == self._trim_upto - self._base:
            self._trim_ns = None  # done: the run ended, or it reached the last sample it covers

    def _unstage(self):
        if self._st:
            n = len(self._st)
            # fromiter over the flattened tuples: a third of np.array's time on a list of tuples
            stamps = np.fromiter(self._st, np.int64, n)
            values = np.fromiter(itertools.chain.from_iterable(self._sv), np.float64, 3 * n).reshape(n, 3)
            self._st, self._sv = [], []
            self._append(stamps, values)

    def _append(self, stamps: np.ndarray, values: np.ndarray):
        k = stamps.size
        if self._hi + k > self._t.size:
            self._apply_trim()  # before copying: what is gone is not copied
            n = self._hi - self._lo
            cap = max(self._MIN_CAPACITY, 2 * (n + k))
            t, v = np.empty(cap, np.int64), np.empty((cap, 3))
            t[:n], v[:n] = self._t[self._lo:self._hi], self._v[self._lo:self._hi]
            # a new buffer, never an in-place move: views handed out by `columns` stay valid
            self._base += self._lo
            self._t, self._v, self._lo, self._hi = t, v, 0, n
        self._t[self._hi:self._hi + k] = stamps
        self._v[self._hi:self._hi + k] = values
        self._hi += k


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
    exit_x_m: float = math.nan      # front-axle x at which the crossing ends (L, or L + wheelbase)
    t_front_exit_ns: Optional[int] = None


class CrossingSegmenter:
    """Feed messages in; get `CrossingSegment`s out, each exactly once.

    `add_imu` and `add_position` take stamps in integer nanoseconds. `add_position` and `poll`
    return the crossings that became final; `flush` ends the data (end of a bag, node shutdown)
    and returns whatever was still open, marked incomplete.

    Whether a stream has stopped is decided from the stamps (the position stream
    `position_timeout_s` behind the IMU, an IMU stream `exit_wait_s` behind the others, ...),
    so a bag gives the same crossings however fast it is read. `silence_s` (stream name, or
    'position', -> seconds since a message of it was last received: the live node's wall clock,
    or replay's bag log time; both from vehicles.StreamClock) adds a second condition
    to each such rule: the stream must also have been silent that long. A reliable DDS reader
    delivers in order, so one lost packet holds a topic back until the writer repairs it
    (seconds under load): stamps then run ahead of a stream that is late, not stopped, and
    more so the faster the data are replayed.
    """

    def __init__(self, config: SegmenterConfig = SegmenterConfig(), vehicle_id: str = "",
                 silence_s: Optional[Callable[[str], float]] = None):
        self.config = config
        self.vehicle_id = vehicle_id
        self._silence_s = silence_s
        # body and axle always; rear_body / rear_axle from their first sample (two axles)
        self.streams: Dict[str, _Stream] = {name: _Stream() for name in STREAMS}
        # stream -> problem noted by the caller (e.g. two publishers on one topic), reported
        # with (and making invalid) the next crossing
        self.stream_problems: Dict[str, str] = {}
        self._hold_ns: Optional[int] = None
        self._late_positions = False
        self._pre_ns = int((config.gravity_window_s + 0.05) * 1e9)
        self.crossing: Optional[_Crossing] = None
        self.pending: List[_Crossing] = []      # exited, waiting for the IMU streams to catch up
        self.counters: Dict[str, int] = {}
        self.last_position: Optional[Tuple[int, str, float]] = None
        self._margin_ns = int(config.margin_s * 1e9)
        # off the bridge, IMU this far past the last position may belong to an entry not yet seen
        self._lag_ns = self._margin_ns - self._pre_ns
        self._max_crossing_ns = int(config.max_crossing_s * 1e9)
        self._reset_ns = int(config.clock_reset_s * 1e9)
        # Crossings closed while IMU data was being added (position stream stopped, too long):
        # handed out by the next add_position / poll / flush, oldest first.
        self._ready: List[CrossingSegment] = []
        # IMU silences off the bridge (end stamp, length) over SILENCE_NOTE_S: a crossing's
        # ``imu_silence_s`` is the longest one since the previous crossing (a stop long enough
        # for the payload to change); by stamp, so a recording fed all at once says the same
        self._silences: List[Tuple[int, int]] = []

    # ---- input ---------------------------------------------------------------------------------
    def _stream(self, stream: str) -> _Stream:
        s = self.streams.get(stream)
        if s is None:
            if stream not in ALL_STREAMS:
                raise KeyError(stream)
            s = self.streams[stream] = _Stream()
        return s

    def _silent(self, names, seconds: float) -> bool:
        """Nothing received on any of these streams for `seconds` (by the clock behind
        `silence_s`: the live node's wall clock, replay's bag log time); True without one (the
        stamps decide alone)."""
        return self._silence_s is None or all(self._silence_s(n) > seconds for n in names)

    def hold(self, since_ns: Optional[int]) -> None:
        """Keep every IMU sample from `since_ns` on while no crossing is open (None: the usual
        rolling margin again). For a position that comes late by design: a GNSS fit emits the
        crossing's positions after the vehicle has left the bridge."""
        self._hold_ns = None if since_ns is None else int(since_ns)

    def _margin_behind(self, newest_ns: int, position_ns: int) -> int:
        """The margin while the last position is further behind the IMU than `margin_s` allows
        for. Live, a position stream that is late (still heard, see `silence_s`) may yet reveal
        an entry at any stamp after its last one: keep what that entry would need (at most
        `max_crossing_s`). Without `silence_s`, or for a silent stream: the margin."""
        if self._silent(("position",), self.config.position_timeout_s):
            return self._margin_ns
        return min(newest_ns - position_ns + self._pre_ns, self._max_crossing_ns)

    def _margin_for(self, newest_ns: int) -> int:
        if self._hold_ns is None:
            return self._margin_ns
        return max(self._margin_ns, newest_ns - self._hold_ns)

    def add_imu(self, stream: str, stamp_ns: int, value) -> None:
        """One sample: `value` is (x, y, z) of linear_acceleration as sent, or a bare z."""
        s = self.streams.get(stream) or self._stream(stream)
        stamp_ns = int(stamp_ns)
        # the live node's fast path hands a tuple of three floats (struct.unpack): kept as is
        if type(value) is not tuple or len(value) != 3:
            value = _xyz(value)
        if self.crossing is None and not self.pending:
            if s.latest_ns is not None and stamp_ns - s.latest_ns > SILENCE_NOTE_NS:
                self._silences.append((stamp_ns, stamp_ns - s.latest_ns))
            if s.latest_ns is not None and stamp_ns < s.latest_ns - self._reset_ns:
                s.restart()  # the sender's clock went back (e.g. a new simulator run)
            if self._hold_ns is None:   # the usual case, spared a call (the live hot path)
                lp = self.last_position
                if lp is None or stamp_ns - lp[0] <= self._lag_ns:
                    s.add_rolling(stamp_ns, value, self._margin_ns)
                else:
                    newest = stamp_ns if s.latest_ns is None else max(stamp_ns, s.latest_ns)
                    s.add_rolling(stamp_ns, value, self._margin_behind(newest, lp[0]))
            else:
                newest = stamp_ns if s.latest_ns is None else max(stamp_ns, s.latest_ns)
                s.add_rolling(stamp_ns, value, self._margin_for(newest))
        else:
            s.add(stamp_ns, value)
            self._check_stalled(s.latest_ns)

    def add_imu_batch(self, stream: str, stamps_ns, values) -> None:
        """`add_imu` of each (stamp, value) in turn, in one call (bag replay).

        Exactly the per-sample semantics: out-of-order and duplicate stamps are counted
        against the newest stamp before each sample, and off the bridge (no crossing open or
        pending - which no IMU sample changes) the rolling margin is trimmed and the counters
        reset after every sample. The arrays are copied; the work is deferred and vectorised.
        """
        s = self._stream(stream)
        stamps = _copy_1d(stamps_ns, np.int64)
        vals = _xyz_columns(values)
        if stamps.size != vals.shape[0]:
            raise ValueError(f"add_imu_batch: {stamps.size} stamps but {vals.shape[0]} values")
        while stamps.size:
            idle = self.crossing is None and not self.pending
            if not idle:
                s.add_batch(stamps, vals, None)
                self._check_stalled(s.latest_ns)
                if self.crossing is None and not self.pending:
                    # closed by this batch: what add_imu's per-sample trimming would have left
                    s.trim_before(s.latest_ns - self._margin_for(s.latest_ns))
                    s.reset_counters()
                break
            # Off the bridge a clock that goes back by more than clock_reset_s restarts the stream,
            # as in add_imu: split the batch there.
            before = np.maximum.accumulate(stamps)
            if s.latest_ns is not None:
                before = np.maximum(before, s.latest_ns)
            prior = np.concatenate(([s.latest_ns if s.latest_ns is not None else stamps[0]], before[:-1]))
            for k in np.flatnonzero(stamps - prior > SILENCE_NOTE_NS):
                self._silences.append((int(stamps[k]), int(stamps[k] - prior[k])))
            if len(self._silences) > 256:   # bounded: the longest ones are what counts
                self._silences = sorted(self._silences, key=lambda e: e[1])[-128:]
            jumps = np.flatnonzero(stamps < prior - self._reset_ns)
            if jumps.size and jumps[0] == 0:
                s.restart()
                continue
            cut = int(jumps[0]) if jumps.size else stamps.size
            margin = self._margin_ns
            if self._hold_ns is not None:
                newest = int(before[cut - 1]) if cut else (s.latest_ns or 0)
                margin = self._margin_for(newest)
            s.add_batch(stamps[:cut], vals[:cut], margin)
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
            elif previous is not None and stamp_ns - previous[0] > self.config.position_timeout_s * 1e9:
                # what the IMU stamps show in replay, when the stream resumes live
                self._abandon(c, "crossing cut short: the position stream stopped on the bridge")
            elif x_m < c.max_x_m - self.config.backwards_tolerance_m:
                self._abandon(c, f"crossing cut short: position went back from "
                                 f"{c.max_x_m:.2f} m to {x_m:.2f} m")
            elif x_m >= c.exit_x_m:
                c.positions.append((stamp_ns, x_m))
                if c.t_front_exit_ns is None:
                    c.t_front_exit_ns = _interpolate_crossing_time(c.positions[-2:], c.length_m)
                c.t_exit_ns = _interpolate_crossing_time(c.positions[-2:], c.exit_x_m)
                self.pending.append(c)
                self.crossing = None
            else:
                c.positions.append((stamp_ns, x_m))
                if x_m >= c.length_m and c.t_front_exit_ns is None:
                    c.t_front_exit_ns = _interpolate_crossing_time(c.positions[-2:], c.length_m)
                c.max_x_m = max(c.max_x_m, x_m)
                start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
                if stamp_ns - start > self._max_crossing_ns:
                    self._abandon(c, f"crossing longer than max_crossing_s={self.config.max_crossing_s} s")
        if self.crossing is None and math.isfinite(x_m):
            self._maybe_enter(previous, stamp_ns, bridge_id, float(x_m), out)
        out.extend(self.poll())
        return out

    # ---- replay's fast path: runs of positions that change nothing but the positions -----------
    def quiet_run_length(self, stamps_ns: np.ndarray, xs_m: np.ndarray,
                         newest_imu_ns: np.ndarray) -> int:
        """How many of these next positions (all of the last position's bridge, in order)
        `add_position` would only record: inside an open crossing no exit (nor the front
        axle's), no reason to abandon it and no stall, given ``newest_imu_ns[i]``, the newest
        IMU stamp of this vehicle (any stream) added before position i; off the bridge with
        nothing open or pending, no entry. Replay takes such a run at once
        (`extend_quiet_run`) and adds the IMU samples after it: inside a crossing IMU
        samples are only kept, off it they are trimmed sample by sample whatever the batches,
        so the order does not matter."""
        if self._ready or self.pending or self._late_positions or self.last_position is None \
                or not stamps_ns.size:
            return 0
        c = self.crossing
        cfg = self.config
        finite = np.isfinite(xs_m)
        if c is None:
            if self._hold_ns is not None or not math.isfinite(self.last_position[2]):
                return 0
            before = np.concatenate(([self.last_position[2]], xs_m[:-1]))
            ok = finite & ((xs_m < 0.0) | (before >= 0.0))      # no entry (x passing 0)
        else:
            start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
            previous = np.concatenate(([self.last_position[0]], stamps_ns[:-1]))
            reach = np.maximum.accumulate(np.maximum(np.where(finite, xs_m, -np.inf), c.max_x_m))
            limit = c.exit_x_m if c.t_front_exit_ns is not None else min(c.exit_x_m, c.length_m)
            ok = (finite & (stamps_ns > previous)
                  & (stamps_ns - previous <= cfg.position_timeout_s * 1e9)
                  & (xs_m >= np.concatenate(([c.max_x_m], reach[:-1])) - cfg.backwards_tolerance_m)
                  & (xs_m < limit)
                  & (stamps_ns - start <= self._max_crossing_ns)
                  # what IMU samples check (_check_stalled, poll), against the position before
                  & (newest_imu_ns - previous <= cfg.position_timeout_s * 1e9)
                  & (newest_imu_ns - start <= self._max_crossing_ns))
        return int(np.argmin(ok)) if not ok.all() else int(ok.size)

    def extend_quiet_run(self, stamps_ns: np.ndarray, xs_m: np.ndarray) -> None:
        """Take a run `quiet_run_length` accepted: what `add_position` does with each."""
        c = self.crossing
        if c is not None:
            c.positions.extend(zip(stamps_ns.tolist(), xs_m.tolist()))
            c.max_x_m = max(c.max_x_m, float(xs_m.max()))
        self.last_position = (int(stamps_ns[-1]), self.last_position[1], float(xs_m[-1]))

    def add_positions(self, samples) -> List[CrossingSegment]:
        """Position samples (stamp_ns, bridge_id, x_m) that come late by design - a GNSS fit
        emitted after the vehicle left the bridge (gnss.FixTracker): `add_position` of each,
        without taking the IMU streams being ahead for a stopped position stream; then `poll`."""
        out: List[CrossingSegment] = []
        self._late_positions = True
        try:
            for stamp_ns, bridge_id, x_m in samples:
                out += self.add_position(stamp_ns, bridge_id, x_m)
        finally:
            self._late_positions = False
        return out + self.poll()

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
        two_axles = any(self.streams[n].latest_ns is not None for n in ("rear_body", "rear_axle")
                        if n in self.streams)
        c.exit_x_m = length + (self.config.wheelbase_m if two_axles else 0.0)
        self.crossing = c
        for s in self.streams.values():
            s.reset_counters()
            if c.t_enter_ns is not None:
                # keep the gravity window before the entry, and the road of the rolling
                # margin (the approach a two-axle segment carries for the self-calibration)
                s.trim_before(c.t_enter_ns - max(self._pre_ns, self._margin_ns))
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
        if self.crossing is not None and self.last_position is not None and not self._late_positions:
            self._stop_open_crossing(max((s.latest_ns or 0) for s in self.streams.values()), idle)
        while self.pending:
            c = self.pending[0]
            latest = [s.latest_ns for s in self.streams.values() if s.latest_ns is not None]
            caught_up = len(latest) == len(self.streams) and min(latest) >= c.t_exit_ns
            behind = [n for n, s in self.streams.items() if s.latest_ns is None or s.latest_ns < c.t_exit_ns]
            # One stream is past the exit and another did not follow in time (it is missing).
            waited_out = (bool(latest) and max(latest) - c.t_exit_ns > self.config.exit_wait_s * 1e9
                          and self._silent(behind, self.config.exit_wait_s))
            # No IMU data is coming at all, while the vehicle has long left the bridge.
            abandoned = (self.last_position is not None
                         and self.last_position[0] - c.t_exit_ns > self.config.max_imu_lag_s * 1e9
                         and self._silent(behind, self.config.max_imu_lag_s))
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
        if self.last_position is None or self._late_positions:
            return
        if self._stop_open_crossing(newest_imu_ns) and self.pending:
            self._ready.extend(self.poll())

    def _stop_open_crossing(self, newest_imu_ns: int, idle: bool = False) -> bool:
        """The open crossing's stop rules against the newest IMU stamp (for `poll` and
        `_check_stalled`; `quiet_run_length` is their vectorised form): the position stream
        has stopped (IMU stamps `position_timeout_s` past the last position and the stream
        silent that long, or `idle`), or the crossing runs longer than `max_crossing_s`.
        Abandons it if so; returns whether the position stream has stopped."""
        timeout = self.config.position_timeout_s
        stalled = idle or (newest_imu_ns - self.last_position[0] > timeout * 1e9
                           and self._silent(("position",), timeout))
        c = self.crossing
        if c is not None:
            start = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
            if stalled:
                self._abandon(c, "crossing cut short: the position stream stopped on the bridge")
            elif newest_imu_ns - start > self._max_crossing_ns:
                self._abandon(c, f"crossing longer than max_crossing_s={self.config.max_crossing_s} s")
        return stalled

    def _take_ready(self) -> List[CrossingSegment]:
        ready = list(self._ready)
        self._ready.clear()  # in place: add_imu extends this very list with poll()'s result
        return ready

    def flush(self) -> List[CrossingSegment]:
        """End of data: finalise everything, marking an open crossing as cut short."""
        if self.crossing is not None:
            self._abandon(self.crossing, "crossing cut short: data ended on the bridge")
        return self.poll(idle=True)

    def _clock_offset_ns(self, stream: str) -> int:
        offsets = self.config.clock_offsets_s
        key = f"{self.vehicle_id}/{stream}"
        value = offsets.get(key, offsets.get(stream, 0.0))
        return int(round(value * 1e9))

    def _finalise(self, c: _Crossing) -> CrossingSegment:
        cfg = self.config
        t0 = c.t_enter_ns if c.t_enter_ns is not None else c.positions[0][0]
        t1 = c.t_exit_ns
        problems = [c.problem] if c.problem else []
        notes: List[str] = []
        stats: Dict[str, float] = {}
        raw = {}
        for name, s in self.streams.items():
            if name not in STREAMS and s.latest_ns is None:
                continue
            stats[f"n_{name}_out_of_order"] = s.out_of_order
            stats[f"n_{name}_duplicates"] = s.duplicates
            all_stamps, all_values = s.columns()
            if s.out_of_order:
                problems.append(f"{s.out_of_order} {name} stamps out of order")
            if s.duplicates:
                problems.append(f"{s.duplicates} duplicated {name} stamps")
            # What was used is dropped; later samples stay for the next crossing.
            later = np.flatnonzero(all_stamps >= t1 + 1)     # trim_before(t1 + 1), at once
            s.drop_first(int(later[0]) if later.size else all_stamps.size)
            s.reset_counters()
            # this stream's clock onto the position clock, then sorted (disorder is flagged above)
            stamps = all_stamps + self._clock_offset_ns(name)
            values = all_values
            increasing = np.diff(stamps) > 0
            if not increasing.all():    # the usual case is in order: no sort, no copy
                order = np.argsort(stamps, kind="stable")
                stamps, values = stamps[order], all_values[order]
                distinct = np.concatenate(([True], np.diff(stamps) > 0))
                stamps, values = stamps[distinct], values[distinct]
            on = (stamps >= t0) & (stamps <= t1)
            stats[f"n_{name}"] = int(np.count_nonzero(on))
            if not on.any():
                problems.append(f"no {name} samples on the bridge")
            problem = self.stream_problems.pop(name, None)
            if problem:
                problems.append(problem)
            raw[name] = (stamps, values, on)
        # the analysis grid: the given rate, or the slowest stream's
        periods = {n: ingest.median_period_ns(st[on]) for n, (st, _, on) in raw.items()}
        known = [p for p in periods.values() if p]
        if cfg.sample_rate_hz > 0:
            period = int(round(1e9 / cfg.sample_rate_hz))
        else:
            period = max(known) if known else 0
        slowest = max((n for n in raw if periods[n]), key=lambda n: periods[n], default=None)
        first = None
        if slowest is not None:
            st = raw[slowest][0]
            k = int(np.searchsorted(st, t0))
            first = int(st[k]) if k < st.size else None
        grid = ingest.analysis_grid(t0, t1, period, first) if period else np.zeros(0, np.int64)
        gravity_from = t0 - int(cfg.gravity_window_s * 1e9)
        signals = {}
        verticals = {}
        n_expected = n_missing = n_filled = 0
        largest_gap = 0.0
        nonfinite = 0
        for name, (stamps, values, on) in raw.items():
            if not on.any():
                signals[name] = np.full(grid.size, np.nan)
                continue
            before = (stamps >= gravity_from) & (stamps < t0)
            source = "before the bridge"
            if np.count_nonzero(before) < 16:
                before, source = on, "on the bridge (none before it)"
            direction, why = ingest.gravity_direction(values[before])
            if direction is None:
                notes.append(f"{name}: no usable acceleration vector {source} ({why}); "
                             f"vertical = linear_acceleration.z as sent")
            elif source != "before the bridge":
                notes.append(f"{name}: gravity direction estimated {source}")
            vertical = ingest.project_vertical(values, direction)
            verticals[name] = (stamps, vertical)
            bad = ~np.isfinite(vertical)
            nonfinite += int(np.count_nonzero(bad & on))
            keep = ~bad
            r = ingest.resample_stream(stamps[keep], vertical[keep], grid, t0, t1, periods[name])
            signals[name] = r.values
            n_expected += r.n_expected
            n_missing += r.n_missing
            n_filled += r.n_filled
            largest_gap = max(largest_gap, r.largest_gap_s)
            stats[f"n_{name}_missing"] = r.n_missing
            stats[f"{name}_rate_hz"] = 1e9 / periods[name] if periods[name] else math.nan
            max_gap = max(cfg.max_gap_s, cfg.max_gap_periods * (periods[name] or 0) * 1e-9)
            if r.n_expected and (r.largest_gap_s > max_gap
                                 or r.n_missing > cfg.max_missing_fraction * r.n_expected):
                problems.append(
                    f"{r.n_missing} of {r.n_expected} {name} samples missing (largest gap "
                    f"{r.largest_gap_s * 1e3:.1f} ms; tolerated: gaps up to "
                    f"{max_gap * 1e3:.3g} ms, {cfg.max_missing_fraction:.2%} of the samples)")
        stats["n_expected"] = n_expected
        stats["n_missing"] = n_missing
        stats["n_filled"] = n_filled
        stats["largest_gap_s"] = largest_gap
        stats["n_nonfinite"] = nonfinite
        stats["grid_rate_hz"] = 1e9 / period if period else math.nan
        stats["imu_silence_s"] = max((g for end, g in self._silences if end <= t0), default=0) * 1e-9
        self._silences = [(end, g) for end, g in self._silences if end > c.t_exit_ns]
        if nonfinite:
            problems.append(f"{nonfinite} non-finite (NaN/Inf) samples")
        positions = np.fromiter(itertools.chain.from_iterable(c.positions), float,
                                2 * len(c.positions)).reshape(-1, 2)
        speed = float("nan")
        if len(positions) >= 2 and positions[-1, 0] > positions[0, 0]:
            speed = float(np.polyfit(positions[:, 0] * 1e-9, positions[:, 1], 1)[0])
        if not (math.isfinite(speed) and speed > 0):
            problems.append("no forward speed from the position stream")
        # the front axle's own crossing; the whole window (to the rear axle's exit) besides
        two_axles = any(n in raw for n in ("rear_body", "rear_axle"))
        window_t = np.zeros(0)
        window: Dict[str, np.ndarray] = {}
        approach_t, approach = np.zeros(0), {}
        front = np.ones(grid.size, bool)
        if two_axles:
            window_t = (grid - t0) * 1e-9
            window = {n: signals[n] for n in ALL_STREAMS if n in signals}
            t_front = c.t_front_exit_ns if c.t_front_exit_ns is not None else t1
            front = grid <= t_front
            stats["t_rear_exit_s"] = t1 * 1e-9
            t1 = t_front
            approach_t, approach = self._approach(verticals, grid, period, t0, periods)
        # Deduplicate problem strings but keep their order.
        problems = list(dict.fromkeys(p for p in problems if p))
        return CrossingSegment(
            bridge_id=c.bridge_id, crossing_index=c.index, t_enter_s=t0 * 1e-9, t_exit_s=t1 * 1e-9,
            speed_mps=speed, t_s=(grid[front] - t0) * 1e-9, body=signals["body"][front],
            axle=signals["axle"][front], problems=tuple(problems), stats=stats,
            vehicle_id=self.vehicle_id, notes=tuple(notes), window_t_s=window_t, window=window,
            approach_t_s=approach_t, approach=approach)

    def _approach(self, verticals, grid, period, t0, periods):
        """(times from the entry, stream -> vertical) of the road before the entry on the grid's
        phase, as far back as every stream reaches (at most ``margin_s``); empty if a stream
        is missing there or has a gap longer than the crossing's tolerance."""
        empty = (np.zeros(0), {})
        if not period or grid.size == 0 or set(verticals) != set(ALL_STREAMS):
            return empty
        start = max(int(st[np.isfinite(v)][0]) if np.isfinite(v).any() else t0 for st, v in verticals.values())
        start = max(start, int(grid[0]) - self._margin_ns)
        n = (int(grid[0]) - start) // period
        if n < 16:
            return empty
        agrid = int(grid[0]) - period * np.arange(n, 0, -1, dtype=np.int64)
        out = {}
        for name, (stamps, vertical) in verticals.items():
            keep = np.isfinite(vertical) & (stamps < grid[0] + period)
            r = ingest.resample_stream(stamps[keep], vertical[keep], agrid, int(agrid[0]), int(agrid[-1]),
                                       periods[name])
            max_gap = max(self.config.max_gap_s, self.config.max_gap_periods * (periods[name] or 0) * 1e-9)
            if r.largest_gap_s > max_gap or not np.all(np.isfinite(r.values)):
                return empty
            out[name] = r.values
        return (agrid - t0) * 1e-9, out


def _copy_1d(values, dtype) -> np.ndarray:
    if type(values) is np.ndarray and values.dtype == dtype and values.ndim == 1:
        return values.copy()
    return np.array(values, dtype=dtype).reshape(-1)


def _xyz(value) -> Tuple[float, float, float]:
    """A sample's (x, y, z): a bare number is z of a level mount (x = y = 0)."""
    if isinstance(value, (tuple, list, np.ndarray)):
        x, y, z = value
        return float(x), float(y), float(z)
    return 0.0, 0.0, float(value)


def _xyz_columns(values) -> np.ndarray:
    """(n, 3) float64 copy of values: (n, 3) vectors, or (n,) z of a level mount."""
    if type(values) is np.ndarray and values.dtype == np.float64 and values.ndim == 2 \
            and values.shape[1] == 3:
        return values.copy()
    a = np.array(values, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 3:
        return a
    a = a.reshape(-1)
    out = np.zeros((a.size, 3))
    out[:, 2] = a
    return out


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
