"""Self-calibration in the product's path: per two-axle vehicle, one `calibration.DriveCalibration`
fed with the road each crossing's segment carries, and which CP coefficients the crossing uses.

    CrossingSegment.approach (both axles on the road before the entry, up to margin_s)
      → calibration.stretch_statistics (τ from wheelbase / the segment's speed, then fitted)
      → DriveCalibration.add                               (per vehicle, per drive)
      → 'calibrated': θ identified (calibration.combine)   → each axle's CP from θ (below)
        'nominal':    not (yet) identified                 → each axle's CP from the registry's
                                                             (or the default) parameters

How θ makes the CP (``cp_formula``). 'eq5' (default): Eq. 5 per axle with the registry's axle
mass, suspension and damping and the tyre kT_j = Mw_j / α_j; the body (M, a, J) from θ as
well (``calibration.physical_values``: the rigid body's tyre forces the modal fit uses). 'summed':
`rigid_body_cp.calibrated_cp` with θ itself, both body IMUs. Measured on the unequal truck
(docs/self_calibration.md): the summed form's body snap (β ≈ 6 α) carries the snap's f⁴ noise,
and its single-crossing residuals were never valid where Eq. 5's were; Eq. 5 gets the
suspension force from the relative motion (acceleration and jerk) instead.

The road before the entry is added BEFORE the crossing is analysed: a crossing that completes
the identification is the first one to use it. The run-out after the rear axle's exit is not
used: the segment is cut at that exit (waiting for it would delay every report).

A drive ends (``new_drive``: the payload may have changed) when the vehicle's IMU streams were
silent longer than ``new_drive_gap_s`` since its previous crossing (the segment's
``imu_silence_s``); a restarted estimator starts every vehicle on a new drive (the calibration
is not in the state file). A symmetric vehicle (equal axles, CG midway, dynamic index 1) is not
identifiable (docs/self_calibration.md): it stays nominal with the calibration's reason.

`CalibrationStatus.report_keys` are the crossing report's ``calibration`` ('calibrated', or
'nominal (<reason>)'), ``calibration_road_s``, per coefficient ``cal_<name>`` /
``cal_<name>_sigma`` and the tyres kT_j = Mw_j / α_j (``cal_tyre_stiffness_front_n_per_m`` ...,
with the registry's axle masses; NaN while nominal). `fusion.monitor.BridgeMonitor` holds one
`FleetCalibration` and logs `CalibrationStatus.log_line` when a vehicle's state changes.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from cp_estimator.crossing.calibration import (COEFFICIENTS, Calibration, CalibrationConfig, DriveCalibration,
                                               physical_values, stretch_statistics)
from cp_estimator.crossing.rigid_body_cp import TwoAxleVehicle
from cp_estimator.crossing.segmentation import ALL_STREAMS, CrossingSegment

CALIBRATED, NOMINAL, OFF = "calibrated", "nominal", "off"
# report key suffixes of the coefficients (COEFFICIENTS order)
KEY_NAMES = ("alpha_front", "beta_front_front", "beta_front_rear", "alpha_rear", "beta_rear_front",
             "beta_rear_rear")
CP_FORMULAS = ("eq5", "summed")


@dataclass(frozen=True)
class DriveCalibrationConfig:
    """The ``calibration.*`` parameters.

    enabled: False = every crossing uses the nominal (registry / default) parameters.
    new_drive_gap_s: IMU silence (s) after which a vehicle's calibration starts over.
    min_road_s: road (s, usable after τ and the edges) before the calibrated θ may be used, on
        top of the identification's own tests (a guard against a lucky early fit).
    max_relative_sigma, min_sensitivity, min_blocks: `calibration.CalibrationConfig`'s (when
        the coefficients count as identified).
    cp_formula: how θ makes the CP (module docstring): 'eq5' or 'summed'.
    """

    enabled: bool = True
    new_drive_gap_s: float = 600.0
    min_road_s: float = 10.0
    max_relative_sigma: float = 0.05
    min_sensitivity: float = 0.003
    min_blocks: int = 8
    cp_formula: str = "eq5"

    def __post_init__(self) -> None:
        if self.cp_formula not in CP_FORMULAS:
            raise ValueError(f"calibration.cp_formula={self.cp_formula!r}: must be one of {', '.join(CP_FORMULAS)}")
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"enabled={self.enabled!r}: must be true or false")
        for name in ("new_drive_gap_s", "max_relative_sigma", "min_sensitivity"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"calibration.{name}={v!r}: must be a number > 0")
        if not (isinstance(self.min_road_s, (int, float)) and math.isfinite(self.min_road_s)
                and self.min_road_s >= 0):
            raise ValueError(f"calibration.min_road_s={self.min_road_s!r}: must be a number >= 0 s")
        self.calibration()   # its own checks (min_blocks)

    def calibration(self) -> CalibrationConfig:
        return CalibrationConfig(max_relative_sigma=float(self.max_relative_sigma),
                                 min_sensitivity=float(self.min_sensitivity), min_blocks=int(self.min_blocks))


@dataclass(frozen=True)
class CalibrationStatus:
    """What one crossing of one vehicle uses when calibrated: ``theta`` (COEFFICIENTS order;
    cp_formula 'summed') or ``vehicle`` (the calibrated rigid body; 'eq5'), both None when
    nominal; ``changed``: the state differs from the vehicle's previous crossing."""

    state: str
    reason: str
    road_s: float
    calibration: Optional[Calibration]
    theta: Optional[np.ndarray] = None
    changed: bool = False
    new_drive: bool = False
    vehicle: Optional[TwoAxleVehicle] = None
    tyre_stiffness: tuple = (math.nan, math.nan, math.nan, math.nan)   # kT_F, σ, kT_R, σ

    @property
    def calibrated(self) -> bool:
        return self.state == CALIBRATED

    def label(self) -> str:
        return self.state if not self.reason else f"{self.state} ({self.reason})"

    def report_keys(self) -> Dict[str, object]:
        out: Dict[str, object] = {"calibration": self.label(), "calibration_road_s": float(self.road_s)}
        cal = self.calibration
        for k, key in enumerate(KEY_NAMES):
            out[f"cal_{key}"] = float(cal.coefficients[k]) if self.calibrated else math.nan
            out[f"cal_{key}_sigma"] = float(cal.sigma[k]) if self.calibrated else math.nan
        for end, (kt, sigma) in zip(("front", "rear"), (self.tyre_stiffness[:2], self.tyre_stiffness[2:])):
            out[f"cal_tyre_stiffness_{end}_n_per_m"] = float(kt)
            out[f"cal_tyre_stiffness_{end}_n_per_m_sigma"] = float(sigma)
        return out

    def log_line(self, vehicle_id: str) -> str:
        who = vehicle_id or "(no namespace)"
        if not self.calibrated:
            return f"calibration of vehicle {who}: {self.label()}"
        cal = self.calibration
        rel = "  ".join(f"{key} {v:.4g} +/- {100 * s / abs(v):.1f} %"
                        for key, v, s in zip(("alpha_F", "alpha_R"), cal.coefficients[[0, 3]], cal.sigma[[0, 3]]))
        return f"calibration of vehicle {who}: calibrated from {self.road_s:.1f} s of road ({rel})"


@dataclass
class _Vehicle:
    drive: DriveCalibration
    state: str = ""
    crossings: int = 0


@dataclass
class FleetCalibration:
    """Per vehicle id, its drive's calibration (module docstring)."""

    config: DriveCalibrationConfig = field(default_factory=DriveCalibrationConfig)
    vehicles: Dict[str, _Vehicle] = field(default_factory=dict)

    def update(self, segment: CrossingSegment, nominal: Optional[TwoAxleVehicle]) -> CalibrationStatus:
        """Add this segment's approach to its vehicle's drive and say what its CP uses.

        nominal: the vehicle's rigid body as the registry (or the defaults) has it (None: one
        axle); its wheelbase sets τ, its axle masses turn α into kT."""
        cfg = self.config
        if not cfg.enabled:
            return CalibrationStatus(OFF, "calibration.enabled is false", 0.0, None)
        if nominal is None or not all(n in segment.window for n in ALL_STREAMS):
            return CalibrationStatus(OFF, "one axle: nothing to calibrate", 0.0, None)
        wheelbase_m = nominal.wheelbase_m
        v = self.vehicles.get(segment.vehicle_id)
        if v is None:
            v = self.vehicles[segment.vehicle_id] = _Vehicle(DriveCalibration(cfg.calibration()))
        silence = float(segment.stats.get("imu_silence_s", 0.0))
        new_drive = v.crossings > 0 and silence > cfg.new_drive_gap_s
        if new_drive:
            v.drive.new_drive()
        v.crossings += 1
        stretch = self._stretch(segment, wheelbase_m, v.drive.config)
        if stretch is not None:
            v.drive.add(stretch)
        cal = v.drive.coefficients()
        road = v.drive.road_s
        if cal.identified and road >= cfg.min_road_s:
            theta = np.array(cal.coefficients)
            mw = np.array([x.axle_mass_kg for x in nominal.axles])
            kt = mw / theta[[0, 3]]
            kt_sigma = kt * cal.sigma[[0, 3]] / theta[[0, 3]]
            status = CalibrationStatus(CALIBRATED, "", road, cal, theta if cfg.cp_formula == "summed" else None,
                                       vehicle=calibrated_vehicle(nominal, theta) if cfg.cp_formula == "eq5" else None,
                                       tyre_stiffness=(kt[0], kt_sigma[0], kt[1], kt_sigma[1]))
        else:
            why = cal.reason if not cal.identified else f"{road:.1f} s of road, need {cfg.min_road_s:g} s"
            if not cal.identified and "not identifiable" not in why:
                why = f"{road:.1f} s of road; {why}"
            status = CalibrationStatus(NOMINAL, why, road, cal)
        changed = status.state != v.state or new_drive
        v.state = status.state
        return dataclasses.replace(status, changed=changed, new_drive=new_drive)

    @staticmethod
    def _stretch(segment: CrossingSegment, wheelbase_m: float, config: CalibrationConfig):
        """The approach as a calibration Stretch (None: the segment has none, no speed, or a
        problem: e.g. joined mid-crossing, its 'approach' may be on the bridge)."""
        t = segment.approach_t_s
        if t.size < 16 or not segment.complete or not (math.isfinite(segment.speed_mps) and segment.speed_mps > 0):
            return None
        a = segment.approach
        fs = 1.0 / float(np.median(np.diff(t)))
        return stretch_statistics(t, a["axle"], a["body"], a["rear_axle"], a["rear_body"], fs,
                                  speed_mps=float(segment.speed_mps), wheelbase_m=float(wheelbase_m),
                                  config=config)


def calibrated_vehicle(nominal: TwoAxleVehicle, theta) -> TwoAxleVehicle:
    """The nominal rigid body with θ's tyres kT_j = Mw_j / α_j and θ's body (M, a, J; the
    nominal one where θ's is not physical: a outside the wheelbase, M or J not > 0). Axle
    masses, suspensions and dampers stay the registry's (θ does not determine them)."""
    mw = [x.axle_mass_kg for x in nominal.axles]
    l = nominal.wheelbase_m
    kf, kr, m, a, j, _ = physical_values(np.asarray(theta, dtype=float), np.asarray(mw), l)
    axles = tuple(dataclasses.replace(x, tyre_stiffness_n_per_m=float(k)) for x, k in zip(nominal.axles, (kf, kr)))
    if not (m > 0 and j > 0 and 0 < a < l):
        m, j, a = nominal.body_mass_kg, nominal.pitch_inertia_kg_m2, nominal.cg_behind_front_axle_m
    return TwoAxleVehicle(l, float(m), float(j), float(a), axles)
