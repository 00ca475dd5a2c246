"""From a crossing to what the product says about the bridge: the step the live node, replay and
the fleet command share.

    CrossingSegment ─ analyse_crossing ─> CrossingReport + CrossingEstimate + CrossingEvidence
                                          (per crossing: no other crossing is needed)
    CrossingEvidence ─ BridgeMonitor.fuse ─> fused BridgeState (all crossings of all vehicles)

Per crossing (`analyse_crossing`):

* the front axle over the bridge through `crossing_analysis.analyse_segment` (the paper's CP, as
  before: f_cp, f_axle, f_body and their validity);
* a two-axle vehicle (the segment carries the window from the front axle's entry to the rear
  axle's exit, all four IMU streams): the CP of each axle over that window, then the rear-minus-
  delayed-front residual (`two_axle.two_axle_residual`: the road cancels, the bridge stays with
  the factor 2|sin(pi f tau)|). Its `f_residual_hz`, `residual_valid` and `tau_s` go into the
  crossing report; the residual rides along in the evidence so the fusion does not redo it,
  with each axle's snap (what a CP of wrong parameters leaves: ``fusion.cp_error_terms``);
* a single-axle vehicle: the front CP on the bridge with its positions (x = v t since the
  entry: the fusion aligns it along the bridge by the road's own signature, so a per-pass
  position bias of metres is found there, not trusted here);
* both: the tyre force of each axle from its own accelerations (the fusion's mode-1 fit is
  driven by it: `modal_fit`; a two-axle vehicle of the registry: the rigid body's, both body
  IMUs, `rigid_body_cp.tyre_forces`; as its body and axle parts while the masses are only
  assumed: no registry entry, or one the self-calibration has not confirmed yet).

Per vehicle (`registry.vehicles`): each axle's CP uses that axle's own parameters and the
vehicle's wheelbase; the report's ``vehicle_params`` is 'registry' or 'defaults' (``vehicle.*``).
A two-axle vehicle's CP coefficients are self-calibrated from the road before each crossing
(`crossing.drive_calibration`, per vehicle in the monitor, ``calibration*`` / ``cal_*`` in the
report, `calibration_log` the line to log when a vehicle's state changed): once identified,
its tyres and body (or, ``cp_formula`` 'summed', θ itself) replace the registry's.

`BridgeMonitor` holds the per-bridge fusion (`fusion.FleetFusion`), the alarm's life cycle on
top of its instantaneous test (`alarm.AlarmBook`: the state's ``alarm`` is the latched alarm,
``alarm_test`` the raw test, ``alarm_state`` the life cycle's state; a change of it is an event,
`events` after each `fuse` / `command`, whose from/to/cause ride in that bridge's state as
``alarm_event_*``), and the air temperature of each crossing
(`crossing.temperature.CrossingTemperature`: ``temperature_c`` / ``temperature_source`` in the
crossing report, the latest one in the bridge state). With a temperature model of the bridge
(`thermal_baseline.ThermalBook`, ``thermal.*``) the alarm book tests the temperature-normalised
change instead of the raw one (``alarm_basis``, ``f1_expected_hz``, ``change_normalised_pct``,
``baseline_covers_temperature`` in the state). When given a state file it writes all
of it after every crossing and operator command (atomically) and reads it back at start: a
restarted estimator continues with the baseline, the window and the alarm it had.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from cp_msgs_py.report import BridgeState, CrossingReport

from cp_estimator.crossing.analysis import BaselineTracker, analyse_segment
from cp_estimator.crossing.drive_calibration import CALIBRATED, NOMINAL, DriveCalibrationConfig, FleetCalibration
from cp_estimator.crossing.temperature import NONE as NO_TEMPERATURE, CrossingTemperature
from cp_estimator.fusion.alarm import LATCHED, AlarmBook, AlarmConfig
from cp_estimator.fusion.thermal_baseline import ThermalBook, ThermalConfig
from cp_estimator.fusion.fleet_fusion import CrossingEvidence, FleetFusion, FusionConfig, evidence_from_estimates
from cp_estimator.crossing.pipeline import CrossingEstimate, PipelineConfig, process_crossing
from cp_estimator.crossing.segmentation import CrossingSegment
from cp_estimator.crossing.rigid_body_cp import tyre_force_parts as rigid_tyre_force_parts, tyre_forces
from cp_estimator.crossing.two_axle import two_axle_residual
from cp_estimator.registry.vehicles import (DEFAULTS, REGISTRY, VehicleParams, VehicleRegistry, rigid_body_of,
                                           two_axle_params)
from cp_estimator.registry.bridges import warn_unknown

TWO_AXLE_STREAMS = ("body", "axle", "rear_body", "rear_axle")
STATE_VERSION = 1


@dataclass
class CrossingOutcome:
    """One crossing: its report (contract keys + extras), the front-axle estimate (None when the
    data were rejected) and the evidence it gives the fusion."""

    report: CrossingReport
    estimate: Optional[CrossingEstimate]
    evidence: CrossingEvidence


def _invalid_evidence(segment: CrossingSegment, kind: str, reason: str, length_m: float) -> CrossingEvidence:
    empty = np.zeros(0)
    return CrossingEvidence(
        bridge_id=segment.bridge_id, vehicle_id=segment.vehicle_id, crossing_index=segment.crossing_index,
        t_exit_s=float(segment.t_exit_s), speed_mps=float(segment.speed_mps), kind=kind, fs_hz=math.nan,
        t_s=empty, cp_front=empty, valid=False, reason=reason, length_m=length_m)


def _axle_masses(pipeline: PipelineConfig, fusion: FusionConfig, vehicle: Optional[VehicleParams],
                 two_axle: bool, masses_assumed: Optional[bool] = None) -> dict:
    """The quarter car of each axle (the pipeline's vehicle): the tyre force the modal fit is
    driven by, P - W = Mv yV'' + Mw yW'', uses its masses. Masses the registry does not give are
    assumed: then (``modal.fit_mass_ratio``) a two-axle vehicle's body and axle parts go to the
    fit separately (measured there; on the single-axle learned-road path the parts were worse on
    one road of three: docs/vehicle_mass_and_traffic.md). ``masses_assumed`` overrides where the
    masses come from (the monitor: a registry entry that the self-calibration has yet to confirm)."""
    assumed = (vehicle is None or vehicle.source != REGISTRY) if masses_assumed is None else bool(masses_assumed)
    return {"body_mass_kg": pipeline.vehicle.body_mass_kg, "axle_mass_kg": pipeline.vehicle.axle_mass_kg,
            "force_parts": bool(assumed and fusion.modal.fit_mass_ratio and two_axle)}


def _calibrated(theta, j: int, other_body) -> dict:
    """process_crossing's keywords for axle j's CP from θ: (α_j, β_j,own, β_j,other) and the
    other end's body IMU (none: the nominal parameters)."""
    if theta is None:
        return {}
    own, other = (1, 2) if j == 0 else (5, 4)
    return {"coefficients": (theta[3 * j], theta[own], theta[other]), "other_body_acc": other_body}


def analyse_crossing(segment: CrossingSegment, pipeline: PipelineConfig, fusion: FusionConfig,
                     wheelbase_m: float, length_m: float,
                     vehicle: Optional[VehicleParams] = None, theta=None,
                     masses_assumed: Optional[bool] = None, cp_assumed: Optional[bool] = None) -> CrossingOutcome:
    """Report, estimate and fusion evidence of one crossing (see the module docstring).

    ``vehicle`` (`registry.vehicles.VehicleRegistry.of` the segment's vehicle): each axle's CP
    with that axle's own parameters, its wheelbase instead of ``wheelbase_m``, and the report's
    ``vehicle_params`` says where they came from; None: ``pipeline.vehicle`` for every axle.
    ``theta``: a two-axle vehicle's self-calibrated CP coefficients (`crossing.drive_calibration`):
    each axle's CP is then `calibrated_cp` with them, both body IMUs. ``masses_assumed``: the
    tyre force's masses are only a starting point (True), known (False), or None: assumed
    unless ``vehicle`` is the registry's (`_axle_masses`). ``cp_assumed``: the same for the CP's
    parameters (the evidence's ``cp_assumed``: the fit allows for their error,
    ``fusion.cp_error_bound``); None: assumed unless ``vehicle`` is the registry's."""
    rear_pipeline = pipeline
    if vehicle is not None:
        wheelbase_m = vehicle.wheelbase_m
        pipeline = dataclasses.replace(pipeline, vehicle=vehicle.axle(0))
        rear_pipeline = dataclasses.replace(pipeline, vehicle=vehicle.axle(1))
    w = segment.window
    report, estimate = analyse_segment(segment, pipeline, **_calibrated(
        theta, 0, w["rear_body"][:segment.t_s.size] if theta is not None else None))
    if vehicle is not None:
        report.extra["vehicle_params"] = vehicle.source
    two_axle = all(name in segment.window for name in TWO_AXLE_STREAMS) and segment.window_t_s.size > 0
    if two_axle and not wheelbase_m > 0:
        # rear IMUs, but no distance to delay the front CP by: the front axle alone
        two_axle = False
        report.extra.update({"f_residual_hz": math.nan, "residual_valid": False, "tau_s": math.nan,
                             "residual_reason": ("the vehicle registry's entry has one axle"
                                                 if vehicle is not None and vehicle.source == "registry"
                                                 else "vehicle.wheelbase_m is 0")
                                                + ": the rear axle's streams are not used"})
    kind = "two_axle" if two_axle else "single_axle"
    if not segment.complete or estimate is None:
        return CrossingOutcome(report, estimate, _invalid_evidence(segment, kind, report.reason, length_m))
    if not two_axle:
        evidence = evidence_from_estimates(segment.bridge_id, segment.vehicle_id, segment.crossing_index,
                                           estimate, None, x_m=segment.speed_mps * estimate.t_s,
                                           length_m=length_m, **_axle_masses(pipeline, fusion, vehicle, False))
        evidence.t_exit_s = float(segment.t_exit_s)
        return CrossingOutcome(report, estimate, evidence)
    # Two axles: both CPs over the whole window (front entry .. rear exit), same grid.
    t, v = segment.window_t_s, segment.speed_mps
    front = process_crossing(t, w["body"], w["axle"], v, pipeline, **_calibrated(theta, 0, w["rear_body"]))
    rear = process_crossing(t, w["rear_body"], w["rear_axle"], v, rear_pipeline, **_calibrated(theta, 1, w["body"]))
    masses = _axle_masses(pipeline, fusion, vehicle, True, masses_assumed)
    if cp_assumed is None:
        cp_assumed = vehicle is None or vehicle.source != REGISTRY
    evidence = evidence_from_estimates(segment.bridge_id, segment.vehicle_id, segment.crossing_index,
                                       front, rear, x_m=v * t, wheelbase_m=wheelbase_m, length_m=length_m,
                                       cp_assumed=cp_assumed, **masses)
    evidence.t_exit_s = float(segment.t_exit_s)
    if vehicle is not None and vehicle.body is not None and evidence.force_rear is not None:
        # the rigid body's tyre forces: both body IMUs load each axle unless Mb is diagonal
        split = rigid_tyre_force_parts if masses["force_parts"] else tyre_forces
        forces = split(np.stack([front.axle_acc_mps2, rear.axle_acc_mps2]),
                       np.stack([front.body_acc_mps2, rear.body_acc_mps2]), vehicle.body)
        evidence.force_front, evidence.force_rear = forces[0], forces[1]
    if evidence.valid:
        result = two_axle_residual(evidence.t_s, evidence.cp_front, evidence.cp_rear, v, wheelbase_m,
                                   evidence.fs_hz, fusion.two_axle)
        evidence.residual = result
        report.extra.update({"f_residual_hz": float(result.f_residual_hz),
                             "residual_valid": bool(result.residual_valid),
                             "tau_s": float(result.tau_s),
                             "residual_reason": result.reason})
    else:
        report.extra.update({"f_residual_hz": math.nan, "residual_valid": False, "tau_s": math.nan,
                             "residual_reason": evidence.reason})
    return CrossingOutcome(report, estimate, evidence)


def warm_up(pipeline: PipelineConfig, fusion: FusionConfig, wheelbase_m: float,
            fs_hz: float) -> tuple[float, CrossingOutcome]:
    """Run `analyse_crossing` once on a synthetic two-axle crossing (4 s at ``fs_hz``, a
    5.7 Hz bridge term, noise); returns (the seconds it took, its outcome).

    The live node calls it at start, so that the first crossing's report does not wait for
    first calls (into numpy, the filter designs at the nominal rate): ~3 ms of the ~10 ms a
    fresh process's first analysis of the bench crossing takes over the next ones (24 against
    21 ms, in-process, 5 pairs). The rest is per length (the FFT plans and the transforms at
    the crossing's own size), paid by any crossing of a new length. Pure: no baseline, fusion
    or state is touched (the caller's monitor never sees this crossing)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    n = int(round(4.0 * fs_hz))
    t = np.arange(n) / fs_hz
    bridge = 0.05 * np.sin(2.0 * np.pi * 5.7 * t)
    window = {name: 9.81 + (0.5 if "axle" in name else 0.2) * bridge + 0.01 * rng.standard_normal(n)
              for name in TWO_AXLE_STREAMS}
    speed = 4.0
    # the two-axle path (the residual, its band filters) as well; the front axle alone when
    # there is no wheelbase
    front = t <= t[-1] - max(wheelbase_m, 0.0) / speed
    segment = CrossingSegment(bridge_id="warm-up", crossing_index=0, t_enter_s=0.0,
                              t_exit_s=float(t[front][-1]), speed_mps=speed, t_s=t[front],
                              body=window["body"][front], axle=window["axle"][front],
                              window_t_s=t, window=window)
    outcome = analyse_crossing(segment, pipeline, fusion, wheelbase_m, 15.0)
    return time.perf_counter() - t0, outcome


def bridge_state_of(state, alarm_state: str = "", event: Optional[dict] = None,
                    temperature: tuple = (math.nan, NO_TEMPERATURE), thermal: Optional[dict] = None) -> BridgeState:
    """The contract's BridgeState (cp_msgs_py.report) of a fusion.BridgeState; with an
    ``alarm_state`` the contract's ``alarm`` is the latched alarm (raised / acknowledged) and
    the fusion's own test is ``alarm_test``; ``event``: the alarm's change at this step;
    ``thermal``: the temperature model's keys (`ThermalBook.observe`; its ``alarm_test`` is the
    normalised test when that is the alarm's basis)."""
    d = state.to_dict()
    keys = ("n_crossings", "n_used", "f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "baseline_f1_hz",
            "change_pct", "alarm", "valid", "reason", "method")
    main = {k: d.pop(k) for k in keys}
    bridge_id = d.pop("bridge_id")
    for k in ("f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "baseline_f1_hz", "change_pct"):
        main[k] = math.nan if main[k] is None else float(main[k])
    extra = {k: (math.nan if v is None else v) for k, v in d.items()}
    if alarm_state:
        extra.update(alarm_state=alarm_state, alarm_test=bool(main["alarm"]))
        main["alarm"] = alarm_state in LATCHED
    if event is not None:
        extra.update(alarm_event_from=event["from"], alarm_event_to=event["to"],
                     alarm_event_cause=event["cause"])
    extra.update(temperature_c=float(temperature[0]), temperature_source=temperature[1])
    extra.update(thermal or {})
    level = 0 if main["valid"] and not main["alarm"] else (2 if main["alarm"] else 1)
    return BridgeState(bridge_id=bridge_id, **main, level=level, hardware_id="cp_estimator", extra=extra)


class BridgeMonitor:
    """Crossing reports and fused per-bridge states, with the state persisted across restarts.

    `process(segment)` = `analyse_crossing` + `fuse`. `state_path` (optional) is a JSON file
    holding the fusion, the alarms, the latest temperatures and the per-bridge f_cp baselines;
    it is read at start when it exists and rewritten (write to a temporary file, then rename)
    after every crossing and operator command.
    """

    def __init__(self, pipeline: PipelineConfig, fusion: FusionConfig, bridge_lengths_m: dict,
                 wheelbase_m: float, baseline_crossings: int, state_path: str = "",
                 vehicles: Optional[VehicleRegistry] = None, per_bridge: Optional[dict] = None,
                 alarm: AlarmConfig = AlarmConfig(), temperature: Optional[CrossingTemperature] = None,
                 calibration: DriveCalibrationConfig = DriveCalibrationConfig(),
                 thermal: ThermalConfig = ThermalConfig()):
        """per_bridge: bridge id -> (PipelineConfig, FusionConfig) of that bridge
        (bridge_settings.settings_for); a bridge not in it gets (pipeline, fusion)."""
        self.pipeline, self.fusion_config = pipeline, fusion
        self.vehicles = vehicles
        self.per_bridge = dict(per_bridge or {})
        self._warned: set = set()
        self.lengths = dict(bridge_lengths_m)
        self.wheelbase_m = float(wheelbase_m)
        self.baseline = BaselineTracker(baseline_crossings)
        self.fusion = FleetFusion(fusion, lengths_m=self.lengths, configs=self._fusion_configs())
        self.alarms = AlarmBook(alarm, fusion.min_change_pct, fusion.alarm_direction)
        self.temperature = temperature or CrossingTemperature()
        self.temperatures: dict = {}    # bridge id -> [deg C, source] of its latest crossing with one
        self.thermal = ThermalBook(thermal)
        self.thermal_keys: dict = {}    # bridge id -> the temperature model's state keys
        self.events: List[dict] = []    # the alarm events of the last fuse / command
        # per vehicle, its drive's self-calibration; the line to log when its state changed
        # at the last analyse (not in the state file: a restart starts a new drive)
        self.calibration = FleetCalibration(calibration)
        self.calibration_log: List[str] = []
        self.state_path = state_path
        self.restored = False
        if state_path and os.path.exists(state_path):
            self._load(state_path)

    @classmethod
    def from_config(cls, config, state_path: str = "") -> "BridgeMonitor":
        """From an estimator_config.EstimatorConfig (its per-bridge settings included)."""
        return cls(config.pipeline, config.fusion, config.segmenter.bridge_lengths_m,
                   config.segmenter.wheelbase_m, config.baseline_crossings, state_path,
                   config.vehicles, getattr(config, "per_bridge", None), config.alarm,
                   CrossingTemperature(config.temperature, config.temperature_series),
                   getattr(config, "calibration", DriveCalibrationConfig()),
                   getattr(config, "thermal", ThermalConfig()))

    def _fusion_configs(self) -> dict:
        return {k: f for k, (_, f) in self.per_bridge.items()}

    def settings(self, bridge_id: str) -> tuple:
        """(PipelineConfig, FusionConfig) of a bridge."""
        return self.per_bridge.get(bridge_id, (self.pipeline, self.fusion_config))

    # ---- per crossing ------------------------------------------------------------------------
    def analyse(self, segment: CrossingSegment) -> CrossingOutcome:
        if segment.bridge_id not in self.lengths and segment.bridge_id not in self._warned:
            # the segmenter reports its crossings as 'unknown bridge id' (no crash); say it once
            self._warned.add(segment.bridge_id)
            warn_unknown(segment.bridge_id, self.lengths)
        pipeline, fusion = self.settings(segment.bridge_id)
        vehicle = self.vehicles.of(segment.vehicle_id) if self.vehicles is not None else None
        # the self-calibration sees the road before this crossing first (crossing/drive_calibration.py)
        nominal = vehicle or VehicleParams(segment.vehicle_id, DEFAULTS, self.wheelbase_m, (pipeline.vehicle,))
        cal = self.calibration.update(segment, rigid_body_of(nominal))
        self.calibration_log = [cal.log_line(segment.vehicle_id)] if cal.changed else []
        if cal.vehicle is not None:
            vehicle = two_axle_params(segment.vehicle_id, cal.vehicle, nominal.source)
        # a registry entry the self-calibration has not confirmed yet is a starting point: its
        # masses are only assumed until then (docs/self_calibration.md, 'Before the calibration')
        outcome = analyse_crossing(segment, pipeline, fusion, self.wheelbase_m,
                                   self.lengths.get(segment.bridge_id, 15.0), vehicle, cal.theta,
                                   masses_assumed=True if cal.state == NOMINAL else None,
                                   cp_assumed={NOMINAL: True, CALIBRATED: False}.get(cal.state))
        outcome.report.extra.update(cal.report_keys())
        self.baseline.update(outcome.report)
        value, source = self.temperature.of_crossing(segment.vehicle_id, segment.bridge_id,
                                                     float(segment.t_enter_s), float(segment.t_exit_s))
        outcome.report.extra.update(temperature_c=value, temperature_source=source)
        return outcome

    def fuse(self, evidence: CrossingEvidence, temperature_c: float = math.nan,
             temperature_source: str = NO_TEMPERATURE) -> BridgeState:
        """The bridge's state after this crossing's evidence (and its report's temperature);
        `events`: the alarm's change at this crossing, if any."""
        fused = self.fusion.add(evidence)
        bridge_id = fused.bridge_id
        if temperature_c is not None and math.isfinite(temperature_c):
            self.temperatures[bridge_id] = [float(temperature_c), temperature_source]
        # the alarm tests the temperature-normalised change once the bridge has a model of f1(T)
        tested, self.thermal_keys[bridge_id] = self.thermal.observe(
            bridge_id, fused.to_dict(), temperature_c, self.alarms.alarm(bridge_id).latched, self.settings(bridge_id)[1],
            float(evidence.t_exit_s))
        self.events = self.alarms.observe(bridge_id, tested, float(evidence.t_exit_s))
        state = self._state(fused)
        if self.state_path:
            self._save(self.state_path)
        return state

    def command(self, bridge_id: str, action: str, t: float) -> dict:
        """An operator's action on a bridge's alarm at time t: its event (also in `events`);
        ValueError in one line (nothing changed) for one the alarm does not allow."""
        event = self.alarms.command(bridge_id, action, t)
        self.events = [event]
        if self.state_path:
            self._save(self.state_path)
        return event

    def process(self, segment: CrossingSegment):
        """(CrossingOutcome, the fused BridgeState of the crossing's bridge)."""
        outcome = self.analyse(segment)
        extra = outcome.report.extra
        return outcome, self.fuse(outcome.evidence, extra["temperature_c"], extra["temperature_source"])

    def _state(self, fused) -> BridgeState:
        bridge_id = fused.bridge_id
        event = next((e for e in self.events if e["bridge_id"] == bridge_id), None)
        alarm = self.alarms.bridges.get(bridge_id)
        return bridge_state_of(fused, alarm.state if alarm else "normal", event,
                               tuple(self.temperatures.get(bridge_id, (math.nan, NO_TEMPERATURE))),
                               self.thermal_keys.get(bridge_id))

    def states(self) -> List[BridgeState]:
        """The latest fused state of every bridge seen (the /cp/bridge_state message); a bridge
        whose alarm changed at the last fuse / command carries that event's keys."""
        return [self._state(s) for s in self.fusion.states().values() if s is not None]

    # ---- persistence -------------------------------------------------------------------------
    def _save(self, path: str) -> None:
        data = {"version": STATE_VERSION, "fusion": self.fusion.to_dict(),
                "f_cp_baselines": self.baseline._values, "alarms": self.alarms.to_dict(),
                "temperatures": self.temperatures, "thermal": self.thermal.to_dict()}
        tmp = f"{path}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, allow_nan=True)
        os.replace(tmp, path)

    def _load(self, path: str) -> None:
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            if data.get("version") != STATE_VERSION:
                raise ValueError(f"version {data.get('version')!r}, expected {STATE_VERSION}")
            self.fusion = FleetFusion.from_dict(data["fusion"], self.fusion_config, self._fusion_configs())
            self.fusion.lengths_m.update(self.lengths)
            self.baseline._values = {k: list(v) for k, v in data.get("f_cp_baselines", {}).items()}
            # files of before the alarm's life cycle: every alarm starts normal (the next
            # crossing whose test fires raises it)
            self.alarms.load(data.get("alarms", {}))
            self.temperatures = {k: list(v) for k, v in data.get("temperatures", {}).items()}
            self.thermal.load(data.get("thermal", {}),
                              {k: self.settings(k)[1].window_crossings for k in data.get("thermal", {})})
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"state file {path!r} cannot be restored: {exc}") from None
        self.restored = True


def jsonable(value):
    """A report value as JSON has it: NaN/Inf as null, numpy scalars as Python ones."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return jsonable(value.item())
    return value


def state_json(state: BridgeState) -> dict:
    """The JSON-lines record of a bridge state (NaN as null), "kind": "bridge_state"."""
    return {"kind": "bridge_state", **{k: jsonable(v) for k, v in state.to_dict().items()}}


def event_json(event: dict) -> dict:
    """The JSON-lines record of an alarm event (alarm.py; NaN as null), "kind": "alarm_event"."""
    return {**{k: jsonable(v) for k, v in event.items() if k != "evidence"},
            "evidence": {k: jsonable(v) for k, v in event["evidence"].items()}}
