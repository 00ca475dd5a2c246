#!/usr/bin/env python3
"""Replay of an hour's drive: full read against the zone read (bags/zone_scan.py).

    python bench/bench_long_drive.py                   # make the bag in a temp dir, time, JSON
    python bench/bench_long_drive.py --keep DIR        # make it in DIR (or reuse DIR/bag)
    python bench/bench_long_drive.py --repeats 3 --full-repeats 1

The bag (tests/long_drive.py): 1 h at 5 m/s with 10 crossings of the 15 m bridge, 360 s apart,
body and axle IMUs at 2 kHz and the position at 200 Hz in 0.5 s zstd chunks, as the recorder
writes them; the road between the bridges is rigid (gravity and noise). Each replay runs in a
fresh process (``--child``, after a warm-up replay of a one-crossing bag: imports and filter
caches) so that its peak RSS (``resource.getrusage``, ru_maxrss) is its own; the modes alternate (zone, full, zone, ...). Printed: one JSON object with the bag's
size and messages, per mode the wall seconds of ``replay_bag`` (median and all), the
real-time factor (drive seconds / wall seconds; and by the process's CPU seconds, less
sensitive to other load on the host), the peak RSS in MB, the crossings found,
whether the zone read's crossings and states equal the full read's, and the load average.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

# the packages from the sources (no `source install/setup.bash` needed), the bag maker from tests/
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path[:0] = [os.path.join(ROOT, "ros2_ws", "src", p) for p in ("cp_msgs_py", "cp_estimator")] \
    + [os.path.join(ROOT, "tests")]

N_CROSSINGS = 10
SPACING_S = 360.0


def child(bag: str, mode: str) -> None:
    from cp_estimator.commands.replay import replay_bag, report_json, state_line
    from cp_estimator.estimator_config import build_configs
    config = build_configs({})
    # warm-up on a one-crossing bag: imports (scipy.signal, ~1 s of CPU) and filter caches
    # are the process's, not the hour's (the cold first replay is bench_startup's subject)
    replay_bag(os.path.join(os.path.dirname(bag), "warmup"), build_configs({}))
    start, cpu = time.perf_counter(), time.process_time()
    results, info = replay_bag(bag, config, zone_read=(mode == "zone"))
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    lines = [report_json(r) for r, _ in results] + [state_line(s) for s in info["states"]]
    print(json.dumps({"wall_s": wall, "cpu_s": cpu, "crossings": len(results),
                      "valid": sum(bool(r.valid) for r, _ in results),
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "zone_read": info.get("zone_read"), "body_messages": info["counts"]["body"],
                      "lines": lines}))


def run_child(bag: str, mode: str) -> dict:
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", mode, bag],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", metavar="DIR")
    ap.add_argument("--repeats", type=int, default=3, help="zone-read runs")
    ap.add_argument("--full-repeats", type=int, default=1, help="full-read runs")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "BAG"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[1], args.child[0])
        return
    base = args.keep or tempfile.mkdtemp(prefix="long_drive_")
    bag = os.path.join(base, "bag")
    made = None
    if not os.path.exists(bag):
        from long_drive import drive_bag
        start = time.perf_counter()
        made = drive_bag(bag, N_CROSSINGS, SPACING_S)
        made = {"messages": made["messages"], "make_s": round(time.perf_counter() - start, 1)}
    if not os.path.exists(os.path.join(base, "warmup")):
        from long_drive import drive_bag
        drive_bag(os.path.join(base, "warmup"), 1, 40.0)
    duration_s = N_CROSSINGS * SPACING_S
    size = sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag))
    order = ["zone", "full"] * max(args.repeats, args.full_repeats)
    want = {"zone": args.repeats, "full": args.full_repeats}
    runs = {"zone": [], "full": []}
    for mode in order:
        if len(runs[mode]) < want[mode]:
            runs[mode].append(run_child(bag, mode))
    report = {"bag_mb": round(size / 2**20, 1), "drive_s": duration_s, "made": made,
              "load_avg": [round(x, 2) for x in os.getloadavg()]}
    for mode, rs in runs.items():
        if not rs:
            continue
        walls = [r["wall_s"] for r in rs]
        med = statistics.median(walls)
        cpus = [r["cpu_s"] for r in rs]
        report[mode] = {"wall_s_median": round(med, 3), "wall_s": [round(w, 3) for w in walls],
                        "real_time_factor": round(duration_s / med, 1),
                        "cpu_s": [round(c, 3) for c in cpus],
                        "real_time_factor_cpu": round(duration_s / statistics.median(cpus), 1),
                        "peak_rss_mb": round(max(r["peak_rss_mb"] for r in rs), 1),
                        "crossings": rs[0]["crossings"], "valid": rs[0]["valid"],
                        "body_messages": rs[0]["body_messages"], "zone_read": rs[0]["zone_read"]}
    if runs["zone"] and runs["full"]:
        report["zone_equals_full"] = all(r["lines"] == runs["full"][0]["lines"]
                                         for r in runs["zone"])
    print(json.dumps(report))


if __name__ == "__main__":
    main()
