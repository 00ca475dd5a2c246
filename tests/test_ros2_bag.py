"""`ros2 bag info` and `ros2 bag play` of the workspace launcher (machines without ros2cli).

These run scripts/ros2_launcher.py directly (not whatever `ros2` is on PATH). The play test
is the product's loop: a recorded drive played into a live estimator
(`ros2 run cp_estimator estimator`) must give the crossing reports `replay BAG --json` gives
(a background job, ros_helpers.background_fixture, started when the tests are collected).
"""
import importlib.util
import json
import os
import subprocess
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('rclpy')
pytest.importorskip('rosbags')

from ros_helpers import (ROOT, Proc, ProcGroup, background_fixture, isolated_env,  # noqa: E402
                         wait_for_line)
from test_compression import write_drive  # noqa: E402
from test_replay_fast import recorder_bag  # noqa: E402

from cp_msgs_py import topics  # noqa: E402

LAUNCHER = os.path.join(ROOT, 'scripts', 'ros2_launcher.py')


def launcher_module():
    spec = importlib.util.spec_from_file_location('ros2_launcher', LAUNCHER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _drive_bag(tmp):
    msgs = recorder_bag(tmp / 'ref', speed=10.0, crossings=1, seed=3)
    return write_drive(tmp / 'drive', msgs, 'zstd'), msgs


@pytest.fixture(scope='module')
def drive_bag(tmp_path_factory):
    return _drive_bag(tmp_path_factory.mktemp('drive'))


def test_bag_info_prints_what_ros2bag_prints(drive_bag):
    bag, msgs = drive_bag
    r = subprocess.run([sys.executable, LAUNCHER, 'bag', 'info', str(bag)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    n_imu = sum(1 for m in msgs if m[0] == topics.BODY_IMU_TOPIC)
    for needle in ('Files:             drive.mcap', 'Storage id:        mcap', 'Bag size:',
                   'Duration:', 'Start:', 'End:', f'Messages:          {len(msgs)}',
                   f'Topic: {topics.BODY_IMU_TOPIC} | Type: sensor_msgs/msg/Imu | Count: {n_imu} '
                   '| Serialization Format: cdr'):
        assert needle in out, out
    # a bare .mcap (from its summary) and an error in one line
    r2 = subprocess.run([sys.executable, LAUNCHER, 'bag', 'info', str(bag / 'drive.mcap')],
                        capture_output=True, text=True, timeout=60)
    assert r2.returncode == 0 and f'Messages:          {len(msgs)}' in r2.stdout
    r3 = subprocess.run([sys.executable, LAUNCHER, 'bag', 'info', str(bag / 'nope')],
                        capture_output=True, text=True, timeout=60)
    assert r3.returncode != 0 and len(r3.stderr.strip().splitlines()) == 1, r3.stderr


def test_play_offers_the_recorded_qos(drive_bag):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rosbags.rosbag2 import Reader
    mod = launcher_module()
    bag, _ = drive_bag
    with Reader(bag) as reader:
        (imu_conn,) = [c for c in reader.connections if c.topic == topics.BODY_IMU_TOPIC]
        q = mod._rclpy_qos(list(imu_conn.ext.offered_qos_profiles), imu_conn.topic)
    assert q.reliability == ReliabilityPolicy.RELIABLE
    assert q.durability == DurabilityPolicy.VOLATILE
    assert q.depth == 8000                      # the contract's 4 s of samples, as recorded


def _play_live_run(tmp_path):
    """The drive (its own copy) replayed offline, then played into a live estimator:
    (replay's crossings, the live crossings)."""
    bag, msgs = _drive_bag(tmp_path)
    offline = subprocess.run(['ros2', 'run', 'cp_estimator', 'replay', str(bag), '--json'],
                             capture_output=True, text=True, env=isolated_env(), timeout=120)
    assert offline.returncode == 0, offline.stderr
    want = [r for r in (json.loads(ln) for ln in offline.stdout.splitlines() if ln.startswith('{'))
            if r.get('kind') == 'crossing']
    assert len(want) == 1
    reports = tmp_path / 'live.jsonl'
    with ProcGroup(tmp_path) as group:
        est = group.ros2_run('cp_estimator', 'estimator', '--ros-args', '-p',
                             f'report_jsonl:={reports}')
        assert wait_for_line(est, 'estimating CP response', 30), group.report()
        play = Proc([sys.executable, LAUNCHER, 'bag', 'play', str(bag), '--rate', '1.0',
                     '--delay', '4.0'], isolated_env(), group.workdir, 'play')
        group.procs.append(play)
        assert play.wait(timeout=60) == 0, group.report()
        assert f'played {len(msgs)} messages of 3 topics' in play.stderr(), group.report()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (reports.exists() and reports.read_text().strip()):
            time.sleep(0.1)
        live = [r for r in (json.loads(ln) for ln in reports.read_text().splitlines() if ln.strip())
                if r.get('kind') == 'crossing'] if reports.exists() else []
        assert len(live) == 1, group.report()
    return want, live


play_live_run = background_fixture('play_live_run', _play_live_run)


def test_play_into_the_live_estimator_gives_the_replay_reports(play_live_run):
    want, live = play_live_run
    for key in ('crossing_index', 'f_cp_hz', 'f_axle_hz', 'f_body_hz', 'n_samples', 't_enter',
                't_exit', 'valid', 'speed_mps', 'bridge_id'):
        assert live[0][key] == want[0][key], (key, live[0][key], want[0][key])


def test_play_loop_until_ctrl_c(play_loop_run):
    """--loop replays the bag again and again (at --rate 20 a pass of the position topic
    takes 0.2 s); SIGINT ends it cleanly with the count of what was played (the run and its
    checks: _play_loop, a background job)."""


def _play_loop(tmp_path):
    import signal
    bag, msgs = _drive_bag(tmp_path)
    n_pos = sum(1 for m in msgs if m[0] == topics.POSITION_TOPIC)
    with ProcGroup(tmp_path) as group:
        play = Proc([sys.executable, LAUNCHER, 'bag', 'play', str(bag), '--rate', '20', '--loop',
                     '--topics', topics.POSITION_TOPIC], isolated_env(), group.workdir, 'loop')
        group.procs.append(play)
        time.sleep(4.0)
        play.p.send_signal(signal.SIGINT)
        assert play.wait(timeout=20) == 0, play.report()
        err = play.stderr()
    played = int(err.split('played ')[1].split()[0])
    assert played > 2 * n_pos, err
    assert 'Traceback' not in err


play_loop_run = background_fixture('play_loop_run', _play_loop)
