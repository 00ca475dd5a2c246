"""One crossing in, one frequency estimate out — the function the live node,
bag replay and the offline study all call.

    body, axle (as measured, REP-145: may include +g and bias)
      → remove offset (linear detrend)                       derivatives.remove_offset
      → band limit + derivatives (cutoff_hz, zero-phase)     derivatives.band_limited_derivatives
      → CP by Eq. 5 / summed form / Eq. 6                    cp_response
      → discontinuity correction (optional, paper Fig. 10)   discontinuities
      → windowed FFT + dominant peak + validity              spectrum
    The axle and body signals get the same offset removal and band limit and
    the same identification, so the three frequencies are comparable.

Discontinuities are looked for in a wide band: a rigid-disk kink makes a
one-sample spike in the CP, but after the 30 Hz band limit it is a smooth
wavelet that adjacent-sample differences cannot see. So a second CP is built
with derivatives band-limited at ``discontinuity_cutoff_hz`` (300 Hz), cleaned
by ``remove_discontinuities``, and the band-limited change (cleaned − wide)
is added to the CP. Every step but the cleaning is linear, so this equals
band-limiting the cleaned wide CP; with nothing flagged the CP is exactly the
one built from band-limited derivatives.

Measured (tests/test_pipeline.py: Eq. 2 driven by a 5.66 Hz CP with 28
V-shaped kinks of 0.1 mm, 10 ms wide, no noise): without cleaning the CP peak
is lost (band edge, invalid); with cleaning at 100 / 300 / 600 Hz the
prominence is 2.2 / 10.2 / 11.3 → 300 Hz default. With 2 % white noise the
wide-band CP is noise: (2π·300 Hz)² amplification buries the spikes and the
cleaning no longer rescues the peak. That is a limit of the paper's method on
noisy data, not hidden here: the cleaning helps noise-free / low-noise CPs.

Data problems (NaN/Inf, length mismatch, too few samples, non-uniform time,
bad speed, sampling too slow for the band) give an invalid CrossingEstimate
with a reason; programmer errors (wrong types, non-1-D arrays, bad config)
raise ValueError.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cp_estimator.crossing.cp_response import FORMULAS, QuarterCar, cp_from_derivatives
from cp_estimator.crossing.rigid_body_cp import calibrated_cp
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives, low_pass, remove_offset
from cp_estimator.signal.discontinuities import remove_discontinuities
from cp_estimator.signal.spectrum import FrequencyEstimate, SpectrumConfig, identify_frequency

_EMPTY = np.zeros(0)


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the estimate depends on; defaults = paper values / measured choices.

    formula: 'eq5' (paper Eq. 5), 'summed' (ÿW + (Mw d²ÿW + Mv d²ÿV)/kT), 'eq6'.
    remove_discontinuities: paper's rigid-disk cleaning of the CP signal.
    discontinuity_cutoff_hz: band of the CP that is cleaned (clipped to 0.4 fs).
    discontinuity_threshold_factor: k in threshold = k × local median |Δx|.
    discontinuity_window_s: length of the blocks the local median is taken over.
    min_samples: fewer samples than this → invalid.
    max_dt_jitter_ratio: max |Δt − median Δt| / median Δt before the time base
        counts as non-uniform (a dropped sample is a jitter of 1.0).
    """

    vehicle: QuarterCar = field(default_factory=QuarterCar)
    derivative: DerivativeConfig = field(default_factory=DerivativeConfig)
    spectrum: SpectrumConfig = field(default_factory=SpectrumConfig)
    formula: str = "eq5"
    remove_discontinuities: bool = True
    discontinuity_cutoff_hz: float = 300.0
    discontinuity_threshold_factor: float = 10.0
    discontinuity_window_s: float = 0.2
    min_samples: int = 256
    max_dt_jitter_ratio: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, QuarterCar):
            raise ValueError(f"vehicle={self.vehicle!r}: must be a QuarterCar")
        if not isinstance(self.derivative, DerivativeConfig):
            raise ValueError(f"derivative={self.derivative!r}: must be a DerivativeConfig")
        if not isinstance(self.spectrum, SpectrumConfig):
            raise ValueError(f"spectrum={self.spectrum!r}: must be a SpectrumConfig")
        if self.formula not in FORMULAS:
            raise ValueError(f"formula={self.formula!r}: must be one of {FORMULAS}")
        if not isinstance(self.remove_discontinuities, (bool, np.bool_)):
            raise ValueError(f"remove_discontinuities={self.remove_discontinuities!r}: must be a bool")
        if not (np.isfinite(self.discontinuity_cutoff_hz) and self.discontinuity_cutoff_hz > self.derivative.cutoff_hz):
            raise ValueError(
                f"discontinuity_cutoff_hz={self.discontinuity_cutoff_hz!r}: must be finite and"
                f" > derivative.cutoff_hz={self.derivative.cutoff_hz!r}"
            )
        if not (np.isfinite(self.discontinuity_threshold_factor) and self.discontinuity_threshold_factor > 0):
            raise ValueError(
                f"discontinuity_threshold_factor={self.discontinuity_threshold_factor!r}: must be finite and > 0"
            )
        if not (np.isfinite(self.discontinuity_window_s) and self.discontinuity_window_s > 0):
            raise ValueError(f"discontinuity_window_s={self.discontinuity_window_s!r}: must be finite and > 0 s")
        if not (isinstance(self.min_samples, (int, np.integer)) and self.min_samples >= 16):
            raise ValueError(f"min_samples={self.min_samples!r}: must be an integer >= 16")
        if not (np.isfinite(self.max_dt_jitter_ratio) and 0.0 < self.max_dt_jitter_ratio < 1.0):
            raise ValueError(f"max_dt_jitter_ratio={self.max_dt_jitter_ratio!r}: must be in (0, 1)")


@dataclass(frozen=True)
class CrossingEstimate:
    """Result of one crossing. f_*_hz are NaN where the estimate is not valid.

    valid / reason refer to the bridge frequency, i.e. the CP estimate.
    Arrays (empty when the data were rejected): t_s and the band-limited,
    offset-free cp/axle/body accelerations in m/s²; spectra normalised to a
    peak of 1 on spectrum_frequencies_hz (0 … spectrum.plot_max_hz).
    """

    f_cp_hz: float
    f_axle_hz: float
    f_body_hz: float
    cp: FrequencyEstimate | None
    axle: FrequencyEstimate | None
    body: FrequencyEstimate | None
    valid: bool
    reason: str
    n_samples: int
    duration_s: float
    speed_mps: float
    fs_hz: float
    t_start_s: float
    t_end_s: float
    formula: str
    discontinuities_replaced: int
    t_s: np.ndarray = field(repr=False)
    cp_acc_mps2: np.ndarray = field(repr=False)
    axle_acc_mps2: np.ndarray = field(repr=False)
    body_acc_mps2: np.ndarray = field(repr=False)
    spectrum_frequencies_hz: np.ndarray = field(repr=False)
    cp_spectrum: np.ndarray = field(repr=False)
    axle_spectrum: np.ndarray = field(repr=False)
    body_spectrum: np.ndarray = field(repr=False)
    # the axle's band-limited snap (d²/dt² of its acceleration, m/s⁴): Eq. 5's Mw/kT term,
    # what a wrong tyre or axle mass leaves in the CP (fusion: FusionConfig.cp_error_terms)
    axle_snap_mps4: np.ndarray = field(repr=False, default_factory=lambda: _EMPTY)
    # the coefficient this CP puts on that snap (s²: Mw/kT of the parameters used, or the
    # calibrated α): the fusion bounds the CP error's share relative to it
    axle_snap_coef_s2: float = float("nan")


def _invalid(reason: str, n: int, speed_mps: float, formula: str, t_s: np.ndarray | None = None) -> CrossingEstimate:
    nan = float("nan")
    t0 = float(t_s[0]) if t_s is not None and t_s.size and np.isfinite(t_s[0]) else nan
    t1 = float(t_s[-1]) if t_s is not None and t_s.size and np.isfinite(t_s[-1]) else nan
    return CrossingEstimate(
        f_cp_hz=nan, f_axle_hz=nan, f_body_hz=nan, cp=None, axle=None, body=None,
        valid=False, reason=reason, n_samples=int(n),
        duration_s=(t1 - t0) if np.isfinite(t1 - t0) else nan,
        speed_mps=float(speed_mps) if np.isscalar(speed_mps) else nan,
        fs_hz=nan, t_start_s=t0, t_end_s=t1, formula=formula, discontinuities_replaced=0,
        t_s=_EMPTY, cp_acc_mps2=_EMPTY, axle_acc_mps2=_EMPTY, body_acc_mps2=_EMPTY,
        spectrum_frequencies_hz=_EMPTY, cp_spectrum=_EMPTY, axle_spectrum=_EMPTY, body_spectrum=_EMPTY,
    )


def _as_1d(name: str, x) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: must be a 1-D array of numbers ({exc})") from None
    if a.ndim != 1:
        raise ValueError(f"{name}: must be 1-D, got shape {a.shape}")
    return a


def process_crossing(
    t_s,
    body_acc,
    axle_acc,
    speed_mps: float,
    config: PipelineConfig = PipelineConfig(),
    coefficients=None,
    other_body_acc=None,
) -> CrossingEstimate:
    """Estimate the bridge frequency (CP) and the axle/body peaks for one crossing.

    t_s: sample times in s (uniform); body_acc, axle_acc: vertical accelerations
    in m/s² as measured (offset and +g allowed); speed_mps: vehicle speed,
    metadata only (the estimate does not depend on it).
    coefficients: (α, β_own, β_other) of this axle (a two-axle vehicle's self-calibrated θ,
    `calibration`) with ``other_body_acc`` the other end's body IMU on the same samples: the CP
    is then the summed form a + α ä_w + β_own ä_y + β_other ä_y,other (formula 'calibrated')
    instead of ``config.formula`` with ``config.vehicle``.
    """
    if not isinstance(config, PipelineConfig):
        raise ValueError(f"config={config!r}: must be a PipelineConfig")
    t = _as_1d("t_s", t_s)
    body = _as_1d("body_acc", body_acc)
    axle = _as_1d("axle_acc", axle_acc)
    f = config.formula if coefficients is None else "calibrated"
    other = None if coefficients is None else _as_1d("other_body_acc", other_body_acc)

    # --- data checks: each gives an invalid result the caller can report ----
    n = t.size
    if not (body.size == n and axle.size == n) or (other is not None and other.size != n):
        return _invalid(f"length mismatch: t {n}, body {body.size}, axle {axle.size} samples", min(n, body.size, axle.size), speed_mps, f, t)
    if n < config.min_samples:
        return _invalid(f"too few samples: {n} < min_samples={config.min_samples}", n, speed_mps, f, t)
    if not (np.isscalar(speed_mps) and np.isfinite(speed_mps) and speed_mps > 0):
        return _invalid(f"speed_mps={speed_mps!r}: must be finite and > 0", n, speed_mps, f, t)
    for name, a in (("t_s", t), ("body_acc", body), ("axle_acc", axle)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        if bad:
            return _invalid(f"{name} has {bad} NaN/Inf samples", n, speed_mps, f, t)
    dt = np.diff(t)
    dt_med = float(np.median(dt))
    if not dt_med > 0.0 or np.any(dt <= 0.0):
        return _invalid("time stamps are not strictly increasing", n, speed_mps, f, t)
    jitter = float(np.max(np.abs(dt - dt_med)) / dt_med)
    if jitter > config.max_dt_jitter_ratio:
        return _invalid(
            f"non-uniform sampling: max |dt - median| = {jitter:.3g} x median dt"
            f" (allowed {config.max_dt_jitter_ratio:g}; a dropped sample is 1)", n, speed_mps, f, t,
        )
    fs = 1.0 / dt_med
    dcfg = config.derivative
    if dcfg.cutoff_hz >= 0.4 * fs:
        return _invalid(f"sampling {fs:.1f} Hz too slow for cutoff_hz={dcfg.cutoff_hz:g} (need fs > 2.5 x cutoff)", n, speed_mps, f, t)

    # --- CP from band-limited derivatives; discontinuities found in a wide band
    def cp_of(dcfg_):
        axle_d_ = band_limited_derivatives(axle, fs, dcfg_)
        body_d_ = band_limited_derivatives(body, fs, dcfg_) if f != "eq6" else None
        if coefficients is None:
            return axle_d_, body_d_, cp_from_derivatives(f, axle_d_, body_d_, config.vehicle)
        # (α, β_own, β_other) as the first axle's θ: own body first, the other end's second
        other_snap = band_limited_derivatives(other, fs, dcfg_)[2]
        return axle_d_, body_d_, calibrated_cp(coefficients, 0, axle_d_[0], axle_d_[2], body_d_[2], other_snap)

    axle_d, body_d, cp = cp_of(dcfg)
    n_rep = 0
    if config.remove_discontinuities:
        wide = DerivativeConfig(
            cutoff_hz=min(config.discontinuity_cutoff_hz, 0.4 * fs),
            method=dcfg.method, filter_order=dcfg.filter_order, pad_cycles=dcfg.pad_cycles,
            end_fit_s=dcfg.end_fit_s, end_fit_degree=dcfg.end_fit_degree,
            detrend=dcfg.detrend, savgol_polyorder=dcfg.savgol_polyorder,
        )
        cp_wide = cp_of(wide)[2]
        cleaned, n_rep = remove_discontinuities(
            cp_wide,
            config.discontinuity_threshold_factor,
            max(8, int(round(config.discontinuity_window_s * fs))),
        )
        if n_rep:
            # LP(cleaned) = LP(wide) + LP(cleaned − wide) and LP(wide) ≈ cp; adding only
            # the band-limited correction keeps cp untouched where nothing was flagged
            # and avoids re-filtering the noisy wide-band ends.
            cp = cp + low_pass(cleaned - cp_wide, fs, dcfg)
    axle_f = axle_d[0]
    body_f = body_d[0] if body_d is not None else low_pass(remove_offset(body, dcfg.detrend), fs, dcfg)

    # --- identification, the same on all three -----------------------------
    # all three are band-limited by dcfg's filter: their lines come from every D-th sample
    scfg, limit = config.spectrum, dcfg.band_limit()
    est_cp, sp_cp = identify_frequency(cp, fs, scfg, limit)
    est_ax, sp_ax = identify_frequency(axle_f, fs, scfg, limit)
    est_bd, sp_bd = identify_frequency(body_f, fs, scfg, limit)
    fq, a_cp = sp_cp.normalised(scfg.plot_max_hz)
    _, a_ax = sp_ax.normalised(scfg.plot_max_hz)
    _, a_bd = sp_bd.normalised(scfg.plot_max_hz)

    return CrossingEstimate(
        f_cp_hz=est_cp.frequency_hz, f_axle_hz=est_ax.frequency_hz, f_body_hz=est_bd.frequency_hz,
        cp=est_cp, axle=est_ax, body=est_bd,
        valid=est_cp.valid, reason=est_cp.reason,
        n_samples=n, duration_s=float(n * dt_med), speed_mps=float(speed_mps), fs_hz=fs,
        t_start_s=float(t[0]), t_end_s=float(t[-1]), formula=f, discontinuities_replaced=n_rep,
        t_s=t, cp_acc_mps2=cp, axle_acc_mps2=axle_f, body_acc_mps2=body_f,
        spectrum_frequencies_hz=fq, cp_spectrum=a_cp, axle_spectrum=a_ax, body_spectrum=a_bd,
        axle_snap_mps4=axle_d[2],
        axle_snap_coef_s2=float(coefficients[0]) if coefficients is not None
        else config.vehicle.axle_mass_kg / config.vehicle.tyre_stiffness_n_per_m,
    )
