#!/usr/bin/env python3
"""`make demo`: the whole node graph on an isolated DDS domain, then the same bag offline.

1. starts `ros2 run cp_estimator recorder` and `ros2 run cp_estimator estimator` in the background;
2. runs `ros2 run cp_sim bridge_pass` for the cases below (the intact bridge at several speeds,
   then a damaged one), each with the paper's vehicle, road, wheel and noise unless overridden;
3. prints per crossing f_cp, f_axle and the FE truth with the error, as the live node reported;
4. stops the recorder and the estimator (SIGINT), replays the bag it just recorded with
   `ros2 run cp_estimator replay --json` and prints the same table from the bag, with a check that
   replay and the live node agree;
5. writes a PNG of CP vs axle spectra with the truth marked (replay --plot) and says where.

Exits non-zero if any stage fails; leaves no process behind (each child runs in its own process
group, killed on the way out).
"""
import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from datetime import datetime, timezone

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (label, speeds in m/s, crack depth as a fraction of the section depth at midspan, road class).
# The smooth road shows the method working and the damage as a drift of f_cp; the paper's
# class-A road shows, honestly, that one crossing's CP is dominated by the road there
# (RESULTS.md), so its report is invalid with the reason rather than a wrong number.
CASES = [
    ("intact, smooth road", [1.0, 2.0, 5.0], 0.0, "smooth"),
    ("40% crack, smooth road", [2.0], 0.4, "smooth"),
    ("intact, class-A road", [2.0], 0.0, "A"),
]


class StageError(Exception):
    pass


def log(text):
    print(f"[demo] {text}", flush=True)


def start(args, out_path, env):
    fh = open(out_path, "w")
    return subprocess.Popen(["ros2", "run", *args], stdout=fh, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True), fh


def stop(proc, sig=signal.SIGINT, timeout=20):
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
    return proc.returncode


def last_json_line(path):
    with open(path, encoding="utf-8") as fh:
        for line in reversed(fh.read().splitlines()):
            line = line.strip()
            if line.startswith("{"):
                try:
                    return json.loads(line)
                except json.JSONDecodeError:
                    continue
    return None


def read_jsonl(path):
    if not os.path.exists(path):
        return []
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]


def fmt_hz(v):
    return f"{v:7.3f}" if isinstance(v, (int, float)) and v is not None and math.isfinite(v) else "    n/a"


def table(title, rows):
    print(f"\n{title}")
    print(f"{'#':>2} {'case':<24} {'v m/s':>5} {'f_cp Hz':>8} {'f_axle Hz':>9} {'FE f1 Hz':>8} "
          f"{'f_cp err':>8} {'f_axle err':>10} {'drift':>8}  status")
    for r in rows:
        def err(f):
            if f is None or not math.isfinite(f):
                return "     n/a"
            return f"{100 * (f - r['truth']) / r['truth']:+7.2f}%"
        status = "valid" if r["valid"] else f"invalid: {r['reason']}"
        print(f"{r['index']:>2} {r['case']:<24} {r['speed']:>5.1f} {fmt_hz(r['f_cp'])} {fmt_hz(r['f_axle']):>9} "
              f"{r['truth']:8.3f} {err(r['f_cp']):>8} {err(r['f_axle']):>10} {drift(r['drift']):>8}  {status}")
    print("drift = change of f_cp against the bridge's baseline (mean of its first 3 valid crossings)")


def drift(v):
    return f"{v:+7.2f}%" if v is not None and math.isfinite(v) else "     n/a"


def rows_from_reports(reports, passes):
    rows = []
    for rep, (case, truth) in zip(sorted(reports, key=lambda r: r["crossing_index"]), passes):
        def num(key):
            v = rep.get(key)
            return float(v) if v is not None else float("nan")
        rows.append(dict(index=rep["crossing_index"], case=case, speed=num("speed_mps"), f_cp=num("f_cp_hz"),
                         f_axle=num("f_axle_hz"), truth=truth, valid=bool(rep["valid"]),
                         drift=num("f_cp_change_pct"), reason=rep.get("reason") or ""))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(ROOT, "demo_out"), help="output folder (default demo_out/)")
    parser.add_argument("--real-time-factor", type=float, default=3.0, help="simulator speed-up (default 3)")
    parser.add_argument("--bridge-pass-arg", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra bridge_pass parameter for every case, e.g. roughness_class:=smooth")
    args = parser.parse_args(argv)
    if not args.real_time_factor > 0:
        print(f"demo: --real-time-factor {args.real_time_factor}: must be > 0", file=sys.stderr)
        return 2

    run_dir = os.path.join(args.out, datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ"))
    os.makedirs(run_dir, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log(f"output in {run_dir} (DDS domain {env['ROS_DOMAIN_ID']}, localhost only)")
    started = time.monotonic()
    procs = []
    try:
        reports_path = os.path.join(run_dir, "live_reports.jsonl")
        recorder, _ = start(["cp_estimator", "recorder", "--ros-args", "-p", f"output_dir:={run_dir}",
                             "-p", "bag_name:=bag"], os.path.join(run_dir, "recorder.log"), env)
        procs.append(recorder)
        estimator, _ = start(["cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={reports_path}"],
                             os.path.join(run_dir, "estimator.log"), env)
        procs.append(estimator)

        passes = []  # (case label, FE f1 of that bridge) per crossing, in order
        for k, (label, speeds, depth, road) in enumerate(CASES):
            speeds_txt = "[" + ", ".join(f"{s:.1f}" for s in speeds) + "]"
            log(f"bridge_pass: {label}, speeds {speeds_txt} m/s, real-time factor {args.real_time_factor:g}")
            cmd = ["cp_sim", "bridge_pass", "--ros-args", "-p", f"speeds_mps:={speeds_txt}",
                   "-p", f"crack_depth:={depth}", "-p", "crack_location:=0.5", "-p", f"roughness_class:={road}",
                   "-p", f"real_time_factor:={args.real_time_factor}", "-p", "approach_m:=5.0",
                   "-p", "runout_m:=2.0", "-p", "min_subscribers:=2", "-p", "wait_for_subscribers_s:=30.0",
                   "-p", "stamp_origin:=wall"]
            for extra in args.bridge_pass_arg:
                cmd += ["-p", extra]
            sim_log = os.path.join(run_dir, f"bridge_pass_{k}.log")
            sim, _ = start(cmd, sim_log, env)
            procs.append(sim)
            if sim.wait(timeout=150) != 0:
                raise StageError(f"bridge_pass ({label}) exited with {sim.returncode}; see {sim_log}")
            summary = last_json_line(sim_log) or {}
            modes = summary.get("bridge_modes_hz") or []
            if not modes:
                raise StageError(f"bridge_pass ({label}) printed no bridge modes; see {sim_log}")
            passes += [(label, modes[0])] * len(speeds)
            log(f"  published {summary.get('published')}; FE f1 = {modes[0]:.3f} Hz")

        deadline = time.monotonic() + 30
        while len(read_jsonl(reports_path)) < len(passes) and time.monotonic() < deadline:
            if estimator.poll() is not None:
                raise StageError(f"the estimator exited early ({estimator.returncode}); see estimator.log")
            time.sleep(0.2)
        live = read_jsonl(reports_path)
        if len(live) < len(passes):
            raise StageError(f"the estimator reported {len(live)} of {len(passes)} crossings in time")
        for proc in (recorder, estimator):
            if stop(proc) not in (0, None):
                raise StageError(f"{'recorder' if proc is recorder else 'estimator'} exited with {proc.returncode}")
        counts = last_json_line(os.path.join(run_dir, "recorder.log")) or {}
        log(f"recorder: {counts.get('counts')} in {counts.get('bag')}")
        table("Live (estimator node, /cp/crossing_report):", rows_from_reports(live, passes))

        bag = os.path.join(run_dir, "bag")
        png = os.path.join(run_dir, "spectra.png")
        replay = subprocess.run(["ros2", "run", "cp_estimator", "replay", bag, "--json", "--plot", png],
                                capture_output=True, text=True, env=env, timeout=120)
        if replay.returncode != 0:
            raise StageError(f"replay failed ({replay.returncode}): {replay.stderr.strip()}")
        offline = [json.loads(line) for line in replay.stdout.splitlines() if line.startswith("{")]
        table("Offline (replay of the bag just recorded):", rows_from_reports(offline, passes))
        same = len(offline) == len(live) and all(
            (a.get("f_cp_hz") == b.get("f_cp_hz") and a.get("valid") == b.get("valid"))
            for a, b in zip(sorted(live, key=lambda r: r["crossing_index"]),
                            sorted(offline, key=lambda r: r["crossing_index"])))
        print(f"\nreplay reproduces the live reports: {'yes' if same else 'NO'}")
        print(f"spectra (CP vs axle, FE f1 marked): {png}")
        print(f"bag: {bag}\nwall time: {time.monotonic() - started:.0f} s")
        if not same:
            raise StageError("replay and the live node disagree")
        return 0
    except (StageError, subprocess.TimeoutExpired) as exc:
        print(f"demo: FAILED: {exc}", file=sys.stderr)
        return 1
    finally:
        for proc in procs:
            stop(proc, signal.SIGINT, timeout=10)


if __name__ == "__main__":
    sys.exit(main())
