"""Two axles on one wheel path: cancel the road within one crossing.

Why: the CP of one axle is  c(t) ≈ v² h''(x(t)) + b(t)  (road share 26–142 × the bridge's
in RMS on the class-A road, RESULTS.md). A two-axle vehicle drives its rear wheel over the
same path d = wheelbase later, τ = d / v:

    c_f(t) = v² h''(x(t))     + b_f(t)
    c_r(t) = v² h''(x(t) − d) + b_r(t)

    r(t) = c_r(t) − c_f(t − τ) = b_r(t) − b_f(t − τ)          (road cancels exactly)

Both bridge terms are read at the same place x_r(t) = x_f(t − τ), τ apart in time. For a
mode a(x, t) = φ(x) q(t):  r(t) = φ(x_r(t)) [q(t) − q(t − τ)], so the bridge comes through
with the comb gain

    G(f) = |1 − e^{−i 2π f τ}| = 2 |sin(π f τ)|,   zeros every 1/τ = v/d Hz

(0.5 Hz at 2 m/s, 2.5 Hz at 10 m/s for d = 4 m; f1 = 5.66 Hz sits on a zero at
v = d f1 / k = 5.66, 7.55, 11.3 m/s ...). The spectrum is compensated by the regularised
inverse  G / (G² + ε²)  (``comb_floor`` = ε) and the dominant-peak rule of
``spectrum.identify_peak`` is applied in 3–12 Hz, as for the road-reference method. The
fusion (fusion.py) pools |R| with G as a weight instead (least squares over crossings),
which needs no regularisation where some crossing has G ≈ 0.

τ from the data: the road term is a wide-band signal shared by the two axles, so the
cross-correlation of c_r and c_f has a sharp peak at τ (width ~ 1/(v n_max)). Search
τ0 = d/v ± ``tau_search_frac``, integer lag at the maximum, parabolic refinement, then a
golden-section search of the band-limited residual energy within ±1 sample (the road
leaves v² h''' v δτ: a 100× cancellation needs v δτ ≲ 0.5 mm). The front CP is delayed
by a cubic spline (the CP is band-limited at 30 Hz and sampled at ≥ 1 kHz).

The window: the front CP from x_f = 0 to x_f = L + d (rear axle exits); the residual
exists where the rear axle is on the bridge (t ≥ t0 + τ), i.e. L / v seconds, the
duration of one axle's crossing.

Measured (cp_sim, class A 32e-6 m³, 0.8 m disk, two quarter cars 4 m apart, noise-free
CPs): tests/test_two_axle.py — road share of the residual vs the true bridge terms is
reduced ≥ 100× (see the test for the numbers at each speed).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from cp_estimator.signal.filters import zero_phase_butter
from cp_estimator.signal.derivatives import DerivativeConfig
from cp_estimator.signal.spectrum import FrequencyEstimate, Spectrum, SpectrumConfig, amplitude_spectrum, identify_peak


def _method_band() -> SpectrumConfig:
    return SpectrumConfig(band_low_hz=3.0, band_high_hz=12.0)


@dataclass(frozen=True)
class TwoAxleConfig:
    """Settings of the two-axle road cancellation.

    tau_search_frac: τ is searched in d/v · (1 ± this) (speed or wheelbase uncertainty).
    comb_floor: ε of the regularised inverse G/(G² + ε²) of the comb (G ∈ [0, 2]).
    energy_band_hz: band of the residual energy minimised when refining τ (the road's
        strong band; the bridge's f1 is tiny next to it).
    spectrum: search band and validity rule applied to the compensated residual spectrum.
    min_residual_s: a residual shorter than this is invalid (too short to resolve f1).
    edge_trim_periods: τ is estimated without the first and last this many periods of the CPs'
        band limit (``derivative.cutoff_hz``): their end transients sit at the same times in
        both CPs, not τ apart, and at 18–25 m/s pulled τ off by 0.2–0.3 ms (median; 8–70 µs
        without them, docs/traffic_speeds.md). 0: the whole window.
    """

    tau_search_frac: float = 0.2
    comb_floor: float = 0.5
    energy_band_hz: tuple = (0.5, 25.0)
    spectrum: SpectrumConfig = field(default_factory=_method_band)
    derivative: DerivativeConfig = field(default_factory=DerivativeConfig)
    min_residual_s: float = 0.5
    edge_trim_periods: float = 3.0

    @property
    def edge_trim_s(self) -> float:
        return self.edge_trim_periods / self.derivative.cutoff_hz

    def __post_init__(self) -> None:
        if not (np.isfinite(self.tau_search_frac) and 0.0 < self.tau_search_frac < 0.9):
            raise ValueError(f"tau_search_frac={self.tau_search_frac!r}: must be in (0, 0.9)")
        if not (np.isfinite(self.comb_floor) and 0.0 < self.comb_floor <= 2.0):
            raise ValueError(f"comb_floor={self.comb_floor!r}: must be in (0, 2]")
        lo, hi = self.energy_band_hz
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"energy_band_hz={self.energy_band_hz!r}: must be (low, high) with 0 <= low < high")
        if not isinstance(self.spectrum, SpectrumConfig):
            raise ValueError(f"spectrum={self.spectrum!r}: must be a SpectrumConfig")
        if not isinstance(self.derivative, DerivativeConfig):
            raise ValueError(f"derivative={self.derivative!r}: must be a DerivativeConfig")
        if not (np.isfinite(self.edge_trim_periods) and 0 <= self.edge_trim_periods <= 30):
            raise ValueError(f"edge_trim_periods={self.edge_trim_periods!r}: must be in [0, 30]")
        if not (np.isfinite(self.min_residual_s) and self.min_residual_s > 0):
            raise ValueError(f"min_residual_s={self.min_residual_s!r}: must be > 0 s")


@dataclass(frozen=True)
class TwoAxleResult:
    """One two-axle crossing. f_residual_hz is NaN unless residual_valid.

    t_residual_s / residual_mps2: r(t) = c_r(t) − c_f(t − τ) where the rear axle is on
    the bridge; spectrum: amplitude of r (Hann); compensated: A·G/(G² + ε²) on the
    same grid; comb_gain: G(f) = 2|sin(π f τ)| there. road_cancellation: RMS(c_r) /
    RMS(r) in the energy band (how much the subtraction removed; the bridge alone
    would give ~1).
    """

    tau_s: float
    tau_nominal_s: float
    xcorr_peak: float
    f_residual_hz: float
    residual_valid: bool
    reason: str
    estimate: FrequencyEstimate | None
    road_cancellation: float
    t_residual_s: np.ndarray = field(repr=False)
    residual_mps2: np.ndarray = field(repr=False)
    spectrum: Spectrum | None = field(repr=False, default=None)
    compensated: np.ndarray = field(repr=False, default=None)
    comb_gain: np.ndarray = field(repr=False, default=None)


def comb_gain(f_hz, tau_s: float) -> np.ndarray:
    """G(f) = |1 − e^{−i2πfτ}| = 2|sin(π f τ)|: what the two-axle difference does to the bridge."""
    return 2.0 * np.abs(np.sin(np.pi * np.asarray(f_hz, dtype=float) * float(tau_s)))


def delay(t_s: np.ndarray, y: np.ndarray, tau_s: float, t_eval: np.ndarray) -> np.ndarray:
    """y(t − τ) at t_eval by a cubic spline through (t_s, y) (NaN outside the record)."""
    cs = CubicSpline(t_s, y, extrapolate=False)
    return cs(np.asarray(t_eval) - tau_s)


def _band_pass(x: np.ndarray, fs: float, band: tuple) -> np.ndarray:
    """Zero-phase 4th-order Butterworth band-pass (no circular wrap of the record's ends)."""
    lo, hi = band
    return zero_phase_butter(x - x.mean(), fs, (lo if lo > 0 else 0.0, min(hi, 0.45 * fs)))


def estimate_delay(t_s, cp_front, cp_rear, tau0_s: float, fs_hz: float,
                   config: TwoAxleConfig = TwoAxleConfig()) -> tuple[float, float]:
    """τ (s) and the normalised cross-correlation peak (0–1) between rear and front CP."""
    t = np.asarray(t_s, dtype=float)
    k = int(round(config.edge_trim_s * fs_hz))
    max_lag = int(np.ceil(tau0_s * (1 + config.tau_search_frac) * fs_hz))
    if k and t.size - 2 * k >= 2 * max_lag:
        # the CPs' end transients out (config: edge_trim_periods), as long as the overlap at
        # the largest lag searched stays at least as long as that lag
        t, cp_front, cp_rear = t[k:-k], np.asarray(cp_front)[k:-k], np.asarray(cp_rear)[k:-k]
    f = _band_pass(np.asarray(cp_front, dtype=float), fs_hz, config.energy_band_hz)
    r = _band_pass(np.asarray(cp_rear, dtype=float), fs_hz, config.energy_band_hz)
    n = f.size
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    xc = np.fft.irfft(np.fft.rfft(r, nfft) * np.conj(np.fft.rfft(f, nfft)), nfft)  # xc[k] = Σ r[i+k] f[i]
    k_lo = max(1, int(np.floor(tau0_s * (1 - config.tau_search_frac) * fs_hz)))
    k_hi = min(n - 2, int(np.ceil(tau0_s * (1 + config.tau_search_frac) * fs_hz)))
    if k_hi <= k_lo:
        raise ValueError(f"tau0_s={tau0_s!r}: the delay search range is outside the record")
    seg = xc[k_lo:k_hi + 1]
    k = k_lo + int(np.argmax(seg))
    y0, y1, y2 = xc[k - 1], xc[k], xc[k + 1]
    den = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    tau_p = (k + float(np.clip(frac, -0.5, 0.5))) / fs_hz
    # normalised peak over the overlap
    ov_r, ov_f = r[k:], f[:n - k]
    peak = float(xc[k] / max(np.sqrt(np.sum(ov_r**2) * np.sum(ov_f**2)), 1e-300))

    # golden-section refinement of the residual energy on a fixed overlap, on the CPs as
    # given (a filter would add edge transients that differ between the two records)
    cs = CubicSpline(t, np.asarray(cp_front, dtype=float), extrapolate=False)
    m = t >= t[0] + tau_p + 2.0 / fs_hz
    te, re = t[m], np.asarray(cp_rear, dtype=float)[m]

    def energy(tau):
        d = re - cs(te - tau)
        d = d[np.isfinite(d)]
        return float(np.mean(d * d))

    a, b = tau_p - 1.0 / fs_hz, tau_p + 1.0 / fs_hz
    g = (np.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    ec, ed = energy(c), energy(d)
    for _ in range(30):
        if ec < ed:
            b, d, ed = d, c, ec
            c = b - g * (b - a)
            ec = energy(c)
        else:
            a, c, ec = c, d, ed
            d = a + g * (b - a)
            ed = energy(d)
    return 0.5 * (a + b), peak


def compensate(amplitude: np.ndarray, gain: np.ndarray, floor: float) -> np.ndarray:
    """A·G/(G² + ε²): the comb undone where G ≫ ε, damped to 0 near its zeros."""
    return amplitude * gain / (gain * gain + floor * floor)


def two_axle_residual(t_s, cp_front, cp_rear, speed_mps: float, wheelbase_m: float, fs_hz: float,
                      config: TwoAxleConfig = TwoAxleConfig()) -> TwoAxleResult:
    """Cancel the road of one two-axle crossing and identify the bridge peak of the residual.

    t_s: common sample times (s) of the window from front-axle entry to rear-axle exit;
    cp_front, cp_rear: each axle's band-limited CP (``process_crossing(...).cp_acc_mps2``);
    speed_mps, wheelbase_m: nominal, τ0 = d / v (refined from the data).
    Data problems give residual_valid False with a reason; bad arguments raise ValueError.
    """
    if not isinstance(config, TwoAxleConfig):
        raise ValueError(f"config={config!r}: must be a TwoAxleConfig")
    t = np.asarray(t_s, dtype=float)
    cf = np.asarray(cp_front, dtype=float)
    cr = np.asarray(cp_rear, dtype=float)
    if t.ndim != 1 or cf.shape != t.shape or cr.shape != t.shape:
        raise ValueError(f"t_s, cp_front, cp_rear: must be 1-D of equal length, got {t.shape}, {cf.shape}, {cr.shape}")
    for name, val in (("speed_mps", speed_mps), ("wheelbase_m", wheelbase_m), ("fs_hz", fs_hz)):
        if not (np.isscalar(val) and np.isfinite(val) and val > 0):
            raise ValueError(f"{name}={val!r}: must be finite and > 0")
    nan = float("nan")
    tau0 = wheelbase_m / speed_mps
    empty = np.zeros(0)

    def invalid(reason, tau=nan, peak=nan):
        return TwoAxleResult(tau, tau0, peak, nan, False, reason, None, nan, empty, empty)

    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(cf)) and np.all(np.isfinite(cr))):
        return invalid("non-finite samples in t_s or the CPs")
    if t.size < 16 or t[-1] - t[0] < tau0 * (1 + config.tau_search_frac) + config.min_residual_s:
        return invalid(f"window {t[-1] - t[0] if t.size else 0:.2f} s too short for tau0 = {tau0:.2f} s "
                       f"plus {config.min_residual_s:g} s of residual")
    tau, peak = estimate_delay(t, cf, cr, tau0, fs_hz, config)
    m = t >= t[0] + tau
    te = t[m]
    res = cr[m] - delay(t, cf, tau, te)
    ok = np.isfinite(res)
    te, res = te[ok], res[ok]
    if te.size < max(16, int(config.min_residual_s * fs_hz)):
        return invalid(f"residual has {te.size} samples, need {config.min_residual_s:g} s", tau, peak)
    num = _band_pass(cr[m][ok], fs_hz, config.energy_band_hz)
    den = _band_pass(res, fs_hz, config.energy_band_hz)
    cancel = float(np.sqrt(np.mean(num**2) / max(np.mean(den**2), 1e-300)))
    spec = amplitude_spectrum(res, fs_hz, config.spectrum)
    G = comb_gain(spec.frequencies_hz, tau)
    comp = compensate(spec.amplitude, G, config.comb_floor)
    cspec = Spectrum(spec.frequencies_hz, comp, spec.resolution_hz, spec.n_samples)
    est = identify_peak(cspec, config.spectrum)
    return TwoAxleResult(tau, tau0, peak, est.frequency_hz, est.valid, est.reason, est, cancel,
                         te, res, spec, comp, G)
