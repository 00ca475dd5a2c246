"""Fleet trials: many crossings of one bridge through the product's estimator code, in process.

One trial = one road (seed) and one vehicle type (or ``mix``: the quarter car on the even
crossings and the two-axle half car on the odd ones, as two vehicles whose evidence the fusion
pools into one bridge state): ``n_baseline`` crossings of the intact
bridge, then ``n_after`` crossings of the bridge in its test state (intact, or with a
``Crack``), each at a random speed in [speed_min, speed_max], with its own noise seed, a
lateral wander N(0, wander_std_m) (``Scenario.road_lateral_offset_m``) and a position
error N(0, position_error_std_m) added to the positions the estimator sees.

Per crossing, the live estimator's path from the messages on (one cut, not a copy of it):

  the messages bridge_pass would publish for that pass (``bridge_pass.sim``: ``pass_data``,
  ``plan_streams`` with bridge_pass's default sensors, ``sent_columns``: body, axle and, for
  two axles, rear_body/rear_axle at 2 kHz as specific force incl. g; the position at 200 Hz
  with the pass's error; passes one after the other on one clock, ``next_pass_start_ns``)
  → ``crossing.recording.cut_recording`` (the product's ``CrossingSegmenter``: entry/exit
  interpolated between the erroneous positions, front x = 0 … L, … L + wheelbase for two
  axles; gravity projection, gaps, the analysis grid) → ``CrossingSegment``
  → ``fusion.monitor.BridgeMonitor.process`` (``analyse_crossing``, then ``FleetFusion.add``).

Recorded: the fused state after every crossing; per crossing the single-crossing residual
estimate (f_residual_hz, residual_valid), the self-calibration's state and coefficients
(``calibration``, ``cal_*``: the report's; ``truck``, ``registry``, ``calibration`` and
``approach_m`` of the config set the vehicle, what the estimator's registry says of it, and
the road the calibration sees) and the ceiling (``ceiling_estimate``): the
dominant-peak rule on the noise-free true bridge acceleration under the (front) tyre
(``Crossing.bridge_acc_at_contact_mps2``, true x = 0 … L), in the fusion's search band
(3–12 Hz for Table 1). The ceiling is simulator truth, not a product path: no vehicle
measures that signal.

Simulation: ``cp_sim.model.vbi.simulate_batch`` over all crossings of a trial at once.
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from typing import List, Optional, Sequence

import numpy as np

from cp_msgs_py import topics

VEHICLES = ("quarter_car", "half_car", "mix")
#: between two trips (payload_range): longer than calibration.new_drive_gap_s (600 s)
TRIP_GAP_NS = 3600 * 1_000_000_000
#: between two passes: longer than the segmenter's margin_s (5 s), so that a continuous stream
#: of the passes (the trial's bag) keeps only a pass's own approach before its entry, as each
#: pass cut alone does; bridge_pass's 1 s would put the last pass's run-out and the jump back to
#: the approach into the margin the self-calibration learns from
PASS_GAP_S = 10.0
KNOWN = ("table1", "span", "depth")


@dataclass(frozen=True)
class FleetTrialConfig:
    """One trial's settings (paper's class-A road, 800 mm disk, 2 % noise by default)."""

    vehicle: str = "quarter_car"
    n_baseline: int = 20
    n_after: int = 24
    crack_depth_frac: float = 0.0
    crack_location_frac: float = 0.5
    speed_min_mps: float = 2.0
    speed_max_mps: float = 10.0
    wander_std_m: float = 0.0
    position_error_std_m: float = 0.0
    noise_ratio: float = 0.02
    damping_ratio: float = 0.02
    gd_n0_m3: float = 32e-6
    fs_hz: float = 2000.0
    success_tol_pct: float = 1.0
    # the bridge: span and section (deck_depth_m 0 = Table 1's 0.75 m slab; > 0 = a solid slab
    # 10 m wide of that depth, A = 10 d, I = 10 d^3 / 12, as real decks deepen with the span,
    # d ~ L / 20) and what the estimator's registry knows of it (KNOWN: 'table1' = the default
    # sim_bridge entry, f1_band_hz 4-8 Hz, as before; 'span' = span_m only; 'depth' = span_m and
    # deck_depth_m): the fusion's settings are derived from that (fusion/bridge_settings.py)
    span_m: float = 15.0
    deck_depth_m: float = 0.0
    known: str = "table1"
    # the two-axle vehicle: HalfCar keywords (None = the default HalfCar; e.g. an unequal truck),
    # what the estimator's vehicles.file says of it (an entry in that file's form, for the
    # vehicle id 'half_car'; None = no registry: the vehicle.* defaults), whether the monitor
    # self-calibrates it (calibration.enabled) and the road before the bridge (Scenario's
    # approach_m: the segment carries up to margin_s of it, what the calibration learns from)
    truck: Optional[dict] = None
    registry: Optional[dict] = None
    calibration: bool = True
    approach_m: float = 10.0
    # a payload per trip: the two-axle body's mass and pitch inertia x U(payload_range) drawn
    # per trip of crossings_per_trip crossings, the trips an hour apart (longer than
    # calibration.new_drive_gap_s: each trip is a new drive to the self-calibration); () = none
    payload_range: tuple = ()
    crossings_per_trip: int = 1
    # the estimator's segmentation.margin_s: the road kept before each entry, all the
    # self-calibration sees of the drive (0 = the product's default, 5 s)
    margin_s: float = 0.0
    # a year of weather (cp_sim.model.weather): crossings_per_day > 0 puts crossing i on day
    # start_day_of_year + i // crossings_per_day (crack from crossing n_baseline), the bridge's
    # E at that moment's air temperature, which the vehicle's thermometer reports; 0 = no weather
    crossings_per_day: int = 0
    start_day_of_year: float = 0.0
    weather_seed: int = 0
    # WeatherParams overrides (mean_c, seasonal_amplitude_c, daily_amplitude_c, ...; None: its
    # defaults, the Swiss Plateau); the seed is always weather_seed + the road's seed
    weather: Optional[dict] = None
    # whether the vehicle reports the air temperature (False: the monitor gets none, its
    # seasonal baseline, not temperature-compensated)
    thermometer: bool = True
    # the vehicle's body mass (0 = the model's default: 17800 kg half car, 8900 kg quarter car;
    # axles, suspension and tyres stay the defaults) and whether the estimator's vehicle
    # registry holds the true vehicle (False: the product's defaults for every vehicle)
    body_mass_kg: float = 0.0
    vehicle_known: bool = False
    # other traffic on the bridge during each crossing: 0-2 vehicles at a time (cp_sim.model.traffic)
    traffic_max: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.body_mass_kg) and self.body_mass_kg >= 0):
            raise ValueError(f"body_mass_kg={self.body_mass_kg!r}: must be >= 0 (0 = the default)")
        if self.payload_range and not (len(self.payload_range) == 2 and 0 < self.payload_range[0] <= self.payload_range[1] <= 5):
            raise ValueError(f"payload_range={self.payload_range!r}: must be () or (low, high) with 0 < low <= high <= 5")
        if not (isinstance(self.crossings_per_trip, (int, np.integer)) and self.crossings_per_trip >= 1):
            raise ValueError(f"crossings_per_trip={self.crossings_per_trip!r}: must be an integer >= 1")
        if not (np.isfinite(self.margin_s) and 0 <= self.margin_s <= 120):
            raise ValueError(f"margin_s={self.margin_s!r}: must be in [0, 120] s (0 = the default)")
        if self.traffic_max not in (0, 1, 2):
            raise ValueError(f"traffic_max={self.traffic_max!r}: must be 0, 1 or 2")
        if self.known not in KNOWN:
            raise ValueError(f"known={self.known!r}: must be one of {KNOWN}")
        if not (np.isfinite(self.span_m) and 0 < self.span_m <= 500):
            raise ValueError(f"span_m={self.span_m!r}: must be in (0, 500] m")
        if not (np.isfinite(self.deck_depth_m) and 0 <= self.deck_depth_m <= self.span_m):
            raise ValueError(f"deck_depth_m={self.deck_depth_m!r}: must be in [0, span_m] m (0 = Table 1)")
        if self.vehicle not in VEHICLES:
            raise ValueError(f"vehicle={self.vehicle!r}: must be one of {VEHICLES}")
        for name in ("n_baseline", "n_after"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and 0 <= v <= 10000):
                raise ValueError(f"{name}={v!r}: must be an integer in [0, 10000]")
        if not (0 <= self.crack_depth_frac < 1):
            raise ValueError(f"crack_depth_frac={self.crack_depth_frac!r}: must be in [0, 1)")
        if not (0.1 <= self.speed_min_mps <= self.speed_max_mps <= 40):
            raise ValueError(f"speed_min_mps, speed_max_mps=({self.speed_min_mps!r}, {self.speed_max_mps!r}): need 0.1 <= min <= max <= 40")
        if self.fs_hz != topics.SAMPLE_RATE_HZ:
            # the crossings reach the estimator as bridge_pass's messages: the contract's rate
            raise ValueError(f"fs_hz={self.fs_hz!r}: must be {topics.SAMPLE_RATE_HZ:g} "
                             f"(the IMU rate bridge_pass publishes)")
        for name in ("wander_std_m", "position_error_std_m", "noise_ratio", "gd_n0_m3"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}: must be finite and >= 0")


def vehicle_of(cfg: FleetTrialConfig, i: int) -> str:
    """The vehicle (and vehicle_id) of crossing i: the trial's, or for ``mix`` the quarter car
    on even and the half car on odd crossings."""
    if cfg.vehicle != "mix":
        return cfg.vehicle
    return "quarter_car" if i % 2 == 0 else "half_car"


def vehicle_models(cfg: FleetTrialConfig) -> dict:
    """The simulated vehicle of each kind (the body mass of ``cfg.body_mass_kg`` when > 0)."""
    from cp_sim.model.vehicle import HalfCar, QuarterCar
    body = {"body_mass_kg": float(cfg.body_mass_kg)} if cfg.body_mass_kg > 0 else {}
    return {"quarter_car": QuarterCar(**body), "half_car": HalfCar(**{**body, **(cfg.truck or {})})}


def vehicle_registry(cfg: FleetTrialConfig):
    """The estimator's vehicle registry when ``cfg.vehicle_known`` (each kind's true parameters,
    as a calibrated registry entry would give them), else None (the product's defaults)."""
    if not cfg.vehicle_known:
        return None
    from cp_estimator.crossing.rigid_body_cp import AXLE_FIELDS, Axle, TwoAxleVehicle
    from cp_estimator.crossing.cp_response import QuarterCar as EstQuarterCar
    from cp_estimator.registry.vehicles import REGISTRY, VehicleParams, VehicleRegistry
    entries = {}
    for kind, v in vehicle_models(cfg).items():
        if kind == "quarter_car":
            qc = EstQuarterCar(body_mass_kg=v.body_mass_kg, **{k: getattr(v, k) for k in AXLE_FIELDS})
            entries[kind] = VehicleParams(kind, REGISTRY, 0.0, (qc,))
            continue
        axles = tuple(Axle(v.axle_masses_kg[j], v.suspension_stiffnesses_n_per_m[j],
                           v.suspension_dampings_n_s_per_m[j], v.tyre_stiffnesses_n_per_m[j]) for j in (0, 1))
        rigid = TwoAxleVehicle(v.wheelbase_m, v.body_mass_kg, v.pitch_inertia, v.a_m, axles)
        entries[kind] = VehicleParams(kind, REGISTRY, v.wheelbase_m, (rigid.quarter_car(0), rigid.quarter_car(1)), rigid)
    return VehicleRegistry(entries=entries)


def _scenarios(cfg: FleetTrialConfig, road_seed: int):
    from cp_sim.model.bridge_fe import BridgeParams
    from cp_sim.model.damage import Crack
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario
    from cp_sim.model.vehicle import HalfCar
    from cp_sim.model.weather import bridge_at
    rng = np.random.default_rng([int(road_seed), 2026])
    n = cfg.n_baseline + cfg.n_after
    speeds = rng.uniform(cfg.speed_min_mps, cfg.speed_max_mps, n)
    wander = rng.normal(0.0, cfg.wander_std_m, n) if cfg.wander_std_m > 0 else np.zeros(n)
    pos_err = rng.normal(0.0, cfg.position_error_std_m, n) if cfg.position_error_std_m > 0 else np.zeros(n)
    noise_seeds = rng.integers(0, 2**31 - 1, n)
    kinds = vehicle_models(cfg)
    road = RoadParams(gd_n0_m3=cfg.gd_n0_m3, seed=int(road_seed)) if cfg.gd_n0_m3 > 0 else None
    crack = Crack(location_frac=cfg.crack_location_frac, depth_frac=cfg.crack_depth_frac) \
        if cfg.crack_depth_frac > 0 else None
    section = {} if cfg.deck_depth_m <= 0 else dict(
        area_m2=10.0 * cfg.deck_depth_m, inertia_m4=10.0 * cfg.deck_depth_m ** 3 / 12.0, section_depth_m=cfg.deck_depth_m)
    bridge = BridgeParams(length_m=cfg.span_m, damping_ratio=cfg.damping_ratio, **section)
    days, temps = weather_of(cfg, road_seed)
    scs = []
    for i in range(n):
        scs.append(Scenario(speed_mps=float(speeds[i]), bridge=bridge_at(bridge, temps[i]) if days.size else bridge,
                            crack=crack if i >= cfg.n_baseline else None, vehicle=kinds[vehicle_of(cfg, i)],
                            road=road,
                            noise_ratio=cfg.noise_ratio, noise_seed=int(noise_seeds[i]), fs_hz=cfg.fs_hz,
                            road_lateral_offset_m=float(wander[i]), approach_m=cfg.approach_m))
    if cfg.payload_range:
        # its own stream too: the trial's other draws stay as they were
        trips = np.random.default_rng([int(road_seed), 2028]).uniform(*cfg.payload_range, -(-n // cfg.crossings_per_trip))
        for i, sc in enumerate(scs):
            if isinstance(sc.vehicle, HalfCar):
                k = float(trips[i // cfg.crossings_per_trip])
                J = sc.vehicle.pitch_inertia_kg_m2     # None: J = dynamic_index M a b, scaled with M
                scs[i] = replace(sc, vehicle=replace(sc.vehicle, body_mass_kg=sc.vehicle.body_mass_kg * k,
                                                     pitch_inertia_kg_m2=None if J is None else J * k))
    if cfg.traffic_max > 0:
        # drawn from its own stream so that the crossings without traffic stay as they were
        from cp_sim.model.traffic import random_traffic
        for i, sc in enumerate(scs):
            duration = sc.n_steps / sc.fs_hz
            scs[i] = replace(sc, traffic=random_traffic([int(road_seed), 2027, i], cfg.span_m, duration, cfg.traffic_max))
    return scs, pos_err


def weather_of(cfg: FleetTrialConfig, road_seed: int):
    """(days since 1 January, air °C) of every crossing; empty without weather."""
    from cp_sim.model.weather import WeatherParams, air_temperature_c, crossing_days
    if cfg.crossings_per_day <= 0:
        return np.zeros(0), np.zeros(0)
    n = cfg.n_baseline + cfg.n_after
    days = crossing_days(-(-n // cfg.crossings_per_day), cfg.crossings_per_day, cfg.start_day_of_year)[:n]
    overrides = {k: v for k, v in (cfg.weather or {}).items() if k != "seed"}
    return days, air_temperature_c(days, WeatherParams(**overrides, seed=cfg.weather_seed + int(road_seed)))


def ceiling_estimate(c, mask, band=(3.0, 12.0)):
    """The ceiling, not the product: the dominant-peak rule on the noise-free bridge
    acceleration under the front tyre (simulator truth, which no sensor measures)."""
    from cp_estimator.signal.spectrum import SpectrumConfig, identify_frequency
    scfg = SpectrumConfig(band_low_hz=band[0], band_high_hz=band[1])
    est, _ = identify_frequency(c.bridge_acc_at_contact_mps2[mask], c.fs_hz, scfg)
    return est


def pass_messages(c, pos_err_m: float, index: int, start_ns: int, bridge_pass_cfg: dict):
    """(imu: stream -> (stamps, values), position stamps, x_m): the messages bridge_pass would
    publish for this crossing (pass ``index``, first sample at ``start_ns``)."""
    from cp_estimator.crossing.segmentation import ALL_STREAMS
    from cp_sim.bridge_pass import sim
    plan = {st.key: st for st in sim.plan_streams(bridge_pass_cfg, sim.pass_data(c), index, start_ns,
                                                  position_bias_m=pos_err_m)}
    imu = {}
    for key in ALL_STREAMS:
        if key in plan:
            cols = sim.sent_columns(plan[key])
            imu[key] = (plan[key].stamps_ns, cols[0] if len(cols) == 1 else np.column_stack(cols))
    (x_m,) = plan["position"].values
    return imu, plan["position"].stamps_ns, x_m


def crossing_segment(c, pos_err_m: float, bridge_id: str, vehicle_id: str, index: int,
                     start_ns: int, bridge_pass_cfg: dict, previous_end_ns: Optional[int] = None,
                     margin_s: float = 0.0):
    """The CrossingSegment the estimator cuts from the messages bridge_pass would publish
    for this crossing (pass ``index``, first sample at ``start_ns``). previous_end_ns: the
    stamp of the vehicle's previous pass's last sample, so that the segment's
    ``imu_silence_s`` says what a segmenter fed both passes would (a new drive after a stop)."""
    from cp_estimator.crossing.recording import cut_recording
    from cp_estimator.crossing.segmentation import SegmenterConfig
    imu, position_ns, x_m = pass_messages(c, pos_err_m, index, start_ns, bridge_pass_cfg)
    config = SegmenterConfig(bridge_lengths_m={bridge_id: c.scenario.bridge.length_m},
                             wheelbase_m=float(c.wheelbase_m or 0.0),
                             **({"margin_s": float(margin_s)} if margin_s > 0 else {}))
    segments = cut_recording(config, imu, position_ns, bridge_id, x_m, vehicle_id, first_index=index)
    if len(segments) != 1:
        raise RuntimeError(f"crossing {index}: the segmenter cut {len(segments)} crossings from one pass "
                           f"(position error {pos_err_m:+.2f} m)")
    if previous_end_ns is not None:
        from cp_estimator.crossing.segmentation import SILENCE_NOTE_NS
        gap = int(start_ns) - int(previous_end_ns)
        segments[0].stats["imu_silence_s"] = max(segments[0].stats.get("imu_silence_s", 0.0),
                                                 gap * 1e-9 if gap > SILENCE_NOTE_NS else 0.0)
    return segments[0]


def crossing_evidence(monitor, c, pos_err_m: float, bridge_id: str, vehicle_id: str, index: int,
                      start_ns: int, bridge_pass_cfg: dict, previous_end_ns: Optional[int] = None,
                      margin_s: float = 0.0):
    """Cut the crossing as the product does and analyse it as the live node does (the
    crossing's ``fusion.monitor.CrossingOutcome``; the monitor's fusion not yet fed)."""
    segment = crossing_segment(c, pos_err_m, bridge_id, vehicle_id, index, start_ns, bridge_pass_cfg,
                               previous_end_ns, margin_s)
    return monitor.analyse(segment)


def trial_settings(cfg: FleetTrialConfig, base):
    """The bridge's (PipelineConfig, FusionConfig) as the product derives them from what its
    registry knows."""
    from cp_estimator.estimator_config import DEFAULT_REGISTRY
    from cp_estimator.fusion.bridge_settings import settings_for
    from cp_estimator.registry.bridges import Bridge
    if cfg.known == "table1":
        bridge = DEFAULT_REGISTRY["sim_bridge"]
    else:
        depth = (cfg.deck_depth_m or 0.75) if cfg.known == "depth" else None
        bridge = Bridge("b1", cfg.span_m, deck_depth_m=depth)
    return settings_for(bridge, fusion=base)


def run_trial(cfg: FleetTrialConfig, road_seed: int, fusion_config=None, keep_states: bool = True,
              bag_dir: Optional[str] = None) -> dict:
    """Simulate one trial and feed it through the estimator; return its record (JSON-able).

    bag_dir: also write the trial's messages as a bag (``bag_dir``/bag) and the registry files
    of what its estimator knows (trial_bags.py); the record's ``replay`` then holds the
    parameter values of a replay of that bag."""
    from cp_estimator.crossing.drive_calibration import DriveCalibrationConfig
    from cp_estimator.fusion.fleet_fusion import FusionConfig
    from cp_estimator.fusion.monitor import BridgeMonitor
    from cp_estimator.registry.vehicles import VehicleRegistry, vehicle_entry
    from cp_sim.bridge_pass import config as bridge_pass_config, sim
    from cp_sim.model.vbi import simulate_batch
    pipeline, fc = trial_settings(cfg, fusion_config or FusionConfig())
    bp_cfg = bridge_pass_config.validate({"pass_gap_s": PASS_GAP_S})   # bridge_pass's default sensors
    scs, pos_err = _scenarios(cfg, road_seed)
    days, temps = weather_of(cfg, road_seed)
    if days.size:   # a year: one crossing at a time (hundreds do not fit in memory at once)
        crossings = (simulate_batch([sc])[0] for sc in scs)
        f_intact, f_after = (sim.bridge_frequencies_hz(sc)[0] for sc in (scs[0], scs[-1]))
        L, wheelbase = scs[0].bridge.length_m, max(sc.wheelbase_m for sc in scs)
    else:
        crossings = simulate_batch(scs)
        f_intact = float(crossings[0].frequencies_hz[0])
        f_after = float(crossings[-1].frequencies_hz[0]) if cfg.n_after else f_intact
        L = crossings[0].scenario.bridge.length_m
        wheelbase = max((float(c.wheelbase_m) for c in crossings if c.wheelbase_m), default=0.0)
    # the live node's monitor: one per estimator, every vehicle's crossings into one fusion
    vehicles = None if cfg.registry is None else VehicleRegistry(
        pipeline.vehicle, wheelbase, {"half_car": vehicle_entry("half_car", cfg.registry)})
    monitor = BridgeMonitor(pipeline, fc, {"b1": L}, wheelbase, baseline_crossings=3,
                            per_bridge={"b1": (pipeline, fc)},
                            vehicles=vehicles if vehicles is not None else vehicle_registry(cfg),
                            calibration=DriveCalibrationConfig(enabled=cfg.calibration))
    per, states = [], []
    start_ns, previous_end_ns = 0, {}    # per vehicle, its last pass's last sample
    bag = None
    if bag_dir is not None:
        from cp_sim.bridge_pass.trial_bags import TrialBag
        if days.size:
            raise ValueError("bag_dir: a year of weather is not written as a bag (no thermometer stream)")
        bag = TrialBag(os.path.join(bag_dir, "bag"), vehicle_of(cfg, 0)).__enter__()
    for i, c in enumerate(crossings):
        if bag is not None:
            if vehicle_of(cfg, i) != bag.vehicle_id:
                raise ValueError("bag_dir: a trial of one vehicle only (not 'mix')")
            bag.add_pass(c, float(pos_err[i]), i, start_ns, bp_cfg, "b1")
        if days.size:   # stamped at the crossing's moment of the year, as bridge_pass's stamp_origin:=weather
            start_ns = int(round(days[i] * 86400e9))
        vehicle = vehicle_of(cfg, i)
        outcome = crossing_evidence(monitor, c, float(pos_err[i]), "b1", vehicle, i, start_ns, bp_cfg,
                                    previous_end_ns.get(vehicle), cfg.margin_s)
        previous_end_ns[vehicle] = start_ns + (c.t_s.size - 1) * topics.SAMPLE_PERIOD_NS
        start_ns = sim.next_pass_start_ns(bp_cfg, start_ns, c.t_s.size)
        if cfg.payload_range and (i + 1) % cfg.crossings_per_trip == 0:
            start_ns += TRIP_GAP_NS     # the next trip: a new drive, another payload
        weather = dict(day=float(days[i]), temperature_c=float(temps[i])) if days.size else {}
        bs = monitor.fuse(outcome.evidence, *((temps[i], "vehicle") if days.size and cfg.thermometer else ()))
        fusion = monitor.fusion.bridges["b1"]
        st = fusion.state
        on = (c.x_m >= 0) & (c.x_m <= L)
        ce = ceiling_estimate(c, on, fc.band_hz)
        f_true = float(c.frequencies_hz[0]) if days.size else (f_intact if i < cfg.n_baseline else f_after)
        rec = fusion.records.get(st.n_crossings, {})
        per.append(dict(i=i, vehicle=vehicle_of(cfg, i), speed_mps=round(float(c.speed_mps), 4), f_true_hz=f_true,
                        f_residual_hz=_num(st.last_f_residual_hz), residual_valid=bool(st.last_residual_valid),
                        tau_s=_num(st.last_tau_s), shift_m=_num(rec.get("shift", float("nan"))),
                        pos_err_m=round(float(pos_err[i]), 4),
                        ceiling_hz=_num(ce.frequency_hz), ceiling_valid=bool(ce.valid),
                        calibration=outcome.report.extra.get("calibration", ""),
                        **{k: _sig(v) for k, v in outcome.report.extra.items() if k.startswith("cal_")},
                        **weather))
        s = st.to_dict()
        s["f_true_hz"] = f_true
        if days.size:   # the monitor's state: the latched alarm, the temperature-normalised test
            s.update(weather, alarm_latched=bool(bs.alarm),
                     **{k: _jsonable(bs.extra.get(k)) for k in THERMAL_STATE_KEYS})
        states.append(s)
    out = dict(road_seed=int(road_seed), f_intact_hz=f_intact, f_after_hz=f_after, crossings=per,
               states=states if keep_states else [states[-1]], config=asdict(cfg))
    if bag is not None:
        from cp_sim.bridge_pass.trial_bags import registry_values
        bag.__exit__(None, None, None)
        out["replay"] = dict(bag=str(bag.path), values=registry_values(cfg, L, bag_dir))
    return out


THERMAL_STATE_KEYS = ("f1_expected_hz", "change_normalised_pct", "z_normalised", "baseline_covers_temperature",
                      "alarm_basis", "alarm_test", "alarm_state", "sigma_expected_hz", "temperature_window_c",
                      "thermal_f0_hz", "thermal_slope_above_pct_per_c", "thermal_slope_below_pct_per_c",
                      "temperature_compensation", "baseline_spans_seasons")


def _jsonable(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _num(x):
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


def _sig(x):
    """x to 6 significant digits (the coefficients are ~1e-4 .. 1e-6), None for NaN."""
    x = float(x)
    return float(f"{x:.6g}") if math.isfinite(x) else None


def _job(args):
    cfg, seed, fc = args
    return run_trial(cfg, seed, fc)


def run_trials(cfg: FleetTrialConfig, seeds: Sequence[int], fusion_config=None, jobs: int = 1) -> List[dict]:
    """run_trial over road seeds (process pool when jobs > 1)."""
    args = [(cfg, int(s), fusion_config) for s in seeds]
    if jobs <= 1:
        return [_job(a) for a in args]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        return list(ex.map(_job, args))


def summarise(trials: List[dict], cfg: FleetTrialConfig) -> dict:
    """Success rates against the targets.

    * within_tol_at_baseline: fused f1 within ``success_tol_pct`` of the FE truth after
      the baseline (crossing n_baseline − 1, ≤ 24 crossings) — the accuracy target;
    * within_tol_final: same after the last crossing (the test state's truth);
    * ci_covers_*: the 95 % CI contains the truth;
    * alarm_detected / first_alarm_after: first alarm at or after the baseline (crack trials);
    * false_alarms: alarms in intact crossings after the baseline (counted per crossing).
    * single-crossing residual success per speed bin next to the ceiling.
    """
    tol = cfg.success_tol_pct / 100.0
    nb = cfg.n_baseline
    out = dict(n_trials=len(trials), config=asdict(cfg))
    acc, acc_final, cov, cov_final, errs = [], [], [], [], []
    det, first, fa, fa_n = [], [], 0, 0
    for t in trials:
        S = t["states"]
        k = min(nb, len(S)) - 1
        s = S[k]
        e = (s["f1_hz"] - s["f_true_hz"]) / s["f_true_hz"] if s["f1_hz"] else float("nan")
        errs.append(e)
        acc.append(bool(s["valid"]) and abs(e) < tol)
        cov.append(bool(s["valid"]) and s["f1_ci_low_hz"] <= s["f_true_hz"] <= s["f1_ci_high_hz"])
        sf = S[-1]
        ef = (sf["f1_hz"] - sf["f_true_hz"]) / sf["f_true_hz"] if sf["f1_hz"] else float("nan")
        acc_final.append(bool(sf["valid"]) and abs(ef) < tol)
        cov_final.append(bool(sf["valid"]) and sf["f1_ci_low_hz"] <= sf["f_true_hz"] <= sf["f1_ci_high_hz"])
        alarms = [j for j in range(nb, len(S)) if S[j]["alarm"]]
        if cfg.crack_depth_frac > 0:
            det.append(bool(alarms))
            first.append(alarms[0] - nb + 1 if alarms else None)
        else:
            fa += len(alarms)
            fa_n += len(S) - nb
        fa += 0
    out.update(within_tol_at_baseline=float(np.mean(acc)), within_tol_final=float(np.mean(acc_final)),
               ci_covers_at_baseline=float(np.mean(cov)), ci_covers_final=float(np.mean(cov_final)),
               error_pct_at_baseline=[None if not np.isfinite(e) else round(100 * e, 3) for e in errs])
    if cfg.crack_depth_frac > 0:
        out.update(alarm_detected=float(np.mean(det)) if det else float("nan"),
                   first_alarm_after=first)
    else:
        out.update(false_alarms=fa, intact_crossings_tested=fa_n)
    # single-crossing success per speed bin
    bins = np.arange(math.floor(cfg.speed_min_mps), math.ceil(cfg.speed_max_mps) + 1)
    rows = []
    allc = [c for t in trials for c in t["crossings"]]
    for lo, hi in zip(bins[:-1], bins[1:]):
        cs = [c for c in allc if lo <= c["speed_mps"] < hi]
        if not cs:
            continue

        def ok(c, f, v):
            return bool(c[v]) and c[f] is not None and abs(c[f] - c["f_true_hz"]) / c["f_true_hz"] < 0.02
        rows.append(dict(speed_bin=f"{lo:g}-{hi:g}", n=len(cs),
                         residual_success=round(float(np.mean([ok(c, "f_residual_hz", "residual_valid") for c in cs])), 3),
                         ceiling_success=round(float(np.mean([ok(c, "ceiling_hz", "ceiling_valid") for c in cs])), 3)))
    out["single_crossing_per_speed"] = rows
    return out


def default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))
