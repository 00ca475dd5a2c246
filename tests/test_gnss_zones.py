"""GNSS map-matching of bridges closer together than their zones (crossing.gnss.FixTracker,
crossing.vehicles.Vehicle, crossing.zones): overlapping zones are tracked at once, each
bridge's crossing is cut whole, a parallel bridge does not take the fixes of the one driven."""
import numpy as np
import pytest

from cp_estimator.crossing.gnss import FixTracker, parse_registry
from cp_estimator.crossing.segmentation import SegmenterConfig
from cp_estimator.crossing.vehicles import Vehicle
from cp_estimator.crossing.zones import ZoneGate, spans_of
from cp_msgs_py.geo import from_local_m

NS = 1_000_000_000
ANCHOR = (48.137, 11.575)
SPEED = 5.0              # m/s, east along the road from x = -60 m at t = 0
# two bridges on one straight road (east of ANCHOR, metres): b1 0..15, 20 m of road, b2 35..60,
# so b2's zone (from 5 m) starts on b1 and b1's (to 45 m) ends on b2
BRIDGES = {"b1": (0.0, 15.0), "b2": (35.0, 60.0)}


def _registry(bridges, north_m=0.0):
    doc = {}
    for name, (a, b) in bridges.items():
        entry, exit_ = from_local_m(a, north_m, *ANCHOR), from_local_m(b, north_m, *ANCHOR)
        doc[name] = {"entry": [float(v) for v in entry], "exit": [float(v) for v in exit_],
                     "span_m": b - a}
    return doc


def _fixes(rng, duration_s=30.0, rate_hz=10.0, sigma_m=1.0):
    for t in np.arange(0.0, duration_s, 1.0 / rate_hz):
        x = -60.0 + SPEED * t
        lat, lon = from_local_m(x + rng.normal(0, sigma_m), rng.normal(0, sigma_m), *ANCHOR)
        yield int(round(t * NS)), float(lat), float(lon)


def _entry_exit_s(samples, bridge_id, span_m):
    ts = np.array([s for s, b, _ in samples if b == bridge_id]) * 1e-9
    xs = np.array([x for _, b, x in samples if b == bridge_id])
    return float(np.interp(0.0, xs, ts)), float(np.interp(span_m, xs, ts))


def test_overlapping_zones_each_give_a_whole_crossing_one_after_the_other():
    tracker = FixTracker(parse_registry(_registry(BRIDGES)))
    out = []
    for stamp, lat, lon in _fixes(np.random.default_rng(3)):
        out += tracker.add_fix(stamp, lat, lon)
    out += tracker.flush()
    ids = [b for _, b, _ in out]
    # each bridge's samples whole, b1's first (the segmenter cuts one bridge at a time)
    assert ids == ["b1"] * ids.count("b1") + ["b2"] * ids.count("b2") and ids.count("b2") > 0
    for bridge_id, (a, b) in BRIDGES.items():
        t_in, t_out = _entry_exit_s(out, bridge_id, b - a)
        assert t_in == pytest.approx((a + 60.0) / SPEED, abs=0.1)
        assert t_out == pytest.approx((b + 60.0) / SPEED, abs=0.1)
        xs = [x for _, k, x in out if k == bridge_id]
        assert xs[0] < 0.0 and xs[-1] > b - a      # before the entry to past the exit
    assert not tracker.problems


def _drive(positions_from_s=None):
    """(vehicle, its segments, the fixes): the drive along both bridges with 200 Hz IMUs and
    10 Hz fixes; from ``positions_from_s`` on also 50 Hz vehicle/position samples."""
    config = SegmenterConfig(bridge_lengths_m={k: b - a for k, (a, b) in BRIDGES.items()})
    vehicle = Vehicle("bus", config, parse_registry(_registry(BRIDGES)))
    rng = np.random.default_rng(4)
    fixes = list(_fixes(rng))
    k, segments = 0, []
    for stamp in range(0, fixes[-1][0] + 1, NS // 200):
        for stream in ("body", "axle"):
            vehicle.segmenter.add_imu(stream, stamp, (0.0, 0.0, 9.81 + rng.normal(0, 0.01)))
        while k < len(fixes) and fixes[k][0] <= stamp:
            segments += vehicle.add_fix(*fixes[k])
            k += 1
        if positions_from_s is not None and stamp * 1e-9 >= positions_from_s and stamp % (NS // 50) == 0:
            x = -60.0 + SPEED * stamp * 1e-9
            for bridge_id, (a, b) in BRIDGES.items():
                if a - 5.0 <= x <= b + 5.0:
                    segments += vehicle.add_position(stamp, bridge_id, x - a)
                    break
    return vehicle, segments + vehicle.flush(), fixes


def test_vehicle_cuts_both_crossings_complete_from_fixes_and_held_imu():
    _, segments, _ = _drive()
    assert [s.bridge_id for s in segments] == ["b1", "b2"]
    for s in segments:
        a, b = BRIDGES[s.bridge_id]
        assert s.complete, s.reason
        assert s.t_enter_s == pytest.approx((a + 60.0) / SPEED, abs=0.1)
        assert s.t_exit_s == pytest.approx((b + 60.0) / SPEED, abs=0.1)
        assert s.speed_mps == pytest.approx(SPEED, rel=0.03)


@pytest.mark.parametrize("positions_from_s", [0.0, 8.0])
def test_a_vehicle_with_positions_and_fixes_cuts_each_crossing_once(positions_from_s):
    """The simulator's route publishes vehicle/position and vehicle/fix: the positions are the
    vehicle's source from the first one on, its fixes are dropped (an open GNSS zone too), and
    each bridge is cut once, as from the positions alone (without the rule: 5 segments)."""
    vehicle, segments, fixes = _drive(positions_from_s)
    assert [s.bridge_id for s in segments] == ["b1", "b2"]
    assert all(s.complete for s in segments) and vehicle.position_heard and vehicle.tracker is None
    assert vehicle.add_fix(*fixes[0]) == []


def test_a_zone_ending_first_waits_for_the_zone_that_started_before_it():
    # a zone inside another (a bridge on a long viaduct's line): the inner one ends first but
    # comes out second, the segmenter dropping the IMU before each crossing's exit
    tracker = FixTracker(parse_registry(_registry({"long": (-50.0, 100.0), "inner": (0.0, 10.0)})))
    out, first_out_s = [], None
    for stamp, lat, lon in _fixes(np.random.default_rng(6), duration_s=50.0):
        got = tracker.add_fix(stamp, lat, lon)
        if got and first_out_s is None:
            first_out_s = stamp * 1e-9
        out += got
    ids = [b for _, b, _ in out]
    assert ids == ["long"] * ids.count("long") + ["inner"] * ids.count("inner")
    assert ids.count("inner") > 0
    assert first_out_s > (100.0 + 30.0 + 60.0) / SPEED        # once past the long zone's end
    assert tracker.hold_since_ns is None


def test_a_parallel_bridge_does_not_take_the_fixes_of_the_one_driven():
    # the other carriageway: b1 again 12 m north, within the corridor of the road driven
    registry = {**_registry({"b1": BRIDGES["b1"]}), **_registry({"twin": BRIDGES["b1"]}, 12.0)}
    tracker = FixTracker(parse_registry(registry))
    out = []
    for stamp, lat, lon in _fixes(np.random.default_rng(5), duration_s=20.0, sigma_m=2.0):
        out += tracker.add_fix(stamp, lat, lon)
    out += tracker.flush()
    assert {b for _, b, _ in out} == {"b1"} and not tracker.problems


def test_zone_gate_takes_the_union_of_overlapping_zones():
    sites = parse_registry(_registry(BRIDGES))
    gate = ZoneGate({k: b - a for k, (a, b) in BRIDGES.items()}, sites, margin_m=30.0)
    xs = np.arange(-100.0, 151.0, 1.0)
    lat, lon = from_local_m(xs, np.zeros_like(xs), *ANCHOR)
    inside = gate.at_fixes(lat, lon)
    # b1's zone -30..45 and b2's 5..90 overlap: one zone from -30 to 90 m, no hole
    assert inside[(xs >= -29.0) & (xs <= 89.0)].all()
    assert not inside[(xs < -31.0) | (xs > 91.0)].any()
    stamps = ((xs + 100.0) / SPEED * NS).astype(np.int64)
    spans = spans_of(stamps, inside, 0, 0, int(stamps[0]), int(stamps[-1]))
    assert len(spans) == 1
    # vehicle/position: each bridge's own interval, so the zones' union is where either holds
    assert gate.at_positions("b1", [44.0, 46.0]).tolist() == [True, False]
    assert gate.at_positions("b2", [-29.0, -31.0]).tolist() == [True, False]


def test_a_simulated_bus_round_of_close_bridges_cuts_every_crossing_from_the_fixes():
    from cp_sim.bridge_pass import config, route as rt, route_sim
    # the bus round of the report: 10, 15 and 25 m with 25 and 35 m of road between them
    route = rt.parse_route({
        'anchor': {'lat': 53.3, 'lon': -6.2, 'heading_deg': 90.0}, 'lead_in_m': 40.0,
        'bridges': [{'id': 'b10', 'span_m': 10.0, 'speed_mps': 8.0, 'road_after_m': 25.0},
                    {'id': 'b15', 'span_m': 15.0, 'speed_mps': 8.0, 'road_after_m': 35.0},
                    {'id': 'b25', 'span_m': 25.0, 'speed_mps': 8.0, 'road_after_m': 60.0}]})
    cfg = config.validate({'fix_rate_hz': 10.0, 'fix_noise_m': 2.0, 'publish_position': False})
    rp = route_sim.simulate_route_pass(cfg, route, 0)
    start_ns = 10 ** 12
    events = []                 # (stamp, IMU before a fix of the same stamp, stream, value)
    for st in route_sim.plan_route_streams(cfg, route, rp, 0, start_ns):
        if st.key == 'fix':
            events += [(s, 1, 'fix', v) for s, v in zip(st.stamps_ns, zip(*st.values))]
        elif st.kind == 'xyz':
            events += [(s, 0, st.key, v) for s, v in zip(st.stamps_ns, zip(*st.values))]
        elif st.kind == 'z':
            events += [(s, 0, st.key, v) for s, v in zip(st.stamps_ns, st.values[0])]
    config_ = SegmenterConfig(bridge_lengths_m={b.id: b.span_m for b in route.bridges})
    vehicle = Vehicle('bus', config_, parse_registry(rt.registry(route)))
    segments = []
    for stamp, is_fix, stream, value in sorted(events, key=lambda e: e[:2]):
        if is_fix:
            segments += vehicle.add_fix(stamp, *value)
        else:
            vehicle.segmenter.add_imu(stream, stamp, value)
    segments += vehicle.flush()
    truth = route_sim.segment_summary(rp, start_ns)
    assert [s.bridge_id for s in segments] == [t['bridge_id'] for t in truth]
    for s, t in zip(segments, truth):
        assert s.complete, (s.bridge_id, s.reason)
        # 2 m fixes: the joints within a few % of the span in time
        assert s.t_enter_s == pytest.approx(t['t_enter'], abs=0.1)
        assert s.t_exit_s == pytest.approx(t['t_exit'], abs=0.1)
    assert not vehicle.tracker.problems
