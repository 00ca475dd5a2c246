"""Remove discontinuities from a CP signal (paper, "Considering the Interaction
Between the Tyre and the Pavement", Fig. 10).

With a rigid-disk wheel the contact point jumps from one asperity to the next;
the wheel path has kinks, and the CP acceleration (its second derivative) has
isolated spikes that a real, compliant tyre would not produce. The paper flags
them by "calculating the difference between adjacent points" and sets the
flagged points "to match the values of the adjacent points".

Rule used here:
    d[i] = x[i+1] − x[i]
    threshold[i] = k × local median(|d|)  (k = ``threshold_factor``, default 10)
    local median: medians of |d| over blocks of ``window_samples`` (default 400,
    0.2 s at 2 kHz), linearly interpolated between block centres;
    ``window_samples=None`` uses one global median.
    a difference with |d[i]| > threshold flags both of its end samples;
    each run of flagged samples is replaced by the straight line between the
    unflagged samples on either side (a run touching an end takes the value of
    its one unflagged neighbour).

Why k = 10: for a smooth, oversampled signal |d| ≈ |ẋ| dt, whose maximum is a
few times its median (√2 for one sine); for Gaussian noise the largest of
3·10⁴ differences is ≈ 6.4 × the median. k = 10 therefore leaves clean signals
and noise untouched and catches spikes an order of magnitude above the local
sample-to-sample change. The median (not the standard deviation) keeps the
threshold from being inflated by the spikes themselves.

Why a local median: a real CP is not stationary. On cp_sim's smooth-road
crossing (2 m/s, no noise) the wide-band CP carries decaying higher bridge
modes for ~1.2 s after entry; a global median flagged 307–324 genuine samples
there (max/median |d| ≈ 14), the 0.2 s local median flags none, and isolated
spikes are still caught (their block median ignores a few outliers).
"""
from __future__ import annotations

import numpy as np


def _local_scale(d: np.ndarray, window_samples: int | None) -> np.ndarray | float:
    if window_samples is None or d.size <= window_samples:
        return float(np.median(d))
    n_blk = d.size // window_samples
    blocks = d[: n_blk * window_samples].reshape(n_blk, window_samples)
    med = np.median(blocks, axis=1)
    centres = (np.arange(n_blk) + 0.5) * window_samples
    return np.interp(np.arange(d.size), centres, med)


def remove_discontinuities(
    x: np.ndarray, threshold_factor: float = 10.0, window_samples: int | None = 400
) -> tuple[np.ndarray, int]:
    """Return (cleaned copy of x, number of samples replaced)."""
    if not (np.isfinite(threshold_factor) and threshold_factor > 0.0):
        raise ValueError(f"threshold_factor={threshold_factor!r}: must be finite and > 0")
    if window_samples is not None and not (isinstance(window_samples, (int, np.integer)) and window_samples >= 8):
        raise ValueError(f"window_samples={window_samples!r}: must be None or an integer >= 8")
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"x: must be 1-D, got shape {x.shape}")
    if x.size < 3:
        return x.copy(), 0
    d = np.abs(np.diff(x))
    threshold = threshold_factor * _local_scale(d, window_samples)
    big = (d > threshold) & (threshold > 0.0)
    # threshold 0: a piecewise-constant stretch has no scale to judge jumps by
    if not big.any():
        return x.copy(), 0
    flagged = np.zeros(x.size, dtype=bool)
    flagged[:-1] |= big
    flagged[1:] |= big
    good = ~flagged
    if not good.any():
        return x.copy(), 0
    idx = np.arange(x.size)
    out = x.copy()
    # np.interp holds the end values outside the good range: a run touching an
    # end takes its neighbour's value, as the paper describes.
    out[flagged] = np.interp(idx[flagged], idx[good], x[good])
    return out, int(flagged.sum())
