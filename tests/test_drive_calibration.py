"""Self-calibration in the product's path (crossing/drive_calibration.py, fusion/monitor.py): the
segment's approach, the switch nominal -> calibrated on a simulated unequal truck through the
product's cut and BridgeMonitor, a symmetric vehicle staying nominal with its reason, a new
drive after a long IMU silence, and the calibrated CP of the pipeline = the rigid body's formula.

The true coefficients compared with come from the simulator's parameters (a ceiling: no
vehicle knows them)."""
import dataclasses
import math

import numpy as np
import pytest

from cp_estimator.crossing.drive_calibration import (CALIBRATED, KEY_NAMES, NOMINAL, DriveCalibrationConfig,
                                                     FleetCalibration)
from cp_estimator.crossing.rigid_body_cp import body_mass_matrix, coefficients_from_parameters
from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.fusion.monitor import BridgeMonitor
from cp_estimator.registry.vehicles import VehicleRegistry, vehicle_entry
from cp_sim.bridge_pass import config as bridge_pass_config, sim
from cp_sim.model.vbi import simulate_batch
from cp_sim.study.fleet_trials import FleetTrialConfig, _scenarios, crossing_segment, pass_messages, trial_settings

# the truck (tests/test_unequal_truck.py): axles 700 / 1400 kg, J 51000 kg m^2, CG 2.84 m
TRUCK = dict(body_mass_kg=15500, pitch_inertia_kg_m2=51000, front_axle_to_cg_m=2.84, axle_mass_kg=700,
             rear_axle_mass_kg=1400, suspension_stiffness_n_per_m=1.2e6, rear_suspension_stiffness_n_per_m=3.0e6,
             suspension_damping_n_s_per_m=2.5e4, rear_suspension_damping_n_s_per_m=5.0e4,
             tyre_stiffness_n_per_m=1.8e6, rear_tyre_stiffness_n_per_m=4.5e6, wheelbase_m=4.0)
TRUE_THETA = coefficients_from_parameters([700, 1400], [1.8e6, 4.5e6], body_mass_matrix(15500, 51000, 2.84, 4.0))


def wrong_entry(mass=1.5, tyre=0.86):
    """The truck's vehicles.file entry with the body mass +50 % and the tyres -14 %."""
    def axle(mw, kv, cv, kt):
        return dict(axle_mass_kg=mw, suspension_stiffness_n_per_m=kv, suspension_damping_n_s_per_m=cv,
                    tyre_stiffness_n_per_m=kt * tyre)
    return dict(wheelbase_m=4.0, body=dict(mass_kg=15500 * mass, pitch_inertia_kg_m2=51000 * mass,
                                           cg_behind_front_axle_m=2.84),
                axles=[axle(700, 1.2e6, 2.5e4, 1.8e6), axle(1400, 3.0e6, 5.0e4, 4.5e6)])


def _crossings(truck, n=3, seed=1):
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=n, n_after=0, truck=truck, approach_m=50.0,
                           speed_min_mps=4.0, speed_max_mps=8.0)
    scs, _ = _scenarios(cfg, seed)
    return cfg, simulate_batch(scs)


def _segments(crossings):
    bp = bridge_pass_config.validate({})
    out, start = [], 0
    for i, c in enumerate(crossings):
        out.append(crossing_segment(c, 0.0, "b1", "half_car", i, start, bp))
        start = sim.next_pass_start_ns(bp, start, c.t_s.size)
    return out


@pytest.fixture(scope="module")
def truck():
    cfg, crossings = _crossings(TRUCK)
    return cfg, crossings, _segments(crossings)


def _monitor(cfg, crossings, registry=None, **cal):
    pipeline, fc = trial_settings(cfg, FusionConfig())
    vehicles = None if registry is None else VehicleRegistry(pipeline.vehicle, 4.0,
                                                             {"half_car": vehicle_entry("half_car", registry)})
    return BridgeMonitor(pipeline, fc, {"b1": crossings[0].scenario.bridge.length_m}, 4.0, 3,
                         per_bridge={"b1": (pipeline, fc)}, vehicles=vehicles,
                         calibration=DriveCalibrationConfig(**cal))


def test_the_segment_carries_the_road_before_the_entry(truck):
    _, _, segments = truck
    s = segments[0]
    assert set(s.approach) == {"body", "axle", "rear_body", "rear_axle"}
    dt = np.diff(s.approach_t_s)
    assert np.allclose(dt, 5e-4, rtol=1e-6)          # the 2 kHz grid, on the window's phase
    assert -5.0 <= s.approach_t_s[0] < -4.9 and -6e-4 < s.approach_t_s[-1] < 0   # margin_s = 5 s
    assert all(v.size == s.approach_t_s.size and np.all(np.isfinite(v)) for v in s.approach.values())
    # vertical specific force: gravity in, as the window's
    assert abs(np.mean(s.approach["axle"]) - 9.80665) < 0.1


def test_nominal_then_calibrated_on_an_unequal_truck(truck):
    cfg, crossings, segments = truck
    monitor = _monitor(cfg, crossings, wrong_entry())
    extras, logs = [], []
    for seg in segments:
        out = monitor.analyse(seg)
        monitor.fuse(out.evidence)
        extras.append(out.report.extra)
        logs.append(list(monitor.calibration_log))
    labels = [e["calibration"] for e in extras]
    assert labels[0].startswith("nominal (") and "s of road" in labels[0] and "need" in labels[0]
    assert labels[-1] == CALIBRATED
    # the report keys in both states: NaN while nominal, the coefficients with their sigma once calibrated
    for key in KEY_NAMES:
        assert math.isnan(extras[0][f"cal_{key}"]) and math.isnan(extras[0][f"cal_{key}_sigma"])
    last = extras[-1]
    est = np.array([last[f"cal_{k}"] for k in KEY_NAMES])
    sig = np.array([last[f"cal_{k}_sigma"] for k in KEY_NAMES])
    assert np.all(sig > 0) and np.all(sig[[0, 1, 3, 5]] / np.abs(est[[0, 1, 3, 5]]) < 0.05)
    # against the simulator's truth (a ceiling): the diagonal ones within 5 % and 4 sigma
    diag = [0, 1, 3, 5]
    assert np.all(np.abs(est[diag] / TRUE_THETA[diag] - 1) < 0.05)
    assert np.all(np.abs(est[diag] - TRUE_THETA[diag]) < 4 * sig[diag])
    # the wrong registry entry (tyres -14 %) is 16 % off in alpha: the calibration is not it
    assert abs(est[0] / (700 / (0.86 * 1.8e6)) - 1) > 0.1
    # cp_formula 'eq5': Eq. 5 per axle with the tyres kT = Mw / alpha (the registry's Mw, right here)
    assert last["formula"] == extras[0]["formula"] == "eq5"
    assert last["cal_tyre_stiffness_front_n_per_m"] == pytest.approx(1.8e6, rel=0.03)
    assert last["cal_tyre_stiffness_rear_n_per_m"] == pytest.approx(4.5e6, rel=0.03)
    assert 0 < last["cal_tyre_stiffness_rear_n_per_m_sigma"] < 0.05 * 4.5e6
    assert math.isnan(extras[0]["cal_tyre_stiffness_front_n_per_m"])
    # one log line per change of state: the first crossing (nominal) and the switch
    assert len(logs[0]) == 1 and "nominal" in logs[0][0]
    assert len(logs[-1]) == 1 and "calibrated from" in logs[-1][0]
    assert sum(len(x) for x in logs) == 2


def test_masses_are_only_assumed_until_the_calibration_confirms_them(truck):
    """While a registry vehicle is nominal (calibration on, not identified yet) the tyre force goes
    to the modal fit as its body and axle parts, each with a scale of its own (the masses are a
    starting point); once calibrated, or with the calibration off, as one force from the masses.
    Measured on the 'trip' trials (docs/self_calibration.md): the three roads off by -1.0 ...
    -1.5 % with the data sheet's masses gave +0.27, +0.41 and -0.31 %."""
    cfg, crossings, segments = truck
    monitor = _monitor(cfg, crossings, wrong_entry())
    shapes = []
    for seg in segments:
        out = monitor.analyse(seg)
        monitor.fuse(out.evidence)
        shapes.append((out.report.extra["calibration"].split(" ")[0], np.shape(out.evidence.force_front),
                       out.evidence.cp_assumed, out.evidence.snap_coef_s2))
    n = segments[0].window_t_s.size
    assert shapes[0][:3] == (NOMINAL, (2, n), True) and shapes[-1][0] == CALIBRATED and len(shapes[-1][1]) == 1
    # the CP's parameters are only assumed while nominal too (FusionConfig.cp_error_bound): the data
    # entry's Mw/kT (700 kg on 0.86 x 1.8 MN/m in front), then the calibrated alpha, no longer assumed
    assert shapes[0][3][0] == pytest.approx(700 / (0.86 * 1.8e6)) and not shapes[-1][2]
    assert shapes[-1][3][0] == pytest.approx(700 / 1.8e6, rel=0.05)
    off = _monitor(cfg, crossings, wrong_entry(), enabled=False).analyse(segments[0]).evidence
    assert np.shape(off.force_front) == (n,) and np.shape(off.force_rear) == (n,) and not off.cp_assumed


def test_the_summed_form_uses_the_coefficients_themselves(truck):
    cfg, crossings, segments = truck
    monitor = _monitor(cfg, crossings, wrong_entry(), cp_formula="summed")
    extras = [monitor.analyse(s).report.extra for s in segments]
    assert extras[0]["formula"] == "eq5" and extras[-1]["formula"] == "calibrated"


def test_disabled_keeps_every_crossing_nominal(truck):
    cfg, crossings, segments = truck
    monitor = _monitor(cfg, crossings, wrong_entry(), enabled=False)
    extra = monitor.analyse(segments[-1]).report.extra
    assert extra["calibration"].startswith("off (") and extra["formula"] == "eq5"


def test_a_symmetric_vehicle_stays_nominal_with_the_reason():
    # the default HalfCar: equal axles, CG midway, dynamic index 1 -> the common part of alpha
    # and beta is a null direction of the identity (docs/self_calibration.md)
    cfg, crossings = _crossings(None)
    monitor = _monitor(cfg, crossings)
    labels = [monitor.analyse(s).report.extra["calibration"] for s in _segments(crossings)]
    assert all(lab.startswith("nominal (not identifiable") for lab in labels[1:]), labels
    assert monitor.analyse(_segments(crossings)[0]).report.extra["formula"] == "eq5"


def test_a_long_imu_silence_starts_a_new_drive(truck):
    _, _, segments = truck
    fleet = FleetCalibration(DriveCalibrationConfig(new_drive_gap_s=600.0))
    nominal = vehicle_entry("half_car", wrong_entry()).body
    states = [fleet.update(s, nominal) for s in segments]
    assert states[-1].state == CALIBRATED and not any(s.new_drive for s in states)
    parked = dataclasses.replace(segments[0], stats={**segments[0].stats, "imu_silence_s": 601.0})
    st = fleet.update(parked, nominal)
    assert st.new_drive and st.changed and st.state == NOMINAL and st.road_s < states[0].road_s + 1e-9


def test_the_segmenter_reports_the_imu_silence_before_a_crossing(truck):
    # two passes 700 s apart (the vehicle parked, its IMUs off) in one recording
    from cp_estimator.crossing.recording import cut_recording
    from cp_estimator.crossing.segmentation import SegmenterConfig
    _, crossings, _ = truck
    bp = bridge_pass_config.validate({})
    first = pass_messages(crossings[0], 0.0, 0, 0, bp)
    start = sim.next_pass_start_ns(bp, 0, crossings[0].t_s.size) + int(700e9)
    second = pass_messages(crossings[1], 0.0, 1, start, bp)
    imu = {k: (np.concatenate([first[0][k][0], second[0][k][0]]),
               np.concatenate([first[0][k][1], second[0][k][1]])) for k in first[0]}
    segs = cut_recording(SegmenterConfig(bridge_lengths_m={"b1": 15.0}, wheelbase_m=4.0), imu,
                         np.concatenate([first[1], second[1]]), "b1", np.concatenate([first[2], second[2]]),
                         "half_car")
    assert len(segs) == 2
    assert segs[0].stats["imu_silence_s"] < 1.0
    assert 700.0 <= segs[1].stats["imu_silence_s"] < 720.0


def test_the_calibrated_cp_is_the_rigid_body_formula():
    # the pipeline's 'calibrated' CP with a vehicle's own theta = cp_rigid_body on the same derivatives
    from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing
    from cp_estimator.crossing.rigid_body_cp import Axle, TwoAxleVehicle, cp_rigid_body
    from cp_estimator.signal.derivatives import band_limited_derivatives
    v = TwoAxleVehicle(4.0, 15500, 51000, 2.84, (Axle(700, 1.2e6, 2.5e4, 1.8e6), Axle(1400, 3e6, 5e4, 4.5e6)))
    th = v.coefficients()
    fs, rng = 2000.0, np.random.default_rng(0)
    t = np.arange(4000) / fs
    aw, av = (np.sin(2 * np.pi * 5.7 * t + rng.uniform(0, 6, (2, 1))) + 0.1 * rng.standard_normal((2, t.size))
              for _ in range(2))
    cfg = PipelineConfig(remove_discontinuities=False)
    front = process_crossing(t, av[0], aw[0], 5.0, cfg, coefficients=th[[0, 1, 2]], other_body_acc=av[1])
    rear = process_crossing(t, av[1], aw[1], 5.0, cfg, coefficients=th[[3, 5, 4]], other_body_acc=av[0])
    fs = 1.0 / float(np.median(np.diff(t)))   # the pipeline's own rate
    d = [[band_limited_derivatives(x, fs, cfg.derivative) for x in pair] for pair in (aw, av)]
    ref = cp_rigid_body(np.stack([d[0][0][0], d[0][1][0]]), np.stack([d[0][0][2], d[0][1][2]]),
                        np.stack([d[1][0][2], d[1][1][2]]), v)
    assert front.formula == "calibrated"
    assert np.allclose(front.cp_acc_mps2, ref[0], rtol=1e-12, atol=1e-12)
    assert np.allclose(rear.cp_acc_mps2, ref[1], rtol=1e-12, atol=1e-12)


def test_the_parameters_are_in_the_estimators_table():
    from cp_estimator.estimator_config import build_configs, parameter_table
    names = {p.name for p in parameter_table()}
    assert {"calibration.enabled", "calibration.new_drive_gap_s", "calibration.min_road_s",
            "calibration.cp_formula"} <= names
    assert build_configs({"calibration.enabled": False, "calibration.min_road_s": 20.0}).calibration == \
        DriveCalibrationConfig(enabled=False, min_road_s=20.0)
    with pytest.raises(ValueError, match="calibration.cp_formula='eq6'"):
        build_configs({"calibration.cp_formula": "eq6"})
    with pytest.raises(ValueError, match="calibration.new_drive_gap_s"):
        build_configs({"calibration.new_drive_gap_s": 0.0})
