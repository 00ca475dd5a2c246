"""Self-calibration of a two-axle vehicle's CP coefficients from its own road driving.

What the CP needs. Axle j (F, R) of any two-axle body on suspensions (unequal axles too):
    Mw_j ẅ_j + cV_j(ẇ_j − ẏ_j) + kV_j(w_j − y_j) = kT_j (u_cp,j − w_j)        (axle row)
    (Mb ÿ)_j = cV_j(ẇ_j − ẏ_j) + kV_j(w_j − y_j)                              (body row j)
with y the body points above the axles and Mb the body mass matrix in those coordinates.
Adding them and differentiating twice (ä = d²a/dt² of a measured acceleration a):
    ü_cp,j = a_w,j + α_j ä_w,j + β_jF ä_yF + β_jR ä_yR,
    α_j = Mw_j / kT_j,   β_jk = Mb[j, k] / kT_j                                 (θ, 6 numbers)
Nothing else of the vehicle (suspension, damping) enters: θ is all the CP needs.

The equation. Off the bridge both axles run over one road, the rear τ = wheelbase / v later:
ü_cp,R(t) = ü_cp,F(t − τ). Written out, LINEAR in θ (the right-hand side is non-zero unless
the rear records are the front ones delayed: see identifiability)
    −α_F ä_wF(t−τ) − β_FF ä_yF(t−τ) − β_FR ä_yR(t−τ) + α_R ä_wR(t) + β_RF ä_yF(t) + β_RR ä_yR(t)
        = a_wF(t − τ) − a_wR(t)                                                  (X θ = y)
All signals get ONE zero-phase low-pass (``cutoff_hz``, 15 Hz) before differentiating: a common
LTI filter commutes with the identity, so it holds exactly for the filtered signals. A
constant and a slope per stretch are projected out (gravity, sensor bias and the linear
detrend differ between the four channels).

What is identifiable (the honest part). If the two ends are identical and uncoupled (equal
axles, Mb diagonal with equal entries: ``HalfCar`` with dynamic index J/(M a b) = 1 and the
CG midway) the rear records are the front records delayed, and X θ = y only fixes the
DIFFERENCES α_R − α_F, β_RR − β_FF (and β_FR, β_RF): the common part is a null direction.
It is the body's pitch–bounce coupling (J ≠ M a b, a ≠ b, unequal axles) that makes the
rear accelerations carry a front-road component which only the true θ cancels. So the
relative singular values of the design (columns scaled by |θ|, over the norm of the rear
axle acceleration; not of y, which vanishes with the null direction) are reported
(``sensitivities``): a combination whose 100 % change moves the residual by less than
``min_sensitivity`` of the rear axle acceleration is NOT identified, and the result says
so and which. Measured on cp_sim (docs/self_calibration.md): dynamic index 1 → weakest 0
(common α, common β: not identified); 0.9 → 0.005; 0.8 → 0.010 at 10 m/s, 0.003 at 2 m/s.
The weak direction also makes θ sensitive to τ: a τ held 1e-4 off moves α by 1 % at
10 m/s and 32 % at 2 m/s, 1e-3 off by −49 % / +260 %: τ is therefore fitted (below).

Noise. The snap ä of a noisy acceleration is a noisy regressor: plain least squares is
biased along weak directions (2 % noise, 15 Hz band: β_FF −0.8 % at 5 m/s, 4× its scatter;
with a 25 Hz band α ×0.74 at 10 m/s and ×4 at 2 m/s). So the errors-in-variables are corrected
(Fuller's corrected least squares): θ = (XᵀX − n Σ)⁻¹ (Xᵀy − n s), where Σ, s are the
noise (co)variances of the regressors and of y, propagated exactly through the same
filter and differentiator from each channel's white-noise PSD level (``noise_psd``:
measured in ``noise_band_hz``, far above the vehicle's response, or given from the data
sheet). Shared channels: a_wF in y and ä_wF, a_wR in y and ä_wR (same instant), ä_yF and
ä_yR at t and t − τ (lag τ).

Uncertainty. The rows are not independent (the response rings for ~1/(ζω)), so the
covariance is the cluster-robust sandwich over ``block_s`` blocks, A⁻¹(Σ_b s_b s_bᵀ)A⁻¹
K/(K−p) (p = 6 + the τ corrections; K/(K−1) left σ(α) 30 % low), s_b = g_b − H_b θ the
block's score, plus a relative floor
(``relative_floor``: the derivative scheme's (2πf/fs)² and the solver's own error,
0.04 % measured). Per block only H_b, g_b are kept, so stretches of one drive (the
approach and run-out of each crossing, any road) combine by concatenating their blocks
(``combine``), each with its own τ, offsets and noise level.

τ. Given ('given'), from ``speed_mps`` and ``wheelbase_m`` ('speed'), or from the data: the
product's two-axle delay estimator on the two axle accelerations (``two_axle.estimate_delay``:
cross-correlation peak, parabolic and golden-section refinement), then a bounded (Brent)
search of the identity's own residual within ±6 samples ('xcorr+residual'; the axle-to-axle
delay alone is biased where the two axles respond differently). From that start τ is fitted
with θ (``fit_tau``): with τ + δτ the residual gains ċ_F(t − τ) δτ (the front CP's jerk at
the stretch's own θ), a Gauss-Newton column, iterated within ±6 samples and then kept in
the fit, so σ(θ) carries τ's uncertainty (a 1e-3 speed error is removed entirely).

Physical parameters (``physical_parameters``): with the axle masses known, kT_j = Mw_j/α_j
and Mb[j, k] = kT_j β_jk; then M = Σ Mb (the four entries), b = l (Mb_FF + Mb_FR)/M,
J = M a b − l² Mb_FR. Mb is symmetric, so kT_R/kT_F = β_FR/β_RF is a check where the body
is coupled. Without Mw only the ratios to Mw follow (the CP does not need more).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

# θ from parameters and the CP from θ live with the rigid body (one formula for both)
from cp_estimator.crossing.rigid_body_cp import COEFFICIENTS, calibrated_cp, coefficients_from_parameters  # noqa: F401
from cp_estimator.crossing.two_axle import TwoAxleConfig, delay, estimate_delay
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives
from cp_estimator.signal.noise_floor import filtered_noise_covariance, noise_grid, white_noise_psd

CHANNELS = ("axle_front", "body_front", "axle_rear", "body_rear")
TAU_REFINE_SAMPLES = 6.0  # ± the τ search of the identity residual around the cross-correlation τ
# a τ found in the speed's tolerance replaces the speed's only if it lowers the identity's
# residual by this share: a 1 % speed error multiplies it several times, noise moves it by less
WIDE_TAU_GAIN = 0.05


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of the self-calibration (module docstring).

    cutoff_hz: the common low-pass before differentiating, below the 30 Hz of the CP: the
        snap's noise grows as f⁵ with the band (σ(α)/α at 10 m/s, 200 m, 2 % noise, median
        of 6 roads: 3.8 / 4.1 / 4.8 / 7.6 / 13 % at 12 / 15 / 20 / 25 / 30 Hz). 15 Hz keeps
        the 11.35 Hz axle hop at gain 0.9; the identity holds for any common filter.
    block_s: length of the blocks of the sandwich covariance (longer than the ringing).
    edge_s: trimmed at each end of a stretch (filter end effects).
    min_duration_s: a stretch with less usable time (after τ and edges) is refused.
    min_snr: a stretch whose band-limited axle accelerations are less than this times their
        noise (RMS) is refused as too smooth; min_axle_rms_mps2: the same, absolutely.
    noise_band_hz: where the white-noise PSD of each channel is measured (None: from
        max(5 cutoff, 100 Hz) to 0.45 fs; needs fs ≳ 500 Hz, else pass ``noise_psd``).
    relative_floor: relative systematic uncertainty added to every coefficient.
    min_sensitivity: weakest relative singular value for the coefficients to count as
        identified: below it an unmodelled residual of 0.1 % of the axle acceleration (which
        the covariance cannot see) moves that combination by more than 30 %.
    max_relative_sigma: the CP coefficients count as determined when every diagonal one
        (α_j, β_jj) has σ/|value| below this.
    min_blocks: fewer blocks in a combination: not enough road.
    fit_tau: τ is corrected per stretch with θ (Gauss-Newton on the column ċ_F(t − τ),
        iterated, within ±TAU_REFINE_SAMPLES), and that column stays in the fit so σ(θ)
        includes τ's uncertainty.
    speed_tolerance: relative uncertainty of a given speed (a GNSS-derived speed is off by
        1-3 %): τ = wheelbase/v is first searched on the identity's residual within ±this of
        it ('speed+residual'; 0 = trust the speed). A 2 % error at 10 m/s is 16 samples of τ at 2 kHz,
        beyond the Gauss-Newton step's reach: held there, σ(β) was 30-70 % instead of 1.6 %.
    """

    cutoff_hz: float = 15.0
    block_s: float = 1.0
    edge_s: float = 0.25
    min_duration_s: float = 2.0
    min_snr: float = 5.0
    min_axle_rms_mps2: float = 1e-3
    noise_band_hz: Optional[tuple] = None
    relative_floor: float = 1e-3
    min_sensitivity: float = 0.003
    max_relative_sigma: float = 0.05
    min_blocks: int = 8
    fit_tau: bool = True
    speed_tolerance: float = 0.03

    def __post_init__(self) -> None:
        for name in ("cutoff_hz", "block_s", "min_duration_s", "min_snr", "min_sensitivity",
                     "max_relative_sigma"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be finite and > 0")
        if not (np.isfinite(self.speed_tolerance) and 0 <= self.speed_tolerance < 0.5):
            raise ValueError(f"speed_tolerance={self.speed_tolerance!r}: must be in [0, 0.5)")
        for name in ("edge_s", "min_axle_rms_mps2", "relative_floor"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}: must be finite and >= 0")
        if not (isinstance(self.min_blocks, (int, np.integer)) and self.min_blocks >= 2):
            raise ValueError(f"min_blocks={self.min_blocks!r}: must be an integer >= 2")
        if self.noise_band_hz is not None:
            lo, hi = self.noise_band_hz
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
                raise ValueError(f"noise_band_hz={self.noise_band_hz!r}: must be (low, high), 0 < low < high")

    def derivative(self) -> DerivativeConfig:
        return DerivativeConfig(cutoff_hz=float(self.cutoff_hz))


@dataclass(frozen=True)
class Stretch:
    """One stretch of road reduced to per-block statistics (nothing refers back to samples).

    valid False: refused, with ``reason``; the arrays are then empty. H (K, 7, 7) and g
    (K, 7): the noise-corrected XᵀX and Xᵀy of each block, the 7th column the τ correction's
    (``tau_free``; zeros when τ is held, e.g. the stretch alone gave no θ to linearise at);
    tau_s the τ used, tau_start_s the one it started from (given, speed or cross-correlation:
    their difference is the speed error the identity saw); aa (K,): Σ a_wR² (the road signal
    the sensitivities are relative to; not yᵀy, which vanishes for alike axles); noise_psd: the
    white-noise PSD level used per channel ((m/s²)²/Hz, order of CHANNELS); snr: the axle
    accelerations' band RMS over their noise RMS (the smaller of the two).
    """

    valid: bool
    reason: str
    tau_s: float
    tau_source: str
    duration_s: float
    n_samples: int
    snr: float
    noise_psd: tuple
    H: np.ndarray = field(repr=False)
    g: np.ndarray = field(repr=False)
    aa: np.ndarray = field(repr=False)
    tau_free: bool = False
    tau_start_s: float = float("nan")


@dataclass(frozen=True)
class Calibration:
    """Coefficients θ (order COEFFICIENTS) with their covariance from one or more stretches.

    identified: every combination is determined (weakest sensitivity ≥ min_sensitivity) and
    the diagonal coefficients within max_relative_sigma; otherwise ``reason`` says which.
    sensitivities: relative singular values of the design, ascending; weakest_combination:
    the unit vector (in relative units θ_k/|θ_k|) of the smallest one. tau_corrections_s,
    tau_sigma_s: per valid stretch, the fitted δτ (the stretch's τ + δτ fits best) and its σ
    (0, 0 where τ was held).
    """

    coefficients: np.ndarray
    covariance: np.ndarray
    identified: bool
    reason: str
    n_blocks: int
    duration_s: float
    sensitivities: np.ndarray
    weakest_combination: np.ndarray
    tau_corrections_s: tuple = ()
    tau_sigma_s: tuple = ()

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    def axle(self, j: int) -> tuple:
        """(α_j, β_jF, β_jR) of axle j (0 front, 1 rear): the CP's tyre-force terms over kT_j."""
        if j not in (0, 1):
            raise ValueError(f"j={j!r}: must be 0 (front) or 1 (rear)")
        return tuple(float(v) for v in self.coefficients[3 * j:3 * j + 3])

    def as_dict(self) -> dict:
        return {k: (float(v), float(s)) for k, v, s in zip(COEFFICIENTS, self.coefficients, self.sigma)}


# ---------------------------------------------------------------------------
# noise
# ---------------------------------------------------------------------------

def _noise_band(fs_hz: float, config: CalibrationConfig) -> tuple:
    if config.noise_band_hz is not None:
        return tuple(config.noise_band_hz)
    return (max(5.0 * config.cutoff_hz, 100.0), 0.45 * fs_hz)


def _regressor_noise(psd, tau_s: float, fs_hz: float, deriv: DerivativeConfig):
    """(Σ 6×6, s 6): noise covariance of the columns of X and of X with y (module docstring)."""
    r = [filtered_noise_covariance(p, fs_hz, deriv) for p in psd]
    rl = [filtered_noise_covariance(p, fs_hz, deriv, tau_s) for p in psd]
    wF, yF, wR, yR = range(4)
    S = np.zeros((6, 6))
    S[0, 0] = r[wF][1, 1]
    S[3, 3] = r[wR][1, 1]
    S[1, 1] = S[4, 4] = r[yF][1, 1]
    S[2, 2] = S[5, 5] = r[yR][1, 1]
    # column 2 = −ä_yF(t−τ), column 5 = +ä_yF(t): E = −R(τ)
    S[1, 4] = S[4, 1] = -rl[yF][1, 1]
    S[2, 5] = S[5, 2] = -rl[yR][1, 1]
    s = np.zeros(6)
    s[0] = -r[wF][1, 0]   # (−ä_wF(t−τ)) · (a_wF(t−τ))
    s[3] = -r[wR][1, 0]   # (ä_wR(t)) · (−a_wR(t))
    return S, s


# ---------------------------------------------------------------------------
# one stretch
# ---------------------------------------------------------------------------

def _refused(reason, tau=float("nan"), source="", duration=0.0, n=0, snr=float("nan"), psd=()):
    return Stretch(False, reason, float(tau), source, float(duration), int(n), float(snr), tuple(psd),
                   np.zeros((0, 7, 7)), np.zeros((0, 7)), np.zeros(0))


def _design(t, sig, tau, te, keep):
    """X (n, 6), y (n,) of the identity at times te (module docstring), [1, t] projected out."""
    wF, yF, wR, yR = sig

    def late(x):   # a signal at t − τ: cubic spline through the record
        return delay(t, x, tau, te)

    X = np.column_stack([-late(wF[2]), -late(yF[2]), -late(yR[2]), wR[2][keep], yF[2][keep], yR[2][keep]])
    y = late(wF[0]) - wR[0][keep]
    return _without_line(te, X), _without_line(te, y)


def _without_line(te, a):
    """a with its least-squares [1, t] part removed (offsets and slopes differ per channel:
    gravity, bias, detrend)."""
    N = np.column_stack([np.ones_like(te), (te - te.mean()) / max(te[-1] - te[0], 1e-9)])
    Q, _ = np.linalg.qr(N)
    return a - Q @ (Q.T @ a)


def _solve_scaled(A, b):
    """A⁻¹ b with Jacobi scaling (the columns differ by 10⁴ in size); least squares if singular."""
    d = np.sqrt(np.clip(np.abs(np.diag(A)), 1e-300, None))
    return np.linalg.lstsq(A / np.outer(d, d), b / d, rcond=None)[0] / d


def _tau_column(t, sig, tau, te, X, y, S, s, psd, fs_hz, deriv):
    """(ċ_F(t − τ) at te with [1, t] projected out, its noise variance), linearised at this
    stretch's own θ; (None, 0) when that θ is not physical (the stretch alone is too weak).

    Xθ − y = c_R(t) − c_F(t − τ); with τ + δτ it gains ċ_F(t − τ) δτ: the Gauss-Newton column.
    Its noise is uncorrelated with the others at zero lag (odd total derivative order)."""
    n = te.size
    th = _solve_scaled(X.T @ X - n * S, X.T @ y - n * s)
    if not (np.all(np.isfinite(th)) and th[0] > 0 and th[1] > 0):
        return None, 0.0
    wF, yF, wR, yR = sig
    cF = wF[0] + th[0] * wF[2] + th[1] * yF[2] + th[2] * yR[2]
    col = _without_line(te, delay(t, np.gradient(cF, 1.0 / fs_hz, edge_order=2), tau, te))
    # noise: ∫ G² |D1|² (psd_wF |1 + α D2|² + (psd_yF β_FF² + psd_yR β_FR²) D2²) df
    f, G, d1 = noise_grid(fs_hz, deriv)
    d2 = -d1 * d1
    w = G * G * d1 * d1 * (psd[0] * (1 + th[0] * d2) ** 2 + (psd[1] * th[1] ** 2 + psd[3] * th[2] ** 2) * d2 * d2)
    return col, float(np.trapezoid(w, f))


def _refine_tau(t, sig, tau0, te, keep, S, s, fs_hz, half_s=None):
    """τ minimising the residual of the corrected fit on τ0 ± half_s (default
    TAU_REFINE_SAMPLES/fs): a scan on a grid of 2 samples where the interval is wider than
    the refinement's, then bounded Brent around its best point."""
    n = te.size

    def energy(tau):
        X, y = _design(t, sig, tau, te, keep)
        th = _solve_scaled(X.T @ X - n * S, X.T @ y - n * s)
        r = y - X @ th
        return float(r @ r)

    from scipy.optimize import minimize_scalar

    local = TAU_REFINE_SAMPLES / fs_hz
    half = local if half_s is None else max(float(half_s), local)
    start = tau0
    if half > local:    # the residual has side lobes ~1/(2 cutoff) apart: find the main one first
        grid = tau0 + np.arange(-half, half + 1e-12, 2.0 / fs_hz)
        tau0 = float(grid[int(np.argmin([energy(x) for x in grid]))])
    opt = minimize_scalar(energy, bounds=(tau0 - local, tau0 + local), method="bounded",
                          options={"xatol": 1e-4 / fs_hz})
    if half > local and opt.fun > (1.0 - WIDE_TAU_GAIN) * energy(start):
        return float(start)     # not clearly better than the speed's τ: the residual is flat (alike axles)
    return float(opt.x)


def stretch_statistics(t_s, axle_front, body_front, axle_rear, body_rear, fs_hz: float, *,
                       tau_s: Optional[float] = None, speed_mps: Optional[float] = None,
                       wheelbase_m: Optional[float] = None, noise_psd=None,
                       config: CalibrationConfig = CalibrationConfig()) -> Stretch:
    """Reduce one contiguous stretch of common road to block statistics.

    t_s: uniform sample times (s); the four accelerations (m/s², gravity and bias may be in);
    throughout the stretch neither axle may be on anything but the common road (not on the
    bridge). τ: ``tau_s`` if given ('given'), else ``wheelbase_m / speed_mps`` ('speed'), else
    with ``speed_mps`` None and ``wheelbase_m`` given, τ is searched by cross-correlation of the
    two axle accelerations within 0.33–2.97 s ('xcorr').
    noise_psd: per channel white-noise PSD levels ((m/s²)²/Hz, CHANNELS order), None =
    measured (``white_noise_psd``), 0 = no correction. Data problems give a refused Stretch
    with a reason; bad arguments raise ValueError.
    """
    if not isinstance(config, CalibrationConfig):
        raise ValueError(f"config={config!r}: must be a CalibrationConfig")
    t = np.asarray(t_s, dtype=float)
    chans = [np.asarray(a, dtype=float) for a in (axle_front, body_front, axle_rear, body_rear)]
    if t.ndim != 1 or any(a.shape != t.shape for a in chans):
        raise ValueError(f"t_s and the four accelerations: 1-D of equal length, got {t.shape}, "
                         f"{[a.shape for a in chans]}")
    if not (np.isfinite(fs_hz) and fs_hz > 2 * config.cutoff_hz):
        raise ValueError(f"fs_hz={fs_hz!r}: must be finite and > 2 cutoff_hz = {2 * config.cutoff_hz:g}")
    if t.size < 16:
        return _refused(f"too short: {t.size} samples")
    if not (np.all(np.isfinite(t)) and all(np.all(np.isfinite(a)) for a in chans)):
        return _refused("non-finite samples")
    # τ
    if tau_s is not None:
        tau, source = float(tau_s), "given"
    elif speed_mps is not None and wheelbase_m is not None:
        tau, source = float(wheelbase_m) / float(speed_mps), "speed"
    elif wheelbase_m is not None:
        tau, source = None, "xcorr"
    else:
        raise ValueError("tau_s, or wheelbase_m (with speed_mps unless τ is to be searched): required")
    if source == "xcorr":
        # the axle accelerations share the road; search 0.3–3 s around the midpoint 1.65 s
        tau0, frac = 1.65, 0.8
        if t[-1] - t[0] < 2 * tau0 * (1 + frac):
            return _refused(f"too short to search τ: {t[-1] - t[0]:.2f} s", source=source)
        tau, _peak = estimate_delay(t, chans[0], chans[2], tau0, fs_hz, TwoAxleConfig(tau_search_frac=frac))
    if not (np.isfinite(tau) and tau > 0):
        raise ValueError(f"tau={tau!r}: must be finite and > 0 s")
    # how far τ may move from this start: the speed's error, then the refinement's ± samples
    search_s = config.speed_tolerance * tau if source == "speed" else 0.0
    usable = (t[-1] - t[0]) - tau - search_s - 2 * config.edge_s
    if usable < config.min_duration_s:
        return _refused(f"too short: {max(usable, 0):.2f} s of road usable after τ = {tau:.2f} s and the "
                        f"edges, need {config.min_duration_s:g} s", tau, source, max(usable, 0.0), t.size)
    deriv = config.derivative()
    sig = [band_limited_derivatives(a, fs_hz, deriv) for a in chans]
    if noise_psd is None:
        band = _noise_band(fs_hz, config)
        if not band[0] < band[1] < 0.5 * fs_hz:
            return _refused(f"noise not measurable: band {band[0]:g}-{band[1]:g} Hz at fs = {fs_hz:g} Hz "
                            "(pass noise_psd from the data sheet)", tau, source, usable, t.size)
        psd = tuple(white_noise_psd(a, fs_hz, band) for a in chans)
    else:
        psd = tuple(float(p) for p in np.broadcast_to(np.asarray(noise_psd, dtype=float), (4,)))
        if not all(np.isfinite(p) and p >= 0 for p in psd):
            raise ValueError(f"noise_psd={noise_psd!r}: must be finite and >= 0")
    # road excitation against noise, in the calibration band
    reach = search_s + ((2 * TAU_REFINE_SAMPLES + 1) if search_s > 0 else (TAU_REFINE_SAMPLES + 1)) / fs_hz
    te = t[(t >= t[0] + tau + reach + config.edge_s) & (t <= t[-1] - config.edge_s)]
    keep = (t >= te[0]) & (t <= te[-1])
    rms = [float(np.std(sig[k][0][keep])) for k in (0, 2)]
    noise_rms = [np.sqrt(filtered_noise_covariance(psd[k], fs_hz, deriv)[0, 0]) for k in (0, 2)]
    snr = min(r / n if n > 0 else np.inf for r, n in zip(rms, noise_rms))
    if min(rms) < config.min_axle_rms_mps2 or snr < config.min_snr:
        return _refused(f"too smooth: axle accelerations {min(rms):.2g} m/s² RMS in 0-{config.cutoff_hz:g} Hz, "
                        f"{snr:.2g}x their noise (need {config.min_axle_rms_mps2:g} m/s² and {config.min_snr:g}x)",
                        tau, source, usable, te.size, snr, psd)
    S, s = _regressor_noise(psd, tau, fs_hz, deriv)
    if source == "xcorr":
        # the axle-to-axle delay is biased where the two axles respond differently; the
        # identity's own residual is not: minimised within ±TAU_REFINE_SAMPLES
        tau = _refine_tau(t, sig, tau, te, keep, S, s, fs_hz)
        source = "xcorr+residual"
    tau_start = tau
    if search_s > 0:
        tau = _refine_tau(t, sig, tau, te, keep, S, s, fs_hz, search_s)
        source = "speed+residual" if tau != tau_start else source
    X, y = _design(t, sig, tau, te, keep)
    col, var7 = None, 0.0
    tau_gn = tau
    for _ in range(5 if config.fit_tau else 0):
        # Gauss-Newton on τ within this stretch: the linear step is exact only for small δτ
        # (a 1e-3 speed error at 10 m/s gives a step within 10 % of the truth), so iterate
        col, var7 = _tau_column(t, sig, tau, te, X, y, S, s, psd, fs_hz, deriv)
        if col is None:
            break
        Xa = np.column_stack([X, col])
        Sa = np.pad(S, ((0, 1), (0, 1)))
        Sa[6, 6] = var7
        step = _solve_scaled(Xa.T @ Xa - te.size * Sa, Xa.T @ y - te.size * np.append(s, 0.0))[6]
        new_tau = float(np.clip(tau + step, tau_gn - TAU_REFINE_SAMPLES / fs_hz,
                                tau_gn + TAU_REFINE_SAMPLES / fs_hz))
        if not np.isfinite(new_tau) or abs(new_tau - tau) < 0.01 / fs_hz:
            break
        tau = new_tau
        X, y = _design(t, sig, tau, te, keep)
    tau_free = col is not None
    X = np.column_stack([X, col if tau_free else np.zeros(te.size)])
    S = np.pad(S, ((0, 1), (0, 1)))
    S[6, 6] = var7
    s = np.append(s, 0.0)
    nb = max(1, int(np.floor((te[-1] - te[0]) / config.block_s)))
    edges = np.linspace(0, te.size, nb + 1).astype(int)
    H = np.empty((nb, 7, 7))
    g = np.empty((nb, 7))
    aa = np.empty(nb)
    aw = sig[2][0][keep] - sig[2][0][keep].mean()   # the rear axle's road signal
    for b in range(nb):
        sl = slice(edges[b], edges[b + 1])
        n = edges[b + 1] - edges[b]
        H[b] = X[sl].T @ X[sl] - n * S
        g[b] = X[sl].T @ y[sl] - n * s
        aa[b] = aw[sl] @ aw[sl]
    return Stretch(True, "", float(tau), source, float(te[-1] - te[0]), int(te.size), float(snr), psd, H, g, aa, tau_free,
                   float(tau_start))


# ---------------------------------------------------------------------------
# combination
# ---------------------------------------------------------------------------

def _reasons_summary(reasons: Sequence[str]) -> str:
    """One line for many stretches' reasons, whatever their number: per kind (the text before
    its first ':'), the count and the newest one ('too short x24, the last: 1.64 s of ...')."""
    kinds: dict = {}
    for r in reasons:
        kinds.setdefault(r.split(":", 1)[0], []).append(r)
    parts = []
    for kind, rs in kinds.items():
        if len(rs) == 1:
            parts.append(rs[0])
        else:
            detail = rs[-1].partition(":")[2]
            parts.append(f"{kind} x{len(rs)}" + (f", the last:{detail}" if detail else ""))
    return "; ".join(parts)


def combine(stretches: Sequence[Stretch], config: CalibrationConfig = CalibrationConfig()) -> Calibration:
    """θ and its covariance from the blocks of every valid stretch (module docstring)."""
    used = [s for s in stretches if s.valid]
    nan6 = np.full(6, np.nan)
    if not used:
        why = _reasons_summary([s.reason for s in stretches]) or "no stretches"
        return Calibration(nan6, np.full((6, 6), np.nan), False, f"no usable road ({why})", 0, 0.0,
                           nan6, nan6)
    # parameters: θ (6) and one τ correction per stretch whose τ is free
    free = [i for i, st in enumerate(used) if st.tau_free]
    p = 6 + len(free)
    A, b = np.zeros((p, p)), np.zeros(p)
    blocks = []   # (global indices, H_b, g_b)
    for i, st in enumerate(used):
        sel = list(range(7)) if st.tau_free else list(range(6))
        idx = list(range(6)) + ([6 + free.index(i)] if st.tau_free else [])
        for Hb, gb in zip(st.H, st.g):
            Hs, gs = Hb[np.ix_(sel, sel)], gb[sel]
            A[np.ix_(idx, idx)] += Hs
            b[idx] += gs
            blocks.append((idx, Hs, gs))
    aa = float(sum(st.aa.sum() for st in used))
    K = len(blocks)
    duration = float(sum(st.duration_s for st in used))
    full = _solve_scaled(A, b)
    if not np.all(np.isfinite(full)):
        return Calibration(nan6, np.full((6, 6), np.nan), False, "singular design (no excitation)", K,
                           duration, nan6, nan6)
    theta = full[:6]
    dtau = np.zeros(len(used))
    dtau[free] = full[6:]
    # sensitivities: singular values of X diag|θ| over ‖a_wR‖ (change of the residual, in
    # units of the road signal, per relative change of a combination of coefficients)
    scale = np.abs(theta)
    ref = np.array([scale[0], scale[1], max(scale[1], scale[5]), scale[3], max(scale[1], scale[5]), scale[5]])
    ref = np.where(ref > 0, ref, 1.0)
    # on θ with the τ corrections profiled out (Schur complement; A_ττ is diagonal)
    Att = np.diag(A)[6:]
    Ath = A[:6, 6:] / np.where(Att > 0, Att, np.inf)
    Ared = A[:6, :6] - Ath @ A[6:, :6]
    M = Ared * np.outer(ref, ref) / max(aa, 1e-300)
    ev, evec = np.linalg.eigh(0.5 * (M + M.T))
    sens = np.sqrt(np.clip(ev, 0.0, None))
    weakest = evec[:, 0]
    meat = np.zeros((p, p))
    for idx, Hs, gs in blocks:
        sc = np.zeros(p)
        sc[idx] = gs - Hs @ full[idx]
        meat += np.outer(sc, sc)
    # small-sample factor K/(K − p) (the sandwich is low with few blocks: RMS z of α over 20
    # roads 1.37 with K/(K − 1))
    meat *= K / max(K - p, 1)
    d = np.sqrt(np.clip(np.abs(np.diag(A)), 1e-300, None))
    Ainv = np.linalg.pinv(A / np.outer(d, d)) / np.outer(d, d)
    cov_full = Ainv @ meat @ Ainv.T
    cov = 0.5 * (cov_full[:6, :6] + cov_full[:6, :6].T) + np.diag((config.relative_floor * ref) ** 2)
    sig_tau = np.zeros(len(used))
    sig_tau[free] = np.sqrt(np.clip(np.diag(cov_full)[6:], 0.0, None))
    rel = np.sqrt(np.diag(cov))[[0, 1, 3, 5]] / np.maximum(np.abs(theta[[0, 1, 3, 5]]), 1e-300)
    if sens[0] < config.min_sensitivity:
        combo = " ".join(f"{w:+.2f} {n}" for w, n in zip(weakest, COEFFICIENTS) if abs(w) >= 0.1)
        reason = (f"not identifiable: the combination ({combo}) changes the rear-front residual by only "
                  f"{sens[0]:.1e} of the axle acceleration per 100 % (alike, uncoupled axles?)")
        ok = False
    elif K < config.min_blocks:
        reason, ok = f"not enough road: {K} blocks of {config.block_s:g} s, need {config.min_blocks}", False
    elif np.max(rel) > config.max_relative_sigma:
        worst = ("alpha_F", "beta_FF", "alpha_R", "beta_RR")[int(np.argmax(rel))]
        reason, ok = (f"not enough road: {worst} known to {100 * np.max(rel):.1f} %, need "
                      f"{100 * config.max_relative_sigma:g} %"), False
    else:
        reason, ok = "", True
    return Calibration(theta, cov, ok, reason, K, duration, sens, weakest,
                       tuple(float(x) for x in dtau), tuple(float(x) for x in sig_tau))


def calibrate(t_s, axle_front, body_front, axle_rear, body_rear, fs_hz: float,
              config: CalibrationConfig = CalibrationConfig(), **kw) -> Calibration:
    """One stretch in, coefficients out (``stretch_statistics`` then ``combine``)."""
    st = stretch_statistics(t_s, axle_front, body_front, axle_rear, body_rear, fs_hz, config=config, **kw)
    return combine([st], config)


# ---------------------------------------------------------------------------
# physical parameters
# ---------------------------------------------------------------------------

def physical_values(theta, mw, l) -> np.ndarray:
    """(kT_F, kT_R, M, a, J, Mb_FR − Mb_RF) of θ given the axle masses and the wheelbase (PHYSICAL)."""
    kF, kR = mw[0] / theta[0], mw[1] / theta[3]
    mb_ff, mb_fr, mb_rf, mb_rr = kF * theta[1], kF * theta[2], kR * theta[4], kR * theta[5]
    off = 0.5 * (mb_fr + mb_rf)
    M = mb_ff + mb_rr + 2 * off
    b = l * (mb_ff + off) / M
    a = l - b
    J = M * a * b - l * l * off
    return np.array([kF, kR, M, a, J, mb_fr - mb_rf])


PHYSICAL = ("tyre_stiffness_front_n_per_m", "tyre_stiffness_rear_n_per_m", "body_mass_kg",
            "front_axle_to_cg_m", "pitch_inertia_kg_m2", "mb_asymmetry_kg")


def physical_parameters(cal: Calibration, axle_masses_kg, wheelbase_m: float, n_draws: int = 4000,
                        seed: int = 0) -> dict:
    """Name → (value, σ) of kT_F, kT_R, M, a, J (and Mb_FR − Mb_RF, 0 for a consistent fit)
    implied by θ given the axle masses and the wheelbase; σ by drawing θ from its covariance."""
    mw = np.asarray(axle_masses_kg, dtype=float)
    if mw.shape != (2,) or not np.all(mw > 0):
        raise ValueError(f"axle_masses_kg={axle_masses_kg!r}: two values > 0")
    if not (np.isfinite(wheelbase_m) and wheelbase_m > 0):
        raise ValueError(f"wheelbase_m={wheelbase_m!r}: must be > 0")
    value = physical_values(cal.coefficients, mw, wheelbase_m)
    draws = np.random.default_rng(seed).multivariate_normal(cal.coefficients, cal.covariance, n_draws)
    sims = np.array([physical_values(d, mw, wheelbase_m) for d in draws])
    sigma = np.std(sims, axis=0)
    return {k: (float(v), float(s)) for k, v, s in zip(PHYSICAL, value, sigma)}


class DriveCalibration:
    """One vehicle's calibration over one drive (the payload is fixed between stops).

    ``add`` a Stretch per stretch of road (the approach and run-out of each crossing, any
    road between); refused stretches are kept with their reason only. ``enough_road``: the
    combination is identified (``combine``); ``coefficients()`` the current Calibration.
    ``new_drive()`` forgets everything (the payload may have changed).
    """

    def __init__(self, config: CalibrationConfig = CalibrationConfig()):
        if not isinstance(config, CalibrationConfig):
            raise ValueError(f"config={config!r}: must be a CalibrationConfig")
        self.config = config
        self._stretches: list = []
        self.refused: list = []
        self._result: Optional[Calibration] = None

    def add(self, stretch: Stretch) -> bool:
        """Take one stretch; False (and its reason in ``refused``) if it was refused."""
        if not isinstance(stretch, Stretch):
            raise ValueError(f"stretch={stretch!r}: must be a Stretch (stretch_statistics)")
        self._result = None
        if not stretch.valid:
            self.refused.append(stretch.reason)
            return False
        self._stretches.append(stretch)
        return True

    @property
    def road_s(self) -> float:
        return float(sum(s.duration_s for s in self._stretches))

    def coefficients(self) -> Calibration:
        if self._result is None:
            pending = self._stretches or [_refused(_reasons_summary(self.refused) or "no road yet")]
            self._result = combine(pending, self.config)
        return self._result

    @property
    def enough_road(self) -> bool:
        return self.coefficients().identified

    def new_drive(self) -> None:
        self._stretches.clear()
        self.refused.clear()
        self._result = None
