"""Issue 21's trials table: any vehicle at the speed traffic drives (JSON lines, then Markdown).

    python bench/bench_vehicle_trials.py --cases known,selfcal --seeds 0-19 > out.jsonl
    python bench/bench_vehicle_trials.py --table out.jsonl [more.jsonl ...]
    python bench/bench_vehicle_trials.py --seeds 0-19 --as-bags /tmp/b > out.jsonl   # and as bags

One trial per (case, road): cp_sim.study.fleet_trials.run_trial through the product's cut and
monitor (class A, 800 mm disk, 2 % noise, exact positions, the 15 m Table 1 bridge), n intact
crossings then 24 with a 20 % midspan crack (FE f1 -5.1 %). Cases:

* ``known``: the unequal truck of the demo (5.2 t front, 12.4 t rear on the road), its true
  parameters in ``vehicles.file``, calibration off, 2-10 m/s, 24 intact;
* ``selfcal``: the same truck with a payload drawn per trial from x0.5-x1.5 of its 15.5 t body
  (J with it), the estimator given the empty truck's data sheet (scripts/demo/vehicles.yaml's
  entry) and self-calibrating from 30 m of road before each crossing, 2-10 m/s, 24 intact;
* ``trip`` / ``trip4``: as ``selfcal``, but the payload drawn per trip (x0.5-x1.5), a trip of 1 or 4
  crossings, the trips an hour apart (each a new drive: the calibration starts over);
  ``trip_road``: one crossing per trip after 150 m of road, the estimator keeping 25 s of it
  (``segmentation.margin_s``) for the calibration;
* ``urban`` / ``highway``: the default two-axle vehicle (identical ends), the product's
  defaults, 8-15 m/s (24 intact) / 15-25 m/s (48 intact);
* ``traffic``: ``known`` with 0-2 other vehicles on the bridge (cars and trucks, both ways);
* ``hop``: the case that once reported the truck's rear axle hop (11.8 Hz) as f1: a 25 m bridge
  known by its span alone (candidates 1.9-11.8 Hz), the truck with the empty truck's data sheet
  and self-calibrating, 11.5-12.5 m/s, 30 m of road before the bridge (too little to calibrate
  on); the product must not give a wrong valid number (docs/vehicle_frequency.md).

Per trial: the fused f1 after the intact crossings against FE (within 1 %, or 2 % for the
highway), whether its 95 % CI covers FE, any alarm on the intact bridge (its crossings), and
the crossings from the crack to the first alarm. --as-bags: each trial also as a bag
(cp_sim.bridge_pass.trial_bags), replayed with only the registry files (bridges.file, vehicles.file);
replay_same says whether every fused state equals the in-process one.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from bench_fleet import seeds_arg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TRUCK = dict(body_mass_kg=15500.0, axle_mass_kg=700.0, suspension_stiffness_n_per_m=1.2e6,
             suspension_damping_n_s_per_m=2.5e4, tyre_stiffness_n_per_m=1.8e6, wheelbase_m=4.0,
             front_axle_to_cg_m=2.84, pitch_inertia_kg_m2=51000.0, rear_axle_mass_kg=1400.0,
             rear_suspension_stiffness_n_per_m=3.0e6, rear_suspension_damping_n_s_per_m=5.0e4,
             rear_tyre_stiffness_n_per_m=4.5e6)


def entry(truck: dict) -> dict:
    """A vehicles.file entry (docs/vehicles.md) of a HalfCar's keywords."""
    return {"wheelbase_m": truck["wheelbase_m"],
            "body": {"mass_kg": truck["body_mass_kg"], "pitch_inertia_kg_m2": truck["pitch_inertia_kg_m2"],
                     "cg_behind_front_axle_m": truck["front_axle_to_cg_m"]},
            "axles": [{"axle_mass_kg": truck[p + "axle_mass_kg"],
                       "suspension_stiffness_n_per_m": truck[p + "suspension_stiffness_n_per_m"],
                       "suspension_damping_n_s_per_m": truck[p + "suspension_damping_n_s_per_m"],
                       "tyre_stiffness_n_per_m": truck[p + "tyre_stiffness_n_per_m"]} for p in ("", "rear_")]}


def empty_truck() -> dict:
    """The operator's data sheet of the demo's truck: its entry in scripts/demo/vehicles.yaml."""
    import yaml
    with open(os.path.join(ROOT, "scripts", "demo", "vehicles.yaml"), encoding="utf-8") as fh:
        return yaml.safe_load(fh)["truck1"]


CASES = ("known", "selfcal", "trip", "trip4", "trip_road", "urban", "highway", "traffic", "hop")
TOLERANCE_PCT = {"highway": 2.0}


def config(case: str, seed: int):
    from cp_sim.study.fleet_trials import FleetTrialConfig
    base = dict(vehicle="half_car", n_baseline=24, n_after=24, crack_depth_frac=0.2)
    if case in ("known", "traffic"):
        return FleetTrialConfig(**base, truck=TRUCK, registry=entry(TRUCK), calibration=False,
                                traffic_max=2 if case == "traffic" else 0), 1.0
    if case in ("trip", "trip4"):
        # a payload per trip (x0.5-x1.5), each trip a new drive an hour after the last: 1 or 4
        # crossings per trip; the estimator as in selfcal
        return FleetTrialConfig(**base, truck=TRUCK, registry=empty_truck(), calibration=True, approach_m=30.0,
                                payload_range=(0.5, 1.5), crossings_per_trip=1 if case == "trip" else 4), None
    if case == "trip_road":
        # one crossing per trip, 150 m of road before the bridge of which the estimator keeps
        # the last 25 s (segmentation.margin_s): the road one trip gives the calibration
        return FleetTrialConfig(**base, truck=TRUCK, registry=empty_truck(), calibration=True, approach_m=150.0,
                                payload_range=(0.5, 1.5), crossings_per_trip=1, margin_s=25.0), None
    if case == "hop":
        return FleetTrialConfig(**base, truck=TRUCK, registry=empty_truck(), calibration=True, approach_m=30.0,
                                span_m=25.0, deck_depth_m=1.25, known="span", speed_min_mps=11.5,
                                speed_max_mps=12.5), None
    if case == "selfcal":
        payload = float(np.random.default_rng([seed, 21]).uniform(0.5, 1.5))
        truck = dict(TRUCK, body_mass_kg=TRUCK["body_mass_kg"] * payload,
                     pitch_inertia_kg_m2=TRUCK["pitch_inertia_kg_m2"] * payload)
        # 30 m of road before the bridge (the segment keeps it): a 10 m approach leaves < 1 s per
        # crossing after τ and the edges, and the calibration never gets its 8 blocks
        return FleetTrialConfig(**base, truck=truck, registry=empty_truck(), calibration=True, approach_m=30.0), payload
    speeds = (8.0, 15.0) if case == "urban" else (15.0, 25.0)
    n = 48 if case == "highway" else 24
    return FleetTrialConfig(**dict(base, n_baseline=n), speed_min_mps=speeds[0], speed_max_mps=speeds[1]), 1.0


def fusion_config(overrides: dict):
    """FusionConfig with --fusion's FIELD=VALUE texts, each typed as the field it sets."""
    from cp_estimator.fusion.fleet_fusion import FusionConfig
    typed = {}
    for key, text in overrides.items():
        default = getattr(FusionConfig(), key)
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{text!r}: must be true or false")
            typed[key] = text.lower() in ("true", "1")
        else:
            typed[key] = type(default)(text)
    return FusionConfig(**typed)


def trial_line(case: str, seed: int, bags: str | None = None, fusion: dict | None = None) -> dict:
    from cp_sim.study.fleet_trials import run_trial
    cfg, payload = config(case, seed)
    t0 = time.time()
    bag_dir = None if bags is None else os.path.join(bags, f"{case}_road{seed}")
    tr = run_trial(cfg, seed, fusion_config=fusion_config(fusion) if fusion else None, bag_dir=bag_dir)
    n_b, f = cfg.n_baseline, tr["f_intact_hz"]
    s = tr["states"][n_b - 1]
    err = None if s["f1_hz"] is None else 100 * (s["f1_hz"] - f) / f
    cal = [c.get("calibration", "") for c in tr["crossings"]]
    return dict(case=case, seed=seed, payload=None if payload is None else round(payload, 3), fe_f1_hz=round(f, 4), f1_hz=s["f1_hz"],
                err_pct=None if err is None else round(err, 3), valid=bool(s["valid"]), reason=s["reason"],
                covers=bool(s["valid"] and s["f1_ci_low_hz"] <= f <= s["f1_ci_high_hz"]),
                within=bool(err is not None and abs(err) < TOLERANCE_PCT.get(case, 1.0)),
                alarms_intact=sum(bool(st["alarm"]) for st in tr["states"][:n_b]), n_intact=n_b,
                # intact states with a valid f1 outside the tolerance: a wrong number reported
                wrong_valid_states=sum(bool(st["valid"]) and abs(st["f1_hz"] / f - 1) * 100 >= TOLERANCE_PCT.get(case, 1.0)
                                       for st in tr["states"][:n_b]),
                worst_valid_err_pct=max((round(100 * (st["f1_hz"] / f - 1), 2) for st in tr["states"][:n_b] if st["valid"]),
                                        key=abs, default=None),
                crack_alarm_after=next((j + 1 for j, st in enumerate(tr["states"][n_b:]) if st["alarm"]), None),
                calibrated_from=next((i + 1 for i, c in enumerate(cal) if c.startswith("calibrated")), None),
                **(as_bag(tr, n_b, bag_dir, TOLERANCE_PCT.get(case, 1.0)) if bag_dir else {}),
                wall_s=round(time.time() - t0, 1))


def as_bag(tr, n_b, bag_dir, tol_pct):
    """The trial's bag through replay with only the registry files (the bag is deleted after)."""
    import shutil
    from cp_sim.bridge_pass.trial_bags import replay_summary
    out = replay_summary(tr, n_b, tol_pct)
    shutil.rmtree(bag_dir)
    return out


def table(rows: list) -> str:
    out = ["| case | trials | fused f1 within tolerance after the intact crossings | 95 % CI covers FE | "
           "error (median, worst) % | intact trials with an alarm | 20 % crack alarmed within 24 | calibrated from crossing (median) | "
           "trials with a wrong valid state (intact) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        rs = [r for r in rows if r["case"] == case]
        if not rs:
            continue
        errs = [r["err_pct"] for r in rs if r["err_pct"] is not None]
        worst = max(errs, key=abs) if errs else None
        cal = [r["calibrated_from"] for r in rs if r["calibrated_from"]]
        n = len(rs)
        out.append(f"| {case} (tol {TOLERANCE_PCT.get(case, 1.0):g} %, {rs[0]['n_intact']} intact) | {n} | "
                   f"{sum(r['within'] for r in rs)}/{n} | {sum(r['covers'] for r in rs)}/{n} | "
                   + (f"{np.median(errs):+.2f}, {worst:+.2f}" if errs else "—")
                   + f" | {sum(r['alarms_intact'] > 0 for r in rs)}/{n} | "
                   f"{sum(r['crack_alarm_after'] is not None for r in rs)}/{n} | "
                   + (f"{int(np.median(cal))} ({len(cal)}/{n} calibrated)" if cal else "—") + " | "
                   + (f"{sum(r['wrong_valid_states'] > 0 for r in rs)}/{n}" if "wrong_valid_states" in rs[0] else "—") + " |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--seeds", type=seeds_arg, default=[0, 1, 2])
    ap.add_argument("--table", nargs="+", metavar="JSONL", help="print the Markdown table of these results")
    ap.add_argument("--as-bags", metavar="DIR", help="also write each trial as a bag under DIR, replay it with "
                    "only the registry files and compare (replay_* fields; each bag is deleted after)")
    ap.add_argument("--fusion", action="append", default=[], metavar="FIELD=VALUE",
                    help="a scalar FusionConfig field for every trial (a number or true/false), "
                         "e.g. cp_error_terms=true")
    a = ap.parse_args(argv)
    fusion = {}
    for item in a.fusion:
        key, _, value = item.partition("=")
        try:
            fusion[key] = value
            fusion_config(fusion)
        except (AttributeError, TypeError, ValueError) as exc:
            ap.error(f"--fusion {item!r}: {exc}")
    if a.table:
        rows = [json.loads(line) for p in a.table for line in open(p) if line.strip()]
        print(table(rows))
        return 0
    for case in a.cases.split(","):
        if case not in CASES:
            ap.error(f"--cases: {case!r} not one of {CASES}")
        for seed in a.seeds:
            print(json.dumps(dict(trial_line(case, seed, a.as_bags, fusion), **({"fusion": fusion} if fusion else {}))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
