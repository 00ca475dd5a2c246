#!/usr/bin/env python3
"""Fleet load benchmark: N vehicles at 2 kHz each, at real time, through one estimator and one
recorder (JSON on stdout).

    python bench/bench_vehicles.py [--quick] [--counts 1,2,3,4] [--max-n 6] [--workdir DIR]

Run inside the sourced environment (.venv + ros2_ws/install/setup.bash). For each vehicle
count N, on a fresh random ROS_DOMAIN_ID (LOCALHOST discovery): ``ros2 run cp_estimator
recorder`` and ``ros2 run cp_estimator estimator`` (discovering vehicles), then N
``ros2 run cp_sim bridge_pass --ros-args -r __ns:=/vN`` started together, each one 1 m/s
crossing of the 15 m bridge (smooth road, 0.5 m approach, 1 m run-out: 16.5 s, 33 001 samples
per IMU) at real_time_factor 1, waiting for 2 subscribers (estimator + recorder) per topic.
Measured per N:

* messages lost per vehicle at the estimator (published - the estimator's exit line
  ``received.by_vehicle``) and at the recorder (published - its per-topic counts), per stream;
* crossings reported per vehicle (valid, f_cp) - one each is expected;
* CPU (cores) of the estimator and the recorder while the vehicles publish (``/proc/PID/stat``
  utime+stime sampled every 0.1 s, over the union of the bridge_pass publishing windows; a
  window = the pass's wall_s before the wall stamp of its "pass 1 published" log line;
  ``ros2 run`` execs, so the pid is the node), and of each bridge_pass (its own pass
  cpu_s / wall_s); cores per vehicle = (estimator + recorder + all bridge_pass) / N;
* whether the simulators kept real time (achieved factor, max lag) and how much their
  publishing windows overlapped (intersection / union).

Default counts: 1, 2, 3, 4, then 5 and 6 while the previous count was lossless (``--max-n``);
``--quick``: 1, 2, 4. ``highest_lossless_vehicles`` = the highest N with every count lossless
up to it. Machine load (loadavg) is printed with each N: the dev machine is shared.

Measured on the 2-core dev machine (2026-12-15, shared, loadavg 4-12), two full sweeps:
every N = 1..6 lossless at both nodes, one valid crossing per vehicle (f_cp 5.670 Hz, FE f1
5.659), simulators at 1.00x real time (max lag <= 0.16 s). CPU while publishing, cores:

    N   estimator    recorder     bridge_pass (sum)   total        per vehicle
    1   0.115-0.117  0.099-0.115  0.10-0.14           0.32-0.37    0.32-0.37
    2   0.21-0.22    0.14-0.15    0.21-0.24           0.57-0.59    0.29
    4   0.36-0.43    0.22-0.24    0.39-0.42           0.96-1.08    0.24-0.27
    6   0.46-0.54    0.30-0.35    0.57-0.62           1.34-1.51    0.22-0.25

i.e. ~0.08-0.11 core per vehicle in the estimator, ~0.05-0.06 in the recorder, ~0.1 per bridge_pass.
N = 7 and 8 (``--counts 7,8``) were NOT lossless (7: 3 % lost once at loadavg 12, 36 % once
at loadavg 4-10; 8: ~40-50 % at both nodes, every crossing then reported invalid with its
missing samples, none with a wrong f_cp). The cause is CPU, not the nodes' throughput: with
N + 2 processes (+ the other users') on 2 cores the demand passes what is free, the
simulators fall behind real time (0.6-0.8x, lag 3-11 s) and catch up in bursts, and under
fair-share scheduling (each process its own autogroup) the single estimator and recorder
get ~0.2 core each - less than at N = 6 - where they need ~0.7 and ~0.4: their 4 s KEEP_LAST
IMU histories overflow (gaps of 0.6-3 s). The simulators' own CPU doubles then (~0.2 each:
reliable repair traffic to readers behind). ``--sim-nice 10`` (simulators deprioritised)
cut the loss at N = 8 about 3x but not to zero while others loaded the machine.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_graph import CLK_TCK, Proc, cpu_ticks, fresh_env  # noqa: E402

SPEED_MPS, APPROACH_M, RUNOUT_M = 1.0, 0.5, 1.0
STREAMS = {'vehicle/body/imu': 'body', 'vehicle/axle/imu': 'axle', 'vehicle/position': 'position'}
PUBLISHED_LINE = re.compile(r'\[(\d+\.\d+)\] \[[^\]]*\]: pass 1 published in ([0-9.]+) s')


class WallCpuSampler(threading.Thread):
    """(wall time, {name: ticks}) every period for the given pids."""

    def __init__(self, pids: dict, period=0.1):
        super().__init__(daemon=True)
        self.pids, self.period, self.samples = pids, period, []
        self._halt = threading.Event()

    def run(self):
        while not self._halt.is_set():
            self.samples.append((time.time(), {n: cpu_ticks(p) for n, p in self.pids.items()}))
            self._halt.wait(self.period)

    def stop(self):
        self._halt.set()
        self.join()

    def cores(self, name, t0, t1):
        inside = [(t, v[name]) for t, v in self.samples
                  if t0 <= t <= t1 and v.get(name) is not None]
        if len(inside) < 2:
            return None
        (ta, ca), (tb, cb) = inside[0], inside[-1]
        return round((cb - ca) / CLK_TCK / (tb - ta), 3)


def publishing_window(sim: Proc):
    """(wall start, wall end) of the pass, from its 'pass 1 published in W s' log line."""
    m = PUBLISHED_LINE.search(sim.read(err=True))
    if not m:
        return None
    end = float(m.group(1))
    return end - float(m.group(2)), end


def fleet_run(workdir, n, budget_s=150.0, sim_nice=0) -> dict:
    domain = random.SystemRandom().randint(1, 200)
    env = fresh_env(domain)
    rundir = os.path.join(workdir, f'n{n}')
    os.makedirs(rundir, exist_ok=True)
    vehicles = [f'v{i + 1}' for i in range(n)]
    result = {'vehicles': n, 'domain_id': domain, 'sim_nice': sim_nice,
              'loadavg_before': [round(x, 2) for x in os.getloadavg()]}
    procs, sims, sampler = {}, {}, None
    try:
        report_jsonl = os.path.join(rundir, 'reports.jsonl')
        procs['recorder'] = Proc(['ros2', 'run', 'cp_estimator', 'recorder', '--ros-args',
                                  '-p', f'output_dir:={rundir}', '-p', 'bag_name:=bag'],
                                 env, rundir, 'recorder')
        procs['estimator'] = Proc(['ros2', 'run', 'cp_estimator', 'estimator', '--ros-args',
                                   '-p', f'report_jsonl:={report_jsonl}'], env, rundir, 'estimator')
        for name, text in (('estimator', 'estimating CP response'), ('recorder', 'recording')):
            if not procs[name].wait_for(lambda p, t=text: t in p.read(err=True), 60):
                result['error'] = f'{name} did not start: ' + procs[name].read(err=True)[-800:]
                return result
        sampler = WallCpuSampler({k: procs[k].pid for k in ('estimator', 'recorder')})
        sampler.start()
        params = ['-p', f'speeds_mps:=[{SPEED_MPS}]', '-p', 'real_time_factor:=1.0',
                  '-p', 'roughness_class:=smooth', '-p', f'approach_m:={APPROACH_M}',
                  '-p', f'runout_m:={RUNOUT_M}', '-p', 'min_subscribers:=2',
                  '-p', 'wait_for_subscribers_s:=90.0']
        for v in vehicles:  # started together
            nice = ['nice', '-n', str(sim_nice)] if sim_nice else []
            sims[v] = Proc([*nice, 'ros2', 'run', 'cp_sim', 'bridge_pass', '--ros-args',
                            '-r', f'__ns:=/{v}', *params], env, rundir, f'sim_{v}')
            if sim_nice:
                result.setdefault('sim_autogroup_nice', []).append(_autogroup_nice(sims[v].pid,
                                                                                   sim_nice))
        deadline = time.monotonic() + budget_s
        rcs = {}
        for v, sim in sims.items():
            try:
                rcs[v] = sim.p.wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                rcs[v] = None
        # the reports come ~run-out/speed after each exit, before the sims end; let the nodes
        # take what DDS has delivered
        for _ in range(50):
            with open(report_jsonl) if os.path.exists(report_jsonl) else open(os.devnull) as f:
                if sum('"crossing"' in line for line in f) >= n:
                    break
            time.sleep(0.1)
        time.sleep(1.0)
        sampler.stop()
        result['exited_early'] = {k: procs[k].p.poll() for k in ('estimator', 'recorder')
                                  if procs[k].p.poll() is not None}
        for k in ('estimator', 'recorder'):
            procs[k].stop(grace=30.0)
        bad = {v: rc for v, rc in rcs.items() if rc != 0}
        if bad:
            first = sims[next(iter(bad))]
            result['error'] = f'bridge_pass rc: {bad}: ' + first.read(err=True)[-800:]
            return result
        sent = {v: [j for j in sims[v].json_lines() if 'published' in j][-1] for v in vehicles}
        est = [j for j in procs['estimator'].json_lines() if j.get('node') == 'estimator']
        by_vehicle = est[-1]['received'].get('by_vehicle', {}) if est else None
        rec = [j for j in procs['recorder'].json_lines() if 'counts' in j]
        rec_counts = rec[-1]['counts'] if rec else None
        lost_est, lost_rec = {}, {}
        for v in vehicles:
            pub = {STREAMS[t[len(v) + 2:]]: c for t, c in sent[v]['published'].items()
                   if t.startswith(f'/{v}/')}
            if by_vehicle is not None:
                got = by_vehicle.get(v, {})
                lost_est[v] = {s: c - got.get(s, 0) for s, c in pub.items()}
            if rec_counts is not None:
                lost_rec[v] = {s: c - rec_counts.get(f'/{v}/vehicle/{_path(s)}', 0)
                               for s, c in pub.items()}
        result['published_per_vehicle'] = pub  # the same for every vehicle
        result['estimator_lost'] = lost_est if by_vehicle is not None else 'no exit line'
        result['recorder_lost'] = lost_rec if rec_counts is not None else 'no JSON line'
        result['lossless'] = (by_vehicle is not None and rec_counts is not None
                              and not any(c for d in lost_est.values() for c in d.values())
                              and not any(c for d in lost_rec.values() for c in d.values()))
        crossings = []
        if os.path.exists(report_jsonl):
            with open(report_jsonl) as f:
                crossings = [r for r in map(json.loads, filter(str.strip, f))
                             if r.get('kind') == 'crossing']
        result['crossings'] = {v: [{'valid': r['valid'], 'f_cp_hz': r.get('f_cp_hz'),
                                    'reason': r.get('reason') or None}
                                   for r in crossings if r.get('vehicle_id') == v]
                              for v in vehicles}
        result['one_valid_crossing_each'] = all(
            len(c) == 1 and c[0]['valid'] for c in result['crossings'].values())
        # CPU while publishing
        windows = {v: publishing_window(sims[v]) for v in vehicles}
        if all(windows.values()):
            t0 = min(w[0] for w in windows.values())
            t1 = max(w[1] for w in windows.values())
            overlap = max(0.0, min(w[1] for w in windows.values())
                          - max(w[0] for w in windows.values()))
            est_c, rec_c = sampler.cores('estimator', t0, t1), sampler.cores('recorder', t0, t1)
            sim_c = {v: round(sent[v]['passes'][0]['cpu_s'] / sent[v]['passes'][0]['wall_s'], 3)
                     for v in vehicles}
            result['publishing_window_s'] = round(t1 - t0, 2)
            result['windows_overlap'] = round(overlap / (t1 - t0), 3)
            result['cpu_cores'] = {'estimator': est_c, 'recorder': rec_c,
                                   'bridge_pass': sim_c,
                                   'bridge_pass_sum': round(sum(sim_c.values()), 3)}
            if est_c is not None and rec_c is not None:
                total = est_c + rec_c + sum(sim_c.values())
                result['cpu_cores']['total'] = round(total, 3)
                result['cpu_cores_per_vehicle'] = {
                    'estimator': round(est_c / n, 3), 'recorder': round(rec_c / n, 3),
                    'bridge_pass': round(sum(sim_c.values()) / n, 3),
                    'total': round(total / n, 3)}
        result['sim'] = {v: {'achieved_factor': round(sent[v]['passes'][0]['n_samples'] / 2000.0
                                                      / sent[v]['passes'][0]['wall_s'], 3),
                             'max_lag_s': sent[v].get('max_lag_s'),
                             'all_acked': sent[v].get('all_acked')} for v in vehicles}
        result['loadavg_after'] = [round(x, 2) for x in os.getloadavg()]
        return result
    finally:
        for proc in list(sims.values()) + list(procs.values()):
            try:
                proc.stop(grace=3.0)
            except Exception:  # noqa: BLE001 - keep stopping the others
                pass
        if sampler is not None and sampler.is_alive():
            sampler.stop()


def _autogroup_nice(pid, nice):
    """With CONFIG_SCHED_AUTOGROUP each session (every Proc here) is its own scheduling group
    and a process's nice value only counts inside it: set the group's nice as well."""
    try:
        with open(f'/proc/{pid}/autogroup', 'w') as f:
            f.write(str(nice))
        return True
    except OSError:
        return False


def _path(stream):
    return {'body': 'body/imu', 'axle': 'axle/imu', 'position': 'position'}[stream]


def progress(r):
    keys = ('vehicles', 'lossless', 'estimator_lost', 'recorder_lost', 'cpu_cores',
            'one_valid_crossing_each', 'loadavg_before', 'error')
    print(json.dumps({'progress': {k: r.get(k) for k in keys if k in r}}), file=sys.stderr,
          flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='vehicle counts 1, 2, 4 only')
    ap.add_argument('--counts', default=None, help='explicit vehicle counts, e.g. 1,2,3,4')
    ap.add_argument('--max-n', type=int, default=6,
                    help='go on past 4 up to this many vehicles while lossless')
    ap.add_argument('--sim-nice', type=int, default=0,
                    help='run the bridge_pass processes at this nice level, their autogroups too '
                         '(diagnosis: do the estimator and recorder keep up when the '
                         'simulators yield the CPU?)')
    ap.add_argument('--workdir', default=None)
    ap.add_argument('--keep', action='store_true', help='keep the work directory')
    a = ap.parse_args(argv)
    if a.counts:
        counts, extend = [int(x) for x in a.counts.split(',')], False
    elif a.quick:
        counts, extend = [1, 2, 4], False
    else:
        counts, extend = [1, 2, 3, 4], True
    workdir = a.workdir or tempfile.mkdtemp(prefix='bench_vehicles_')
    runs = []
    t_start = time.monotonic()
    interrupted = False
    try:
        i = 0
        while i < len(counts):
            r = fleet_run(workdir, counts[i], sim_nice=a.sim_nice)
            progress(r)
            runs.append(r)
            if extend and i == len(counts) - 1 and r.get('lossless') and counts[i] < a.max_n:
                counts.append(counts[i] + 1)
            i += 1
    except KeyboardInterrupt:  # bench.sh's timeout: the counts done so far are still printed
        interrupted = True
    finally:
        if not a.keep and not a.workdir:
            shutil.rmtree(workdir, ignore_errors=True)
    highest = 0
    for r in sorted(runs, key=lambda r: r['vehicles']):
        if not r.get('lossless'):
            break
        highest = r['vehicles']
    headline = {
        'highest_lossless_vehicles': highest,
        # the sweep stopped at --max-n still lossless: the ceiling is higher than measured
        'highest_is_the_cap': bool(runs) and highest == max(r['vehicles'] for r in runs),
        'tried': [r['vehicles'] for r in runs],
        'lossless': {r['vehicles']: r.get('lossless') for r in runs},
        'lost_total': {r['vehicles']: {
            'estimator': (sum(c for d in r['estimator_lost'].values() for c in d.values())
                          if isinstance(r.get('estimator_lost'), dict) else None),
            'recorder': (sum(c for d in r['recorder_lost'].values() for c in d.values())
                         if isinstance(r.get('recorder_lost'), dict) else None)}
            for r in runs},
        'cpu_cores': {r['vehicles']: r.get('cpu_cores') for r in runs},
        'cpu_cores_per_vehicle': {r['vehicles']: r.get('cpu_cores_per_vehicle') for r in runs},
        'what': f'N bridge_pass at 2 kHz x 2 IMUs each, real time, one {SPEED_MPS:g} m/s '
                'crossing each, started together, one estimator + one recorder; '
                f'{os.cpu_count()} cores',
    }
    out = {'headline': headline, 'runs': runs, 'wall_s': round(time.monotonic() - t_start, 1)}
    if interrupted:
        out['interrupted'] = True
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
