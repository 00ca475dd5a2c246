"""`ros2 run cp_estimator fleet PATH...` - a bag archive on Dask, then the fused bridge states.

    ros2 run cp_estimator fleet bags/ [--json] [--out DIR] [--workers N]
    ros2 run cp_estimator fleet /archive --scheduler tcp://10.0.0.5:8786

PATH is a bag (a directory with metadata.yaml, or a bare .mcap) or a folder searched
recursively for bags (a directory with metadata.yaml is one bag; below a folder without one,
each .mcap file is a bag). Each bag is one Dask task that runs ``replay.replay_bag`` - the live
estimator's segmentation and pipeline, replay's estimator options (``--params-file``, ``-p``) -
and returns replay's crossing records as JSON-able dicts (the same values, bit for bit, as
``replay BAG --json``; no arrays travel back). The records of all bags and vehicles are then
put in time order (by ``t_exit``) and fused (``cp_estimator.fusion.fleet_fusion.FleetFusion``) into
per-bridge states: f1 with its 95 % CI, the baseline, the change and the alarm, after each
crossing. For the fusion each task also returns the crossing's evidence (the front CP on
the bridge, its times, positions as speed x time since the entry: tens of kB per crossing).

Where it runs:

* default: a local Dask cluster started for the run (``distributed.LocalCluster``, one
  single-threaded worker process per core, or ``--workers N``); nothing to set up;
* ``--scheduler tcp://HOST:PORT``: an existing cluster (``dask scheduler`` and ``dask worker
  tcp://HOST:PORT`` started by the user; the workers need this workspace sourced and the bag
  paths readable under the same names). Same records as the local run.

Output: one line per crossing on stdout (``--json``: one JSON object per line, ``"kind":
"crossing"`` with the bag it came from, each followed by its bridge's ``"kind":
"bridge_state"`` line when fused, then a ``"kind": "alarm_event"`` line when the bridge's alarm
changed at that crossing: fusion/alarm.py), a progress bar and a summary on stderr. A bag that
cannot be read is reported in one line (``fleet: skipped BAG: reason``) and the rest still runs.
``--out DIR`` writes crossings.jsonl, bridge_states.jsonl, alarm_events.jsonl,
trend_<bridge>.png (f_cp per crossing, the fused f1 with its 95 % CI, alarms marked),
summary.txt (numbers rounded to what they mean: f1 and its CI in mHz, the change to 0.01 %; the
JSON keeps full precision) and the network table (``commands.network``: one row per bridge,
ranked by concern) as network.csv and network.txt; the text table also ends every run (on
stdout, on stderr with ``--json``).

Exit status: 0 when at least one bag was read, 1 when none could be, 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from cp_estimator.commands import network

USAGE_EPILOG = """\
examples:
  ros2 run cp_estimator fleet bags/                      local cluster, one worker per core
  ros2 run cp_estimator fleet a_bag b.mcap archive/ --json --out fleet_out
  dask scheduler --port 8786 &  dask worker tcp://127.0.0.1:8786 --nthreads 1 &
  ros2 run cp_estimator fleet archive/ --scheduler tcp://127.0.0.1:8786
"""


class UsageError(Exception):
    pass


#: heap touched once per worker (the live node's heap_reserve_mb default)
WORKER_HEAP_RESERVE_MB = 64


# --- the archive ---------------------------------------------------------------------------

def find_bags(paths) -> tuple[list[str], list[str]]:
    """(bags, problems): every bag under the PATHs, in a stable order, each once."""
    bags, problems, seen = [], [], set()

    def add(p: Path):
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            bags.append(str(p))

    for text in paths:
        p = Path(text).expanduser()
        if not p.exists():
            problems.append(f'{text}: no such file or directory')
        elif p.is_file():
            if p.suffix == '.mcap':
                add(p)
            else:
                problems.append(f'{text}: not a bag (neither a .mcap file nor a directory)')
        elif (p / 'metadata.yaml').is_file():
            add(p)
        else:
            before = len(bags)
            for root, dirs, files in os.walk(p, followlinks=False):
                dirs[:] = sorted(d for d in dirs if not d.startswith('.'))
                if 'metadata.yaml' in files and root != str(p):
                    add(Path(root))
                    dirs[:] = []
                    continue
                for name in sorted(files):
                    if name.endswith('.mcap'):
                        add(Path(root) / name)
            if len(bags) == before:
                problems.append(f'{text}: no bag found (no metadata.yaml, no .mcap below it)')
    return bags, problems


# --- one bag (runs on a Dask worker) -------------------------------------------------------

def crossing_record(report) -> dict:
    """The JSON object replay --json prints for a crossing, with "kind": "crossing"."""
    from cp_estimator.commands.replay import report_json
    record = json.loads(report_json(report))
    return record if 'kind' in record else {'kind': 'crossing', **record}


def process_bag(path: str, values: dict, evidence: bool = True) -> dict:
    """Replay one bag: {'bag', 'records', 'evidence', 'problems', 'counts', 'elapsed_s'} or
    {'bag', 'error'}.

    The records are the crossing records of ``replay --json`` (JSON-able), never the
    estimates; ``evidence`` (per crossing, for the fusion: ``monitor.analyse_crossing``'s, the
    same the live node and replay fuse) is the one array-bearing part. A two-axle crossing's
    share of the fusion depends on that crossing alone: it is computed here
    (``FleetFusion.with_profile``: its evidence on the bridge's candidate grid, a few kB) and
    the arrays stay on the worker; a single-axle crossing's needs the bridge's other crossings
    (the learned road), so its CP, times and positions travel (tens of kB). The bag is not
    fused on the worker: the archive is fused once, in time order, on the client."""
    from cp_estimator.bags.reader import BagError
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.commands.replay import replay_bag
    from cp_estimator.fusion.monitor import BridgeMonitor
    start = time.perf_counter()
    config = build_configs(values)
    try:
        results, info = replay_bag(path, config, fuse=False)
    except BagError as exc:
        text = str(exc).splitlines()[0]
        return {'bag': path, 'error': text[len(path) + 2:] if text.startswith(path + ': ')
                else text}
    except Exception as exc:  # noqa: BLE001 - one bad bag must not end the archive run
        return {'bag': path, 'error': f'{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ""}'}
    fusion = BridgeMonitor.from_config(config).fusion   # the client's bridge settings, as it fuses
    return {'bag': path, 'records': [crossing_record(r) for r, _ in results],
            'evidence': [fusion.with_profile(e) for e in info['evidence']] if evidence else None,
            'problems': list(info.get('problems', [])), 'counts': dict(info.get('counts', {})),
            'elapsed_s': time.perf_counter() - start}


# --- the fusion over the whole archive -----------------------------------------------------

def time_ordered(results: list[dict], with_evidence: bool = False):
    """Every crossing record of every bag, by t_exit (then bag, then crossing order), each
    with the bag it came from; with_evidence: (records, the evidence of each record)."""
    rows = []
    for bag_index, res in enumerate(results):
        evidence = res.get('evidence') or [None] * len(res.get('records', []))
        for k, (rec, ev) in enumerate(zip(res.get('records', []), evidence)):
            t = rec.get('t_exit')
            key = (t if isinstance(t, (int, float)) and math.isfinite(t) else math.inf,
                   bag_index, k)
            rows.append((key, {**rec, 'bag': res['bag']}, ev))
    rows.sort(key=lambda r: r[0])
    records = [r for _, r, _ in rows]
    return (records, [e for _, _, e in rows]) if with_evidence else records


def fuse(records: list[dict], evidence: list, config, events: list | None = None):
    """(the bridge_state record after each crossing, or None; the last state per bridge).

    The live node's fusion (``monitor.BridgeMonitor.fuse``, with the estimator options of
    ``config``) over the crossings in the order given (time order: all bags and vehicles
    together), each with its record's temperature. ``events``: a list that gets, per crossing,
    the alarm_event records of that crossing (mostly none)."""
    from cp_estimator.fusion.monitor import BridgeMonitor, event_json, state_json
    monitor = BridgeMonitor.from_config(config)
    states, last = [], {}
    for rec, ev in zip(records, evidence):
        if ev is None:
            states.append(None)
            if events is not None:
                events.append([])
            continue
        temperature = rec.get('temperature_c')
        fused = monitor.fuse(ev, math.nan if temperature is None else float(temperature),
                             rec.get('temperature_source', 'none'))
        state = {**state_json(fused), 'bag': rec['bag'], 't_exit': rec.get('t_exit'),
                 'crossing_index': rec.get('crossing_index'), 'vehicle_id': rec.get('vehicle_id', '')}
        states.append(state)
        if events is not None:
            events.append([{**event_json(e), 'bag': rec['bag'], 'vehicle_id': rec.get('vehicle_id', '')}
                           for e in monitor.events])
        last[state['bridge_id']] = state
    return states, last


# --- running on Dask -----------------------------------------------------------------------

class Progress:
    """A progress bar on stderr (redrawn in place on a terminal, a few lines otherwise)."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.done, self.skipped = total, 0, 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.width = width
        self.start = time.perf_counter()
        self._last_step = -1

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        rate = self.done / max(time.perf_counter() - self.start, 1e-9)
        skipped = f', {self.skipped} skipped' if self.skipped else ''
        return (f'fleet: [{"#" * fill}{"." * (self.width - fill)}] {self.done}/{self.total} '
                f'bags{skipped}, {rate:.2f} bags/s')

    def message(self, text: str) -> None:
        """A line of its own (e.g. a skipped bag) above the bar."""
        if self.tty:
            self.stream.write('\r\x1b[K')
        self.stream.write(text + '\n')
        self.draw(force=True)

    def advance(self, skipped: bool = False) -> None:
        self.done += 1
        self.skipped += int(skipped)
        self.draw()

    def draw(self, force: bool = False) -> None:
        if self.tty:
            self.stream.write('\r' + self.line())
        else:
            step = int(10 * self.done / self.total) if self.total else 10
            if step == self._last_step and not force and self.done != self.total:
                return
            if force and self.done == 0:
                return
            self._last_step = step
            self.stream.write(self.line() + '\n')
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()


def _warm_up() -> str:
    """On each worker, before the clock starts: the imports, and the heap kept resident as in
    the live node (nodes/resident_heap.py: a crossing's freed arrays stay mapped for the next
    bag instead of being faulted in again). Returns what was done to the heap."""
    import cp_estimator.commands.replay  # noqa: F401
    from cp_estimator.nodes.resident_heap import keep_heap_resident
    return keep_heap_resident(WORKER_HEAP_RESERVE_MB)


def local_worker_config() -> dict:
    """Dask settings of the local cluster's workers, against distributed's defaults:

    * without the nanny's ``MALLOC_TRIM_THRESHOLD_=65536``: with it glibc hands every freed
      block over 64 kB back to the kernel and the next bag faults it in again, and the warm-up's
      ``keep_heap_resident`` takes it for the user's own setting and leaves it (measured, 60
      two-axle bags on one worker: 2.36 M minor faults and 4.6 s of system time in the tasks,
      against 93 k and 0.3 s for the same bags in one plain process). A user's own
      ``MALLOC_*`` variables are inherited and kept;
    * no statistical profiler (a thread sampling the task's stack every 10 ms, for a
      dashboard this cluster does not start)."""
    import dask
    environ = {k: v for k, v in (dask.config.get('distributed.nanny.pre-spawn-environ', None) or {}).items()
               if k != 'MALLOC_TRIM_THRESHOLD_'}
    return {'distributed.nanny.pre-spawn-environ': environ, 'distributed.worker.profile.enabled': False}


def run_fleet(bags: list[str], values: dict, scheduler: str | None = None,
              workers: int | None = None, progress: Progress | None = None,
              timeout_s: float = 10.0) -> dict:
    """Every bag as a Dask task; {'results': per bag in the given order, 'workers': n,
    'elapsed_s', 'cluster': 'local' | address}."""
    import logging

    import dask
    from distributed import Client, LocalCluster, as_completed
    cluster = None
    start = time.perf_counter()
    if scheduler:
        try:
            client = Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise UsageError(f'--scheduler {scheduler}: cannot connect ({exc})') from None
    else:
        n = workers or os.cpu_count() or 1
        with dask.config.set(local_worker_config()):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        n_workers = len(client.scheduler_info().get('workers', {}))
        # the imports (numpy, scipy, the pipeline) once per worker, before the clock starts
        client.run(_warm_up)
        t_tasks = time.perf_counter()
        futures = client.map(process_bag, bags, values=values, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list = [None] * len(bags)
        for future in as_completed(futures):
            i = index[future.key]
            try:
                res = future.result()
            except Exception as exc:  # noqa: BLE001 - a worker died / could not run it
                res = {'bag': bags[i], 'error': f'task failed ({type(exc).__name__}: {exc})'}
            results[i] = res
            if progress is not None:
                if 'error' in res:
                    progress.message(f"fleet: skipped {res['bag']}: {res['error']}")
                progress.advance(skipped='error' in res)
        tasks_s = time.perf_counter() - t_tasks
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    if progress is not None:
        progress.close()
    return {'results': results, 'workers': n_workers, 'tasks_s': tasks_s,
            'elapsed_s': time.perf_counter() - start,
            'cluster': scheduler or 'local'}


# --- outputs -------------------------------------------------------------------------------

def write_outputs(out: Path, records: list[dict], states: list, final_states: dict,
                  summary: str, events: list | None = None) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with open(out / 'crossings.jsonl', 'w') as f:
        for rec in records:
            f.write(json.dumps(rec) + '\n')
    written.append(str(out / 'crossings.jsonl'))
    with open(out / 'bridge_states.jsonl', 'w') as f:
        for state in states:
            if state is not None:
                f.write(json.dumps(state) + '\n')
    written.append(str(out / 'bridge_states.jsonl'))
    with open(out / 'alarm_events.jsonl', 'w') as f:
        for crossing_events in events or []:
            for event in crossing_events:
                f.write(json.dumps(event) + '\n')
    written.append(str(out / 'alarm_events.jsonl'))
    written += plot_trends(out, records, states)
    (out / 'summary.txt').write_text(summary + '\n')
    written.append(str(out / 'summary.txt'))
    return written


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def plot_trends(out: Path, records: list[dict], states: list) -> list[str]:
    """trend_<bridge>.png (f1 over the date, coloured by temperature, the expected band, the
    alarm) and trend_<bridge>_temperature.png (f1 against temperature with the learned law):
    commands/trend_plots.py."""
    from cp_estimator.commands.trend_plots import plot_trends as plot
    return plot(out, records, states)


def summary_text(bags, results, records, final_states, run, find_problems) -> str:
    read = [r for r in results if 'error' not in r]
    skipped = [r for r in results if 'error' in r]
    lines = [f'fleet: {len(bags)} bags ({len(read)} read, {len(skipped)} skipped), '
             f'{len(records)} crossings ({sum(1 for r in records if r.get("valid"))} valid), '
             f"{run['workers']} workers on {run['cluster']}, {run['elapsed_s']:.1f} s "
             f"({len(bags) / max(run['tasks_s'], 1e-9):.2f} bags/s)"]
    for p in find_problems:
        lines.append(f'  not a bag: {p}')
    for r in skipped:
        lines.append(f"  skipped {r['bag']}: {r['error']}")
    for r in read:
        for p in r.get('problems', []):
            lines.append(f"  damaged data skipped in {r['bag']}: {p}")
    by_bridge = {}
    for rec in records:
        by_bridge.setdefault(rec.get('bridge_id', ''), []).append(rec)
    for bridge, recs in sorted(by_bridge.items()):
        vehicles = sorted({r.get('vehicle_id', '') or '-' for r in recs})
        f = [r['f_cp_hz'] for r in recs if r.get('valid') and _finite(r.get('f_cp_hz'))]
        med = f'median f_cp {sorted(f)[len(f) // 2]:.3f} Hz' if f else 'no valid f_cp'
        lines.append(f'  {bridge}: {len(recs)} crossings, {len(f)} valid, {med}, '
                     f'vehicles {", ".join(vehicles)}')
        s = final_states.get(bridge)
        if s is not None:
            lines.append('    ' + fused_text(s))
    if not final_states:
        lines.append('  no fused bridge states')
    return '\n'.join(lines)


def _rounded(value, digits: int) -> str:
    return f'{value:.{digits}f}' if _finite(value) else 'n/a'


def fused_text(s: dict) -> str:
    """A bridge's last fused state in summary.txt: f1 and its CI to the mHz, the change to
    0.01 % (what the numbers mean; bridge_states.jsonl keeps them in full), the alarm's state
    and the temperature."""
    f1 = (f"fused f1 {_rounded(s.get('f1_hz'), 3)} Hz [{_rounded(s.get('f1_ci_low_hz'), 3)}, "
          f"{_rounded(s.get('f1_ci_high_hz'), 3)}]" if _finite(s.get('f1_hz'))
          else f"no fused f1 ({s.get('reason') or 'unknown'})")
    change = (f"change {s.get('change_pct'):+.2f} %" if _finite(s.get('change_pct'))
              else 'change n/a')
    if s.get('alarm_basis') in ('temperature-normalised', 'seasonal') and _finite(s.get('change_normalised_pct')):
        against = (f"{_rounded(s.get('f1_expected_hz'), 3)} Hz expected at "
                   f"{_rounded(s.get('temperature_window_c'), 1)} degC" if s['alarm_basis'] != 'seasonal'
                   else f"the seasonal baseline {_rounded(s.get('f1_expected_hz'), 3)} Hz")
        change += f" raw, {s['change_normalised_pct']:+.2f} % against {against}"
    alarm = f"alarm {s.get('alarm')}"
    if s.get('alarm_state'):
        alarm += f" ({s['alarm_state']}, test {s.get('alarm_test')})"
    temperature = (f"{s['temperature_c']:.1f} degC ({s.get('temperature_source')})"
                   if _finite(s.get('temperature_c')) else 'no temperature')
    if s.get('temperature_compensation') == 'not temperature-compensated':
        temperature += (', not temperature-compensated (the seasonal baseline '
                        + ('spans a year)' if s.get('baseline_spans_seasons') else 'does not span a year yet)'))
    return f'{f1}, {change}, {alarm}, {temperature}'


# --- command line --------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f'fleet: error: {message} (see fleet --help)\n')
        raise SystemExit(2)


def build_parser():
    ap = _Parser(
        prog='ros2 run cp_estimator fleet',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Reprocess a bag archive on Dask: every bag replayed (the live estimator\'s '
                    'segmentation and pipeline, as `replay BAG`) as one task, the crossings of '
                    'all bags and vehicles in time order, then the fused per-bridge states.',
        epilog=USAGE_EPILOG)
    ap.add_argument('paths', nargs='+', metavar='PATH',
                    help='a bag (directory with metadata.yaml, or a .mcap file) or a folder '
                         'searched recursively for bags')
    ap.add_argument('--json', action='store_true',
                    help='JSON lines on stdout ("kind": "crossing" / "bridge_state")')
    ap.add_argument('--out', metavar='DIR', help='write crossings.jsonl, bridge_states.jsonl, '
                    'alarm_events.jsonl, trend_<bridge>.png, summary.txt and network.csv / '
                    'network.txt into DIR')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='run on an existing Dask cluster (e.g. tcp://10.0.0.5:8786) instead of '
                         'a local one; the workers need the workspace and the bag paths')
    ap.add_argument('--workers', type=int, metavar='N',
                    help='local cluster: worker processes (default: one per core)')
    ap.add_argument('--params-file', metavar='YAML',
                    help="the estimator's params YAML (config/estimator.yaml format), as replay")
    ap.add_argument('-p', '--param', action='append', metavar='NAME=VALUE',
                    help='override one estimator parameter, as replay, e.g. -p bridges.lengths_m=[15.0]')
    return ap


def estimator_values(params_file, overrides) -> dict:
    """The estimator parameter values of replay's --params-file / -p (validated)."""
    from cp_estimator.estimator_config import NODE_PARAMS, build_configs, load_params_file
    from cp_estimator.commands.replay import UsageError as ReplayUsageError
    from cp_estimator.commands.replay import _parse_overrides
    try:
        values = load_params_file(params_file) if params_file else {}
        values = {k: v for k, v in values.items() if k not in NODE_PARAMS}
        values.update(_parse_overrides(overrides))
        build_configs(values)
    except (ValueError, ReplayUsageError, OSError) as exc:
        raise UsageError(str(exc)) from None
    return values


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        from rclpy.utilities import remove_ros_args
        argv = remove_ros_args(['fleet'] + argv)[1:]
    except ImportError:
        pass
    except Exception as exc:  # noqa: BLE001 - rcl refuses a malformed --ros-args part
        print(f'fleet: error: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 2
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        if args.workers is not None and args.workers < 1:
            raise UsageError(f'--workers {args.workers}: must be >= 1')
        if args.workers is not None and args.scheduler:
            raise UsageError('--workers is for the local cluster; with --scheduler the '
                             'cluster has its own workers')
        values = estimator_values(args.params_file, args.param)
        out = Path(args.out).expanduser() if args.out else None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            if not os.access(out, os.W_OK):
                raise UsageError(f'--out {out}: directory is not writable')
    except (UsageError, OSError) as exc:
        print(f'fleet: error: {exc}', file=sys.stderr)
        return 2
    bags, find_problems = find_bags(args.paths)
    for p in find_problems:
        print(f'fleet: skipped {p}', file=sys.stderr)
    if not bags:
        print('fleet: error: no bag found in ' + ', '.join(args.paths), file=sys.stderr)
        return 1
    progress = Progress(len(bags))
    try:
        run = run_fleet([os.path.abspath(b) for b in bags], values, args.scheduler,
                        args.workers, progress)
    except UsageError as exc:
        print(f'fleet: error: {exc}', file=sys.stderr)
        return 2
    results = run['results']
    for res, shown in zip(results, bags):   # report the paths as the user gave them
        res['bag'] = shown
    records, evidence = time_ordered(results, with_evidence=True)
    from cp_estimator.estimator_config import build_configs
    config = build_configs(values)
    events = []
    states, final_states = fuse(records, evidence, config, events)
    from cp_estimator.crossing.analysis import event_text, report_line
    from cp_msgs_py.report import CrossingReport
    for rec, state, crossing_events in zip(records, states, events):
        if args.json:
            print(json.dumps(rec))
            if state is not None:
                print(json.dumps(state))
            for event in crossing_events:
                print(json.dumps(event))
        else:
            fields = {k: v for k, v in rec.items() if k not in ('kind', 'bag')}
            fields = {k: (math.nan if v is None else v) for k, v in fields.items()}
            print(f"{report_line(CrossingReport.from_dict(fields))}  [{rec['bag']}]")
            for event in crossing_events:
                ev = {**event, 'evidence': {k: (math.nan if v is None else v)
                                            for k, v in event['evidence'].items()}}
                print('  ' + event_text(ev))
    sys.stdout.flush()
    summary = summary_text(bags, results, records, final_states, run, find_problems)
    table = network.network_rows(records, final_states, network.spans_of(config, values),
                                 network.registry_bridges(config, values))
    if out is not None:
        write_outputs(out, records, states, final_states, summary, events)
        (out / 'network.csv').write_text(network.network_csv(table))
        (out / 'network.txt').write_text(network.network_text(table) + '\n')
        print(f'fleet: results written to {out}', file=sys.stderr)
    print(summary.splitlines()[0], file=sys.stderr)
    print(network.network_text(table), file=sys.stderr if args.json else sys.stdout)
    return 0 if any('error' not in r for r in results) else 1


if __name__ == '__main__':
    sys.exit(main())
