"""Band-limited first and second time derivatives of measured accelerations.

Eq. 5 of the paper needs d(ÿ)/dt and d²(ÿ)/dt² of the measured body and axle
accelerations. Differentiating n times multiplies a component at f by (2πf)^n,
so broadband measurement noise grows by (2πf)² in the second derivative
(×6.3e4 at 40 Hz, ×3.9e7 at 1 kHz): the signal must be band-limited first.

All three terms of Eq. 5 (ÿ, dÿ/dt, d²ÿ/dt²) are taken from the SAME
band-limited signal. This matters: the CP formula cancels the vehicle modes
by adding terms of comparable size; if ÿW were left unfiltered while its
derivatives were filtered, the cancellation would fail wherever the filter
gain differs from 1. With one linear filter H applied to everything, the
computed CP is exactly H applied to the true CP.

Scheme chosen by measurement (``bench/derivative_study.py``)
----------------------------------------------------------
Test signal: 15 s at 2 kHz, eight sines 1.3–15 Hz (incl. 1.9, 5.66, 11.35 Hz)
plus +9.81 offset and white noise of 2 % of the signal RMS; truth = analytic
derivatives. NRMSE = RMS(error)/RMS(truth), mean of 3 noise seeds; "full" =
whole record, edges included; "int" = 0.5 s trimmed at each end. Cut-off =
frequency where the zero-phase gain is 0.5 (Butterworth order 4 run
forward-backward; spectral uses the same gain; Savitzky–Golay polyorder 4
with the window whose smoothing gain is 0.5 at the cut-off).

=======  ============  ============  ============  ===========
cut-off  butter d²     spectral d²   savgol d²     butter d¹
         full / int    full / int    full / int    full
=======  ============  ============  ============  ===========
15 Hz    0.406/0.407   0.406/0.406   0.582/0.563   0.333
20 Hz    0.076/0.074   0.075/0.074   0.290/0.263   0.061
25 Hz    0.019/0.016   0.019/0.015   0.140/0.132   0.013
30 Hz    0.015/0.011   0.015/0.011   0.074/0.071   0.007
35 Hz    0.018/0.016   0.019/0.016   0.046/0.043   0.007
40 Hz    0.024/0.022   0.024/0.022   0.034/0.030   0.009
60 Hz    0.060/0.060   0.061/0.060   0.049/0.048   0.016
=======  ============  ============  ============  ===========

Below ~25 Hz the filter eats the 15 Hz content (bias); above ~35 Hz the
(2πf)² noise dominates (variance). Savitzky–Golay's gentle roll-off attenuates
the pass band long before its 0.5 point, so its best (0.034 at 40 Hz) is
twice the Butterworth best (0.015 at 30 Hz) and lets noise through up to
40 Hz; it is also an O(N × window) convolution. Spectral and Butterworth
agree to 3 digits.

End effects (full vs int): a plain odd reflection keeps x and x' continuous
but flips x'', so the filtered second derivative sags near the ends. The
padding therefore fits a cubic to the end 20 ms and odd-reflects only the
residual. Measured gain: study d² at 30 Hz 0.0174 → 0.0152 (full record);
Eq. 5 on the quarter-car ODE (tests/qc_ode.py, 1–15 Hz CP, steady start)
full-record NRMSE 1.8 % → 0.37 % clean, 2.2 % → 1.3 % with 2 % noise.
Fit windows of 10–120 samples and degrees 2–4 were tried; cubic over 40–60
samples (at 2 kHz) was best; pad_cycles 1–6 made no difference.

Default: zero-phase Butterworth (``scipy.signal.sosfiltfilt`` of ``butter(order,
cutoff_hz, output='sos')``, over the end-fit + odd-reflection padded record) then
``np.gradient`` twice, cut-off 30 Hz (the measured optimum). Butterworth was kept
over the equally accurate spectral scheme because it needs no FFT-length
bookkeeping. 30 Hz keeps the paper's plotted band 0–20 Hz (gain 0.96 at 20 Hz,
0.9997 at the 11.35 Hz axle hop) and cuts the noise before 40 Hz (gain 0.09 at
40 Hz, 0.004 at 60 Hz), as DESIGN.md asks. The in-band (1–20 Hz) spectrum used
for peak search hardly depends on the cut-off once it is above the band.

Offsets: REP-145 accelerometers report specific force, i.e. +g on z at rest,
plus sensor bias. Before filtering, a least-squares straight line is removed
(``detrend='linear'``): it takes out g, a constant bias and a slow bias drift.
Removing the mean only (``'constant'``) is available. Over one crossing the
true mean acceleration is Δv/T ≈ 0, so nothing physical in 1–20 Hz is lost.
``remove_offset`` computes that line in closed form rather than by
``scipy.signal.detrend``'s least-squares solve because ``bench/bench_pipeline.py``
(``alternatives_ms``) measures 0.2–0.3 against 2–3 ms of CPU (11–12 ms wall on a
loaded host) for the four removals of its 15 s crossing: a third more on the
~7 ms analysis inside the ≤ 30 ms exit → report latency.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import fft, signal

from cp_estimator.signal.filters import zero_phase_butter
from cp_estimator.signal.spectrum import BandLimit

METHODS = ("butter", "spectral", "savgol")
DETRENDS = ("linear", "constant", "none")


@dataclass(frozen=True)
class DerivativeConfig:
    """How to band-limit and differentiate a sampled acceleration.

    cutoff_hz: frequency where the zero-phase gain is 0.5 (−6 dB).
    method: 'butter' (sosfiltfilt + np.gradient), 'spectral' (FFT ×(i2πf)^n
        × the same squared Butterworth gain), 'savgol' (Savitzky–Golay deriv).
    filter_order: Butterworth order (the zero-phase pass doubles it).
    pad_cycles: padding at each end, in periods of cutoff_hz; long enough for
        the filter transient to die out before the data.
    end_fit_s: length of the end segment fitted by a polynomial whose residual
        is odd-reflected (0 → plain odd reflection). Default 20 ms = 0.6 period
        of the 30 Hz cut-off: short enough for a cubic to follow the signal,
        long enough not to fit the noise (measured, module table).
    end_fit_degree: degree of that polynomial.
    detrend: 'linear' | 'constant' | 'none' offset removal before filtering.
    savgol_polyorder: polynomial order for method='savgol'.
    """

    cutoff_hz: float = 30.0
    method: str = "butter"
    filter_order: int = 4
    pad_cycles: float = 3.0
    end_fit_s: float = 0.02
    end_fit_degree: int = 3
    detrend: str = "linear"
    savgol_polyorder: int = 4

    def band_limit(self) -> BandLimit | None:
        """What the outputs' spectrum is known to be under (their gain above cutoff_hz):
        the Butterworth forward and backward, for 'butter' and 'spectral' (the same gain).
        None for 'savgol', whose stopband has side lobes."""
        if self.method == "savgol":
            return None
        return BandLimit(float(self.cutoff_hz), int(self.filter_order))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.cutoff_hz) and self.cutoff_hz > 0.0):
            raise ValueError(f"cutoff_hz={self.cutoff_hz!r}: must be finite and > 0 Hz")
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r}: must be one of {METHODS}")
        if not (isinstance(self.filter_order, (int, np.integer)) and 1 <= self.filter_order <= 12):
            raise ValueError(f"filter_order={self.filter_order!r}: must be an integer in [1, 12]")
        if not (np.isfinite(self.pad_cycles) and self.pad_cycles >= 0.0):
            raise ValueError(f"pad_cycles={self.pad_cycles!r}: must be finite and >= 0")
        if not (np.isfinite(self.end_fit_s) and self.end_fit_s >= 0.0):
            raise ValueError(f"end_fit_s={self.end_fit_s!r}: must be finite and >= 0 s")
        if not (isinstance(self.end_fit_degree, (int, np.integer)) and 1 <= self.end_fit_degree <= 5):
            raise ValueError(f"end_fit_degree={self.end_fit_degree!r}: must be an integer in [1, 5]")
        if self.detrend not in DETRENDS:
            raise ValueError(f"detrend={self.detrend!r}: must be one of {DETRENDS}")
        if not (isinstance(self.savgol_polyorder, (int, np.integer)) and 2 <= self.savgol_polyorder <= 8):
            raise ValueError(
                f"savgol_polyorder={self.savgol_polyorder!r}: must be an integer in [2, 8]"
            )


def remove_offset(x: np.ndarray, mode: str = "linear") -> np.ndarray:
    """Remove gravity / bias: least-squares line ('linear'), mean ('constant') or nothing."""
    if mode not in DETRENDS:
        raise ValueError(f"detrend={mode!r}: must be one of {DETRENDS}")
    x = np.asarray(x, dtype=float)
    if mode == "none":
        return x.copy()
    mean = x.mean(axis=-1, keepdims=True)
    n = x.shape[-1]
    if mode == "constant" or n < 2:
        return x - mean
    # least-squares line in closed form (what scipy.signal.detrend(type='linear')
    # solves with lstsq): slope = Σ tc·x / Σ tc², tc the centred sample index,
    # Σ tc² = n(n²−1)/12.
    # Σ tc·x by einsum, not x @ tc: OpenBLAS threads a dot product above 10⁴
    # elements, and on a loaded machine waking those threads cost 8–14 ms a
    # call (measured) against 10 µs single-threaded.
    tc = np.arange(n, dtype=float) - 0.5 * (n - 1)
    slope = np.einsum("...i,i->...", x, tc) / (n * (n * n - 1.0) / 12.0)
    return x - mean - np.multiply.outer(slope, tc)


def _check_fs(fs_hz: float, cutoff_hz: float) -> None:
    if not (np.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f"fs_hz={fs_hz!r}: must be finite and > 0 Hz")
    if cutoff_hz >= 0.5 * fs_hz:
        raise ValueError(
            f"cutoff_hz={cutoff_hz!r}: must be below the Nyquist frequency {0.5 * fs_hz:g} Hz"
        )


def _odd_pad(x: np.ndarray, n_pad: int) -> np.ndarray:
    """Odd reflection about each end point: keeps value and slope continuous."""
    n_pad = min(n_pad, x.size - 1)
    if n_pad <= 0:
        return x
    left = 2.0 * x[0] - x[n_pad:0:-1]
    right = 2.0 * x[-1] - x[-2 : -n_pad - 2 : -1]
    return np.concatenate([left, x, right])


def _extend(x: np.ndarray, n_pad: int, n_fit: int, degree: int) -> np.ndarray:
    """Pad both ends: local polynomial + odd reflection of the residual.

    A plain odd reflection flips the sign of x'' at the end point; the second
    derivative of the filtered signal then dips towards 0 near the ends, and
    Eq. 5 needs d²ÿ/dt². Fitting a polynomial of ``degree`` to the first/last
    ``n_fit`` samples and reflecting only the residual (whose curvature at the
    end is ~0) removes most of that jump (see the module table).
    """
    n_pad = min(n_pad, x.size - 1)
    if n_pad <= 0:
        return x
    if n_fit <= degree + 1 or n_fit > x.size:
        return _odd_pad(x, n_pad)
    P = np.polynomial.polynomial
    k_fit = np.arange(n_fit, dtype=float)
    k_res = np.arange(n_pad + 1, dtype=float)
    k_ext = np.arange(-n_pad, 0, dtype=float)
    ends = []
    for seg in (x, x[::-1]):
        c = P.polyfit(k_fit, seg[:n_fit], degree)
        res = seg[: n_pad + 1] - P.polyval(k_res, c)
        ends.append(2.0 * res[0] - res[n_pad:0:-1] + P.polyval(k_ext, c))
    return np.concatenate([ends[0], x, ends[1][::-1]])


def _pad_samples(fs_hz: float, config: DerivativeConfig) -> int:
    return int(round(config.pad_cycles * fs_hz / config.cutoff_hz))


def _pad(x: np.ndarray, fs_hz: float, config: DerivativeConfig) -> np.ndarray:
    n_fit = int(round(config.end_fit_s * fs_hz)) if config.end_fit_s > 0 else 0
    return _extend(x, _pad_samples(fs_hz, config), n_fit, int(config.end_fit_degree))


def _low_pass_padded(xp: np.ndarray, fs_hz: float, config: DerivativeConfig) -> np.ndarray:
    """The zero-phase Butterworth low-pass of an already padded record (no further padding)."""
    return zero_phase_butter(xp, fs_hz, (0.0, config.cutoff_hz), config.filter_order, padtype=None)


def _butter_gain_sq(f_hz: np.ndarray, order: int, cutoff_hz: float) -> np.ndarray:
    """Forward-backward Butterworth gain |H(f)|² (0.5 at cutoff_hz)."""
    return 1.0 / (1.0 + (np.abs(f_hz) / cutoff_hz) ** (2 * order))


@lru_cache(maxsize=32)
def savgol_window(cutoff_hz: float, fs_hz: float, polyorder: int) -> int:
    """Odd window length whose Savitzky–Golay smoothing gain is 0.5 at cutoff_hz."""
    f = np.array([cutoff_hz])
    best, best_err = polyorder + 3 - (polyorder % 2), np.inf
    w = polyorder + 2 + (polyorder + 1) % 2  # smallest odd window > polyorder
    while True:
        c = signal.savgol_coeffs(w, polyorder)
        _, h = signal.freqz(c, worN=f, fs=fs_hz)
        err = abs(abs(h[0]) - 0.5)
        if err < best_err:
            best, best_err = w, err
        elif abs(h[0]) < 0.5:
            break
        w += 2
        if w > 200001:
            break
    return best


def band_limited_derivatives(
    x: np.ndarray, fs_hz: float, config: DerivativeConfig = DerivativeConfig()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (x_f, dx_f/dt, d²x_f/dt²) of the offset-removed, band-limited signal.

    x_f = H * (x − offset) with H a zero-phase low-pass (gain 0.5 at cutoff_hz);
    the derivatives are those of x_f, so all three outputs see the same H.
    Units: [x], [x]/s, [x]/s².
    """
    _check_fs(fs_hz, config.cutoff_hz)
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 5:
        raise ValueError(f"x: must be 1-D with at least 5 samples, got shape {x.shape}")
    x0 = remove_offset(x, config.detrend)
    dt = 1.0 / fs_hz

    if config.method == "butter":
        xp = _pad(x0, fs_hz, config)
        k = (xp.size - x0.size) // 2
        xf = _low_pass_padded(xp, fs_hz, config)
        d1 = np.gradient(xf, dt, edge_order=2)
        d2 = np.gradient(d1, dt, edge_order=2)
        sl = slice(k, k + x0.size)
        return xf[sl].copy(), d1[sl].copy(), d2[sl].copy()

    if config.method == "spectral":
        xp = _pad(x0, fs_hz, config)
        k = (xp.size - x0.size) // 2
        n = fft.next_fast_len(xp.size, real=True)
        spec = np.fft.rfft(xp, n)
        f = np.fft.rfftfreq(n, dt)
        spec = spec * _butter_gain_sq(f, int(config.filter_order), config.cutoff_hz)
        iw = 2j * np.pi * f
        sl = slice(k, k + x0.size)
        xf = np.fft.irfft(spec, n)[sl]
        d1 = np.fft.irfft(spec * iw, n)[sl]
        d2 = np.fft.irfft(spec * iw * iw, n)[sl]
        return xf, d1, d2

    # savgol: polynomial fits in a sliding window; mode='interp' fits the ends.
    w = savgol_window(float(config.cutoff_hz), float(fs_hz), int(config.savgol_polyorder))
    w = min(w, x0.size - (1 - x0.size % 2))
    p = int(config.savgol_polyorder)
    if w <= p:
        raise ValueError(f"x: too short ({x0.size} samples) for a Savitzky–Golay window")
    xf = signal.savgol_filter(x0, w, p, deriv=0, delta=dt, mode="interp")
    d1 = signal.savgol_filter(x0, w, p, deriv=1, delta=dt, mode="interp")
    d2 = signal.savgol_filter(x0, w, p, deriv=2, delta=dt, mode="interp")
    return xf, d1, d2


def low_pass(x: np.ndarray, fs_hz: float, config: DerivativeConfig = DerivativeConfig()) -> np.ndarray:
    """Zero-phase band limit only (no offset removal), same H as the derivatives."""
    _check_fs(fs_hz, config.cutoff_hz)
    x = np.asarray(x, dtype=float)
    xp = _pad(x, fs_hz, config)
    k = (xp.size - x.size) // 2
    return _low_pass_padded(xp, fs_hz, config)[k : k + x.size].copy()
