"""bridge_pass with a route_file as a real process over DDS: a route of two short bridges at
speed; vehicle/position carries the bridges' ids in route order, /sim/bridge_modes one
latched message per bridge (its id in the label, its own FE f1), and the registry is written."""
import os
import sys

import pytest
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_bridge_pass_node import run_pair  # noqa: E402

pytest.importorskip('rclpy')
from cp_msgs_py import topics  # noqa: E402

pytestmark = pytest.mark.ros

ROUTE = {'anchor': {'lat': 53.3, 'lon': -6.2, 'heading_deg': 45.0}, 'lead_in_m': 3.0,
         'bridges': [{'id': 'north', 'span_m': 5.0, 'section': {'depth_m': 0.3},
                      'road_after_m': 6.0},
                     {'id': 'south', 'span_m': 8.0, 'section': {'depth_m': 0.45},
                      'speed_mps': 12.0, 'road_after_m': 3.0}]}


def test_route_of_two_bridges_publishes_their_ids_and_modes(tmp_path):
    route, registry = tmp_path / 'route.yaml', tmp_path / 'bridges.yaml'
    route.write_text(yaml.safe_dump(ROUTE))
    sent, got, report = run_pair(tmp_path, [
        '-p', f'route_file:={route}', '-p', f'registry_out:={registry}', '-p', 'speed_mps:=10.0',
        '-p', 'real_time_factor:=2.0', '-p', 'wait_for_subscribers_s:=20.0'])
    assert got['position_frame_ids'] == ['north', 'south'], report
    assert set(got['bridge_modes_by_id']) == {'north', 'south'}, report
    assert got['bridge_modes_by_id'] == sent['bridge_modes_by_id']
    f1 = {k: v[0] for k, v in sent['bridge_modes_by_id'].items()}
    assert f1['north'] > f1['south'] > 5.0       # 5 m x 0.3 m: ~23 Hz, 8 m x 0.45 m: ~13 Hz
    assert got['received'][topics.BRIDGE_MODES_TOPIC] == 2
    for topic in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC, topics.POSITION_TOPIC):
        assert got['received'][topic] == sent['published'][topic], (topic, report)
        assert got['topics'][topic]['gaps'] == 0, (topic, report)
    (p,) = sent['passes']
    assert [b['bridge_id'] for b in p['bridges']] == ['north', 'south']
    assert [b['speed_mps'] for b in p['bridges']] == [10.0, 12.0]
    north, south = p['bridges']
    assert north['t_enter'] < north['t_exit'] < south['t_enter'] < south['t_exit']
    reg = yaml.safe_load(registry.read_text())
    assert {k: v['span_m'] for k, v in reg.items()} == {'north': 5.0, 'south': 8.0}


def test_bad_route_file_is_one_line_and_exit_2(tmp_path):
    from ros_helpers import ProcGroup
    route = tmp_path / 'route.yaml'
    route.write_text(yaml.safe_dump({'bridges': [{'id': 'a', 'span_m': 5.0, 'colour': 1}]}))
    with ProcGroup(tmp_path) as group:
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', '-p', f'route_file:={route}')
        assert sim.wait(timeout=60) == 2, group.report()
        err = sim.stderr().strip()
    assert 'Traceback' not in err
    err = err.splitlines()[-1]
    assert err.startswith("bridge_pass: error: route_file='") and 'colour: unknown key' in err
