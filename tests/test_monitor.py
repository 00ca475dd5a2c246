"""cp_estimator.fusion.monitor: the step from a crossing to the report, the evidence and the fused state
that the live node, replay and the fleet command share - and the state file that lets a
restarted estimator continue."""
import dataclasses
import math

import numpy as np
import pytest

from cp_estimator.estimator_config import build_configs
from cp_estimator.fusion.monitor import BridgeMonitor, analyse_crossing, state_json, warm_up
from cp_estimator.crossing.segmentation import CrossingSegment
from cp_sim.model.road import RoadParams
from cp_sim.model.vbi import Scenario, simulate_batch
from cp_sim.model.vehicle import HalfCar


def _segment(c, index, two_axle=True):
    """The segment the segmenter cuts from a simulated crossing (exact positions)."""
    L = c.scenario.bridge.length_m
    d = c.wheelbase_m if two_axle else 0.0
    on = (c.x_m >= 0) & (c.x_m <= L)
    t0 = float(c.t_s[on][0])
    window = (c.x_m >= 0) & (c.x_m <= L + d)
    streams = {}
    if two_axle:
        streams = {"body": c.body_acc_meas_mps2[window], "axle": c.axle_acc_meas_mps2[window],
                   "rear_body": c.rear_body_acc_meas_mps2[window], "rear_axle": c.rear_axle_acc_meas_mps2[window]}
    return CrossingSegment(
        bridge_id="sim_bridge", crossing_index=index, t_enter_s=100.0 * index + t0,
        t_exit_s=100.0 * index + float(c.t_s[on][-1]), speed_mps=c.speed_mps, t_s=c.t_s[on] - t0,
        body=c.body_acc_meas_mps2[on] + 9.80665, axle=c.axle_acc_meas_mps2[on] + 9.80665,
        vehicle_id="truck1", window_t_s=c.t_s[window] - t0 if two_axle else np.zeros(0), window=streams)


@pytest.fixture(scope="module")
def crossings():
    speeds = [8.0, 9.5, 7.0, 8.5, 9.0, 7.5]
    scs = [Scenario(speed_mps=v, vehicle=HalfCar(), road=RoadParams(seed=4), noise_ratio=0.02,
                    noise_seed=k, approach_m=4.0, runout_m=1.0) for k, v in enumerate(speeds)]
    return simulate_batch(scs)


def test_two_axle_crossing_report_carries_the_residual(crossings):
    config = build_configs({})
    out = analyse_crossing(_segment(crossings[0], 0), config.pipeline, config.fusion, 4.0, 15.0)
    r = out.report
    assert r.vehicle_id == "truck1"
    for key in ("f_residual_hz", "residual_valid", "tau_s"):
        assert key in r.extra
    assert r.extra["tau_s"] == pytest.approx(4.0 / 8.0, rel=0.03)    # wheelbase / speed
    assert out.evidence.kind == "two_axle" and out.evidence.valid
    assert out.evidence.residual is not None                           # not recomputed by the fusion
    single = analyse_crossing(_segment(crossings[0], 0, two_axle=False), config.pipeline, config.fusion, 4.0, 15.0)
    assert single.evidence.kind == "single_axle" and "f_residual_hz" not in single.report.extra


def test_rear_streams_without_a_wheelbase_are_analysed_on_the_front_axle(crossings):
    # vehicle.wheelbase_m:=0 with rear IMUs publishing: the segmenter still cuts a two-axle
    # window; the analysis must not raise (the live node would stop), it uses the front axle
    config = build_configs({})
    out = analyse_crossing(_segment(crossings[0], 0), config.pipeline, config.fusion, 0.0, 15.0)
    assert out.estimate is not None and out.evidence.kind == "single_axle" and out.evidence.valid
    assert "wheelbase_m is 0" in out.report.extra["residual_reason"]
    assert math.isnan(out.report.extra["tau_s"])


def test_warm_up_runs_the_whole_analysis_of_a_synthetic_crossing():
    config = build_configs({})
    seconds, out = warm_up(config.pipeline, config.fusion, 4.0, 2000.0)
    assert seconds > 0
    # both axles' CPs and the residual were computed (its delay found), the 5.7 Hz term found
    assert out.evidence.kind == "two_axle" and out.evidence.valid
    assert math.isfinite(out.report.extra["tau_s"])
    assert out.report.valid and out.report.f_cp_hz == pytest.approx(5.7, abs=0.05)
    # other rates and no wheelbase (the front axle alone) warm up too
    _, out = warm_up(config.pipeline, config.fusion, 0.0, 400.0)
    assert out.evidence.kind == "single_axle" and out.report.f_cp_hz == pytest.approx(5.7, abs=0.05)


def test_a_restarted_monitor_continues_from_its_state_file(crossings, tmp_path):
    config = build_configs({"fusion.min_used": 2})
    path = tmp_path / "state.json"
    segments = [_segment(c, k) for k, c in enumerate(crossings)]
    # one monitor through every crossing
    whole = BridgeMonitor.from_config(config)
    want = [whole.process(s)[1] for s in segments]
    # the same, stopped after 4 crossings and started again from the state file
    first = BridgeMonitor.from_config(config, str(path))
    got = [first.process(s)[1] for s in segments[:4]]
    assert path.exists()
    again = BridgeMonitor.from_config(config, str(path))
    assert again.restored
    assert [s.n_crossings for s in again.states()] == [4]
    got += [again.process(s)[1] for s in segments[4:]]
    for a, b in zip(got, want):
        da, db = state_json(a), state_json(b)
        assert da == db
    assert want[-1].n_crossings == 6
    assert math.isfinite(want[-1].f1_hz) or not want[-1].valid


def test_a_broken_state_file_is_refused_in_one_line(tmp_path):
    path = tmp_path / "state.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot be restored"):
        BridgeMonitor.from_config(build_configs({}), str(path))


def test_assumed_vehicle_masses_go_to_the_modal_fit_as_force_parts():
    # masses the registry does not give are only assumed: a two-axle fit gets the body and axle
    # parts of the tyre force (modal_fit.tyre_force_parts), a registry entry's masses are trusted
    from cp_estimator.crossing.pipeline import PipelineConfig
    from cp_estimator.fusion.fleet_fusion import FusionConfig
    from cp_estimator.fusion.modal_fit import ModalFitConfig
    from cp_estimator.fusion.monitor import _axle_masses
    from cp_estimator.registry.vehicles import VehicleRegistry
    pipe, fusion = PipelineConfig(), FusionConfig()
    assert _axle_masses(pipe, fusion, None, True)["force_parts"]
    assert _axle_masses(pipe, fusion, VehicleRegistry().of("any"), True)["force_parts"]      # defaults
    assert not _axle_masses(pipe, fusion, None, False)["force_parts"]     # single axle: as before
    off = FusionConfig(modal=ModalFitConfig(fit_mass_ratio=False))
    assert not _axle_masses(pipe, off, None, True)["force_parts"]
    entry = dataclasses.replace(VehicleRegistry().of("any"), source="registry")
    assert not _axle_masses(pipe, fusion, entry, True)["force_parts"]
