"""Fleet trial harness (cp_sim.study.fleet_trials): a tiny trial end to end (~10 s)."""
import json

import pytest

from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial, summarise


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


def test_a_mixed_fleet_alternates_the_vehicles_into_one_bridge_state():
    # quarter car on even crossings, two-axle half car on odd ones: both reach the one state
    cfg = FleetTrialConfig(vehicle="mix", n_baseline=4, n_after=0, speed_min_mps=8.0, speed_max_mps=10.0)
    tr = run_trial(cfg, road_seed=1)
    assert [c["vehicle"] for c in tr["crossings"]] == ["quarter_car", "half_car"] * 2
    # a two-axle crossing has a road-cancelling delay, the quarter car none
    assert [c["tau_s"] is not None for c in tr["crossings"]] == [False, True] * 2
    assert tr["states"][-1]["n_crossings"] == 4
