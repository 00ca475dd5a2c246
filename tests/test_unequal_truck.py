"""A two-axle truck with unequal axles (vehicle.HalfCar's rear_* fields) in the simulator.

The truck (issue 21): front axle 700 kg, kV 1.2e6, cV 2.5e4, kT 1.8e6; rear 1400 kg, kV 3.0e6,
cV 5.0e4, kT 4.5e6; body 15500 kg, J 51000 kg m² (dynamic index J/(M a b) = 0.9988: Mb nearly, not exactly,
diagonal), CG 2.84 m behind the front axle, wheelbase 4.0 m. Road loads 5.20 t front, 12.41 t
rear (lever rule).

Measured (this file):
  * rigid ground: 1.990, 2.015, 10.553, 11.771 Hz (bounce/pitch, two axle hops), the same
    to 1e-12 from an independent eigen-solution in CG coordinates (heave, pitch);
  * the default HalfCar is bit-identical to the equal-axle model before the rear_* fields
    (matrices, loads and a whole noisy crossing; checked once against the previous commit's
    vehicle.py, and here against explicit rear values equal to the front's).
"""
import dataclasses

import numpy as np
import pytest
import scipy.linalg

from cp_sim.model.vbi import Scenario, simulate
from cp_sim.model.vehicle import HalfCar

G = 9.80665

TRUCK = HalfCar(body_mass_kg=15500.0, pitch_inertia_kg_m2=51000.0, front_axle_to_cg_m=2.84,
                wheelbase_m=4.0,
                axle_mass_kg=700.0, suspension_stiffness_n_per_m=1.2e6,
                suspension_damping_n_s_per_m=2.5e4, tyre_stiffness_n_per_m=1.8e6,
                rear_axle_mass_kg=1400.0, rear_suspension_stiffness_n_per_m=3.0e6,
                rear_suspension_damping_n_s_per_m=5.0e4, rear_tyre_stiffness_n_per_m=4.5e6)


def test_per_axle_values():
    assert TRUCK.axle_masses_kg == (700.0, 1400.0)
    assert TRUCK.suspension_stiffnesses_n_per_m == (1.2e6, 3.0e6)
    assert TRUCK.suspension_dampings_n_s_per_m == (2.5e4, 5.0e4)
    assert TRUCK.tyre_stiffnesses_n_per_m == (1.8e6, 4.5e6)
    qr = TRUCK.quarter_car(1)
    assert (qr.axle_mass_kg, qr.suspension_stiffness_n_per_m, qr.suspension_damping_n_s_per_m,
            qr.tyre_stiffness_n_per_m) == (1400.0, 3.0e6, 5.0e4, 4.5e6)
    assert qr.body_mass_kg == pytest.approx(TRUCK.body_mass_matrix()[1, 1])


def test_static_axle_loads_lever_rule():
    Wf, Wr = TRUCK.static_axle_loads_n(G)
    assert Wf + Wr == pytest.approx((15500.0 + 700.0 + 1400.0) * G, rel=1e-12)
    # body weight split by a/b: front carries b/l, rear a/l, plus each axle's own weight
    assert Wf == pytest.approx(15500.0 * G * (4.0 - 2.84) / 4.0 + 700.0 * G, rel=1e-12)
    assert Wr == pytest.approx(15500.0 * G * 2.84 / 4.0 + 1400.0 * G, rel=1e-12)
    assert Wf / G == pytest.approx(5195.0, abs=1.0) and Wr / G == pytest.approx(12405.0, abs=1.0)
    # the simulator starts in that equilibrium on a rough road: tyre forces = W_j, no acceleration
    c = simulate(Scenario(speed_mps=5.0, vehicle=TRUCK, approach_m=2.0, runout_m=0.0,
                          noise_ratio=0.0))
    assert c.tyre_force_n[0] == pytest.approx(Wf, rel=1e-9)
    assert c.rear_tyre_force_n[0] == pytest.approx(Wr, rel=1e-9)
    for a in (c.body_acc_mps2, c.axle_acc_mps2, c.rear_body_acc_mps2, c.rear_axle_acc_mps2):
        assert abs(a[0]) < 1e-9 * np.std(c.axle_acc_mps2)


def _frequencies_in_cg_coordinates(h: HalfCar) -> np.ndarray:
    """Independent eigen-solution: DOFs (heave yc, pitch θ, wF, wR), yF = yc + aθ, yR = yc − bθ."""
    a, b = h.a_m, h.b_m
    kv, kt, mw = h.suspension_stiffnesses_n_per_m, h.tyre_stiffnesses_n_per_m, h.axle_masses_kg
    M = np.diag([h.body_mass_kg, h.pitch_inertia, mw[0], mw[1]])
    K = np.zeros((4, 4))
    # each suspension spring stretches by (body point − axle): its gradient in these DOFs
    for j, lever in ((0, a), (1, -b)):
        e = np.zeros(4)
        e[0], e[1], e[2 + j] = 1.0, lever, -1.0
        K += kv[j] * np.outer(e, e)
        K[2 + j, 2 + j] += kt[j]
    return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)) / (2 * np.pi)


def test_modal_frequencies_against_cg_eigen_solution():
    f = TRUCK.undamped_frequencies_hz()
    assert f == pytest.approx(_frequencies_in_cg_coordinates(TRUCK), rel=1e-12)
    assert f == pytest.approx([1.990, 2.015, 10.553, 11.771], abs=0.001)
    # decoupled limits: each axle hop is close to sqrt((kV + kT)/Mw) of its own axle
    hop = [np.sqrt((kv + kt) / m) / (2 * np.pi) for kv, kt, m in
           zip(TRUCK.suspension_stiffnesses_n_per_m, TRUCK.tyre_stiffnesses_n_per_m,
               TRUCK.axle_masses_kg)]
    assert sorted(hop) == pytest.approx(f[2:], rel=0.05)
    # and the default half car too
    assert HalfCar().undamped_frequencies_hz() == pytest.approx(
        _frequencies_in_cg_coordinates(HalfCar()), rel=1e-12)


def test_default_is_bit_identical_to_equal_axles():
    d = HalfCar()
    explicit = HalfCar(rear_axle_mass_kg=1100.0, rear_suspension_stiffness_n_per_m=2e6,
                       rear_suspension_damping_n_s_per_m=4e4, rear_tyre_stiffness_n_per_m=3.5e6)
    # the equal-axle matrices written out from Table 2 (the model before per-axle values)
    Mb = np.diag([8900.0, 8900.0])
    assert np.array_equal(d.mass_matrix(), scipy.linalg.block_diag(Mb, 1100.0 * np.eye(2)))
    S = np.array([[1, 0, -1, 0], [0, 1, 0, -1], [-1, 0, 1, 0], [0, -1, 0, 1]], dtype=float)
    assert np.array_equal(d.stiffness_matrix_without_tyre(), 2e6 * S)
    assert np.array_equal(d.damping_matrix_without_tyre(), 4e4 * S)
    assert d.tyre_stiffnesses_n_per_m == (3.5e6, 3.5e6)
    assert d.static_axle_loads_n() == (8900.0 * G + 1100.0 * G,) * 2
    for m in ("mass_matrix", "damping_matrix_without_tyre", "stiffness_matrix_without_tyre"):
        assert np.array_equal(getattr(d, m)(), getattr(explicit, m)()), m
    sc = Scenario(speed_mps=9.0, vehicle=d, approach_m=1.0, runout_m=0.5, noise_ratio=0.02)
    a, b = simulate(sc), simulate(dataclasses.replace(sc, vehicle=explicit))
    for f in dataclasses.fields(a):
        x = getattr(a, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, getattr(b, f.name)), f.name


@pytest.mark.parametrize("kw,needle", [
    ({"rear_axle_mass_kg": 0.0}, "rear_axle_mass_kg=0.0"),
    ({"rear_suspension_damping_n_s_per_m": -1.0}, "rear_suspension_damping_n_s_per_m=-1.0"),
    ({"rear_tyre_stiffness_n_per_m": float("inf")}, "rear_tyre_stiffness_n_per_m=inf"),
])
def test_rear_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        HalfCar(**kw)
    HalfCar(rear_suspension_damping_n_s_per_m=0.0)  # an undamped rear suspension is a value


def test_bridge_pass_builds_the_truck():
    from cp_sim.bridge_pass.config import ConfigError, validate
    from cp_sim.bridge_pass.sim import build_vehicle
    raw = dict(vehicle_model="half_car", half_car_body_mass_kg=15500.0, pitch_inertia_kg_m2=51000.0,
               front_axle_to_cg_m=2.84, axle_mass_kg=700.0, suspension_stiffness_n_per_m=1.2e6,
               suspension_damping_n_s_per_m=2.5e4, tyre_stiffness_n_per_m=1.8e6,
               rear_axle_mass_kg=1400.0, rear_suspension_stiffness_n_per_m=3.0e6,
               rear_suspension_damping_n_s_per_m=5.0e4, rear_tyre_stiffness_n_per_m=4.5e6)
    assert build_vehicle(validate(raw)) == TRUCK
    assert build_vehicle(validate({"vehicle_model": "half_car"})) == HalfCar()
    with pytest.raises(ConfigError, match="front_axle_to_cg_m=4.5"):
        validate({"vehicle_model": "half_car", "front_axle_to_cg_m": 4.5})
    with pytest.raises(ConfigError, match="rear_suspension_damping_n_s_per_m=-0.5"):
        validate({"vehicle_model": "half_car", "rear_suspension_damping_n_s_per_m": -0.5})


# --- the CP of each axle of the rigid body (cp_estimator.crossing.rigid_body_cp) -------------

def _estimator_vehicle(h: HalfCar):
    """The estimator's description of a simulated HalfCar (what a registry entry would say)."""
    from cp_estimator.crossing.rigid_body_cp import Axle, TwoAxleVehicle
    per_axle = ("axle_masses_kg", "suspension_stiffnesses_n_per_m", "suspension_dampings_n_s_per_m",
                "tyre_stiffnesses_n_per_m")
    axles = tuple(Axle(*(getattr(h, name)[j] for name in per_axle)) for j in (0, 1))
    return TwoAxleVehicle(h.wheelbase_m, h.body_mass_kg, h.pitch_inertia, h.a_m, axles)


SOFT_PITCH = dataclasses.replace(TRUCK, pitch_inertia_kg_m2=35000.0)  # dynamic index 0.685


@pytest.fixture(scope="module")
def truck_crossings():
    from cp_sim.model.vbi import simulate_batch
    from cp_sim.model.road import RoadParams
    scs = [Scenario(speed_mps=2.0, road=road, vehicle=v, noise_ratio=0.0)
           for road in (None, RoadParams()) for v in (TRUCK, SOFT_PITCH)]
    return simulate_batch(scs)


def _cp_errors(c):
    """Relative RMS error per axle (front, rear) of Eq. 5 per axle, the rigid-body summed form and
    the summed form with Mb's diagonal only, against the simulator's true CP acceleration
    (both band-limited alike, detrended, on that axle's on-bridge samples). The IMU signals go
    in with +g (REP-145) and through the pipeline's offset removal and derivatives."""
    from qc_ode import detrend
    from cp_estimator.crossing.cp_response import cp_summed
    from cp_estimator.crossing.rigid_body_cp import cp_eq5_per_axle, cp_rigid_body
    from cp_estimator.signal.derivatives import band_limited_derivatives, low_pass
    v, fs = _estimator_vehicle(c.scenario.vehicle), c.fs_hz

    def both(front, rear):  # (acc, jerk, snap), each (2, n)
        d = [band_limited_derivatives(getattr(c, n) + G, fs) for n in (front, rear)]
        return [np.stack([d[0][i], d[1][i]]) for i in range(3)]
    aw, jw, sw = both("axle_acc_mps2", "rear_axle_acc_mps2")
    av, jv, sv = both("body_acc_mps2", "rear_body_acc_mps2")
    forms = {"eq5": cp_eq5_per_axle(aw, jw, sw, av, jv, v), "rigid": cp_rigid_body(aw, sw, sv, v),
             "diagonal": np.stack([cp_summed(aw[j], sw[j], sv[j], v.quarter_car(j)) for j in (0, 1)])}
    out = {}
    for name, cp in forms.items():
        errs = []
        for j, pre in ((0, ""), (1, "rear_")):
            on = getattr(c, pre + "on_bridge")
            truth = detrend(low_pass(getattr(c, pre + "cp_acc_mps2"), fs)[on])
            e = detrend(cp[j][on]) - truth
            errs.append(float(np.sqrt(np.mean(e**2) / np.mean(truth**2))))
        out[name] = errs
    return out


@pytest.mark.parametrize("which", range(4))
def test_rigid_body_cp_recovers_true_cp_per_axle(truck_crossings, which):
    """Measured (front, rear) relative RMS error, smooth road: Eq. 5 5.5e-4, 6.4e-4; rigid body
    4.9e-4, 5.3e-4 at J = 51000 and 35000 kg m² alike; the diagonal-only summed form 5.5e-4,
    7.6e-4 at J = 51000 (index 0.9988) but 5.4e-2, 0.17 at J = 35000 (index 0.685). Class A
    road: Eq. 5 7.5e-5, 7.1e-5; rigid 3.8e-5, 3.1e-5 (4.7e-5, 3.3e-5); diagonal 7.0e-4, 3.0e-4
    (0.22, 0.12)."""
    c = truck_crossings[which]
    err = _cp_errors(c)
    assert max(err["eq5"]) < 2e-3 and max(err["rigid"]) < 2e-3, err
    if c.scenario.vehicle is SOFT_PITCH:
        # pitch couples the ends: the body IMU above the other axle is needed
        assert min(err["diagonal"]) > 0.02, err


def test_body_mass_matrix_is_the_simulators():
    from cp_estimator.crossing.rigid_body_cp import TwoAxleVehicle
    from cp_estimator.crossing.cp_response import QuarterCar as EstQC
    for h in (TRUCK, SOFT_PITCH, HalfCar(), HalfCar(front_axle_to_cg_m=1.5, pitch_inertia_kg_m2=3e4)):
        v = _estimator_vehicle(h)
        assert np.allclose(v.body_mass_matrix(), h.body_mass_matrix(), rtol=1e-14, atol=0)
        for j in (0, 1):
            assert v.quarter_car(j) == EstQC(**dataclasses.asdict(h.quarter_car(j)))
    assert TwoAxleVehicle.from_quarter_car(EstQC(), 4.0) == _estimator_vehicle(HalfCar())
    assert _estimator_vehicle(TRUCK).dynamic_index == pytest.approx(51000 / (15500 * 2.84 * 1.16))


def test_equal_axles_index_one_give_todays_numbers_exactly():
    """Today's vehicle.* parameters as a two-axle body: the quarter car's CP (Eq. 5 bit for bit;
    the summed form through θ = Mw/kT, Mb/kT to rounding, the coupling an exact 0)."""
    from cp_estimator.crossing.cp_response import QuarterCar as EstQC, cp_eq5, cp_summed
    from cp_estimator.crossing.rigid_body_cp import TwoAxleVehicle, cp_eq5_per_axle, cp_rigid_body
    v = TwoAxleVehicle.from_quarter_car(EstQC(), 4.0)
    assert np.array_equal(v.body_mass_matrix(), np.diag([8900.0, 8900.0]))
    assert v.quarter_car(0) == v.quarter_car(1) == EstQC()
    rng = np.random.default_rng(1)
    aw, jw, sw, av, jv, sv = (rng.standard_normal((2, 500)) * s for s in (1, 1e2, 1e4, 1, 1e2, 1e4))
    rigid = cp_rigid_body(aw, sw, sv, v)
    eq5 = cp_eq5_per_axle(aw, jw, sw, av, jv, v)
    for j in (0, 1):
        assert np.allclose(rigid[j], cp_summed(aw[j], sw[j], sv[j], EstQC()), rtol=1e-13, atol=1e-13)
        assert np.array_equal(eq5[j], cp_eq5(aw[j], jw[j], sw[j], av[j], jv[j], EstQC()))


@pytest.mark.parametrize("kw,needle", [
    ({"cg_behind_front_axle_m": 4.0}, "cg_behind_front_axle_m=4.0"),
    ({"pitch_inertia_kg_m2": 0.0}, "pitch_inertia_kg_m2=0.0"),
    ({"axles": ()}, "axles=()"),
])
def test_two_axle_vehicle_validation(kw, needle):
    from cp_estimator.crossing.rigid_body_cp import TwoAxleVehicle
    base = dict(wheelbase_m=4.0, body_mass_kg=15500.0, pitch_inertia_kg_m2=51000.0,
                cg_behind_front_axle_m=2.84)
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        TwoAxleVehicle(**{**base, **kw})


@pytest.mark.parametrize("which", [0, 1])
def test_tyre_forces_are_the_simulators(truck_crossings, which):
    """P_j = W_j + Mw_j ẅ_j + (Mb ÿ)_j: the simulator's tyre forces from its accelerations,
    to 1e-8 of the dynamic part (Newmark keeps the equilibrium exactly), at J = 51000 and 35000."""
    from cp_estimator.crossing.rigid_body_cp import tyre_forces
    c = truck_crossings[2 + which]  # the rough road
    v = _estimator_vehicle(c.scenario.vehicle)
    P = tyre_forces(np.stack([c.axle_acc_mps2, c.rear_axle_acc_mps2]),
                    np.stack([c.body_acc_mps2, c.rear_body_acc_mps2]), v, G)
    W = c.scenario.vehicle.static_axle_loads_n(G)
    for j, truth in enumerate((c.tyre_force_n, c.rear_tyre_force_n)):
        assert np.abs(P[j] - truth).max() < 1e-8 * np.abs(truth - W[j]).max()
        assert P[j][0] == pytest.approx(W[j], rel=1e-12)  # the lever rule, from Mb's row sums


def test_tyre_force_parts_sum_to_the_tyre_forces(truck_crossings):
    """The body and axle parts the modal fit scales separately while the masses are assumed."""
    from cp_estimator.crossing.rigid_body_cp import tyre_force_parts, tyre_forces
    c = truck_crossings[2]
    v = _estimator_vehicle(c.scenario.vehicle)
    aw, ab = np.stack([c.axle_acc_mps2, c.rear_axle_acc_mps2]), np.stack([c.body_acc_mps2, c.rear_body_acc_mps2])
    parts = tyre_force_parts(aw, ab, v, G)
    assert parts.shape == (2, 2, aw.shape[1])
    assert np.allclose(parts.sum(axis=1), tyre_forces(aw, ab, v, G), rtol=1e-12, atol=1e-9)
    # the axle part is the axle's own: its mass times (g + its acceleration)
    assert np.allclose(parts[1, 1], 1400.0 * (G + c.rear_axle_acc_mps2), rtol=1e-12)
