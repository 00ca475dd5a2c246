#!/usr/bin/env python3
"""`make demo`: a truck on a bus round of three bridges, live, then the same bag offline.

1. writes the round (scripts/demo/route.yaml: bridges of 10, 15 and 25 m, the 25 m one cracked
   20 % from pass `--intact` on) and its bridge registry (`python -m cp_sim.bridge_pass.route
   ROUTE --registry bridges.yaml`: span, joints, deck depth; no design frequency);
2. starts `ros2 run cp_estimator recorder` and `ros2 run cp_estimator estimator` (bridges.file,
   the operator's vehicles.file - scripts/demo/vehicles.yaml, the empty truck's data sheet,
   wrong for today's load - a state file and report_jsonl) on an isolated DDS domain;
3. drives the truck (`bridge_pass -r __ns:=/truck1 -p route_file:=...`): unequal axles (5.2 t
   front, 12.4 t rear), the paper's class-A road, 2 % noise, GNSS only (`vehicle/fix` at 10 Hz,
   2 m error; no `vehicle/position`), 1 kHz IMUs, a random speed of 6-10 m/s per pass;
4. prints per crossing what the live node reported: the two-axle residual, the vehicle's
   calibration state, and the fused state of that bridge (f1 with its 95 % CI, the change, the
   alarm), against the FE truth; then the network table;
5. stops the recorder and the estimator (SIGINT), replays the bag with `replay --json` and runs
   `fleet` on it, and checks that both give the live node's fused states;
6. writes demo_out/<UTC>/network.png (per bridge: fused f1 and CI per pass, FE truth, alarm).

Exits non-zero if any stage fails; leaves no process behind (each child runs in its own process
group, killed on the way out). Takes about 2.5 minutes on a 2-core machine.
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
DEMO = os.path.join(ROOT, "scripts", "demo")
VEHICLE = "truck1"
# the truck the simulator drives (its true parameters); vehicles.yaml holds what the operator
# wrote down for it, which differs (the load, the tyre pressure)
TRUCK = {"vehicle_model": "half_car", "wheelbase_m": 4.0, "half_car_body_mass_kg": 15500.0,
         "pitch_inertia_kg_m2": 51000.0, "front_axle_to_cg_m": 2.84,
         "axle_mass_kg": 700.0, "suspension_stiffness_n_per_m": 1.2e6,
         "suspension_damping_n_s_per_m": 2.5e4, "tyre_stiffness_n_per_m": 1.8e6,
         "rear_axle_mass_kg": 1400.0, "rear_suspension_stiffness_n_per_m": 3.0e6,
         "rear_suspension_damping_n_s_per_m": 5.0e4, "rear_tyre_stiffness_n_per_m": 4.5e6}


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


def num(v):
    return float(v) if isinstance(v, (int, float)) and v is not None else float("nan")


def hz(v):
    return f"{v:6.3f}" if math.isfinite(v) else "   n/a"


def write_route(run_dir, intact):
    """The demo's round with the crack from pass `intact` on, and its bridge registry."""
    import yaml
    with open(os.path.join(DEMO, "route.yaml"), encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    for b in doc["bridges"]:
        if b.get("crack"):
            b["crack"]["from_pass"] = intact
    route = os.path.join(run_dir, "route.yaml")
    with open(route, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    registry = os.path.join(run_dir, "bridges.yaml")
    res = subprocess.run([sys.executable, "-m", "cp_sim.bridge_pass.route", route, "--registry", registry],
                         capture_output=True, text=True, timeout=60)
    if res.returncode != 0:
        raise StageError(f"route: {res.stderr.strip()}")
    return route, registry


def truths(route_path, n_passes):
    """Per pass: bridge id -> FE f1 of that bridge in that pass (the simulator's own model)."""
    from cp_sim.bridge_pass import config as bp_config, route as rt, route_sim
    cfg = bp_config.validate({"route_file": route_path, **TRUCK})
    route = rt.load_route(route_path)
    return [{k: v[0] for k, v in route_sim.bridge_frequencies_hz(cfg, route, p).items()}
            for p in range(n_passes)]


def calibration_text(rec):
    """The vehicle's calibration beside the crossing: the tyre stiffnesses it identified (MN/m,
    front/rear, with the larger relative sigma), or why it still uses the registry's."""
    state = str(rec.get("calibration") or "-")
    kf, kr = num(rec.get("cal_tyre_stiffness_front_n_per_m")), num(rec.get("cal_tyre_stiffness_rear_n_per_m"))
    if state.startswith("calibrated") and math.isfinite(kf) and math.isfinite(kr):
        rel = max(num(rec.get("cal_tyre_stiffness_front_n_per_m_sigma")) / kf,
                  num(rec.get("cal_tyre_stiffness_rear_n_per_m_sigma")) / kr)
        return f"kT {kf / 1e6:.2f}/{kr / 1e6:.2f} +/-{100 * rel:.1f}%"
    road = num(rec.get("calibration_road_s"))
    return f"registry ({road:.0f} s road)" if math.isfinite(road) else state[:22]


def table(title, rows, fe):
    print(f"\n{title}")
    print(f"{'bridge':<10} {'pass':>4} {'v m/s':>5} {'FE f1':>6} {'f_res':>6}  {'calibration (MN/m)':<22} "
          f"{'fused f1 [95 % CI]':<24} {'change':>7}  alarm")
    for rec, st in rows:
        truth = fe.get((rec["bridge_id"], rec["crossing_index"]), float("nan"))
        res = hz(num(rec.get("f_residual_hz"))) if rec.get("residual_valid") else "   n/a"
        if st.get("valid"):
            fused = f"{num(st['f1_hz']):.3f} [{num(st['f1_ci_low_hz']):.3f}, {num(st['f1_ci_high_hz']):.3f}]"
        else:
            fused = "none: " + (st.get("reason") or "")[:18]
        change = num(st.get("change_pct"))
        print(f"{rec['bridge_id']:<10} {rec['crossing_index']:>4} {num(rec.get('speed_mps')):5.2f} {hz(truth)} "
              f"{res:>6}  {calibration_text(rec):<22} {fused:<24} "
              f"{(f'{change:+6.2f}%' if math.isfinite(change) else '    n/a'):>7}  "
              f"{('ALARM ' + st.get('alarm_state', '')).strip() if st.get('alarm') else ''}")


def network_table(final, fe_first, fe_last):
    print(f"\n{'bridge':<10} {'FE f1 intact':>12} {'FE f1 now':>9} {'fused f1 [95 % CI]':<24} {'used':>5} "
          f"{'change':>7}  alarm")
    for bridge_id, st in sorted(final.items(), key=lambda kv: (not kv[1].get("alarm"), kv[0])):
        fused = (f"{num(st['f1_hz']):.3f} [{num(st['f1_ci_low_hz']):.3f}, {num(st['f1_ci_high_hz']):.3f}]"
                 if st.get("valid") else "none: " + (st.get("reason") or "")[:18])
        change = num(st.get("change_pct"))
        print(f"{bridge_id:<10} {fe_first[bridge_id]:12.3f} {fe_last[bridge_id]:9.3f} {fused:<24} "
              f"{st.get('n_used', 0):>2}/{st.get('n_crossings', 0):<2} "
              f"{(f'{change:+6.2f}%' if math.isfinite(change) else '    n/a'):>7}  "
              f"{st.get('alarm_state', '') if st.get('alarm') else 'no'}")


def plot(path, rows, fe, intact):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bridges = list(dict.fromkeys(rec["bridge_id"] for rec, _ in rows))      # in the round's order
    fig, axes = plt.subplots(len(bridges), 1, figsize=(10, 2.8 * len(bridges)), sharex=True, squeeze=False)
    for ax, bridge_id in zip(axes[:, 0], bridges):
        mine = [(rec, st) for rec, st in rows if rec["bridge_id"] == bridge_id]
        k = [rec["crossing_index"] for rec, _ in mine]
        truth = [fe.get((bridge_id, i), float("nan")) for i in k]
        ax.step(k, truth, where="mid", color="k", lw=1.2, label="FE f1 (truth)")
        if truth and abs(truth[-1] - truth[0]) > 1e-9:
            ax.axvline(intact - 0.5, color="r", ls=":", lw=1)
            ax.text(intact - 0.4, max(truth), " crack", color="r", fontsize=8, va="top")
        res = [(rec["crossing_index"], num(rec.get("f_residual_hz"))) for rec, _ in mine if rec.get("residual_valid")]
        if res:
            ax.plot(*zip(*res), "o", ms=4, color="0.55", label="two-axle residual, one crossing")
        fused = [(rec["crossing_index"], st) for rec, st in mine if st.get("valid")]
        if fused:
            x = [i for i, _ in fused]
            f1 = [num(s["f1_hz"]) for _, s in fused]
            err = [[f - num(s["f1_ci_low_hz"]) for f, (_, s) in zip(f1, fused)],
                   [num(s["f1_ci_high_hz"]) - f for f, (_, s) in zip(f1, fused)]]
            ax.errorbar(x, f1, yerr=err, fmt="o-", color="C1", ms=4, lw=1.5, capsize=3,
                        label="fused f1, 95 % CI")
            alarms = [(i, num(s["f1_hz"])) for i, s in fused if s.get("alarm")]
            if alarms:
                ax.plot(*zip(*alarms), "rv", ms=9, label="alarm (latched)")
        n_none = len(mine) - len(fused)
        ax.set_title(f"{bridge_id}" + (f"  ({n_none} of {len(mine)} passes without a fused estimate)" if n_none else ""),
                     fontsize=10, loc="left")
        ax.set_ylabel("f1 (Hz)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[-1, 0].set_xlabel("pass of the round (class-A road, 2 % noise, GNSS only)")
    fig.suptitle("Live fused estimate per bridge of the round", fontsize=11)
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
    parser.add_argument("--intact", type=int, default=8, help="passes of the round before the crack (default 8)")
    parser.add_argument("--cracked", type=int, default=4, help="passes after the crack (default 4)")
    parser.add_argument("--seed", type=int, default=3, help="speeds, GNSS error and road noise seed")
    parser.add_argument("--bridge-pass-arg", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra bridge_pass parameter, e.g. imu_rate_hz:=[1000.0]")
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
    n = args.intact + args.cracked
    # The fused estimate: a baseline of the first `intact` - 2 used crossings of each bridge and a
    # window of 6 (the estimator's defaults are 20 and 20: a 3-minute demo shortens both, and says so).
    params = {"fusion.baseline_crossings": args.intact - 2, "fusion.window_crossings": 6,
              "vehicles.file": os.path.join(DEMO, "vehicles.yaml")}
    try:
        route, registry = write_route(run_dir, args.intact)
        params["bridges.file"] = registry
        ros_params = [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
        fe_passes = truths(route, n)
        fe = {(b, k): f for k, per in enumerate(fe_passes) for b, f in per.items()}
        for b in fe_passes[0]:
            change = 100 * (fe_passes[-1][b] / fe_passes[0][b] - 1)
            log(f"{b}: FE f1 {fe_passes[0][b]:.3f} Hz" + (f", cracked {fe_passes[-1][b]:.3f} Hz ({change:+.1f} %)"
                                                         if abs(change) > 1e-9 else ""))
        reports_path = os.path.join(run_dir, "live_reports.jsonl")
        state_path = os.path.join(run_dir, "bridge_state.json")
        recorder, _ = start(["cp_estimator", "recorder", "--ros-args", "-p", f"output_dir:={run_dir}",
                             "-p", "bag_name:=bag"], os.path.join(run_dir, "recorder.log"), env, procs)
        estimator, _ = start(["cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={reports_path}",
                              "-p", f"state_file:={state_path}", *ros_params],
                             os.path.join(run_dir, "estimator.log"), env, procs)
        log(f"bridge_pass /{VEHICLE}: a two-axle truck (5.2 t front, 12.4 t rear axle load), {n} passes of "
            f"the round ({args.intact} intact), GNSS only, class-A road, real-time factor {args.real_time_factor:g}")
        cmd = ["cp_sim", "bridge_pass", "--ros-args", "-r", f"__ns:=/{VEHICLE}", "-p", f"route_file:={route}",
               "-p", f"n_passes:={n}", "-p", "speed_range_mps:=[6.0, 10.0]", "-p", "publish_position:=false", "-p", "fix_rate_hz:=10.0",
               "-p", "imu_rate_hz:=[1000.0]",      # four IMUs: 4 k messages per s of sim time
               "-p", f"realism_seed:={args.seed}", "-p", f"noise_seed:={args.seed}",
               "-p", f"real_time_factor:={args.real_time_factor}", "-p", "pass_gap_s:=0.5",
               "-p", "min_subscribers:=2", "-p", "wait_for_subscribers_s:=30.0", "-p", "stamp_origin:=wall"]
        cmd += [a for k, v in TRUCK.items() for a in ("-p", f"{k}:={v}")]
        for extra in args.bridge_pass_arg:
            cmd += ["-p", extra]
        sim_log = os.path.join(run_dir, "bridge_pass.log")
        sim, _ = start(cmd, sim_log, env, procs)
        if sim.wait(timeout=600) != 0:
            raise StageError(f"bridge_pass exited with {sim.returncode}; see {sim_log}")
        summary = last_json_line(sim_log) or {}
        expected = sum(len(p.get("bridges", [])) for p in summary.get("passes") or [])
        if len(summary.get("passes") or []) != n:
            raise StageError(f"bridge_pass reported {len(summary.get('passes') or [])} of {n} passes; see {sim_log}")

        # the last crossings are cut once the GNSS zone is left: wait for every report
        deadline = time.monotonic() + 60
        while len(pairs(read_jsonl(reports_path))) < expected and time.monotonic() < deadline:
            if estimator.poll() is not None:
                raise StageError(f"the estimator exited early ({estimator.returncode}); see estimator.log")
            time.sleep(0.2)
        live = pairs(read_jsonl(reports_path))
        if len(live) < expected:
            raise StageError(f"the estimator reported {len(live)} of {expected} crossings in time")
        for proc in (recorder, estimator):
            if stop(proc) not in (0, None):
                raise StageError(f"{'recorder' if proc is recorder else 'estimator'} exited with {proc.returncode}")
        counts = last_json_line(os.path.join(run_dir, "recorder.log")) or {}
        log(f"recorder: {sum((counts.get('counts') or {}).values())} messages in {counts.get('bag')}")
        table("Live (estimator node: /cp/crossing_report, then /cp/bridge_state):", live, fe)

        final = {}
        for _, st in live:
            final[st["bridge_id"]] = st
        print("\nThe network after the round (live /cp/bridge_state, ranked by concern):")
        network_table(final, fe_passes[0], fe_passes[-1])
        for event in (e for e in read_jsonl(reports_path) if e.get("kind") == "alarm_event"):
            ev = event["evidence"]
            print(f"alarm event: {event['bridge_id']} {event['from']} -> {event['to']} ({event['cause']}) "
                  f"at pass {ev['crossing_index']}, change {num(ev['change_pct']):+.2f} %, z {num(ev['z']):.1f}")
        cal = [rec for rec, _ in live if str(rec.get("calibration") or "").startswith("calibrated")]
        if cal:
            first = live.index(next((r, s) for r, s in live if r is cal[0]))
            import yaml
            with open(os.path.join(DEMO, "vehicles.yaml"), encoding="utf-8") as fh:
                kt = [float(a["tyre_stiffness_n_per_m"]) for a in yaml.safe_load(fh)[VEHICLE]["axles"]]
            print(f"{VEHICLE} calibration: the registry's tyre stiffnesses {kt[0] / 1e6:.2f}/"
                  f"{kt[1] / 1e6:.2f} MN/m (front/rear) replaced from crossing {first + 1} on; at the last "
                  f"{calibration_text(cal[-1])}, truth {TRUCK['tyre_stiffness_n_per_m'] / 1e6:.2f}/"
                  f"{TRUCK['rear_tyre_stiffness_n_per_m'] / 1e6:.2f}")
        else:
            print(f"{VEHICLE} calibration: not identified ({live[-1][0].get('calibration')}); the registry's values used")
        png = os.path.join(run_dir, "network.png")
        plot(png, live, fe, args.intact)

        bag = os.path.join(run_dir, "bag")
        cli_params = [a for k, v in params.items() for a in ("-p", f"{k}={v}")]      # NAME=VALUE
        replay = subprocess.run(["ros2", "run", "cp_estimator", "replay", bag, "--json", *cli_params],
                                capture_output=True, text=True, env=env, timeout=300)
        if replay.returncode != 0:
            raise StageError(f"replay failed ({replay.returncode}): {replay.stderr.strip()}")
        offline = pairs([json.loads(line) for line in replay.stdout.splitlines() if line.startswith("{")])
        keys_c = ("bridge_id", "crossing_index", "valid", "f_residual_hz", "tau_s")
        keys_s = ("n_crossings", "n_used", "f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "alarm")
        same = len(offline) == len(live) and all(
            all(a[0].get(k) == b[0].get(k) for k in keys_c) and all(a[1].get(k) == b[1].get(k) for k in keys_s)
            for a, b in zip(live, offline))
        print(f"\nreplay reproduces the live reports and fused states: {'yes' if same else 'NO'}")
        if not same:
            explain_difference(live, offline, keys_c, keys_s)
        fleet_out = os.path.join(run_dir, "fleet")
        fleet = subprocess.run(["ros2", "run", "cp_estimator", "fleet", bag, "--json", "--out", fleet_out,
                                "--workers", "1", *cli_params], capture_output=True, text=True, env=env, timeout=300)
        if fleet.returncode != 0:
            raise StageError(f"fleet failed ({fleet.returncode}): {fleet.stderr.strip()[-500:]}")
        fleet_final = {}
        for line in fleet.stdout.splitlines():
            if line.startswith("{"):
                rec = json.loads(line)
                if rec.get("kind") == "bridge_state":
                    fleet_final[rec["bridge_id"]] = rec
        fleet_same = set(fleet_final) == set(final) and all(
            all(fleet_final[b].get(k) == final[b].get(k) for k in keys_s) for b in final)
        print(f"fleet on the bag gives the same final states: {'yes' if fleet_same else 'NO'}")
        print(f"fused f1 per bridge and pass (CI, FE truth, alarm): {png}")
        print(f"fleet's outputs (trend per bridge, summary): {fleet_out}")
        print(f"bag: {bag}\nstate file: {state_path}\nwall time: {time.monotonic() - started:.0f} s")
        if not same:
            raise StageError("replay and the live node disagree")
        if not fleet_same:
            raise StageError("fleet and the live node disagree")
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
