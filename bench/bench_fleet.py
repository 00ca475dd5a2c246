"""Fleet trials benchmark: fused f1 accuracy, CI coverage, alarm and false alarms (JSON).

    python bench/bench_fleet.py --vehicle half_car --seeds 0-19 --crack 0.2 --wander 0.2 \
        --pos-err 2 --jobs 2 > out.json

Runs cp_sim.study.fleet_trials (bridge_pass's messages, the product's segmenter, monitor, fusion)
and prints the summary (and wall time) as one JSON object; ``--records`` adds the
per-trial records.
"""
import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))

from cp_sim.study.fleet_trials import FleetTrialConfig, run_trials, summarise  # noqa: E402


def seeds_arg(text):
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicle", default="quarter_car", choices=("quarter_car", "half_car", "mix"),
                   help="mix: the quarter car on even crossings, the half car on odd ones, one bridge state")
    p.add_argument("--seeds", type=seeds_arg, default=list(range(20)), help="road seeds, e.g. 0-19")
    p.add_argument("--crack", type=float, default=0.0, help="crack depth fraction after the baseline")
    p.add_argument("--wander", type=float, default=0.0, help="lateral wander std per pass (m)")
    p.add_argument("--pos-err", type=float, default=0.0, help="position error std per pass (m)")
    p.add_argument("--n-baseline", type=int, default=20)
    p.add_argument("--n-after", type=int, default=24)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--records", action="store_true")
    a = p.parse_args(argv)
    try:
        cfg = FleetTrialConfig(vehicle=a.vehicle, n_baseline=a.n_baseline, n_after=a.n_after,
                               crack_depth_frac=a.crack, wander_std_m=a.wander, position_error_std_m=a.pos_err)
    except ValueError as exc:
        p.error(str(exc))
    t0 = time.time()
    trials = run_trials(cfg, a.seeds, jobs=a.jobs)
    out = summarise(trials, cfg)
    out["wall_s"] = round(time.time() - t0, 1)
    if a.records:
        out["trials"] = trials
    json.dump(out, sys.stdout, allow_nan=False, default=lambda o: None)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
