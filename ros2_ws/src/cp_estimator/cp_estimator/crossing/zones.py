"""Bridge zones of a long drive: where the IMU data matters (geofenced recording, zone read).

A vehicle is in a bridge's zone from ``margin_m`` before the entry to ``margin_m`` past the exit
(past L + wheelbase for a two-axle vehicle is not needed: the margin is larger), decided

* from ``vehicle/position`` (frame_id = bridge id, x along it): x in [-margin, L + margin];
* from ``vehicle/fix`` with the registry's joints: the same interval of the along-track
  distance of :func:`cp_msgs_py.geo.along_track_m` (the map-matching of ``gnss.FixTracker``),
  within ``corridor_m`` of the bridge axis.

Bridges closer together than their zones have zones that overlap: a sample is in a zone when
it is in any bridge's (the union), so the recording or the read runs on from one bridge's zone
into the next without a hole (``gnss.FixTracker`` tracks such zones at once, each on its own).

Both are vectorised (a replay's first pass judges every fix of an hour at once) and used alike
by the recorder's ``geofence`` (one sample at a time) and replay's zone read
(:func:`zone_spans`: log-time intervals, then only the bag's chunks overlapping them are read).

The defaults, and why:

* ``DEFAULT_ZONE_MARGIN_M`` = 50 m: the GNSS tracker builds its zone from the fixes from
  ``approach_m`` = 30 m before the entry to 30 m past the exit and needs one fix before the
  entry and one past the exit, so its IMU hold (from its first zone fix − gravity_window_s
  − 1 s) starts at about −30 m; 20 m more is common road for the two-axle self-calibration
  (``crossing/calibration.py``: 1 s blocks, 8 needed: at 8 m/s each crossing gives ~2.5 s
  of road before and after, so a few crossings make a calibration).
* ``buffer_s`` (the recorder's rolling IMU buffer, flushed into the bag when a zone starts)
  = the segmenter's ``margin_s`` (5 s): whatever the speed, the IMU the segmenter keeps
  before an entry (its rolling margin, the gravity window, the GNSS hold pad of
  gravity_window_s + 1 s) is in the bag, and a fix stream as slow as 1 Hz, or arriving
  seconds behind the IMU, still opens the zone before its samples are dropped.
* replay's zone read pads each zone in log time by ``margin_s`` + ``gravity_window_s`` +
  1 s before and ``exit_wait_s`` + ``max_imu_lag_s`` after (:func:`zone_pad_ns`): what the
  segmenter may wait for around a crossing, so the zone read cuts what a full read cuts.
"""
from __future__ import annotations

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from cp_msgs_py.geo import along_track_m

DEFAULT_ZONE_MARGIN_M = 50.0
#: off-axis distance of a fix still on the bridge's road (gnss.FixTracker's corridor_m)
DEFAULT_CORRIDOR_M = 15.0


class ZoneGate:
    """In which bridge's zone a vehicle is, from its position or fix samples.

    ``lengths``: bridge id -> span (m), for vehicle/position; ``sites``: bridge id -> registry
    ``Bridge`` with entry/exit (``gnss.sites``), for vehicle/fix (None: fixes never match)."""

    def __init__(self, lengths: Dict[str, float], sites=None,
                 margin_m: float = DEFAULT_ZONE_MARGIN_M, corridor_m: float = DEFAULT_CORRIDOR_M):
        if not (margin_m >= 0.0):
            raise ValueError(f"zone_margin_m={margin_m!r}: must be >= 0 m")
        self.lengths = dict(lengths)
        self.sites = dict(sites or {})
        self.margin_m = float(margin_m)
        self.corridor_m = float(corridor_m)

    def at_positions(self, bridge_id: str, x_m) -> np.ndarray:
        """In the zone of ``bridge_id`` (bool per x); an unknown id is never a zone."""
        x = np.asarray(x_m, dtype=float)
        length = self.lengths.get(bridge_id)
        if length is None:
            return np.zeros(x.shape, bool)
        return (x >= -self.margin_m) & (x <= length + self.margin_m)

    def at_fixes(self, lat_deg, lon_deg) -> np.ndarray:
        """In some bridge's zone (bool per fix); a fix without a solution (NaN) is not."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        inside = np.zeros(lat.shape, bool)
        with np.errstate(invalid="ignore"):
            for site in self.sites.values():
                along, cross = along_track_m(lat, lon, site.entry, site.exit)
                inside |= ((np.abs(cross) <= self.corridor_m) & (along >= -self.margin_m)
                           & (along <= site.span_m + self.margin_m))
        return inside


def zone_pad_ns(config) -> Tuple[int, int]:
    """(before, after) log-time padding of a zone in ns, from a SegmenterConfig (see the
    module docstring)."""
    before = config.margin_s + config.gravity_window_s + 1.0
    after = config.exit_wait_s + config.max_imu_lag_s
    return int(before * 1e9), int(after * 1e9)


def spans_of(times_ns, inside, before_ns: int, after_ns: int, first_ns: int, last_ns: int
             ) -> List[Tuple[int, int]]:
    """Log-time intervals of the runs of ``inside`` (samples at sorted ``times_ns``): from the
    sample before a run's first (``first_ns`` if none) - before_ns to the sample after its
    last (``last_ns`` if none) + after_ns, merged where they overlap. The neighbours, because
    the zone began and ended somewhere between two samples."""
    t = np.asarray(times_ns, dtype=np.int64)
    inside = np.asarray(inside, dtype=bool)
    if not inside.any():
        return []
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    out = []
    for a, b in zip(starts.tolist(), ends.tolist()):
        lo = int(t[a - 1]) if a > 0 else first_ns
        hi = int(t[b + 1]) if b + 1 < t.size else last_ns
        out.append((lo - before_ns, hi + after_ns))
    return merge_spans(out)


def merge_spans(spans: Sequence[Tuple[int, int]]) -> List[Tuple[int, int]]:
    out: List[Tuple[int, int]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def overlaps(spans: Sequence[Tuple[int, int]], start_ns: int, end_ns: int) -> bool:
    """Whether [start, end] meets one of the (sorted, merged) spans."""
    if not spans:
        return False
    starts = [s[0] for s in spans]
    i = int(np.searchsorted(starts, end_ns, side="right")) - 1
    return i >= 0 and spans[i][1] >= start_ns
