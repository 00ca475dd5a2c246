"""The vehicle registry (cp_estimator.registry.vehicles, ``vehicles.file``): its errors, the
defaults for vehicles not in it, and its parameters reaching each axle's CP and the segmenter.

Measured (test_registry_parameters_reach_each_axles_cp: the unequal truck, 8 m/s, class A
road, 2 % noise, the window front entry .. rear exit): the CP of each axle from the
registry's values vs from the defaults (Table 2 for every axle), relative RMS error against
the simulator's true CP acceleration (a check that uses simulator truth): registry 1.8 %,
2.1 %; defaults 25 %, 8.0 %.
"""
import dataclasses
import textwrap

import numpy as np
import pytest

from cp_estimator.crossing.cp_response import QuarterCar
from cp_estimator.crossing.segmentation import CrossingSegment, SegmenterConfig
from cp_estimator.crossing.vehicles import Fleet
from cp_estimator.estimator_config import build_configs, load_params_file
from cp_estimator.registry.vehicles import load_vehicles

G = 9.80665

TRUCK_YAML = """\
truck1:
  wheelbase_m: 4.0
  body: {mass_kg: 15500, pitch_inertia_kg_m2: 51000, cg_behind_front_axle_m: 2.84}
  axles:
    - {axle_mass_kg: 700,  suspension_stiffness_n_per_m: 1.2e6, suspension_damping_n_s_per_m: 2.5e4, tyre_stiffness_n_per_m: 1.8e6}
    - {axle_mass_kg: 1400, suspension_stiffness_n_per_m: 3.0e6, suspension_damping_n_s_per_m: 5.0e4, tyre_stiffness_n_per_m: 4.5e6}
van:
  body: {mass_kg: 2500}
  axles:
    - {axle_mass_kg: 300, suspension_stiffness_n_per_m: 8.0e5, suspension_damping_n_s_per_m: 1.0e4, tyre_stiffness_n_per_m: 1.2e6}
"""


@pytest.fixture
def truck_file(tmp_path):
    path = tmp_path / "vehicles.yaml"
    path.write_text(TRUCK_YAML)
    return str(path)


def test_entries_and_defaults(truck_file):
    reg = load_vehicles(truck_file, QuarterCar(axle_mass_kg=1200.0), 3.5)
    truck = reg.of("truck1")
    assert truck.source == "registry" and truck.wheelbase_m == 4.0
    front, rear = truck.axle(0), truck.axle(1)
    assert (front.axle_mass_kg, front.suspension_stiffness_n_per_m, front.suspension_damping_n_s_per_m,
            front.tyre_stiffness_n_per_m) == (700.0, 1.2e6, 2.5e4, 1.8e6)
    assert (rear.axle_mass_kg, rear.suspension_stiffness_n_per_m, rear.suspension_damping_n_s_per_m,
            rear.tyre_stiffness_n_per_m) == (1400.0, 3.0e6, 5.0e4, 4.5e6)
    # the summed form's body mass per axle: the diagonal of the body mass matrix
    Mb = truck.body.body_mass_matrix()
    assert (front.body_mass_kg, rear.body_mass_kg) == (Mb[0, 0], Mb[1, 1])
    assert Mb.sum() == pytest.approx(15500.0)
    van = reg.of("van")
    assert van.wheelbase_m == 0.0 and van.body is None and van.axle(1) is van.axle(0)
    assert van.axle(0).body_mass_kg == 2500.0
    # a vehicle not in the file: the defaults, and it says so
    other = reg.of("bus7")
    assert other.source == "defaults" and other.wheelbase_m == 3.5
    assert other.axle(0) == other.axle(1) == QuarterCar(axle_mass_kg=1200.0)
    assert reg.wheelbase_of("truck1") == 4.0 and reg.wheelbase_of("bus7") == 3.5
    # no file at all: everyone gets the defaults
    assert load_vehicles("").of("truck1").source == "defaults"


def _write(tmp_path, text):
    path = tmp_path / "v.yaml"
    path.write_text(textwrap.dedent(text))
    return str(path)


@pytest.mark.parametrize("text,needles", [
    (None, ["vehicles.file=", "no such file"]),
    ("truck1: [unclosed\n", ["not valid YAML"]),
    ("- just a list\n", ["must map vehicle ids"]),
    (TRUCK_YAML.replace("wheelbase_m: 4.0", "wheelbase: 4.0"),
     ["vehicle 'truck1'", "unknown key 'wheelbase'", "allowed: wheelbase_m, body, axles"]),
    (TRUCK_YAML.replace("cg_behind_front_axle_m: 2.84", "cg_m: 2.84"),
     ["vehicle 'truck1', body", "unknown key 'cg_m'", "cg_behind_front_axle_m"]),
    (TRUCK_YAML.replace("tyre_stiffness_n_per_m: 4.5e6", "kT: 4.5e6"),
     ["axles[1]", "unknown key 'kT'", "tyre_stiffness_n_per_m"]),
    (TRUCK_YAML.replace("tyre_stiffness_n_per_m: 4.5e6", "tyre_stiffness_n_per_m: -4.5e6"),
     ["axles[1]", "tyre_stiffness_n_per_m=-4500000.0", "(0, inf) N/m"]),
    (TRUCK_YAML.replace("suspension_damping_n_s_per_m: 2.5e4", "suspension_damping_n_s_per_m: soft"),
     ["axles[0]", "suspension_damping_n_s_per_m='soft'", "[0, inf) N s/m"]),
    (TRUCK_YAML.replace("cg_behind_front_axle_m: 2.84", "cg_behind_front_axle_m: 4.2"),
     ["cg_behind_front_axle_m=4.2", "(0, 4)"]),
    (TRUCK_YAML.replace("wheelbase_m: 4.0", "wheelbase_m: 0"), ["wheelbase_m=0", "(0, 50] m"]),
    (TRUCK_YAML.replace("  wheelbase_m: 4.0\n", ""), ["missing key 'wheelbase_m'"]),
    (TRUCK_YAML.replace(", pitch_inertia_kg_m2: 51000", ""), ["missing key 'pitch_inertia_kg_m2'"]),
    ("truck1: {body: {mass_kg: 1}, axles: []}\n", ["axles=[]", "1 or 2 axles"]),
])
def test_one_line_errors(tmp_path, text, needles):
    path = str(tmp_path / "missing.yaml") if text is None else _write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_vehicles(path)
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, message
    # the same through the estimator's parameters (node, replay and fleet all build these)
    with pytest.raises(ValueError, match="vehicles.file="):
        build_configs({"vehicles.file": path})


def test_estimator_config_and_params_file(truck_file, tmp_path):
    cfg = build_configs({"vehicles.file": truck_file, "vehicle.wheelbase_m": 3.0})
    assert cfg.vehicles.of("truck1").source == "registry"
    assert cfg.vehicles.of("other").wheelbase_m == 3.0
    assert cfg.vehicles.of("other").axle(0) is cfg.pipeline.vehicle
    assert build_configs({}).vehicles.of("truck1").source == "defaults"
    # a params YAML holds 'vehicles' (the ids subscribed) and 'vehicles.file' side by side
    params = tmp_path / "p.yaml"
    params.write_text(f"estimator:\n  ros__parameters:\n    vehicles: [truck1]\n"
                      f"    vehicles.file: {truck_file}\n")
    values = load_params_file(str(params))
    assert values["vehicles.file"] == truck_file and values["vehicles"] == ["truck1"]
    # the segmenter of each vehicle gets that vehicle's wheelbase
    fleet = Fleet(SegmenterConfig(wheelbase_m=3.0), wheelbase_of=cfg.vehicles.wheelbase_of)
    assert fleet.vehicle("truck1").segmenter.config.wheelbase_m == 4.0
    assert fleet.vehicle("van").segmenter.config.wheelbase_m == 0.0
    assert fleet.vehicle("other").segmenter.config.wheelbase_m == 3.0


# --- the registry's values in each axle's CP ------------------------------------------------

@pytest.fixture(scope="module")
def truck_crossing():
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario, simulate
    from test_unequal_truck import TRUCK
    return simulate(Scenario(speed_mps=8.0, vehicle=TRUCK, road=RoadParams(seed=4), noise_ratio=0.02,
                             noise_seed=1, approach_m=4.0, runout_m=1.0))


def _segment(c):
    """The two-axle segment the segmenter cuts from a simulated crossing (exact positions)."""
    L, d = c.scenario.bridge.length_m, c.wheelbase_m
    on = (c.x_m >= 0) & (c.x_m <= L)
    window = (c.x_m >= 0) & (c.x_m <= L + d)
    t0 = float(c.t_s[on][0])
    streams = {name: getattr(c, f"{name}_acc_meas_mps2")[window] + G
               for name in ("body", "axle", "rear_body", "rear_axle")}
    return CrossingSegment(
        bridge_id="sim_bridge", crossing_index=0, t_enter_s=t0, t_exit_s=float(c.t_s[on][-1]),
        speed_mps=c.speed_mps, t_s=c.t_s[on] - t0, body=c.body_acc_meas_mps2[on] + G,
        axle=c.axle_acc_meas_mps2[on] + G, vehicle_id="truck1", window_t_s=c.t_s[window] - t0,
        window=streams)


def _rel_rms(est, truth):
    from qc_ode import detrend
    e, t = detrend(est), detrend(truth)
    return float(np.sqrt(np.mean((e - t) ** 2) / np.mean(t ** 2)))


def test_registry_parameters_reach_each_axles_cp(truck_crossing, truck_file):
    """Measured, relative RMS error of the CP vs truth (front, rear): registry 0.018, 0.021;
    defaults 0.25, 0.080 (Table 2's Mw/kT, kV/kT, cV/kT for the truck's axles)."""
    from cp_estimator.fusion.monitor import BridgeMonitor
    from cp_estimator.crossing.pipeline import process_crossing
    from cp_estimator.signal.derivatives import low_pass
    c, seg = truck_crossing, _segment(truck_crossing)
    window = (c.x_m >= 0) & (c.x_m <= c.scenario.bridge.length_m + c.wheelbase_m)
    truth = [low_pass(c.cp_acc_mps2[window], c.fs_hz), low_pass(c.rear_cp_acc_mps2[window], c.fs_hz)]
    errors = {}
    for source, values in (("registry", {"vehicles.file": truck_file}), ("defaults", {})):
        cfg = build_configs(values)
        out = BridgeMonitor.from_config(cfg).analyse(seg)
        assert out.report.extra["vehicle_params"] == source
        assert out.evidence.kind == "two_axle" and out.evidence.valid
        params = cfg.vehicles.of("truck1")
        for j, (cp, pre) in enumerate(((out.evidence.cp_front, ""), (out.evidence.cp_rear, "rear_"))):
            # exactly the pipeline with that axle's own quarter car
            expected = process_crossing(seg.window_t_s, seg.window[pre + "body"], seg.window[pre + "axle"],
                                        seg.speed_mps, dataclasses.replace(cfg.pipeline, vehicle=params.axle(j)))
            assert np.array_equal(cp, expected.cp_acc_mps2)
        errors[source] = [_rel_rms(out.evidence.cp_front, truth[0]), _rel_rms(out.evidence.cp_rear, truth[1])]
    assert max(errors["registry"]) < 0.05, errors
    assert min(errors["defaults"]) > 3 * max(errors["registry"]), errors


# --- replay of a simulated unequal-truck bag, with and without its registry entry -----------

LONG_TRUCK_YAML = TRUCK_YAML.replace("wheelbase_m: 4.0", "wheelbase_m: 5.5")


def _truck_bag(path, c, vehicle_id="truck1"):
    """A bag of one simulated two-axle crossing in the vehicle's namespace (2 kHz IMUs, +g)."""
    from cp_msgs_py import imu, position, topics
    from test_bag_io import write_bag
    writers = {s: imu.ImuCdrWriter(s) for s in ("body", "axle", "rear_body", "rear_axle")}
    pos_w = position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID)
    msgs = []
    for k in range(c.t_s.size):
        s = 1_000_000_000 + k * topics.SAMPLE_PERIOD_NS
        for stream, w in writers.items():
            z = float(getattr(c, f"{stream}_acc_meas_mps2")[k]) + G
            msgs.append((topics.vehicle_topic(stream, vehicle_id), topics.IMU_TYPE, s + 50_000, w.pack(s, z)))
        if k % topics.POSITION_DECIMATION == 0:
            msgs.append((topics.vehicle_topic("position", vehicle_id), topics.POSITION_TYPE, s + 60_000,
                         pos_w.pack(s, float(c.x_m[k]))))
    msgs.sort(key=lambda m: m[2])
    write_bag(str(path), msgs, "rosbags")


def test_replay_of_an_unequal_truck_bag_with_and_without_its_entry(tmp_path):
    """A 5.5 m truck: with its entry the crossing runs to the rear axle's exit and the residual's
    delay is wheelbase / v; without it (defaults: 4 m) the window is 1.5 m short."""
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario, simulate
    from cp_estimator.commands.replay import replay_bag
    from test_unequal_truck import TRUCK
    truck = dataclasses.replace(TRUCK, wheelbase_m=5.5)
    c = simulate(Scenario(speed_mps=8.0, vehicle=truck, road=RoadParams(seed=4), noise_ratio=0.02,
                          noise_seed=2, approach_m=10.0, runout_m=3.0))
    bag = tmp_path / "truck_bag"
    _truck_bag(bag, c)
    registry = tmp_path / "vehicles.yaml"
    registry.write_text(LONG_TRUCK_YAML)
    runs = {}
    for source, values in (("registry", {"vehicles.file": str(registry)}), ("defaults", {})):
        results, info = replay_bag(str(bag), build_configs(values), fuse=False)
        assert len(results) == 1
        report, _ = results[0]
        assert report.vehicle_id == "truck1" and report.extra["vehicle_params"] == source
        runs[source] = (report, info["evidence"][0])
    rep, ev = runs["registry"]
    assert ev.kind == "two_axle" and ev.valid
    assert ev.t_s[-1] - ev.t_s[0] == pytest.approx((15.0 + 5.5) / 8.0, abs=0.01)
    assert rep.extra["tau_s"] == pytest.approx(5.5 / 8.0, rel=0.01)
    _, ev_default = runs["defaults"]
    assert ev_default.t_s[-1] - ev_default.t_s[0] == pytest.approx((15.0 + 4.0) / 8.0, abs=0.01)


def test_a_one_axle_entry_with_rear_streams_uses_the_front_axle(truck_crossing, truck_file):
    from cp_estimator.fusion.monitor import BridgeMonitor
    seg = dataclasses.replace(_segment(truck_crossing), vehicle_id="van")
    out = BridgeMonitor.from_config(build_configs({"vehicles.file": truck_file})).analyse(seg)
    assert out.report.extra["vehicle_params"] == "registry"
    assert out.evidence.kind == "single_axle" and out.estimate is not None
    assert "registry's entry has one axle" in out.report.extra["residual_reason"]
