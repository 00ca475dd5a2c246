#!/usr/bin/env python3
"""Geofenced recording of a simulated drive: bag size with and without ``geofence:=true``.

    python bench/bench_geofence_route.py [--road-m 500] [--speed 8] [--workdir DIR]

The route simulator (``bridge_pass route_file:=...``) drives a route of three bridges (the
spans of config/route_example.yaml: 10, 15, 25 m) with ``--road-m`` of road between them, at
``--speed`` m/s, publishing vehicle/fix at 10 Hz (and vehicle/position with
``--with-position``); two recorders record the same drive, one
in full, one with ``geofence:=true`` and the route's registry (``route.registry_yaml``, what
``registry_out`` writes). Then both bags are replayed (``replay_bag``). Printed: one JSON
object with each bag's size in MB and IMU message count, the fraction saved, the crossings
of each replay and whether their reports and states are equal, and the load average.
Needs ROS 2 (``ros2`` on PATH) and runs in its own ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "tests"))

from ros_helpers import isolated_env, ros2_run_cmd, work_folder  # noqa: E402

ROUTE = """anchor: {{lat: 53.3083, lon: -6.2236, heading_deg: 90.0}}
lead_in_m: 20.0
road: {{roughness_class: A, seed: 0}}
speed_mps: {speed}
bridges:
  - {{id: canal_10m, span_m: 10.0, section: {{depth_m: 0.5}}, road_after_m: {road}}}
  - {{id: river_15m, span_m: 15.0, section: {{depth_m: 0.75}}, road_after_m: {road}}}
  - {{id: rail_25m, span_m: 25.0, section: {{depth_m: 1.25}}, road_after_m: 30.0}}
"""


def _size(path):
    return sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--road-m", type=float, default=500.0)
    ap.add_argument("--speed", type=float, default=8.0)
    ap.add_argument("--with-position", action="store_true",
                    help="publish vehicle/position too (default: the fix alone decides)")
    ap.add_argument("--workdir")
    args = ap.parse_args()
    from cp_sim.bridge_pass import route as rt
    from cp_estimator.commands.replay import replay_bag, report_json, state_line
    from cp_estimator.estimator_config import build_configs

    with work_folder(args.workdir, "geofence_route_") as work:
        route_file = os.path.join(work, "route.yaml")
        with open(route_file, "w") as f:
            f.write(ROUTE.format(speed=args.speed, road=args.road_m))
        registry = os.path.join(work, "bridges.yaml")
        with open(registry, "w") as f:
            f.write(rt.registry_yaml(rt.load_route(route_file)))
        env = isolated_env()
        recs = {}
        for name, extra in (("full", []), ("geofence", ["-p", "geofence:=true",
                                                        "-p", f"bridges.file:={registry}"])):
            cmd, add = ros2_run_cmd("cp_estimator", "recorder", "--ros-args", "-p",
                                    f"output_dir:={work}", "-p", f"bag_name:={name}", *extra)
            recs[name] = subprocess.Popen(cmd, env={**env, **add}, stdout=subprocess.PIPE,
                                          stderr=subprocess.DEVNULL, text=True)
        time.sleep(3.0)
        cmd, add = ros2_run_cmd("cp_sim", "bridge_pass", "--ros-args", "-p",
                                f"route_file:={route_file}", "-p", "fix_rate_hz:=10.0",
                                "-p", "real_time_factor:=1.0", "-p", "min_subscribers:=2",
                                "-p", f"publish_position:={str(args.with_position).lower()}")
        sim = subprocess.run(cmd, env={**env, **add}, capture_output=True, text=True, timeout=900)
        time.sleep(2.0)
        counts = {}
        for name, proc in recs.items():
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=60)
            counts[name] = json.loads(out.strip().splitlines()[-1])["counts"]
        report = {"road_m": args.road_m, "speed_mps": args.speed, "sim_rc": sim.returncode,
                  "with_position": args.with_position}
        lines = {}
        for name in recs:
            bag = os.path.join(work, name)
            config = build_configs({"bridges.file": registry})
            results, info = replay_bag(bag, config, zone_read=False)
            lines[name] = [report_json(r) for r, _ in results] + [state_line(s) for s in info["states"]]
            imu = sum(n for t, n in counts[name].items() if t.endswith("imu"))
            report[name] = {"bag_mb": round(_size(bag) / 2**20, 2), "imu_messages": imu,
                            "crossings": len(results), "valid": sum(bool(r.valid) for r, _ in results)}
        report["saved_fraction"] = round(1 - report["geofence"]["bag_mb"] / report["full"]["bag_mb"], 3)
        report["replays_equal"] = lines["full"] == lines["geofence"]
        report["load_avg"] = [round(x, 2) for x in os.getloadavg()]
        print(json.dumps(report))


if __name__ == "__main__":
    main()
