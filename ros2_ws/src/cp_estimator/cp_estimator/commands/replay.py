"""`ros2 run cp_estimator replay BAG` — reprocess a recorded bag offline.

Reads a rosbag2 MCAP bag directory (or a bare .mcap), feeds its messages in log-time order into
the same `CrossingSegmenter`s and `monitor.BridgeMonitor` as the live estimator node (the
crossing's analysis, then the fusion of all crossings per bridge), with the same parameters
(`--params-file`, the node's YAML; `-p name=value` overrides), and prints one line per crossing
followed by its bridge's fused state, or JSON lines ("kind": "crossing" / "bridge_state") with
`--json`. `--export DIR` writes one CSV per
crossing with columns t, body, axle, cp (time in s from bridge entry; accelerations in m/s^2,
gravity and offsets removed, band-limited as the pipeline uses them). `--plot PNG` draws the CP
and axle spectra of every analysed crossing with the bridge's true frequencies when the bag
carries /sim/bridge_modes.

Needs no ROS runtime: any rosbag2 MCAP bag with the contract topics works, whoever wrote it:
every vehicle in it (namespaces, contract v2) gets its own segmentation; IMU streams of any
rate and clock are resampled onto one grid per crossing (ingest.py); vehicle/fix is used with
gnss.registry_file; vehicle/temperature readings give each crossing its temperature_c (as in the
live node; else temperature.file). A change of a bridge's alarm is a line of its own after
the bridge state ("kind": "alarm_event", fusion/alarm.py).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import sys
import time

import numpy as np
import yaml

from cp_msgs_py import topics
from cp_msgs_py.imu import imu_stamp_xyz
from cp_msgs_py.modes import parse_bridge_modes_by_id
from cp_msgs_py.navsat import parse_fix
from cp_msgs_py.position import parse_position, parse_position_run
from cp_msgs_py.temperature import parse_temperature

from cp_estimator.bags.reader import IMU_TOPICS, BagError, open_bag
from cp_estimator.bags.zone_scan import zone_spans
from cp_estimator.crossing.zones import overlaps
from cp_estimator.crossing.analysis import event_text, report_line, state_report_line
from cp_estimator.fusion.monitor import BridgeMonitor, event_json, jsonable as _jsonable, state_json
from cp_estimator.estimator_config import NODE_PARAMS, build_configs, load_params_file
from cp_estimator.crossing.vehicles import Fleet, StreamClock

_IMU_STREAMS = frozenset(topics.IMU_STREAMS)


class UsageError(Exception):
    pass


def _is_wanted(name: str) -> bool:
    return name == topics.BRIDGE_MODES_TOPIC or topics.parse_vehicle_topic(name) is not None


def replay_bag(path, config, on_result=None, fuse=True, state_path="", zone_read=True):
    """Run the live node's segmentation and analysis over a bag, every vehicle in it.

    Returns (results, info): results is a list of (CrossingReport, CrossingEstimate | None) in
    crossing order; info holds message counts (all vehicles), the vehicles, the true bridge
    modes if recorded, the problems met while reading (damage is skipped, not fatal, and
    named here; a GNSS zone that could not be placed is named too), ``evidence`` (what each
    crossing gives the fusion, in the same order) and ``states`` (the fused bridge state after
    each crossing; None when ``fuse`` is False, as the fleet command fuses a whole archive in
    time order itself) and ``events`` (the alarm events of each crossing: a list, mostly empty).
    ``on_result(report, estimate, state, events)`` is called per crossing.
    ``state_path``: continue from (and update) a state file of the live node.
    ``zone_read``: on a long bag, find the bridge zones from the position / fix streams first
    and read only the chunks around them (bags/zone_scan.py; the same crossings and states,
    in time proportional to the zones; ``info["zone_read"]``, when it was used, says what was
    read). The
    message counts are then those of the chunks read.
    """
    # The segmenters' silence rule runs on the bag's log time (when the recorder received each
    # message) as the live node's runs on its monotonic clock: a topic the recorder got late is
    # then late in replay too, not stopped. now = the newest log time fed so far, ns (a cell
    # the feeding code advances); heard times = log times of the messages.
    log_now = [0]
    clock = StreamClock(lambda: log_now[0], unit_s=1e-9)
    fleet = Fleet(config.segmenter, config.registry, silence=clock.silence_of,
                  wheelbase_of=config.vehicles.wheelbase_of)
    monitor = BridgeMonitor.from_config(config, state_path)
    results, evidence, states, alarm_events = [], [], [], []
    counts = {"body": 0, "axle": 0, "rear_body": 0, "rear_axle": 0, "position": 0, "fix": 0, "temperature": 0}
    modes = []           # the latest /sim/bridge_modes message's frequencies
    modes_by_id = {}     # bridge id -> its latest (a route: one message each; '' = one bridge)
    data_problems = []   # messages that could not be read (the bag's own damage: bag.problems)
    modes_per_crossing = []  # the simulator's truth in effect when each crossing was closed
    seen = set()  # vehicles with data (a recorder also lists the topics of silent ones)

    def handle(segments):
        for segment in segments:
            outcome = monitor.analyse(segment)
            extra = outcome.report.extra
            state = monitor.fuse(outcome.evidence, extra["temperature_c"], extra["temperature_source"]) \
                if fuse else None
            results.append((outcome.report, outcome.estimate))
            evidence.append(outcome.evidence)
            states.append(state)
            alarm_events.append(list(monitor.events) if fuse else [])
            modes_per_crossing.append(modes_by_id.get(outcome.report.bridge_id,
                                                      modes_by_id.get("", modes)))
            if on_result is not None:
                on_result(outcome.report, outcome.estimate, state, alarm_events[-1])

    with open_bag(path, required=()) as bag:
        wanted = [t for t in bag.topics if _is_wanted(t)]
        vehicles = sorted({topics.parse_vehicle_topic(t)[0] for t in wanted
                           if topics.parse_vehicle_topic(t) is not None and bag.topics[t].count})
        # every vehicle needs its body and axle IMUs (the one-line MissingTopicsError)
        bag.check([topics.vehicle_topic(s, v) for v in vehicles or [""] for s in ("body", "axle")])
        imu_topics = [t for t in wanted if (topics.parse_vehicle_topic(t) or ("", ""))[1] in _IMU_STREAMS]
        spans = zone_spans(bag, config, vehicles) if zone_read else None
        # a chunk without messages (start > end: a late channel record) is read as ever
        chunk_wanted = None if spans is None else (lambda a, b: a > b or overlaps(spans, a, b))
        for block in bag.columns(wanted, imu_topics=imu_topics, chunk_wanted=chunk_wanted):
            # IMU samples come parsed, per stream; every other row (position, fix, modes, an
            # IMU message left as bytes) is an event, handled in order after the IMU samples
            # before it - what feeding the messages one by one does. Between two events the
            # streams do not interact, so each stream's samples go in as one batch.
            routes = [fleet.route(t) for t in block.topics]
            runs = []
            for ti, route in enumerate(routes):
                if route is None or route[1] not in _IMU_STREAMS:
                    continue
                is_topic = block.topic == ti
                counts[route[1]] += int(np.count_nonzero(is_topic))
                rows = np.flatnonzero(is_topic & block.parsed)
                if rows.size:
                    seen.add(route[0].vehicle_id)
                    stamps = block.stamp_ns[rows]
                    # [segmenter, stream, stamps, xyz, rows before each event, rows fed, running max,
                    #  log times, the clock's heard-times of this vehicle]
                    runs.append([route[0].segmenter, route[1], stamps, block.xyz[rows], rows, 0,
                                 np.maximum.accumulate(stamps), block.log_time_ns[rows].astype(np.int64),
                                 clock.of(route[0].vehicle_id)])
            events = np.flatnonzero(~block.parsed)
            for run in runs:
                run[4] = np.searchsorted(run[4], events)
            ev_topics = block.topic[events].tolist()
            ev_data = block.data[events].tolist()
            ev_log = block.log_time_ns[events].astype(np.int64).tolist()
            k = 0
            while k < len(ev_topics):
                ti, data = ev_topics[k], ev_data[k]
                for run in runs:
                    _feed(run, int(run[4][k]), log_now)
                route = routes[ti]
                log_now[0] = max(log_now[0], ev_log[k])
                k += 1
                if route is None:
                    if block.topics[ti] == topics.BRIDGE_MODES_TOPIC:
                        try:
                            bridge_id, modes = parse_bridge_modes_by_id(data)
                            modes_by_id[bridge_id] = modes
                        except ValueError as exc:   # damaged: named, the last good modes kept
                            data_problems.append(f"{topics.BRIDGE_MODES_TOPIC}: {exc}")
                    continue
                vehicle, stream = route
                seen.add(vehicle.vehicle_id)
                clock.of(vehicle.vehicle_id)[stream] = ev_log[k - 1]
                if stream in _IMU_STREAMS:
                    stamp_ns, x, y, z = imu_stamp_xyz(data)   # an irregular message: raises as before
                    vehicle.segmenter.add_imu(stream, stamp_ns, (x, y, z))
                elif stream == "position":
                    p = parse_position(data)
                    counts["position"] += 1
                    handle(vehicle.add_position(p.stamp_ns, p.bridge_id, p.x_m))
                    taken = _quiet_run(vehicle, ti, k, ev_topics, ev_data, runs, p.bridge_id, ev_log,
                                       clock, log_now)
                    counts["position"] += taken
                    k += taken
                elif stream == "fix":
                    f = parse_fix(data)
                    counts["fix"] += 1
                    handle(vehicle.add_fix(f.stamp_ns, f.latitude_deg, f.longitude_deg, f.status))
                elif stream == "temperature":
                    try:
                        reading = parse_temperature(data)
                    except ValueError as exc:   # damaged: named, the crossing goes without it
                        data_problems.append(f"{block.topics[ti]}: {exc}")
                        continue
                    counts["temperature"] += 1
                    monitor.temperature.add_reading(vehicle.vehicle_id, reading.stamp_ns * 1e-9,
                                                    reading.temperature_c)
            for run in runs:
                _feed(run, run[2].size, log_now)
        handle(fleet.flush())
        problems = list(bag.problems) + data_problems
    position_problems = [f"vehicle '{v.vehicle_id}': {p}" for v in fleet.vehicles.values()
                         if v.tracker is not None for p in v.tracker.problems]
    info = {"counts": counts, "bridge_modes_hz": modes, "bridge_modes_by_id": modes_by_id,
            "problems": problems,
            "bridge_modes_per_crossing": modes_per_crossing, "vehicles": sorted(seen),
            "evidence": evidence, "states": states, "events": alarm_events}
    if spans is not None:   # only the chunks around the zones were read
        info["zone_read"] = {"spans": len(spans), "seconds": sum(b - a for a, b in spans) * 1e-9}
    if position_problems:
        info["position_problems"] = position_problems   # GNSS zones that could not be placed
    return results, info


#: positions looked ahead at a time by `_quiet_run` (bounds the parse work wasted at an exit)
_RUN_LOOKAHEAD = 512


def _quiet_run(vehicle, ti, k, ev_topics, ev_data, runs, bridge_id, ev_log, clock, log_now) -> int:
    """Replay's fast path: the events from k on that are positions of the same topic which
    `add_position` would only record (segmenter.quiet_run_length: inside an open crossing, or
    off the bridge) are taken at once, and the vehicle's IMU samples up to the last of them
    added as one batch per stream - instead of a batch per stream per position. Returns how
    many were taken."""
    seg = vehicle.segmenter
    end = k
    stop = min(len(ev_topics), k + _RUN_LOOKAHEAD)
    while end < stop and ev_topics[end] == ti:
        end += 1
    if end == k:
        return 0
    mine = [run for run in runs if run[0] is seg]
    # Most refusals stop at the first position (the crossing waits for its post-exit margin,
    # or this vehicle's IMU samples are already past the position timeout: a position topic
    # recorded late). Ask with that one first instead of parsing up to _RUN_LOOKAHEAD of
    # them for nothing: in the demo bag 740 of 970 runs were refused, 0.3 s of its replay.
    try:
        first = parse_position(ev_data[k])
    except Exception:  # noqa: BLE001 - a bad message raises in its own turn, not here
        return 0
    if first.bridge_id != bridge_id or not seg.quiet_run_length(
            np.array([first.stamp_ns], np.int64), np.array([first.x_m]), _newest_imu(seg, mine, k, 1)):
        return 0
    alike = parse_position_run(ev_data[k:end])
    if alike is not None:
        stamps, xs, bid = alike
        if bid != bridge_id:
            return 0
        same = stamps.size
    else:  # one by one: a bad message raises in its own turn, not early
        parsed = []
        for d in ev_data[k:end]:
            try:
                parsed.append(parse_position(d))
            except Exception:  # noqa: BLE001
                break
        same = next((i for i, p in enumerate(parsed) if p.bridge_id != bridge_id), len(parsed))
        if not same:
            return 0
        stamps = np.fromiter((p.stamp_ns for p in parsed[:same]), np.int64, same)
        xs = np.fromiter((p.x_m for p in parsed[:same]), float, same)
    n = seg.quiet_run_length(stamps, xs, _newest_imu(seg, mine, k, same))
    if not n:
        return 0
    seg.extend_quiet_run(stamps[:n], xs[:n])
    last = ev_log[k + n - 1]
    log_now[0] = max(log_now[0], last)
    clock.of(vehicle.vehicle_id)["position"] = last
    for run in mine:
        _feed(run, int(run[4][k + n - 1]), log_now)
    return n


def _newest_imu(seg, mine, k: int, count: int) -> np.ndarray:
    """The newest IMU stamp of this vehicle (any stream) added before each of the events
    k .. k + count - 1 (mine: this vehicle's runs, see replay_bag)."""
    latest = [s.latest_ns for s in seg.streams.values() if s.latest_ns is not None]
    newest = np.full(count, max(latest, default=np.iinfo(np.int64).min), np.int64)
    for run in mine:
        rows = run[4][k:k + count]      # this stream's samples before each of the positions
        if run[2].size:
            newest = np.where(rows > 0, np.maximum(newest, run[6][np.maximum(rows - 1, 0)]), newest)
    return newest


def _feed(run, upto: int, log_now) -> None:
    """A stream's parsed IMU rows not fed yet, up to (not including) row ``upto``, as one
    batch (run: see where replay_bag builds it); advances the log-time clock cell ``log_now``."""
    a = run[5]
    if upto > a:
        last = int(run[7][upto - 1])
        log_now[0] = max(log_now[0], last)
        run[8][run[1]] = last          # heard before added, as in the live node
        run[0].add_imu_batch(run[1], run[2][a:upto], run[3][a:upto])
        run[5] = upto


def report_json(report) -> str:
    """The JSON line of a crossing report ("kind": "crossing", NaN as null)."""
    return json.dumps({"kind": "crossing", **{k: _jsonable(v) for k, v in report.to_dict().items()}})


def state_line(state) -> str:
    """The JSON line of a fused bridge state ("kind": "bridge_state")."""
    return json.dumps(state_json(state))


def event_line(event) -> str:
    """The JSON line of an alarm event ("kind": "alarm_event")."""
    return json.dumps(event_json(event))


def _safe_name(text: str) -> str:
    """A bridge id from a bag made safe as one file-name component (never a path). Ids that
    had to be changed get a short hash of the original, so 'a/b' and 'a_b' stay apart."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", text).strip(".") or "bridge"
    if safe != text:
        safe += "-" + hashlib.sha1(text.encode("utf-8", "surrogateescape")).hexdigest()[:8]
    return safe


def export_csv(directory, report, estimate) -> str:
    """Write one crossing's t, body, axle, cp to DIR; returns the path (always inside DIR)."""
    name = f"crossing_{_safe_name(report.bridge_id)}_{report.crossing_index:04d}.csv"
    root = os.path.realpath(directory)
    path = os.path.realpath(os.path.join(root, name))
    if os.path.dirname(path) != root:
        raise UsageError(f"refusing to write outside {directory}: {name}")
    data = np.column_stack([estimate.t_s - estimate.t_s[0], estimate.body_acc_mps2,
                            estimate.axle_acc_mps2, estimate.cp_acc_mps2])
    np.savetxt(path, data, delimiter=",", header="t,body,axle,cp", comments="", fmt="%.9g")
    return path


def plot_spectra(path, results, modes_per_crossing):
    """CP vs axle normalised spectra of each analysed crossing, the FE truth (the bag's
    /sim/bridge_modes in effect for that crossing, if any) marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    analysed = [(r, e, m) for (r, e), m in zip(results, modes_per_crossing)
                if e is not None and e.spectrum_frequencies_hz.size]
    if not analysed:
        return None
    fig, axes = plt.subplots(len(analysed), 1, figsize=(9, 2.6 * len(analysed) + 0.6), squeeze=False,
                             sharex=True)
    for ax, (report, est, modes_hz) in zip(axes[:, 0], analysed):
        ax.plot(est.spectrum_frequencies_hz, est.cp_spectrum, label="CP (Eq. 5)", lw=1.6)
        ax.plot(est.spectrum_frequencies_hz, est.axle_spectrum, label="axle", lw=1.0, alpha=0.8)
        if modes_hz:
            ax.axvline(modes_hz[0], color="k", ls="--", lw=1, label=f"FE f1 = {modes_hz[0]:.3f} Hz")
        if math.isfinite(report.f_cp_hz):
            ax.axvline(report.f_cp_hz, color="C0", ls=":", lw=1, label=f"f_cp = {report.f_cp_hz:.3f} Hz")
        status = "valid" if report.valid else "invalid"
        ax.set_title(f"{report.bridge_id} crossing {report.crossing_index}: {report.speed_mps:.2f} m/s "
                     f"({status})", fontsize=10)
        ax.set_ylabel("normalised |FFT|")
        ax.set_xlim(0, 20)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("frequency (Hz)")
    fig.tight_layout()
    # tight_layout leaves a placeholder layout engine, for which savefig draws once more
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _parse_overrides(items):
    values = {}
    for item in items or []:
        if "=" not in item:
            raise UsageError(f"-p {item!r}: expected NAME=VALUE (e.g. -p derivative.cutoff_hz=25)")
        name, text = item.split("=", 1)
        try:
            values[name.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UsageError(f"-p {item!r}: value is not a number, bool, string or list") from None
    return values


def build_parser():
    parser = argparse.ArgumentParser(
        prog="ros2 run cp_estimator replay",
        description="Reprocess a rosbag2 MCAP bag offline with exactly the live estimator's "
                    "segmentation, pipeline and fusion: one line (or JSON object, \"kind\": "
                    "\"crossing\") per crossing, each followed by the fused state of its bridge "
                    "(\"kind\": \"bridge_state\": f1 with its 95 % CI, baseline, change, alarm).")
    parser.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or a bare .mcap file")
    parser.add_argument("--json", action="store_true", help="print one JSON object per crossing")
    parser.add_argument("--export", metavar="DIR",
                        help="write per-crossing CSV (t, body, axle, cp) into DIR (created if needed)")
    parser.add_argument("--plot", metavar="PNG", help="write CP vs axle spectra of every crossing")
    parser.add_argument("--params-file", metavar="YAML",
                        help="the estimator's params YAML (config/estimator.yaml format)")
    parser.add_argument("-p", "--param", action="append", metavar="NAME=VALUE",
                        help="override one estimator parameter, e.g. -p bridges.lengths_m=[15.0]")
    parser.add_argument("--full-read", action="store_true",
                        help="read every chunk of a long bag (default: find the bridge zones "
                             "from the position/fix streams first and read only around them)")
    parser.add_argument("--state-file", metavar="JSON",
                        help="continue the fused bridge states from this file (the live node's "
                             "state_file) and update it; default: start from nothing")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        values = load_params_file(args.params_file) if args.params_file else {}
        values = {k: v for k, v in values.items() if k not in NODE_PARAMS}
        values.update(_parse_overrides(args.param))
        config = build_configs(values)
        if args.export:
            os.makedirs(args.export, exist_ok=True)
            if not os.access(args.export, os.W_OK):
                raise UsageError(f"--export {args.export}: directory is not writable")
    except (ValueError, UsageError, OSError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2

    def on_result(report, estimate, state, events):
        # a bridge_state line follows each crossing line (contract v2), then its alarm events
        print(report_json(report) if args.json else report_line(report), flush=True)
        if state is not None:
            print(state_line(state) if args.json else "  " + state_report_line(state), flush=True)
        for event in events:
            print(event_line(event) if args.json else "  " + event_text(event), flush=True)
        if args.export and estimate is not None:
            export_csv(args.export, report, estimate)

    start = time.perf_counter()
    try:
        results, info = replay_bag(args.bag, config, on_result, state_path=args.state_file or "",
                                   zone_read=not args.full_read)
    except BrokenPipeError:
        # the reader of stdout has gone (`replay BAG --json | head -2`): stop without a
        # traceback, and keep Python's exit-time flush from raising again (Python docs, signal)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except BagError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    except UsageError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    for problem in info["problems"]:
        print(f"replay: warning: skipped damaged data: {problem}", file=sys.stderr)
    for problem in info.get("position_problems", []):
        print(f"replay: warning: {problem}", file=sys.stderr)
    if args.plot:
        where = plot_spectra(args.plot, results, info["bridge_modes_per_crossing"])
        print(f"replay: spectra written to {where}" if where else "replay: nothing to plot", file=sys.stderr)
    c = info["counts"]
    extra = "".join(f", {c[k]} {k}" for k in ("rear_body", "rear_axle", "fix", "temperature") if c[k])
    vehicles = info["vehicles"]
    who = f" of {len(vehicles)} vehicles ({', '.join(v or '(none)' for v in vehicles)})" if len(vehicles) > 1 else ""
    zones = info.get("zone_read")
    read = f" (zone read: {zones['spans']} bridge zones, {zones['seconds']:.0f} s of the bag)" if zones else ""
    print(f"replay: {len(results)} crossings{who} from {c['body']} body, {c['axle']} axle, {c['position']} position"
          f"{extra} messages in {elapsed:.2f} s{read}", file=sys.stderr)
    if not results:
        print("replay: warning: no crossing found (does the position stream pass x = 0 and x = L? "
              "for vehicle/fix: is gnss.registry_file set?)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
