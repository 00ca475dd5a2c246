"""bridge_pass's own ceiling: the highest real-time factor its publishing loop reaches.

    python bench/bench_publish.py [--quick] [--src DIR] [--reps N]

Runs ``bridge_pass`` (one 1 m/s crossing of the 15 m bridge: 60 001 samples per IMU topic,
6 001 positions; ``--quick``: 5 m/s, 12 001) at ``real_time_factor`` 1000, i.e. as fast as
its loop goes, on an isolated DDS domain:

* ``no_subscriber``: ``publish_without_subscribers`` (DDS drops the samples at the writer);
* ``raw_subscriber``: one ``pass_listener`` (raw CDR + EventsExecutor, the contract's
  recommended subscriber) on the same 2 cores; lossless = every message arrived.

Figure: achieved factor = simulated seconds / wall seconds of the publishing loop
(``passes[].wall_s`` of the node's JSON summary: pacing + packing + publishing, not the
simulation before it), median over ``--reps`` runs. ``--src`` runs the node from another
checkout's ``ros2_ws/src`` (``python -m``) for a before/after in the same run. Prints JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, 'tests'))

from ros_helpers import Proc, isolated_env, ros2_run_cmd, work_folder  # noqa: E402

STREAMS = ('/vehicle/body/imu', '/vehicle/axle/imu', '/vehicle/position')


def node_cmd(src, executable, *args):
    if src is None:
        return ros2_run_cmd('cp_sim', executable, *args)
    mod = {'bridge_pass': 'cp_sim.bridge_pass.node', 'pass_listener': 'cp_sim.bridge_pass.listener'}
    path = os.pathsep.join(os.path.join(src, p) for p in ('cp_msgs_py', 'cp_sim', 'cp_estimator'))
    return [sys.executable, '-m', mod[executable], *args], {'PYTHONPATH': path}


def one(workdir, src, speed, subscriber, tag):
    argv, add = node_cmd(src, 'bridge_pass', '--ros-args', '-p', f'speed_mps:={speed}',
                         '-p', 'real_time_factor:=1000.0', '-p', 'wait_for_subscribers_s:=30.0',
                         '-p', f'publish_without_subscribers:={"false" if subscriber else "true"}')
    sub = None
    if subscriber:
        sargv, sadd = node_cmd(src, 'pass_listener', '--json-only', '--idle', '3', '--timeout', '120')
        sub = Proc(sargv, isolated_env(**sadd), workdir, f'listener_{tag}')
    if not subscriber:
        argv[argv.index('wait_for_subscribers_s:=30.0')] = 'wait_for_subscribers_s:=0.0'
    sim = Proc(argv, isolated_env(**add), workdir, f'bridge_pass_{tag}')
    try:
        rc = sim.wait(180)
        if sub is not None:
            sub.wait(60)
        if rc != 0:
            return {'error': f'bridge_pass rc={rc}', 'stderr': sim.stderr()[-400:]}
        sent = sim.last_json()
        p = sent['passes'][0]
        out = {'achieved_factor': round(p['n_samples'] / 2000.0 / p['wall_s'], 2),
               'publish_wall_s': p['wall_s'], 'publish_cpu_s': p['cpu_s'],
               'msgs_per_s': round(sum(sent['published'][t] for t in STREAMS) / p['wall_s'])}
        if sub is not None:
            got = sub.last_json()['received']
            lost = {t: sent['published'][t] - got.get(t, 0) for t in STREAMS}
            out.update(lost=lost, lossless=all(v == 0 for v in lost.values()) and sent['all_acked'])
        return out
    finally:
        sim.stop()
        if sub is not None:
            sub.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='5 m/s crossing instead of 1 m/s')
    ap.add_argument('--src', action='append', default=[],
                    help='another checkout\'s ros2_ws/src to measure side by side (repeatable)')
    ap.add_argument('--reps', type=int, default=3)
    ap.add_argument('--workdir', default=None,
                    help='keep the nodes\' logs here (default: a temporary folder, removed)')
    a = ap.parse_args(argv)
    with work_folder(a.workdir, 'bench_publish_') as workdir:
        return _measure(a, workdir)


def _measure(a, workdir) -> int:
    speed = 5.0 if a.quick else 1.0
    srcs = [('this', None)] + [(s, os.path.abspath(s)) for s in a.src]
    res = {name: {'no_subscriber': [], 'raw_subscriber': []} for name, _ in srcs}
    for r in range(a.reps):            # interleaved: every variant sees the same load
        for name, src in srcs:
            for case in ('no_subscriber', 'raw_subscriber'):
                res[name][case].append(one(workdir, src, speed, case == 'raw_subscriber',
                                           f'{len(res[name][case])}_{case}_{abs(hash(name)) % 1000}'))
                print(json.dumps({'progress': name, 'case': case, **res[name][case][-1]}),
                      file=sys.stderr, flush=True)

    def summary(runs):
        ok = [x for x in runs if 'achieved_factor' in x]
        out = {'runs': len(runs), 'errors': len(runs) - len(ok)}
        if ok:
            out['achieved_factor_median'] = round(statistics.median(x['achieved_factor'] for x in ok), 2)
            out['msgs_per_s_median'] = round(statistics.median(x['msgs_per_s'] for x in ok))
            out['publish_cpu_share_median'] = round(statistics.median(
                x['publish_cpu_s'] / x['publish_wall_s'] for x in ok), 2)
            if 'lossless' in ok[0]:
                out['all_lossless'] = all(x['lossless'] for x in ok)
                out['lost_max'] = max(max(x['lost'].values()) for x in ok)
        return out

    doc = {'bench': 'publish', 'speed_mps': speed, 'real_time_factor_requested': 1000,
           'variants': {name: {case: summary(v) for case, v in cases.items()}
                        for name, cases in res.items()},
           'load_avg': [round(x, 2) for x in os.getloadavg()]}
    this = doc['variants']['this']
    doc['headline'] = {
        'highest_rtf_no_subscriber': this['no_subscriber'].get('achieved_factor_median'),
        'highest_rtf_raw_subscriber': this['raw_subscriber'].get('achieved_factor_median'),
        'raw_subscriber_lossless': this['raw_subscriber'].get('all_lossless')}
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
