"""What limits a fast crossing: the per-speed-bin ceiling table (cp_sim.study.speed_ceiling).

    python bench/bench_speed_ceiling.py --vehicle quarter_car --seeds 0-2 --speeds 2 25 --n 24

One trial per road seed through the product's cut and monitor (exact position, same track),
each crossing measured against simulator truth; prints the Markdown table (medians per bin)
that docs/traffic_speeds.md quotes. Columns marked CEILING in the module docstring use truth.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))

from cp_sim.study.fleet_trials import FleetTrialConfig  # noqa: E402
from cp_sim.study.speed_ceiling import crossing_rows, format_table, speed_table  # noqa: E402

from bench_fleet import seeds_arg  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="quarter_car", choices=("quarter_car", "half_car"))
    ap.add_argument("--seeds", type=seeds_arg, default=[0, 1, 2])
    ap.add_argument("--speeds", type=float, nargs=2, default=(2.0, 25.0))
    ap.add_argument("--n", type=int, default=24, help="crossings per road")
    ap.add_argument("--bins", type=float, nargs="+", default=(2, 4, 6, 8, 10, 12, 15, 18, 21, 25))
    a = ap.parse_args(argv)
    cfg = FleetTrialConfig(vehicle=a.vehicle, speed_min_mps=a.speeds[0], speed_max_mps=a.speeds[1],
                           n_baseline=a.n, n_after=0)
    rows = []
    for s in a.seeds:
        rows += crossing_rows(cfg, s)
    print(f"# {a.vehicle}, {len(a.seeds)} roads x {a.n} crossings, U({a.speeds[0]:g}, {a.speeds[1]:g}) m/s")
    print(format_table(speed_table(rows, list(a.bins), rows[0]["cycles"] / rows[0]["T_s"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
