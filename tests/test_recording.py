"""crossing.recording.cut_recording: a recording at hand all at once gives the very crossing the
segmenter cuts from the same messages fed one by one in time order (the live node's way)."""
import dataclasses

import numpy as np
import pytest

from cp_estimator.crossing.recording import cut_recording
from cp_estimator.crossing.segmentation import CrossingSegmenter, SegmenterConfig

FS = 2000.0
L = 15.0
G = 9.80665


def recording(speed=3.0, approach=10.0, runout=5.0, wheelbase=4.0, two_axles=True, bias=0.7, end_m=None):
    """One pass: IMU streams (stamps, values as sent, gravity included; the rear axle's
    mount tilted: a vector) and the position at 200 Hz with a per-pass bias."""
    d = wheelbase if two_axles else 0.0
    n = int((approach + L + d + runout) / speed * FS)
    t = np.arange(n) / FS
    stamps = 3_000_000_000 + np.arange(n, dtype=np.int64) * 500_000
    x = -approach + speed * t
    rng = np.random.default_rng(1)
    imu = {"body": (stamps, G + np.sin(2 * np.pi * 1.3 * t) + 0.01 * rng.standard_normal(n)),
           "axle": (stamps, G + np.cos(2 * np.pi * 5.6 * t) + 0.01 * rng.standard_normal(n))}
    if two_axles:
        z = G + np.cos(2 * np.pi * 5.6 * (t - d / speed)) + 0.01 * rng.standard_normal(n)
        pitch = np.radians(2.0)
        imu["rear_body"] = (stamps, G + np.sin(2 * np.pi * 1.3 * t + 0.4))
        imu["rear_axle"] = (stamps, np.column_stack([-np.sin(pitch) * z, np.zeros(n), np.cos(pitch) * z]))
    keep = np.arange(0, n, 10)
    if end_m is not None:
        keep = keep[x[keep] + bias <= end_m]
    return imu, stamps[keep], x[keep] + bias


def fed_one_by_one(config, imu, pos_stamps, xs):
    """The live node's way: every message in stamp order (positions after the IMU samples
    of their instant), then flush."""
    seg = CrossingSegmenter(config, "truck")
    events = [(int(s), 0, name, v) for name, (st, vals) in imu.items() for s, v in zip(st, vals)]
    events += [(int(s), 1, "position", x) for s, x in zip(pos_stamps, xs)]
    out = []
    for stamp, _, name, value in sorted(events, key=lambda e: (e[0], e[1])):
        if name == "position":
            out += seg.add_position(stamp, "b1", float(value))
        else:
            seg.add_imu(name, stamp, tuple(value) if np.ndim(value) else float(value))
    return out + seg.flush()


def assert_same_segment(a, b):
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=f.name)
        elif isinstance(va, dict):
            assert va.keys() == vb.keys(), f.name
            for k in va:
                np.testing.assert_array_equal(va[k], vb[k], err_msg=f"{f.name}[{k}]")
        else:
            assert va == vb, f.name


@pytest.mark.parametrize("two_axles", [False, True])
def test_the_same_crossing_as_the_messages_one_by_one(two_axles):
    config = SegmenterConfig(bridge_lengths_m={"b1": L}, wheelbase_m=4.0)
    imu, pos_stamps, xs = recording(two_axles=two_axles)
    (a,) = cut_recording(config, imu, pos_stamps, "b1", xs, "truck")
    (b,) = fed_one_by_one(config, imu, pos_stamps, xs)
    assert a.complete, a.problems
    assert_same_segment(a, b)
    # the cut itself: entry at the erroneous x = 0 (true x = -bias), the front axle's exit at
    # L; the pass (11 s) is longer than the segmenter's rolling margin (5 s): nothing lost
    assert a.t_enter_s == pytest.approx(3.0 + (10.0 - 0.7) / 3.0, abs=1e-6)
    assert a.t_exit_s - a.t_enter_s == pytest.approx(L / 3.0, abs=1e-6)
    assert a.speed_mps == pytest.approx(3.0, rel=1e-9)
    window_m = L + (4.0 if two_axles else 0.0)      # until the rear axle's exit
    assert a.stats["n_axle"] == pytest.approx(window_m / 3.0 * FS, abs=1) and a.stats["n_axle_missing"] == 0
    assert np.mean(a.axle) == pytest.approx(G, abs=0.05)       # specific force: the g stays in
    if two_axles:
        assert a.window_t_s[-1] == pytest.approx((L + 4.0) / 3.0, abs=1e-3)
        # the tilted rear axle projected on its gravity direction: z again
        assert np.std(a.window["rear_axle"] - a.window["axle"]) < 2.0
    else:
        assert a.window == {}


def test_index_and_a_pass_that_ends_on_the_bridge():
    config = SegmenterConfig(bridge_lengths_m={"b1": L}, wheelbase_m=4.0)
    imu, pos_stamps, xs = recording(two_axles=True, end_m=L + 2.0)     # the rear axle never exits
    (a,) = cut_recording(config, imu, pos_stamps, "b1", xs, "truck", first_index=7)
    (b,) = fed_one_by_one(config, imu, pos_stamps, xs)
    assert a.crossing_index == 7 and b.crossing_index == 0
    assert not a.complete and "cut short" in a.reason
    assert a.problems == b.problems


def test_stamps_must_increase():
    config = SegmenterConfig(bridge_lengths_m={"b1": L})
    imu, pos_stamps, xs = recording(two_axles=False)
    stamps, values = imu["axle"]
    imu["axle"] = (stamps[::-1], values)
    with pytest.raises(ValueError, match="axle stamps must increase"):
        cut_recording(config, imu, pos_stamps, "b1", xs)
