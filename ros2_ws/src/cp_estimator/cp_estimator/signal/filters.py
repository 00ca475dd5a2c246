"""Zero-phase Butterworth filtering: ``scipy.signal.sosfiltfilt(butter(...), x)``, designed once.

The two-axle delay and the mode-1 fit filter 6–12 records of every crossing with the same
band-pass. scipy designs the filter (``butter``, ~1.9 ms) and solves for its steady-state
initial conditions (``sosfilt_zi``, ~0.6 ms) anew on every call: ~0.4 s of the 2.7 s a warm
replay of the demo bag took. Here both are cached per (order, band, fs) and the two ``sosfilt``
passes over the odd extension are the ones ``sosfiltfilt`` runs, so the output is the same to
the bit (tests/test_band_filters.py compares them).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=32)
def _design(order: int, low_hz: float, high_hz: float, fs_hz: float):
    """(sos, zi, padlen) as ``sosfiltfilt`` derives them (``padtype='odd'``, default padlen)."""
    from scipy import signal  # ~0.7 s to import on top of numpy: where a filter is first used
    if low_hz > 0:
        sos = signal.butter(order, [low_hz, high_hz], btype="band", fs=fs_hz, output="sos")
    else:
        sos = signal.butter(order, high_hz, btype="low", fs=fs_hz, output="sos")
    ntaps = 2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    zi = signal.sosfilt_zi(sos)
    zi.flags.writeable = False     # sos stays writable: scipy's sosfilt takes a writable view
    return sos, zi, 3 * ntaps


def zero_phase_butter(x, fs_hz: float, band: tuple, order: int = 4, axis: int = -1) -> np.ndarray:
    """x filtered forward and backward by the order-``order`` Butterworth of ``band`` (Hz).

    band = (low, high): a band-pass; low = 0 gives the low-pass at high. Along ``axis``
    (each row of a 2-D array its own record). Raises ValueError when the record is not
    longer than the padding (3 × the filter's taps), as scipy does.
    """
    from scipy import signal
    lo, hi = float(band[0]), float(band[1])
    sos, zi, padlen = _design(int(order), lo, hi, float(fs_hz))
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    n = x.shape[-1]
    if n <= padlen:
        raise ValueError(f"x: {n} samples, the filter needs more than {padlen} (its padding)")
    ext = np.concatenate((2 * x[..., :1] - x[..., padlen:0:-1], x,
                          2 * x[..., -1:] - x[..., -2:-padlen - 2:-1]), axis=-1)
    z = zi.reshape((len(sos),) + (1,) * (x.ndim - 1) + (2,))
    y, _ = signal.sosfilt(sos, ext, axis=-1, zi=z * ext[..., :1])
    y, _ = signal.sosfilt(sos, y[..., ::-1], axis=-1, zi=z * y[..., -1:])
    return np.moveaxis(y[..., ::-1][..., padlen:-padlen], -1, axis)
