"""bridge_pass routes without ROS: the route file's loader (one-line errors), its geometry
(entry/exit distances = spans and roads along the heading), the registry it writes, a route
of 3 bridges of different spans simulated end to end (positions per bridge, each bridge's
modes its own FE f1, continuous streams), and the per-bridge /sim/bridge_modes labels."""
import math
import os

import numpy as np
import pytest
import yaml

from cp_msgs_py import geo
from cp_sim.bridge_pass import config
from cp_sim.bridge_pass import route as rt
from cp_sim.bridge_pass import route_sim

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(ROOT, 'ros2_ws', 'src', 'cp_sim', 'config', 'route_example.yaml')


def closed_form_f1(span_m, depth_m, e=35e9, rho=2500.0):
    """f1 of a simply supported rectangular slab: (pi/L)^2 sqrt(EI / rho A) / 2 pi."""
    return (math.pi / span_m) ** 2 * math.sqrt(e * depth_m ** 2 / (12 * rho)) / (2 * math.pi)


def three_bridges(**top):
    doc = {'anchor': {'lat': 53.3, 'lon': -6.2, 'heading_deg': 90.0}, 'lead_in_m': 6.0,
           'road': {'roughness_class': 'A', 'seed': 3},
           'bridges': [
               {'id': 'b8', 'span_m': 8.0, 'section': {'depth_m': 0.4}, 'speed_mps': 10.0,
                'road_after_m': 14.0},
               {'id': 'b12', 'span_m': 12.0, 'section': {'depth_m': 0.6}, 'speed_mps': 8.0,
                'road_after_m': 10.0, 'crack': {'depth': 0.3, 'from_pass': 1}},
               {'id': 'b20', 'span_m': 20.0, 'section': {'depth_m': 1.0},
                'speed_range_mps': [9.0, 11.0], 'road_after_m': 5.0}]}
    doc.update(top)
    return doc


# --- the loader's errors: one line each -------------------------------------------------

@pytest.mark.parametrize('edit, message', [
    (lambda d: d['bridges'][1].pop('span_m'), 'bridges[1] (b12).span_m: missing (required)'),
    (lambda d: d['bridges'][0].update(lenght=3), 'bridges[0] (b8).lenght: unknown key (allowed: '
     'id, span_m, section, n_elements'),
    (lambda d: d.update(bridgez=[]), 'bridgez: unknown key (allowed: anchor, lead_in_m'),
    (lambda d: d['bridges'][2].update(id='b8'), "bridges[2].id='b8': duplicate bridge id"),
    (lambda d: d['bridges'][0].update(span_m=-5), 'bridges[0] (b8).span_m=-5: must be in (0, 500]'),
    (lambda d: d['bridges'][0].update(damping_ratio=1.0),
     'bridges[0] (b8).damping_ratio=1.0: must be in [0, 1)'),
    (lambda d: d['bridges'][1]['crack'].update(depth=1.2),
     'bridges[1] (b12).crack.depth=1.2: must be in [0, 1)'),
    (lambda d: d['bridges'][1]['crack'].update(depth_per_pass=[0.1]),
     'bridges[1] (b12).crack.depth_per_pass: give depth_per_pass, or depth'),
    (lambda d: d['bridges'][0]['section'].update(colour='red'),
     'bridges[0] (b8).section.colour: unknown key (allowed: depth_m, width_m'),
    (lambda d: d['bridges'][0].update(road_after_m=5000.0),
     'bridges[0] (b8).road_after_m=5000.0: must be in [0, 2000]'),
    (lambda d: d['bridges'][2].update(speed_range_mps=[12.0, 9.0]),
     'bridges[2] (b20).speed_range_mps=[12.0, 9.0]: must be [lo, hi] with lo <= hi'),
    (lambda d: d['anchor'].update(lat=95.0), 'anchor.lat=95.0: must be in [-89, 89]'),
    (lambda d: d['road'].update(roughness_class='Z'), "road.roughness_class='Z': must be one of A"),
    (lambda d: d['bridges'][0].update(span_m='ten'),
     "bridges[0] (b8).span_m='ten': must be a number"),
    (lambda d: d.update(bridges=[]), 'bridges=[]: must be a non-empty list'),
])
def test_loader_errors_are_one_line_naming_key_value_and_range(edit, message):
    doc = three_bridges()
    edit(doc)
    with pytest.raises(rt.RouteError) as err:
        rt.parse_route(doc)
    text = str(err.value)
    assert '\n' not in text
    assert text.startswith(message), text


def test_load_route_names_the_file(tmp_path):
    path = tmp_path / 'r.yaml'
    path.write_text('bridges: [{id: a}]\n')
    with pytest.raises(rt.RouteError, match=r"^route_file='.*r\.yaml': bridges\[0\] \(a\)\.span_m: "
                       'missing'):
        rt.load_route(str(path))
    with pytest.raises(rt.RouteError, match='cannot read it'):
        rt.load_route(str(tmp_path / 'missing.yaml'))


def test_sections_cracks_and_speeds():
    r = rt.parse_route(three_bridges())
    b8, b12, b20 = r.bridges
    assert b8.section.area_m2 == pytest.approx(10 * 0.4)
    assert b8.section.inertia_m4 == pytest.approx(10 * 0.4 ** 3 / 12)
    # no section: the paper's Table 1 slab
    table1 = rt.parse_route({'bridges': [{'id': 'x', 'span_m': 15.0}]}).bridges[0].section
    assert (table1.area_m2, table1.inertia_m4, table1.depth_m) == (7.5, 0.352, 0.75)
    explicit = rt.parse_route({'bridges': [{'id': 'x', 'span_m': 15.0, 'section': {
        'youngs_modulus_pa': 30e9, 'inertia_m4': 0.5, 'mass_per_length_kg_per_m': 20000.0}}]})
    s = explicit.bridges[0].section
    assert (s.youngs_modulus_pa, s.inertia_m4, s.mass_per_length_kg_per_m) == (30e9, 0.5, 20000.0)
    assert [b12.crack.depth_at(k) for k in range(4)] == [0.0, 0.3, 0.3, 0.3]
    cfg = config.validate({'n_passes': 3, 'realism_seed': 5})
    speeds = [route_sim.speeds_mps(cfg, r, k) for k in range(3)]
    assert all(v[:2] == [10.0, 8.0] and 9.0 <= v[2] <= 11.0 for v in speeds)
    assert len({v[2] for v in speeds}) == 3            # drawn per pass
    # no speed anywhere: the node's speed of that pass
    bare = rt.parse_route({'bridges': [{'id': 'x', 'span_m': 15.0}]})
    assert route_sim.speeds_mps(config.validate({'speeds_mps': [3.0, 4.0]}), bare, 1) == [4.0]


# --- geometry and the registry ----------------------------------------------------------

def test_entry_exit_distances_are_the_spans_and_roads_along_the_heading():
    doc = three_bridges()
    doc['bridges'][1]['heading_deg'] = 30.0          # the road turns before b12
    r = rt.parse_route(doc)
    places = rt.places(r)
    assert [p.s_entry_m for p in places] == [6.0, 28.0, 50.0]
    assert [p.s_exit_m - p.s_entry_m for p in places] == [8.0, 12.0, 20.0]
    lat0, lon0 = r.lat_deg, r.lon_deg

    def en(point):
        e, n = geo.to_local_m(point[0], point[1], lat0, lon0)
        return np.array([float(e), float(n)])
    headings = [90.0, 30.0, 30.0]
    for p, h in zip(places, headings):
        d = en(p.exit) - en(p.entry)
        assert np.hypot(*d) == pytest.approx(p.s_exit_m - p.s_entry_m, abs=1e-3)
        assert math.degrees(math.atan2(d[0], d[1])) % 360 == pytest.approx(h, abs=1e-3)
    # the road: b8's exit to b12's entry is 14 m at b12's heading, b12 to b20 10 m
    for a, b, road in ((places[0], places[1], 14.0), (places[1], places[2], 10.0)):
        assert np.hypot(*(en(b.entry) - en(a.exit))) == pytest.approx(road, abs=1e-3)
    assert np.hypot(*en(places[0].entry)) == pytest.approx(6.0, abs=1e-4)   # the lead-in
    # latlon_at on a bridge lies on its axis: geo.along_track_m gives the distance past entry
    lat, lon = rt.latlon_at(r, [30.0, 34.0])
    along, cross = geo.along_track_m(lat, lon, places[1].entry, places[1].exit)
    assert along == pytest.approx([2.0, 6.0], abs=1e-3) and cross == pytest.approx([0, 0], abs=1e-3)


def test_registry_has_each_bridge_in_the_registry_form(tmp_path):
    doc = three_bridges()
    doc['bridges'][0]['design_f1_hz'] = 11.0
    r = rt.parse_route(doc)
    path = tmp_path / 'bridges.yaml'
    assert rt.main([_write(tmp_path, doc), '--registry', str(path)]) == 0
    reg = yaml.safe_load(path.read_text())
    assert list(reg) == ['b8', 'b12', 'b20']
    for (bid, entry), p, b in zip(reg.items(), rt.places(r), r.bridges):
        assert entry['span_m'] == b.span_m
        assert entry['entry'] == pytest.approx(list(p.entry), abs=1e-8)
        assert entry['exit'] == pytest.approx(list(p.exit), abs=1e-8)
        assert entry['deck_depth_m'] == b.section.depth_m
    assert reg['b8']['design_f1_hz'] == 11.0 and 'design_f1_hz' not in reg['b12']


def test_cli_error_is_one_line(tmp_path, capsys):
    assert rt.main([_write(tmp_path, {'bridges': [{'id': 'a', 'span_m': 0}]})]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('route: error: ') and 'span_m=0: must be in (0, 500]' in err
    assert '\n' not in err


def test_example_route_loads_and_scales_its_sections():
    r = rt.load_route(EXAMPLE)
    assert [b.span_m for b in r.bridges] == [10.0, 15.0, 25.0]
    cfg = config.validate({'n_passes': 4})
    f1 = {k: {i: f[0] for i, f in route_sim.bridge_frequencies_hz(cfg, r, k).items()}
          for k in (0, 3)}
    for b in r.bridges:
        assert f1[0][b.id] == pytest.approx(closed_form_f1(b.span_m, b.section.depth_m), rel=2e-3)
    cracked = [b.id for b in r.bridges if b.crack is not None]
    assert cracked == ['rail_25m'] and f1[3]['rail_25m'] < 0.97 * f1[0]['rail_25m']
    intact = ('canal_10m', 'river_15m')
    assert [f1[3][i] for i in intact] == [f1[0][i] for i in intact]


def _write(tmp_path, doc) -> str:
    path = tmp_path / 'route.yaml'
    path.write_text(yaml.safe_dump(doc))
    return str(path)


# --- a route of 3 bridges simulated ROS-free -------------------------------------------

@pytest.fixture(scope='module')
def simulated():
    r = rt.parse_route(three_bridges())
    cfg = config.validate({'n_passes': 2, 'fix_rate_hz': 10.0, 'fix_noise_m': 0.0,
                           'noise_ratio': 0.0})
    return cfg, r, route_sim.simulate_route_pass(cfg, r, 1)


def test_route_pass_positions_per_bridge(simulated):
    cfg, r, rp = simulated
    places = rt.places(r)
    d = rp.data
    assert [s.bridge_id for s in rp.segments] == ['b8', 'b12', 'b20']
    assert rp.segments[0].i0 == 0 and rp.segments[-1].i1 == d.t_s.size
    assert all(a.i1 == b.i0 for a, b in zip(rp.segments, rp.segments[1:]))
    # one clock, one sample grid over the whole route
    assert np.allclose(np.diff(d.t_s), 1 / 2000.0)
    for seg, p in zip(rp.segments, places):
        x = d.x_m[seg.i0:seg.i1]
        s = rp.s_m[seg.i0:seg.i1]
        assert np.allclose(s - x, p.s_entry_m)             # x from this bridge's entry
        assert x[0] < 0 < p.s_exit_m - p.s_entry_m < x[-1]  # it crosses the whole bridge
        assert np.allclose(np.diff(x), seg.speed_mps / 2000.0)
    # the route distance runs on without a jump from the start to the end of the route
    assert rp.s_m[0] == 0.0 and rp.s_m[-1] == pytest.approx(r.length_m, abs=0.01)
    assert np.diff(rp.s_m).min() > 0 and np.diff(rp.s_m).max() <= 10.0 / 2000.0 + 1e-9
    # positions: one stream per bridge, frame id = that bridge, in route order
    plan = route_sim.plan_route_streams(cfg, r, rp, 1, 0)
    pos = [st for st in plan if st.key == 'position']
    assert [st.info['frame_id'] for st in pos] == ['b8', 'b12', 'b20']
    stamps = np.concatenate([st.stamps_ns for st in pos])
    assert np.all(np.diff(stamps) == 5_000_000)            # 200 Hz, continuous over bridges
    # fixes along the route: on b12 they lie on its axis at x from its entry
    (fix,) = [st for st in plan if st.key == 'fix']
    lat, lon = np.array(fix.values[0]), np.array(fix.values[1])
    on = (np.interp(fix.t_s, d.t_s, rp.s_m) > places[1].s_entry_m) & (
        np.interp(fix.t_s, d.t_s, rp.s_m) < places[1].s_exit_m)
    along, cross = geo.along_track_m(lat[on], lon[on], places[1].entry, places[1].exit)
    x_true = np.interp(fix.t_s[on], d.t_s, rp.s_m) - places[1].s_entry_m
    assert on.sum() >= 10 and np.allclose(along, x_true, atol=1e-3)
    assert np.allclose(cross, 0.0, atol=1e-3)


def test_route_modes_are_each_bridges_own_fe_f1(simulated):
    cfg, r, rp = simulated
    by_id = route_sim.bridge_frequencies_hz(cfg, r, 1)
    b8, b12, b20 = r.bridges
    assert by_id['b8'][0] == pytest.approx(closed_form_f1(8.0, 0.4), rel=2e-3)
    assert by_id['b20'][0] == pytest.approx(closed_form_f1(20.0, 1.0), rel=2e-3)
    # b12 is cracked from pass 1 on: below its intact f1
    intact = route_sim.bridge_frequencies_hz(cfg, r, 0)['b12'][0]
    assert intact == pytest.approx(closed_form_f1(12.0, 0.6), rel=2e-3)
    assert by_id['b12'][0] < 0.97 * intact
    assert len({round(f[0], 3) for f in by_id.values()}) == 3
    # each segment's scenario is its own bridge (the crossing's modes are its bridge's)
    for seg in rp.segments:
        assert route_sim.sim.bridge_frequencies_hz(seg.scenario)[0] == pytest.approx(
            by_id[seg.bridge_id][0])


def test_route_streams_are_continuous_where_scenarios_meet(simulated):
    """The vehicle goes on in its state and the road continues: no step at the joins."""
    _, _, rp = simulated
    for stream in ('body', 'axle'):
        a = rp.data.acc_mps2[stream]
        step = np.abs(np.diff(a))
        typical = np.percentile(step, 99)
        for seg in rp.segments[1:]:
            assert step[seg.i0 - 3:seg.i0 + 3].max() < 3 * typical, (stream, seg.bridge_id)


def test_road_period_makes_one_pavement():
    """Two windows of a road with the route's period agree where they overlap."""
    from cp_sim.model.road import RoadParams, generate_profile
    road = RoadParams(seed=2, period_m=1500.0)
    a = generate_profile(road, 0.0, 300.0)
    b = generate_profile(road, 250.0, 1200.0)
    x = np.linspace(255.0, 295.0, 50)
    assert np.allclose(a.r(x), b.r(x), atol=1e-12)


# --- /sim/bridge_modes per bridge id ----------------------------------------------------

def test_modes_label_carries_the_bridge_id():
    pytest.importorskip('rclpy')
    from rclpy.serialization import serialize_message
    from cp_msgs_py import modes
    single = modes.build_bridge_modes([5.659, 22.6])
    assert single.layout.dim[0].label == 'mode_hz'        # a single bridge: as before
    assert modes.parse_bridge_modes_by_id(serialize_message(single)) == ('', [5.659, 22.6])
    msg = modes.build_bridge_modes([3.4], 'rail:25m')
    assert msg.layout.dim[0].label == 'mode_hz:rail:25m'
    for kind in (msg, serialize_message(msg)):
        assert modes.parse_bridge_modes_by_id(kind) == ('rail:25m', [3.4])
        assert modes.parse_bridge_modes(kind) == [3.4]


def test_half_car_route_needs_the_wheelbase_between_bridges():
    cfg = config.validate({'vehicle_model': 'half_car', 'noise_ratio': 0.0})
    short = rt.parse_route({'bridges': [{'id': 'a', 'span_m': 6.0, 'road_after_m': 3.0},
                                        {'id': 'b', 'span_m': 6.0}]})
    with pytest.raises(config.ConfigError) as err:
        route_sim.check(cfg, short)
    assert str(err.value) == ('route_file: bridges[0] (a).road_after_m=3: must be >= the '
                              'wheelbase 4 m (the rear axle leaves a bridge before the front '
                              'one meets the next)')
    ok = rt.parse_route({'lead_in_m': 5.0, 'speed_mps': 10.0,
                         'bridges': [{'id': 'a', 'span_m': 6.0, 'road_after_m': 8.0},
                                     {'id': 'b', 'span_m': 6.0, 'road_after_m': 5.0}]})
    route_sim.check(cfg, ok)
    rp = route_sim.simulate_route_pass(cfg, ok, 0)
    a, b = rp.segments
    wb = 4.0
    # each segment holds its bridge's whole crossing by both axles, rear x = front x - wheelbase
    assert rp.data.x_m[a.i1 - 1] - wb > 6.0 and rp.data.x_m[b.i0] < 0.0
    assert np.allclose(rp.data.rear_x_m, rp.data.x_m - wb)
    assert set(rp.data.acc_mps2) == {'body', 'axle', 'rear_body', 'rear_axle'}
