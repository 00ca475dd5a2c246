"""Self-calibration in the product's path: per two-axle vehicle, one `calibration.DriveCalibration`
fed with the road each crossing's segment carries, and which CP coefficients the crossing uses.

    CrossingSegment.approach (both axles on the road before the entry, up to margin_s)
      → calibration.stretch_statistics (τ from wheelbase / the segment's speed, then fitted)
      → DriveCalibration.add                               (per vehicle, per drive)
      → 'calibrated': θ identified (calibration.combine)   → each axle's CP = calibrated_cp(θ)
        'nominal':    not (yet) identified                 → each axle's CP from the registry's
                                                             (or the default) parameters

The road before the entry is added BEFORE the crossing is analysed: a crossing that completes
the identification is the first one to use it. The run-out after the rear axle's exit is not
used: the segment is cut at that exit (waiting for it would delay every report).

A drive ends (``new_drive``: the payload may have changed) when the vehicle's IMU streams were
silent longer than ``new_drive_gap_s`` since its previous crossing (the segment's
``imu_silence_s``); a restarted estimator starts every vehicle on a new drive (the calibration
is not in the state file). A symmetric vehicle (equal axles, CG midway, dynamic index 1) is not
identifiable (docs/self_calibration.md): it stays nominal with the calibration's reason.

`CalibrationStatus.report_keys` are the crossing report's ``calibration`` ('calibrated', or
'nominal (<reason>)'), ``calibration_road_s`` and per coefficient ``cal_<name>`` /
``cal_<name>_sigma`` (NaN while nominal). `fusion.monitor.BridgeMonitor` holds one
`FleetCalibration` and logs `CalibrationStatus.log_line` when a vehicle's state changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from cp_estimator.crossing.calibration import (COEFFICIENTS, Calibration, CalibrationConfig, DriveCalibration,
                                               stretch_statistics)
from cp_estimator.crossing.segmentation import ALL_STREAMS, CrossingSegment

CALIBRATED, NOMINAL, OFF = "calibrated", "nominal", "off"
# report key suffixes of the coefficients (COEFFICIENTS order)
KEY_NAMES = ("alpha_front", "beta_front_front", "beta_front_rear", "alpha_rear", "beta_rear_front",
             "beta_rear_rear")


@dataclass(frozen=True)
class DriveCalibrationConfig:
    """The ``calibration.*`` parameters.

    enabled: False = every crossing uses the nominal (registry / default) parameters.
    new_drive_gap_s: IMU silence (s) after which a vehicle's calibration starts over.
    min_road_s: road (s, usable after τ and the edges) before the calibrated θ may be used, on
        top of the identification's own tests (a guard against a lucky early fit).
    max_relative_sigma, min_sensitivity, min_blocks: `calibration.CalibrationConfig`'s (when
        the coefficients count as identified).
    """

    enabled: bool = True
    new_drive_gap_s: float = 600.0
    min_road_s: float = 10.0
    max_relative_sigma: float = 0.05
    min_sensitivity: float = 0.003
    min_blocks: int = 8

    def __post_init__(self) -> None:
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
    """What one crossing of one vehicle uses: ``theta`` (COEFFICIENTS order) when calibrated,
    None when nominal; ``changed`` the state differs from the vehicle's previous crossing."""

    state: str
    reason: str
    road_s: float
    calibration: Optional[Calibration]
    theta: Optional[np.ndarray] = None
    changed: bool = False
    new_drive: bool = False

    def label(self) -> str:
        return self.state if not self.reason else f"{self.state} ({self.reason})"

    def report_keys(self) -> Dict[str, object]:
        out: Dict[str, object] = {"calibration": self.label(), "calibration_road_s": float(self.road_s)}
        cal = self.calibration
        ok = self.theta is not None and cal is not None
        for name, key in zip(COEFFICIENTS, KEY_NAMES):
            k = COEFFICIENTS.index(name)
            out[f"cal_{key}"] = float(cal.coefficients[k]) if ok else math.nan
            out[f"cal_{key}_sigma"] = float(cal.sigma[k]) if ok else math.nan
        return out

    def log_line(self, vehicle_id: str) -> str:
        who = vehicle_id or "(no namespace)"
        if self.theta is None:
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

    def update(self, segment: CrossingSegment, wheelbase_m: float) -> CalibrationStatus:
        """Add this segment's approach to its vehicle's drive and say what its CP uses."""
        cfg = self.config
        if not cfg.enabled:
            return CalibrationStatus(OFF, "calibration.enabled is false", 0.0, None)
        if not (wheelbase_m > 0 and all(n in segment.window for n in ALL_STREAMS)):
            return CalibrationStatus(OFF, "one axle: nothing to calibrate", 0.0, None)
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
            status = CalibrationStatus(CALIBRATED, "", road, cal, np.array(cal.coefficients))
        else:
            why = cal.reason if not cal.identified else f"{road:.1f} s of road, need {cfg.min_road_s:g} s"
            if not cal.identified and "not identifiable" not in why:
                why = f"{road:.1f} s of road; {why}"
            status = CalibrationStatus(NOMINAL, why, road, cal)
        changed = status.state != v.state or new_drive
        v.state = status.state
        return CalibrationStatus(status.state, status.reason, road, cal, status.theta, changed, new_drive)

    @staticmethod
    def _stretch(segment: CrossingSegment, wheelbase_m: float, config: CalibrationConfig):
        """The approach as a calibration Stretch (None: the segment has none, or no speed)."""
        t = segment.approach_t_s
        if t.size < 16 or not (math.isfinite(segment.speed_mps) and segment.speed_mps > 0):
            return None
        a = segment.approach
        fs = 1.0 / float(np.median(np.diff(t)))
        return stretch_statistics(t, a["axle"], a["body"], a["rear_axle"], a["rear_body"], fs,
                                  speed_mps=float(segment.speed_mps), wheelbase_m=float(wheelbase_m),
                                  config=config)
