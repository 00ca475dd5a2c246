"""Real vehicle data (issue 8): bags from an independent writer and model, one per imperfection
of a real recording, and combinations. Each must give f_cp within 1.5 % of the FE truth
(5.659 Hz); a tilted mount the true CP amplitude within 5 %; a 50 ms gap stays invalid.

The bags (tests/real_vehicle_bags.py): cp_sim.model.vbi on a smooth road at 2 m/s, sampled as two
separate devices would, 1 % noise, written by rosbags' Writer (not our recorder).
"""
import math
import os

import pytest

import real_vehicle_bags as rv
from cp_estimator.estimator_config import build_configs
from cp_estimator.commands.replay import main as replay_main, replay_bag

F1_HZ = 5.659
CASES = {
    "500hz": dict(body_rate=500.0, axle_rate=500.0),
    "1khz_two_clocks": dict(body_rate=1000.0, axle_rate=1000.0, jitter_s=40e-6, axle_offset_s=250e-6),
    "2khz_jitter": dict(jitter_s=30e-6),
    "2khz_lost": dict(drop_fraction=0.002, seed=3),
    "tilted_20deg": dict(tilt_deg=20.0),
    "combined": dict(body_rate=1000.0, axle_rate=500.0, jitter_s=40e-6, axle_offset_s=250e-6,
                     drop_fraction=0.002, tilt_deg=20.0, seed=5),
    # slow IMUs: one lost body sample at 400 Hz is a 5.2 ms gap (two periods plus jitter)
    "slow_400_500hz_lost": dict(body_rate=400.0, axle_rate=500.0, jitter_s=200e-6,
                                axle_offset_s=250e-6, drop_fraction=0.001, tilt_deg=5.0, seed=3),
}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("real_vehicle")
    cache = {}

    def get(name, **kw):
        if name not in cache:
            path = str(root / name)
            cache[name] = (path, rv.write_bag(path, **kw))
        return cache[name]
    get.root = root
    return get


def _one(results):
    assert len(results) == 1, [r.to_dict() for r, _ in results]
    return results[0]


def _check_f(report):
    assert report.valid, report.reason
    assert abs(report.f_cp_hz / F1_HZ - 1) < 0.015, report.f_cp_hz


@pytest.mark.parametrize("name", list(CASES))
def test_real_vehicle_bag_gives_the_bridge_frequency(bags, name):
    path, _ = bags(name, **CASES[name])
    report, estimate = _one(replay_bag(path, build_configs({}))[0])
    _check_f(report)
    for key in ("n_missing", "n_filled", "largest_gap_s"):
        assert key in report.extra
    # the grid is the slowest stream's rate
    slowest = min(CASES[name].get("body_rate", 2000.0), CASES[name].get("axle_rate", 2000.0))
    assert report.extra["largest_gap_s"] < max(0.005, 2.5 / slowest)
    if name in ("2khz_lost", "combined", "slow_400_500hz_lost"):
        assert report.extra["n_filled"] > 0 and report.extra["n_missing"] > 0
    if name == "slow_400_500hz_lost":       # bridged only because the tolerance follows the rate
        assert report.extra["largest_gap_s"] > 0.005
    assert estimate.fs_hz == pytest.approx(slowest, rel=1e-3)


@pytest.mark.parametrize("name", ["tilted_20deg", "combined"])
def test_tilted_mount_keeps_the_cp_amplitude(bags, name):
    path, crossing = bags(name, **CASES[name])
    config = build_configs({})
    report, estimate = _one(replay_bag(path, config)[0])
    true_rms, got_rms = rv.true_cp_rms(crossing, estimate, config)
    assert got_rms == pytest.approx(true_rms, rel=0.05)
    assert not report.extra["notes"]


def test_clock_offset_parameter_and_explicit_rates(bags):
    path, _ = bags("1khz_two_clocks", **CASES["1khz_two_clocks"])
    for values in ({"clock.streams": ["axle"], "clock.offsets_s": [250e-6]},
                   {"segmentation.sample_rate_hz": 500.0},      # decimated, anti-aliased
                   {"segmentation.sample_rate_hz": 1000.0, "clock.streams": ["axle"],
                    "clock.offsets_s": [250e-6]}):
        report, estimate = _one(replay_bag(path, build_configs(values))[0])
        _check_f(report)
    path500, _ = bags("500hz", **CASES["500hz"])
    # the rate-dependent defaults follow the rate: no parameter error at 500 Hz
    report, _ = _one(replay_bag(path500, build_configs({"segmentation.sample_rate_hz": 500.0}))[0])
    _check_f(report)


def test_a_50ms_gap_is_still_invalid(bags):
    path, _ = bags("gap_50ms", gap=(9.0, 0.05))
    report, estimate = _one(replay_bag(path, build_configs({}))[0])
    assert not report.valid and estimate is None
    assert "samples missing" in report.reason and "largest gap 5" in report.reason
    assert report.extra["largest_gap_s"] == pytest.approx(0.05, abs=0.002)


def test_gnss_only_bag(bags, tmp_path):
    registry = rv.registry_yaml(str(tmp_path / "bridges.yaml"))
    config = build_configs({"gnss.registry_file": registry})
    path, _ = bags("gnss_10hz", position=False, fix_rate=10.0, fix_noise_m=2.0, seed=7)
    results, info = replay_bag(path, config)
    report, _ = _one(results)
    _check_f(report)
    assert info["counts"]["position"] == 0 and info["counts"]["fix"] > 0
    # the entry time from the fit: the truth is 6.0 s after the bag's origin (12 m at 2 m/s)
    assert abs(report.t_enter - rv.T_ORIGIN_NS * 1e-9 - 6.0) < 0.3
    assert report.speed_mps == pytest.approx(2.0, rel=0.03)
    assert not info["problems"], info["problems"]


def test_gnss_outage_on_the_bridge_is_bridged_by_the_fit(bags, tmp_path):
    registry = rv.registry_yaml(str(tmp_path / "bridges.yaml"))
    config = build_configs({"gnss.registry_file": registry})
    path, _ = bags("gnss_outage", position=False, fix_rate=10.0, fix_noise_m=2.0, fix_outage=(6.5, 6.0), seed=8)
    report, _ = _one(replay_bag(path, config)[0])
    _check_f(report)


def test_gnss_combined_with_every_imperfection(bags, tmp_path):
    registry = rv.registry_yaml(str(tmp_path / "bridges.yaml"))
    config = build_configs({"gnss.registry_file": registry, "clock.streams": ["axle"],
                            "clock.offsets_s": [250e-6]})
    kw = dict(CASES["combined"], position=False, fix_rate=5.0, fix_noise_m=3.0)
    path, crossing = bags("gnss_combined", **kw)
    report, estimate = _one(replay_bag(path, config)[0])
    _check_f(report)


def test_imu_without_a_vector_falls_back_to_z_with_a_note(bags):
    path, _ = bags("z_only", z_only=True)
    report, _ = _one(replay_bag(path, build_configs({}))[0])
    _check_f(report)
    assert "body: no usable acceleration vector" in report.extra["notes"]
    assert "axle: no usable acceleration vector" in report.extra["notes"]


def test_namespaced_vehicle_and_cli(bags, capsys):
    path, _ = bags("truck1", vehicle_id="truck1", tilt_deg=10.0)
    results, info = replay_bag(path, build_configs({}))
    report, _ = _one(results)
    _check_f(report)
    assert report.vehicle_id == "truck1" and info["vehicles"] == ["truck1"]
    assert replay_main([path, "--json"]) == 0
    out = capsys.readouterr().out
    assert '"vehicle_id": "truck1"' in out and '"n_filled"' in out


def test_two_axle_vehicle_window(bags):
    from cp_estimator.crossing.segmentation import CrossingSegmenter
    from cp_estimator.bags.reader import open_bag
    from cp_msgs_py import topics
    from cp_msgs_py.imu import imu_stamp_xyz
    from cp_msgs_py.position import parse_position
    wheelbase = 4.0
    path, _ = bags("two_axles", rear_delay_s=wheelbase / rv.SPEED, jitter_s=30e-6)
    report, _ = _one(replay_bag(path, build_configs({}))[0])
    _check_f(report)
    seg = CrossingSegmenter(build_configs({}).segmenter)
    out = []
    with open_bag(path) as bag:
        for m in bag.messages():
            parsed = topics.parse_vehicle_topic(m.topic)
            if parsed and parsed[1] == "position":
                p = parse_position(m.data)
                out += seg.add_position(p.stamp_ns, p.bridge_id, p.x_m)
            elif parsed:
                s, x, y, z = imu_stamp_xyz(m.data)
                seg.add_imu(parsed[1], s, (x, y, z))
    out += seg.flush()
    (s,) = out
    assert s.complete, s.problems
    assert set(s.window) == {"body", "axle", "rear_body", "rear_axle"}
    assert all(a.size == s.window_t_s.size for a in s.window.values())
    assert s.window_t_s[-1] == pytest.approx((rv.L + wheelbase) / rv.SPEED, abs=0.01)
    assert s.t_s[-1] == pytest.approx(rv.L / rv.SPEED, abs=0.01)
    assert s.t_exit_s - s.t_enter_s == pytest.approx(rv.L / rv.SPEED, abs=0.01)
