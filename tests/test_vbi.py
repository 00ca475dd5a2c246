"""Coupled VBI solver: closed forms (static, Frýba), convergence, dense reference, sanity."""
import dataclasses

import numpy as np
import pytest

from cp_sim.model.bridge_fe import BridgeParams
from cp_sim.model.damage import Crack
from cp_sim.model.road import RoadParams
from cp_sim.model.dense_reference import simulate_dense
from cp_sim.model.vbi import Scenario, simulate, simulate_batch
from cp_sim.model.vehicle import MovingForce, QuarterCar, SprungMass
from cp_sim.model.wheel import Wheel

B = BridgeParams()
B0 = BridgeParams(damping_ratio=0.0)


def test_quarter_car_frequencies():
    assert QuarterCar().undamped_frequencies_hz() == pytest.approx([1.887, 11.35], abs=0.006)
    assert QuarterCar().gross_weight_n() == pytest.approx(98.07e3, rel=1e-3)
    assert SprungMass().undamped_frequencies_hz()[0] == pytest.approx(
        np.sqrt(3.5e6 / 1100) / (2 * np.pi))


def test_quasi_static_midspan_deflection():
    c = simulate(Scenario(speed_mps=1.0, road=None, approach_m=0.5, runout_m=0.0))
    W = QuarterCar().gross_weight_n()
    static = W * B.length_m**3 / (48 * B.flexural_rigidity_n_m2)
    assert -c.bridge_midspan_disp_m.min() == pytest.approx(static, rel=0.01)


def fryba_midspan(P, v, bridge, t, x, n_terms=60):
    """Frýba: undamped SS beam under a constant force P moving at v (downward deflection).
    w = Σ 2P/(μL) [sin Ωn t − (Ωn/ωn) sin ωn t] / (ωn² − Ωn²) sin(nπx/L), Ωn = nπv/L."""
    L, mu, EI = bridge.length_m, bridge.mass_per_length_kg_per_m, bridge.flexural_rigidity_n_m2
    w = np.zeros_like(t)
    for n in range(1, n_terms + 1):
        om, Om = (n * np.pi / L) ** 2 * np.sqrt(EI / mu), n * np.pi * v / L
        w += 2 * P / (mu * L) / (om**2 - Om**2) * (np.sin(Om * t) - Om / om * np.sin(om * t)) \
            * np.sin(n * np.pi * x / L)
    return -w


@pytest.mark.parametrize("speed", [10.0, 30.0])
def test_moving_force_matches_fryba(speed):
    c = simulate(Scenario(speed_mps=speed, bridge=B0, vehicle=MovingForce(1e5), road=None,
                          approach_m=0.0, runout_m=0.0))
    exact = fryba_midspan(1e5, speed, B0, c.t_s, 7.5)
    err = np.abs(c.bridge_midspan_disp_m - exact).max() / np.abs(exact).max()
    assert err < 0.02  # measured ≈ 3e-4
    assert c.axle_acc_mps2 is None and np.all(c.tyre_force_n == 1e5)


def test_halving_time_step_changes_peak_axle_acc_little():
    peaks = []
    for fs in (2000.0, 4000.0):
        c = simulate(Scenario(speed_mps=5.0, fs_hz=fs, approach_m=5.0, runout_m=0.0))
        peaks.append(np.abs(c.axle_acc_mps2[c.on_bridge]).max())
    assert abs(peaks[1] / peaks[0] - 1) < 0.01  # measured ≈ 1e-4


def test_fast_solver_matches_dense_reference_all_modes_and_default():
    sc = Scenario(speed_mps=10.0, approach_m=2.0, runout_m=1.0, crack=Crack(0.5, 0.3))
    full = dataclasses.replace(sc, n_modes=2 * B.n_elements)
    dense = simulate_dense(full)
    fast_full, fast10 = simulate(full), simulate(sc)
    for name in ("axle_acc_mps2", "body_acc_mps2", "cp_acc_mps2", "bridge_midspan_disp_m",
                 "bridge_acc_at_contact_mps2", "tyre_force_n"):
        ref = getattr(dense, name)
        scale = np.abs(ref).max()
        assert np.abs(getattr(fast_full, name) - ref).max() < 1e-6 * scale, name
    # 10 modes (default): vehicle and CP accelerations within 1e-4 of the full model
    # (≈ 2e-5 measured); the bridge acceleration under the tyre, which higher modes feed, 1.5 %.
    for name, tol in (("axle_acc_mps2", 1e-4), ("body_acc_mps2", 1e-4), ("cp_acc_mps2", 1e-4),
                      ("bridge_midspan_disp_m", 1e-3), ("bridge_acc_at_contact_mps2", 0.015)):
        ref = getattr(dense, name)
        assert np.abs(getattr(fast10, name) - ref).max() < tol * np.abs(ref).max(), name


def test_sprung_mass_with_tyre_damping_matches_dense():
    sc = Scenario(speed_mps=8.0, vehicle=SprungMass(damping_n_s_per_m=2000.0), approach_m=1.0,
                  runout_m=0.5, n_modes=40)
    a, d = simulate(sc), simulate_dense(sc)
    assert a.body_acc_mps2 is None
    assert np.abs(a.axle_acc_mps2 - d.axle_acc_mps2).max() < 1e-6 * np.abs(d.axle_acc_mps2).max()


def test_smooth_undamped_spectra_show_f1():
    c = simulate(Scenario(speed_mps=2.0, bridge=B0, road=None, approach_m=5.0, runout_m=0.0))
    f1 = c.frequencies_hz[0]
    for sig in (c.axle_acc_mps2, c.body_acc_mps2, c.cp_acc_mps2):
        s = sig[c.on_bridge] - sig[c.on_bridge].mean()
        n = s.size
        spec = np.abs(np.fft.rfft(s * np.hanning(n), 8 * n))
        f = np.fft.rfftfreq(8 * n, 1 / c.fs_hz)
        band = (f > 3) & (f < 15)  # above body bounce, includes axle hop
        assert f[band][np.argmax(spec[band])] == pytest.approx(f1, rel=0.02)


def test_static_equilibrium_on_rigid_ground():
    c = simulate(Scenario(speed_mps=5.0, road=None, approach_m=3.0, runout_m=0.0))
    before = c.x_m < -0.01
    assert np.abs(c.axle_acc_mps2[before]).max() < 1e-9
    assert np.abs(c.body_acc_mps2[before]).max() < 1e-9
    assert np.allclose(c.tyre_force_n[before], QuarterCar().gross_weight_n(), rtol=1e-12)
    assert np.all(c.bridge_midspan_disp_m[before] == 0)


def test_signal_bookkeeping_and_cp_decomposition():
    c = simulate(Scenario(speed_mps=2.0, approach_m=1.0, runout_m=1.0, crack=Crack(0.5, 0.2)))
    n = c.t_s.size
    for f in dataclasses.fields(c):
        v = getattr(c, f.name)
        if isinstance(v, np.ndarray) and f.name != "frequencies_hz":
            assert v.shape == (n,), f.name
    assert np.allclose(np.diff(c.t_s), 1 / c.fs_hz)
    assert c.x_m[0] == pytest.approx(-1.0) and c.x_m[-1] == pytest.approx(16.0, abs=1e-9)
    off = (c.contact_x_m < 0) | (c.contact_x_m > B.length_m)
    assert np.all(c.bridge_disp_at_contact_m[off] == 0)
    assert np.allclose(c.cp_disp_m, c.bridge_disp_at_contact_m + c.profile_m)
    # CP acceleration = bridge acceleration under the tyre + profile acceleration (+ small
    # convective terms), computed independently (second differences vs Newmark q̈).
    on = c.on_bridge[1:-1]
    resid = (c.cp_acc_mps2 - c.profile_acc_mps2 - c.bridge_acc_at_contact_mps2)[1:-1][on]
    assert np.abs(resid).max() < 0.02 * np.abs(c.bridge_acc_at_contact_mps2).max()
    assert np.all(c.frequencies_hz[:1] < 5.659)  # damaged
    # profile acceleration (v² h'') dwarfs the bridge share on class A at 2 m/s (DESIGN.md)
    assert np.std(c.profile_acc_mps2[c.on_bridge]) > np.std(c.bridge_acc_at_contact_mps2[c.on_bridge])


def test_noise_only_on_measurements_and_seeded():
    sc = Scenario(speed_mps=10.0, approach_m=1.0, runout_m=0.0, noise_ratio=0.02, noise_seed=7)
    a, b = simulate(sc), simulate(sc)
    clean = simulate(dataclasses.replace(sc, noise_ratio=0.0))
    assert np.array_equal(a.axle_acc_meas_mps2, b.axle_acc_meas_mps2)
    assert np.array_equal(a.axle_acc_mps2, clean.axle_acc_mps2)
    assert np.array_equal(clean.axle_acc_meas_mps2, clean.axle_acc_mps2)
    for true, meas in ((a.axle_acc_mps2, a.axle_acc_meas_mps2), (a.body_acc_mps2, a.body_acc_meas_mps2)):
        ratio = np.std(meas - true) / np.sqrt(np.mean(true**2))
        assert ratio == pytest.approx(0.02, rel=0.1)
    other = simulate(dataclasses.replace(sc, noise_seed=8))
    assert not np.array_equal(a.axle_acc_meas_mps2, other.axle_acc_meas_mps2)


def test_batch_equals_single():
    scs = [Scenario(speed_mps=v, approach_m=1.0, runout_m=0.5, crack=cr, wheel=Wheel(w))
           for v, cr, w in ((6.0, None, "disk"), (9.0, Crack(0.5, 0.3), "point"),
                            (7.0, Crack(0.75, 0.1), "patch"))]
    scs.append(Scenario(speed_mps=8.0, vehicle=SprungMass(), approach_m=1.0, runout_m=0.5))
    batch = simulate_batch(scs)
    for sc, r in zip(scs, batch):
        one = simulate(sc)
        assert r.scenario == sc
        assert np.allclose(r.axle_acc_mps2, one.axle_acc_mps2, rtol=1e-10, atol=1e-12)
        assert np.allclose(r.cp_acc_mps2, one.cp_acc_mps2, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("kw,needle", [
    ({"speed_mps": 0.0}, "speed_mps=0.0"), ({"n_modes": 0}, "n_modes=0"),
    ({"noise_ratio": -0.1}, "noise_ratio=-0.1"), ({"approach_m": -1.0}, "approach_m=-1.0"),
])
def test_scenario_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        Scenario(**kw)


def test_speed_independent_disk_table_changes_results_far_below_noise():
    """Kinematics from the tabulated disk envelope (default) vs the disk evaluated at every
    sample (envelope_spacing_m=None): differences ≪ the paper's 2 % noise (measured: CP and
    profile acceleration ≤ 7e-4 rms / 1.2e-2 max of it, axle ≤ 6e-6, body ≤ 3e-8)."""
    for v in (2.037, 6.3):
        sc = Scenario(speed_mps=v, approach_m=1.0, runout_m=0.5, road=RoadParams(roughness_class="C"))
        a = simulate(sc)
        b = simulate(dataclasses.replace(sc, wheel=Wheel(envelope_spacing_m=None)))
        for name, tol in (("cp_acc_mps2", 0.05), ("profile_acc_mps2", 0.05), ("axle_acc_mps2", 1e-3),
                          ("body_acc_mps2", 1e-3)):
            ref = getattr(b, name)
            noise = 0.02 * np.sqrt(np.mean(ref**2))
            assert np.abs(getattr(a, name) - ref).max() < tol * noise, name
