#!/usr/bin/env python3
"""Fleet archive benchmark: bags/s of `fleet` on 1 and 2 local Dask workers, and the scaling.

    python bench/bench_fleet_archive.py [--bags 8] [--crossings 2] [--workers 1,2]
    python bench/bench_fleet_archive.py --sim --vehicle half_car --bags 365   # docs/fleet.md's archive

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


def make_sim_archive(root: Path, n_bags: int, seed: int = 7, crack_after: int | None = None,
                     compression: str = 'zstd', vehicle: str = 'quarter_car') -> tuple[list[str], list[float]]:
    """An archive of simulated drives (cp_sim.model.vbi, the fleet trials' scenarios: class-A road,
    the quarter car or the two-axle half car, 2-10 m/s, 2 % noise), one crossing per bag
    (bridge_pass's messages, cp_sim.bridge_pass.trial_bags), alternating vehicles truck0 / truck1
    (namespaces), stamps 60 s apart; with crack_after=k the bridge is cracked (40 % at midspan)
    from the k-th drive on. Returns (bags, FE f1 of each drive)."""
    from cp_sim.bridge_pass import config as bridge_pass_config
    from cp_sim.study.fleet_trials import FleetTrialConfig, _scenarios
    from cp_sim.bridge_pass.trial_bags import TrialBag
    from cp_sim.model.vbi import simulate_batch
    n_after = 0 if crack_after is None else n_bags - crack_after
    cfg = FleetTrialConfig(vehicle=vehicle, n_baseline=n_bags - n_after, n_after=n_after,
                           crack_depth_frac=0.4 if n_after else 0.0)
    scenarios = _scenarios(cfg, seed)[0]
    bp_cfg = bridge_pass_config.validate({})
    bags, f1 = [], []
    for lo in range(0, len(scenarios), 50):    # 50 crossings in memory at a time
        for j, c in enumerate(simulate_batch(scenarios[lo:lo + 50])):
            i = lo + j
            vehicle_id = f'truck{i % 2}'
            path = root / 'archive' / vehicle_id / f'drive{i:03d}'
            path.parent.mkdir(parents=True, exist_ok=True)
            with TrialBag(path, vehicle_id, compression) as bag:
                bag.add_pass(c, 0.0, i, (1_765_000_000 + 60 * i) * 1_000_000_000, bp_cfg)
            bags.append(str(path))
            f1.append(float(c.frequencies_hz[0]))
    return bags, f1


def replay_compression(root: Path, repeats: int = 5) -> dict:
    """replay_bag of one simulated drive written with zstd / lz4 / none chunks (the same
    messages): best-of wall time and bag size."""
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.commands.replay import replay_bag
    config = build_configs({})
    out = {}
    for comp in ('none', 'zstd', 'lz4'):
        (bag,), _ = make_sim_archive(root / comp, 1, compression=comp)
        best = min(_timed(replay_bag, bag, config) for _ in range(repeats))
        size = sum(f.stat().st_size for f in Path(bag).iterdir())
        out[comp] = {'replay_s': round(best, 4), 'bag_bytes': size}
    for comp in ('zstd', 'lz4'):
        out[comp]['size_ratio_none_over_this'] = round(out['none']['bag_bytes'] / out[comp]['bag_bytes'], 2)
        out[comp]['replay_time_vs_none'] = round(out[comp]['replay_s'] / out['none']['replay_s'], 3)
    return out


def _timed(fn, *args):
    t = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench_fleet_archive.py')
    ap.add_argument('--bags', type=int, default=8)
    ap.add_argument('--crossings', type=int, default=2)
    ap.add_argument('--workers', default='1,2')
    ap.add_argument('--replay-compression', action='store_true',
                    help='only: replay of one simulated drive with zstd / lz4 / none chunks')
    ap.add_argument('--sim', action='store_true',
                    help='simulated drives (cp_sim, class-A road, one crossing per bag) '
                         'instead of the synthetic sine drives')
    ap.add_argument('--vehicle', default='quarter_car', choices=('quarter_car', 'half_car'),
                    help='--sim: the simulated vehicle (half_car: two axles)')
    a = ap.parse_args(argv)
    from cp_estimator.commands import fleet
    if a.replay_compression:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps({'replay_compression': replay_compression(Path(tmp))}, indent=1))
        return 0
    out = {'bags': a.bags, 'crossings_per_bag': a.crossings, 'cores': os.cpu_count(),
           'load_avg_start': os.getloadavg()[0], 'runs': {}}
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        if a.sim:
            bags, f1 = make_sim_archive(Path(tmp), a.bags, vehicle=a.vehicle)
            out['fe_f1_hz'] = f1[0]
            out['crossings_per_bag'] = 1
        else:
            bags = make_archive(Path(tmp), a.bags, a.crossings)
        out['archive_build_s'] = round(time.perf_counter() - t, 2)
        out['archive_bytes'] = sum(f.stat().st_size for f in Path(tmp, 'archive').rglob('*')
                                   if f.is_file())
        reference = None
        for n in (int(w) for w in a.workers.split(',')):
            t = time.perf_counter()
            run = fleet.run_fleet(bags, {}, workers=n)
            total = time.perf_counter() - t
            records, evidence = fleet.time_ordered(run['results'], with_evidence=True)
            t = time.perf_counter()
            states, last = fleet.fuse(records, evidence, build_configs({}))
            fuse_s = time.perf_counter() - t
            if reference is None:
                reference = records
            per_bag = [r['elapsed_s'] for r in run['results'] if 'elapsed_s' in r]
            out['runs'][str(n)] = {
                'workers': run['workers'], 'tasks_s': round(run['tasks_s'], 3),
                'total_s': round(total, 3),
                'bags_per_s_tasks': round(a.bags / run['tasks_s'], 3),
                'bags_per_s_total': round(a.bags / total, 3),
                'replay_s_per_bag_median': round(sorted(per_bag)[len(per_bag) // 2], 3),
                'crossings': len(records), 'same_records_as_first_run': records == reference,
                'fusion_s': round(fuse_s, 3),
                'final_states': {b: {k: st.get(k) for k in ('n_crossings', 'n_used', 'f1_hz',
                                                             'f1_ci_low_hz', 'f1_ci_high_hz',
                                                             'valid', 'reason', 'alarm')}
                                 for b, st in last.items()}}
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
