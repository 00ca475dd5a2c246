"""The vehicle's own frequency is not the bridge's: the CP error (each axle's snap, what a CP of
wrong parameters leaves) allowed for in the mode-1 fit, bounded (FusionConfig.cp_error_bound: a
state whose peak moves under the allowance is refused; the default) or projected out
(FusionConfig.cp_error_terms, off by default): docs/vehicle_frequency.md.

The trial case is the one that reported the truck's rear axle hop as a valid f1: a 25 m span
known by its span alone (candidates 1.9-11.8 Hz), the unequal truck with the empty truck's data
sheet (tyres 11-13 % soft), 11.5-12.5 m/s, too little road for the self-calibration."""
import numpy as np
import pytest

from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.fusion.modal_fit import ModalFitConfig, modal_profile, mode_shape

TRUCK = dict(body_mass_kg=15500.0, axle_mass_kg=700.0, suspension_stiffness_n_per_m=1.2e6,
             suspension_damping_n_s_per_m=2.5e4, tyre_stiffness_n_per_m=1.8e6, wheelbase_m=4.0,
             front_axle_to_cg_m=2.84, pitch_inertia_kg_m2=51000.0, rear_axle_mass_kg=1400.0,
             rear_suspension_stiffness_n_per_m=3.0e6, rear_suspension_damping_n_s_per_m=5.0e4,
             rear_tyre_stiffness_n_per_m=4.5e6)
# scripts/demo/vehicles.yaml's truck1: the empty truck's data sheet
DATA_SHEET = {"wheelbase_m": 4.0,
              "body": {"mass_kg": 11000, "pitch_inertia_kg_m2": 36000, "cg_behind_front_axle_m": 2.4},
              "axles": [{"axle_mass_kg": 700, "suspension_stiffness_n_per_m": 1.2e6,
                         "suspension_damping_n_s_per_m": 2.5e4, "tyre_stiffness_n_per_m": 1.6e6},
                        {"axle_mass_kg": 1400, "suspension_stiffness_n_per_m": 3.0e6,
                         "suspension_damping_n_s_per_m": 5.0e4, "tyre_stiffness_n_per_m": 3.9e6}]}
REAR_HOP_HZ = 11.77     # the truck on rigid ground (tests/test_unequal_truck.py)


def _hop_trial(fusion=None, n=16):
    from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=n, n_after=0, span_m=25.0, deck_depth_m=1.25,
                           known="span", truck=TRUCK, registry=DATA_SHEET, calibration=True, approach_m=30.0,
                           speed_min_mps=11.5, speed_max_mps=12.5)
    return run_trial(cfg, 5, fusion_config=fusion)


@pytest.fixture(scope="module")
def hop_trial():
    return _hop_trial(FusionConfig(cp_error_terms=True))


def test_with_the_cp_error_terms_the_axle_hop_is_not_reported_as_f1(hop_trial):
    tr = hop_trial
    fe = tr["f_intact_hz"]
    assert fe == pytest.approx(3.39, abs=0.01)
    # never a valid f1 away from the bridge's, nor a single-crossing fit at the hop
    assert not any(s["valid"] and abs(s["f1_hz"] - fe) > 0.05 * fe for s in tr["states"])
    assert not any(c["residual_valid"] and abs(c["f_residual_hz"] - REAR_HOP_HZ) < 0.05 * REAR_HOP_HZ
                   for c in tr["crossings"])
    # the CP kept the nominal (data sheet) parameters throughout: no road to calibrate on
    assert all(c["calibration"].startswith("nominal") for c in tr["crossings"])


def test_by_default_a_peak_that_needs_the_assumed_parameters_is_refused():
    """The default fit still peaks at the hop (its single fits do), but the pooled state is
    refused: allowing each CP ±30 % of its Mw/kT term (FusionConfig.cp_error_bound) moves the peak
    away. Without that check (bound 0, the fit before it) the hop passes as a valid f1: the limit
    the check removes, and proof that the assertions on the default can fail."""
    assert FusionConfig().cp_error_terms is False and FusionConfig().cp_error_bound == 0.3
    tr = _hop_trial()
    fe = tr["f_intact_hz"]
    assert not any(s["valid"] and abs(s["f1_hz"] - fe) > 0.05 * fe for s in tr["states"])
    last = tr["states"][-1]
    assert not last["valid"] and "depends on the vehicle's assumed parameters" in last["reason"], last
    assert sum(c["residual_valid"] and abs(c["f_residual_hz"] / REAR_HOP_HZ - 1) < 0.05 for c in tr["crossings"]) >= 8
    unchecked = _hop_trial(FusionConfig(cp_error_bound=0.0))["states"][-1]
    assert unchecked["valid"] and abs(unchecked["f1_hz"] / REAR_HOP_HZ - 1) < 0.03, unchecked


def test_the_calibration_reason_stays_one_line_over_a_drive(hop_trial):
    """Every crossing of that trial adds a too-short stretch of road; the report names their kind,
    count and the newest, not each one."""
    reason = hop_trial["crossings"][-1]["calibration"]
    assert "x16, the last:" in reason and len(reason) < 200, reason


# --- the CP error, on a synthetic crossing -----------------------------------------------------

F1, L_SYN = 5.66, 15.0


def _synthetic_crossing():
    """One axle at 12 m/s over a 15 m, 5.66 Hz bridge, driven by a tyre force that carries the
    axle's hop (narrow-band noise at 11.5 Hz): (t, x, P, the bridge under the tyre, the hop's
    snap, the generator for the noise)."""
    from scipy import signal
    fs, v, fh = 200.0, 12.0, 11.5
    t = np.arange(0.0, L_SYN / v + 0.3, 1 / fs)
    x = v * t
    rng = np.random.default_rng(1)
    b, a = signal.butter(2, [0.8 * fh, 1.2 * fh], btype="band", fs=fs)
    hop = signal.filtfilt(b, a, rng.standard_normal(t.size))
    hop /= hop.std()
    P = 1.2e5 + 2.0e4 * hop + 3e3 * np.sin(2 * np.pi * 1.9 * t)
    w = 2 * np.pi * F1
    _, q, _ = signal.lsim(([1.0], [1.0, 2 * 0.02 * w, w * w]), mode_shape(x, L_SYN) * P, t)
    bridge = np.gradient(np.gradient(mode_shape(x, L_SYN) * q, t), t)
    return t, x, P, bridge, np.gradient(np.gradient(hop, t), t), rng

def test_the_axles_own_snap_is_not_evidence_of_the_bridge():
    """Residual = a 5.66 Hz bridge under the tyre force + a CP error that is the axle's snap (its
    hop, narrow-band noise at 11.5 Hz, which the force carries too) 20x the bridge's RMS. Without
    the nuisance the fit misses f1 (6.92 Hz); with the snap projected out it finds it."""
    t, x, P, bridge, snap, rng = _synthetic_crossing()
    L, f1 = L_SYN, F1
    r = bridge + 20 * np.std(bridge) * snap / np.std(snap) + 0.05 * np.std(bridge) * rng.standard_normal(t.size)
    f = np.arange(3.0, 13.0, 0.02)
    cfg = ModalFitConfig(band_hz=(2.5, 14.0))
    plain = modal_profile(t, [x], [P], t, r, f, L, None, cfg)
    clean = modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=snap[None, :])
    assert abs(f[np.argmax(plain)] - f1) > 0.5
    assert abs(f[np.argmax(clean)] - f1) < 0.05 and clean.max() > 0.9


def test_a_nuisance_of_zeros_changes_nothing_and_the_evidence_carries_the_snaps():
    """An all-zero regressor (nothing measured) leaves the profile as it is; the pipeline's
    estimates hand each axle's snap to the evidence, and fleet's light evidence drops them."""
    from cp_estimator.crossing.pipeline import process_crossing
    from cp_estimator.fusion.fleet_fusion import FleetFusion, evidence_from_estimates
    fs, L = 200.0, 15.0
    t = np.arange(0.0, 2.0, 1 / fs)
    x = 8.0 * t
    P = 1.2e5 + 3e3 * np.sin(2 * np.pi * 1.9 * t)
    r = np.sin(2 * np.pi * 5.66 * t) * mode_shape(x, L)
    f = np.arange(4.0, 8.0, 0.05)
    cfg = ModalFitConfig(band_hz=(3.0, 12.0))
    plain = modal_profile(t, [x], [P], t, r, f, L, None, cfg)
    assert np.array_equal(plain, modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=np.zeros((2, t.size))))
    rng = np.random.default_rng(0)
    n = 8000
    tt = np.arange(n) / 2000.0
    est = [process_crossing(tt, 9.81 + 0.1 * rng.standard_normal(n), 9.81 + 0.3 * rng.standard_normal(n), 8.0)
           for _ in range(2)]
    assert est[0].axle_snap_mps4.shape == est[0].cp_acc_mps2.shape
    ev = evidence_from_estimates("b", "v", 0, est[0], est[1], x_m=8.0 * tt, wheelbase_m=4.0)
    assert ev.snap_front is est[0].axle_snap_mps4 and ev.snap_rear is est[1].axle_snap_mps4
    # each CP's coefficient on its snap: Table 2's Mw/kT with the default parameters
    assert ev.snap_coef_s2 == pytest.approx((1100 / 3.5e6, 1100 / 3.5e6)) and ev.cp_assumed is False
    light = FleetFusion(FusionConfig()).with_profile(ev)
    assert light.snap_front is None and light.snap_rear is None and light.profile is not None



# --- the bounded CP error (FusionConfig.cp_error_bound, the default) ---------------------------

def test_the_box_bounded_least_squares_is_scipys():
    """`_box_qp` / `_explained_bounded` against scipy.optimize.lsq_linear on random problems, with
    the unconstrained optimum inside the box and outside it."""
    from scipy.optimize import lsq_linear
    from cp_estimator.fusion.modal_fit import _explained_bounded
    rng = np.random.default_rng(3)
    for bound in (0.05, 0.3, 5.0):
        S = rng.standard_normal((6, 2, 80))
        X = rng.standard_normal((2, 80))
        r = S[:, 0].sum(axis=0) + 0.7 * X[0] - 0.4 * X[1] + 0.3 * rng.standard_normal(80)
        got = _explained_bounded(S, r, X, bound)
        for b in range(S.shape[0]):
            A = np.vstack([S[b], X]).T
            lo = np.array([-np.inf, -np.inf, -bound, -bound])
            ref = lsq_linear(A, r, bounds=(lo, -lo), tol=1e-12)
            assert got[b] == pytest.approx(float(np.sum((A @ ref.x - r) ** 2)), rel=1e-8)


def test_a_cp_error_inside_the_bound_is_removed_and_one_outside_it_is_not():
    """The synthetic crossing above, its CP error now 0.2 of a CP's snap term (the term 100x the
    bridge's RMS): allowed ±0.3 of the term the fit finds f1; allowed ±0.1 the 0.1 left over
    (10x the bridge) still wins, as with no allowance; a bound of 1e6 is the projection."""
    t, x, P, bridge, snap, rng = _synthetic_crossing()
    L, f1 = L_SYN, F1
    term = 100 * np.std(bridge) * snap / np.std(snap)
    other = np.zeros_like(t)                                  # the other axle: no error
    r = bridge + 0.2 * term + 0.05 * np.std(bridge) * rng.standard_normal(t.size)
    f = np.arange(3.0, 13.0, 0.02)
    cfg = ModalFitConfig(band_hz=(2.5, 14.0))
    X = np.stack([term, other])
    inside = modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=X, nuisance_bound=0.3)
    outside = modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=X, nuisance_bound=0.1)
    assert abs(f[np.argmax(inside)] - f1) < 0.05 and inside.max() > 0.9
    assert abs(f[np.argmax(outside)] - f1) > 0.5
    huge = modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=X, nuisance_bound=1e6)
    free = modal_profile(t, [x], [P], t, r, f, L, None, cfg, nuisance=term[None, :])
    assert np.allclose(huge, free, atol=1e-6)
