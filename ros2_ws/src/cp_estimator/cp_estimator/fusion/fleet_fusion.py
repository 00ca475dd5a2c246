"""Fuse the evidence of all crossings of a bridge (all vehicles) into one f1 with a CI,
a baseline and a damage alarm. Pure numpy; the estimator node, replay and the fleet
trials (cp_sim/study/fleet_trials.py) all call ``FleetFusion.add``.

Per crossing (``CrossingEvidence``, built by ``evidence_from_estimates`` from the
pipeline's per-axle ``CrossingEstimate``):

* two-axle: the road cancelled within the crossing (two_axle.py), residual
  r = c_r(t) − c_f(t − τ); its amplitude spectrum A_i(f) and the comb gain
  G_i(f) = 2|sin(π f τ_i)| are kept. That part depends on the crossing alone
  (``two_axle_profile``): the fleet command computes it where the bag is replayed.
* single-axle: the road learned from the bridge's other single-axle crossings
  (road_learning.py, leave one out, aligned by the road's own signature);
  A_i(f) from the residual, G_i = 1. Recomputed for the crossings in the current
  window after every new crossing (the learned road improves).

Per-crossing evidence A_i(f) on one candidate grid, two methods (``FusionConfig.method``):

* 'modal_fit' (default): the mode-1 output-error profile of modal_fit.py — the fraction
  of the residual's band energy explained by mode 1 of the span driven by the
  vehicle's own measured tyre force(s), candidates f over the prior band, G_i = 1
  (bands per bridge from the registry, bridge_settings.py; 3–12 and 4–8 Hz for Table 1). The comb, the moving
  contact's modulation and the forced response are in the model.
* 'spectrum': the residual's amplitude spectrum (Hann-windowed DFT) over the search band,
  normalised by its in-band RMS, with G_i the comb gain (two axles) or 1.

Either is evaluated at f·(1 + β(v_i)) so that a modelled bias β (below) is undone
before pooling.

Pooled evidence (least squares of |B| over crossings given |R_i| ≈ G_i |B|; for the
modal fit simply the summed explained fraction):

    P(f) = Σ_i G_i(f) A_i(f) / (Σ_i G_i(f)² + ε²)

and f1 = its dominant in-band peak (parabola through ln P), validity by the product's
peak rule (``spectrum.identify_peak``, peak-to-median threshold 1 + (m − 1)/√N as in
``multi_crossing.pooled_estimate``).

Uncertainty: bootstrap over crossings (B replicates of the multinomial counts, the
same pooling; percentile interval, each side widened by sqrt(n/(n−1)) and at least
z·σ* with σ* the robust (MAD) bootstrap spread × sqrt(n/(n−1)). Measured coverage of the
95 % CI over 40 synthetic fleets of 10 crossings (tests/test_fusion.py): pure percentile
85 %, plain ±z·std 100 % (lobe jumps inflate the std, width 3.9 %), this rule 92.5 %
(median width 3.2 % of f1)), then a systematic term s_sys·f1 (what is left of
the bias after its correction) added in quadrature to each side. The bootstrap seed
is derived from (config.seed, the newest pooled crossing, n), so a restored state reproduces
the same next state and a crossing that is not used leaves the CI as it was.

Bias: one crossing's CP peak sits above f1 and the offset grows with speed. For the
15 m bridge and the Table 2 quarter car the brief measured +0.26 % (2 m/s) … +1.00 %
(9 m/s); ``bias_pct_per_mps`` / ``bias_pct_at_zero`` model β(v) = (a + b v)/100 per
vehicle kind. Measured here on a smooth road (30 crossings, 2–10 m/s, no correction):
quarter car, learned-road residual pooled +0.88 % (the noise-free bridge acceleration
under the tyre peaks +0.23 % at every speed; the rest comes from what the learned road
leaks between speeds); two-axle (HalfCar) residual pooled −0.12 %. On the class-A road
(12 roads × 24 crossings, 2–10 m/s, no correction) the pooled peak sits at
+0.96 % ± 1.09 % (quarter car, learned road) and +1.28 % ± 1.47 % (two-axle residual);
the noise-free bridge acceleration under the tyre pooled the same way gives
+1.10 % ± 1.18 % and +1.46 % ± 1.98 %: the offset (and the spread) is the bridge signal's,
not the road removal's; on the rough road the vehicle's road-driven bounce adds forced
response. Defaults: quarter car a = 0.35 %, b = 0.106 %/(m/s) (the brief's CP speed
trend, shifted to the measured class-A mean); two-axle a = 1.2 %, b = 0 (no speed trend
resolved within the ±2–3 % per-crossing scatter of the comb-compensated residual). The bias of the bridge signal
itself comes from the moving, massive vehicle on a short record: the contact's
modulation φ(x(t)) (f1 ± v/2L side lobes under a Hann window that is not centred on the
bridge's ring-up) and the vehicle–bridge coupling. systematic_pct covers what is left.

Baseline and alarm: the first ``baseline_crossings`` used crossings give the baseline
f_b with bootstrap σ_b (frozen). The current estimate pools the last
``window_crossings`` used crossings (so after a change it follows the new state within
one window). Alarm while (one-sided by default: damage lowers f1)

    |f − f_b| > z_alarm · sqrt(σ² + σ_b²)   and   (f_b − f) / f_b > min_change_pct / 100.

The z test alone would alarm on tiny systematic drifts (road, speed mix), the floor
alone on noisy windows. Chosen on the fleet trials (20 roads, 2–10 m/s, class A):
z 2, 2 %, one-sided: quarter car (exact position) 0 false alarms in 480 intact
crossings after the baseline, crack found within 24 crossings in 85 % of 20 trials;
z 3, 2.5 %, two-sided gave 3 / 480 and 75 %. (All 3 false alarms were upward.)

State: ``to_dict`` / ``from_dict`` (JSON-able: numbers, strings, lists).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from cp_estimator.fusion.road_learning import RoadLearner, RoadLearningConfig
from cp_estimator.signal.spectrum import Spectrum, SpectrumConfig, amplitude_spectrum, identify_peak
from cp_estimator.fusion.modal_fit import ModalFitConfig, best_offset, modal_profile, tyre_force, tyre_force_parts
from cp_estimator.crossing.two_axle import TwoAxleConfig, comb_gain, two_axle_residual

KINDS = ("single_axle", "two_axle")


@dataclass(frozen=True)
class FusionConfig:
    """Settings of the per-bridge fusion (frequencies in Hz).

    band_hz: search band of f1 (a prior band per bridge is allowed: pass it here).
    grid_step_hz: spacing of the common frequency grid.
    store_fs_hz: the CPs are kept decimated to this rate (they are band-limited at 30 Hz).
    baseline_crossings: used crossings that make the baseline (≤ 20 by default).
    window_crossings: used crossings pooled for the current estimate.
    min_used: fewer used crossings → invalid.
    n_bootstrap, ci_level: bootstrap replicates and the CI's coverage.
    systematic_pct: left-over bias (1σ, % of f1) added to the CI in quadrature.
    bias_pct_at_zero / bias_pct_per_mps: β(v) in % per kind (dicts kind → value).
    comb_floor: ε of the pooled least squares (G ∈ [0, 2]).
    z_alarm, min_change_pct, alarm_direction: the change test; 'decrease' (damage lowers
        f1: one-sided) or 'both'.
    min_prominence: pooled-peak prominence needed for validity.
    seed: bootstrap seed.
    method: 'modal_fit' (default: per-crossing evidence = the mode-1 output-error profile
        FE(f) of modal_fit.py, driven by the measured tyre force) or 'spectrum' (the
        normalised amplitude spectrum of the residual, comb-weighted).
    prior_band_hz: candidates of the modal fit: a prior band per bridge (default: the Table-1
        bridge's 4–8 Hz; fusion/bridge_settings.py derives each bridge's own from the registry).
    modal_grid_step_hz: candidate spacing of the modal fit (parabolic refinement after).
    modal_bias_pct: constant bias correction of the modal fit per kind (%).
    min_explained: a crossing's modal fit counts as a valid single-crossing estimate when
        its best candidate explains at least this fraction of the band energy.
    modal: ModalFitConfig (band, damping ratio of mode 1 from the bridge table).
    max_ci_halfwidth_pct: the fused estimate is invalid while z·σ* (robust bootstrap
        spread, with the systematic term) exceeds this (% of f1): an uncertain number is
        not reported as a bridge frequency.
    cp_error_bound: while a two-axle vehicle's CP parameters are only assumed (the defaults, or a
        registry entry the self-calibration has not confirmed: ``CrossingEvidence.cp_assumed``),
        each crossing's profile is also computed allowing each axle's CP an error of up to this
        fraction of its own Mw/kT term (its coefficient on the axle's snap: what a data sheet's
        tyre can be off by), and a pooled peak that moves by more than max_ci_halfwidth_pct
        under that allowance is refused: an uncalibrated truck's axle hop once came out as f1
        (modal_fit.py, 'CP error'). The reported f1 is the plain profile's. 0: no check.
    tau_error_term: project the front CP's derivative, delayed by the estimated τ, out of every
        two-axle crossing's fit: to first order it is what the error of τ leaves of the road in
        the residual (modal_fit.py, 'The delay's error'). At 15–25 m/s it took the highway trials
        from 13 to 18 of 20 valid, the same as the exact τ; at 2–10 m/s the errors moved by ≤ 0.14 %.
    cp_error_terms: project each axle's snap out of every two-axle crossing's fit, unbounded
        (measured: it costs bridge signal where the CP is right, docs/vehicle_frequency.md).
    min_single_valid: ... and, for a pool holding two-axle crossings, while fewer than this
        many pooled crossings have a valid single-crossing estimate (modal fit) — a two-axle
        fleet of only fast crossings (8–10 m/s) otherwise pooled to a confident-looking wrong
        peak (tests/test_fleet_trials.py). Not applied to single-axle pools: a learned-road
        residual of one crossing rarely explains enough energy for a valid single fit, and
        with the condition the quarter car's trials fell from 20/20 to 17/20 valid (15/20
        alarms); without it 20/20 and 20/20 (docs/fleet_trials.md).
    """

    band_hz: tuple = (3.0, 12.0)
    grid_step_hz: float = 0.01
    store_fs_hz: float = 200.0
    baseline_crossings: int = 20
    window_crossings: int = 20
    min_used: int = 4
    n_bootstrap: int = 200
    ci_level: float = 0.95
    systematic_pct: float = 0.2
    bias_pct_at_zero: tuple = (("single_axle", 0.35), ("two_axle", 1.2))
    bias_pct_per_mps: tuple = (("single_axle", 0.106), ("two_axle", 0.0))
    comb_floor: float = 0.3
    z_alarm: float = 2.0
    min_change_pct: float = 2.0
    alarm_direction: str = "decrease"
    min_prominence: float = 1.5
    min_peak_to_median: float = 8.0
    seed: int = 12345
    method: str = "modal_fit"
    prior_band_hz: tuple = (4.0, 8.0)
    modal_grid_step_hz: float = 0.02
    modal_bias_pct: tuple = (("single_axle", 0.0), ("two_axle", 0.0))
    min_explained: float = 0.05
    max_ci_halfwidth_pct: float = 2.5
    min_single_valid: int = 2
    tau_error_term: bool = True
    cp_error_bound: float = 0.3
    cp_error_terms: bool = False
    modal: ModalFitConfig = field(default_factory=ModalFitConfig)
    two_axle: TwoAxleConfig = field(default_factory=TwoAxleConfig)
    road: RoadLearningConfig = field(default_factory=RoadLearningConfig)

    def __post_init__(self) -> None:
        lo, hi = self.band_hz
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"band_hz={self.band_hz!r}: must be (low, high) with 0 < low < high Hz")
        if not (np.isfinite(self.grid_step_hz) and 0 < self.grid_step_hz <= 0.1 * (hi - lo)):
            raise ValueError(f"grid_step_hz={self.grid_step_hz!r}: must be in (0, band width / 10]")
        if not (np.isfinite(self.store_fs_hz) and self.store_fs_hz > 2.5 * self.road.cutoff_hz):
            raise ValueError(f"store_fs_hz={self.store_fs_hz!r}: must be > 2.5 x the 30 Hz band limit")
        for name in ("baseline_crossings", "window_crossings", "min_used", "n_bootstrap"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"{name}={v!r}: must be an integer >= 1")
        if self.min_used > min(self.baseline_crossings, self.window_crossings):
            raise ValueError(f"min_used={self.min_used!r}: must be <= baseline_crossings and window_crossings")
        if not (0.5 < self.ci_level < 1):
            raise ValueError(f"ci_level={self.ci_level!r}: must be in (0.5, 1)")
        for name in ("systematic_pct", "comb_floor", "min_change_pct"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}: must be finite and >= 0")
        if self.alarm_direction not in ("decrease", "both"):
            raise ValueError(f"alarm_direction={self.alarm_direction!r}: must be 'decrease' or 'both'")
        if not (np.isfinite(self.z_alarm) and self.z_alarm > 0):
            raise ValueError(f"z_alarm={self.z_alarm!r}: must be > 0")
        if not (np.isfinite(self.min_prominence) and self.min_prominence >= 1):
            raise ValueError(f"min_prominence={self.min_prominence!r}: must be >= 1")
        if not (np.isfinite(self.min_peak_to_median) and self.min_peak_to_median >= 1):
            raise ValueError(f"min_peak_to_median={self.min_peak_to_median!r}: must be >= 1")
        for name in ("bias_pct_at_zero", "bias_pct_per_mps"):
            d = dict(getattr(self, name))
            if set(d) != set(KINDS) or not all(np.isfinite(float(x)) and abs(float(x)) < 10 for x in d.values()):
                raise ValueError(f"{name}={getattr(self, name)!r}: must give a value in (-10, 10) % for each of {KINDS}")
        if self.method not in ("modal_fit", "spectrum"):
            raise ValueError(f"method={self.method!r}: must be 'modal_fit' or 'spectrum'")
        plo, phi_ = self.prior_band_hz
        if not (np.isfinite(plo) and np.isfinite(phi_) and lo <= plo < phi_ <= hi):
            raise ValueError(f"prior_band_hz={self.prior_band_hz!r}: must be (low, high) inside band_hz={self.band_hz!r}")
        if not (np.isfinite(self.modal_grid_step_hz) and 0 < self.modal_grid_step_hz <= 0.1 * (phi_ - plo)):
            raise ValueError(f"modal_grid_step_hz={self.modal_grid_step_hz!r}: must be in (0, band width / 10]")
        d = dict(self.modal_bias_pct)
        if set(d) != set(KINDS) or not all(np.isfinite(float(x)) and abs(float(x)) < 10 for x in d.values()):
            raise ValueError(f"modal_bias_pct={self.modal_bias_pct!r}: must give a value in (-10, 10) % for each of {KINDS}")
        if not (np.isfinite(self.min_explained) and 0 <= self.min_explained < 1):
            raise ValueError(f"min_explained={self.min_explained!r}: must be in [0, 1)")
        if not (np.isfinite(self.max_ci_halfwidth_pct) and self.max_ci_halfwidth_pct > 0):
            raise ValueError(f"max_ci_halfwidth_pct={self.max_ci_halfwidth_pct!r}: must be > 0")
        if not (np.isfinite(self.cp_error_bound) and 0 <= self.cp_error_bound <= 1):
            raise ValueError(f"cp_error_bound={self.cp_error_bound!r}: must be in [0, 1] (a fraction of Mw/kT)")
        for name in ("cp_error_terms", "tau_error_term"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name}={getattr(self, name)!r}: must be true or false")
        if not (isinstance(self.min_single_valid, (int, np.integer)) and self.min_single_valid >= 0):
            raise ValueError(f"min_single_valid={self.min_single_valid!r}: must be an integer >= 0")
        if not isinstance(self.modal, ModalFitConfig):
            raise ValueError(f"modal={self.modal!r}: must be a ModalFitConfig")
        if not isinstance(self.two_axle, TwoAxleConfig):
            raise ValueError(f"two_axle={self.two_axle!r}: must be a TwoAxleConfig")
        if not isinstance(self.road, RoadLearningConfig):
            raise ValueError(f"road={self.road!r}: must be a RoadLearningConfig")

    def bias_frac(self, kind: str, speed_mps: float) -> float:
        if self.method == "modal_fit":
            return dict(self.modal_bias_pct)[kind] / 100.0
        return (dict(self.bias_pct_at_zero)[kind] + dict(self.bias_pct_per_mps)[kind] * speed_mps) / 100.0

    @property
    def grid_hz(self) -> np.ndarray:
        lo, hi = self.prior_band_hz if self.method == "modal_fit" else self.band_hz
        step = self.modal_grid_step_hz if self.method == "modal_fit" else self.grid_step_hz
        return lo + step * np.arange(int(np.floor((hi - lo) / step + 1e-9)) + 1)


@dataclass
class CrossingEvidence:
    """What one crossing contributes. Arrays on one uniform time base ``t_s``.

    kind 'single_axle': cp_front and x_m (the positions the estimator saw, m past the
    entry) over the front axle's on-bridge window; 'two_axle': cp_front and cp_rear over
    the window from front entry to rear exit, wheelbase_m, x_m of the front axle.
    force_front / force_rear: tyre forces (N) from the axle's own accelerations
    (modal_fit.tyre_force), needed by the 'modal_fit' method. valid / reason: the data.
    """

    bridge_id: str
    vehicle_id: str
    crossing_index: int
    t_exit_s: float
    speed_mps: float
    kind: str
    fs_hz: float
    t_s: np.ndarray
    cp_front: np.ndarray
    cp_rear: np.ndarray | None = None
    wheelbase_m: float | None = None
    x_m: np.ndarray | None = None
    valid: bool = True
    reason: str = ""
    length_m: float = 15.0
    force_front: np.ndarray | None = None
    force_rear: np.ndarray | None = None
    # the crossing's own two_axle_residual result on these CPs with this fusion's two_axle
    # config, when the caller has it already (monitor.analyse_crossing: it goes into the
    # crossing report); None = computed here
    residual: object = None
    # two_axle_profile of this crossing with its bridge's FusionConfig, when computed already
    # (fleet: on the worker); then the arrays above may be dropped; None = computed in add
    profile: dict | None = None
    # each axle's band-limited snap on t_s (CrossingEstimate.axle_snap_mps4): the CP error's
    # regressors of FusionConfig.cp_error_terms; None = not projected out
    snap_front: np.ndarray | None = None
    snap_rear: np.ndarray | None = None
    # (front, rear): each CP's coefficient on its snap (s², CrossingEstimate.axle_snap_coef_s2),
    # and whether the parameters behind it are only assumed (FusionConfig.cp_error_bound)
    snap_coef_s2: tuple | None = None
    cp_assumed: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r}: must be one of {KINDS}")
        if self.kind == "two_axle" and self.valid and self.profile is None and (self.cp_rear is None or not self.wheelbase_m):
            raise ValueError("two_axle evidence needs cp_rear and wheelbase_m")
        if self.kind == "single_axle" and self.valid and self.x_m is None:
            raise ValueError("single_axle evidence needs x_m (positions of the CP samples)")


def evidence_from_estimates(bridge_id: str, vehicle_id: str, crossing_index: int, front, rear=None,
                            x_m=None, wheelbase_m: float | None = None, length_m: float = 15.0,
                            body_mass_kg: float = 8900.0, axle_mass_kg: float = 1100.0,
                            force_parts: bool = False, cp_assumed: bool = False) -> CrossingEvidence:
    """CrossingEvidence from the pipeline's per-axle ``CrossingEstimate``(s).

    front (and rear) must come from ``process_crossing`` on the same samples; an
    estimate whose arrays are empty (data rejected) gives invalid evidence. x_m: the
    front axle's reported positions of those samples. body_mass_kg / axle_mass_kg: the
    quarter car of each axle (Table 2; the pipeline's ``PipelineConfig.vehicle``). force_parts:
    each force as its body and axle parts (modal_fit.tyre_force_parts: masses only assumed).
    cp_assumed: the CPs' parameters are only assumed (FusionConfig.cp_error_bound).
    """
    kind = "two_axle" if rear is not None else "single_axle"
    ok = front.cp_acc_mps2.size > 0 and (rear is None or rear.cp_acc_mps2.size == front.cp_acc_mps2.size)
    reason = ""
    if front.cp_acc_mps2.size == 0:
        reason = f"front: {front.reason}"
    elif rear is not None and rear.cp_acc_mps2.size != front.cp_acc_mps2.size:
        reason = f"rear: {rear.reason or 'length differs from the front'}"
    if ok and kind == "single_axle" and (x_m is None or np.size(x_m) != front.cp_acc_mps2.size):
        ok, reason = False, "positions x_m missing or of another length than the CP"

    def snap(est):
        s = getattr(est, "axle_snap_mps4", None)
        return s if ok and s is not None and s.size == est.cp_acc_mps2.size else None

    def force(est):
        if not ok or est.body_acc_mps2.size != est.cp_acc_mps2.size or est.axle_acc_mps2.size != est.cp_acc_mps2.size:
            return None
        split = tyre_force_parts if force_parts else tyre_force
        return split(est.body_acc_mps2, est.axle_acc_mps2, body_mass_kg, axle_mass_kg)
    return CrossingEvidence(
        bridge_id=str(bridge_id), vehicle_id=str(vehicle_id), crossing_index=int(crossing_index),
        t_exit_s=float(front.t_end_s), speed_mps=float(front.speed_mps), kind=kind,
        fs_hz=float(front.fs_hz) if ok else float("nan"), t_s=front.t_s, cp_front=front.cp_acc_mps2,
        cp_rear=rear.cp_acc_mps2 if rear is not None else None, wheelbase_m=wheelbase_m,
        x_m=None if x_m is None else np.asarray(x_m, dtype=float), valid=bool(ok), reason=reason,
        length_m=float(length_m), force_front=force(front), force_rear=force(rear) if rear is not None else None,
        snap_front=snap(front), snap_rear=snap(rear) if rear is not None else None,
        snap_coef_s2=(float(front.axle_snap_coef_s2), float(rear.axle_snap_coef_s2)) if rear is not None else None,
        cp_assumed=bool(cp_assumed))


@dataclass
class BridgeState:
    """The contract keys of /cp/bridge_state plus extras (NaN where unknown)."""

    bridge_id: str
    n_crossings: int
    n_used: int
    f1_hz: float
    f1_ci_low_hz: float
    f1_ci_high_hz: float
    baseline_f1_hz: float
    change_pct: float
    alarm: bool
    valid: bool
    reason: str
    method: str
    # extras
    baseline_ready: bool = False
    baseline_sigma_hz: float = float("nan")
    sigma_hz: float = float("nan")
    z_change: float = float("nan")
    n_window: int = 0
    last_crossing_index: int = -1
    last_tau_s: float = float("nan")
    last_f_residual_hz: float = float("nan")
    last_residual_valid: bool = False
    last_reason: str = ""

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def _hann_dft(x: np.ndarray, fs: float, f: np.ndarray, step_hz: float = 0.0025) -> np.ndarray:
    """2|Σ w x e^{−i2πft}|/Σw at arbitrary f (the spectrum.amplitude_spectrum scaling):
    zero-padded FFT on a ``step_hz`` grid, interpolated linearly (error ≪ 1 % of a peak)."""
    n = x.size
    w = np.hanning(n)
    nfft = max(int(2 ** np.ceil(np.log2(fs / step_hz))), n)
    a = 2.0 * np.abs(np.fft.rfft(w * (x - x.mean()), nfft)) / w.sum()
    return np.interp(f, np.arange(a.size) * (fs / nfft), a)


def _decimate(t: np.ndarray, y: np.ndarray, fs: float, fs_out: float) -> tuple[np.ndarray, np.ndarray, float]:
    k = max(1, int(round(fs / fs_out)))
    return t[::k].copy(), y[..., ::k].copy(), fs / k   # y (n,) or (parts, n)


def pooled_peak(A: np.ndarray, G: np.ndarray, f: np.ndarray, counts: np.ndarray | None, floor: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Pooled spectra P = (cᵀ(G A)) / (cᵀ G² + ε²) for each row of counts, and their peaks."""
    if counts is None:
        counts = np.ones((1, A.shape[0]))
    num = counts @ (G * A)
    den = counts @ (G * G) + floor * floor
    P = num / den
    i = np.argmax(P, axis=1)
    i = np.clip(i, 1, f.size - 2)
    r = np.arange(P.shape[0])
    y0, y1, y2 = (np.log(np.maximum(P[r, i + d], 1e-300)) for d in (-1, 0, 1))
    den2 = y0 - 2 * y1 + y2
    delta = np.where(den2 < 0, 0.5 * (y0 - y2) / np.where(den2 < 0, den2, -1.0), 0.0)
    return P, f[i] + np.clip(delta, -1, 1) * (f[1] - f[0])


def _spectrum(cfg: FusionConfig, x: np.ndarray, fs: float, kind: str, speed: float) -> np.ndarray:
    """The 'spectrum' method's evidence: |DFT| at the bias-corrected grid over its in-band RMS."""
    beta = cfg.bias_frac(kind, speed)
    a = _hann_dft(x, fs, cfg.grid_hz * (1.0 + beta))
    rms = float(np.sqrt(np.mean(a * a)))
    return a / rms if rms > 0 else a


def _modal(cfg: FusionConfig, length_m: float, t, xs, Ps, tr, r, tau, kind, speed, nuisance=None,
           nuisance_bound: float = np.inf, projected=None) -> np.ndarray:
    beta = cfg.bias_frac(kind, speed)
    f_grid = cfg.grid_hz
    d = best_offset(t, xs, Ps, tr, r, f_grid, length_m, tau, cfg.modal)
    return modal_profile(t, [x + d for x in xs], Ps, tr, r, f_grid * (1.0 + beta), length_m, tau, cfg.modal, nuisance,
                         nuisance_bound, projected)


def _single_estimate(cfg: FusionConfig, fe: np.ndarray) -> tuple[float, bool, str]:
    """(f, valid, reason) of one crossing's modal profile: interior maximum explaining
    at least ``min_explained`` of the band energy."""
    f_grid = cfg.grid_hz
    i = int(np.argmax(fe))
    if i == 0 or i == fe.size - 1:
        return float("nan"), False, f"modal fit: best candidate on the band edge ({f_grid[i]:.2f} Hz)"
    if fe[i] < cfg.min_explained:
        return float("nan"), False, f"modal fit explains only {fe[i]:.3f} of the band energy (need {cfg.min_explained:g})"
    y0, y1, y2 = np.log(np.maximum(fe[i - 1:i + 2], 1e-300))
    den = y0 - 2 * y1 + y2
    d = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(f_grid[i] + d * (f_grid[1] - f_grid[0])), True, ""


def two_axle_profile(ev: CrossingEvidence, cfg: FusionConfig, length_m: float) -> dict:
    """What a valid two-axle crossing adds to its bridge's fusion: the residual's delay and
    single-crossing estimate, its evidence A(f) on the candidate grid with the gain G(f), and
    whether it is used. A function of the crossing and the bridge's FusionConfig alone (the
    road cancels within the crossing), so ``fleet`` computes it on the worker that replayed the
    bag (``CrossingEvidence.profile``) and the client only pools."""
    t = np.asarray(ev.t_s, dtype=float)
    fs = float(ev.fs_hz)
    res = ev.residual if ev.residual is not None else two_axle_residual(
        t, ev.cp_front, ev.cp_rear, ev.speed_mps, float(ev.wheelbase_m), fs, cfg.two_axle)
    out = dict(tau=res.tau_s, f_res=res.f_residual_hz, res_valid=res.residual_valid, reason=res.reason)
    if res.residual_mps2.size < 16:
        out["reason"] = res.reason or "residual too short"
        return out
    trd, rd, fsd = _decimate(res.t_residual_s, res.residual_mps2, fs, cfg.store_fs_hz)
    if cfg.method == "modal_fit" and ev.force_front is not None and ev.force_rear is not None \
            and ev.x_m is not None:
        td, xd, _ = _decimate(t, np.asarray(ev.x_m, dtype=float), fs, cfg.store_fs_hz)
        _, pf, _ = _decimate(t, ev.force_front, fs, cfg.store_fs_hz)
        _, pr, _ = _decimate(t, ev.force_rear, fs, cfg.store_fs_hz)
        coef = np.asarray(ev.snap_coef_s2 if ev.snap_coef_s2 is not None else (np.nan, np.nan), dtype=float)
        bounded = ev.cp_assumed and cfg.cp_error_bound > 0 and bool(np.all(np.isfinite(coef)))
        X = None
        if (cfg.cp_error_terms or bounded) and ev.snap_front is not None and ev.snap_rear is not None:
            # the CP error's regressors on the residual's own samples: rear at t, front at t − τ
            tr_full = np.asarray(res.t_residual_s, dtype=float)
            X = np.stack([np.interp(tr_full, t, ev.snap_rear), np.interp(tr_full - res.tau_s, t, ev.snap_front)])
            X = _decimate(tr_full, X, fs, cfg.store_fs_hz)[1]

        leak = None
        if cfg.tau_error_term:
            # what an error δ of the estimated τ leaves of the road: c_f(t − τ) − c_f(t − τ̂) ≈
            # δ ċ_f(t − τ̂), projected out of the fit (modal_fit.py, 'The delay's error')
            tr_full = np.asarray(res.t_residual_s, dtype=float)
            dcf = np.gradient(np.asarray(ev.cp_front, dtype=float), t)
            leak = _decimate(tr_full, np.interp(tr_full - res.tau_s, t, dcf)[None, :], fs, cfg.store_fs_hz)[1]

        def profile(nuisance=None, bound=np.inf):
            return _modal(cfg, length_m, td, [xd, xd - float(ev.wheelbase_m)], [pf, pr], trd, rd, res.tau_s,
                          "two_axle", ev.speed_mps, nuisance, bound, leak)
        fe = profile(X if cfg.cp_error_terms else None)
        f_s, ok_s, why = _single_estimate(cfg, fe)
        out.update(A=fe, G=np.ones_like(fe), f_res=f_s, res_valid=ok_s, reason=why)
        if X is not None and not cfg.cp_error_terms:
            # the same evidence with each CP allowed its parameters' error (its own snap term,
            # coefficient times snap, within ±cp_error_bound): _pool checks f1 does not move
            out["A_cp"] = profile(X * coef[::-1, None], cfg.cp_error_bound)
    else:
        out.update(A=_spectrum(cfg, rd, fsd, "two_axle", ev.speed_mps),
                   G=comb_gain(cfg.grid_hz * (1.0 + cfg.bias_frac("two_axle", ev.speed_mps)), res.tau_s))
    out["used"] = True
    return out


class BridgeFusion:
    """Fused state of one bridge; ``add(evidence)`` after every crossing."""

    def __init__(self, bridge_id: str, config: FusionConfig = FusionConfig(), length_m: float = 15.0):
        if not isinstance(config, FusionConfig):
            raise ValueError(f"config={config!r}: must be a FusionConfig")
        self.bridge_id = str(bridge_id)
        self.config = config
        self.length_m = float(length_m)
        self.f_grid = config.grid_hz
        self.n_crossings = 0
        self.n_used = 0
        self.records: OrderedDict = OrderedDict()   # key -> dict (window and baseline-in-progress)
        self.baseline = None                        # dict(f1, sigma, lo, hi) once frozen
        self.baseline_keys: list = []
        self.learner = RoadLearner(self.length_m, config.road)
        self.state: BridgeState | None = None

    # --- per crossing -------------------------------------------------------------
    def _spectrum(self, x: np.ndarray, fs: float, kind: str, speed: float) -> np.ndarray:
        return _spectrum(self.config, x, fs, kind, speed)

    def _single_axle_spectrum(self, key) -> np.ndarray | None:
        rec = self.records[key]
        if self.learner.n_accepted(exclude=key) < self.config.road.min_crossings or key not in self.learner.records:
            return None
        if not self.learner.records[key]["accepted"]:
            return None
        n_now = self.learner.n_accepted()
        if rec.get("A") is not None and n_now <= 1.25 * rec.get("A_n", 0):
            return rec["A"]     # the learned road has not grown much since: keep the spectrum
        r = self.learner.residual(key, rec["x"], rec["cp"], rec["speed"], rec["fs"])
        if self.config.method == "modal_fit" and rec.get("P") is not None:
            t = np.arange(r.size) / rec["fs"]
            rec["A"] = self._modal(t, [rec["x"]], [rec["P"]], t, r, None, "single_axle", rec["speed"])
            rec["f_res"], rec["res_valid"], _ = self._single_estimate(rec["A"])   # refreshed as the road improves
        else:
            rec["A"] = self._spectrum(r, rec["fs"], "single_axle", rec["speed"])
        rec["A_n"] = n_now
        return rec["A"]

    def _modal(self, t, xs, Ps, tr, r, tau, kind, speed) -> np.ndarray:
        return _modal(self.config, self.length_m, t, xs, Ps, tr, r, tau, kind, speed)

    def _single_estimate(self, fe: np.ndarray) -> tuple[float, bool, str]:
        return _single_estimate(self.config, fe)

    def add(self, ev: CrossingEvidence) -> BridgeState:
        """Take one crossing (valid or not) and return the new fused state."""
        cfg = self.config
        self.n_crossings += 1
        key = int(self.n_crossings)
        rec = dict(index=int(ev.crossing_index), vehicle=str(ev.vehicle_id), kind=ev.kind,
                   speed=float(ev.speed_mps), used=False, reason=ev.reason, tau=float("nan"),
                   f_res=float("nan"), res_valid=False)
        if ev.valid:
            t = np.asarray(ev.t_s, dtype=float)
            fs = float(ev.fs_hz)
            if ev.kind == "two_axle":
                rec.update(ev.profile if ev.profile is not None else two_axle_profile(ev, cfg, self.length_m))
            else:
                td, cd, fsd = _decimate(t, np.asarray(ev.cp_front, dtype=float), fs, cfg.store_fs_hz)
                _, xd, _ = _decimate(t, np.asarray(ev.x_m, dtype=float), fs, cfg.store_fs_hz)
                rec.update(cp=cd, x=xd, fs=fsd)
                if ev.force_front is not None:
                    rec["P"] = _decimate(t, ev.force_front, fs, cfg.store_fs_hz)[1]
                shift, corr, acc = self.learner.add(key, xd, cd, ev.speed_mps)
                rec.update(shift=shift, corr=corr)
                rec["used"] = bool(acc)
                if acc and self.learner.n_accepted(exclude=key) >= cfg.road.min_crossings:
                    self.records[key] = rec
                    a = self._single_axle_spectrum(key)
                    if cfg.method == "modal_fit" and rec.get("P") is not None and a is not None:
                        f_s, ok_s, why = self._single_estimate(a)
                        rec.update(f_res=f_s, res_valid=ok_s, reason=why)
                    else:
                        r = self.learner.residual(key, xd, cd, ev.speed_mps, fsd)
                        sp = amplitude_spectrum(r, fsd, cfg.two_axle.spectrum)
                        est = identify_peak(sp, cfg.two_axle.spectrum)
                        rec.update(f_res=est.frequency_hz, res_valid=bool(est.valid), reason=est.reason)
                if not acc:
                    rec["reason"] = f"road alignment failed: correlation {corr:.2f} < {cfg.road.min_correlation:g}"
        self.records[key] = rec
        if rec["used"]:
            self.n_used += 1
            if self.baseline is None:
                self.baseline_keys.append(key)
        self._prune()
        self.state = self._evaluate(rec)
        return self.state

    # --- evaluation -------------------------------------------------------------
    def _used_keys(self):
        return [k for k, r in self.records.items() if r["used"]]

    def _prune(self) -> None:
        """Keep the window (and the baseline until it is frozen); forget the rest."""
        keep = set(self._used_keys()[-self.config.window_crossings:])
        if self.baseline is None:
            keep |= set(self.baseline_keys)
        for k in list(self.records):
            if k not in keep:
                del self.records[k]
                self.learner.forget(k)

    def _stack(self, keys):
        """(A, G, A_cp) of these crossings; A_cp: the profiles with the CP error allowed for
        (two_axle_profile's 'A_cp', A itself where a crossing has none), None if none has one."""
        A, G, A_cp = [], [], []
        for k in keys:
            r = self.records[k]
            if r["kind"] == "two_axle":
                a, g = r["A"], r["G"]
            else:
                a = self._single_axle_spectrum(k)
                if a is None:
                    continue
                g = np.ones_like(a)
            A.append(a)
            G.append(g)
            A_cp.append(r.get("A_cp"))
        if not A:
            return None, None, None
        if all(a is None for a in A_cp):
            return np.array(A), np.array(G), None
        return np.array(A), np.array(G), np.array([a if c is None else c for a, c in zip(A, A_cp)])

    def _pool(self, keys, salt: int):
        """(f1, lo, hi, sigma, valid, reason, n) of the pooled spectrum of these crossings."""
        cfg = self.config
        nan = float("nan")
        A, G, A_cp = self._stack(keys)
        n = 0 if A is None else A.shape[0]
        if n < cfg.min_used:
            return nan, nan, nan, nan, False, f"{n} crossings with a residual, need {cfg.min_used}", n
        P, fpk = pooled_peak(A, G, self.f_grid, None, cfg.comb_floor)
        f1 = float(fpk[0])
        m = cfg.min_peak_to_median
        # the profile's main lobe is ~1/T = v/L wide (the fastest pooled crossing's): the
        # background of the peak-to-median rule is the band outside it
        res_hz = max(r["speed"] for k, r in self.records.items() if k in keys) / self.length_m
        scfg = SpectrumConfig(band_low_hz=float(self.f_grid[0]), band_high_hz=float(self.f_grid[-1]),
                              min_prominence_ratio=cfg.min_prominence,
                              min_peak_to_median=max(1.0, 1.0 + (m - 1.0) / np.sqrt(n)),
                              background_excludes_hz=res_hz)
        est = identify_peak(Spectrum(self.f_grid, P[0], res_hz, 16), scfg)
        rng = np.random.default_rng([cfg.seed, salt, n])
        counts = rng.multinomial(n, np.full(n, 1.0 / n), size=cfg.n_bootstrap).astype(float)
        _, fb = pooled_peak(A, G, self.f_grid, counts, cfg.comb_floor)
        a = 100 * (1 - cfg.ci_level) / 2
        qlo, qhi = np.percentile(fb, [a, 100 - a])
        zq = _norm_ppf(1 - (1 - cfg.ci_level) / 2)
        sys_hz = zq * cfg.systematic_pct / 100.0 * f1
        # small-sample guard: the bootstrap spread underestimates by (n-1)/n, and a percentile
        # interval of a peak can be lopsided (module docstring: measured coverage)
        infl = math.sqrt(n / max(n - 1, 1))
        sigma = 1.4826 * float(np.median(np.abs(fb - np.median(fb)))) * infl   # robust: lobes jump
        lo = f1 - math.hypot(max((f1 - qlo) * infl, zq * sigma), sys_hz)
        hi = f1 + math.hypot(max((qhi - f1) * infl, zq * sigma), sys_hz)
        valid = bool(est.valid)
        reason = "" if valid else f"pooled spectrum: {est.reason}"
        # validity from the robust spread (a few bootstrap replicates jumping to a band edge
        # widen the percentile CI, which is reported as it is, without making f1 unusable)
        half = 100.0 * math.hypot(zq * sigma, sys_hz) / f1
        n_single = sum(1 for k in keys if self.records[k].get("res_valid"))
        if valid and half > cfg.max_ci_halfwidth_pct:
            valid, reason = False, f"uncertain: robust 95 % half-width {half:.1f} % of f1 (allowed {cfg.max_ci_halfwidth_pct:g} %)"
        elif (valid and cfg.method == "modal_fit" and n_single < cfg.min_single_valid
              and any(self.records[k].get("kind") == "two_axle" for k in keys)):
            valid, reason = False, (f"only {n_single} pooled crossings with a valid single-crossing fit "
                                    f"(need {cfg.min_single_valid})")
        if valid and A_cp is not None:
            # a peak that only stands with the vehicle's assumed parameters exact (an axle hop
            # the CP error leaves) is not the bridge's (FusionConfig.cp_error_bound)
            f_cp = float(pooled_peak(A_cp, G, self.f_grid, None, cfg.comb_floor)[1][0])
            if abs(f_cp - f1) > cfg.max_ci_halfwidth_pct / 100.0 * f1:
                valid, reason = False, (f"depends on the vehicle's assumed parameters: the peak at {f1:.2f} Hz "
                                        f"moves to {f_cp:.2f} Hz when each CP may be off by "
                                        f"{100 * cfg.cp_error_bound:g} % of its Mw/kT term (calibrate the vehicle)")
        return f1, lo, hi, sigma, valid, reason, n

    def _evaluate(self, last) -> BridgeState:
        cfg = self.config
        nan = float("nan")
        used = self._used_keys()
        if self.baseline is None and len(self.baseline_keys) >= cfg.baseline_crossings:
            f, lo, hi, s, v, why, n = self._pool(self.baseline_keys, 0)
            if v:
                self.baseline = dict(f1=f, lo=lo, hi=hi, sigma=s, n=n)
                self.baseline_keys = []
                self._prune()
            else:   # slide the baseline until it is valid
                self.baseline_keys = self.baseline_keys[1:]
        window = used[-cfg.window_crossings:]
        # seeded by the newest crossing in the window, not by the count of crossings: an
        # unusable crossing changes no evidence, so it must not redraw the bootstrap (and move
        # the CI) either
        f, lo, hi, s, valid, reason, n = self._pool(window, window[-1] if window else 0)
        base_f = self.baseline["f1"] if self.baseline else nan
        base_s = self.baseline["sigma"] if self.baseline else nan
        change = 100.0 * (f - base_f) / base_f if self.baseline and valid else nan
        z = abs(f - base_f) / math.hypot(s, base_s) if self.baseline and valid and math.hypot(s, base_s) > 0 else nan
        drop = -change if cfg.alarm_direction == "decrease" else abs(change)
        alarm = bool(self.baseline is not None and valid and z > cfg.z_alarm and drop > cfg.min_change_pct)
        if not self.baseline and valid:
            reason = f"baseline in progress: {len(self.baseline_keys)}/{cfg.baseline_crossings} crossings"
        elif not valid and not last["used"] and last["reason"]:
            # why the evidence is short: an unused crossing is pruned with its reason, so name
            # the newest one here (a single axle on a wandering track: the road alignment)
            reason = f"{reason}; the last crossing was not used: {last['reason']}"
        kinds = sorted({self.records[k]["kind"] for k in window})
        method = "pooled residual spectra (" + ", ".join(
            {"two_axle": "two-axle road cancellation", "single_axle": "learned road, leave-one-out"}[k]
            for k in kinds) + "), bootstrap CI" if kinds else "none"
        return BridgeState(
            bridge_id=self.bridge_id, n_crossings=self.n_crossings, n_used=self.n_used,
            f1_hz=f if valid else nan, f1_ci_low_hz=lo if valid else nan, f1_ci_high_hz=hi if valid else nan,
            baseline_f1_hz=base_f, change_pct=change, alarm=alarm, valid=valid, reason=reason, method=method,
            baseline_ready=self.baseline is not None, baseline_sigma_hz=base_s, sigma_hz=s, z_change=z,
            n_window=n, last_crossing_index=last["index"], last_tau_s=last["tau"],
            last_f_residual_hz=last["f_res"], last_residual_valid=bool(last["res_valid"]),
            last_reason=last["reason"])

    # --- persistence ---------------------------------------------------------------
    def to_dict(self) -> dict:
        def enc(v):
            if isinstance(v, np.ndarray):
                return v.tolist()
            if isinstance(v, (np.floating, float)):
                return None if not math.isfinite(float(v)) else float(v)
            if isinstance(v, (np.integer,)):
                return int(v)
            if isinstance(v, np.bool_):
                return bool(v)
            return v
        return dict(
            bridge_id=self.bridge_id, length_m=self.length_m, n_crossings=self.n_crossings,
            n_used=self.n_used, baseline=self.baseline, baseline_keys=list(self.baseline_keys),
            records=[[k, {kk: enc(vv) for kk, vv in r.items()}] for k, r in self.records.items()],
            learner=self.learner.to_dict(), state=self.state.to_dict() if self.state else None,
            grid_hz=_grid_key(self.f_grid))

    @classmethod
    def from_dict(cls, d: dict, config: FusionConfig = FusionConfig()) -> "BridgeFusion":
        obj = cls(d["bridge_id"], config, float(d["length_m"]))
        # the records' profiles live on the candidate grid: a bridge whose settings changed since
        # (registry edited, band overridden) cannot continue from them
        if d.get("grid_hz") is not None and list(d["grid_hz"]) != _grid_key(obj.f_grid):
            raise ValueError(f"bridge '{d['bridge_id']}': the state's candidate grid {d['grid_hz']} "
                             f"is not this configuration's {_grid_key(obj.f_grid)}")
        obj.n_crossings = int(d["n_crossings"])
        obj.n_used = int(d["n_used"])
        obj.baseline = d["baseline"]
        obj.baseline_keys = [int(k) for k in d["baseline_keys"]]
        for k, r in d["records"]:
            rr = dict(r)
            for a in ("A", "A_cp", "G", "cp", "x", "P"):
                if a in rr and rr[a] is not None:
                    rr[a] = np.asarray(rr[a], dtype=float)
            for a in ("tau", "f_res", "shift", "corr", "speed", "fs"):
                if a in rr and rr[a] is None:
                    rr[a] = float("nan")
            obj.records[int(k)] = rr
        obj.learner = RoadLearner.from_dict(d["learner"], config.road)
        if d.get("state"):
            s = {k: (float("nan") if v is None else v) for k, v in d["state"].items()}
            obj.state = BridgeState(**s)
        return obj


class FleetFusion:
    """One BridgeFusion per bridge id; ``add`` routes evidence to its bridge.

    configs: bridge id -> that bridge's own FusionConfig (fusion/bridge_settings.py: its bands
    and grids follow its f1); a bridge not in it gets ``config``."""

    def __init__(self, config: FusionConfig = FusionConfig(), lengths_m: dict | None = None,
                 configs: dict | None = None):
        self.config = config
        self.lengths_m = dict(lengths_m or {})
        self.configs = dict(configs or {})
        self.bridges: dict = {}

    def config_of(self, bridge_id: str) -> FusionConfig:
        return self.configs.get(bridge_id, self.config)

    def with_profile(self, ev: CrossingEvidence) -> CrossingEvidence:
        """A valid two-axle crossing's evidence with its ``two_axle_profile`` (its bridge's
        config and length, as ``add`` would use) and without the arrays it came from; any
        other evidence as it is. ``add`` of either gives the same state."""
        if ev.kind != "two_axle" or not ev.valid or ev.profile is not None:
            return ev
        profile = two_axle_profile(ev, self.config_of(ev.bridge_id), self.lengths_m.get(ev.bridge_id, ev.length_m))
        return replace(ev, profile=profile, t_s=np.empty(0), cp_front=np.empty(0), cp_rear=None, x_m=None,
                       force_front=None, force_rear=None, residual=None, snap_front=None, snap_rear=None)

    def add(self, ev: CrossingEvidence) -> BridgeState:
        b = self.bridges.get(ev.bridge_id)
        if b is None:
            b = BridgeFusion(ev.bridge_id, self.config_of(ev.bridge_id),
                             self.lengths_m.get(ev.bridge_id, ev.length_m))
            self.bridges[ev.bridge_id] = b
        return b.add(ev)

    def states(self) -> dict:
        return {k: b.state for k, b in self.bridges.items()}

    def to_dict(self) -> dict:
        return dict(version=1, lengths_m=self.lengths_m,
                    bridges={k: b.to_dict() for k, b in self.bridges.items()})

    @classmethod
    def from_dict(cls, d: dict, config: FusionConfig = FusionConfig(), configs: dict | None = None) -> "FleetFusion":
        obj = cls(config, d.get("lengths_m"), configs)
        obj.bridges = {k: BridgeFusion.from_dict(v, obj.config_of(k)) for k, v in d["bridges"].items()}
        return obj


def _grid_key(f: np.ndarray) -> list:
    return [round(float(f[0]), 6), round(float(f[-1]), 6), int(f.size)]


def _norm_ppf(p: float) -> float:
    # the standard library's inverse normal CDF (scipy.stats costs ~0.5 s to import)
    from statistics import NormalDist
    return float(NormalDist().inv_cdf(p))
