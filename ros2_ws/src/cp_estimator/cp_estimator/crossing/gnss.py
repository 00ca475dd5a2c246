"""vehicle/fix (sensor_msgs/NavSatFix, 1-20 Hz, metres of error) -> along-bridge position samples.

A bridge registry (YAML) names, per bridge id, the entry and exit joint coordinates and the span:

    sim_bridge:
      entry: [48.137000, 11.575000]     # lat, lon in degrees (WGS84) of the entry joint
      exit:  [48.137000, 11.575201]
      span_m: 15.0

(`bridges: {...}` around it is accepted too.) `FixTracker` map-matches each fix to the bridge it
is near (cp_msgs_py.geo.along_track_m: along = distance past the entry on the entry->exit
axis, cross = offset from it): a fix within `corridor_m` of the axis and from `approach_m`
before the entry to `approach_m` past the exit belongs to that bridge's zone (to every zone it
is in: bridges closer together than 2 x approach_m have zones that overlap, see FixTracker).
When the vehicle leaves the zone, a robust constant-speed fit (least squares, then fixes off by more than 3
robust sigmas dropped, three times) over the zone's fixes gives x(t) = x0 + v (t - tm), which
is emitted as position samples at `rate_hz` over the zone - the same samples
/vehicle/position would have carried, so the segmentation is unchanged.

Accuracy the segmentation needs: the crossing window is [t(x=0), t(x=L)]. An entry/exit time
off by dt shifts the window by v dt; for the frequency that matters little as long as it is a
small part of the crossing (say < 5 % of L: 0.75 m on 15 m). The fit over N fixes of sigma
s_m metres puts x at the joints within ~ 2 s_m / sqrt(N): 2 m fixes at 10 Hz over a 75 m zone at
2 m/s (~370 fixes) give ~0.2 m. A fix outage on the bridge is bridged by the same fit (constant
speed) if the fixes before and after the bridge cover both joints (at least `min_fixes`, at
least one before the entry and one past the exit); otherwise no positions are emitted for that
zone and the crossing is not cut (a note in `problems`). The fit's residual RMS and the fixes
used are in `last_fit`.

Until the zone is over, the IMU samples must stay buffered: `hold_since_ns` tells the
segmenter from when (CrossingSegmenter.hold).
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional, Tuple

import numpy as np

from cp_msgs_py.geo import along_track_m

from cp_estimator.registry.bridges import Bridge, parse_bridges


# the registry's entry is the site: bridge_id, entry, exit, span_m (registry/bridges.py parses it)
BridgeSite = Bridge


def sites(bridges: Dict[str, Bridge]) -> Dict[str, Bridge]:
    """The bridges a fix can be matched to: those with entry and exit joints."""
    return {k: b for k, b in bridges.items() if b.has_site}


def parse_registry(data) -> Dict[str, Bridge]:
    """The sites of a registry mapping (registry.bridges.parse_bridges: ValueError with the entry
    at fault); ValueError when no bridge has joints."""
    out = sites(parse_bridges(data))
    if not out:
        raise ValueError("bridge registry: no bridge has entry: [lat, lon] and exit: [lat, lon] "
                         "(vehicle/fix needs the joints)")
    return out


def robust_line_fit(t_s: np.ndarray, x_m: np.ndarray, rounds: int = 3):
    """(x at tm, v, tm, rms, mask of fixes kept): x = x0 + v (t - tm), outliers dropped."""
    keep = np.ones(t_s.size, bool)
    tm = float(t_s.mean())
    x0 = v = rms = math.nan
    for _ in range(rounds + 1):
        if keep.sum() < 2:
            break
        tt = t_s[keep] - tm
        v, x0 = np.polyfit(tt, x_m[keep], 1)
        res = x_m - (x0 + v * (t_s - tm))
        mad = float(np.median(np.abs(res[keep])))
        rms = float(np.sqrt(np.mean(res[keep] ** 2)))
        new = np.abs(res) <= max(3.0 * 1.4826 * mad, 1e-3)
        if (new == keep).all():
            break
        keep = new
    return float(x0), float(v), tm, rms, keep


class _Zone:
    """The fixes of one bridge's zone while the vehicle is in it."""

    def __init__(self):
        self.fixes: List[Tuple[int, float]] = []
        self.n_near = 0                         # fixes in its zone, whether they joined or not
        self.outside_since: Optional[int] = None


class FixTracker:
    """Fixes of one vehicle in, position samples (stamp_ns, bridge_id, x_m) out.

    Bridges closer together than their zones (an interchange, a viaduct then an overpass)
    have zones that overlap: a fix joins every zone it is in, each zone closes on its own
    once the vehicle is past ITS end, and each zone's samples (frame_id = its bridge) come
    out whole, one zone after the other in the order the zones started - the segmenter is
    one per vehicle and cuts one bridge at a time (the IMU samples stay held from the
    oldest open zone's first fix, `hold_since_ns`). A fix only joins the zones whose axis is
    within `near_m` of the nearest one's, so a parallel bridge (the other carriageway) does
    not take the fixes of the one driven; a zone that got fewer than half of the fixes in it
    is such a parallel road and is dropped.
    """

    def __init__(self, registry: Dict[str, BridgeSite], corridor_m: float = 15.0,
                 approach_m: float = 30.0, rate_hz: float = 50.0, min_fixes: int = 8,
                 max_zone_s: float = 120.0, extra_exit_m: float = 0.0, near_m: float = 5.0):
        self.registry = registry
        self.corridor_m = corridor_m
        self.approach_m = approach_m
        self.rate_hz = rate_hz
        self.min_fixes = min_fixes
        self.max_zone_s = max_zone_s
        self.extra_exit_m = extra_exit_m      # a two-axle crossing ends wheelbase later
        self.near_m = near_m
        self.zones: Dict[str, _Zone] = {}     # open zones by bridge id, in the order they opened
        # closed zones (first fix, bridge id, fixes) waiting for an earlier zone still open
        self._closed: List[Tuple[int, str, List[Tuple[int, float]]]] = []
        self.problems: List[str] = []
        self.last_fit: Optional[dict] = None
        self.n_fixes = 0
        # fix noise at the zone's edges: it ends after this long outside it
        self.leave_s = 2.0

    @property
    def zone(self) -> Optional[str]:
        """The oldest open zone's bridge id (None: in no zone)."""
        return next(iter(self.zones), None)

    @property
    def hold_since_ns(self) -> Optional[int]:
        """The first fix of the oldest zone open or waiting to be emitted (None: none)."""
        starts = [z.fixes[0][0] for z in self.zones.values()] + [e[0] for e in self._closed]
        return min(starts) if starts else None

    def _matches(self, lat, lon) -> Dict[str, Tuple[float, bool]]:
        """bridge id -> (along, joins) of every zone the fix is in; joins: its axis is within
        near_m of the nearest axis."""
        found = {}
        for site in self.registry.values():
            along, cross = along_track_m(lat, lon, site.entry, site.exit)
            along, cross = float(along), abs(float(cross))
            lo, hi = -self.approach_m, site.span_m + self.extra_exit_m + self.approach_m
            if cross <= self.corridor_m and lo <= along <= hi:
                found[site.bridge_id] = (along, cross)
        if not found:
            return {}
        nearest = min(c for _, c in found.values())
        return {k: (a, c <= nearest + self.near_m) for k, (a, c) in found.items()}

    def add_fix(self, stamp_ns: int, lat_deg: float, lon_deg: float, status: int = 0
                ) -> List[Tuple[int, str, float]]:
        """One fix; returns the position samples of the zones this fix ended (else [])."""
        self.n_fixes += 1
        if not (status >= 0 and math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return []                       # no fix: an outage, bridged by the fit
        stamp_ns = int(stamp_ns)
        matches = self._matches(lat_deg, lon_deg)
        ended = []
        for bridge_id, z in self.zones.items():
            inside = bridge_id in matches and matches[bridge_id][1]
            if inside:
                z.outside_since = None
            elif z.outside_since is None:
                z.outside_since = stamp_ns
            if (not inside and stamp_ns - z.outside_since >= self.leave_s * 1e9) \
                    or stamp_ns - z.fixes[0][0] > self.max_zone_s * 1e9:
                ended.append(bridge_id)
        out = self._close(ended)
        for bridge_id, (along, joins) in matches.items():
            z = self.zones.get(bridge_id)
            if z is None and joins:
                z = self.zones[bridge_id] = _Zone()
            if z is not None:
                z.n_near += 1
                if joins:
                    z.fixes.append((stamp_ns, along))
        return out

    def flush(self) -> List[Tuple[int, str, float]]:
        return self._close(list(self.zones))

    def _close(self, ended: List[str]) -> List[Tuple[int, str, float]]:
        """Close these zones; out come the samples of each closed zone whole, in the order the
        zones started, and only once every zone that started earlier has closed too: the
        segmenter finalises a crossing by dropping the IMU samples before its exit."""
        for bridge_id in ended:
            z = self.zones.pop(bridge_id)
            if len(z.fixes) * 2 < z.n_near:
                continue        # mostly nearer another bridge's axis: a parallel road
            self._closed.append((z.fixes[0][0], bridge_id, z.fixes))
        self._closed.sort(key=lambda e: e[0])
        oldest_open = min((z.fixes[0][0] for z in self.zones.values()), default=None)
        out: List[Tuple[int, str, float]] = []
        while self._closed and (oldest_open is None or self._closed[0][0] <= oldest_open):
            _, bridge_id, fixes = self._closed.pop(0)
            out += self._fit(bridge_id, fixes)
        return out

    def _fit(self, bridge_id: str, fixes: List[Tuple[int, float]]) -> List[Tuple[int, str, float]]:
        site = self.registry[bridge_id]
        t_ns = np.array([f[0] for f in fixes], np.int64)
        x = np.array([f[1] for f in fixes], float)
        end_x = site.span_m + self.extra_exit_m
        if x.max() < 0.0 or x.min() > end_x:
            return []           # near the bridge, never on it (a parallel road, the edge's noise)
        if t_ns.size < self.min_fixes or not (x.min() < 0.0 and x.max() > end_x):
            self.problems.append(
                f"{bridge_id}: {t_ns.size} fixes from x = {x.min():.1f} to {x.max():.1f} m do not cover "
                f"the bridge (need {self.min_fixes}, before the entry and past the exit): no crossing cut")
            return []
        t_s = (t_ns - t_ns[0]) * 1e-9
        x0, v, tm, rms, keep = robust_line_fit(t_s, x)
        if not (math.isfinite(v) and v > 0):
            self.problems.append(f"{bridge_id}: no forward speed from the fixes (v = {v:.2f} m/s)")
            return []
        self.last_fit = {"bridge_id": bridge_id, "speed_mps": v, "rms_m": rms,
                         "n_fixes": int(t_ns.size), "n_used": int(keep.sum())}
        step = int(round(1e9 / self.rate_hz))
        stamps = np.arange(int(t_ns[0]), int(t_ns[-1]) + 1, step, dtype=np.int64)
        xs = x0 + v * ((stamps - t_ns[0]) * 1e-9 - tm)
        return [(int(s), bridge_id, float(xv)) for s, xv in zip(stamps.tolist(), xs.tolist())]
