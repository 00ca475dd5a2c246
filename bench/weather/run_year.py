"""A simulated year of fleet trials (docs/weather.md): 2 crossings a day over 365 days, the
bridge's E at the crossing's air temperature (cp_sim.model.weather), intact or with a 20 %
crack from day 200; writes the trial records (JSON) for bench/weather/measure.py.

    python bench/weather/run_year.py OUT.json --seed 1 [--crack 0.2]
"""
import argparse
import json

from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--crack", type=float, default=0.0)
    ap.add_argument("--days", type=int, default=365)
    ap.add_argument("--crack-day", type=int, default=200)
    a = ap.parse_args()
    per_day = 2
    n = a.days * per_day
    nb = min(n, a.crack_day * per_day) if a.crack > 0 else n
    cfg = FleetTrialConfig(n_baseline=nb, n_after=n - nb, crack_depth_frac=a.crack, crossings_per_day=per_day)
    rec = run_trial(cfg, a.seed)
    with open(a.out, "w") as fh:
        json.dump(rec, fh)


if __name__ == "__main__":
    main()
