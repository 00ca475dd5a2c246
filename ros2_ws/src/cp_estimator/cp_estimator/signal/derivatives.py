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

Default: zero-phase Butterworth (``sosfiltfilt``, order 4, end-fit + odd
reflection pad; computed here without scipy, equal to it to ~1e-13, see
``_zero_phase``) then ``np.gradient`` twice, cut-off 30 Hz (the measured
optimum). Butterworth was kept over the equally accurate spectral scheme
because it needs no FFT-length bookkeeping. 30 Hz keeps the paper's plotted band 0–20 Hz (gain 0.96 at 20 Hz, 0.9997 at the 11.35 Hz
axle hop) and cuts the noise before 40 Hz (gain 0.09 at 40 Hz, 0.004 at
60 Hz), as DESIGN.md asks. The in-band (1–20 Hz) spectrum used for peak
search hardly depends on the cut-off once it is above the band.

Offsets: REP-145 accelerometers report specific force, i.e. +g on z at rest,
plus sensor bias. Before filtering, a least-squares straight line is removed
(``detrend='linear'``): it takes out g, a constant bias and a slow bias drift.
Removing the mean only (``'constant'``) is available. Over one crossing the
true mean acceleration is Δv/T ≈ 0, so nothing physical in 1–20 Hz is lost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from cp_estimator.signal.spectrum import BandLimit, next_fast_len_real

# No scipy on the default path ('butter', any detrend): ``import scipy.signal``
# is ~0.5 s of a fresh process (it pulls scipy.stats, interpolate, optimize),
# more than a whole replay of the demo bag should take. The Butterworth is
# designed in closed form and applied as its impulse response (cut where what
# is left is < 1e-17 of it) by FFT convolution with the initial conditions of
# ``scipy.signal.sosfiltfilt(..., padtype=None)``; tests/test_derivatives.py
# checks it against scipy to round-off. 'savgol' imports scipy.signal when used.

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
    fit, v_res, v_ext = _end_fit_matrices(n_fit, n_pad, degree)
    ends = []
    for seg in (x, x[::-1]):
        c = fit @ seg[:n_fit]
        res = seg[: n_pad + 1] - v_res @ c
        ends.append(2.0 * res[0] - res[n_pad:0:-1] + v_ext @ c)
    return np.concatenate([ends[0], x, ends[1][::-1]])


@lru_cache(maxsize=16)
def _end_fit_matrices(n_fit: int, n_pad: int, degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares polynomial fit on k = 0…n_fit−1 as a matrix (the same fit
    ``np.polynomial.polynomial.polyfit`` solves, to round-off) and the
    Vandermonde matrices that evaluate it at the residual and extension points.
    The same for every crossing, so cached. ``np.vander(..., increasing=True)`` is
    ``polyvander`` to the bit, without importing numpy.polynomial (~5 ms of a replay)."""
    def vander(k, deg):
        return np.vander(k, deg + 1, increasing=True)
    fit = np.linalg.pinv(vander(np.arange(n_fit, dtype=float), degree))
    v_res = vander(np.arange(n_pad + 1, dtype=float), degree)
    v_ext = vander(np.arange(-n_pad, 0, dtype=float), degree)
    return fit, v_res, v_ext


def _pad_samples(fs_hz: float, config: DerivativeConfig) -> int:
    return int(round(config.pad_cycles * fs_hz / config.cutoff_hz))


def _pad(x: np.ndarray, fs_hz: float, config: DerivativeConfig) -> np.ndarray:
    n_fit = int(round(config.end_fit_s * fs_hz)) if config.end_fit_s > 0 else 0
    return _extend(x, _pad_samples(fs_hz, config), n_fit, int(config.end_fit_degree))


# Truncate the impulse response where the rest of its |h| sum is below this
# fraction of the whole: far below float64 round-off of the filtered signal.
_IMPULSE_TAIL = 1e-17


@lru_cache(maxsize=32)
def _butter_impulse(order: int, cutoff_hz: float, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Impulse response h of the digital Butterworth low-pass and its tail sums.

    A Butterworth has |H|² = 1/(1 + (f/fc)^(2n)); run forward and backward its
    gain is |H|², i.e. exactly 0.5 at fc = cutoff_hz. Design as
    ``scipy.signal.butter(order, cutoff_hz, fs=fs_hz)``: analog poles on a
    circle of the pre-warped radius 2 fs tan(π fc/fs), bilinear transform, all
    n zeros at z = −1, unit gain at DC. h is cut where the remaining tail is
    < _IMPULSE_TAIL of Σ|h| or at the decay bound below, whichever is first
    (at 30 Hz / 2 kHz, order 4: ~1700 samples; at 300 Hz: ~200).
    tail[k] = Σ_{j>k} h[j] is what a constant input from −∞ (the steady-state
    initial condition of sosfiltfilt) adds to output sample k.
    """
    warped = 2.0 * fs_hz * math.tan(math.pi * cutoff_hz / fs_hz)
    k = np.arange(order)
    s_poles = warped * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
    z_poles = (2.0 * fs_hz + s_poles) / (2.0 * fs_hz - s_poles)
    gain = float(np.prod(1.0 - z_poles).real) / 2.0**order  # unit DC gain
    # Length: n poles of radius ≤ ρ decay at worst like x^(n−1)/(n−1)! e^(−x),
    # x = k(1 − ρ) (an n-fold pole); take x where that is < 1e-20.
    decay = -math.log(float(np.abs(z_poles).max()))
    x = 45.0
    while (order - 1) * math.log(x) - math.lgamma(order) - x > math.log(1e-20):
        x += 5.0
    m_len = int(math.ceil(x / decay)) + 8 * order
    # Sample H(z) = gain (1 + z⁻¹)^n / Π(1 − p z⁻¹) on an FFT grid ≥ 2 m_len long
    # and invert: the part of h beyond the grid that aliases back is < 1e-20,
    # and this is O(m log m), cheap enough to redo when fs changes by a hair
    # from one crossing to the next (fs is 1/median Δt of the stamps).
    n_grid = next_fast_len_real(2 * m_len)
    zinv = np.exp(-2j * np.pi * np.arange(n_grid) / n_grid)
    den = np.ones(n_grid, dtype=complex)
    for p in z_poles:
        den *= 1.0 - p * zinv
    h = np.fft.ifft(gain * (1.0 + zinv) ** order / den).real[:m_len].copy()
    cum_abs = np.cumsum(np.abs(h)[::-1])[::-1]
    m_keep = int(np.searchsorted(-cum_abs, -_IMPULSE_TAIL * cum_abs[0])) + 1
    h = h[:m_keep].copy()
    tail = np.append(np.cumsum(h[::-1])[::-1][1:], 0.0)
    return h, tail


@lru_cache(maxsize=8)
def _impulse_rfft(order: int, cutoff_hz: float, fs_hz: float, n_fft: int) -> tuple[np.ndarray, np.ndarray]:
    """rfft of h and of its tail sums at length n_fft (axle and body of one
    crossing have the same length, so the second channel is a cache hit)."""
    h, tail = _butter_impulse(order, cutoff_hz, fs_hz)
    return np.fft.rfft(h, n_fft), np.fft.rfft(tail, n_fft)


def _conv_len(target: int) -> int:
    """FFT length ≥ target for the long convolutions: a 2^a 3^b 5^c multiple of 256.

    Any length ≥ target gives the same result; a coarse set of lengths lets the
    next crossing (a few samples longer or shorter) reuse the cached rfft of h
    (``_impulse_rfft``) at ≤ 7 % more transform length.
    """
    return 256 * next_fast_len_real(-(-int(target) // 256))


def _conv_small(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Full linear convolution of two short arrays by FFT (np.convolve is O(len²))."""
    n = a.size + b.size - 1
    n_fft = next_fast_len_real(n)
    return np.fft.irfft(np.fft.rfft(a, n_fft) * np.fft.rfft(b, n_fft), n_fft)[:n]


def _causal(x: np.ndarray, order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Butterworth run forward over x, started in the steady state of x[0].

    Equals ``sosfilt(sos, x, zi=sosfilt_zi(sos) * x[0])``: that zi is the state
    left by x[0] held from −∞, i.e. y[k] = Σ_{j≤k} h[j] x[k−j] + x[0] tail[k].
    The convolution is circular of length ≥ n + len(h) − 1 so nothing wraps.
    """
    h, tail = _butter_impulse(order, cutoff_hz, fs_hz)
    n = x.size
    n_fft = _conv_len(n + h.size - 1)
    y = np.fft.irfft(np.fft.rfft(x, n_fft) * _impulse_rfft(order, cutoff_hz, fs_hz, n_fft)[0], n_fft)[:n]
    k = min(h.size, n)
    y[:k] += x[0] * tail[:k]
    return y


def _zero_phase(x: np.ndarray, order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Forward-backward Butterworth: ``sosfiltfilt(sos, x, padtype=None)``.

    Both passes in one FFT pair. With y_f = h ∗ x + x[0]·tail (the forward
    pass continued past the end, support n + M − 1), the backward pass is
        z[i] = Σ_j h[j] ŷ[i + j],  ŷ = y_f on [0, n), y_f[n−1] after
    (it starts in the steady state of its first sample, y[n−1]). Σ_j h[j] y_f[i+j]
    is irfft(Y_f · conj(H)); ŷ − y_f is non-zero only past the end, so the rest
    is a correction to the last M − 1 outputs from two short convolutions.
    """
    h, tail = _butter_impulse(order, cutoff_hz, fs_hz)
    n, m = x.size, h.size
    if n < 4 * m:  # short record: the plain two passes
        y = _causal(x, order, cutoff_hz, fs_hz)
        return _causal(y[::-1], order, cutoff_hz, fs_hz)[::-1]
    n_fft = _conv_len(n + m - 1)
    hf, tf = _impulse_rfft(order, cutoff_hz, fs_hz, n_fft)
    yf = np.fft.rfft(x, n_fft) * hf + x[0] * tf
    z = np.fft.irfft(yf * np.conj(hf), n_fft)[:n]
    # y_f[n−1 … n+m−2] from the last m samples (x[0]·tail is 0 there: n ≥ 4m)
    y_end = _conv_small(x[n - m :], h)[m - 1 :]
    d = y_end[0] - y_end[1:]  # ŷ − y_f at n … n+m−2
    z[n - m + 1 :] += _conv_small(d, h[::-1])[: m - 1]
    return z


def _butter_gain_sq(f_hz: np.ndarray, order: int, cutoff_hz: float) -> np.ndarray:
    """Forward-backward Butterworth gain |H(f)|² (0.5 at cutoff_hz)."""
    return 1.0 / (1.0 + (np.abs(f_hz) / cutoff_hz) ** (2 * order))


@lru_cache(maxsize=32)
def savgol_window(cutoff_hz: float, fs_hz: float, polyorder: int) -> int:
    """Odd window length whose Savitzky–Golay smoothing gain is 0.5 at cutoff_hz."""
    from scipy import signal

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
        xf = _zero_phase(xp, int(config.filter_order), float(config.cutoff_hz), float(fs_hz))
        d1 = np.gradient(xf, dt, edge_order=2)
        d2 = np.gradient(d1, dt, edge_order=2)
        sl = slice(k, k + x0.size)
        return xf[sl].copy(), d1[sl].copy(), d2[sl].copy()

    if config.method == "spectral":
        xp = _pad(x0, fs_hz, config)
        k = (xp.size - x0.size) // 2
        n = next_fast_len_real(xp.size)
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
    from scipy import signal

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
    return _zero_phase(xp, int(config.filter_order), float(config.cutoff_hz), float(fs_hz))[k : k + x.size].copy()
