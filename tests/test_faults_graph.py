"""The live graph under faults: bad data into the running estimator, an estimator
restarted mid-run, bridge_pass without subscribers.

All processes run through ``ros2 run`` on the session's isolated DDS domain. Bad data
is played from a synthetic bag (tests/fault_helpers.py ``play``) to the real
estimator node, whose reports are read from its ``report_jsonl`` file. That run is a background
job (ros_helpers.background_fixture), started when the tests are collected.
"""
import json
import os
import signal
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fault_helpers as fh  # noqa: E402
from fault_helpers import reports_in  # noqa: E402
from ros_helpers import (Proc, ProcGroup, background_fixture, isolated_env,  # noqa: E402
                         wait_for_line)

pytest.importorskip('rclpy')
pytestmark = pytest.mark.ros

# (replay covers every fault; the live node gets one of each kind: samples, streams,
# position, bridge id)
LIVE_FAULTS = {'nan': 'non-finite', 'no_axle': 'no axle samples', 'position_stops': 'cut short',
               'position_back': 'went back', 'unknown_bridge': 'unknown bridge id'}


def _reports(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [r for r in map(json.loads, filter(str.strip, f)) if r.get('kind') != 'bridge_state']


def _wait_reports(path, n, proc, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.p.poll() is None:
        if len(_reports(path)) >= n:
            return True
        time.sleep(0.05)
    return len(_reports(path)) >= n


def _good(r, f1=fh.F1_HZ):
    return r['valid'] is True and r['reason'] == '' and abs(r['f_cp_hz'] - f1) < 0.3


def _live_bad_data(tmp_path):
    plan = [(fh.GOOD_SPEED, None)]
    for fault in LIVE_FAULTS:
        plan += [(fh.GOOD_SPEED, fault), (fh.GOOD_SPEED, None)]
    events, windows = fh.drive(plan)
    bag = fh.write_bag(str(tmp_path / 'live'), events)
    jsonl = str(tmp_path / 'reports.jsonl')
    with ProcGroup(tmp_path) as group:
        est = group.ros2_run('cp_estimator', 'estimator', '--ros-args', '-p',
                             f'report_jsonl:={jsonl}')
        player = Proc([sys.executable, os.path.join(fh.HERE, 'fault_helpers.py'), 'play', bag,
                       '--rate-factor', '2'], isolated_env(), group.workdir, 'player')
        group.procs.append(player)
        assert player.wait(timeout=120) == 0, group.report()
        assert player.last_json()['acked'], group.report()
        # (the estimator may lag the player by seconds on a loaded machine)
        assert _wait_reports(jsonl, len(plan), est, timeout=60), group.report()
        assert est.p.poll() is None, 'the estimator stopped\n' + group.report()
        est.p.send_signal(signal.SIGINT)
        assert est.wait(timeout=20) == 0, group.report()
        report = group.report()
    reports = _reports(jsonl)
    assert len(reports) == len(plan), report
    for k, (_, fault) in enumerate(plan):
        (r,) = reports_in(reports, windows[k])
        if fault is None:
            assert _good(r), (k, r, report)
        else:
            assert r['valid'] is False and r['f_cp_hz'] is None, (fault, r)
            assert LIVE_FAULTS[fault] in r['reason'], (fault, r)
    assert 'Traceback' not in report


live_bad_data_run = background_fixture('live_bad_data_run', _live_bad_data)


def test_live_estimator_reports_bad_crossings_and_keeps_going(live_bad_data_run):
    """(the checks are in the job, _live_bad_data)"""


def _restart_run(tmp):
    """Pass 1 (1 m/s, 15 s on the bridge) is interrupted by an estimator restart: the new
    estimator starts as the old one is stopped, ~2 s into the pass, and must be up while the
    pass is still on the bridge (on a loaded machine a start-up takes seconds). A background
    job (ros_helpers.background_fixture)."""
    first, second = str(tmp / 'first.jsonl'), str(tmp / 'second.jsonl')
    sim_args = ['--ros-args', '-p', 'speeds_mps:=[8.0, 1.0, 8.0]', '-p', 'approach_m:=1.0',
                '-p', 'runout_m:=0.5', '-p', 'pass_gap_s:=1.0', '-p', 'real_time_factor:=1.0',
                '-p', 'roughness_class:=smooth', '-p', 'wait_for_subscribers_s:=30.0',
                '-p', 'ack_timeout_s:=3.0']
    with ProcGroup(tmp) as group:
        est1 = group.ros2_run('cp_estimator', 'estimator', '--ros-args', '-p',
                              f'report_jsonl:={first}', name='estimator1')
        sim = group.ros2_run('cp_sim', 'bridge_pass', *sim_args)
        assert _wait_reports(first, 1, est1, timeout=60), group.report()
        time.sleep(5.5)   # pass 1 is on the bridge from ~3.5-4.5 s to ~19 s after this report
        est1.p.send_signal(signal.SIGINT)
        est2 = group.ros2_run('cp_estimator', 'estimator', '--ros-args', '-p',
                              f'report_jsonl:={second}', name='estimator2')
        est1.wait(timeout=20)
        assert sim.wait(timeout=60) == 0, group.report()
        summary = sim.last_json()
        _wait_reports(second, 2, est2, timeout=10)
        time.sleep(0.5)
        est2.p.send_signal(signal.SIGINT)
        est2.wait(timeout=20)
        codes = est1.p.returncode, est2.p.returncode
        report = group.report()
    passes = summary['passes']
    windows = [(p['t_start'], p['t_start'] + p['n_samples'] / 2000.0) for p in passes]
    return dict(first=_reports(first), second=_reports(second), passes=passes,
                windows=windows, f1=summary['bridge_modes_hz'][0], codes=codes, report=report)


restart_run = background_fixture('restart_run', _restart_run)


def test_stopped_estimator_reported_the_crossing_before(restart_run):
    a, passes = restart_run['first'], restart_run['passes']
    assert a and _good(a[0], restart_run['f1']), restart_run['report']
    assert a[0]['t_enter'] == pytest.approx(passes[0]['t_enter'], abs=0.01)
    assert restart_run['codes'][0] == 0, restart_run['report']


def test_stopped_estimator_reports_the_open_crossing_as_cut_short(restart_run):
    a, windows = restart_run['first'], restart_run['windows']
    assert len(a) == 2, restart_run['report']
    assert a[1]['valid'] is False and a[1]['f_cp_hz'] is None, a[1]
    assert 'data ended on the bridge' in a[1]['reason'], a[1]
    assert windows[1][0] <= a[1]['t_enter'] <= windows[1][1]


def test_restarted_estimator_names_the_incomplete_crossing_then_resumes(restart_run):
    b, passes, windows = restart_run['second'], restart_run['passes'], restart_run['windows']
    report = restart_run['report']
    assert 'Traceback' not in report
    assert restart_run['codes'][1] == 0, report
    # says it joined crossing 1 mid-way (its stamps name it), then analyses crossing 2
    assert len(b) == 2, (b, report)
    joined, nxt = b
    assert joined['valid'] is False and joined['f_cp_hz'] is None, joined
    assert 'joined mid-crossing' in joined['reason'], joined
    assert windows[1][0] <= joined['t_enter'] <= joined['t_exit'] <= windows[1][1], \
        (joined, windows)
    first = restart_run['first']
    assert joined['t_enter'] > first[0]['t_exit']
    assert _good(nxt, restart_run['f1']), nxt
    assert nxt['t_enter'] == pytest.approx(passes[2]['t_enter'], abs=0.01)


def _without_subscribers(tmp_path):
    common = ['-p', 'speed_mps:=20.0', '-p', 'approach_m:=0.0', '-p', 'runout_m:=0.0',
              '-p', 'roughness_class:=smooth']
    with ProcGroup(tmp_path) as group:
        t0 = time.monotonic()
        wait = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', '-p',
                              'wait_for_subscribers_s:=2.0', *common, name='waits')
        anyway = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', '-p',
                                'wait_for_subscribers_s:=0.5', '-p',
                                'publish_without_subscribers:=true', '-p',
                                'real_time_factor:=0.0', *common, name='anyway')
        assert wait_for_line(wait, 'waiting up to 2 s', timeout=30), group.report()
        assert wait.wait(timeout=60) == 1, group.report()
        elapsed = time.monotonic() - t0
        assert anyway.wait(timeout=60) == 0, group.report()
        summary = anyway.last_json()
        report = group.report()
        err, out, anyway_err = wait.stderr(), wait.stdout(), anyway.stderr()
    assert elapsed >= 2.0
    assert 'no subscribers after 2 s' in err and 'publish_without_subscribers' in err, err
    assert out.strip() == '' and 'Traceback' not in err
    assert 'publishing without subscribers' in anyway_err, report
    n = 1 + int(15.0 / (20.0 / 2000.0) + 1e-9)
    assert summary['done'] is True
    assert summary['published']['/vehicle/body/imu'] == n, summary
    assert summary['published']['/vehicle/axle/imu'] == n


without_subscribers_run = background_fixture('without_subscribers_run', _without_subscribers)


def test_bridge_pass_without_subscribers(without_subscribers_run):
    """(the run and its checks: _without_subscribers, a background job on a DDS domain of its
    own, where nothing subscribes)"""


MID_STREAM_SIGNALS = (signal.SIGTERM,)


def _mid_stream_runs(tmp_path):
    out = {}
    for sig in MID_STREAM_SIGNALS:
        (tmp_path / sig.name).mkdir()
        out[sig.name] = _stopped_mid_stream(tmp_path / sig.name, sig)
    return out


mid_stream_runs = background_fixture('mid_stream_runs', _mid_stream_runs)


@pytest.mark.parametrize('sig', MID_STREAM_SIGNALS, ids=['SIGTERM'])
def test_recorder_stopped_mid_stream_writes_a_complete_bag(mid_stream_runs, sig):
    """test_recorder stops the recorder after the publisher is done; here the signal
    arrives while 4.2k msg/s are coming in: the bag must still be complete and exact
    (the run and its checks: _stopped_mid_stream, a background job)."""
    assert mid_stream_runs[sig.name] == 'complete'


def _stopped_mid_stream(tmp_path, sig):
    from ruamel.yaml import YAML
    from cp_estimator.bags import reader as bag_io
    from cp_msgs_py import imu, topics
    from test_recorder import start_publisher, start_recorder
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'mid')
        pub = start_publisher(group, duration=4.0)
        mcap = tmp_path / 'out' / 'mid' / 'mid.mcap'
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not mcap.exists() or mcap.stat().st_size == 0):
            time.sleep(0.05)
        time.sleep(1.5)
        rec.p.send_signal(sig)
        assert rec.wait(timeout=20) == 0, group.report()
        result = rec.last_json()
        pub.wait(timeout=40)
        report = group.report()
    assert result['status'] == 'ok', report
    bag_dir = tmp_path / 'out' / 'mid'
    meta = YAML(typ='safe').load((bag_dir / 'metadata.yaml').read_text())
    meta = meta['rosbag2_bagfile_information']
    in_meta = {t['topic_metadata']['name']: t['message_count']
               for t in meta['topics_with_message_count']}
    with bag_io.open_bag(bag_dir, strict=True) as bag:
        in_file = {}
        samples = {t: [] for t in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)}
        for m in bag.messages():
            in_file[m.topic] = in_file.get(m.topic, 0) + 1
            if m.topic in samples:
                samples[m.topic].append(imu.imu_stamp_z_cdr(m.data)[0])
    assert {t: n for t, n in in_meta.items() if n} == in_file == \
        {t: n for t, n in result['counts'].items() if n}, report
    assert meta['message_count'] == sum(in_file.values())
    for topic, stamps in samples.items():
        assert len(stamps) > 1000, (topic, len(stamps))
        k = sorted((s - stamps[0]) // topics.SAMPLE_PERIOD_NS for s in stamps)
        assert k == list(range(k[0], k[0] + len(k))), f'{topic}: holes in what was recorded'
    return 'complete'
