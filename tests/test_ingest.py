"""Ingest of one IMU stream onto the analysis grid (cp_estimator.crossing.ingest, segmentation): gaps
counted and bridged, anti-aliasing when decimating, gravity direction and projection, clock
offsets, the GNSS fix tracker and the parameters of all this."""
import math

import numpy as np
import pytest

from cp_estimator.crossing import ingest
from cp_estimator.estimator_config import build_configs
from cp_estimator.crossing.gnss import FixTracker, parse_registry, robust_line_fit
from cp_estimator.crossing.segmentation import CrossingSegmenter, SegmenterConfig
from cp_msgs_py.geo import from_local_m

NS = 1_000_000_000


def test_resample_counts_and_bridges_short_gaps():
    period = 500_000
    stamps = np.arange(0, 2 * NS, period, dtype=np.int64)
    keep = np.ones(stamps.size, bool)
    keep[[100, 101, 102]] = False          # 2 ms without a sample: 3 lost
    keep[2000] = False                     # one lost
    values = np.sin(2 * np.pi * 3.0 * stamps * 1e-9)
    t0, t1 = 10 * period, 3900 * period
    grid = ingest.analysis_grid(t0, t1, period, t0)
    r = ingest.resample_stream(stamps[keep], values[keep], grid, t0, t1)
    assert r.n_missing == 4 and r.n_filled == 4
    assert r.largest_gap_s == pytest.approx(4 * period * 1e-9)
    assert r.n_expected == 3890
    np.testing.assert_allclose(r.values, np.sin(2 * np.pi * 3.0 * grid * 1e-9), atol=5e-4)


def test_resample_on_the_grid_is_the_identity_and_edges_are_gaps():
    period = 500_000
    stamps = np.arange(0, NS, period, dtype=np.int64)
    values = np.random.default_rng(0).standard_normal(stamps.size)
    grid = ingest.analysis_grid(0, NS - period, period, 0)
    r = ingest.resample_stream(stamps, values, grid, 0, NS - period)
    np.testing.assert_array_equal(r.values, values)
    assert r.n_missing == r.n_filled == 0
    # a stream that starts 20 ms late: the beginning is a gap at the edge
    late = stamps >= 20_000_000
    r = ingest.resample_stream(stamps[late], values[late], grid, 0, NS - period)
    assert r.largest_gap_s == pytest.approx(0.02) and r.n_missing == 40


def test_a_stream_on_the_grid_is_taken_as_np_interp_would_give_it(monkeypatch):
    # the on-grid shortcut (a slice) against np.interp itself, on streams that extend past the
    # crossing at both ends, with and without a lost sample, and one off the grid's phase
    period = 500_000
    rng = np.random.default_rng(1)
    stamps = np.arange(0, 3 * NS, period, dtype=np.int64)
    values = rng.standard_normal(stamps.size)
    t0, t1 = NS + 123, 2 * NS - 77
    grid = ingest.analysis_grid(t0, t1, period, int(stamps[np.searchsorted(stamps, t0)]))
    cases = {"on": (stamps, values), "lost": (np.delete(stamps, 3000), np.delete(values, 3000)),
             "off": (stamps + 1000, values)}
    fast = {k: ingest.resample_stream(s, v, grid, t0, t1, period) for k, (s, v) in cases.items()}
    calls = []
    real_interp = np.interp

    def interp(*args):
        calls.append(1)
        return real_interp(*args)

    monkeypatch.setattr(ingest.np, "interp", interp)
    fast["lost_again"] = ingest.resample_stream(*cases["lost"], grid, t0, t1, period)
    assert len(calls) == 1                      # the lost sample: interpolated
    for k, (s, v) in cases.items():
        ref = real_interp(grid.astype(np.float64), s.astype(np.float64), v)
        np.testing.assert_array_equal(fast[k].values, ref)
    np.testing.assert_array_equal(fast["on"].values, values[np.searchsorted(stamps, grid[0]):][:grid.size])
    assert fast["on"].n_missing == 0 and fast["lost"].n_missing == 1 and fast["lost"].n_filled == 1


def test_median_period_of_even_stamps_and_of_jittered_ones():
    even = np.arange(0, NS, 500_000, dtype=np.int64)
    assert ingest.median_period_ns(even) == 500_000
    assert ingest.median_period_ns(np.delete(even, [10, 11, 500])) == 500_000   # lost samples
    jitter = even + np.random.default_rng(2).integers(-20_000, 20_000, even.size)
    assert abs(ingest.median_period_ns(np.sort(jitter)) - 500_000) < 50


def test_decimation_is_anti_aliased():
    fs = 2000.0
    t = np.arange(0, 4.0, 1 / fs)
    stamps = np.rint(t * 1e9).astype(np.int64)
    tone = np.sin(2 * np.pi * 5.66 * t) + np.sin(2 * np.pi * 480.0 * t)   # 480 Hz aliases to 20 Hz at 500 Hz
    period = 2_000_000
    grid = ingest.analysis_grid(int(0.5 * NS), int(3.5 * NS), period, None)
    r = ingest.resample_stream(stamps, tone, grid, int(0.5 * NS), int(3.5 * NS))
    np.testing.assert_allclose(r.values, np.sin(2 * np.pi * 5.66 * grid * 1e-9), atol=0.02)


def test_gravity_direction_and_projection():
    tilt = math.radians(20)
    f = 9.80665 + 0.1 * np.sin(np.linspace(0, 20, 1000))
    vec = np.stack((-math.sin(tilt) * f, np.zeros_like(f), math.cos(tilt) * f), axis=1)
    u, why = ingest.gravity_direction(vec)
    assert why == "" and u == pytest.approx([-math.sin(tilt), 0, math.cos(tilt)], abs=1e-4)
    np.testing.assert_allclose(ingest.project_vertical(vec, u), f, atol=1e-3)
    # a level mount reads exactly z
    level = np.column_stack((np.zeros(10), np.zeros(10), np.full(10, 9.81)))
    u, _ = ingest.gravity_direction(level)
    assert list(u) == [0.0, 0.0, 1.0]
    np.testing.assert_array_equal(ingest.project_vertical(level, u), level[:, 2])
    for bad, needle in ((np.full((10, 3), np.nan), "not finite"), (np.zeros((10, 3)), "not gravity"),
                        (np.zeros((0, 3)), "no samples")):
        u, why = ingest.gravity_direction(bad)
        assert u is None and needle in why


def _feed(seg, body_stamps, axle_stamps, value=lambda t: (0.0, 0.0, 9.81 + math.sin(35 * t)),
          speed=5.0, approach=3.0, L=15.0, axle_behind_s=0.0):
    out = []
    events = [(s, "body") for s in body_stamps] + [(s, "axle") for s in axle_stamps]
    end = max(body_stamps[-1], axle_stamps[-1])
    events += [(s, "pos") for s in range(0, end, 10_000_000)]
    for s, kind in sorted(events):
        t = s * 1e-9
        if kind == "pos":
            out += seg.add_position(s, "sim_bridge", -approach + speed * t)
        else:
            # a clock behind stamps a sample earlier than it was taken
            seg.add_imu(kind, s, value(t + (axle_behind_s if kind == "axle" else 0.0)))
    return out + seg.flush()


def test_segmenter_takes_streams_of_other_rates_and_clocks():
    body = list(range(0, 5 * NS, 2_000_000))            # 500 Hz
    axle = list(range(123_000, 5 * NS, 1_000_000))      # 1 kHz, another phase
    (s,) = _feed(CrossingSegmenter(), body, axle)
    assert s.complete, s.problems
    assert s.stats["grid_rate_hz"] == pytest.approx(500.0)
    assert s.t_s.size == pytest.approx(3.0 * 500, abs=2)
    np.testing.assert_allclose(s.axle, 9.81 + np.sin(35 * (s.t_s + s.t_enter_s)), atol=0.02)
    # a clock offset is applied before resampling: axle stamped 3 ms behind, told by the parameter
    late = [a - 3_000_000 for a in axle]
    config = SegmenterConfig(clock_offsets_s={"axle": 0.003})
    (s2,) = _feed(CrossingSegmenter(config), body, late, axle_behind_s=0.003)
    np.testing.assert_allclose(s2.axle, s.axle, atol=1e-4)
    (s3,) = _feed(CrossingSegmenter(SegmenterConfig(clock_offsets_s={"truck/axle": 0.003}), "truck"), body, late,
                  axle_behind_s=0.003)
    np.testing.assert_allclose(s3.axle, s.axle, atol=1e-4)


def test_gap_limits_and_two_publishers():
    body = list(range(0, 5 * NS, 500_000))
    gap = [b for b in body if not (2 * NS <= b < 2 * NS + 4_000_000)]     # 4 ms: bridged
    (s,) = _feed(CrossingSegmenter(), gap, body)
    assert s.complete, s.problems
    assert s.stats["n_filled"] == 8 and s.stats["largest_gap_s"] == pytest.approx(0.0045)
    long_gap = [b for b in body if not (2 * NS <= b < 2 * NS + 50_000_000)]
    (s,) = _feed(CrossingSegmenter(), long_gap, body)
    assert not s.complete and "body samples missing (largest gap 50.5 ms" in s.reason
    seg = CrossingSegmenter()
    seg.stream_problems["axle"] = "2 publishers on /vehicle/axle/imu"
    (s,) = _feed(seg, body, body)
    assert "2 publishers" in s.reason


def test_config_parameters():
    cfg = build_configs({"clock.streams": ["axle", "truck1/rear_axle"], "clock.offsets_s": [2.5e-4, -1e-3],
                         "vehicle.wheelbase_m": 5.5, "segmentation.sample_rate_hz": 500.0})
    assert cfg.segmenter.clock_offsets_s == {"axle": 2.5e-4, "truck1/rear_axle": -1e-3}
    assert cfg.segmenter.wheelbase_m == 5.5
    # the discontinuity band follows the rate: no Nyquist error at 500 Hz
    assert cfg.pipeline.discontinuity_cutoff_hz == 300.0
    for values, needle in (({"clock.streams": ["wheel"], "clock.offsets_s": [0.0]}, "must be an IMU stream"),
                           ({"clock.streams": ["axle"], "clock.offsets_s": []}, "clock.streams has 1"),
                           ({"segmentation.max_gap_s": 0.0}, "max_gap_s"),
                           ({"segmentation.sample_rate_hz": -1.0}, "sample_rate_hz")):
        with pytest.raises(ValueError, match=needle):
            build_configs(values)


def test_registry_and_fix_tracker():
    anchor = (48.137, 11.575)
    lat1, lon1 = from_local_m(15.0, 0.0, *anchor)
    registry = parse_registry({"bridges": {"b1": {"entry": list(anchor), "exit": [float(lat1), float(lon1)],
                                                  "span_m": 15.0}}})
    with pytest.raises(ValueError, match="'b2' needs entry"):
        parse_registry({"b2": {"entry": [1, 2]}})
    rng = np.random.default_rng(1)
    tracker = FixTracker(registry)
    out = []
    for t in np.arange(0, 60, 0.1):
        x = -50 + 2.0 * t
        lat, lon = from_local_m(x + rng.normal(0, 2), 1.0 + rng.normal(0, 2), *anchor)
        out += tracker.add_fix(int(t * NS), float(lat), float(lon))
    assert out and {b for _, b, _ in out} == {"b1"}
    xs = np.array([x for _, _, x in out])
    ts = np.array([s for s, _, _ in out]) * 1e-9
    assert np.all(np.diff(xs) > 0) and xs[0] < 0 < 15 < xs[-1]
    t_entry = float(np.interp(0.0, xs, ts))
    assert abs(t_entry - 25.0) < 0.3
    assert tracker.last_fit["speed_mps"] == pytest.approx(2.0, rel=0.02)
    x0, v, tm, rms, keep = robust_line_fit(np.arange(20.0), np.r_[np.arange(19.0), 100.0])
    assert v == pytest.approx(1.0) and not keep[-1]
