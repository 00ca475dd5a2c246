"""What limits a fast crossing: per-crossing measurements of the information a crossing carries
about f1, per speed bin, next to the product's own residual (issue 21, item 5).

One trial as in ``fleet_trials`` (the product's cut and ``BridgeMonitor``; position error 0,
the same track), and per crossing:

* record: ``T_s`` = L/v (one axle on the span), ``cycles`` of f1 in it (f1 T), ``fft_res_hz``
  v/L (a model fit is not limited by it);
* ``truth_fit_pct`` — CEILING (simulator truth: exact position, true tyre force(s), no road,
  no noise): the mode-1 output-error fit (``modal_fit.modal_profile``, no trim) of the bridge's
  share of the CP (``bridge_share_of_cp``: d²/dt² of the bridge deflection under the tyre,
  band-limited like the CP; two axles: rear minus front delayed by the true τ = d/v), error of
  its peak in %; ``truth_within_1pct`` the share of crossings within 1 %;
* ``f1_share`` — of that bridge share while the front axle is on the span, the energy within
  f1 ± 15 % of 1–30 Hz (the rest is the forced response to the moving load);
* ``free_ratio`` — the bridge's free vibration after the (last) axle has left: midspan
  acceleration RMS over 5 periods of f1 after the exit over its RMS while loaded. Real, but
  under no tyre: the vehicle's sensors are on rigid ground then and cannot see it;
* ``road_hz`` — v·n_max (2.83 v Hz), the top of the road's temporal band;
* ``snr_db`` / ``snr_inner_db`` — the product's residual (learned road, or the two-axle
  difference as the fusion forms it) against the truth of the same signal:
  10 log10(E_bridge / E_rest) in ``band`` (3–12 Hz, brick-wall DFT: a Butterworth skirt lets
  the road at 12–30 Hz in), E_rest the energy of residual − truth (road left over, noise, the
  CPs' end transients); inner: without the ends the modal fit leaves out (``edge_trim_s``);
* two axles: ``comb`` = 2|sin(π f1 τ)| at the true τ; ``tau_err_us`` |product τ − d/v|;
  ``snr_true_tau_db`` — CEILING: the inner SNR with the true τ instead of the estimated one;
* the product: whether the crossing was used, its single-crossing fit (``single_valid_2pct``:
  valid and within 2 %).

``speed_table(rows, bins, f1)`` makes the medians per speed bin; ``format_table`` the Markdown
(``bench/bench_speed_ceiling.py`` prints it; docs/traffic_speeds.md quotes it).
"""
from __future__ import annotations

import math
from typing import List, Sequence

import numpy as np

F1_SHARE_BAND = 0.15     # ± fraction of f1 counted as "at f1" in f1_share
N_MAX_CYCLES_PER_M = 2.83    # ISO 8608 band top (DESIGN.md)


def _band_energy(x, fs, band):
    """Energy of x in band by a brick-wall DFT mask (linear trend removed, 10 % Tukey taper).
    Not a Butterworth: at speed the CP's road reaches 30 Hz and is 30–40 dB above the bridge,
    and a 4th-order skirt lets enough of 12–30 Hz through to swamp a 3–12 Hz comparison."""
    x = np.asarray(x, float)
    n = x.size
    k = np.arange(n)
    y = x - np.polyval(np.polyfit(k, x, 1), k)
    from scipy.signal.windows import tukey
    Y = np.fft.rfft(y * tukey(n, 0.1))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    sel = (f >= band[0]) & (f <= band[1])
    return float(2 * np.sum(np.abs(Y[sel]) ** 2) / n)


def bridge_share_of_cp(c, rear: bool = False) -> np.ndarray:
    """The bridge's share of the CP under the (front or rear) tyre: d²/dt² [Σ φ_i(x_c) q_i]
    (second central difference), convective terms 2vφ'q̇ + v²φ''q included — what the CP
    holds of the bridge and what the modal fit models (``Crossing.bridge_acc_at_contact_mps2``
    is Σ φ_i q̈_i only, which at speed misses most of it)."""
    # cp_disp = w(x_c) + h: the rear axle's bridge part is its CP displacement minus its road
    u = c.rear_cp_disp_m - c.rear_profile_m if rear else c.bridge_disp_at_contact_m
    a = np.gradient(np.gradient(u, c.t_s), c.t_s)
    # band-limited as the product's CP is (the pipeline's 30 Hz low-pass): the raw second
    # difference has spikes (an axle entering a deflected span) whose energy above 30 Hz leaks
    # through any band-pass's stopband and would count as "bridge" in the comparisons
    from cp_estimator.signal.derivatives import DerivativeConfig, low_pass
    return low_pass(a, c.fs_hz, DerivativeConfig())


def _truth_fit(c, f_grid, k_dec):
    """CEILING: mode-1 fit on the noise-free bridge signal under the tyre(s) with the true
    positions and forces; the peak of FE(f) on f_grid (Hz)."""
    from cp_estimator.fusion.modal_fit import ModalFitConfig, modal_profile
    L = c.scenario.bridge.length_m
    d = float(c.wheelbase_m or 0.0)
    on = (c.x_m >= 0) & (c.x_m <= L + d)
    t = c.t_s[on][::k_dec]
    x = c.x_m[on][::k_dec]
    if not d:
        fe = modal_profile(t, [x], [c.tyre_force_n[on][::k_dec]], t, bridge_share_of_cp(c)[on][::k_dec],
                           f_grid, L, None, ModalFitConfig(edge_trim_s=0.0))
    else:
        tau = d / c.speed_mps
        m = t >= t[0] + tau
        tr = t[m]
        br = np.interp(tr, c.t_s, bridge_share_of_cp(c, rear=True))
        bf = np.interp(tr - tau, c.t_s, bridge_share_of_cp(c))
        fe = modal_profile(t, [x, x - d], [c.tyre_force_n[on][::k_dec], c.rear_tyre_force_n[on][::k_dec]],
                           tr, br - bf, f_grid, L, tau, ModalFitConfig(edge_trim_s=0.0))
    i = int(np.argmax(fe))
    return float(f_grid[i]), float(fe[i])


def _f1_share(c, f1):
    L = c.scenario.bridge.length_m
    on = (c.x_m >= 0) & (c.x_m <= L)
    b = c.bridge_acc_at_contact_mps2[on]
    fs = c.fs_hz
    tot = _band_energy(b, fs, (1.0, 30.0))
    at = _band_energy(b, fs, (f1 * (1 - F1_SHARE_BAND), f1 * (1 + F1_SHARE_BAND)))
    return at / tot if tot > 0 else float("nan")


def _free_ratio(c, f1):
    L = c.scenario.bridge.length_m
    d = float(c.wheelbase_m or 0.0)
    a = np.gradient(np.gradient(c.bridge_midspan_disp_m, c.t_s), c.t_s)
    loaded = (c.x_m >= 0) & (c.x_m <= L + d)
    t_exit = c.t_s[loaded][-1]
    after = (c.t_s > t_exit) & (c.t_s <= t_exit + 5.0 / f1)
    if after.sum() < 10:
        return float("nan")
    return float(np.std(a[after]) / max(np.std(a[loaded]), 1e-300))


def crossing_rows(cfg, road_seed: int, band=(3.0, 12.0)) -> List[dict]:
    """Run one trial through the product (as ``fleet_trials.run_trial``) and measure every
    crossing (module docstring). Position error must be 0 (the truth is aligned by it)."""
    from cp_estimator.crossing.pipeline import PipelineConfig
    from cp_estimator.fusion.fleet_fusion import FusionConfig
    from cp_estimator.fusion.monitor import BridgeMonitor
    from cp_sim.bridge_pass import config as bridge_pass_config, sim
    from cp_sim.model.vbi import simulate_batch
    from cp_sim.study.fleet_trials import _scenarios, crossing_evidence, vehicle_of
    if cfg.position_error_std_m:
        raise ValueError("crossing_rows needs position_error_std_m = 0 (the truth is aligned by position)")
    fc = FusionConfig()
    bp_cfg = bridge_pass_config.validate({})
    scs, pos_err = _scenarios(cfg, road_seed)
    crossings = simulate_batch(scs)
    L = crossings[0].scenario.bridge.length_m
    f1 = float(crossings[0].frequencies_hz[0])
    wheelbase = max((float(c.wheelbase_m) for c in crossings if c.wheelbase_m), default=0.0)
    monitor = BridgeMonitor(PipelineConfig(), fc, {"b1": L}, wheelbase, baseline_crossings=3)
    f_grid = np.arange(0.5 * f1, 1.5 * f1 + 1e-9, 0.005 * f1)
    trim_s = fc.modal.edge_trim_s
    rows, evid, start_ns = [], {}, 0
    for i, c in enumerate(crossings):
        out = crossing_evidence(monitor, c, 0.0, "b1", vehicle_of(cfg, i), i, start_ns, bp_cfg)
        start_ns = sim.next_pass_start_ns(bp_cfg, start_ns, c.t_s.size)
        monitor.fuse(out.evidence)
        evid[i] = out.evidence
        fus = monitor.fusion.bridges["b1"]
        rec = fus.records.get(fus.n_crossings, {})
        v = float(c.speed_mps)
        k_dec = max(1, int(round(c.fs_hz / fc.store_fs_hz)))
        f_t, fe_t = _truth_fit(c, f_grid, k_dec)
        row = dict(i=i, vehicle=vehicle_of(cfg, i), speed=v, T_s=L / v, cycles=f1 * L / v, fft_res_hz=v / L,
                   road_hz=N_MAX_CYCLES_PER_M * v, truth_fit_pct=100 * (f_t / f1 - 1), truth_fe=fe_t,
                   f1_share=_f1_share(c, f1), free_ratio=_free_ratio(c, f1),
                   used=bool(rec.get("used", False)), reason=str(rec.get("reason", "")),
                   f_res=float(rec.get("f_res", float("nan"))), res_valid=bool(rec.get("res_valid", False)),
                   comb=float("nan"), tau_err_us=float("nan"), snr_db=float("nan"),
                   snr_true_tau_db=float("nan"), snr_inner_db=float("nan"))
        ev = out.evidence
        t_entry = float(np.interp(0.0, c.x_m, c.t_s))
        if c.wheelbase_m and ev.valid and ev.residual is not None and ev.residual.residual_mps2.size:
            d = float(c.wheelbase_m)
            tau = d / v
            res = ev.residual
            row["comb"] = 2 * abs(math.sin(math.pi * f1 * tau))
            row["tau_err_us"] = 1e6 * (res.tau_s - tau)
            tt = t_entry + res.t_residual_s
            truth = np.interp(tt, c.t_s, bridge_share_of_cp(c, rear=True)) - \
                np.interp(tt - tau, c.t_s, bridge_share_of_cp(c))
            row["snr_db"] = _snr_db(res.residual_mps2, truth, ev.fs_hz, band)
            row["snr_inner_db"] = _snr_db(res.residual_mps2, truth, ev.fs_hz, band, trim_s)
            # CEILING: the same difference with the true delay d/v instead of the estimated one
            from cp_estimator.crossing.two_axle import delay
            r_true = np.asarray(ev.cp_rear)[-res.t_residual_s.size:] - delay(ev.t_s, ev.cp_front, tau, res.t_residual_s)
            ok = np.isfinite(r_true)
            row["snr_true_tau_db"] = _snr_db(r_true[ok], truth[ok], ev.fs_hz, band, trim_s)
        rows.append(row)
    # single axle: the learned-road residual of the crossings still in the window (leave one out)
    if not wheelbase:
        fus = monitor.fusion.bridges["b1"]
        by_i = {r["i"]: r for r in rows}
        for key, rec in fus.records.items():
            i = int(rec["index"])
            if rec.get("cp") is None or key not in fus.learner.records or not fus.learner.records[key]["accepted"]:
                continue
            r = fus.learner.residual(key, rec["x"], rec["cp"], rec["speed"], rec["fs"])
            c = crossings[i]
            t_entry = float(np.interp(0.0, c.x_m, c.t_s))
            tt = t_entry + np.arange(r.size) / rec["fs"]
            truth = np.interp(tt, c.t_s, bridge_share_of_cp(c))
            by_i[i]["snr_db"] = _snr_db(r, truth, rec["fs"], band)
            by_i[i]["snr_inner_db"] = _snr_db(r, truth, rec["fs"], band, trim_s)
    return rows


def _snr_db(residual, truth, fs, band, trim_s: float = 0.0):
    """10 log10(E_truth / E_(residual − truth)) in band; trim_s: ends left out first (as the
    modal fit leaves them out: ``ModalFitConfig.edge_trim_s``)."""
    k = int(round(trim_s * fs))
    residual, truth = np.asarray(residual, float), np.asarray(truth, float)
    if k and residual.size > 4 * k:
        residual, truth = residual[k:-k], truth[k:-k]
    eb = _band_energy(truth, fs, band)
    er = _band_energy(residual - truth, fs, band)
    return 10 * math.log10(eb / er) if eb > 0 and er > 0 else float("nan")


COLUMNS = ("n", "T_s", "cycles", "fft_res_hz", "road_hz", "truth_fit_pct", "truth_within_1pct", "f1_share",
           "free_ratio", "comb", "tau_err_us", "snr_db", "snr_inner_db", "snr_true_tau_db", "used", "single_valid_2pct")


def speed_table(rows: List[dict], bins: Sequence[float], f1: float) -> List[dict]:
    """Per speed bin: medians (|truth_fit_pct|, |tau_err_us| as median absolute values), and the shares of
    crossings whose truth fit is within 1 % and whose product single fit is valid and within 2 %."""
    out = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        rs = [r for r in rows if lo <= r["speed"] < hi]
        if not rs:
            continue

        def med(k):
            a = np.array([r[k] for r in rs], float)
            a = a[np.isfinite(a)]
            return float(np.median(a)) if a.size else float("nan")
        row = dict(bin=f"{lo:g}-{hi:g}", n=len(rs))
        for k in ("T_s", "cycles", "fft_res_hz", "road_hz", "f1_share", "free_ratio", "comb", "tau_err_us", "snr_db", "snr_inner_db", "snr_true_tau_db"):
            row[k] = med(k)
        row["tau_err_us"] = float(np.nanmedian([abs(r["tau_err_us"]) for r in rs])) \
            if any(np.isfinite(r["tau_err_us"]) for r in rs) else float("nan")
        row["truth_fit_pct"] = float(np.median([abs(r["truth_fit_pct"]) for r in rs]))
        row["truth_within_1pct"] = float(np.mean([abs(r["truth_fit_pct"]) < 1 for r in rs]))
        row["used"] = float(np.mean([r["used"] for r in rs]))
        row["single_valid_2pct"] = float(np.mean([r["res_valid"] and abs(r["f_res"] / f1 - 1) < 0.02 for r in rs]))
        out.append(row)
    return out


def format_table(table: List[dict]) -> str:
    head = "| speed | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for r in table:
        lines.append(f"| {r['bin']} | " + " | ".join(
            f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in COLUMNS) + " |")
    return "\n".join(lines)
