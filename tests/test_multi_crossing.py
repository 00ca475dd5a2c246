"""Road-reference subtraction (cp_estimator.fusion.multi_crossing).

Synthetic checks (pure numpy) and one small simulator case where the method must beat
the paper's single-crossing CP processing. Numbers measured when written:
  * synthetic, 7 m/s, road 100x the bridge: plain CP peak on the road (> 10 Hz), residual
    peak 5.66 Hz (|err| < 0.5 %);
  * cp_sim, class A (32e-6 m^3), 0.8 m disk, 2 % noise, intact, 3 road seeds x 7-10 m/s,
    one 0.5 m/s survey pass per seed: the paper's CP is valid in 0 of 12 crossings (its
    peak is v x a road wavenumber); the residual RMS is 1.9-6.4 % of the CP's; the 12
    residual spectra pooled give 5.741 Hz (FE 5.659 Hz, +1.4 %; prominence 3.8, peak/median
    4.0), the CP spectra pooled the same way peak at 12.0 Hz and are invalid. With one road
    seed (4 passes) the pooled residual gives 5.836 Hz (+3.1 %): not enough passes.
"""
import numpy as np
import pytest

from cp_estimator.fusion.multi_crossing import (RoadReference, RoadSubtractionConfig, band_of,
                                         identify_with_reference, max_reference_speed_mps,
                                         pooled_estimate, road_reference, spatial_low_pass,
                                         speed_aware_spectrum, subtract_road)
from cp_estimator.signal.spectrum import SpectrumConfig, amplitude_spectrum, identify_frequency

FS = 2000.0
L = 15.0
F1 = 5.66


def _road_curvature(x, seed=0):
    """A band-limited (≤ 2.8 cycles/m) curvature with class-A-like weighting (1/m)."""
    rng = np.random.default_rng(seed)
    n = np.linspace(0.2, 2.8, 40)
    amp = 0.02 * n / n.max()
    ph = rng.uniform(0, 2 * np.pi, n.size)
    return np.sum(amp[:, None] * np.cos(2 * np.pi * n[:, None] * x[None, :] + ph[:, None]), axis=0)


def _crossing(v, x0=0.0, x1=L, bridge_amp=0.02, seed=0, noise=0.0):
    t = np.arange(0.0, (x1 - x0) / v, 1.0 / FS)
    x = x0 + v * t
    inside = np.clip(x / L, 0, 1)
    bridge = bridge_amp * np.sin(np.pi * inside) * np.sin(2 * np.pi * F1 * t)
    cp = v**2 * _road_curvature(x, seed) + bridge
    if noise:
        cp = cp + np.random.default_rng(seed + 1).normal(0, noise, t.size)
    return t, x, cp


def test_spatial_low_pass_keeps_the_road_and_drops_the_bridge():
    dx = 1e-3
    x = np.arange(-3, L + 3, dx)
    road = _road_curvature(x)
    bridge = 0.01 * np.sin(2 * np.pi * 11.3 * x)          # f1 / 0.5 m/s in cycles/m
    out = spatial_low_pass(road + bridge, dx, 5.0, 6.0)
    inner = (x > 0) & (x < L)
    assert np.std((out - road)[inner]) < 0.01 * np.std(road[inner])


def test_residual_recovers_the_bridge_where_the_cp_cannot():
    _, xr, cpr = _crossing(0.5, -3.0, L + 3.0, bridge_amp=0.0005)
    ref = road_reference(xr, cpr, 0.5, min_bridge_frequency_hz=4.0)
    _, x, cp = _crossing(7.0, bridge_amp=0.02)
    raw, _ = identify_frequency(cp, FS)
    assert raw.candidate_hz > 10.0                        # the road wins in the CP
    est, resid, _ = identify_with_reference(x, cp, 7.0, FS, ref)
    assert est.valid and abs(est.frequency_hz - F1) / F1 < 0.005
    assert np.std(resid) < 0.1 * np.std(cp)


def test_config_and_input_validation():
    with pytest.raises(ValueError, match="spatial_pass_cycles_per_m"):
        RoadSubtractionConfig(spatial_pass_cycles_per_m=2.0)
    with pytest.raises(ValueError, match="spatial_stop_cycles_per_m"):
        RoadSubtractionConfig(spatial_stop_cycles_per_m=4.0)
    _, xr, cpr = _crossing(2.0)
    with pytest.raises(ValueError, match="reference pass must be"):
        road_reference(xr, cpr, 2.0, min_bridge_frequency_hz=5.0)
    assert max_reference_speed_mps(5.0) == pytest.approx(5.0 / 6.0)
    ref = road_reference(xr, cpr, 2.0)
    with pytest.raises(ValueError, match="outside the reference"):
        subtract_road(xr + 5.0, cpr, 2.0, FS, ref)
    with pytest.raises(ValueError, match="strictly increasing"):
        road_reference(xr[::-1], cpr, 2.0)
    with pytest.raises(ValueError, match="speed_mps"):
        road_reference(xr, cpr, -1.0)


def test_speed_aware_band():
    sa = speed_aware_spectrum(1.0)
    assert sa.band_low_hz == pytest.approx(1.1 * 2.83) and sa.band_high_hz == 20.0
    assert speed_aware_spectrum(7.0) is None              # 1.1 x 7 x 2.83 > 19 Hz: no band left


def test_pooling_beats_single_noisy_spectra():
    """Each pass (40 m records): the bridge tone plus a stronger spurious tone whose place
    moves with the speed, as a left-over road peak does. Singles: the spurious tone wins
    (1 of 5 right); pooled: 5.68 Hz, prominence 3.3, peak/median 80 (measured)."""
    cfg = SpectrumConfig(band_low_hz=3.0, band_high_hz=12.0)
    length = 40.0
    bands, singles = [], 0
    for k, v in enumerate((6.0, 7.0, 8.0, 9.0, 10.0)):
        t = np.arange(0, length / v, 1 / FS)
        x = (0.5 * np.sin(2 * np.pi * F1 * t) + 0.8 * np.sin(2 * np.pi * (0.9 * v + 0.35) * t)
             + np.random.default_rng(k).normal(0, 0.1, t.size))
        spec = amplitude_spectrum(x, FS, cfg)
        e, _ = identify_frequency(x, FS, cfg)
        singles += bool(e.valid and abs(e.frequency_hz - F1) / F1 < 0.02)
        bands.append(band_of(spec, cfg))
    pooled = pooled_estimate(bands, resolution_hz=10.0 / length, n_samples=8000, config=cfg)
    assert singles <= 1
    assert pooled.valid and abs(pooled.frequency_hz - F1) / F1 < 0.01
    assert pooled.prominence > 2.5


def test_method_beats_cp_on_simulated_class_a_crossings():
    """7-10 m/s, intact, three road realisations (one 0.5 m/s survey pass each), 2 % noise."""
    vbi = pytest.importorskip("cp_sim.model.vbi")
    from cp_sim.model.road import RoadParams
    from cp_estimator.crossing.pipeline import process_crossing
    cfg = RoadSubtractionConfig()
    speeds = (7.0, 8.0, 9.0, 10.0)
    scs = []
    for seed in (0, 1, 2):
        road = RoadParams(gd_n0_m3=32e-6, seed=seed)
        scs.append(vbi.Scenario(speed_mps=0.5, road=road, noise_ratio=0.02, noise_seed=99 + seed, runout_m=4.0))
        scs += [vbi.Scenario(speed_mps=v, road=road, noise_ratio=0.02, noise_seed=int(10 * v) + seed, runout_m=1.0)
                for v in speeds]
    crossings = vbi.simulate_batch(scs)
    f1 = float(crossings[0].frequencies_hz[0])
    bands, bands_cp, n_cp_ok, ratios = [], [], 0, []
    for i in range(0, len(crossings), 1 + len(speeds)):
        c = crossings[i]
        m = (c.x_m >= -3) & (c.x_m <= L + 3)
        e = process_crossing(c.t_s[m], c.body_acc_meas_mps2[m], c.axle_acc_meas_mps2[m], c.speed_mps)
        ref = road_reference(c.x_m[m], e.cp_acc_mps2, c.speed_mps, min_bridge_frequency_hz=4.0)
        for c in crossings[i + 1:i + 1 + len(speeds)]:
            m = c.on_bridge
            e = process_crossing(c.t_s[m], c.body_acc_meas_mps2[m], c.axle_acc_meas_mps2[m], c.speed_mps)
            n_cp_ok += bool(e.valid and abs(e.f_cp_hz - f1) / f1 < 0.02)
            _, resid, spec = identify_with_reference(c.x_m[m], e.cp_acc_mps2, c.speed_mps, c.fs_hz, ref, cfg)
            ratios.append(np.std(resid) / np.std(e.cp_acc_mps2))
            bands.append(band_of(spec, cfg.spectrum))
            bands_cp.append(band_of(amplitude_spectrum(e.cp_acc_mps2, c.fs_hz, cfg.spectrum), cfg.spectrum))
    res = 7.0 / L
    pooled = pooled_estimate(bands, res, 1000, cfg.spectrum)
    control = pooled_estimate(bands_cp, res, 1000, cfg.spectrum)
    assert n_cp_ok == 0                                   # the paper's CP fails at 7-10 m/s
    assert max(ratios) < 0.15                             # road removed: residual RMS / CP RMS
    assert pooled.valid and abs(pooled.frequency_hz - f1) / f1 < 0.02
    assert not (control.valid and abs(control.frequency_hz - f1) / f1 < 0.02)
