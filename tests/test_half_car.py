"""Two-axle half car (vehicle.HalfCar) and the rank-2 VBI solver.

Measured (this file's scenarios):
  * rigid ground, dynamic index 1: 1.8874, 1.8874, 11.348, 11.348 Hz = the quarter car's twice;
  * two 98.07 kN axles, 4 m apart, 1 m/s: midspan deflection history within 0.32 % of the
    static superposition P a (3L² − 4a²)/48EI of both loads (peak 1.0106 mm);
  * fast (40 modes) vs dense FE: ≤ 3.4e-9 of the peak for every signal of both axles; 10 modes:
    vehicle and CP accelerations ≤ 4e-5, bridge acceleration under the tyres ≤ 0.8 %;
  * rear CP = front CP delayed by wheelbase/v: 1e-12 m off the bridge; 4e-8 m (the two axles'
    deflections of a 1e4× stiffer bridge) with the bridge;
  * Eq. 5 per axle (whole crossing, no discontinuity cleaning) vs true CP: corr 0.9999997 for
    dynamic index 1 and 0.8. The pipeline's default on-bridge window ends at the instant the
    other axle's load makes the bridge-end rotation kink the CP (v Δw' at the joint): a real
    event at the window edge, so the test processes the whole crossing.
"""
import dataclasses

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from cp_sim.model.bridge_fe import BridgeParams
from cp_sim.model.damage import Crack
from cp_sim.model.dense_reference import simulate_dense
from cp_sim.model.vbi import Scenario, simulate, simulate_batch
from cp_sim.model.vehicle import HalfCar, QuarterCar

from qc_ode import detrend

G = 9.80665
B = BridgeParams()


def test_dynamic_index_one_is_two_quarter_cars():
    qc = QuarterCar().undamped_frequencies_hz()
    hc = HalfCar()
    f = hc.undamped_frequencies_hz()
    assert f == pytest.approx([qc[0], qc[0], qc[1], qc[1]], rel=1e-9)
    assert f == pytest.approx([1.887, 1.887, 11.35, 11.35], abs=0.006)
    assert np.allclose(hc.body_mass_matrix(), np.diag([8900.0, 8900.0]))
    assert hc.static_axle_loads_n() == pytest.approx((QuarterCar().gross_weight_n(),) * 2)
    # another index couples bounce and pitch: the pitch frequency moves, Mb is not diagonal
    f8 = HalfCar(dynamic_index=0.8).undamped_frequencies_hz()
    assert abs(f8[1] - qc[0]) > 0.1
    assert HalfCar(dynamic_index=0.8).body_mass_matrix()[0, 1] != 0
    # explicit inertia, off-centre CG: Mb keeps the body's mass and static moment
    h = HalfCar(front_axle_to_cg_m=1.5, pitch_inertia_kg_m2=3e4)
    Mb = h.body_mass_matrix()
    assert Mb.sum() == pytest.approx(h.body_mass_kg)
    assert sum(h.static_axle_loads_n()) == pytest.approx(h.gross_weight_n())
    assert h.static_axle_loads_n()[0] > h.static_axle_loads_n()[1]  # CG nearer the front


def _midspan_static(P, a):
    """SS beam, point load P at a: midspan deflection P a (3L² − 4a²) / 48 EI (a ≤ L/2)."""
    L, EI = B.length_m, B.flexural_rigidity_n_m2
    a = np.minimum(a, L - a)
    return np.where(a >= 0, P * a * (3 * L**2 - 4 * a**2) / (48 * EI), 0.0)


def test_two_axles_static_midspan_deflection_superposition():
    hc = HalfCar()
    c = simulate(Scenario(speed_mps=1.0, road=None, vehicle=hc, approach_m=0.5, runout_m=0.0))
    Wf, Wr = hc.static_axle_loads_n()
    assert Wf == pytest.approx(98.07e3, rel=1e-3)  # 10 t per axle
    static = _midspan_static(Wf, c.x_m) + _midspan_static(Wr, c.rear_x_m)
    peak = static.max()
    assert peak > 1.5 * _midspan_static(Wf, 7.5)  # both axles on the span at once
    assert -c.bridge_midspan_disp_m.min() == pytest.approx(peak, rel=0.01)
    assert np.abs(-c.bridge_midspan_disp_m - static).max() < 0.01 * peak  # measured 0.32 %
    # the rear axle crosses the whole bridge: the track ends wheelbase past the exit
    assert c.x_m[-1] == pytest.approx(B.length_m + hc.wheelbase_m, abs=1e-9)
    assert c.rear_x_m[0] == pytest.approx(-0.5 - hc.wheelbase_m)
    assert c.rear_on_bridge.sum() == c.on_bridge.sum()


REAR = ("rear_axle_acc_mps2", "rear_body_acc_mps2", "rear_cp_acc_mps2",
        "rear_bridge_acc_at_contact_mps2", "rear_tyre_force_n")


def test_fast_solver_matches_dense_reference_two_contacts():
    sc = Scenario(speed_mps=10.0, vehicle=HalfCar(dynamic_index=0.8), approach_m=2.0, runout_m=1.0,
                  crack=Crack(0.5, 0.3))
    full = dataclasses.replace(sc, n_modes=2 * B.n_elements)
    dense = simulate_dense(full)
    fast_full, fast10 = simulate(full), simulate(sc)
    for name in ("axle_acc_mps2", "body_acc_mps2", "cp_acc_mps2", "bridge_midspan_disp_m",
                 "bridge_acc_at_contact_mps2", "tyre_force_n") + REAR:
        ref = getattr(dense, name)
        assert np.abs(getattr(fast_full, name) - ref).max() < 1e-6 * np.abs(ref).max(), name
    for name, tol in (("axle_acc_mps2", 1e-4), ("body_acc_mps2", 1e-4), ("cp_acc_mps2", 1e-4),
                      ("rear_axle_acc_mps2", 1e-4), ("rear_body_acc_mps2", 1e-4),
                      ("rear_cp_acc_mps2", 1e-4), ("bridge_midspan_disp_m", 1e-3),
                      ("bridge_acc_at_contact_mps2", 0.015), ("rear_bridge_acc_at_contact_mps2", 0.015)):
        ref = getattr(dense, name)
        assert np.abs(getattr(fast10, name) - ref).max() < tol * np.abs(ref).max(), name


def test_batch_mixes_vehicles_and_equals_single():
    scs = [Scenario(speed_mps=9.0, vehicle=HalfCar(), approach_m=1.0, runout_m=0.5),
           Scenario(speed_mps=7.0, vehicle=HalfCar(dynamic_index=0.8), approach_m=1.0, runout_m=0.5,
                    crack=Crack(0.5, 0.3)),
           Scenario(speed_mps=8.0, approach_m=1.0, runout_m=0.5)]
    for sc, r in zip(scs, simulate_batch(scs)):
        one = simulate(sc)
        assert r.scenario == sc
        for name in ("axle_acc_mps2", "cp_acc_mps2") + (REAR if r.wheelbase_m else ()):
            assert np.allclose(getattr(r, name), getattr(one, name), rtol=1e-10, atol=1e-9), name
    assert r.rear_x_m is None and r.wheelbase_m is None  # the quarter car


@pytest.mark.parametrize("speed", [2.3, 7.0])
def test_rear_cp_is_front_cp_delayed(speed):
    hc = HalfCar()
    tau = hc.wheelbase_m / speed  # not a whole number of samples: interpolate
    # (a) a 1e4× stiffer bridge: the CP is the road alone, whichever axle
    c = simulate(Scenario(speed_mps=speed, vehicle=hc, bridge=BridgeParams(youngs_modulus_pa=35e13),
                          approach_m=1.0))
    later = c.t_s - tau >= 0
    front = CubicSpline(c.t_s, c.cp_disp_m)(c.t_s[later] - tau)
    assert np.abs(front - c.rear_cp_disp_m[later]).max() < 1e-5 * np.std(c.cp_disp_m)
    acc = CubicSpline(c.t_s, c.cp_acc_mps2)(c.t_s[later] - tau)
    assert np.median(np.abs(acc - c.rear_cp_acc_mps2[later])) < 1e-4 * np.std(c.cp_acc_mps2)
    assert np.std(c.rear_cp_disp_m[later]) > 1e-3  # a rough road, not a trivial match
    # (b) the default bridge: exact wherever both contacts are on rigid ground
    c = simulate(Scenario(speed_mps=speed, vehicle=hc, approach_m=1.0))
    off = later & ((c.contact_x_m < -0.5) | (c.contact_x_m > B.length_m + 0.5)) \
        & ((c.rear_contact_x_m < -0.5) | (c.rear_contact_x_m > B.length_m + 0.5))
    front = CubicSpline(c.t_s, c.cp_disp_m)(c.t_s[off] - tau)
    assert off.sum() > 1000
    assert np.abs(front - c.rear_cp_disp_m[off]).max() < 1e-9


@pytest.fixture(scope="module")
def smooth_pair():
    return simulate_batch([Scenario(speed_mps=2.0, road=None, vehicle=HalfCar(dynamic_index=d))
                           for d in (1.0, 0.8)])


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("axle", ["front", "rear"])
def test_eq5_per_axle_recovers_true_cp(smooth_pair, which, axle):
    from cp_estimator.crossing.cp_response import QuarterCar as EstQC
    from cp_estimator.signal.derivatives import low_pass
    from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing

    c = smooth_pair[which]
    pre = "rear_" if axle == "rear" else ""
    body, ax, cp = (getattr(c, pre + n) for n in ("body_acc_mps2", "axle_acc_mps2", "cp_acc_mps2"))
    on = getattr(c, pre + "on_bridge")
    # Eq. 5 needs Mw, kT, kV, cV of the axle only — never the body mass or pitch inertia.
    cfg = PipelineConfig(vehicle=EstQC(), remove_discontinuities=False)
    r = process_crossing(c.t_s, body + G, ax + G, c.speed_mps, cfg)
    truth = detrend(low_pass(cp, c.fs_hz))
    est = detrend(r.cp_acc_mps2)
    assert np.corrcoef(est, truth)[0, 1] >= 0.9999
    assert np.corrcoef(est[on], truth[on])[0, 1] >= 0.9999  # measured 0.9999997


@pytest.mark.parametrize("index", [1.0, 0.8])
def test_summed_form_needs_the_body_mass_matrix(smooth_pair, index):
    """P_j − W_j = kT (u_cp,j − w_j) = Mw ẅ_j + (Mb ÿ)_j: exact (Newmark keeps equilibrium)."""
    c = smooth_pair[0 if index == 1.0 else 1]
    hc = c.scenario.vehicle
    Mb = hc.body_mass_matrix()
    Wf, Wr = hc.static_axle_loads_n()
    body = np.stack([c.body_acc_mps2, c.rear_body_acc_mps2])
    for j, (P, W, aw) in enumerate(((c.tyre_force_n, Wf, c.axle_acc_mps2),
                                    (c.rear_tyre_force_n, Wr, c.rear_axle_acc_mps2))):
        lhs = P - W
        rhs = hc.axle_mass_kg * aw + Mb[j] @ body
        assert np.abs(lhs - rhs).max() < 1e-8 * np.abs(lhs).max()
        diag_only = hc.axle_mass_kg * aw + Mb[j, j] * body[j]
        err = np.abs(lhs - diag_only).max() / np.abs(lhs).max()
        assert (err < 1e-8) if index == 1.0 else (err > 0.01)


def test_noise_independent_per_signal():
    sc = Scenario(speed_mps=10.0, vehicle=HalfCar(), approach_m=1.0, runout_m=0.0,
                  noise_ratio=0.02, noise_seed=5)
    a = simulate(sc)
    noises = []
    for n in ("body", "axle", "rear_body", "rear_axle"):
        pre, rest = (("rear_", n[5:]) if n.startswith("rear") else ("", n))
        true = getattr(a, f"{pre}{rest}_acc_mps2")
        meas = getattr(a, f"{pre}{rest}_acc_meas_mps2")
        d = meas - true
        assert np.std(d) / np.sqrt(np.mean(true**2)) == pytest.approx(0.02, rel=0.1), n
        noises.append(d / np.std(d))
    C = np.corrcoef(noises)
    assert np.abs(C[np.triu_indices(4, 1)]).max() < 0.05
    assert not np.array_equal(a.rear_axle_acc_meas_mps2,
                              simulate(dataclasses.replace(sc, noise_seed=6)).rear_axle_acc_meas_mps2)


@pytest.mark.parametrize("kw,needle", [
    ({"wheelbase_m": 0.0}, "wheelbase_m=0.0"), ({"front_axle_to_cg_m": 5.0}, "front_axle_to_cg_m=5.0"),
    ({"dynamic_index": -1.0}, "dynamic_index=-1.0"), ({"pitch_inertia_kg_m2": 0.0}, "pitch_inertia_kg_m2=0.0"),
    ({"body_mass_kg": float("nan")}, "body_mass_kg=nan"),
])
def test_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        HalfCar(**kw)


def test_starts_in_static_equilibrium_on_a_rough_road_and_offset_track():
    """Front and rear wheels at different road levels: the body starts pitched in static
    equilibrium (zero acceleration), and an offset wheel path is shared by both axles."""
    sc = Scenario(speed_mps=5.0, vehicle=HalfCar(dynamic_index=0.8), approach_m=2.0,
                  road=dataclasses.replace(Scenario().road, roughness_class="C"),
                  road_lateral_offset_m=0.35)
    c = simulate(sc)
    assert abs(c.profile_m[0] - c.rear_profile_m[0]) > 1e-4  # really different levels
    typical = np.std(c.axle_acc_mps2)
    for a in (c.body_acc_mps2, c.axle_acc_mps2, c.rear_body_acc_mps2, c.rear_axle_acc_mps2):
        assert abs(a[0]) < 1e-9 * typical
    Wf, Wr = sc.vehicle.static_axle_loads_n()
    assert c.tyre_force_n[0] == pytest.approx(Wf, rel=1e-9)
    assert c.rear_tyre_force_n[0] == pytest.approx(Wr, rel=1e-9)
    tau = sc.vehicle.wheelbase_m / sc.speed_mps
    k = int(round(tau * sc.fs_hz))  # 4 m at 5 m/s = 1600 samples exactly
    off = (c.rear_contact_x_m[k:] < -0.5) & (c.contact_x_m[:-k] < -0.5)
    assert np.abs(c.rear_profile_m[k:] - c.profile_m[:-k])[off].max() < 1e-9
    assert off.sum() > 100


def test_woodbury_cross_terms_matter_and_match_dense():
    """At Δt = 5 ms K̂0 is no longer mass-dominated, so the capacitance's cross terms
    g_Fᵀ K̂0⁻¹ g_R (both tyres on the bridge) count: dropping them gives 4e-5 error here
    (3e-8 at 2 kHz, below the main test's tolerance); the full rank-2 solve 4e-9."""
    sc = Scenario(speed_mps=10.0, vehicle=HalfCar(dynamic_index=0.8), approach_m=2.0, runout_m=1.0,
                  crack=Crack(0.5, 0.3), n_modes=2 * B.n_elements, fs_hz=200.0)
    dense, fast = simulate_dense(sc), simulate(sc)
    for name in ("axle_acc_mps2", "cp_acc_mps2", "bridge_midspan_disp_m", "tyre_force_n") + REAR:
        ref = getattr(dense, name)
        assert np.abs(getattr(fast, name) - ref).max() < 1e-6 * np.abs(ref).max(), name
