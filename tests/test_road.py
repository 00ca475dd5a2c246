"""ISO 8608 road profile: class table, PSD of realisations, smooth evaluator."""
import numpy as np
import pytest
from scipy.signal import welch

from cp_sim.road import (ISO8608_GEOMETRIC_MEAN_GD_N0_M3, ROUGHNESS_CLASS_GD_N0_M3, RoadParams,
                         generate_profile)


def test_class_table_convention():
    assert ROUGHNESS_CLASS_GD_N0_M3["A"] == pytest.approx(32e-6)  # paper's class A
    assert ISO8608_GEOMETRIC_MEAN_GD_N0_M3["A"] == pytest.approx(16e-6)
    vals = [ROUGHNESS_CLASS_GD_N0_M3[c] for c in "ABCDEFGH"]
    assert np.allclose(np.diff(np.log(vals)), np.log(4.0))  # ×2 amplitude per class
    assert RoadParams().gd_n0 == pytest.approx(32e-6)
    assert RoadParams(roughness_class="C", gd_n0_m3=5e-6).gd_n0 == 5e-6  # explicit override


def test_psd_of_realisations_matches_iso_target():
    ps = []
    for seed in range(8):
        rp = RoadParams(seed=seed)
        p = generate_profile(rp, 0.0, 600.0)
        f, P = welch(p.height_grid_m, fs=1 / rp.sample_spacing_m, nperseg=32768, window="hann")
        ps.append(P)
    P = np.mean(ps, axis=0)
    G = rp.psd_m3(f)
    edges = np.geomspace(0.03, 2.7, 14)  # log bands across the ISO band 0.011–2.83 cycles/m
    for a, b in zip(edges[:-1], edges[1:]):
        m = (f >= a) & (f < b)
        ratio = P[m].mean() / G[m].mean()
        assert 0.7 < ratio < 1.3, (a, b, ratio)


def test_smooth_road_is_zero():
    for rp in (None, RoadParams(roughness_class=None), RoadParams(roughness_class="smooth"),
               RoadParams(gd_n0_m3=0.0)):
        p = generate_profile(rp, -5, 20)
        x = np.linspace(-5, 20, 11)
        assert p.is_smooth
        for d in (0, 1, 2):
            assert np.all(p.r(x, d) == 0)


def test_evaluator_smooth_and_consistent():
    p = generate_profile(RoadParams(), -10, 20)
    x = np.linspace(-9, 19, 20001)
    h = 1e-4
    assert np.allclose(p.r(x, 1), (p.r(x + h) - p.r(x - h)) / (2 * h), atol=1e-7)
    assert np.allclose(p.r(x, 2), (p.r(x + h, 1) - p.r(x - h, 1)) / (2 * h), atol=1e-5)
    assert np.allclose(p.r(x, 0), p.spline(x), atol=1e-13)
    # r'' is continuous (no kinks): its largest neighbour jump shrinks with the step
    # (a linearly interpolated profile would keep O(1) jumps in r'' at every grid node).
    jump = [np.abs(np.diff(p.r(np.arange(-9, 19, step), 2))).max() for step in (1e-4, 1e-5)]
    assert jump[1] < 0.2 * jump[0]


def test_seeded_and_window_independent():
    a = generate_profile(RoadParams(seed=3), -11, 21)
    b = generate_profile(RoadParams(seed=3), -4.2, 40)
    c = generate_profile(RoadParams(seed=4), -11, 21)
    x = np.linspace(0, 15, 301)
    assert np.allclose(a.r(x), b.r(x), atol=1e-14)
    assert not np.allclose(a.r(x), c.r(x))


@pytest.mark.parametrize("kw,needle", [
    ({"roughness_class": "Z"}, "roughness_class='Z'"), ({"gd_n0_m3": -1.0}, "gd_n0_m3=-1.0"),
    ({"sample_spacing_m": 0.1}, "sample_spacing_m=0.1"), ({"n_min_cycles_per_m": 5.0}, "n_min"),
])
def test_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        RoadParams(**kw)
