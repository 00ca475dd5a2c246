"""Fleet trial harness (cp_sim.study.fleet_trials): a tiny trial end to end (~10 s), and the
crossings reaching the estimator as bridge_pass's messages cut by the product's segmenter."""
import dataclasses
import json

import numpy as np
import pytest

from cp_sim.bridge_pass import config as bridge_pass_config
from cp_sim.model.vbi import simulate_batch
from cp_sim.study.fleet_trials import FleetTrialConfig, _scenarios, crossing_segment, run_trial, summarise

G = 9.80665


def test_tiny_two_axle_trial_runs_and_summarises():
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=5, n_after=0, speed_min_mps=8.0, speed_max_mps=10.0,
                           position_error_std_m=0.5, wander_std_m=0.05)
    tr = run_trial(cfg, road_seed=3)
    assert len(tr["states"]) == 5 and len(tr["crossings"]) == 5
    s = tr["states"][-1]
    assert s["n_crossings"] == 5 and s["n_used"] == 5
    assert all(c["tau_s"] is not None for c in tr["crossings"])
    if s["valid"]:        # 5 fast crossings: usually valid, within a few % of the FE truth
        assert abs(s["f1_hz"] / tr["f_intact_hz"] - 1) < 0.05
    out = summarise([tr], cfg)
    json.dumps(out)
    assert out["n_trials"] == 1 and "single_crossing_per_speed" in out


def test_config_validation():
    with pytest.raises(ValueError, match="vehicle"):
        FleetTrialConfig(vehicle="bus")
    with pytest.raises(ValueError, match="speed"):
        FleetTrialConfig(speed_min_mps=5.0, speed_max_mps=2.0)
    with pytest.raises(ValueError, match="fs_hz"):
        FleetTrialConfig(fs_hz=1000.0)


def test_a_mixed_fleet_alternates_the_vehicles_into_one_bridge_state():
    # quarter car on even crossings, two-axle half car on odd ones: both reach the one state
    cfg = FleetTrialConfig(vehicle="mix", n_baseline=4, n_after=0, speed_min_mps=8.0, speed_max_mps=10.0)
    tr = run_trial(cfg, road_seed=1)
    assert [c["vehicle"] for c in tr["crossings"]] == ["quarter_car", "half_car"] * 2
    # a two-axle crossing has a road-cancelling delay, the quarter car none
    assert [c["tau_s"] is not None for c in tr["crossings"]] == [False, True] * 2
    assert tr["states"][-1]["n_crossings"] == 4


def test_a_crossing_is_cut_by_the_segmenter_from_the_messages_bridge_pass_sends():
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=1, n_after=0, speed_min_mps=8.0, speed_max_mps=10.0)
    (sc,), _ = _scenarios(cfg, 2)
    (c,) = simulate_batch([sc])
    bp = bridge_pass_config.validate({})
    L, d = sc.bridge.length_m, c.wheelbase_m
    for err in (0.5, -1.0):
        seg = crossing_segment(c, err, "b1", "truck", 5, 10**9, bp)
        assert seg.complete, seg.problems
        assert seg.crossing_index == 5 and seg.vehicle_id == "truck"
        assert seg.speed_mps == pytest.approx(c.speed_mps, rel=1e-9)
        # the samples whose erroneous x is on the bridge (front entry .. rear exit), as sent
        # (specific force: measured + g), on the segmenter's grid
        on = np.flatnonzero((c.x_m + err >= 0) & (c.x_m + err <= L + d))
        assert abs(seg.window_t_s.size - on.size) <= 1
        k, n = on[0], seg.window_t_s.size      # the grid starts at the first sample past the entry
        for name, meas in (("body", c.body_acc_meas_mps2), ("rear_axle", c.rear_axle_acc_meas_mps2)):
            np.testing.assert_allclose(seg.window[name], meas[k:k + n] + G, atol=1e-9)
        assert seg.t_s.size == pytest.approx(L / c.speed_mps * c.fs_hz, abs=2)   # the front axle's own
    # a position error beyond the run-out: the rear axle never exits on the position stream, and
    # the segmenter says so (the crossing is then not used), as the live estimator would
    seg = crossing_segment(c, -6.0, "b1", "truck", 0, 0, bp)
    assert not seg.complete and "cut short" in seg.reason


def test_vehicle_mass_and_traffic_options():
    from cp_sim.study.fleet_trials import vehicle_models, vehicle_registry
    base = FleetTrialConfig(vehicle="half_car", n_baseline=3, n_after=1)
    heavy = FleetTrialConfig(vehicle="half_car", n_baseline=3, n_after=1, body_mass_kg=40e3, vehicle_known=True)
    assert vehicle_models(heavy)["half_car"].body_mass_kg == 40e3
    assert vehicle_registry(base) is None
    entry = vehicle_registry(heavy).of("half_car")
    assert entry.source == "registry" and entry.wheelbase_m == 4.0
    assert entry.body.body_mass_kg == 40e3 and entry.axle(0).body_mass_kg == pytest.approx(20e3)
    # traffic comes from its own random stream: the crossings are otherwise the same
    scs0, _ = _scenarios(base, 3)
    scs2, _ = _scenarios(FleetTrialConfig(vehicle="half_car", n_baseline=3, n_after=1, traffic_max=2), 3)
    assert all(not s.traffic for s in scs0)
    assert [dataclasses.replace(s, traffic=()) for s in scs2] == scs0
    assert any(s.traffic for s in scs2)
    with pytest.raises(ValueError, match="traffic_max"):
        FleetTrialConfig(traffic_max=3)
    with pytest.raises(ValueError, match="body_mass_kg"):
        FleetTrialConfig(body_mass_kg=-1.0)


UNEQUAL_TRUCK = dict(body_mass_kg=15500.0, axle_mass_kg=700.0, suspension_stiffness_n_per_m=1.2e6,
                     suspension_damping_n_s_per_m=2.5e4, tyre_stiffness_n_per_m=1.8e6, wheelbase_m=4.0,
                     front_axle_to_cg_m=2.84, pitch_inertia_kg_m2=51000.0, rear_axle_mass_kg=1400.0,
                     rear_suspension_stiffness_n_per_m=3.0e6, rear_suspension_damping_n_s_per_m=5.0e4,
                     rear_tyre_stiffness_n_per_m=4.5e6)


def data_sheet() -> dict:
    """The empty truck's data sheet, what the estimator is told: scripts/demo/vehicles.yaml."""
    import os
    import yaml
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts", "demo",
                        "vehicles.yaml")
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)["truck1"]


def test_a_trial_as_a_bag_replays_to_its_states_with_only_the_registry_files(tmp_path):
    """A payload per trip (trips of 3 crossings an hour apart): each trip is a new drive, its
    calibration starts from the data sheet again; written as a bag (trial_bags.py) and replayed
    with only bridges.file and vehicles.file, the bag gives the in-process trial's states."""
    import subprocess
    from cp_sim.bridge_pass.trial_bags import replay_trial, same_state
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=6, n_after=0, known="span", truck=UNEQUAL_TRUCK,
                           registry=data_sheet(), calibration=True, approach_m=30.0, payload_range=(0.5, 1.5),
                           crossings_per_trip=3)
    tr = run_trial(cfg, road_seed=2, bag_dir=str(tmp_path / "trial"))
    road = [c["calibration"] for c in tr["crossings"]]
    assert all(r.startswith("nominal") for r in (road[0], road[3])), road     # each trip starts over
    seconds = [float(r.split("(")[1].split(" s")[0]) if r.startswith("nominal") else None for r in road]
    assert seconds[3] is not None and seconds[1] is not None and seconds[3] < seconds[1], road
    values = tr["replay"]["values"]
    assert set(values) == {"bridges.file", "vehicles.file", "calibration.enabled"}
    rep = replay_trial(tr)
    assert rep["same"] and rep["n_crossings"] == 6, rep["first_differing"]
    # the command line gives the same last state
    out = subprocess.run(["ros2", "run", "cp_estimator", "replay", tr["replay"]["bag"], "--json",
                          "-p", f"bridges.file={values['bridges.file']}",
                          "-p", f"vehicles.file={values['vehicles.file']}"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    states = [json.loads(ln) for ln in out.stdout.splitlines() if '"bridge_state"' in ln]
    assert len(states) == 6
    assert same_state(states[-1], rep["states"][-1])
