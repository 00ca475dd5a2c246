"""Fused f1 against the vehicle's mass and other traffic (JSON lines; docs/vehicle_mass_and_traffic.md).

    python bench/bench_vehicle_mass.py --spans 8,10,15 --masses 2000,17800,42800 --seeds 0-2
    python bench/bench_vehicle_mass.py --spans 15 --traffic 0,2 --seeds 0-2

One line per (span, body mass, vehicle known?, traffic_max, road): cp_sim.study.fleet_trials.run_trial
(half car unless --vehicle, class A, 2 % noise, 2-10 m/s, exact positions, deck 10 m wide and L/20 deep, the
registry knows span_m only), the fused f1 after the last crossing against the FE f1 of the
bridge alone, its CI, the coupled-system estimate f1/sqrt(1 + mu) (mu = vehicle mass / the
bridge's modal mass m L / 2) for scale; with ``--crack`` the crossings after the baseline see a
crack and the line says whether (and when) the alarm came. ``--assume-masses``: the modal fit
trusts the default vehicle masses (modal.fit_mass_ratio off, the fit before the fix).
"""
import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))

from bench_fleet import seeds_arg  # noqa: E402
from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial, vehicle_models  # noqa: E402
from cp_estimator.fusion.fleet_fusion import FusionConfig  # noqa: E402
from cp_estimator.fusion.modal_fit import ModalFitConfig  # noqa: E402


def trial_line(cfg, seed, fusion=None):
    t0 = time.time()
    tr = run_trial(cfg, seed, fusion)
    nb = cfg.n_baseline
    s, f = tr["states"][nb - 1], tr["f_intact_hz"]
    err = None if s["f1_hz"] is None else round(100 * (s["f1_hz"] - f) / f, 3)
    v = vehicle_models(cfg)[cfg.vehicle]
    modal_mass = 10.0 * cfg.deck_depth_m * 2500.0 * cfg.span_m / 2
    mu = v.total_mass_kg / modal_mass
    after = tr["states"][nb:]
    alarms = [j + 1 for j, st in enumerate(after) if st["alarm"]]
    fit_ratio = (fusion or FusionConfig()).modal.fit_mass_ratio and not cfg.vehicle_known
    return dict(span_m=cfg.span_m, mass_t=round(v.total_mass_kg / 1000, 2), known=cfg.vehicle_known, fit_mass_ratio=fit_ratio,
                traffic_max=cfg.traffic_max, crack=cfg.crack_depth_frac, seed=seed, fe_f1_hz=round(f, 4),
                mu=round(mu, 3), coupled_pct=round(100 * ((1 + mu) ** -0.5 - 1), 2), f1_hz=s["f1_hz"], err_pct=err,
                valid=s["valid"], ci_hz=[s["f1_ci_low_hz"], s["f1_ci_high_hz"]],
                covers=bool(s["valid"] and s["f1_ci_low_hz"] <= f <= s["f1_ci_high_hz"]),
                alarms_after=len(alarms), first_alarm=alarms[0] if alarms else None, n_after=len(after),
                final_change_pct=tr["states"][-1].get("change_pct"), reason=s["reason"],
                wall_s=round(time.time() - t0, 1))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spans", default="8,10,15")
    p.add_argument("--masses", default="0", help="body masses in kg (0 = the default 17800)")
    p.add_argument("--known", default="0", help="vehicle registry knows the true vehicle: 0, 1 or 0,1")
    p.add_argument("--traffic", default="0", help="traffic_max values, e.g. 0,1,2")
    p.add_argument("--seeds", type=seeds_arg, default=[0, 1, 2])
    p.add_argument("--crossings", type=int, default=24)
    p.add_argument("--after", type=int, default=0, help="crossings after the baseline")
    p.add_argument("--crack", type=float, default=0.0, help="crack depth fraction after the baseline")
    p.add_argument("--depth-ratio", type=float, default=20.0)
    p.add_argument("--vehicle", default="half_car", choices=("quarter_car", "half_car"))
    p.add_argument("--assume-masses", action="store_true",
                   help="modal.fit_mass_ratio off: trust the default masses (the fit before the fix)")
    a = p.parse_args(argv)
    fusion = FusionConfig(modal=ModalFitConfig(fit_mass_ratio=False)) if a.assume_masses else None
    for span in (float(x) for x in a.spans.split(",")):
        for mass in (float(x) for x in a.masses.split(",")):
            for known in (bool(int(x)) for x in a.known.split(",")):
                for traffic in (int(x) for x in a.traffic.split(",")):
                    cfg = FleetTrialConfig(vehicle=a.vehicle, n_baseline=a.crossings, n_after=a.after,
                                           crack_depth_frac=a.crack, span_m=span, deck_depth_m=span / a.depth_ratio,
                                           known="span", body_mass_kg=mass, vehicle_known=known,
                                           traffic_max=traffic)
                    for seed in a.seeds:
                        print(json.dumps(trial_line(cfg, seed, fusion)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
