"""Mode-1 output-error fit driven by the vehicle's own tyre force (per crossing profile).

Why: once the road is removed (two_axle.py, road_learning.py) what is left of the CP is
the bridge under the tyre(s). Its spectrum peak scatters ±2–9 % from crossing to crossing
(short record, the moving contact's modulation, the forced response to the road-driven
tyre force) — pooled over 20 crossings the spectral peak still scatters ±1.2 % (noise-free
truth, class A) and ±1.1–1.5 % (the product's residuals). But the vehicle measures the
force it puts on the bridge: Newton on the quarter car (body + axle) gives

    P(t) = (M_b + M_w) g + M_b ÿ_b(t) + M_w ÿ_w(t)

(the band-limited, offset-free accelerations of ``process_crossing``; for a two-axle
vehicle at dynamic index 1 the same per axle). Mode 1 of the span (φ(x) = sin(πx/L),
unit modal mass, damping ζ from the bridge table) then follows

    q̈ + 2ζω q̇ + ω² q = Σ_a φ(x_a(t)) P_a(t),   starting at rest at the entry,

and the bridge's share of the CP under axle a is g_a(t) = d²/dt² [φ(x_a(t)) q(t)]
(convective terms included). For a candidate f = ω/2π the model of the residual is

    single axle:  s(t) = g(t)                       (r = CP − learned road)
    two axles:    s(t) = g_r(t) − g_f(t − τ)        (r = c_r(t) − c_f(t − τ))

and the fraction of the residual's energy it explains with the best scale a (the modal
mass and the sign are unknown),

    FE(f) = (s_b · r_b)² / (|s_b|² |r_b|²)          (b: zero-phase band-pass, ``band_hz``),

is the crossing's evidence. Summed over crossings (fusion.py) its peak is f1: the
forcing, the modulation and the comb are in the model, not in the noise.

Record ends: each axle's CP comes from band-limited 4th derivatives over the crossing's window
(``process_crossing``), and its first and last ~3 periods of the 30 Hz band limit carry the
derivatives' end transient, driven by the road (∝ the road's acceleration, so it grows with
speed). The two-axle residual starts on the front CP's first samples (delayed by τ) and ends
on the rear CP's last ones; a band-pass then smears that transient over the record. Measured
(half car, class A, 2 % noise, 8–15 m/s, docs/traffic_speeds.md): the residual's 3–12 Hz
energy is 0–7 dB above the bridge's (brick-wall DFT), yet after the band-pass the error was
13–38 dB above the bridge, 89–93 % of it in the first or last tenth of the record, and the fit
explained 1–4 % (peaks anywhere in the band: "band edge at 4.00 Hz"). Leaving
``edge_trim_s`` = 3 / cutoff_hz (0.1 s) out at each end before the band-pass: 58–97 %
explained, 9 of 12 single crossings within 1 %, as with CPs computed over a window 0.1–0.2 s
longer on each side (simulator data; the segment ends at the exit).
Fused after 24 crossings at 8–15 m/s: 5/5 roads within 1 % (half car), 4/5 (quarter car);
before: no estimate. The model still starts at rest at the entry; only the comparison is shorter.

Vehicle masses. The model is the bridge ALONE driven by the measured contact force, so it
identifies the bridge's own f1 however heavy the vehicle (the coupled system's lower
frequency, f1/sqrt(1 + μφ²), μ = vehicle / modal mass, is the same bridge under that force):
with the registry's true masses the fused f1 stays within 0.2 % for 4–45 t on 8–15 m spans
(μ up to 1.1; docs/vehicle_mass_and_traffic.md). What biases it is an ASSUMED body-to-axle
mass ratio: P − W = M_b ÿ_b + M_w ÿ_w with the defaults' M_b (8900 kg per axle) on a 1 t or
21 t body weights the body's part wrongly and shifts the peak (+1.7 % / −1.4 % on 8 m); the
static share does not matter. So when a two-axle vehicle's masses are only assumed (no
registry entry, ``fit_mass_ratio``; the single-axle path keeps the assumed force, see
monitor._axle_masses), each axle's force comes as its two parts ``tyre_force_parts``,
[M_b (g + ÿ_b), M_w (g + ÿ_w)], each driving the mode with its own scale; FE(f) is then the
fraction the best combination of the parts explains (a k-regressor projection), free of both
masses (shared by the axles).

CP error. A CP computed with a wrong tyre or axle mass is off by δ(Mw/kT) times the axle's
snap (Eq. 5's first term; the suspension terms are smaller), so each axle's own motion, largest
at its hop, stays in its CP; two unequal axles do not cancel it in the residual. The model at
a candidate at the hop, driven by a tyre force that carries the same axle motion, then explains
it: a truck with its data sheet's tyres (−11/−13 %) gave a valid f1 at its rear axle hop
(11.6 Hz) on a 25 m bridge known by its span (docs/vehicle_frequency.md). With a
``nuisance`` (the axles' own snaps, rear at t and front at t − τ, band-passed like the
residual) FE(f) is the fraction mode 1 explains of what the nuisance leaves: projected out
(``FusionConfig.cp_error_terms``), or with each row's coefficient bounded (``nuisance_bound``:
rows given as each CP's own snap term, coefficient times snap, and ±cp_error_bound of it, a
box-bounded least squares). Below the hops the snap is the axle following its contact point,
the bridge under the tyre as much as error (Mw/kT·snap ≈ (f/f_hop)² of the CP), so either
costs bridge signal where the CP is right: a 4.2 t vehicle on 15 m came out −0.45 % (median)
with ±30 % allowed and its CI covered 7 of 20 roads. So the default fusion reports the plain
profile's f1 and uses the bounded one as a check: a state whose peak moves under the
allowance is refused (fleet_fusion.BridgeFusion._pool).

The delay's error. The two-axle residual is r(t) = c_r(t) − c_f(t − τ̂) with τ̂ estimated from
the CPs (two_axle.py). An error δ = τ̂ − τ leaves δ ċ_f(t − τ̂) of the road in it (first order
of c_f(t − τ) − c_f(t − τ̂)), and the road is 28–37 dB above the bridge in the CP. At 15–25 m/s
τ̂ is off by ~0.1 ms (median, docs/traffic_speeds.md) on records of 0.6–1 s, and the leak then
decides: the highway trials (20 roads, 48 crossings) gave 13 of 20 valid states, and 18 of 20
with the exact τ (a ceiling: exact speed). ``projected`` rows are projected out of residual
and models with any coefficient; with ċ_f(t − τ̂) as one (FusionConfig.tau_error_term) the
same trials give 18 of 20 without the exact τ. The bridge's share of ċ_f is as far below
its road as in the CP, so the projection takes little of it: the 2–45 t errors (8 and 15 m,
20 roads each) moved by ≤ 0.14 %. With wander and position error the fleet trial's mean rose
by 0.09 % (docs/fleet_trials.md).

Discretisation: bilinear SDOF with the analogue frequency prewarped to tan(πf/fs)·fs/π so
the digital resonance sits at f (at 200 Hz an unwarped bilinear filter resonates 0.24 %
low).

Measured (fleet trials, cp_sim/study/fleet_trials.py: 20 class-A roads, 2–10 m/s, 800 mm
disk, 2 % noise; fused over the first 20 crossings, FE truth 5.659 Hz):
quarter car (learned road, exact position) +0.05 % ± 0.14 % (max 0.36 %); two-axle with
0.2 m wander and 2 m position error +0.19 % ± 0.34 % (max 0.93 %), without them
+0.06 % ± 0.08 % (10 roads). The pooled amplitude spectrum of the same residuals
(method 'spectrum') gave −0.70 % ± 1.56 % and −0.42 % ± 2.17 % (50 % and 30 % of the
trials within 1 %), and the noise-free bridge acceleration under the tyre pooled that way
scatters ±1.2 %: the gain comes from the model (the measured force), not cleaner data.
One crossing within 2 %: 74–93 % at 2–3 m/s, falling to ~0 at 8–10 m/s (docs/fleet_trials.md).
Those numbers are from before the record ends were left out (``edge_trim_s``); with it, 2–10
m/s: half car (wander 0.2 m, position error 2 m) +0.29 … +0.75 % on 5 roads, single fits valid
20/20; quarter car −0.18 … +0.09 %, 17/20 (docs/traffic_speeds.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import signal
from scipy.interpolate import CubicSpline

from cp_estimator.signal.derivatives import DerivativeConfig
from cp_estimator.signal.filters import zero_phase_butter

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class ModalFitConfig:
    """Settings of the mode-1 output-error profile.

    band_hz: zero-phase band-pass applied to residual and model before comparing.
    damping_ratio: ζ of mode 1 (bridge table; 2 % for the paper's bridge).
    position_search_m, position_step_m, coarse_step_hz: the reported position may be off
        by metres (GNSS); ``best_offset`` searches an offset δ in ±position_search_m
        (maximising the best explained fraction on a coarse frequency grid) and the fine
        profile is then taken at x + δ. 0 (default) disables the search: tried with ±6 m,
        it did not help (two-axle, 2 m position error, road 1: +1.39 % vs +1.33 % without;
        road 4: invalid vs +1.79 %) — δ trades off against f within one crossing.
    edge_trim_s: the first and last this many seconds of the residual are left out of the
        comparison (module docstring: Record ends); the model still starts at rest at the entry.
    """

    band_hz: tuple = (3.0, 12.0)
    damping_ratio: float = 0.02
    position_search_m: float = 0.0
    position_step_m: float = 0.5
    coarse_step_hz: float = 0.1
    # 3 periods of the CP's band limit: the band-limited derivatives' end transient is over
    edge_trim_s: float = field(default_factory=lambda: 3.0 / DerivativeConfig().cutoff_hz)
    # a vehicle whose masses the estimator only assumes (not in the vehicle registry): fit the
    # tyre force's body and axle parts with a scale each (tyre_force_parts) instead of trusting
    # the assumed body-to-axle mass ratio (module docstring, 'Vehicle masses')
    fit_mass_ratio: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.position_search_m) and 0 <= self.position_search_m <= 50):
            raise ValueError(f"position_search_m={self.position_search_m!r}: must be in [0, 50] m")
        if not (np.isfinite(self.position_step_m) and 0 < self.position_step_m <= 5):
            raise ValueError(f"position_step_m={self.position_step_m!r}: must be in (0, 5] m")
        if not (np.isfinite(self.edge_trim_s) and 0 <= self.edge_trim_s <= 1):
            raise ValueError(f"edge_trim_s={self.edge_trim_s!r}: must be in [0, 1] s")
        if not (np.isfinite(self.coarse_step_hz) and 0 < self.coarse_step_hz <= 1):
            raise ValueError(f"coarse_step_hz={self.coarse_step_hz!r}: must be in (0, 1] Hz")
        lo, hi = self.band_hz
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"band_hz={self.band_hz!r}: must be (low, high) with 0 < low < high Hz")
        if not (np.isfinite(self.damping_ratio) and 0 <= self.damping_ratio < 0.5):
            raise ValueError(f"damping_ratio={self.damping_ratio!r}: must be in [0, 0.5)")


def tyre_force(body_acc_mps2, axle_acc_mps2, body_mass_kg: float, axle_mass_kg: float,
               gravity_mps2: float = GRAVITY_MPS2) -> np.ndarray:
    """P = (M_b + M_w) g + M_b ÿ_b + M_w ÿ_w (N, compression > 0)."""
    return ((body_mass_kg + axle_mass_kg) * gravity_mps2 + body_mass_kg * np.asarray(body_acc_mps2, dtype=float)
            + axle_mass_kg * np.asarray(axle_acc_mps2, dtype=float))


def tyre_force_parts(body_acc_mps2, axle_acc_mps2, body_mass_kg: float, axle_mass_kg: float,
                     gravity_mps2: float = GRAVITY_MPS2) -> np.ndarray:
    """The tyre force's body and axle parts, (2, n): [M_b (g + ÿ_b), M_w (g + ÿ_w)] (their sum is
    ``tyre_force``). Given to ``modal_profile`` as one axle's force, they are fitted with a
    scale each: the fit no longer depends on the body-to-axle mass ratio the estimator assumed
    (module docstring, 'Vehicle masses')."""
    return np.stack([body_mass_kg * (gravity_mps2 + np.asarray(body_acc_mps2, dtype=float)),
                     axle_mass_kg * (gravity_mps2 + np.asarray(axle_acc_mps2, dtype=float))])


def mode_shape(x_m, length_m: float) -> np.ndarray:
    x = np.asarray(x_m, dtype=float)
    return np.where((x >= 0) & (x <= length_m), np.sin(np.pi * np.clip(x, 0, length_m) / length_m), 0.0)


def _sdof_coefficients(fs: float, f_hz: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of ``signal.bilinear([1], [1, 2ζw, w²], fs)`` in closed form: with s = K(1 − z⁻¹)/
    (1 + z⁻¹), K = 2 fs, 1/(s² + 2ζws + w²) = (1 + z⁻¹)² / (K² (1 − z⁻¹)² + 2ζwK (1 − z⁻²) +
    w² (1 + z⁻¹)²). scipy's general polynomial route cost 2.3 ms a call, 2/3 of a profile;
    tests/test_modal_fit.py checks the two agree."""
    w = 2 * np.pi * fs / np.pi * np.tan(np.pi * f_hz / fs)   # prewarped analogue frequency
    k = 2.0 * fs
    a0 = k * k + 2 * zeta * w * k + w * w
    b = np.array([1.0, 2.0, 1.0]) / a0
    a = np.array([1.0, (2 * w * w - 2 * k * k) / a0, (k * k - 2 * zeta * w * k + w * w) / a0])
    return b, a


def _sdof(p: np.ndarray, fs: float, f_hz: float, zeta: float) -> np.ndarray:
    b, a = _sdof_coefficients(fs, f_hz, zeta)
    return signal.lfilter(b, a, p)


#: candidate frequencies per block in `modal_profile` (bounds memory: a few (block, n) arrays)
_BLOCK = 32


def modal_profile(t_s, x_axles, forces, residual_t_s, residual, f_grid, length_m: float,
                  tau_s: float | None = None, config: ModalFitConfig = ModalFitConfig(),
                  nuisance=None, nuisance_bound: float = np.inf, projected=None) -> np.ndarray:
    """FE(f) of one crossing (module docstring), on ``f_grid``.

    t_s: uniform time base of the window (front-axle entry onwards); x_axles, forces:
    per axle (front first) positions past the entry and tyre forces on t_s;
    residual_t_s / residual: the road-free residual (on t_s itself for a single axle,
    from t0 + τ for two axles); tau_s: the two-axle delay (None for one axle); nuisance:
    (m, n) signals on residual_t_s whose share of the residual is not the bridge's (the
    axles' snaps, 'CP error'): residual and model are compared in their complement; with a
    finite ``nuisance_bound`` each row may take only a coefficient in ±nuisance_bound instead
    (a box-bounded least squares, `_explained_bounded`; rows scaled so that 1 is the whole term).
    projected: (m, n) rows on residual_t_s projected out with any coefficient (the delay's
    error, module docstring), before the nuisance.
    """
    t = np.asarray(t_s, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    tr = np.asarray(residual_t_s, dtype=float)
    r = np.asarray(residual, dtype=float)
    X = None if nuisance is None else np.atleast_2d(np.asarray(nuisance, dtype=float))
    Y = None if projected is None else np.atleast_2d(np.asarray(projected, dtype=float))
    if config.edge_trim_s > 0:
        # the CPs' own end transients (module docstring: Record ends) out before band-passing
        keep = (tr >= tr[0] + config.edge_trim_s) & (tr <= tr[-1] - config.edge_trim_s)
        if np.count_nonzero(keep) >= max(16, tr.size // 4):
            tr, r = tr[keep], r[keep]
            X = None if X is None else X[:, keep]
            Y = None if Y is None else Y[:, keep]

    def band(Z):
        return zero_phase_butter(Z - Z.mean(axis=1, keepdims=True), fs, config.band_hz, axis=1)
    rb = zero_phase_butter(r - r.mean(), fs, config.band_hz)
    Xb = None if X is None else band(X)
    bounded = Xb is not None and np.isfinite(nuisance_bound)
    # rows projected out whatever their coefficient: ``projected``, and an unbounded nuisance
    free = [band(Y)] if Y is not None else []
    if Xb is not None and not bounded:
        free.append(Xb)
    basis = None
    if free:
        u, sv, _ = np.linalg.svd(np.vstack(free).T, full_matrices=False)
        rank = sv > 1e-9 * sv.max() if sv.size and sv.max() > 0 else np.zeros(sv.size, bool)
        basis = u[:, rank] if rank.any() else None           # (n, rank) orthonormal; none if all zero
    if basis is not None:
        rb = rb - basis @ (basis.T @ rb)
    if bounded:
        if Xb.shape[0] != 2:
            raise ValueError(f"nuisance: a bounded fit takes 2 rows (the axles' CP errors), got {Xb.shape[0]}")
        if basis is not None:
            Xb = Xb - (Xb @ basis) @ basis.T
        e0 = float(rb @ rb) + float(_box_qp(Xb @ Xb.T, Xb @ rb, nuisance_bound))
    er = float(rb @ rb)
    phis = [mode_shape(x, length_m) for x in x_axles]
    # a force per axle (n,), or its k parts (k, n) fitted with a scale each (tyre_force_parts)
    k_parts = int(np.asarray(forces[0]).shape[0]) if np.ndim(forces[0]) == 2 else 0
    p = np.zeros_like(t) if not k_parts else np.zeros((k_parts, t.size))
    for ph, P in zip(phis, forces):
        p += ph * np.asarray(P, dtype=float)
    # the products φ(x_a) q are formed on the residual's own time grid (q is smooth, so it
    # interpolates well; φ(x_a) q has a kink where an axle enters a vibrating bridge, and
    # its second derivative must be taken on the grid it is compared on, not interpolated)
    dtr = float(np.median(np.diff(tr)))
    if tau_s is None:
        ph_r = mode_shape(np.interp(tr, t, np.asarray(x_axles[0], dtype=float)), length_m)
    else:
        ph_r = mode_shape(np.interp(tr, t, np.asarray(x_axles[1], dtype=float)), length_m)
        ph_f = mode_shape(np.interp(tr - tau_s, t, np.asarray(x_axles[0], dtype=float)), length_m)
    # one axle whose residual lies on (a trimmed run of) t's own samples: the spline through q
    # at its own knots is q, so the samples are taken as they are
    knots = _own_knots(t, tr) if tau_s is None else None
    f_grid = np.asarray(f_grid, dtype=float)
    num = np.empty(f_grid.size)
    den = np.empty(f_grid.size)
    # blocks of candidates: one spline solve and one filtering pass per block, not per f
    for lo in range(0, f_grid.size, _BLOCK):
        fb = f_grid[lo:lo + _BLOCK]
        Q = np.array([_sdof(p, fs, float(f), config.damping_ratio) for f in fb])
        if k_parts:
            Q = Q.reshape(fb.size * k_parts, t.size)     # rows (f, part)
        if knots is not None:
            U = ph_r * Q[:, knots]
        else:
            qs = CubicSpline(t, Q, axis=1)
            U = ph_r * qs(tr)
            if tau_s is not None:
                U -= ph_f * qs(tr - tau_s)
        S = np.gradient(np.gradient(U, dtr, axis=1), dtr, axis=1)
        S -= S.mean(axis=1, keepdims=True)
        Sb = zero_phase_butter(S, fs, config.band_hz, axis=1)
        if basis is not None:
            Sb -= (Sb @ basis) @ basis.T
        if bounded:
            num[lo:lo + fb.size] = e0 - _explained_bounded(Sb.reshape(fb.size, max(k_parts, 1), -1), rb, Xb,
                                                           nuisance_bound)
            den[lo:lo + fb.size] = e0
            continue
        if k_parts:
            num[lo:lo + fb.size], den[lo:lo + fb.size] = _explained_by_parts(Sb.reshape(fb.size, k_parts, -1), rb, er)
            continue
        num[lo:lo + fb.size] = (Sb @ rb) ** 2
        den[lo:lo + fb.size] = np.einsum("ij,ij->i", Sb, Sb) * er
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def _own_knots(t: np.ndarray, tr: np.ndarray) -> slice | None:
    """The slice of t that is tr exactly (a contiguous run of its samples), or None."""
    if tr.size == 0 or tr.size > t.size:
        return None
    i = int(np.searchsorted(t, tr[0]))
    if i + tr.size > t.size or not np.array_equal(t[i:i + tr.size], tr):
        return None
    return slice(i, i + tr.size)


def _explained_by_parts(Sb: np.ndarray, rb: np.ndarray, er: float) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) with num / den the fraction of |rb|² the best combination of the k model
    parts explains, vᵀ G⁻¹ v / |rb|² (G = Sb Sbᵀ, v = Sb rb per candidate), for Sb (B, k, n).
    A tiny ridge (1e-12 of the trace) keeps a part that is all zero from making G singular."""
    v = Sb @ rb                                              # (B, k)
    G = np.einsum("bkn,bln->bkl", Sb, Sb)
    ridge = (1e-12 * np.trace(G, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(G.shape[1])
    c = np.linalg.solve(G + ridge, v[..., None])[..., 0]
    return np.einsum("bk,bk->b", c, v), np.full(v.shape[0], er)


def _box_qp(H: np.ndarray, g: np.ndarray, bound: float) -> np.ndarray:
    """min over |c_i| <= bound of cᵀHc − 2gᵀc, for H (..., 2, 2) positive semi-definite and
    g (..., 2). Convex, so the minimum is the unconstrained one when it is inside the box, and
    otherwise on an edge, where it is the clipped 1-D optimum: the least of those five."""
    H = np.asarray(H, dtype=float)
    g = np.asarray(g, dtype=float)
    ridge = (1e-12 * (H[..., 0, 0] + H[..., 1, 1]) + 1e-300)[..., None, None] * np.eye(2)
    inner = np.linalg.solve(H + ridge, g[..., None])[..., 0]
    cands = [np.where(np.all(np.abs(inner) <= bound, axis=-1, keepdims=True), inner, np.nan)]
    for i in (0, 1):
        j = 1 - i
        hjj = H[..., j, j]
        for s in (-bound, bound):
            cj = np.clip((g[..., j] - H[..., j, i] * s) / np.where(hjj > 0, hjj, 1.0), -bound, bound)
            cj = np.where(hjj > 0, cj, 0.0)
            c = np.empty_like(g)
            c[..., i], c[..., j] = s, cj
            cands.append(c)
    vals = [np.einsum("...i,...ij,...j->...", c, H, c) - 2 * np.einsum("...i,...i->...", g, c) for c in cands]
    return np.nanmin(np.stack(vals), axis=0)


def _explained_bounded(Sb: np.ndarray, rb: np.ndarray, Xb: np.ndarray, bound: float) -> np.ndarray:
    """min over a (free) and |c_i| <= bound of |rb − Sbᵀa − Xbᵀc|², per candidate, for the model
    parts Sb (B, k, n) and the two nuisance rows Xb (2, n): a eliminated in closed form (its
    normal equations given c), then the 2-variable box problem `_box_qp` on what is left."""
    Gss = np.einsum("bkn,bln->bkl", Sb, Sb)
    Gss = Gss + (1e-12 * np.trace(Gss, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(Gss.shape[1])
    vs = Sb @ rb                                              # (B, k)
    Gsx = Sb @ Xb.T                                           # (B, k, 2)
    sol = np.linalg.solve(Gss, np.concatenate([vs[..., None], Gsx], axis=2))
    w, W = sol[..., 0], sol[..., 1:]                          # Gss⁻¹ vs, Gss⁻¹ Gsx
    H = (Xb @ Xb.T)[None] - np.einsum("bkm,bkl->bml", Gsx, W)
    g = (Xb @ rb)[None] - np.einsum("bkm,bk->bm", Gsx, w)
    e_s = float(rb @ rb) - np.einsum("bk,bk->b", vs, w)
    return e_s + _box_qp(H, g, bound)


def best_offset(t_s, x_axles, forces, residual_t_s, residual, f_grid, length_m: float,
                tau_s: float | None = None, config: ModalFitConfig = ModalFitConfig()) -> float:
    """Position offset δ (m, added to the reported positions) that lets mode 1 explain the
    most of the residual, searched on a coarse frequency grid over ``f_grid``'s range."""
    if config.position_search_m <= 0:
        return 0.0
    fc = np.arange(float(f_grid[0]), float(f_grid[-1]) + 1e-9, config.coarse_step_hz)
    offs = np.arange(-config.position_search_m, config.position_search_m + 1e-9, config.position_step_m)
    best, best_d = -1.0, 0.0
    for d in offs:
        fe = modal_profile(t_s, [np.asarray(x, dtype=float) + d for x in x_axles], forces, residual_t_s, residual,
                           fc, length_m, tau_s, config)
        if fe.max() > best:
            best, best_d = float(fe.max()), float(d)
    return best_d
