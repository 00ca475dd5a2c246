"""Measurement noise for what the sensors report (paper: 2 % random noise).

Additive white Gaussian noise with standard deviation ``ratio × rms(signal)``, the usual
"x % noise" convention in drive-by studies. Applied only to the reported accelerations,
never to the true response.
"""
from __future__ import annotations

import numpy as np


def add_noise(signal, ratio: float, rng: np.random.Generator) -> np.ndarray:
    """signal + N(0, (ratio · rms(signal))²); ratio = 0 returns a copy."""
    if not np.isfinite(ratio) or ratio < 0:
        raise ValueError(f"noise_ratio={ratio!r}: must be a number >= 0 (fraction of signal rms)")
    x = np.asarray(signal, dtype=float)
    if ratio == 0 or x.size == 0:
        return x.copy()
    rms = float(np.sqrt(np.mean(x * x)))
    return x + rng.normal(0.0, ratio * rms, size=x.shape)
