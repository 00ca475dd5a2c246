"""Zero-phase Butterworth filtering: ``scipy.signal.sosfiltfilt`` of a ``butter(..., output='sos')``
design, the design cached per (order, band, rate).

The cache because the two-axle delay, the mode-1 fit and the derivatives filter many records
of every crossing with the same few designs, and ``butter`` costs ~0.4 ms a call.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import signal


@lru_cache(maxsize=32)
def butter_sos(order: int, low_hz: float, high_hz: float, fs_hz: float) -> np.ndarray:
    """``scipy.signal.butter`` in second-order sections: the band-pass low–high, or the
    low-pass at high when low is 0. Shared by every caller: not to be modified (scipy's
    sosfilt takes it as a writable buffer, so it cannot be made read-only)."""
    if low_hz > 0:
        return signal.butter(order, [low_hz, high_hz], btype="band", fs=fs_hz, output="sos")
    return signal.butter(order, high_hz, btype="low", fs=fs_hz, output="sos")


def zero_phase_butter(x, fs_hz: float, band: tuple, order: int = 4, axis: int = -1,
                      padtype: str | None = "odd") -> np.ndarray:
    """x filtered forward and backward by the order-``order`` Butterworth of ``band`` (Hz):
    ``sosfiltfilt(butter_sos(...), x, axis, padtype)``.

    band = (low, high): a band-pass; low = 0 gives the low-pass at high. Along ``axis``
    (each row of a 2-D array its own record). padtype: as ``sosfiltfilt`` (None: the caller
    has padded x itself). Raises ValueError when the record is not longer than the padding,
    as scipy does.
    """
    sos = butter_sos(int(order), float(band[0]), float(band[1]), float(fs_hz))
    return signal.sosfiltfilt(sos, np.asarray(x, dtype=float), axis=axis, padtype=padtype)
