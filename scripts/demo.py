#!/usr/bin/env python3
"""`make demo`: a fleet on the paper's class-A road, live, then the same bag offline.

1. starts `ros2 run cp_estimator recorder` and `ros2 run cp_estimator estimator` (with a state
   file and report_jsonl) in the background, on an isolated DDS domain;
2. drives a two-axle truck (`bridge_pass -r __ns:=/truck1 -p vehicle_model:=half_car`) over the
   bridge at random speeds 2-10 m/s on the paper's class-A road (800 mm rigid disk, 2 % noise),
   on a wandering track (0.2 m) with a biased position (0.5 m), with 1 kHz IMUs: first over the
   intact bridge, then over the bridge with a 20 % crack at midspan (FE f1 -5.1 %);
3. prints per crossing what the live node reported: the paper's CP on its own (invalid on this
   road, with the reason), the road-cancelling two-axle residual, and the fused per-bridge
   state after it (f1 with its 95 % CI, the baseline, the change, the alarm), against the FE
   truth;
4. stops the recorder and the estimator (SIGINT), replays the bag with
   `ros2 run cp_estimator replay --json` and checks that replay gives the same crossings and
   the same fused states;
5. writes demo_out/<UTC>/fleet.png (fused f1 and CI per crossing, FE truth, alarm) and says where.

Exits non-zero if any stage fails; leaves no process behind (each child runs in its own process
group, killed on the way out). Takes about 2 minutes on a 2-core machine.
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
BRIDGE_ID = "sim_bridge"
VEHICLE = "truck1"
CRACK = (0.5, 0.2)          # location (fraction of span), depth (fraction of section depth)


class StageError(Exception):
    pass


def log(text):
    print(f"[demo] {text}", flush=True)


def start(args, out_path, env, procs):
    """`ros2 run ARGS` in a session of its own, registered in `procs` at once (the cleanup of a
    demo interrupted right after a start must still find it)."""
    fh = open(out_path, "w")
    proc = subprocess.Popen(["ros2", "run", *args], stdout=fh, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)
    procs.append(proc)
    return proc, fh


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


def pairs(lines):
    """[(crossing record, the bridge_state record after it)] from JSON lines."""
    out, pending = [], None
    for rec in lines:
        if rec.get("kind") == "crossing":
            pending = rec
        elif rec.get("kind") == "bridge_state" and pending is not None:
            out.append((pending, rec))
            pending = None
    return out


def fe_f1(crack_depth, env):
    args = ["ros2", "run", "cp_sim", "modes"]
    if crack_depth > 0:
        args += ["--crack-location", str(CRACK[0]), "--crack-depth", str(crack_depth)]
    res = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)
    if res.returncode != 0:
        raise StageError(f"modes failed: {res.stderr.strip()}")
    return float(json.loads(res.stdout)["frequencies_hz"][0])


def num(v):
    return float(v) if isinstance(v, (int, float)) and v is not None else float("nan")


def hz(v):
    return f"{v:6.3f}" if math.isfinite(v) else "   n/a"


def table(title, rows, truths):
    print(f"\n{title}")
    print(f"{'#':>3} {'v m/s':>5} {'FE f1':>6} {'f_cp (one crossing)':<30} {'f_res':>6} {'tau s':>5}   "
          f"{'fused f1 [95 % CI]':<24} {'change':>7}  alarm")
    for (rec, st), truth in zip(rows, truths):
        cp = f"{hz(num(rec.get('f_cp_hz')))} valid" if rec.get("valid") else \
            "invalid: " + (rec.get("reason") or "")[:21]
        res = hz(num(rec.get("f_residual_hz"))) if rec.get("residual_valid") else "   n/a"
        tau = num(rec.get("tau_s"))
        if st.get("valid"):
            fused = f"{num(st['f1_hz']):.3f} [{num(st['f1_ci_low_hz']):.3f}, {num(st['f1_ci_high_hz']):.3f}]"
        else:
            fused = "none: " + (st.get("reason") or "")[:18]
        change = num(st.get("change_pct"))
        print(f"{rec['crossing_index']:>3} {num(rec.get('speed_mps')):5.2f} {truth:6.3f} {cp:<30} {res:>6} "
              f"{tau:5.2f}   {fused:<24} {(f'{change:+6.2f}%' if math.isfinite(change) else '    n/a'):>7}  "
              f"{('ALARM ' + st.get('alarm_state', '')).strip() if st.get('alarm') else ''}")


def plot(path, rows, truths, n_intact):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = list(range(1, len(rows) + 1))
    fig, ax = plt.subplots(figsize=(10, 4.8))
    ax.step(k, truths, where="mid", color="k", lw=1.2, label="FE f1 (truth)")
    res = [(i, num(r.get("f_residual_hz"))) for i, (r, _) in zip(k, rows) if r.get("residual_valid")]
    if res:
        ax.plot(*zip(*res), "o", ms=4, color="0.55", label="two-axle residual, one crossing")
    fused = [(i, s) for i, (_, s) in zip(k, rows) if s.get("valid")]
    if fused:
        x = [i for i, _ in fused]
        ax.plot(x, [num(s["f1_hz"]) for _, s in fused], "-", color="C1", lw=2, label="fused f1")
        ax.fill_between(x, [num(s["f1_ci_low_hz"]) for _, s in fused],
                        [num(s["f1_ci_high_hz"]) for _, s in fused], color="C1", alpha=0.25, step=None,
                        label="95 % CI")
        base = [num(s["baseline_f1_hz"]) for _, s in fused if math.isfinite(num(s.get("baseline_f1_hz")))]
        if base:
            ax.axhline(base[-1], color="C0", ls="--", lw=1, label=f"baseline {base[-1]:.3f} Hz")
        alarms = [(i, num(s["f1_hz"])) for i, s in fused if s.get("alarm")]
        if alarms:
            ax.plot(*zip(*alarms), "rv", ms=9, label="alarm")
    ax.axvline(n_intact + 0.5, color="r", ls=":", lw=1)
    ax.text(n_intact + 0.7, ax.get_ylim()[1], f" {int(CRACK[1] * 100)} % crack at midspan",
            va="top", color="r", fontsize=9)
    ax.set_xlabel("crossing (two-axle truck, random speed 2-10 m/s, class-A road, 2 % noise)")
    ax.set_ylabel("first bridge frequency (Hz)")
    ax.set_title("Live fused estimate per bridge: no single crossing's CP is valid on this road")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def explain_difference(live, offline, keys_c, keys_s):
    """Name the first crossing where replay and the live node part, with both reasons: the usual
    cause is live data that arrived too late for the cut (a lagging topic), which the bag has."""
    if len(live) != len(offline):
        print(f"  live reported {len(live)} crossings, replay {len(offline)}")
    for (lr, ls), (orr, os_) in zip(live, offline):
        differ = [k for k in keys_c if lr.get(k) != orr.get(k)] + [k for k in keys_s if ls.get(k) != os_.get(k)]
        if differ:
            print(f"  first difference at crossing {lr.get('crossing_index')}: {', '.join(differ)}")
            for who, r in (("live", lr), ("replay", orr)):
                print(f"    {who:>6}: f_cp {num(r.get('f_cp_hz')):.4f} Hz, valid {r.get('valid')}, "
                      f"reason: {r.get('reason') or '-'}")
            return


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(ROOT, "demo_out"), help="output folder (default demo_out/)")
    parser.add_argument("--real-time-factor", type=float, default=3.0, help="simulator speed-up (default 3)")
    parser.add_argument("--intact", type=int, default=12, help="crossings over the intact bridge (default 12)")
    parser.add_argument("--cracked", type=int, default=10, help="crossings after the crack (default 10)")
    parser.add_argument("--seed", type=int, default=3, help="speeds, wander, position bias and road noise seed")
    parser.add_argument("--bridge-pass-arg", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra bridge_pass parameter, e.g. imu_rate_hz:=[2000.0]")
    args = parser.parse_args(argv)
    if not args.real_time_factor > 0:
        print(f"demo: --real-time-factor {args.real_time_factor}: must be > 0", file=sys.stderr)
        return 2
    if args.intact < 6 or args.cracked < 1:
        print("demo: --intact must be >= 6 and --cracked >= 1", file=sys.stderr)
        return 2

    run_dir = os.path.join(args.out, datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ"))
    os.makedirs(run_dir, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log(f"output in {run_dir} (DDS domain {env['ROS_DOMAIN_ID']}, localhost only)")
    started = time.monotonic()
    procs = []
    # The fused estimate: a baseline of the first `intact` - 2 used crossings and a window of 8
    # (the estimator's defaults are 20 and 20: a 3-minute demo shortens both, and says so).
    baseline_n = args.intact - 2
    fusion = ["-p", f"fusion.baseline_crossings:={baseline_n}", "-p", "fusion.window_crossings:=8"]
    try:
        reports_path = os.path.join(run_dir, "live_reports.jsonl")
        state_path = os.path.join(run_dir, "bridge_state.json")
        recorder, _ = start(["cp_estimator", "recorder", "--ros-args", "-p", f"output_dir:={run_dir}",
                             "-p", "bag_name:=bag"], os.path.join(run_dir, "recorder.log"), env, procs)
        estimator, _ = start(["cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={reports_path}",
                              "-p", f"state_file:={state_path}", *fusion],
                             os.path.join(run_dir, "estimator.log"), env, procs)

        n = args.intact + args.cracked
        depths = [0.0] * args.intact + [CRACK[1]] * args.cracked
        truth_of = {d: fe_f1(d, env) for d in set(depths)}
        log(f"FE f1: intact {truth_of[0.0]:.3f} Hz, {int(CRACK[1] * 100)} % crack at midspan "
            f"{truth_of[CRACK[1]]:.3f} Hz ({100 * (truth_of[CRACK[1]] / truth_of[0.0] - 1):+.1f} %)")
        log(f"bridge_pass /{VEHICLE}: two-axle truck, {args.intact} crossings intact then {args.cracked} "
            f"cracked, random speeds 2-10 m/s, class-A road, real-time factor {args.real_time_factor:g}")
        cmd = ["cp_sim", "bridge_pass", "--ros-args", "-r", f"__ns:=/{VEHICLE}",
               "-p", "vehicle_model:=half_car", "-p", "speed_range_mps:=[2.0, 10.0]", "-p", f"n_passes:={n}",
               "-p", "crack_depths:=[" + ", ".join(f"{d:.2f}" for d in depths) + "]",
               "-p", f"crack_location:={CRACK[0]}", "-p", f"realism_seed:={args.seed}",
               "-p", f"noise_seed:={args.seed}", "-p", "wheel_path_wander_m:=0.2", "-p", "position_error_m:=0.5",
               "-p", "imu_rate_hz:=[1000.0]", "-p", f"real_time_factor:={args.real_time_factor}",
               "-p", "approach_m:=5.0", "-p", "runout_m:=2.0", "-p", "pass_gap_s:=0.5",
               "-p", "min_subscribers:=2", "-p", "wait_for_subscribers_s:=30.0", "-p", "stamp_origin:=wall"]
        for extra in args.bridge_pass_arg:
            cmd += ["-p", extra]
        sim_log = os.path.join(run_dir, "bridge_pass.log")
        sim, _ = start(cmd, sim_log, env, procs)
        if sim.wait(timeout=240) != 0:
            raise StageError(f"bridge_pass exited with {sim.returncode}; see {sim_log}")
        summary = last_json_line(sim_log) or {}
        passes = summary.get("passes") or []
        if len(passes) != n:
            raise StageError(f"bridge_pass reported {len(passes)} of {n} passes; see {sim_log}")
        truths = [truth_of[float(p["crack_depth"])] for p in passes]

        deadline = time.monotonic() + 60
        while len(pairs(read_jsonl(reports_path))) < n and time.monotonic() < deadline:
            if estimator.poll() is not None:
                raise StageError(f"the estimator exited early ({estimator.returncode}); see estimator.log")
            time.sleep(0.2)
        live = pairs(read_jsonl(reports_path))
        if len(live) < n:
            raise StageError(f"the estimator reported {len(live)} of {n} crossings in time")
        for proc in (recorder, estimator):
            if stop(proc) not in (0, None):
                raise StageError(f"{'recorder' if proc is recorder else 'estimator'} exited with {proc.returncode}")
        counts = last_json_line(os.path.join(run_dir, "recorder.log")) or {}
        log(f"recorder: {sum((counts.get('counts') or {}).values())} messages in {counts.get('bag')}")
        table("Live (estimator node: /cp/crossing_report, then /cp/bridge_state):", live, truths)

        final = live[-1][1]
        intact_states = [s for (_, s), d in zip(live, depths) if d == 0.0 and s.get("valid")]
        first_alarm = next((i for i, (_, s) in enumerate(live) if s.get("alarm")), None)
        if intact_states:
            s = intact_states[-1]
            err = 100 * (num(s["f1_hz"]) / truth_of[0.0] - 1)
            print(f"\nintact bridge, after {args.intact} crossings: fused f1 {num(s['f1_hz']):.3f} Hz "
                  f"[{num(s['f1_ci_low_hz']):.3f}, {num(s['f1_ci_high_hz']):.3f}] vs FE {truth_of[0.0]:.3f} Hz "
                  f"({err:+.2f} %); single-crossing CP valid in "
                  f"{sum(1 for r, _ in live if r.get('valid'))} of {n} crossings")
        if first_alarm is not None:
            print(f"alarm: raised at crossing {first_alarm + 1}, "
                  f"{first_alarm + 1 - args.intact} crossing(s) after the crack; "
                  f"final change {num(final.get('change_pct')):+.2f} % (FE {100 * (truth_of[CRACK[1]] / truth_of[0.0] - 1):+.2f} %)")
        else:
            print("alarm: not raised within the demo's crossings")
        for event in (e for e in read_jsonl(reports_path) if e.get("kind") == "alarm_event"):
            ev = event["evidence"]
            print(f"alarm event: {event['from']} -> {event['to']} ({event['cause']}) at crossing "
                  f"{ev['crossing_index']}, change {num(ev['change_pct']):+.2f} %, z {num(ev['z']):.1f}")
        png = os.path.join(run_dir, "fleet.png")
        plot(png, live, truths, args.intact)

        bag = os.path.join(run_dir, "bag")
        replay_params = [a.replace(":=", "=") for a in fusion]      # replay's -p NAME=VALUE
        replay = subprocess.run(["ros2", "run", "cp_estimator", "replay", bag, "--json", *replay_params],
                                capture_output=True, text=True, env=env, timeout=180)
        if replay.returncode != 0:
            raise StageError(f"replay failed ({replay.returncode}): {replay.stderr.strip()}")
        offline = pairs([json.loads(line) for line in replay.stdout.splitlines() if line.startswith("{")])
        keys_c = ("crossing_index", "f_cp_hz", "valid", "f_residual_hz", "tau_s")
        keys_s = ("n_crossings", "n_used", "f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "alarm")
        same = len(offline) == len(live) and all(
            all(a[0].get(k) == b[0].get(k) for k in keys_c) and all(a[1].get(k) == b[1].get(k) for k in keys_s)
            for a, b in zip(live, offline))
        print(f"\nreplay reproduces the live reports and fused states: {'yes' if same else 'NO'}")
        if not same:
            explain_difference(live, offline, keys_c, keys_s)
        print(f"fused f1 per crossing (CI, FE truth, alarm): {png}")
        print(f"bag: {bag}\nstate file: {state_path}\nwall time: {time.monotonic() - started:.0f} s")
        if not same:
            raise StageError("replay and the live node disagree")
        return 0
    except (StageError, subprocess.TimeoutExpired) as exc:
        print(f"demo: FAILED: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:            # Ctrl-C (or SIGINT from a test): stop everything it started
        print("demo: interrupted", file=sys.stderr)
        return 130
    finally:
        for proc in procs:
            stop(proc, signal.SIGINT, timeout=10)


if __name__ == "__main__":
    sys.exit(main())
