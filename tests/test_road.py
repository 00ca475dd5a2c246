"""ISO 8608 road profile: class table, PSD of realisations, smooth evaluator."""
import numpy as np
import pytest
from scipy.signal import welch

from cp_sim.model.road import (ISO8608_GEOMETRIC_MEAN_GD_N0_M3, ROUGHNESS_CLASS_GD_N0_M3, RoadParams,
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


# --- lateral coherence (wheel-path wander): isotropic surface, ρ = z K1(z) --------------

def _legacy_heights(params, x_start_m, x_end_m):
    """The reference-track generator as it was before lateral offsets (copied verbatim)."""
    dx = params.sample_spacing_m
    j0 = int(np.floor(x_start_m / dx))
    x_start_m = j0 * dx
    n_pts = int(np.ceil((x_end_m - x_start_m) / dx)) + 1
    period_m = max(n_pts * dx, 4.0 / params.n_min_cycles_per_m)
    N = 1 << int(np.ceil(np.log2(period_m / dx)))
    dn = 1.0 / (N * dx)
    n_k = np.arange(N // 2 + 1) * dn
    amp = np.sqrt(2.0 * params.psd_m3(n_k) * dn)
    rng = np.random.default_rng(params.seed)
    phase = rng.uniform(0.0, 2 * np.pi, size=n_k.size)
    coef = 0.5 * N * amp * np.exp(1j * (phase + 2 * np.pi * np.arange(n_k.size) * ((j0 % N) / N)))
    coef[0] = 0.0
    coef[-1] = 0.0
    return np.fft.irfft(coef, n=N)[:n_pts]


def test_offset_zero_is_the_reference_track_bit_for_bit():
    for seed, (a, b) in ((0, (-12.3, 31.0)), (3, (-11, 21)), (5, (0.0, 700.0))):
        rp = RoadParams(seed=seed)
        ref = _legacy_heights(rp, a, b)
        assert np.array_equal(generate_profile(rp, a, b).height_grid_m, ref)
        assert np.array_equal(generate_profile(rp, a, b, lateral_offset_m=0.0).height_grid_m, ref)


def test_offset_profile_deterministic_window_independent_and_different():
    from cp_sim.model.road import lateral_coherence
    rp = RoadParams(seed=2)
    a = generate_profile(rp, -11, 21, lateral_offset_m=0.4)
    b = generate_profile(rp, -4.2, 40, lateral_offset_m=0.4)
    x = np.linspace(0, 15, 301)
    assert np.allclose(a.r(x), b.r(x), atol=1e-14)
    assert np.array_equal(a.height_grid_m, generate_profile(rp, -11, 21, lateral_offset_m=0.4).height_grid_m)
    ref = generate_profile(rp, -11, 21)
    assert not np.allclose(a.r(x), ref.r(x), atol=1e-5)
    # a tiny offset is nearly the same track (ρ → 1), continuity in y
    tiny = generate_profile(rp, -11, 21, lateral_offset_m=1e-4)
    assert np.abs(tiny.r(x) - ref.r(x)).max() < 1e-2 * np.std(ref.r(x))
    assert lateral_coherence(0.5, 0.0) == 1.0
    assert lateral_coherence(1.0, 1 / (2 * np.pi)) == pytest.approx(0.6019, abs=1e-4)  # K1(1)
    with pytest.raises(ValueError, match="lateral_offset_m=nan"):
        generate_profile(rp, 0, 1, lateral_offset_m=float("nan"))


@pytest.mark.parametrize("y1,y2", [(0.0, 0.5), (0.3, 1.0), (0.0, 0.1)])
def test_cross_spectrum_between_tracks_matches_zK1z(y1, y2):
    from scipy.signal import csd

    from cp_sim.model.road import lateral_coherence
    G12, G11, G22 = 0.0, 0.0, 0.0
    for seed in range(8):
        rp = RoadParams(seed=seed)
        a = generate_profile(rp, 0.0, 600.0, lateral_offset_m=y1).height_grid_m
        b = generate_profile(rp, 0.0, 600.0, lateral_offset_m=y2).height_grid_m
        fs = 1 / rp.sample_spacing_m
        f, g12 = csd(a, b, fs=fs, nperseg=16384)
        G12 = G12 + g12
        G11 = G11 + welch(a, fs=fs, nperseg=16384)[1]
        G22 = G22 + welch(b, fs=fs, nperseg=16384)[1]
    coh = G12.real / np.sqrt(G11 * G22)
    edges = np.geomspace(0.03, 2.7, 12)
    worst = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (f >= lo) & (f < hi)
        worst = max(worst, abs(coh[m].mean() - lateral_coherence(f[m], y2 - y1).mean()))
    assert worst < 0.06  # measured ≤ 0.03
    # the same ISO PSD on the offset track
    G = rp.psd_m3(f)
    for lo, hi in zip(edges[:-1:2], edges[2::2]):
        m = (f >= lo) & (f < hi)
        assert 0.7 < (G22[m] / 8).mean() / G[m].mean() < 1.3


def test_scenario_lateral_offset_moves_the_wheel_path():
    from cp_sim.model.vbi import Scenario, kinematics
    base = kinematics(Scenario(speed_mps=5.0, approach_m=1.0))
    same = kinematics(Scenario(speed_mps=5.0, approach_m=1.0, road_lateral_offset_m=0.0))
    off = kinematics(Scenario(speed_mps=5.0, approach_m=1.0, road_lateral_offset_m=0.3))
    assert np.array_equal(base.h_m, same.h_m)
    assert not np.allclose(base.h_m, off.h_m, atol=1e-4)
    # long waves are shared: the two paths stay strongly correlated at 0.3 m
    assert np.corrcoef(base.h_m[0], off.h_m[0])[0, 1] > 0.5
    with pytest.raises(ValueError, match="road_lateral_offset_m=20"):
        Scenario(road_lateral_offset_m=20.0)
