#!/usr/bin/env python3
"""Fleet archive benchmark: bags/s of `fleet` on 1 and 2 local Dask workers, and the scaling.

    python bench/bench_fleet_archive.py [--bags 8] [--crossings 2] [--workers 1,2]

Builds an archive of ``--bags`` zstd bags (each ``--crossings`` simulated crossings of the
15 m bridge at 8 m/s, 2 kHz body/axle IMU + 200 Hz position, the tests' synthetic drive),
then runs ``fleet.run_fleet`` on a fresh local cluster per worker count. Prints one JSON
document: per worker count the wall time of the tasks (``tasks_s``: submit to last result,
the cluster already up), the start-up of the cluster included (``total_s``), bags/s on both,
and ``scaling`` = bags/s(N) / bags/s(1) of the tasks. Run it with the workspace sourced.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'tests'))


def make_archive(root: Path, n_bags: int, crossings: int) -> list[str]:
    from test_compression import write_drive
    from test_replay_fast import recorder_bag
    bags = []
    for i in range(n_bags):
        msgs = recorder_bag(root / f'ref{i}', speed=8.0, crossings=crossings, seed=i)
        shutil.rmtree(root / f'ref{i}')
        bags.append(str(write_drive(root / 'archive' / f'day{i % 3}' / f'drive{i:03d}', msgs,
                                    'zstd')))
    return bags


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench_fleet_archive.py')
    ap.add_argument('--bags', type=int, default=8)
    ap.add_argument('--crossings', type=int, default=2)
    ap.add_argument('--workers', default='1,2')
    a = ap.parse_args(argv)
    from cp_estimator import fleet
    out = {'bags': a.bags, 'crossings_per_bag': a.crossings, 'cores': os.cpu_count(),
           'load_avg_start': os.getloadavg()[0], 'runs': {}}
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        bags = make_archive(Path(tmp), a.bags, a.crossings)
        out['archive_build_s'] = round(time.perf_counter() - t, 2)
        out['archive_bytes'] = sum(f.stat().st_size for f in Path(tmp, 'archive').rglob('*')
                                   if f.is_file())
        reference = None
        for n in (int(w) for w in a.workers.split(',')):
            t = time.perf_counter()
            run = fleet.run_fleet(bags, {}, workers=n)
            total = time.perf_counter() - t
            records = fleet.time_ordered(run['results'])
            if reference is None:
                reference = records
            per_bag = [r['elapsed_s'] for r in run['results'] if 'elapsed_s' in r]
            out['runs'][str(n)] = {
                'workers': run['workers'], 'tasks_s': round(run['tasks_s'], 3),
                'total_s': round(total, 3),
                'bags_per_s_tasks': round(a.bags / run['tasks_s'], 3),
                'bags_per_s_total': round(a.bags / total, 3),
                'replay_s_per_bag_median': round(sorted(per_bag)[len(per_bag) // 2], 3),
                'crossings': len(records), 'same_records_as_first_run': records == reference}
        runs = out['runs']
        if '1' in runs:
            for n, r in runs.items():
                r['scaling_vs_1_worker'] = round(r['bags_per_s_tasks'] / runs['1']['bags_per_s_tasks'], 2)
    out['load_avg_end'] = os.getloadavg()[0]
    out['note'] = ('2 cores shared with other work: scaling is bounded by the free cores '
                   '(load averages above); tasks_s excludes the cluster start-up, total_s '
                   'includes it')
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
