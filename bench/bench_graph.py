#!/usr/bin/env python3
"""Graph benchmark: bridge_pass -> estimator + recorder, as the product runs them.

    python bench/bench_graph.py [--quick] [--runs N] [--ablations] [--workdir DIR]

Run inside the sourced environment (``source .venv/bin/activate && source
ros2_ws/install/setup.bash``). Every run starts, on a fresh random ROS_DOMAIN_ID (1..200,
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), a probe subscriber, ``ros2 run cp_estimator
estimator``, ``ros2 run cp_estimator recorder`` and ``ros2 run cp_sim bridge_pass`` for one
crossing of the 15 m bridge, and measures:

* messages published (bridge_pass's JSON summary) vs received by the estimator (its
  ``{"node": "estimator", "received": ...}`` exit line) and written by the recorder (its
  JSON counts): 1 m/s crossing at real-time factor 1, ``--runs`` times;
* the highest lossless real-time factor (1, 2, 3, 4, 6, 8; a shorter 1.5 m/s pass, still
  > 2.5 x the 8000-sample reader history per IMU topic so a slow reader does lose);
* exit-to-report latency, in wall time (the first crossing of each run; and of every
  crossing of one ``--steady-passes`` run, 4 crossings by default: a long-running node): from the moment bridge_pass *published* the first
  /vehicle/position with x >= L (the DDS source timestamp of that message, as seen by the
  probe) to the probe's callback on /cp/crossing_report; also from the probe's *reception*
  of that position message (the two differ by the DDS delivery time of one message);
* the CPU share (cores) of the estimator and of the recorder while bridge_pass publishes
  (``/proc/<pid>/stat`` utime+stime sampled every 0.1 s, over the window between the
  probe's first and last position message; ``ros2 run`` execs, so the pid is the node);
* replay throughput of the bag recorded at real-time factor 1 (``replay_bag`` in-process
  and ``ros2 run cp_estimator replay BAG --json`` as a fresh process, the median of 3), x real time.

``--ablations`` adds the design-choice comparisons (estimator with rclpy's
SingleThreadedExecutor instead of the EventsExecutor; with deserialised messages instead
of raw CDR; a shallow 100-sample KEEP_LAST history instead of 8000; bridge_pass publishing
every 1 ms / 20 ms instead of batches every 5 ms; the estimator with glibc's malloc defaults,
``heap_reserve_mb:=0``). The variants run the same node code with one thing patched in the
process (see VARIANT_BOOT) or one parameter changed, nothing in the tree changes.

Prints one JSON document (``headline`` first). Every process is started in its own
process group and killed with it in ``finally``.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BRIDGE_LENGTH_M = 15.0
STREAMS = ('/vehicle/body/imu', '/vehicle/axle/imu', '/vehicle/position')
CLK_TCK = os.sysconf('SC_CLK_TCK')

# --- the probe: position + report reception times --------------------------------------
PROBE = r'''
import json, signal, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from geometry_msgs.msg import PointStamped
from diagnostic_msgs.msg import DiagnosticArray
from cp_msgs_py import qos, topics
from cp_msgs_py.position import parse_position_cdr

L, timeout = float(sys.argv[1]), float(sys.argv[2])
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *a: stop.append(1))
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
node = rclpy.create_node('graph_probe')
st = {'n_position': 0, 'first_position_mono': None, 'last_position_mono': None,
      'exits': [], 'reports': []}
inside = [False]

def on_position(raw, info):
    mono, wall = time.monotonic(), time.time_ns()
    p = parse_position_cdr(raw)
    st['n_position'] += 1
    if st['first_position_mono'] is None:
        st['first_position_mono'] = mono
    st['last_position_mono'] = mono
    if 0.0 <= p.x_m < L:
        inside[0] = True
    elif p.x_m >= L and inside[0]:
        inside[0] = False
        st['exits'].append({'stamp_ns': p.stamp_ns, 'x_m': p.x_m, 'rx_mono': mono,
                            'cb_wall_ns': wall, 'rx_wall_ns': info['received_timestamp'],
                            'src_wall_ns': info['source_timestamp']})

def on_report(raw, info):
    r = {'rx_mono': time.monotonic(), 'cb_wall_ns': time.time_ns(),
         'rx_wall_ns': info['received_timestamp'], 'src_wall_ns': info['source_timestamp']}
    st['reports'].append(r)
    print(json.dumps({'event': 'report', **r}), flush=True)

node.create_subscription(PointStamped, topics.POSITION_TOPIC, on_position,
                         qos.position_qos(), raw=True)
node.create_subscription(DiagnosticArray, topics.CROSSING_REPORT_TOPIC, on_report,
                         qos.results_qos(), raw=True)
ex = SingleThreadedExecutor()
ex.add_node(node)
print(json.dumps({'event': 'ready'}), flush=True)
t0 = time.monotonic()
while not stop and time.monotonic() - t0 < timeout:
    ex.spin_once(timeout_sec=0.05)
print(json.dumps({'event': 'done', **st}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''

# --- variants for the ablations: patch one thing, then run the node's main() -------------
VARIANT_BOOT = r'''
import os, sys
depth = os.environ.get('CP_BENCH_IMU_DEPTH')
if depth:
    from cp_msgs_py import qos
    qos.IMU_DEPTH = int(depth)
    qos.PROFILE_SPECS['imu']['depth'] = int(depth)
module = sys.argv.pop(1)
if module == 'cp_estimator.nodes.estimator':
    import cp_estimator.nodes.estimator as m
    if os.environ.get('CP_BENCH_EXECUTOR') == 'single':
        from rclpy.executors import SingleThreadedExecutor
        m.make_executor = lambda: SingleThreadedExecutor()
    if os.environ.get('CP_BENCH_DESERIALISE') == '1':
        from rclpy.node import Node
        from cp_msgs_py.imu import imu_stamp_z
        from cp_msgs_py.position import parse_position
        orig = Node.create_subscription
        def create_subscription(self, *a, **k):
            k['raw'] = False
            return orig(self, *a, **k)
        Node.create_subscription = create_subscription
        m.imu_stamp_z_cdr = imu_stamp_z
        m.parse_position_cdr = parse_position
else:
    import importlib
    m = importlib.import_module(module)
sys.argv[0] = module
sys.exit(m.main())
'''


def fresh_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    for k in ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY', 'CP_BENCH_IMU_DEPTH',
              'CP_BENCH_EXECUTOR', 'CP_BENCH_DESERIALISE'):
        env.pop(k, None)
    return env


class Proc:
    """A process in its own session/process group, output to files."""

    def __init__(self, argv, env, workdir, name):
        self.name = name
        self.out_path = os.path.join(workdir, f'{name}.stdout')
        self.err_path = os.path.join(workdir, f'{name}.stderr')
        self._out, self._err = open(self.out_path, 'w'), open(self.err_path, 'w')
        self.p = subprocess.Popen(argv, env=env, stdout=self._out, stderr=self._err,
                                  stdin=subprocess.DEVNULL, cwd=workdir,
                                  start_new_session=True)
        self.pid = self.p.pid

    def read(self, err=False) -> str:
        with open(self.err_path if err else self.out_path) as f:
            return f.read()

    def json_lines(self) -> list:
        out = []
        for line in self.read().splitlines():
            line = line.strip()
            if line.startswith('{'):
                try:
                    out.append(json.loads(line))
                except ValueError:
                    pass
        return out

    def wait_for(self, predicate, timeout) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate(self):
                return True
            if self.p.poll() is not None:
                return predicate(self)
            time.sleep(0.05)
        return False

    def stop(self, grace: float = 5.0) -> None:
        """SIGINT to the group, then SIGKILL the group."""
        try:
            if self.p.poll() is None:
                try:
                    os.killpg(self.pid, signal.SIGINT)
                    self.p.wait(timeout=grace)
                except subprocess.TimeoutExpired:
                    pass
            try:  # whatever is left of the group (also after the leader exited)
                os.killpg(self.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                self.p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                pass
        finally:
            self._out.close()
            self._err.close()


def cpu_ticks(pid: int):
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return None


class CpuSampler(threading.Thread):
    """(monotonic, {name: ticks}) every period for the given pids."""

    def __init__(self, pids: dict, period=0.1):
        super().__init__(daemon=True)
        self.pids, self.period, self.samples = pids, period, []
        self._halt = threading.Event()

    def run(self):
        while not self._halt.is_set():
            self.samples.append((time.monotonic(),
                                 {n: cpu_ticks(p) for n, p in self.pids.items()}))
            self._halt.wait(self.period)

    def stop(self):
        self._halt.set()
        self.join()

    def share(self, name, t0, t1):
        """Cores used by `name` between the samples bracketing [t0, t1]."""
        s = [(t, v[name]) for t, v in self.samples if v.get(name) is not None]
        inside = [x for x in s if t0 <= x[0] <= t1]
        if len(inside) < 2:
            return None
        (ta, ca), (tb, cb) = inside[0], inside[-1]
        return round((cb - ca) / CLK_TCK / (tb - ta), 3)

    def total_s(self, name):
        vals = [v[name] for _, v in self.samples if v.get(name) is not None]
        return round(vals[-1] / CLK_TCK, 2) if vals else None


def node_cmd(package, executable, module, variant: bool, *args):
    if variant:
        return [sys.executable, '-c', VARIANT_BOOT, module, *args]
    return ['ros2', 'run', package, executable, *args]


def graph_run(workdir, tag, rtf=1.0, speed=1.0, approach=0.5, runout=1.0, recorder=True,
              est_env=None, sim_env=None, all_env=None, sim_params=(), est_params=(),
              recorder_script=None, passes=1) -> dict:
    """``passes`` crossings (one by default) through the whole graph; returns counts,
    losses, latency (the first crossing's; every crossing's in latency_per_crossing_ms), CPU."""
    domain = random.SystemRandom().randint(1, 200)
    env = fresh_env(domain)
    env.update(all_env or {})
    rundir = os.path.join(workdir, tag)
    os.makedirs(rundir, exist_ok=True)
    track_s = (approach + BRIDGE_LENGTH_M + runout) / speed
    budget = 60.0 + passes * (track_s / rtf + 5.0)
    procs = {}
    sampler = None
    result = {'tag': tag, 'real_time_factor': rtf, 'speed_mps': speed, 'domain_id': domain}
    try:
        procs['probe'] = Proc([sys.executable, '-c', PROBE, str(BRIDGE_LENGTH_M),
                               str(budget + 30)], env, rundir, 'probe')
        report_jsonl = os.path.join(rundir, 'reports.jsonl')
        variant = bool(est_env) or bool(all_env)
        procs['estimator'] = Proc(
            node_cmd('cp_estimator', 'estimator', 'cp_estimator.nodes.estimator', variant,
                     '--ros-args', '-p', f'report_jsonl:={report_jsonl}', *est_params),
            {**env, **(est_env or {})}, rundir, 'estimator')
        if recorder:
            rec_args = ('--ros-args', '-p', f'output_dir:={rundir}', '-p', 'bag_name:=bag')
            procs['recorder'] = Proc(
                [sys.executable, recorder_script, *rec_args] if recorder_script else
                node_cmd('cp_estimator', 'recorder', 'cp_estimator.nodes.recorder',
                         bool(all_env), *rec_args), env, rundir, 'recorder')
        sampler = CpuSampler({n: procs[n].pid for n in ('estimator', 'recorder')
                              if n in procs})
        sampler.start()
        procs['probe'].wait_for(lambda p: '"ready"' in p.read(), 30)
        speeds = ','.join([str(float(speed))] * passes)
        params = ['-p', f'speeds_mps:=[{speeds}]', '-p', f'real_time_factor:={float(rtf)}',
                  '-p', f'approach_m:={float(approach)}', '-p', f'runout_m:={float(runout)}',
                  '-p', f'min_subscribers:={2 if recorder else 1}',
                  '-p', 'wait_for_subscribers_s:=60.0', *sim_params]
        procs['sim'] = Proc(node_cmd('cp_sim', 'bridge_pass', 'cp_sim.bridge_pass.node',
                                     bool(all_env), '--ros-args', *params),
                            {**env, **(sim_env or {})}, rundir, 'sim')
        try:
            rc_sim = procs['sim'].p.wait(timeout=budget)
        except subprocess.TimeoutExpired:
            rc_sim = None
        t_sim_end = time.monotonic()
        # the report comes ~runout/speed after the exit, i.e. before the sim's end
        procs['probe'].wait_for(lambda p: '"report"' in p.read(), 10)
        # let the nodes take what DDS has delivered (a backlog at high factors)
        time.sleep(max(0.0, 1.5 - (time.monotonic() - t_sim_end)))
        sampler.stop()
        # a node that is gone before we stop it was shut down by something else (an
        # exception, or a signal from outside this bench): say so in the result
        result['exited_early'] = {n: procs[n].p.poll() for n in ('estimator', 'recorder')
                                  if n in procs and procs[n].p.poll() is not None}
        for name in ('estimator', 'recorder', 'probe'):
            if name in procs:
                procs[name].stop(grace=20.0)
        sim_json = [j for j in procs['sim'].json_lines() if 'published' in j]
        if rc_sim != 0 or not sim_json:
            result['error'] = (f'bridge_pass rc={rc_sim}: '
                               + procs['sim'].read(err=True)[-800:])
            return result
        sent = sim_json[-1]
        published = {t: sent['published'][t] for t in STREAMS}
        est = [j for j in procs['estimator'].json_lines() if j.get('node') == 'estimator']
        est_received = est[-1]['received'] if est else None
        key = {'/vehicle/body/imu': 'body', '/vehicle/axle/imu': 'axle',
               '/vehicle/position': 'position'}
        result['published'] = published
        result['estimator_received'] = ({t: est_received[key[t]] for t in STREAMS}
                                        if est_received else None)
        result['estimator_lost'] = ({t: published[t] - est_received[key[t]] for t in STREAMS}
                                    if est_received else 'no exit line')
        result['estimator_reports'] = est_received.get('reports') if est_received else None
        # the estimator's own share of the latency: cut (segmenter) and analysis, per crossing
        result['estimator_processing_ms'] = est[-1].get('processing_ms') if est else None
        if recorder:
            rec = [j for j in procs['recorder'].json_lines() if 'counts' in j]
            rec_counts = rec[-1]['counts'] if rec else None
            result['recorder_written'] = ({t: rec_counts.get(t, 0) for t in STREAMS}
                                          if rec_counts else None)
            result['recorder_lost'] = ({t: published[t] - rec_counts.get(t, 0)
                                        for t in STREAMS} if rec_counts else 'no JSON line')
            result['bag'] = rec[-1]['bag'] if rec else None
        result['lossless'] = (isinstance(result['estimator_lost'], dict)
                              and not any(result['estimator_lost'].values())
                              and (not recorder or (isinstance(result['recorder_lost'], dict)
                                                    and not any(result['recorder_lost'].values()))))
        p = sent['passes'][0]
        result['sim'] = {'n_samples': p['n_samples'], 'publish_wall_s': p['wall_s'],
                         'achieved_factor': round(p['n_samples'] / 2000.0 / p['wall_s'], 2),
                         'max_lag_s': sent.get('max_lag_s'), 'all_acked': sent['all_acked'],
                         'cpu_share': round(p['cpu_s'] / p['wall_s'], 3)}
        probe = [j for j in procs['probe'].json_lines() if j.get('event') == 'done']
        if probe:
            pr = probe[-1]
            # the first report received after the first exit (a report before it would be
            # a crossing cut short, e.g. by lost position messages: counted, not timed)
            ex = pr['exits'][0] if pr['exits'] else None
            after = [r for r in pr['reports'] if ex and r['rx_mono'] >= ex['rx_mono']]
            result['reports_before_exit'] = len(pr['reports']) - len(after)
            if ex and after:
                rep = after[0]
                result['latency_ms'] = {
                    # headline: exit position published -> report in the probe's callback
                    'from_publish': round((rep['cb_wall_ns'] - ex['src_wall_ns']) / 1e6, 1),
                    'from_probe_reception': round((rep['rx_mono'] - ex['rx_mono']) * 1e3, 1),
                    # exit position published -> estimator published the report
                    'to_report_publish': round((rep['src_wall_ns'] - ex['src_wall_ns']) / 1e6, 1),
                    'position_delivery': round((ex['cb_wall_ns'] - ex['src_wall_ns']) / 1e6, 1),
                }
            # every crossing: its exit to the first report after it (before the next exit)
            per = []
            for i, e in enumerate(pr['exits']):
                until = pr['exits'][i + 1]['rx_mono'] if i + 1 < len(pr['exits']) else float('inf')
                reps = [r for r in pr['reports'] if e['rx_mono'] <= r['rx_mono'] < until]
                per.append(round((reps[0]['cb_wall_ns'] - e['src_wall_ns']) / 1e6, 1) if reps else None)
            result['latency_per_crossing_ms'] = per
            t0, t1 = pr['first_position_mono'], pr['last_position_mono']
            if t0 and t1:
                result['cpu_share_while_publishing'] = {
                    n: sampler.share(n, t0, t1) for n in sampler.pids}
                result['cpu_window_s'] = round(t1 - t0, 2)
        result['cpu_total_s'] = {n: sampler.total_s(n) for n in sampler.pids}
        return result
    finally:
        for proc in procs.values():
            try:
                proc.stop(grace=3.0)
            except Exception:  # noqa: BLE001 - keep stopping the others
                pass
        if sampler is not None and sampler.is_alive():
            sampler.stop()


def progress(r):
    keys = ('tag', 'real_time_factor', 'lossless', 'estimator_lost', 'recorder_lost',
            'latency_ms', 'estimator_processing_ms', 'cpu_share_while_publishing', 'exited_early', 'error')
    print(json.dumps({'progress': {k: r.get(k) for k in keys if k in r}}), file=sys.stderr,
          flush=True)


def spread(values):
    v = [x for x in values if x is not None]
    if not v:
        return None
    return {'min': min(v), 'median': round(statistics.median(v), 3), 'max': max(v),
            'n': len(v)}


def replay_throughput(bag, sim_s, repeats=3) -> dict:
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.commands.replay import replay_bag
    config = build_configs({})
    walls, f_cp = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        results, info = replay_bag(bag, config)
        walls.append(time.perf_counter() - t0)
        if results:
            f_cp = results[0][0].f_cp_hz
    # as a user runs it, a fresh process each time; the median of `repeats`: one process's
    # start-up swings by +-30 % on this shared machine
    proc_walls, rcs = [], []
    for _ in range(repeats):
        t0 = time.monotonic()
        cp = subprocess.run(['ros2', 'run', 'cp_estimator', 'replay', bag, '--json'],
                            capture_output=True, text=True, timeout=300,
                            start_new_session=True)
        proc_walls.append(time.monotonic() - t0)
        rcs.append(cp.returncode)
    proc_wall = statistics.median(proc_walls)
    return {'bag_sim_s': sim_s, 'in_process_wall_s': [round(w, 3) for w in walls],
            'in_process_x_realtime': spread([round(sim_s / w, 1) for w in walls]),
            'process_wall_s': [round(w, 3) for w in proc_walls],
            'process_x_realtime': round(sim_s / proc_wall, 1),
            'process_x_realtime_spread': spread([round(sim_s / w, 1) for w in proc_walls]),
            'process_rc': max(rcs, key=abs),
            'f_cp_hz': f_cp, 'counts': info['counts']}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=2, help='runs at real-time factor 1 (>= 2)')
    ap.add_argument('--sweep-runs', type=int, default=1, help='repetitions of the RTF sweep')
    ap.add_argument('--factors', default='1,2,3,4,6,8')
    ap.add_argument('--quick', action='store_true', help='shorter passes')
    ap.add_argument('--steady-passes', type=int, default=4,
                    help='crossings in the one steady-state run (latency of crossings 2..N)')
    ap.add_argument('--ablations', action='store_true', help='design-choice comparisons')
    ap.add_argument('--only-ablations', action='store_true')
    ap.add_argument('--workdir', default=None)
    ap.add_argument('--keep', action='store_true', help='keep the work directory')
    ap.add_argument('--recorder-script', default=None,
                    help='run this recorder_node.py file instead of `ros2 run cp_estimator '
                         'recorder` (A/B of a recorder change)')
    a = ap.parse_args(argv)

    def on_term(signum, _frame):  # run the finally blocks (they stop every process group)
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    workdir = a.workdir or tempfile.mkdtemp(prefix='bench_graph_')
    t_start = time.monotonic()
    out = {'bench': 'graph', 'cpu_count': os.cpu_count(),
           'load_avg_at_start': [round(x, 2) for x in os.getloadavg()]}
    try:
        if not a.only_ablations:
            rt1 = []
            for i in range(a.runs):
                r = graph_run(workdir, f'rtf1_run{i}', rtf=1.0, speed=1.0,
                              approach=0.5, runout=1.0 if not a.quick else 0.5,
                              recorder_script=a.recorder_script)
                progress(r)
                rt1.append(r)
            out['rtf1'] = rt1
            # a long-running node: several crossings in one run (the first one of a process
            # is the slowest: cold caches, first calls)
            r = graph_run(workdir, 'steady', rtf=1.0, speed=1.0, approach=0.5, runout=1.0,
                          recorder_script=a.recorder_script, passes=a.steady_passes)
            progress(r)
            out['steady'] = {'passes': a.steady_passes,
                             **{k: r.get(k) for k in ('lossless', 'latency_per_crossing_ms',
                                                      'estimator_processing_ms', 'error')}}
            sweep_speed = 3.0 if a.quick else 1.5
            factors = [float(x) for x in a.factors.split(',')]
            sweeps = []
            for k in range(a.sweep_runs):
                runs, best = [], None
                for rtf in factors:
                    r = graph_run(workdir, f'sweep{k}_rtf{rtf:g}', rtf=rtf, speed=sweep_speed,
                                  approach=0.5, runout=1.0,
                                  recorder_script=a.recorder_script)
                    progress(r)
                    runs.append(r)
                    if r.get('lossless'):
                        best = rtf
                    else:
                        break  # first loss
                sweeps.append({'highest_lossless_rtf': best, 'runs': runs, 'achieved': {
                    f"{r['real_time_factor']:g}": (r.get('sim') or {}).get('achieved_factor')
                    for r in runs}})
            out['sweep'] = {'speed_mps': sweep_speed, 'factors': factors, 'sweeps': sweeps}
            bags = [r['bag'] for r in rt1 if r.get('bag') and r.get('lossless')] or \
                   [r['bag'] for r in rt1 if r.get('bag')]
            if bags:
                sim_s = rt1[0]['sim']['n_samples'] / 2000.0
                out['replay'] = replay_throughput(bags[0], sim_s)
                live = os.path.join(os.path.dirname(bags[0]), 'reports.jsonl')
                if os.path.exists(live):
                    with open(live) as f:
                        lines = [r for r in map(json.loads, filter(str.strip, f)) if r.get('kind') != 'bridge_state']
                    out['replay']['live_f_cp_hz'] = lines[0].get('f_cp_hz') if lines else None
        if a.ablations or a.only_ablations:
            out['ablations'] = ablations(workdir, a.runs)
        out['headline'] = headline(out)
        out['wall_s'] = round(time.monotonic() - t_start, 1)
    finally:
        if not a.keep and not a.workdir:
            shutil.rmtree(workdir, ignore_errors=True)
    doc = {'headline': out.pop('headline'), **out}
    print(json.dumps(doc, indent=1))
    return 0


def ablations(workdir, runs) -> dict:
    """Each variant at the RTF-1 crossing (and the executor/raw ones at RTF 4 as well)."""
    variants = {
        'estimator_single_threaded_executor': dict(est_env={'CP_BENCH_EXECUTOR': 'single'}),
        'estimator_deserialised_single_threaded': dict(
            est_env={'CP_BENCH_EXECUTOR': 'single', 'CP_BENCH_DESERIALISE': '1'}),
        'estimator_deserialised_events': dict(est_env={'CP_BENCH_DESERIALISE': '1'}),
        'imu_history_100': dict(all_env={'CP_BENCH_IMU_DEPTH': '100'}),
        'sim_batch_period_1ms': dict(sim_params=('-p', 'batch_period_s:=0.001')),
        'sim_batch_period_20ms': dict(sim_params=('-p', 'batch_period_s:=0.02')),
        # glibc's malloc defaults: the analysis page-faults on memory freed since the last one
        'heap_glibc_defaults': dict(est_params=('-p', 'heap_reserve_mb:=0')),
    }
    out = {}
    for name, kw in variants.items():
        rs = []
        for i in range(runs):
            r = graph_run(workdir, f'abl_{name}_{i}', rtf=1.0, speed=1.0, approach=0.5,
                          runout=1.0, **kw)
            progress(r)
            rs.append(r)
        entry = {'rtf1': [_brief(r) for r in rs]}
        if name.startswith('estimator_'):
            r = graph_run(workdir, f'abl_{name}_rtf4', rtf=4.0, speed=1.5, approach=0.5,
                          runout=1.0, **kw)
            progress(r)
            entry['rtf4'] = _brief(r)
        out[name] = entry
    return out


def _brief(r):
    keys = ('real_time_factor', 'lossless', 'estimator_lost', 'recorder_lost', 'latency_ms',
            'estimator_processing_ms', 'cpu_share_while_publishing', 'sim', 'error')
    return {k: r[k] for k in keys if k in r}


def headline(out) -> dict:
    h = {}
    rt1 = out.get('rtf1') or []
    if rt1:
        h['rtf1_runs'] = len(rt1)
        h['rtf1_published_per_run'] = [r.get('published') for r in rt1]
        h['rtf1_estimator_lost_per_run'] = [r.get('estimator_lost') for r in rt1]
        h['rtf1_recorder_lost_per_run'] = [r.get('recorder_lost') for r in rt1]
        h['rtf1_zero_lost_every_run'] = all(r.get('lossless') for r in rt1)
        h['exit_to_report_latency_ms'] = spread(
            [r.get('latency_ms', {}).get('from_publish') for r in rt1])
        h['exit_to_report_latency_from_probe_rx_ms'] = spread(
            [r.get('latency_ms', {}).get('from_probe_reception') for r in rt1])
        for n in ('estimator', 'recorder'):
            h[f'{n}_cpu_share_rtf1'] = spread(
                [(r.get('cpu_share_while_publishing') or {}).get(n) for r in rt1])
        h['sim_cpu_share_rtf1'] = spread([r.get('sim', {}).get('cpu_share') for r in rt1])
    if 'sweep' in out:
        h['highest_lossless_rtf'] = [s['highest_lossless_rtf'] for s in out['sweep']['sweeps']]
        h['sweep_achieved_factor'] = [s['achieved'] for s in out['sweep']['sweeps']]
        h['sweep_first_loss'] = [
            {k: r.get(k) for k in ('real_time_factor', 'estimator_lost', 'recorder_lost')}
            for s in out['sweep']['sweeps'] for r in s['runs'] if not r.get('lossless')]
        h['sweep_latency_ms'] = {
            f"{r['real_time_factor']:g}": r.get('latency_ms', {}).get('from_publish')
            for s in out['sweep']['sweeps'][:1] for r in s['runs']}
    if 'steady' in out:
        st = out['steady']
        later = [v for v in (st.get('latency_per_crossing_ms') or [])[1:] if v is not None]
        h['steady_latency_ms'] = {'passes': st.get('passes'), 'lossless': st.get('lossless'),
                                  'per_crossing': st.get('latency_per_crossing_ms'),
                                  'after_the_first': spread(later),
                                  'estimator_processing_ms': st.get('estimator_processing_ms')}
    if 'replay' in out:
        h['replay_x_realtime_in_process'] = out['replay']['in_process_x_realtime']
        h['replay_x_realtime_process'] = out['replay']['process_x_realtime']
    h['targets'] = {'rtf1_lost': 0, 'highest_lossless_rtf': '>= 3',
                    'exit_to_report_latency_ms': '<= 100', 'replay_x_realtime': '>= 100'}
    return h


if __name__ == '__main__':
    sys.exit(main())
