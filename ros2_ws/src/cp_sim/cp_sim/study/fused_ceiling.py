"""CEILING of the fused f1 (simulator truth, not a product path): what the product's pooling
would reach if every crossing's residual were the bridge alone (issue 21, item 5).

Per trial (``fleet_trials._scenarios``: the same roads, speeds and vehicles as the product's
trial of that config) and per intact crossing, the mode-1 profile of ``speed_ceiling``'s truth
fit (the noise-free bridge share of the CP under each tyre, rear minus front delayed by the true
τ = d/v, the true positions and tyre forces, no road, no end transients) on the bridge's own
candidate grid (``fleet_trials.trial_settings``: what the product derives from the registry).
These profiles go through the product's ``BridgeFusion`` unchanged (pooling, bootstrap CI,
validity rules), so the state after the last intact crossing is the product's rules on perfect
evidence. What that cannot reach, no estimator of this kind reaches; what it reaches and the
product does not is lost in the residual (road left over, noise, τ, the CPs' ends).
"""
from __future__ import annotations

import numpy as np


def ceiling_profile(c, f_grid, modal_config, store_fs_hz: float) -> np.ndarray:
    """CEILING: FE(f) on f_grid of one crossing's noise-free bridge share (``speed_ceiling``)."""
    from cp_estimator.fusion.modal_fit import modal_profile
    from cp_sim.study.speed_ceiling import bridge_share_of_cp
    L = c.scenario.bridge.length_m
    d = float(c.wheelbase_m or 0.0)
    k = max(1, int(round(c.fs_hz / store_fs_hz)))
    on = (c.x_m >= 0) & (c.x_m <= L + d)
    t, x = c.t_s[on][::k], c.x_m[on][::k]
    if not d:
        return modal_profile(t, [x], [c.tyre_force_n[on][::k]], t, bridge_share_of_cp(c)[on][::k],
                             f_grid, L, None, modal_config)
    tau = d / c.speed_mps
    tr = t[t >= t[0] + tau]
    r = np.interp(tr, c.t_s, bridge_share_of_cp(c, rear=True)) - np.interp(tr - tau, c.t_s, bridge_share_of_cp(c))
    return modal_profile(t, [x, x - d], [c.tyre_force_n[on][::k], c.rear_tyre_force_n[on][::k]], tr, r,
                         f_grid, L, tau, modal_config)


def fused_ceiling(cfg, road_seed: int, fusion_config=None) -> dict:
    """The fused state after ``cfg.n_baseline`` crossings of perfect evidence (module docstring):
    {'f_intact_hz', 'f1_hz', 'valid', 'reason', 'ci_hz', 'err_pct', 'single_valid'}."""
    import dataclasses
    from cp_estimator.fusion.fleet_fusion import BridgeFusion, CrossingEvidence, FusionConfig, _single_estimate
    from cp_sim.model.vbi import simulate_batch
    from cp_sim.study.fleet_trials import _scenarios, trial_settings
    _, fc = trial_settings(cfg, fusion_config or FusionConfig())
    scs, _ = _scenarios(cfg, road_seed)
    crossings = simulate_batch(scs[:cfg.n_baseline])
    L = crossings[0].scenario.bridge.length_m
    f1 = float(crossings[0].frequencies_hz[0])
    fusion = BridgeFusion("b1", fc, L)
    modal = dataclasses.replace(fc.modal, edge_trim_s=0.0)    # the truth has no end transients
    n_single = 0
    for i, c in enumerate(crossings):
        fe = ceiling_profile(c, fc.grid_hz, modal, fc.store_fs_hz)
        f_s, ok, why = _single_estimate(fc, fe)
        n_single += bool(ok and abs(f_s / f1 - 1) < 0.02)
        tau = float(c.wheelbase_m or 0.0) / c.speed_mps
        ev = CrossingEvidence(bridge_id="b1", vehicle_id="v", crossing_index=i, t_exit_s=float(i),
                              speed_mps=float(c.speed_mps), kind="two_axle", fs_hz=fc.store_fs_hz,
                              t_s=np.empty(0), cp_front=np.empty(0), valid=True, length_m=L,
                              wheelbase_m=float(c.wheelbase_m or 0.0),
                              profile=dict(A=fe, G=np.ones_like(fe), f_res=f_s, res_valid=ok, reason=why,
                                           tau=tau, used=True))
        state = fusion.add(ev)
    err = None if not state.valid else round(100 * (state.f1_hz / f1 - 1), 3)
    return dict(f_intact_hz=f1, f1_hz=state.f1_hz if state.valid else None, valid=bool(state.valid),
                reason=state.reason, ci_hz=[state.f1_ci_low_hz, state.f1_ci_high_hz], err_pct=err,
                single_valid_2pct=n_single, n=len(crossings))
