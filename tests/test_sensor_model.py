"""cp_sim.model.sensor_model: the sensor imperfections bridge_pass applies (pure numpy, no ROS)."""
import math

import numpy as np
import pytest

from cp_msgs_py import geo
from cp_sim.model import sensor_model as sm

FS = 2000.0


def _sine(f_hz, n=8001, phase=0.3):
    t = np.arange(n) / FS
    return t, np.sin(2 * np.pi * f_hz * t + phase)


@pytest.mark.parametrize('rate', [500.0, 400.0, 1000.0, 100.0, 4000.0, 1234.5, 333.3])
def test_resample_keeps_an_in_band_sine_at_the_new_instants(rate):
    _, x = _sine(12.0)
    y = sm.resample(x, FS, rate)
    t = sm.sample_times_s(x.size, FS, rate)
    assert y.size == t.size == sm.n_resampled(x.size, FS, rate)
    assert t[-1] <= (x.size - 1) / FS + 1e-12
    want = np.sin(2 * np.pi * 12.0 * t + 0.3)
    inner = slice(t.size // 10, -t.size // 10)   # away from the record ends
    assert np.max(np.abs(y[inner] - want[inner])) < 2e-3


@pytest.mark.parametrize('rate', [500.0, 1234.5])
def test_resample_is_anti_aliased(rate):
    # 700 Hz is above the new Nyquist: a plain pick of samples would alias it at full size
    _, x = _sine(700.0)
    y = sm.resample(x, FS, rate)
    inner = slice(y.size // 10, -y.size // 10)
    assert np.sqrt(np.mean(y[inner] ** 2)) < 0.02


def test_resample_at_the_input_rate_is_the_identity():
    _, x = _sine(5.0, n=101)
    assert np.array_equal(sm.resample(x, FS, FS), x)


def test_stamps_offset_and_jitter_statistics():
    t = np.arange(20000) / 500.0
    rng = np.random.default_rng(1)
    st = sm.stamps_ns(t, 10**9, clock_offset_s=0.25, jitter_s=1e-4, rng=rng)
    err = (st - 10**9) / 1e9 - t
    assert np.mean(err) == pytest.approx(0.25, abs=5e-6)
    assert np.std(err) == pytest.approx(1e-4, rel=0.03)
    assert st.dtype == np.int64
    exact = sm.stamps_ns(t, 0)
    assert np.array_equal(exact, np.rint(t * 1e9).astype(np.int64))


def test_stamps_never_negative():
    st = sm.stamps_ns(np.arange(10) / 2000.0, 0, clock_offset_s=-0.002)
    assert st.min() == 0


def test_drop_rate_matches_the_probability():
    n, p = 50000, 0.1
    keep = sm.keep_mask(n, p, np.random.default_rng(3))
    dropped = n - keep.sum()
    assert abs(dropped - p * n) < 4 * math.sqrt(n * p * (1 - p))
    assert sm.keep_mask(10, 0.0).all()


@pytest.mark.parametrize('pitch', [0.0, 3.0, -10.0, 45.0])
def test_pitched_mount_projection_recovers_the_vertical(pitch):
    g = 9.80665
    rng = np.random.default_rng(0)
    a = np.concatenate([np.zeros(2000), rng.normal(0.0, 0.5, 4000)])  # at rest, then moving
    fx, fy, fz = sm.tilt(a, pitch, g)
    assert np.allclose(np.sqrt(fx ** 2 + fy ** 2 + fz ** 2), np.abs(a + g))
    if pitch:
        assert np.mean(fx) == pytest.approx(-math.sin(math.radians(pitch)) * g, rel=1e-3)
    vertical = sm.project_on_gravity(fx, fy, fz, n_rest=2000)
    assert np.allclose(vertical, a + g, atol=1e-9)


def test_gnss_fixes_follow_the_bridge_axis():
    t = np.arange(0, 10.0 + 1e-9, 1 / FS)
    x = -5.0 + 2.0 * t                       # 2 m/s from 5 m before the entry
    lat0, lon0 = 53.3, -6.2
    t_fix, lat, lon = sm.gnss_fixes(t, x, 10.0, lat0, lon0, heading_deg=90.0, noise_m=0.0)
    assert t_fix.size == 101 and t_fix[1] == pytest.approx(0.1)
    east, north = geo.to_local_m(lat, lon, lat0, lon0)
    assert np.allclose(east, -5.0 + 2.0 * t_fix, atol=1e-6)    # heading 90 = east
    assert np.allclose(north, 0.0, atol=1e-6)
    # heading 0 = north; a lateral offset is to the left (west); noise has its std
    _, lat, lon = sm.gnss_fixes(t, x, 10.0, lat0, lon0, 0.0, noise_m=2.0, lateral_m=1.5,
                                rng=np.random.default_rng(5))
    east, north = geo.to_local_m(lat, lon, lat0, lon0)
    assert np.mean(east) == pytest.approx(-1.5, abs=0.6)
    err = north - (-5.0 + 2.0 * t_fix)
    assert np.std(np.concatenate([err, east + 1.5])) == pytest.approx(2.0, rel=0.2)


def test_imu_spec_ideal():
    assert sm.ImuSpec().is_ideal(FS)
    assert not sm.ImuSpec(rate_hz=500.0).is_ideal(FS)
    assert not sm.ImuSpec(mount_pitch_deg=1.0).is_ideal(FS)
