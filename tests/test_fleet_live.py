"""Fleet scale, live: several namespaced vehicles at once through one estimator and one recorder.

Each vehicle is one ``ros2 run cp_sim bridge_pass --ros-args -r __ns:=/VEHICLE`` process; the
estimator discovers the namespaces from the graph and the recorder records every vehicle's
topics. Each bridge_pass waits for 2 subscribers on each of its topics (estimator and
recorder) before it publishes, so nothing is published into an unmatched reader.

Checks (contract v2, vehicles are namespaces):

* every crossing is reported exactly once, with its vehicle's ``vehicle_id`` and a valid f_cp
  within 1.5 % of the FE f1 that bridge_pass publishes (``bridge_modes_hz``);
* the estimator received, per vehicle, every message that vehicle published;
* the bag (recorder) holds every vehicle's messages: per topic, count = published.

Two vehicles at different speeds (/truck1, /truck2) and four at once (/v1 ... /v4). The
processes are real (``ros2 run``) on the session's isolated DDS domain; smooth road, short
approach and run-out. Real-time factors: RTF_* below. bench/bench_vehicles.py measured
1..6 vehicles at real time lossless on the 2-core dev machine (7 and 8 were not: CPU
starvation, see its docstring). These tests check the fleet's function, not that capacity:
both put the load of 2 vehicles at real time (8 k IMU messages/s into each node) on the
machine, a third of what was measured lossless, so that a CI host shared with other work
keeps the margin (at twice this load, with one core taken by other work, 1 run in 8 lost an
IMU burst to CPU starvation). A loss fails the test, naming the topic and node where it was
lost. The speeds are 4-7 m/s (a pass of 4.75 s at most; f_cp of a smooth-road crossing is
within 0.6 % of f1 up to 6 m/s, 0.85 % at 8 m/s). The tests take ~10 and ~15 s.
"""
import json
import time

import pytest

from ros_helpers import ProcGroup, wait_background_idle, wait_for_line

pytestmark = pytest.mark.ros

F1_TOLERANCE = 0.015
RTF_TWO = 1.0   # 2 vehicles x 2 IMUs x 2 kHz x 1 = 8 k IMU msg/s into each of estimator, recorder
RTF_FOUR = 0.5  # 4 vehicles x 2 IMUs x 2 kHz x 0.5 = 8 k IMU msg/s: the same load
STREAM_KEYS = {'vehicle/body/imu': 'body', 'vehicle/axle/imu': 'axle',
               'vehicle/position': 'position'}


def fleet_run(work, vehicles, rtf, approach_m=2.0, runout_m=2.0, budget_s=90.0):
    """Start recorder + estimator, then one bridge_pass per (namespace, speed) at once.

    Returns the published summaries per vehicle, the estimator's crossing lines, its exit
    counts and the recorder's counts (and the whole group's log for messages). The graph
    runs of other tests in the background are done first: this load is the test's alone."""
    wait_background_idle()
    reports = work / 'live.jsonl'
    with ProcGroup(work) as group:
        recorder = group.ros2_run('cp_estimator', 'recorder', '--ros-args',
                                  '-p', f'output_dir:={work}', '-p', 'bag_name:=bag')
        estimator = group.ros2_run('cp_estimator', 'estimator', '--ros-args',
                                   '-p', f'report_jsonl:={reports}')
        # the vehicles start meanwhile: each waits for both nodes before it publishes
        sims = {}
        for ns, speed in vehicles:
            sims[ns] = group.ros2_run(
                'cp_sim', 'bridge_pass', '--ros-args', '-r', f'__ns:=/{ns}',
                '-p', f'speed_mps:={float(speed)}', '-p', 'roughness_class:=smooth',
                '-p', f'real_time_factor:={float(rtf)}', '-p', f'approach_m:={approach_m}',
                '-p', f'runout_m:={runout_m}', '-p', 'min_subscribers:=2',
                '-p', 'wait_for_subscribers_s:=60.0', name=f'sim_{ns}')
        assert wait_for_line(estimator, 'estimating CP response', 40), group.report()
        assert wait_for_line(recorder, 'recording', 40), group.report()
        deadline = time.monotonic() + budget_s
        for ns, sim in sims.items():
            rc = sim.wait(timeout=max(1.0, deadline - time.monotonic()))
            assert rc == 0, f'bridge_pass /{ns} rc={rc}\n' + group.report()
        published = {ns: sim.last_json() for ns, sim in sims.items()}
        # the last crossing is cut at exit + run-out: wait for one report per vehicle
        want = len(vehicles)
        for _ in range(200):
            if len(_crossings(reports)) >= want:
                break
            time.sleep(0.1)
        time.sleep(0.5)  # a duplicate would come right after: give it the chance
        recorder.stop(grace=30)
        estimator.stop(grace=30)
        received = _last_json(estimator.out_path)
        recorded = _last_json(recorder.out_path)
    log = _log(group)
    return dict(published=published, crossings=_crossings(reports), received=received,
                recorded=recorded, log=log)


def _log(group):
    """group.report() for stopped processes (their output files are closed)."""
    out = []
    for p in group.procs:
        with open(p.out_path) as fo, open(p.err_path) as fe:
            out.append(f'--- {p.name} (rc={p.p.poll()})\n--- stdout\n{fo.read()[-3000:]}'
                       f'\n--- stderr\n{fe.read()[-3000:]}')
    return '\n'.join(out)


def _last_json(path):
    """The last JSON object line of a (stopped) process's stdout file, {} if none."""
    with open(path) as fh:
        lines = [x for x in fh if x.startswith('{')]
    return json.loads(lines[-1]) if lines else {}


def _crossings(path):
    if not path.exists():
        return []
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    return [r for r in lines if r.get('kind') == 'crossing']


def check_fleet(run, vehicles):
    published, log = run['published'], run['log']
    f1 = published[vehicles[0][0]]['bridge_modes_hz'][0]
    assert f1 == pytest.approx(5.659, abs=0.001)
    # every crossing exactly once, each with its vehicle's id, valid, f_cp within 1.5 % of f1
    by_vehicle = {}
    for r in run['crossings']:
        by_vehicle.setdefault(r['vehicle_id'], []).append(r)
    assert sorted(by_vehicle) == sorted(ns for ns, _ in vehicles), (
        [(r['vehicle_id'], r['valid'], r.get('reason')) for r in run['crossings']], log)
    for ns, _ in vehicles:
        (r,) = by_vehicle[ns]
        assert r['valid'], (ns, r.get('reason'), r)
        assert abs(r['f_cp_hz'] - f1) / f1 < F1_TOLERANCE, (ns, r['f_cp_hz'], f1)
    # no message lost at the estimator (per vehicle) or the recorder (per topic)
    received = run['received']['received']
    per_vehicle = received['by_vehicle']
    recorded = run['recorded']['counts']
    lost_est, lost_rec = {}, {}
    for ns, _ in vehicles:
        for topic, n in published[ns]['published'].items():
            if not topic.startswith(f'/{ns}/'):
                continue  # /sim/bridge_modes: below
            got = per_vehicle.get(ns, {}).get(STREAM_KEYS[topic[len(ns) + 2:]], 0)
            if got != n:
                lost_est[topic] = n - got
            if recorded.get(topic, 0) != n:
                lost_rec[topic] = n - recorded.get(topic, 0)
    assert not lost_est, f'estimator lost (published - received): {lost_est}\n{received}'
    assert not lost_rec, f'recorder lost (published - written): {lost_rec}\n{recorded}'
    # /sim/bridge_modes is latched (KEEP_LAST 1, the current value, not a vehicle's data): each
    # bridge_pass publishes the same FE modes once, and a depth-1 reader may keep only the last
    assert 1 <= recorded['/sim/bridge_modes'] <= len(vehicles), recorded
    assert recorded['/cp/crossing_report'] == len(vehicles), recorded
    assert received['reports'] == len(vehicles)


def test_two_vehicles_at_different_speeds(tmp_path):
    vehicles = [('truck1', 4.0), ('truck2', 6.0)]
    run = fleet_run(tmp_path, vehicles, rtf=RTF_TWO)
    check_fleet(run, vehicles)


def test_four_vehicles_at_once(tmp_path):
    vehicles = [('v1', 4.0), ('v2', 5.0), ('v3', 6.0), ('v4', 7.0)]
    run = fleet_run(tmp_path, vehicles, rtf=RTF_FOUR)
    check_fleet(run, vehicles)
