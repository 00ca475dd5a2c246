"""bridge_pass as a real process (``ros2 run cp_sim bridge_pass``) over DDS.

A listener in another process on the session's isolated domain counts what arrives; at
real-time factor 1 every message bridge_pass says it published must be delivered, with
no gap in the 2 kHz stamp sequence. Also: the CLI's error paths (one line, exit code). The
runs over DDS are background jobs (ros_helpers.background_fixture), started when the tests are
collected, each on a DDS domain of its own.
"""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_helpers import ProcGroup, background_fixture  # noqa: E402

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


real_time_run = background_fixture('real_time_run', run_pair, SHORT_PASS)


def test_every_published_message_is_delivered_at_real_time(real_time_run):
    sent, got, report = real_time_run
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


two_passes_run = background_fixture('two_passes_run', run_pair, [
    '-p', 'speeds_mps:=[10.0, 20.0]', '-p', 'approach_m:=2.0', '-p', 'runout_m:=1.0',
    '-p', 'real_time_factor:=2.0', '-p', 'pass_gap_s:=1.0', '-p',
    'wait_for_subscribers_s:=20.0', '-p', 'crack_depth:=0.4'])


def test_two_passes_continue_one_clock(two_passes_run):
    sent, got, report = two_passes_run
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
        for name in ('speed_mps', 'real_time_factor', 'crack_depth', 'roughness_class',
                     'imu_rate_hz', 'fix_rate_hz', 'wheelbase_m', '__ns:=/VEHICLE'):
            assert name in out


def test_params_yaml_matches_the_declared_parameters():
    yaml = pytest.importorskip('yaml')
    from cp_sim.bridge_pass.node import PARAMS
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'ros2_ws', 'src', 'cp_sim', 'config', 'bridge_pass.yaml')
    with open(path) as f:
        values = yaml.safe_load(f)['bridge_pass']['ros__parameters']
    assert list(values) == [p.name for p in PARAMS]
    for p in PARAMS:
        assert values[p.name] == p.default, p.name


def test_params_yaml_is_generated_from_the_table():
    from cp_sim.bridge_pass.config import default_params_yaml
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'ros2_ws', 'src', 'cp_sim', 'config', 'bridge_pass.yaml')
    with open(path) as f:
        assert f.read() == default_params_yaml(), (
            'regenerate: python -m cp_sim.bridge_pass.config > config/bridge_pass.yaml')


# --- the table's cross-parameter rules (no processes) ------------------------------------

def test_per_imu_lists_and_pass_lists():
    from cp_sim.bridge_pass.config import per_imu, validate
    cfg = validate({'imu_rate_hz': [500.0, 1000.0], 'imu_drop_probability': [0.0, 0.1, 0.2, 0.3],
                    'speed_range_mps': [2.0, 8.0], 'n_passes': 5,
                    'crack_depths': [0.0, 0.0, 0.2, 0.3, 0.4]})
    assert per_imu(cfg, 'imu_rate_hz') == {'body': 500.0, 'axle': 1000.0, 'rear_body': 500.0,
                                           'rear_axle': 1000.0}
    assert per_imu(cfg, 'imu_drop_probability')['rear_axle'] == 0.3
    assert per_imu(cfg, 'imu_jitter_s') == dict.fromkeys(per_imu(cfg, 'imu_jitter_s'), 0.0)
    assert len(cfg['speeds']) == 5 and all(2.0 <= v <= 8.0 for v in cfg['speeds'])
    assert validate({'speed_range_mps': [2.0, 8.0], 'n_passes': 5})['speeds'] == cfg['speeds']
    assert cfg['crack_depth_per_pass'] == [0.0, 0.0, 0.2, 0.3, 0.4]
    assert validate({})['crack_depth_per_pass'] == [0.0]


# --- over DDS: what a subscriber of the vehicle receives ----------------------------------

FAST_PASS = ['-p', 'speed_mps:=20.0', '-p', 'approach_m:=1.0', '-p', 'runout_m:=0.5',
             '-p', 'real_time_factor:=1.0', '-p', 'wait_for_subscribers_s:=20.0']
N_FAST = 1 + int(math.floor(16.5 / (20.0 / topics.SAMPLE_RATE_HZ) + 1e-9))   # 1651


def run_probe(tmp_path, sim_args, vehicle='-'):
    probe_py = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'vehicle_probe.py')
    done = os.path.join(str(tmp_path), 'sim_done')
    with ProcGroup(tmp_path) as group:
        probe = group.ros2_run_plain([sys.executable, probe_py, vehicle, '--idle', '3',
                                      '--timeout', '60', '--done-file', done], 'probe')
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', *sim_args)
        try:
            assert sim.wait(timeout=60) == 0, group.report()
            open(done, 'w').close()
            assert probe.wait(timeout=30) == 0, group.report()
            return sim.last_json(), probe.last_json(), group.report()
        finally:
            group.stop_all()


fix_only_run = background_fixture('fix_only_run', run_probe, FAST_PASS + [
    '-r', '__ns:=/truck1', '-p', 'publish_position:=false', '-p', 'fix_rate_hz:=20.0',
    '-p', 'fix_noise_m:=0.5', '-p', 'geo_anchor:=[47.0, 8.0]', '-p', 'bridge_heading_deg:=30.0'],
    'truck1')


def test_namespaced_fix_only_vehicle(fix_only_run):
    from cp_msgs_py import geo
    sent, got, report = fix_only_run
    body, fix = '/truck1/vehicle/body/imu', '/truck1/vehicle/fix'
    assert sent['namespace'] == '/truck1'
    assert set(sent['published']) == {body, '/truck1/vehicle/axle/imu', fix,
                                      topics.BRIDGE_MODES_TOPIC}, report
    assert sent['published'][body] == N_FAST
    for topic in (body, '/truck1/vehicle/axle/imu', fix):
        assert got[topic]['count'] == sent['published'][topic], (topic, report)
    assert got['/truck1/vehicle/position']['count'] == 0
    assert sent['published'][fix] == 1 + int(16.5 / 20.0 * 20.0 + 1e-9)     # 20 Hz over 0.825 s
    # the fixes map back onto the bridge axis: 20 m/s from 1 m before the entry
    lat, lon = np.array(got[fix]['x']), np.array(got[fix]['z'])
    t = np.array(got[fix]['stamps_ns']) / 1e9
    exit_ = geo.from_local_m(15.0 * math.sin(math.radians(30)), 15.0 * math.cos(math.radians(30)),
                             47.0, 8.0)
    along, cross = geo.along_track_m(lat, lon, (47.0, 8.0), (float(exit_[0]), float(exit_[1])))
    assert np.std(along - (-1.0 + 20.0 * t)) < 1.0 and np.std(cross) < 1.0
    assert abs(np.mean(along - (-1.0 + 20.0 * t))) < 0.5


# two passes at random speeds, on wandering tracks, the crack appears in the second
half_car_run = background_fixture('half_car_run', run_probe, FAST_PASS + [
    '-p', 'vehicle_model:=half_car', '-p', 'wheelbase_m:=4.0',
    '-p', 'speed_range_mps:=[18.0, 22.0]', '-p', 'n_passes:=2',
    '-p', 'crack_depths:=[0.0, 0.4]', '-p', 'wheel_path_wander_m:=0.3', '-p', 'pass_gap_s:=0.5'])


def test_half_car_publishes_four_imus(half_car_run):
    sent, got, report = half_car_run
    passes = sent['passes']
    assert [p['crack_depth'] for p in passes] == [0.0, 0.4]
    assert all(18.0 <= p['speed_mps'] <= 22.0 for p in passes)
    assert passes[0]['lateral_offset_m'] != passes[1]['lateral_offset_m']
    assert sent['published'][topics.BRIDGE_MODES_TOPIC] == 2      # the latched modes change
    assert sent['vehicle']['wheelbase_m'] == 4.0
    for p in passes:   # the front axle runs to L + wheelbase + runout
        assert p['n_samples'] == 1 + int(math.floor(
            20.5 / (p['speed_mps'] / topics.SAMPLE_RATE_HZ) + 1e-9))
    n = sum(p['n_samples'] for p in passes)
    imus = [topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC, topics.REAR_BODY_IMU_TOPIC,
            topics.REAR_AXLE_IMU_TOPIC]
    for topic in imus:
        assert sent['published'][topic] == n, (topic, report)
        assert got[topic]['count'] == n, (topic, report)
        assert got[topic]['stamps_ns'] == got[topics.BODY_IMU_TOPIC]['stamps_ns']
    assert got[topics.REAR_BODY_IMU_TOPIC]['frame_id'] == topics.REAR_BODY_IMU_FRAME_ID
    assert got[topics.REAR_AXLE_IMU_TOPIC]['frame_id'] == topics.REAR_AXLE_IMU_FRAME_ID
    assert got[topics.POSITION_TOPIC]['count'] == sent['published'][topics.POSITION_TOPIC]
    # vehicle/position is the front axle: from -approach to L + wheelbase + runout
    xs = got[topics.POSITION_TOPIC]['x']
    assert xs[0] == pytest.approx(-1.0) and 19.38 < xs[-1] <= 19.5


# body: 500 Hz, 10 % dropped, clock 0.3 s ahead, 0.1 ms jitter; axle: 2 kHz pitched 5 deg
imperfections_run = background_fixture('imperfections_run', run_probe, FAST_PASS + [
    '-p', 'imu_rate_hz:=[500.0, 2000.0]', '-p', 'imu_drop_probability:=[0.1, 0.0]',
    '-p', 'imu_clock_offset_s:=[0.3, 0.0]', '-p', 'imu_jitter_s:=[1e-4, 0.0]',
    '-p', 'imu_mount_pitch_deg:=[0.0, 5.0]', '-p', 'position_error_m:=1.0',
    '-p', 'realism_seed:=4'])


def test_imperfections_reach_the_subscriber(imperfections_run):
    sent, got, report = imperfections_run
    body, axle = got[topics.BODY_IMU_TOPIC], got[topics.AXLE_IMU_TOPIC]
    n500 = 1 + (N_FAST - 1) // 4
    dropped = sent['dropped'][topics.BODY_IMU_TOPIC]
    assert body['count'] == sent['published'][topics.BODY_IMU_TOPIC] == n500 - dropped, report
    assert abs(dropped - 0.1 * n500) < 4 * math.sqrt(n500 * 0.1 * 0.9), dropped
    st = np.array(body['stamps_ns']) / 1e9
    assert np.median(np.diff(st)) == pytest.approx(1 / 500.0, abs=2e-4)
    assert st[0] == pytest.approx(0.3, abs=1e-3)          # the body clock's offset
    # the 2 kHz axle IMU: every sample, on the exact grid, x = -sin(5 deg) (g + a_z)
    assert axle['count'] == N_FAST
    x, z = np.array(axle['x']), np.array(axle['z'])
    assert np.mean(x) == pytest.approx(-math.sin(math.radians(5.0)) * topics.STANDARD_GRAVITY,
                                       rel=0.02)
    assert np.mean(np.hypot(x, z)) == pytest.approx(topics.STANDARD_GRAVITY, rel=0.02)
    assert body['x'] == [0.0] * body['count']                # level body mount: z only
    # the position is biased by the pass's draw
    bias = sent['passes'][0]['position_bias_m']
    assert bias != 0.0
    assert got[topics.POSITION_TOPIC]['x'][0] == pytest.approx(-1.0 + bias)


def test_default_plan_is_the_contract_grid_and_pitch_zero_keeps_z_only():
    from cp_sim.bridge_pass import sim
    from cp_sim.bridge_pass.config import validate
    n = 101
    t = np.arange(n) / topics.SAMPLE_RATE_HZ
    acc = np.sin(t * 40.0)
    data = sim.PassData(t_s=t, x_m=-1.0 + 20.0 * t, acc_mps2={'body': acc, 'axle': 2 * acc},
                        noise_var={'body': None, 'axle': 1e-4}, frequencies_hz=[5.659])
    start = 7 * topics.SAMPLE_PERIOD_NS
    plan = {st.key: st for st in sim.plan_streams(validate({}), data, 0, start)}
    assert set(plan) == {'body', 'axle', 'position'}
    for key in ('body', 'axle'):
        assert plan[key].kind == 'z' and plan[key].n_dropped == 0
        assert plan[key].stamps_ns == [start + i * topics.SAMPLE_PERIOD_NS for i in range(n)]
    assert plan['body'].values == (acc.tolist(),)
    assert plan['axle'].noise_var == 1e-4
    assert plan['position'].stamps_ns == plan['body'].stamps_ns[::topics.POSITION_DECIMATION]
    # an explicit pitch of 0 on a resampled stream still publishes z only (today's bytes)
    cfg = validate({'imu_rate_hz': [1000.0], 'imu_mount_pitch_deg': [0.0, 2.0]})
    plan = {st.key: st for st in sim.plan_streams(cfg, data, 0, 0)}
    assert plan['body'].kind == 'z' and plan['axle'].kind == 'xyz'
    assert len(plan['body'].t_s) == 51


def test_ctrl_c_under_a_publish_is_an_interruption_not_an_error(monkeypatch, capsys):
    """Ctrl-C: rclpy's signal handler shuts the context down, and a publish under way then
    raises RCLError ("publisher's context is invalid") before the KeyboardInterrupt is
    delivered. That is the user's interruption (exit 130), not a failure with an error line.
    The same exception while the context is alive stays an error (exit 1)."""
    import rclpy
    from cp_sim.bridge_pass import node as bridge_pass_node

    class Interrupted:
        def __init__(self):
            pass

        def run(self):
            rclpy.shutdown()          # what rclpy's SIGINT handler does
            raise RuntimeError("Failed to publish: publisher's context is invalid")

        def destroy_node(self):
            pass

    class Broken(Interrupted):
        def run(self):
            raise RuntimeError("something else")

    monkeypatch.setattr(bridge_pass_node, 'BridgePass', Interrupted)
    assert bridge_pass_node.main([]) == bridge_pass_node.EXIT_INTERRUPTED == 130
    assert 'error' not in capsys.readouterr().err
    monkeypatch.setattr(bridge_pass_node, 'BridgePass', Broken)
    monkeypatch.delenv('CP_TRACEBACK', raising=False)
    assert bridge_pass_node.main([]) == bridge_pass_node.EXIT_FAILED
    assert 'error: RuntimeError: something else' in capsys.readouterr().err
