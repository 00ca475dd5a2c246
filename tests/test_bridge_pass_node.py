"""bridge_pass as a real process (``ros2 run cp_sim bridge_pass``) over DDS.

A listener in another process on the session's isolated domain counts what arrives; at
real-time factor 1 every message bridge_pass says it published must be delivered, with
no gap in the 2 kHz stamp sequence. Also: the CLI's error paths (one line, exit code).
"""
import math
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_helpers import ProcGroup  # noqa: E402

pytest.importorskip('rclpy')
from cp_msgs_py import topics  # noqa: E402

pytestmark = pytest.mark.ros

# 15 m bridge at 5 m/s with 5 m approach / 2 m run-out: 22 m = 4.4 s of samples
SHORT_PASS = ['-p', 'speed_mps:=5.0', '-p', 'approach_m:=5.0', '-p', 'runout_m:=2.0',
              '-p', 'real_time_factor:=1.0', '-p', 'wait_for_subscribers_s:=20.0']


def run_pair(tmp_path, sim_args, listener_args=('--idle', '10', '--timeout', '90'),
             sim_timeout=60):
    with ProcGroup(tmp_path) as group:
        listener = group.ros2_run('cp_sim', 'pass_listener', '--json-only', *listener_args)
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', *sim_args)
        try:
            assert sim.wait(timeout=sim_timeout) == 0, group.report()
            assert listener.wait(timeout=30) == 0, group.report()
            return sim.last_json(), listener.last_json(), group.report()
        finally:
            group.stop_all()


def test_every_published_message_is_delivered_at_real_time(tmp_path):
    sent, got, report = run_pair(tmp_path, SHORT_PASS)
    n = 1 + int(math.floor(22.0 / (5.0 / topics.SAMPLE_RATE_HZ) + 1e-9))
    assert sent['published'][topics.BODY_IMU_TOPIC] == n, report
    assert sent['published'][topics.AXLE_IMU_TOPIC] == n, report
    assert sent['published'][topics.POSITION_TOPIC] == -(-n // topics.POSITION_DECIMATION)
    assert sent['all_acked'] is True, report
    for topic in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC, topics.POSITION_TOPIC):
        assert got['received'][topic] == sent['published'][topic], (topic, report)
        assert got['topics'][topic]['gaps'] == 0, (topic, report)
        assert got['topics'][topic]['out_of_order'] == 0, (topic, report)
    assert got['received'][topics.BRIDGE_MODES_TOPIC] == 1
    assert got['bridge_modes_hz'][0] == pytest.approx(5.659, abs=0.01)
    # stamps: sim clock from 0, 2 kHz; body and axle share the grid
    body = got['topics'][topics.BODY_IMU_TOPIC]
    assert body['first_stamp_s'] == 0.0
    assert body['last_stamp_s'] == pytest.approx((n - 1) / topics.SAMPLE_RATE_HZ)
    assert got['topics'][topics.AXLE_IMU_TOPIC]['last_stamp_s'] == body['last_stamp_s']
    # paced at real time: publishing the 4.4 s pass took 4.4 s (more only on a loaded CPU)
    (p,) = sent['passes']
    assert 4.35 < p['wall_s'] < 10.0, report
    assert p['t_enter'] == pytest.approx(1.0, abs=1e-3)       # 5 m at 5 m/s
    assert p['t_exit'] == pytest.approx(4.0, abs=1e-3)        # + 15 m


def test_two_passes_continue_one_clock(tmp_path):
    args = ['-p', 'speeds_mps:=[10.0, 20.0]', '-p', 'approach_m:=2.0', '-p', 'runout_m:=1.0',
            '-p', 'real_time_factor:=2.0', '-p', 'pass_gap_s:=1.0', '-p',
            'wait_for_subscribers_s:=20.0', '-p', 'crack_depth:=0.4']
    sent, got, report = run_pair(tmp_path, args)
    first, second = sent['passes']
    assert second['t_start'] == pytest.approx(first['t_start'] + first['n_samples'] / 2000.0
                                              + 1.0)
    for topic in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC, topics.POSITION_TOPIC):
        assert got['received'][topic] == sent['published'][topic], (topic, report)
        assert got['topics'][topic]['gaps'] == 0, (topic, report)
    assert got['bridge_modes_hz'][0] < 5.659 * 0.95  # damaged bridge


def test_bad_parameter_is_one_line_and_exit_2(tmp_path):
    with ProcGroup(tmp_path) as group:
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', '-p', 'crack_depth:=1.5')
        assert sim.wait(timeout=30) == 2
        err = sim.stderr().strip()
        assert 'Traceback' not in err
        assert err.splitlines()[-1] == ('bridge_pass: error: crack_depth=1.5: must be in '
                                        '[0, 1) (crack depth, fraction of section depth '
                                        '(0 = intact))')


def test_no_subscribers_times_out_with_exit_1(tmp_path):
    with ProcGroup(tmp_path) as group:
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', '-p',
                             'wait_for_subscribers_s:=0.5', '-p', 'speed_mps:=20.0')
        assert sim.wait(timeout=30) == 1
        assert 'no subscribers after 0.5 s' in sim.stderr()
        assert 'Traceback' not in sim.stderr()


def test_help_lists_the_parameters(tmp_path):
    with ProcGroup(tmp_path) as group:
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--help')
        assert sim.wait(timeout=30) == 0
        out = sim.stdout()
        for name in ('speed_mps', 'real_time_factor', 'crack_depth', 'roughness_class'):
            assert name in out


def test_params_yaml_matches_the_declared_parameters():
    yaml = pytest.importorskip('yaml')
    from cp_sim.bridge_pass_node import PARAMS
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'ros2_ws', 'src', 'cp_sim', 'config', 'bridge_pass.yaml')
    with open(path) as f:
        values = yaml.safe_load(f)['bridge_pass']['ros__parameters']
    assert list(values) == [p.name for p in PARAMS]
    for p in PARAMS:
        assert values[p.name] == p.default, p.name
