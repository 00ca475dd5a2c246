"""The default study as a user runs it: ``study --out DIR`` (510 crossings + 3 survey passes +
15 figures, worker processes = all cores), as a fresh process.

    python bench/bench_study.py [--reps N] [--src DIR]

Per run: wall time of the whole process (imports, pool start-up, figures, results.json) and
its CPU time (itself + its waited-for workers). ``--src`` runs another checkout's
``ros2_ws/src`` as well, interleaved (before/after under the same load), and says whether
its results.json matches this checkout's (records and summary, up to 1e-5 relative).
Prints JSON; figures are medians.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, 'tests'))

from ros_helpers import work_folder  # noqa: E402


def run(src, out):
    path = os.pathsep.join(os.path.join(src, p) for p in ('cp_msgs_py', 'cp_sim', 'cp_estimator'))
    env = dict(os.environ, PYTHONPATH=path + os.pathsep + os.environ.get('PYTHONPATH', ''))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    subprocess.run([sys.executable, '-m', 'cp_sim.study.run', '--out', out, '--quiet'], env=env,
                   check=True, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {'wall_s': round(wall, 2), 'cpu_s': round(cpu, 2)}


def _close(a, b, path=''):
    if isinstance(a, dict):
        return set(a) == set(b) and all(_close(a[k], b[k], f'{path}/{k}') for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_close(x, y, path) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-5 * max(abs(a), abs(b), 1e-12)
    return a == b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--reps', type=int, default=1)
    ap.add_argument('--src', default=None, help="another checkout's ros2_ws/src, measured too")
    ap.add_argument('--workdir', default=None,
                    help='keep each run\'s study_out here (default: a temporary folder, removed)')
    a = ap.parse_args(argv)
    with work_folder(a.workdir, 'bench_study_') as tmp:
        return _measure(a, tmp)


def _measure(a, tmp) -> int:
    variants = [('this', os.path.join(ROOT, 'ros2_ws', 'src'))]
    if a.src:
        variants.append(('other', os.path.abspath(a.src)))
    runs = {name: [] for name, _ in variants}
    for r in range(a.reps):
        for name, src in variants:
            runs[name].append(run(src, os.path.join(tmp, f'{name}_{r}')))
            print(json.dumps({'progress': name, **runs[name][-1]}), file=sys.stderr, flush=True)
    out = {'bench': 'study', 'grid': 'default (10 speeds x 17 damage cases x 3 seeds = 510)',
           'cpu_count': os.cpu_count()}
    for name, src in variants:
        rs = runs[name]
        out[name] = {'src': src, 'runs': rs,
                     'wall_s_median': round(statistics.median(x['wall_s'] for x in rs), 2),
                     'cpu_s_median': round(statistics.median(x['cpu_s'] for x in rs), 2)}
    if a.src:
        docs = [json.load(open(os.path.join(tmp, f'{n}_0', 'results.json'))) for n, _ in variants]
        out['results_match'] = all(_close(docs[0][k], docs[1][k]) for k in ('records', 'summary'))
        out['ratio_wall_other_over_this'] = round(out['other']['wall_s_median'] / out['this']['wall_s_median'], 2)
        out['ratio_cpu_other_over_this'] = round(out['other']['cpu_s_median'] / out['this']['cpu_s_median'], 2)
    out['load_avg'] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
