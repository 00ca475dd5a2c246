"""White sensor noise through the band-limited derivatives (pure numpy/scipy).

A measured acceleration's noise is taken as white with a one-sided PSD level (measured where
the vehicle no longer responds, ``white_noise_psd``, or from the data sheet). After
``derivatives.band_limited_derivatives`` (zero-phase Butterworth of amplitude gain
G = 1/(1 + (f/fc)^(2 order)), then np.gradient, whose first-derivative gain is
D1 = sin(ω dt)/dt, second −D1²) its (cross-)covariances are spectral integrals
∫₀^{fs/2} psd G² D_p D_q cos(2π f lag) df (``filtered_noise_covariance``). Used by
crossing.calibration to correct the errors in variables of its regression.
"""
from __future__ import annotations

import numpy as np

from cp_estimator.signal.derivatives import DerivativeConfig


def white_noise_psd(x, fs_hz: float, band_hz: tuple) -> float:
    """One-sided PSD level ((m/s²)²/Hz) of x in band_hz: the median of a Welch estimate there
    (the median ignores a few lines of vibration; the vehicle's response is far below)."""
    from scipy import signal

    x = np.asarray(x, dtype=float)
    lo, hi = band_hz
    if hi >= 0.5 * fs_hz or x.size < 256:
        raise ValueError(f"noise band {band_hz!r} Hz: needs fs > {2 * hi:g} Hz and >= 256 samples")
    f, p = signal.welch(x - x.mean(), fs_hz, nperseg=min(1024, x.size))
    sel = (f >= lo) & (f <= hi)
    return float(np.median(p[sel]))


def noise_grid(fs_hz: float, deriv: DerivativeConfig):
    """(f, G, D1) on 0 … fs/2: the zero-phase Butterworth's amplitude gain and np.gradient's
    first-derivative gain sin(ω dt)/dt (its second derivative is −D1²)."""
    f = np.linspace(0.0, 0.5 * fs_hz, 20001)
    dt = 1.0 / fs_hz
    G = 1.0 / (1.0 + (f / deriv.cutoff_hz) ** (2 * deriv.filter_order))
    return f, G, np.sin(2 * np.pi * f * dt) / dt


def filtered_noise_covariance(psd: float, fs_hz: float, deriv: DerivativeConfig, lag_s: float = 0.0) -> np.ndarray:
    """E[n_p(t) n_q(t + lag)] for p, q ∈ (0: filtered value, 1: filtered second derivative) of
    white noise of one-sided PSD ``psd`` after ``band_limited_derivatives`` (zero-phase
    Butterworth of amplitude gain G = 1/(1 + (f/fc)^(2 order)), np.gradient twice:
    −(sin(ω dt)/dt)²):  ∫₀^{fs/2} psd G² D_p D_q cos(2π f lag) df."""
    f, G, d1 = noise_grid(fs_hz, deriv)
    d2 = -d1 * d1
    w = psd * G * G * np.cos(2 * np.pi * f * lag_s)
    D = (np.ones_like(f), d2)
    out = np.empty((2, 2))
    for p in range(2):
        for q in range(2):
            out[p, q] = np.trapezoid(w * D[p] * D[q], f)
    return out
