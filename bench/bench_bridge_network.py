"""Bridges of other spans, the estimator told only span_m: fused f1 after n crossings (JSON lines).

    python bench/bench_bridge_network.py --spans 8,10,15,20,25,30,40 --seeds 0-2 > out.jsonl
    python bench/bench_bridge_network.py --seeds 0-19 --crack 0.2 > out.jsonl   # the issue's 20 roads
    python bench/bench_bridge_network.py --seeds 0-19 --crack 0.2 --as-bags /tmp/b   # and as bags

Per span one line per road (cp_sim.study.fleet_trials.run_trial, half car, class A, 2 % noise,
2-10 m/s, the deck 10 m wide and L/20 deep unless --depth-ratio), then one summary line per
span: FE f1, the fused error after the last crossing, CI coverage, and how many valid
single-crossing fits landed on the vehicle's own frequencies (body 1.887 Hz, axle hop
11.35 Hz, paper Table 2; ±5 %) — the CP response and the two-axle residual should remove them.
--as-bags: each trial also as a bag (cp_sim.bridge_pass.trial_bags), replayed with only bridges.file;
replay_same says whether every fused state equals the in-process one.
"""
import argparse
import json
import os
import shutil
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))

from bench_fleet import seeds_arg  # noqa: E402
from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial, trial_settings  # noqa: E402
from cp_sim.bridge_pass.trial_bags import replay_summary  # noqa: E402
from cp_estimator.fusion.fleet_fusion import FusionConfig  # noqa: E402

VEHICLE_HZ = (1.887, 11.35)


def trial_line(cfg, seed, bags=None):
    t0 = time.time()
    bag_dir = None if bags is None else os.path.join(bags, f"span{cfg.span_m:g}_road{seed}")
    tr = run_trial(cfg, seed, bag_dir=bag_dir)
    n_b = cfg.n_baseline
    s, f = tr["states"][n_b - 1], tr["f_intact_hz"]     # the intact bridge after its crossings
    err = None if s["f1_hz"] is None else round(100 * (s["f1_hz"] - f) / f, 3)
    fits = [c["f_residual_hz"] for c in tr["crossings"] if c["residual_valid"] and c["f_residual_hz"]]
    on_vehicle = sum(any(abs(x - v) < 0.05 * v for v in VEHICLE_HZ) for x in fits)
    return dict(span_m=cfg.span_m, seed=seed, fe_f1_hz=round(f, 4), f1_hz=s["f1_hz"], err_pct=err,
                valid=s["valid"], ci_hz=[s["f1_ci_low_hz"], s["f1_ci_high_hz"]],
                covers=bool(s["valid"] and s["f1_ci_low_hz"] <= f <= s["f1_ci_high_hz"]),
                first_valid=next((j + 1 for j, st in enumerate(tr["states"]) if st["valid"]), None),
                single_fits=len(fits), single_fits_on_vehicle_hz=on_vehicle, reason=s["reason"],
                alarms_intact=sum(bool(st["alarm"]) for st in tr["states"][:n_b]),
                crack_alarm_after=(next((j + 1 for j, st in enumerate(tr["states"][n_b:]) if st["alarm"]), None)
                                   if cfg.n_after else None),
                f_cracked_hz=round(tr["f_after_hz"], 4) if cfg.n_after else None,
                **(as_bag(tr, n_b, bag_dir) if bag_dir else {}), wall_s=round(time.time() - t0, 1))


def as_bag(tr, n_b, bag_dir):
    """The trial's bag through replay with only bridges.file (the bag is deleted after)."""
    out = replay_summary(tr, n_b, 1.0)
    shutil.rmtree(bag_dir)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spans", default="8,10,15,20,25,30,40")
    p.add_argument("--seeds", type=seeds_arg, default=[0, 1, 2])
    p.add_argument("--vehicle", default="half_car", choices=("quarter_car", "half_car", "mix"))
    p.add_argument("--crossings", type=int, default=24)
    p.add_argument("--depth-ratio", type=float, default=20.0, help="deck depth = span / this")
    p.add_argument("--known", default="span", choices=("span", "depth", "table1"))
    p.add_argument("--crack", type=float, default=0.0, help="midspan crack depth (fraction) after the crossings")
    p.add_argument("--after", type=int, default=24, help="crossings over the cracked bridge (with --crack)")
    p.add_argument("--as-bags", metavar="DIR", help="also write each trial as a bag under DIR, replay it with "
                   "only bridges.file and compare (replay_* fields; each bag is deleted after)")
    a = p.parse_args(argv)
    for span in (float(x) for x in a.spans.split(",")):
        cfg = FleetTrialConfig(vehicle=a.vehicle, n_baseline=a.crossings, n_after=a.after if a.crack > 0 else 0,
                               crack_depth_frac=a.crack, span_m=span,
                               deck_depth_m=span / a.depth_ratio, known=a.known)
        fc = trial_settings(cfg, FusionConfig())[1]
        rows = []
        for seed in a.seeds:
            rows.append(trial_line(cfg, seed, a.as_bags))
            print(json.dumps(rows[-1]), flush=True)
        errs = [r["err_pct"] for r in rows if r["valid"]]
        print(json.dumps(dict(summary=True, span_m=span, fe_f1_hz=rows[0]["fe_f1_hz"],
                              candidates_hz=[round(x, 2) for x in fc.prior_band_hz], n_candidates=int(fc.grid_hz.size),
                              valid=f"{len(errs)}/{len(rows)}", err_pct=errs,
                              within_1pct=sum(abs(e) < 1 for e in errs), ci_covers=sum(r["covers"] for r in rows),
                              false_alarm_trials=sum(r["alarms_intact"] > 0 for r in rows),
                              crack_alarmed=(f"{sum(r['crack_alarm_after'] is not None for r in rows)}/{len(rows)}"
                                             if a.crack > 0 else None),
                              single_fits_on_vehicle_hz=f"{sum(r['single_fits_on_vehicle_hz'] for r in rows)}/"
                                                        f"{sum(r['single_fits'] for r in rows)}",
                              **(dict(replay_same=f"{sum(r['replay_same'] for r in rows)}/{len(rows)}",
                                      replay_within_1pct=sum(r["replay_within"] for r in rows),
                                      replay_crack_alarmed=sum(r["replay_crack_alarm_after"] is not None for r in rows))
                                 if a.as_bags else {}))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
