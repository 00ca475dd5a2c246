"""`ros2 run cp_estimator fleet` over a small archive: the records of per-bag replay.

An archive of three small compressed bags (folders nested, one bare .mcap) and a damaged
file. The fleet, as a process, on the default local Dask cluster and on a ``dask scheduler`` +
``dask worker`` started here on 127.0.0.1, must print exactly the crossing records that
``replay_bag`` gives for each bag (bit for bit, after the "bag" key it adds), in t_exit order,
and skip the damaged file with one line.
"""
import dataclasses
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('distributed')
pytest.importorskip('rosbags')

from ros_helpers import ProcGroup  # noqa: E402
from test_compression import write_drive  # noqa: E402
from test_replay_fast import recorder_bag  # noqa: E402

from cp_estimator.commands import fleet  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.commands.replay import replay_bag  # noqa: E402

T_DRIVE_S = 60  # s between the drives' clocks, so t_exit orders them


def _shift(msgs, dt_ns, bridge_id=None):
    from cp_msgs_py import imu, position, topics
    out = []
    for topic, type_name, t, data in msgs:
        if type_name == topics.IMU_TYPE:
            stamp, z = imu.imu_stamp_z_cdr(data)
            w = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID if 'body' in topic
                                 else topics.AXLE_IMU_FRAME_ID)
            data = w.pack(stamp + dt_ns, z)
        elif type_name == topics.POSITION_TYPE:
            p = position.parse_position(data)
            data = position.PositionCdrWriter(bridge_id or p.bridge_id).pack(p.stamp_ns + dt_ns, p.x_m)
        out.append((topic, type_name, t + dt_ns, data))
    return out


@pytest.fixture(scope='module')
def archive(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('archive')
    root = tmp / 'archive'
    # written in the opposite order of their clocks: the fleet must sort by t_exit
    layout = [('day2/truck_b/drive_late', 10.0, 2, 'lz4'),
              ('day1/drive_early', 8.0, 1, 'zstd'),
              ('day1/loose.mcap', 10.0, 1, 'none')]
    bags = []
    for i, (rel, speed, n, comp) in enumerate(layout):
        msgs = recorder_bag(tmp / f'ref{i}', speed=speed, crossings=n, seed=i)
        shutil.rmtree(tmp / f'ref{i}')
        msgs = _shift(msgs, (len(layout) - i) * T_DRIVE_S * 1_000_000_000)
        if rel.endswith('.mcap'):
            d = write_drive(tmp / 'loose', msgs, comp)
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(d / 'loose.mcap'), root / rel)
            shutil.rmtree(d)
        else:
            write_drive(root / rel, msgs, comp)
        bags.append(str(root / rel))
    broken = root / 'day2' / 'broken.mcap'
    broken.write_bytes(b'\x89MCAP0\r\n' + os.urandom(300))
    return root, bags, broken


def expected_records(bags):
    config = build_configs({})
    rows = []
    for bag in bags:
        results, _ = replay_bag(bag, config)
        rows += [{**fleet.crossing_record(r), 'bag': bag} for r, _ in results]
    return sorted(rows, key=lambda r: r['t_exit'])


def expected_states(bags):
    """The fused states of the archive in-process: tasks run here, same fusion order."""
    results = [fleet.process_bag(b, {}) for b in bags]
    records, evidence = fleet.time_ordered(results, with_evidence=True)
    states, _ = fleet.fuse(records, evidence, build_configs({}))
    return json.loads(json.dumps(states))


def test_find_bags(archive, tmp_path):
    root, bags, broken = archive
    found, problems = fleet.find_bags([str(root), str(root / 'day1' / 'drive_early'),
                                       str(tmp_path / 'nope')])
    assert sorted(found) == sorted(bags + [str(broken)])     # each bag once
    assert problems == [f'{tmp_path / "nope"}: no such file or directory']


def _run_fleet(group, *args, name='fleet'):
    proc = group.ros2_run('cp_estimator', 'fleet', *args, name=name)
    assert proc.wait(timeout=120) == 0, proc.report()
    lines = [json.loads(ln) for ln in proc.stdout().splitlines() if ln.startswith('{')]
    return proc.stderr(), lines


def _check(lines, stderr, bags, broken):
    want = expected_records(bags)
    got = [ln for ln in lines if ln['kind'] == 'crossing']
    assert len(want) == 4
    assert got == want                          # same values, bit for bit, in t_exit order
    assert [r['t_exit'] for r in got] == sorted(r['t_exit'] for r in got)
    # a bridge_state line follows each crossing line: the fused state after that crossing
    kinds = [ln['kind'] for ln in lines]
    assert kinds == ['crossing', 'bridge_state'] * len(want)
    states = [ln for ln in lines if ln['kind'] == 'bridge_state']
    assert [s['n_crossings'] for s in states] == [1, 2, 3, 4]
    assert states == expected_states(bags)
    for s in states:
        for key in ('bridge_id', 'n_crossings', 'n_used', 'f1_hz', 'f1_ci_low_hz',
                    'f1_ci_high_hz', 'baseline_f1_hz', 'change_pct', 'alarm', 'valid',
                    'reason', 'method'):
            assert key in s
    skipped = [ln for ln in stderr.splitlines() if 'skipped' in ln and 'fleet:' in ln
               and 'bags/s' not in ln and 'crossings' not in ln]
    assert len(skipped) == 1 and str(broken) in skipped[0], stderr
    assert 'Traceback' not in stderr


def test_local_cluster_gives_the_records_of_replay(archive, tmp_path):
    root, bags, broken = archive
    out = tmp_path / 'out'
    with ProcGroup(tmp_path) as group:
        stderr, lines = _run_fleet(group, str(root), '--json', '--workers', '2', '--out', str(out))
    _check(lines, stderr, bags, broken)
    assert '4/4 bags, 1 skipped' in stderr           # the progress bar
    written = [json.loads(ln) for ln in (out / 'crossings.jsonl').read_text().splitlines()]
    assert written == [ln for ln in lines if ln['kind'] == 'crossing']
    assert [json.loads(ln) for ln in (out / 'bridge_states.jsonl').read_text().splitlines()] \
        == [ln for ln in lines if ln['kind'] == 'bridge_state']
    # no alarm in 4 crossings (no baseline yet): the file is there, empty
    assert (out / 'alarm_events.jsonl').read_text() == ''
    png = out / 'trend_sim_bridge.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = (out / 'summary.txt').read_text()
    assert '4 bags (3 read, 1 skipped), 4 crossings' in summary and str(broken) in summary


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_existing_dask_cluster_gives_the_same_records(archive, tmp_path):
    root, bags, broken = archive
    dask = shutil.which('dask') or os.path.join(os.path.dirname(sys.executable), 'dask')
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    with ProcGroup(tmp_path) as group:
        sched = group.ros2_run_plain([dask, 'scheduler', '--host', '127.0.0.1', '--port',
                                      str(port), '--no-dashboard'], 'scheduler')
        worker = group.ros2_run_plain([dask, 'worker', address, '--nthreads', '1',
                                       '--nworkers', '1', '--no-dashboard', '--host',
                                       '127.0.0.1'], 'worker')
        deadline = time.monotonic() + 60
        while 'Starting established connection' not in worker.stderr() \
                and 'Registered to' not in worker.stderr():
            assert time.monotonic() < deadline and worker.p.poll() is None, group.report()
            time.sleep(0.2)
        stderr, lines = _run_fleet(group, str(root), '--json', '--scheduler', address)
        assert 'on ' + address in stderr
        assert sched.p.poll() is None
    _check(lines, stderr, bags, broken)


def test_bad_arguments_and_nothing_to_do(archive, tmp_path):
    """(the five runs at once: each is start-up, then a refusal or a wait to connect)"""
    with ProcGroup(tmp_path) as group:
        run = {name: group.ros2_run('cp_estimator', 'fleet', *args, name=name) for name, args in (
            ('w0', (str(tmp_path), '--workers', '0')),
            ('param', (str(tmp_path), '-p', 'nope=1')),
            ('empty', (str(tmp_path),)),
            ('nosched', (str(archive[0]), '--scheduler', f'tcp://127.0.0.1:{_free_port()}')),
            ('help', ('--help',)))}
        p = run['w0']
        assert p.wait(timeout=60) == 2
        err = [ln for ln in p.stderr().splitlines() if ln.strip()]
        assert len(err) == 1 and '--workers 0' in err[0], p.report()
        p = run['param']
        assert p.wait(timeout=60) == 2
        assert 'fleet: error:' in p.stderr() and 'Traceback' not in p.stderr(), p.report()
        p = run['empty']
        assert p.wait(timeout=60) == 1
        assert 'no bag found' in p.stderr(), p.report()
        p = run['nosched']
        assert p.wait(timeout=60) == 2
        err = [ln for ln in p.stderr().splitlines() if ln.strip()]
        assert len(err) == 1 and 'cannot connect' in err[0], p.report()
        p = run['help']
        assert p.wait(timeout=60) == 0
        assert '--scheduler' in p.stdout() and 'dask worker' in p.stdout()


def test_simulated_fleet_fuses_to_the_fe_frequency(tmp_path):
    """Eight simulated drives (cp_sim, class-A road: every single crossing is invalid) of two
    vehicles as namespaces: the fused state finds the FE f1 inside its 95 % CI; --out writes
    the trend plot."""
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                    'bench'))
    from bench_fleet_archive import make_sim_archive
    bags, f1 = make_sim_archive(tmp_path, 8)
    out = tmp_path / 'out'
    with ProcGroup(tmp_path) as group:
        stderr, lines = _run_fleet(group, str(tmp_path / 'archive'), '--json', '--workers', '2',
                                   '--out', str(out))
    crossings = [ln for ln in lines if ln['kind'] == 'crossing']
    states = [ln for ln in lines if ln['kind'] == 'bridge_state']
    assert len(crossings) == len(states) == 8, stderr
    assert {c['vehicle_id'] for c in crossings} == {'truck0', 'truck1'}
    final = states[-1]
    assert final['n_crossings'] == 8 and final['valid'], final
    assert final['f1_ci_low_hz'] < f1[0] < final['f1_ci_high_hz'], (final, f1[0])
    assert abs(final['f1_hz'] - f1[0]) / f1[0] < 0.05
    assert (out / 'trend_sim_bridge.png').stat().st_size > 10_000


def test_a_two_axle_crossings_profile_from_the_worker_fuses_to_the_same_states(tmp_path):
    """fleet's workers send a two-axle crossing's share of the fusion (FleetFusion.with_profile),
    not its arrays: fused on the client it gives the states the arrays give, bit for bit, and
    it is a fraction of their size; single-axle evidence is left as it is."""
    import pickle
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                    'bench'))
    from bench_fleet_archive import make_sim_archive
    from cp_estimator.fusion.monitor import BridgeMonitor, state_json
    bags, _ = make_sim_archive(tmp_path, 6, vehicle='half_car')
    results = [fleet.process_bag(b, {}) for b in bags]
    records, light = fleet.time_ordered(results, with_evidence=True)
    config = build_configs({})
    heavy = []
    for rec in records:
        _, info = replay_bag(rec['bag'], config, fuse=False)
        heavy += info['evidence']
    assert all(e.kind == 'two_axle' and e.profile is not None and e.t_s.size == 0 for e in light)
    assert all(e.profile is None and e.t_s.size > 1000 for e in heavy)
    assert len(pickle.dumps(light)) < 0.2 * len(pickle.dumps(heavy))
    a, b = BridgeMonitor.from_config(config), BridgeMonitor.from_config(config)
    states = [(state_json(a.fuse(x)), state_json(b.fuse(y))) for x, y in zip(light, heavy)]
    assert all(x == y for x, y in states)
    assert states[-1][0]['n_used'] == 6
    single = dataclasses.replace(heavy[0], kind='single_axle', cp_rear=None, x_m=np.zeros(heavy[0].t_s.size))
    assert a.fusion.with_profile(single) is single


def test_the_local_workers_keep_their_heap_and_run_no_profiler():
    """distributed's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, which hands every
    freed block back to the kernel and keeps the warm-up's resident heap off; the local
    cluster's workers start without it (a user's own setting is inherited) and without the
    10 ms stack sampler."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    with dask.config.set(fleet.local_worker_config()):
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        (env,) = client.run(lambda: os.environ.get('MALLOC_TRIM_THRESHOLD_')).values()
        (profile,) = client.run(lambda: dask.config.get('distributed.worker.profile.enabled')).values()
        (heap,) = client.run(fleet._warm_up).values()
        (blas,) = client.run(lambda: os.environ.get('OPENBLAS_NUM_THREADS')).values()
    assert env is None and profile is False and blas == '1'
    assert 'pre-touched and kept' in heap, heap
    assert dask.config.get('distributed.nanny.pre-spawn-environ')['MALLOC_TRIM_THRESHOLD_'] == 65536


def test_summary_rounds_the_fused_numbers_to_what_they_mean():
    """summary.txt: f1 and its CI to the mHz, the change to 0.01 %, the alarm's state and the
    temperature; bridge_states.jsonl keeps the full precision."""
    state = {'f1_hz': 5.722794543553396, 'f1_ci_low_hz': 5.69599268897353,
             'f1_ci_high_hz': 5.751234567891, 'change_pct': 0.06071606808138502, 'alarm': True,
             'alarm_state': 'acknowledged', 'alarm_test': False, 'temperature_c': 11.25,
             'temperature_source': 'file'}
    assert fleet.fused_text(state) == ('fused f1 5.723 Hz [5.696, 5.751], change +0.06 %, alarm True '
                                       '(acknowledged, test False), 11.2 degC (file)')
    none = fleet.fused_text({'f1_hz': None, 'reason': 'baseline in progress', 'change_pct': None,
                             'alarm': False, 'temperature_c': None})
    assert none == 'no fused f1 (baseline in progress), change n/a, alarm False, no temperature'
    normalised = dict(state, alarm_basis='temperature-normalised', change_normalised_pct=-0.4321,
                      f1_expected_hz=5.7456, temperature_window_c=11.04, temperature_compensation='temperature-normalised')
    assert fleet.fused_text(normalised) == (
        'fused f1 5.723 Hz [5.696, 5.751], change +0.06 % raw, -0.43 % against 5.746 Hz expected at 11.0 degC, '
        'alarm True (acknowledged, test False), 11.2 degC (file)')
    seasonal = dict(state, temperature_c=None, alarm_basis='seasonal', change_normalised_pct=-1.0,
                    f1_expected_hz=5.78, temperature_compensation='not temperature-compensated',
                    baseline_spans_seasons=False)
    assert fleet.fused_text(seasonal).endswith(
        'change +0.06 % raw, -1.00 % against the seasonal baseline 5.780 Hz, alarm True (acknowledged, test False), '
        'no temperature, not temperature-compensated (the seasonal baseline does not span a year yet)')


def _state(bridge, f1, change, z, alarm, n_used=20):
    return {'bridge_id': bridge, 'n_used': n_used, 'f1_hz': f1,
            'f1_ci_low_hz': None if f1 is None else f1 - 0.0512,
            'f1_ci_high_hz': None if f1 is None else f1 + 0.0488,
            'change_pct': change, 'z_change': z, 'alarm': alarm}


def test_network_rows_rank_by_concern():
    from cp_estimator.commands import network
    t0 = 1_765_000_000.0
    records = [{'bridge_id': b, 't_exit': t0 + 60 * i} for i, b in
               enumerate(['calm', 'drop', 'alarmed', 'none', 'drop', 'rise', 'young'])]
    records.append({'bridge_id': 'simclock', 't_exit': 123.45})
    states = {'calm': _state('calm', 5.61234, -0.4, 0.8, False),
              'drop': _state('drop', 5.4, -3.1, 1.9, False),
              'alarmed': _state('alarmed', 5.0, -11.5, 9.0, True),
              'rise': _state('rise', 5.9, 4.0, 3.0, False),
              'young': _state('young', 5.7, None, None, False, n_used=8),
              'none': _state('none', None, None, None, False, n_used=2)}
    spans = {'calm': (15.0, 'bridges.file'), 'creek': (42.5, 'bridges.file')}
    rows = network.network_rows(records, states, spans, registry_bridges=['calm', 'creek'])
    # alarm; then signed z ascending (-1.9 before -0.8 before +3.0), an estimate without a
    # baseline (no z) after those; then no estimate (seen, or only in the registry) by id
    assert [r['bridge'] for r in rows] == ['alarmed', 'drop', 'calm', 'rise', 'young',
                                           'creek', 'none', 'simclock']
    assert [r['rank'] for r in rows] == list(range(1, 9))
    by = {r['bridge']: r for r in rows}
    assert by['drop']['crossings'] == 2 and by['drop']['z'] == -1.9
    assert by['creek']['crossings'] == 0 and by['creek']['span_m'] == 42.5
    assert by['none']['span_source'] == 'default' and by['none']['span_m'] == 15.0
    assert by['drop']['last_seen'] == '2025-12-06T05:50:40Z'      # t0 + 4 min, UTC
    assert by['simclock']['last_seen'] == 't=123.5 s'              # not an epoch clock
    csv_text = network.network_csv(rows)
    lines = csv_text.splitlines()
    assert lines[0].split(',') == list(network.COLUMNS)
    assert lines[3] == '3,calm,15.0,bridges.file,1,20,5.612,5.561,5.661,-0.40,-0.80,no,2025-12-06T05:46:40Z'
    assert lines[6].startswith('6,creek,42.5,bridges.file,0,0,,,,,,no,')
    text = network.network_text(rows).splitlines()
    assert text[0].startswith('network: 8 bridges')
    widths = {len(ln) for ln in text[1:3]}
    assert len(text) == 3 + 8 and max(len(ln) for ln in text[3:]) <= max(widths)
    assert 'ALARM' in text[3] and '[4.949, 5.049]' in text[3] and '-11.50' in text[3]


def test_network_table_of_two_bridges(tmp_path):
    """Two bridges (two drives on 'creek', one on 'sim_bridge') and a bridge registry that
    also names a bridge never crossed: network.csv / network.txt, one row each, the text
    table also on stdout."""
    root = tmp_path / 'archive'
    for i, (bridge, rel) in enumerate([('sim_bridge', 'a/drive0'), ('creek', 'a/drive1'),
                                       ('creek', 'b/drive2')]):
        msgs = recorder_bag(tmp_path / f'ref{i}', speed=8.0 + i, crossings=1, seed=i)
        shutil.rmtree(tmp_path / f'ref{i}')
        write_drive(root / rel, _shift(msgs, (i + 1) * T_DRIVE_S * 1_000_000_000, bridge), 'zstd')
    registry = tmp_path / 'bridges.yaml'
    registry.write_text('sim_bridge: 15.0\ncreek: 15.0\nold_mill: 31.5\n')
    out = tmp_path / 'out'
    with ProcGroup(tmp_path) as group:
        proc = group.ros2_run('cp_estimator', 'fleet', str(root), '--workers', '2', '--out', str(out),
                              '-p', f'bridges.file={registry}', name='fleet')
        assert proc.wait(timeout=180) == 0, proc.report()
        stdout = proc.stdout()
    rows = (out / 'network.csv').read_text().splitlines()
    assert len(rows) == 4, rows
    got = {r.split(',')[1]: r.split(',') for r in rows[1:]}
    assert set(got) == {'sim_bridge', 'creek', 'old_mill'}
    assert got['creek'][4] == '2' and got['sim_bridge'][4] == '1' and got['old_mill'][4] == '0'
    assert got['old_mill'][2:4] == ['31.5', 'bridges.file']
    assert got['creek'][12].endswith('Z') and got['creek'][12][:2] == '20'   # ISO UTC of t_exit
    text = (out / 'network.txt').read_text()
    assert text.startswith('network: 3 bridges') and text.strip() in stdout
    assert 'old_mill' in text.splitlines()[-1] or 'old_mill' in text
