"""Figures of the parametric study (matplotlib Agg), in the spirit of the seed paper.

Paper-figure reproductions (Figs 4–7, 10, 11, 13) use dedicated noise-free crossings as the
paper does before its parametric study; Figs 14–16 and the method figures use the study grid
(2 % noise). Every FFT is normalised to its peak over 0–20 Hz, as the paper plots them.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import sys
from typing import Dict, List, Optional

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cp_sim.study.scenarios import simulate_figure_crossings  # noqa: E402

DPI = 100
AXLE_HOP_HZ = 11.35   # Table 2 quarter car (paper: 11.3 Hz)
BOUNCE_HZ = 1.887
COLORS = {"cp": "tab:red", "axle": "tab:blue", "body": "tab:green", "method": "tab:purple",
          "pooled": "darkviolet", "truth": "black", "floor": "tab:orange", "ceil": "0.5"}


def _spec(x, fs, fmax=20.0, fnorm_min=0.0):
    """(f, A / max A) on 0..fmax; the max is taken over f >= fnorm_min (values above 1 clipped)."""
    from cp_estimator.signal.spectrum import amplitude_spectrum
    s = amplitude_spectrum(np.asarray(x, float), fs)
    f, a = s.normalised(fmax)
    if fnorm_min > 0:
        sel = f >= fnorm_min
        a = np.minimum(a / a[sel].max(), 1.0)
    return f, a


def _thin(*arrays, n_max=4000):
    """Every k-th sample for line plots of band-limited (≤ 30 Hz) signals: smaller PNGs."""
    k = max(1, arrays[0].size // n_max)
    return [a[::k] for a in arrays]


def _on(c):
    return c.on_bridge


def _process(c, **kw):
    from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing
    m = _on(c)
    body = c.body_acc_meas_mps2[m] if c.body_acc_meas_mps2 is not None else np.zeros(int(m.sum()))
    return process_crossing(c.t_s[m], body, c.axle_acc_meas_mps2[m], c.speed_mps, PipelineConfig(**kw))


def _mark(ax, f1, extra=True, label=True):
    ax.axvline(f1, color=COLORS["truth"], ls="--", lw=1, label=f"FE f1 = {f1:.2f} Hz" if label else None)
    if extra:
        ax.axvline(BOUNCE_HZ, color="0.6", ls=":", lw=1, label=f"body bounce {BOUNCE_HZ:.2f} Hz" if label else None)
        ax.axvline(AXLE_HOP_HZ, color="0.3", ls=":", lw=1, label=f"axle hop {AXLE_HOP_HZ:.1f} Hz" if label else None)


def _save(fig, out_dir, name, written):
    path = os.path.join(out_dir, name)
    # tight_layout leaves a placeholder layout engine, for which savefig draws the figure
    # once more (unrendered) before it renders: ~0.13 s a figure for nothing
    fig.set_layout_engine(None)
    # zlib level 1: the same pixels as the default level 6, ~10 % larger files, and
    # ~20 % of savefig's time less
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 1})
    plt.close(fig)
    written.append(name)


def _responses_and_fft(c, est, title, out_dir, name, written, f1, fft_note=""):
    t, cp, ax_, bd = _thin(est.t_s - est.t_s[0], est.cp_acc_mps2, est.axle_acc_mps2, est.body_acc_mps2)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7))
    a1.plot(t, cp, color=COLORS["cp"], lw=0.8, label="CP (Eq. 5)")
    a1.plot(t, ax_, color=COLORS["axle"], lw=0.8, label="axle")
    a1.plot(t, bd, color=COLORS["body"], lw=0.8, label="body")
    a1.set_xlabel("time on the bridge (s)")
    a1.set_ylabel("acceleration (m/s²)")
    a1.set_title(f"(a) {title}: responses (band-limited 30 Hz)")
    a1.legend(loc="upper right", fontsize=9)
    for sig, key, lab in ((est.cp_acc_mps2, "cp", "CP"), (est.axle_acc_mps2, "axle", "axle"),
                          (est.body_acc_mps2, "body", "body")):
        f, a = _spec(sig, est.fs_hz)
        a2.plot(f, a, color=COLORS[key], lw=1.2, label=lab)
    _mark(a2, f1)
    a2.set_xlim(0, 20)
    a2.set_xlabel("frequency (Hz)")
    a2.set_ylabel("normalised FFT amplitude (–)")
    a2.set_title(f"(b) normalised FFT, 0–20 Hz{fft_note}")
    a2.legend(loc="upper right", fontsize=9)
    fig.tight_layout()
    _save(fig, out_dir, name, written)


def paper_figures(cfg, crossings: Dict[str, object], out_dir: str, written: List[str]) -> Dict[str, float]:
    """Figs 4, 5, 6, 7, 10, 11, 13. Returns the numbers quoted in RESULTS.md."""
    from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives, low_pass
    from cp_estimator.crossing.cp_response import cp_from_derivatives
    from cp_estimator.signal.discontinuities import remove_discontinuities
    nums: Dict[str, float] = {}

    # Fig 4: smooth road, no damping, 2 m/s
    c = crossings["fig4"]
    est = _process(c)
    f1 = float(c.frequencies_hz[0])
    nums.update(fig4_f_cp_hz=est.f_cp_hz, fig4_f_axle_hz=est.f_axle_hz, fig4_f_body_hz=est.f_body_hz, fig4_f1_hz=f1)
    _responses_and_fft(c, est, "smooth road, no bridge damping, 2 m/s", out_dir, "fig04_smooth_road_2mps.png",
                       written, f1)

    # Fig 5: the class-A profile over the bridge (seed 0), point and disk paths
    c6, ca = crossings["fig6"], crossings["fig10a"]
    m = _on(c6)
    fig, (ax, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax.plot(c6.x_m[m], 1e3 * c6.profile_m[m], color="0.4", lw=1, label="pavement r(x) (point contact)")
    ax.plot(ca.x_m[_on(ca)], 1e3 * ca.profile_m[_on(ca)], color=COLORS["cp"], lw=1, ls="--",
            label="path of the 800 mm rigid disk h(x)")
    ax.set_ylabel("surface height (mm)")
    ax.set_title("Fig 5: ISO 8608 class A, Gd(n0) = 32e-6 m³ (seed 0), 0.011–2.83 cycles/m")
    ax.legend(fontsize=9)
    n = min(int(m.sum()), int(_on(ca).sum()))
    a2.plot(ca.x_m[_on(ca)][:n], 1e6 * (ca.profile_m[_on(ca)][:n] - c6.profile_m[m][:n]), color=COLORS["cp"], lw=1,
            label="disk path − pavement (the disk bridges the troughs)")
    a2.set_xlabel("position on the bridge (m)")
    a2.set_ylabel("h − r (µm)")
    a2.legend(fontsize=9, loc="lower right")
    fig.tight_layout()
    _save(fig, out_dir, "fig05_profile.png", written)
    nums["fig5_profile_rms_mm"] = float(1e3 * np.std(c6.profile_m[m]))

    # Fig 6: class A, point contact, 1 m/s
    est6 = _process(c6)
    f1 = float(c6.frequencies_hz[0])
    nums.update(fig6_f_cp_hz=est6.cp.candidate_hz, fig6_cp_valid=float(est6.valid))
    _responses_and_fft(c6, est6, "class A road, point contact, 1 m/s", out_dir, "fig06_rough_point_1mps.png",
                       written, f1)

    # Fig 7: CP minus profile acceleration vs bridge acceleration under the tyre, 1 s window
    fs = c6.fs_hz
    prof = low_pass(c6.profile_acc_mps2[m], fs)
    bridge = low_pass(c6.bridge_acc_at_contact_mps2[m], fs)
    diff = est6.cp_acc_mps2 - prof
    t = est6.t_s - est6.t_s[0]
    w = (t >= 7.0) & (t <= 8.0)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    a1.plot(t[w], est6.cp_acc_mps2[w], color=COLORS["cp"], lw=1, label="CP (Eq. 5)")
    a1.plot(t[w], prof[w], color="0.4", lw=1, ls="--", label="profile acceleration v² r''")
    a1.set_ylabel("acceleration (m/s²)")
    a1.set_title("(a) 1 m/s, class A, point contact: CP and profile acceleration")
    a1.legend(fontsize=9, loc="upper right")
    a2.plot(t[w], 1e3 * diff[w], color=COLORS["cp"], lw=1, label="CP − profile acceleration")
    a2.plot(t[w], 1e3 * bridge[w], color="k", lw=1, ls="--", label="bridge acceleration under the tyre")
    a2.set_xlabel("time on the bridge (s)")
    a2.set_ylabel("acceleration (mm/s²)")
    corr = float(np.corrcoef(diff, bridge)[0, 1])
    a2.set_title(f"(b) Fig 7: CP with the profile removed vs bridge (corr {corr:.3f} over the crossing)")
    a2.legend(fontsize=9, loc="upper right")
    fig.tight_layout()
    _save(fig, out_dir, "fig07_cp_minus_profile_1mps.png", written)
    nums.update(fig7_corr=corr, fig7_rms_profile=float(np.std(prof)), fig7_rms_bridge=float(np.std(bridge)),
                fig7_rms_diff_minus_bridge=float(np.std(diff - bridge)))

    # Fig 10: discontinuities of the disk CP (class A: none; class E: many)
    wide = DerivativeConfig(cutoff_hz=300.0)
    fig, axes = plt.subplots(2, 1, figsize=(9, 7))
    for ax, key, lab in ((axes[0], "fig10a", "class A (the paper's road)"),
                         (axes[1], "fig10e", "class E (rougher, Gd(n0) = 8.2e-3 m³): for contrast")):
        c = crossings[key]
        mm = _on(c)
        ad = band_limited_derivatives(c.axle_acc_meas_mps2[mm], c.fs_hz, wide)
        bd = band_limited_derivatives(c.body_acc_meas_mps2[mm], c.fs_hz, wide)
        cpw = cp_from_derivatives("eq5", ad, bd)
        cleaned, n_rep = remove_discontinuities(cpw, 10.0, 400)
        tt = c.t_s[mm] - c.t_s[mm][0]
        jumps = np.abs(np.diff(c.contact_x_m[mm]) - c.speed_mps / c.fs_hz) > 0.01  # contact moves > 1 cm in one step
        ax.plot(tt, cpw, color="0.6", lw=0.6, label="CP, 300 Hz band (before cleaning)")
        ax.plot(tt, cleaned, color=COLORS["cp"], lw=0.8, label=f"cleaned: {n_rep} samples replaced")
        if jumps.any():
            ax.plot(tt[1:][jumps], cpw[1:][jumps], "kx", ms=5, label=f"contact jumps ({int(jumps.sum())})")
        ax.set_ylabel("CP acceleration (m/s²)")
        ax.set_title(f"{lab}, 800 mm disk, 1 m/s, no noise")
        ax.legend(fontsize=8, loc="upper right")
        nums[f"{key}_replaced"] = float(n_rep)
        nums[f"{key}_contact_jumps"] = float(jumps.sum())
    axes[1].set_xlabel("time on the bridge (s)")
    fig.tight_layout()
    _save(fig, out_dir, "fig10_discontinuities.png", written)

    # Fig 11: processed CP of the disk crossing (class A, 1 m/s) and FFTs
    c = crossings["fig10a"]
    est = _process(c)
    nums.update(fig11_f_cp_candidate_hz=est.cp.candidate_hz, fig11_cp_valid=float(est.valid),
                fig11_replaced=float(est.discontinuities_replaced))
    _responses_and_fft(c, est, f"class A, 800 mm rigid disk, 1 m/s ({est.discontinuities_replaced} samples "
                       "replaced)", out_dir, "fig11_disk_processed_1mps.png", written, float(c.frequencies_hz[0]))

    # Fig 13: Eq. 5 vs Eq. 6 at 2 m/s (smooth road and class A disk)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, lab in ((axes[0], "fig13s", "smooth road"), (axes[1], "fig13a", "class A, 800 mm disk")):
        c = crossings[key]
        e5, e6 = _process(c), _process(c, formula="eq6")
        f, a5 = _spec(e5.cp_acc_mps2, c.fs_hz)
        f, a6 = _spec(e6.cp_acc_mps2, c.fs_hz)
        ax.plot(f, a5, color=COLORS["cp"], lw=1.2, label=f"Eq. 5 quarter car (peak {e5.cp.candidate_hz:.2f} Hz)")
        ax.plot(f, a6, color="tab:brown", lw=1.2, ls="--", label=f"Eq. 6 sprung mass (peak {e6.cp.candidate_hz:.2f} Hz)")
        _mark(ax, float(c.frequencies_hz[0]))
        ax.set_xlim(0, 20)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("normalised FFT amplitude (–)")
        ax.set_title(f"Fig 13, 2 m/s, {lab}")
        ax.legend(fontsize=8, loc="upper right")
        nums[f"{key}_eq5_peak_hz"] = e5.cp.candidate_hz
        nums[f"{key}_eq6_peak_hz"] = e6.cp.candidate_hz
    fig.tight_layout()
    _save(fig, out_dir, "fig13_eq5_vs_eq6_2mps.png", written)
    return nums


# ---------------------------------------------------------------------------
# Grid figures
# ---------------------------------------------------------------------------

def _agg(records, speed, loc, key, valid_key=None):
    """depth → mean of key over seeds (valid only when valid_key is given); NaN if none."""
    out = {}
    for r in records:
        if r["speed_mps"] != speed and speed is not None:
            continue
        if not (r["damage_location"] == loc or r["damage_location"] is None):
            continue
        v = r[key]
        if v is None or (valid_key and not r[valid_key]):
            continue
        out.setdefault(r["damage_depth"], []).append(v)
    return {d: float(np.mean(v)) for d, v in out.items()}


def _truth(records, loc):
    t = {}
    for r in records:
        if r["damage_location"] == loc or r["damage_location"] is None:
            t[r["damage_depth"]] = r["f1_true_hz"]
    d = sorted(t)
    return np.array(d), np.array([t[x] for x in d])


def _line(ax, dmap, depths, **kw):
    y = np.array([dmap.get(d, np.nan) for d in depths])
    if np.all(np.isnan(y)):
        return
    ax.plot(100 * np.asarray(depths), y, **kw)


def grid_figures(cfg, records, summary, pooled_cases, out_dir, written, part=None):
    """Figs 14-18 from the grid; ``part`` "damage" = Figs 14-16 only, "speed" = 17-18 only."""
    locs = sorted({r["damage_location"] for r in records if r["damage_location"] is not None})
    speeds = sorted({r["speed_mps"] for r in records})
    if part == "speed":
        locs = []

    # Fig 14: 1 and 7 m/s
    sp14 = [v for v in (1.0, 7.0) if v in speeds] or speeds[:2]
    if locs:
        fig, axes = plt.subplots(1, len(locs), figsize=(6.5 * len(locs), 6), squeeze=False)
        for ax, loc in zip(axes[0], locs):
            d, f = _truth(records, loc)
            ax.plot(100 * d, f, "k-", lw=2, label="FE f1 (truth)")
            ax.axhline(AXLE_HOP_HZ, color="0.3", ls=":", label=f"axle hop {AXLE_HOP_HZ:.1f} Hz")
            for v, ls in zip(sp14, ("-", ":")):
                _line(ax, _agg(records, v, loc, "axle_candidate_hz"), d, color=COLORS["axle"], ls=ls, marker="s",
                      label=f"axle peak, {v:g} m/s")
                _line(ax, _agg(records, v, loc, "cp_candidate_hz"), d, color=COLORS["cp"], ls=ls, marker="o",
                      mfc="none", label=f"CP peak (paper processing), {v:g} m/s")
                _line(ax, _agg(records, v, loc, "f_cp_hz", "cp_valid"), d, color=COLORS["cp"], ls=ls, marker="o",
                      label=f"CP valid, {v:g} m/s")
                _line(ax, _agg(records, v, loc, "method_candidate_hz"), d, color=COLORS["method"], ls=ls,
                      marker="^", label=f"road-reference method peak, {v:g} m/s")
            ax.set_xlabel("crack depth (% of section depth)")
            ax.set_ylabel("identified first frequency (Hz)")
            ax.set_title(f"Fig 14: crack at {loc:g} L, mean over {len(cfg.seeds)} road seeds")
            ax.set_ylim(0, 21)
        h, lab = axes[0][0].get_legend_handles_labels()
        fig.legend(h, lab, loc="lower center", ncol=4, fontsize=8)
        fig.tight_layout(rect=(0, 0.1, 1, 1))
        _save(fig, out_dir, "fig14_f1_vs_damage_1_7mps.png", written)

    # Figs 15–16: averaged over speeds
    pooled_by = {(p["damage_location"], p["damage_depth"]): p for p in pooled_cases}
    for loc, name, fig_no in ((0.5, "fig15_midspan_avg_speeds.png", 15), (0.75, "fig16_quarter_span_avg_speeds.png", 16)):
        if loc not in locs:
            continue
        fig, ax = plt.subplots(figsize=(11, 5))
        d, f = _truth(records, loc)
        ax.plot(100 * d, f, "k-", lw=2, label="FE f1 (truth)")
        ax.axhline(AXLE_HOP_HZ, color="0.3", ls=":", label=f"axle hop {AXLE_HOP_HZ:.1f} Hz")
        _line(ax, _agg(records, None, loc, "axle_candidate_hz"), d, color=COLORS["axle"], marker="s",
              label="axle peak, mean over speeds")
        _line(ax, _agg(records, None, loc, "cp_candidate_hz"), d, color=COLORS["cp"], marker="o", mfc="none",
              label="CP peak (paper processing), mean over speeds")
        cpv = _agg(records, None, loc, "f_cp_hz", "cp_valid")
        _line(ax, cpv, d, color=COLORS["cp"], marker="o", label="CP valid only (paper's averaging)")
        _line(ax, _agg(records, None, loc, "f_method_hz", "method_valid"), d, color=COLORS["method"], marker="^",
              label="road-reference method, valid crossings, mean")
        pm = {dd: (pooled_by.get((loc if dd > 0 else None, dd)) or {}).get("f_method_pooled_hz") for dd in d}
        pm = {k: v for k, v in pm.items() if v is not None}
        _line(ax, pm, d, color=COLORS["pooled"], marker="*", ms=10, lw=2,
              label="road-reference method, all crossings pooled")
        ax.set_xlabel("crack depth (% of section depth)")
        ax.set_ylabel("identified first frequency (Hz)")
        where = "midspan" if loc == 0.5 else "¾ span"
        note = "" if cpv else " (no valid CP estimate at any speed)"
        ax.set_title(f"Fig {fig_no}: crack at {where}, speeds {speeds[0]:g}–{speeds[-1]:g} m/s{note}", fontsize=10)
        ax.set_ylim(0, 21)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        _save(fig, out_dir, name, written)
        # zoom on the bridge band
        fig, ax = plt.subplots(figsize=(8, 4.5))
        ax.plot(100 * d, f, "k-", lw=2, label="FE f1 (truth)")
        ax.fill_between(100 * d, f * (1 - cfg.success_tolerance), f * (1 + cfg.success_tolerance), color="0.85",
                        label=f"±{100 * cfg.success_tolerance:g} % (success)")
        _line(ax, _agg(records, None, loc, "f_method_hz", "method_valid"), d, color=COLORS["method"], marker="^",
              label="method, valid crossings, mean over speeds")
        _line(ax, pm, d, color=COLORS["pooled"], marker="*", ms=10, lw=2, label="method, all crossings pooled")
        _line(ax, cpv, d, color=COLORS["cp"], marker="o", label="CP valid (paper processing)")
        ax.set_xlabel("crack depth (% of section depth)")
        ax.set_ylabel("identified first frequency (Hz)")
        ax.set_title(f"Fig {fig_no} (zoom): crack at {where}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        _save(fig, out_dir, name.replace(".png", "_zoom.png"), written)

    if part == "damage":
        return
    # Success rate by speed
    ps = summary["per_speed"]
    v = [p["speed_mps"] for p in ps]
    fig, ax = plt.subplots(figsize=(12, 5))
    for key, lab, col, mk, ls in (("axle", "axle (paper processing)", COLORS["axle"], "s", "-"),
                                  ("cp", "CP (paper processing)", COLORS["cp"], "o", "-"),
                                  ("cp_speed_aware", "CP, band above 1.1·v·n_max", COLORS["floor"], "v", "-"),
                                  ("method", "road-reference method, one crossing", COLORS["method"], "^", "-"),
                                  ("ceiling_road_removed", "ceiling: CP − true road share", COLORS["ceil"], "", "--"),
                                  ("ceiling_bridge_truth", "ceiling: true bridge acc. under tyre", "k", "", ":")):
        ax.plot(v, [100 * (p[key]["success_rate"] or 0) for p in ps], color=col, marker=mk or None, ls=ls, label=lab)
    pooled_rows = summary.get("method_pooled", {}).get("per_speed", {}).get("summary", [])
    if pooled_rows:
        ax.plot([r["group"] for r in pooled_rows], [100 * (r["success_rate"] or 0) for r in pooled_rows],
                color=COLORS["pooled"], marker="*", ms=10, label=f"method, {len(cfg.seeds)} passes pooled")
    groups = summary.get("method_pooled", {}).get("per_speed_group", {}).get("summary", [])
    ctrl = {r["group"]: r for r in summary.get("cp_pooled_control", {}).get("per_speed_group", {}).get("summary", [])}
    for i, r in enumerate(groups):
        lo, hi = (float(x) for x in r["group"].split()[0].split("-"))
        ax.plot([lo, hi], [100 * r["success_rate"]] * 2, color=COLORS["pooled"], lw=5, alpha=0.45,
                solid_capstyle="butt", label="method, all passes of the speed group pooled" if i == 0 else None)
        c = ctrl.get(r["group"])
        if c is not None:
            ax.plot([lo, hi], [100 * c["success_rate"]] * 2, color=COLORS["cp"], lw=5, alpha=0.3,
                    solid_capstyle="butt", label="control: CP (no subtraction) pooled the same way" if i == 0 else None)
    ax.set_xlabel("vehicle speed (m/s)")
    ax.set_ylabel(f"success rate (%), |f − f1| < {100 * cfg.success_tolerance:g} % and valid")
    ax.set_ylim(-3, 103)
    ax.set_title("Success rate by speed (class A, 800 mm disk, 2 % noise)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    _save(fig, out_dir, "fig17_success_by_speed.png", written)

    # Cause: road vs bridge share, road band vs f1
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    a1.semilogy(v, [p["median_rms_profile_acc_mps2"] for p in ps], "o-", color="0.3", label="profile acc. v² h'' (RMS)")
    a1.semilogy(v, [p["median_rms_bridge_acc_mps2"] for p in ps], "s-", color="k", label="bridge acc. under tyre (RMS)")
    a1.set_xlabel("vehicle speed (m/s)")
    a1.set_ylabel("RMS on the bridge (m/s²)")
    a1.set_title("(a) road vs bridge share of the CP (median over grid)")
    a1.legend(fontsize=8)
    vv = np.linspace(0, max(v), 50)
    a2.plot(vv, 2.83 * vv, color="0.3", label="top of road band v·n_max (2.83·v Hz)")
    f1s = [r["f1_true_hz"] for r in records]
    a2.axhspan(min(f1s), max(f1s), color="tab:red", alpha=0.3, label="FE f1 range of the grid")
    a2.axhspan(3.0, 12.0, color="tab:purple", alpha=0.08, label="method search band 3–12 Hz")
    a2.set_xlabel("vehicle speed (m/s)")
    a2.set_ylabel("frequency (Hz)")
    a2.set_ylim(0, 30)
    a2.set_title("(b) where the road's temporal band reaches f1")
    a2.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    _save(fig, out_dir, "fig18_road_vs_bridge.png", written)


def method_example(cfg, reference, c, out_dir, written) -> Dict[str, float]:
    """One noisy grid-like crossing (7 m/s): CP spectrum before / after road subtraction."""
    from cp_estimator.fusion.multi_crossing import identify_with_reference
    seed = cfg.seeds[0]
    speed = c.speed_mps
    est = _process(c)
    em, resid, _ = identify_with_reference(c.x_m[_on(c)], est.cp_acc_mps2, speed, c.fs_hz, reference)
    f1 = float(c.frequencies_hz[0])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7))
    t, cp_t, res_t = _thin(est.t_s - est.t_s[0], est.cp_acc_mps2, resid)
    a1.plot(t, cp_t, color=COLORS["cp"], lw=0.6, label="CP (Eq. 5)")
    a1.plot(t, res_t, color=COLORS["method"], lw=0.8, label="CP − v² ĥ''(x) (road-reference residual)")
    a1.set_xlabel("time on the bridge (s)")
    a1.set_ylabel("acceleration (m/s²)")
    a1.set_title(f"(a) {speed:g} m/s, class A, 800 mm disk, 2 % noise, intact bridge, road seed {seed}")
    a1.legend(fontsize=9, loc="upper right")
    f, a = _spec(est.cp_acc_mps2, c.fs_hz)
    a2.plot(f, a, color=COLORS["cp"], lw=1.2, label=f"CP: peak {est.cp.candidate_hz:.2f} Hz (= v × road wavenumber)")
    f, a = _spec(resid, c.fs_hz, fnorm_min=1.0)
    a2.plot(f, a, color=COLORS["method"], lw=1.2,
            label=f"residual: peak {em.candidate_hz:.2f} Hz ({'valid' if em.valid else 'invalid'})")
    _mark(a2, f1)
    a2.axvspan(3, 12, color="tab:purple", alpha=0.07, label="method search band")
    a2.set_xlim(0, 20)
    a2.set_xlabel("frequency (Hz)")
    a2.set_ylabel("normalised FFT amplitude (–)")
    a2.set_title("(b) normalised FFTs (residual normalised above 1 Hz; survey pass 0.5 m/s, same road)")
    a2.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    _save(fig, out_dir, f"fig19_method_example_{speed:g}mps.png", written)
    return {"example_speed_mps": speed, "example_cp_peak_hz": est.cp.candidate_hz,
            "example_method_peak_hz": em.candidate_hz, "example_f1_hz": f1,
            "example_rms_cp": float(np.std(est.cp_acc_mps2)), "example_rms_residual": float(np.std(resid))}


def paper_part(cfg, out_dir, crossings=None):
    """The dedicated crossings and the paper figures (no grid result needed):
    (crossings, written, numbers), for ``make_all(paper=...)``."""
    written: List[str] = []
    if crossings is None:
        crossings = simulate_figure_crossings(cfg)
    nums = paper_figures(cfg, crossings, out_dir, written)
    return crossings, written, nums


def _speed_figures(cfg, records, summary, pooled_cases, out_dir, ref, fig19):
    """Figs 17-18 and the method example (Fig 19): (names written, numbers)."""
    written: List[str] = []
    grid_figures(cfg, records, summary, pooled_cases, out_dir, written, part="speed")
    nums = method_example(cfg, ref, fig19, out_dir, written) if ref is not None else {}
    return written, nums


def make_all(cfg, records, summary, references, out_dir, progress=True, crossings=None, pooled=None,
             paper=None, helper_process=False) -> List[str]:
    """Every figure; ``paper`` = a ``paper_part`` result already drawn (else drawn here);
    ``helper_process``: draw Figs 17-19 in a forked process meanwhile (same files)."""
    if progress:
        sys.stderr.write("study: figures ...\n")
    crossings, written, nums = paper if paper is not None else paper_part(cfg, out_dir, crossings)
    written, nums = list(written), dict(nums)
    pooled_cases = (pooled or {}).get("all_speeds", [])
    ref = references.get(cfg.seeds[0]) if references else None
    args = (cfg, records, summary, pooled_cases, out_dir, ref, crossings["fig19"])
    if helper_process and "fork" in mp.get_all_start_methods():
        # Figs 17-19 in a forked helper while this process draws Figs 14-16
        with mp.get_context("fork").Pool(1) as pool:
            rest = pool.apply_async(_speed_figures, args)
            grid_figures(cfg, records, summary, pooled_cases, out_dir, written, part="damage")
            more, extra = rest.get()
    else:
        grid_figures(cfg, records, summary, pooled_cases, out_dir, written, part="damage")
        more, extra = _speed_figures(*args)
    written += more
    nums.update(extra)
    summary["figure_numbers"] = {k: (None if v is None or not np.isfinite(v) else round(float(v), 6))
                                 for k, v in nums.items()}
    return written
