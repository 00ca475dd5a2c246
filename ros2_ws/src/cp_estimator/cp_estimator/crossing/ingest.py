"""From one IMU stream as recorded to one vertical signal on the crossing's analysis grid.

Pure numpy/scipy, no ROS; `segmentation.CrossingSegmenter._finalise` calls these per stream.

A real vehicle's IMUs are separate devices: each stream has its own stamps (rate, jitter, a
clock offset, a lost message now and then) and its own mounting. Per stream, in this order:

1. clock: ``stamp + clock_offset`` (a per-IMU parameter, measured once on the vehicle);
2. mounting: the gravity direction is the mean specific-force vector over the samples before
   the bridge (constant speed: the mean dynamic acceleration is ~0, so the mean is +g in the
   sensor's axes); the signal is the whole `linear_acceleration` vector projected on it
   (`gravity_direction`, `project_vertical`). An IMU whose vector is unusable there (x/y not
   finite, |mean| far from g) falls back to z, with a note;
3. gaps: on the stream's own stamps, a step over 1.5 median periods is a gap; its samples
   count as missing and the grid points inside it as filled (bridged by linear interpolation);
4. resampling onto the grid: linear interpolation (the analysis band, < 30 Hz, is far below
   any IMU rate, so interpolation error is nil there); where the stream is faster than the
   grid it is low-passed first (8th-order Butterworth, zero phase, at 0.4 x the grid rate) on
   its own uniform grid, so decimation does not alias.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

STANDARD_GRAVITY = 9.80665
#: |mean specific force| outside [lo, hi] x g before the bridge: the vector is not usable.
GRAVITY_NORM_RANGE = (0.7, 1.3)
#: a step between two stamps over this many median periods is a gap (lost samples).
GAP_FACTOR = 1.5
#: faster than the grid by this factor: anti-alias before resampling.
DECIMATE_FACTOR = 1.05


def gravity_direction(values: np.ndarray) -> Tuple[Optional[np.ndarray], str]:
    """(unit vector along the mean specific force, '') or (None, why it is unusable).

    ``values``: (n, 3) x, y, z of linear_acceleration as sent, before the bridge."""
    if values.shape[0] == 0:
        return None, "no samples before the bridge"
    finite = np.isfinite(values).all(axis=1)
    if finite.sum() < max(1, 0.5 * values.shape[0]):
        return None, "acceleration vector not finite"
    mean = values[finite].mean(axis=0)
    norm = float(np.sqrt(mean @ mean))
    lo, hi = GRAVITY_NORM_RANGE
    if not (lo * STANDARD_GRAVITY <= norm <= hi * STANDARD_GRAVITY):
        return None, f"|mean specific force| = {norm:.2f} m/s^2 is not gravity"
    return mean / norm, ""


def project_vertical(values: np.ndarray, direction: Optional[np.ndarray]) -> np.ndarray:
    """The specific force along `direction` (None: the z component as sent)."""
    if direction is None:
        return values[:, 2].copy()
    if direction[0] == 0.0 and direction[1] == 0.0:
        return values[:, 2] * direction[2]          # a level mount: z exactly, x/y unread
    return values @ direction


def median_period_ns(stamps_ns: np.ndarray) -> Optional[int]:
    """Median step of sorted stamps (ns), None with fewer than two distinct stamps."""
    if stamps_ns.size < 2:
        return None
    d = np.diff(stamps_ns)
    d = d[d > 0]
    if not d.size:
        return None
    if d.min() == d.max():
        # evenly stamped (a simulator's, a clean recording): what the rule below gives, without
        # the median's partition (~0.3 ms of the cut at 33 000 stamps)
        return int(d[0])
    median = float(np.median(d))
    # jitter makes the median of single steps noisy: the span over the steps it holds is not
    steps = float(np.sum(np.rint(d / median)))
    return int(round(float(stamps_ns[-1] - stamps_ns[0]) / steps)) if steps else int(round(median))


@dataclass(frozen=True)
class Resampled:
    values: np.ndarray        # on the grid
    n_expected: int           # stream samples expected over the crossing at its own rate
    n_missing: int            # of those, lost (inside gaps, or the stream not covering the ends)
    n_filled: int             # grid points inside a gap (bridged by interpolation)
    largest_gap_s: float      # longest span without a sample, over the crossing


def resample_stream(stamps_ns: np.ndarray, values: np.ndarray, grid_ns: np.ndarray,
                    t0_ns: int, t1_ns: int, period_ns: Optional[int] = None) -> Resampled:
    """`values` at sorted, distinct `stamps_ns` (which may extend beyond [t0, t1]) on `grid_ns`.

    ``period_ns``: the stream's period when the caller has measured it (over the crossing:
    `median_period_ns` is ~0.7 ms on 33 000 stamps, and the cut is on the report's latency);
    None: measured here over all of `stamps_ns`."""
    period = period_ns or median_period_ns(stamps_ns)
    if period is None or grid_ns.size == 0:
        return Resampled(np.full(grid_ns.size, np.nan), 0, 0, 0, float((t1_ns - t0_ns) * 1e-9))
    span = max(0, t1_ns - t0_ns)
    expected = int(round(span / period))
    # Steps that overlap the crossing, the ends included (a stream starting late or ending
    # early leaves the grid points there without data: a gap at the edge).
    edges = np.concatenate(([min(t0_ns, int(stamps_ns[0]))], stamps_ns, [max(t1_ns, int(stamps_ns[-1]))]))
    lo = np.maximum(edges[:-1], t0_ns)
    hi = np.minimum(edges[1:], t1_ns)
    steps = edges[1:] - edges[:-1]
    overlap = hi > lo
    inner = np.zeros(steps.size, bool)
    inner[1:-1] = True
    gap = overlap & (steps > GAP_FACTOR * period)
    # an edge step is a gap as soon as it is over one period (no sample there at all)
    gap[0] = overlap[0] and (stamps_ns[0] - t0_ns) > GAP_FACTOR * period
    gap[-1] = overlap[-1] and (t1_ns - stamps_ns[-1]) > GAP_FACTOR * period
    missing = 0
    largest = 0
    filled = 0
    if gap.any():
        g = np.flatnonzero(gap)
        covered = hi[g] - lo[g]
        largest = int(covered.max())
        # lost samples: inner gaps of k periods lost k - 1 samples; at an edge, span / period
        k = np.rint(covered / period).astype(np.int64)
        missing = int(np.sum(np.where(inner[g], np.maximum(k - 1, 0), k)))
        a = np.searchsorted(grid_ns, edges[g], side="right")
        b = np.searchsorted(grid_ns, edges[g + 1], side="left")
        filled = int(np.sum(np.maximum(b - a, 0)))
    steps_on = steps[overlap & inner]
    if steps_on.size:
        largest = max(largest, int(steps_on.max()))
    grid_period = int(grid_ns[1] - grid_ns[0]) if grid_ns.size > 1 else period
    if grid_period > DECIMATE_FACTOR * period and stamps_ns.size > 32:
        values = _anti_alias(stamps_ns, values, period, 0.4 * 1e9 / grid_period)
    k = int(np.searchsorted(stamps_ns, grid_ns[0]))
    if k + grid_ns.size <= stamps_ns.size and np.array_equal(stamps_ns[k:k + grid_ns.size], grid_ns):
        # the stream is on the grid (analysis_grid locks the grid to the reference stream's
        # phase): np.interp would return its samples unchanged (at x == xp[j] it takes fp[j])
        out = values[k:k + grid_ns.size].copy()
    else:
        out = np.interp(grid_ns.astype(np.float64), stamps_ns.astype(np.float64), values)
    return Resampled(out, expected, missing, filled, largest * 1e-9)


def _anti_alias(stamps_ns, values, period_ns, cutoff_hz):
    """Low-pass the stream on its own (near-)uniform grid; back at its own stamps."""
    from scipy.signal import butter, sosfiltfilt
    fs = 1e9 / period_ns
    t = stamps_ns.astype(np.float64)
    uniform = np.arange(t[0], t[-1] + 0.5 * period_ns, period_ns)
    x = np.interp(uniform, t, values)
    if not np.isfinite(x).all() or x.size < 64:
        return values
    sos = butter(8, cutoff_hz / (0.5 * fs), output="sos")
    mean = float(x.mean())
    y = sosfiltfilt(sos, x - mean, padtype="odd", padlen=min(x.size - 1, 3 * int(fs / cutoff_hz) + 64)) + mean
    return np.interp(t, uniform, y)


def analysis_grid(t0_ns: int, t1_ns: int, period_ns: int, first_ns: Optional[int]) -> np.ndarray:
    """Uniform stamps from the first reference sample at/after t0 (the entry when there is
    none) to t1. Phase-locked to the reference stream so that a stream already on the grid
    (the simulator's) is taken sample for sample, unchanged."""
    start = t0_ns if first_ns is None or first_ns < t0_ns or first_ns > t0_ns + period_ns * 4 else first_ns
    if t1_ns < start:
        return np.zeros(0, np.int64)
    n = (t1_ns - start) // period_ns + 1
    return start + period_ns * np.arange(n, dtype=np.int64)


def rate_label(period_ns: int) -> str:
    return f"{1e9 / period_ns:.6g} Hz" if period_ns else "n/a"


def isfinite_scalar(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)
