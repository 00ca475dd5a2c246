"""The vehicle registry, ``vehicles.file``: per vehicle id its wheelbase, body and axles.

A vehicle id is the vehicle's ROS namespace without its leading '/' ('' for none: the
contract's v1 topics). docs/vehicles.md describes the format:

    truck1:
      wheelbase_m: 4.0
      body: {mass_kg: 15500, pitch_inertia_kg_m2: 51000, cg_behind_front_axle_m: 2.84}
      axles:
        - {axle_mass_kg: 700,  suspension_stiffness_n_per_m: 1.2e6,
           suspension_damping_n_s_per_m: 2.5e4, tyre_stiffness_n_per_m: 1.8e6}
        - {axle_mass_kg: 1400, suspension_stiffness_n_per_m: 3.0e6,
           suspension_damping_n_s_per_m: 5.0e4, tyre_stiffness_n_per_m: 4.5e6}

Two axles: the rigid body of `crossing.rigid_body_cp` (all body keys required, wheelbase_m
> 0); each axle's CP uses that axle's own values (`TwoAxleVehicle.quarter_car`). One axle: a
quarter car, ``body: {mass_kg}`` only, no wheelbase. `VehicleRegistry.of(vehicle_id)` gives
a vehicle's `VehicleParams`; a vehicle not in the file gets the defaults (today's
``vehicle.*`` parameters: one quarter car for every axle, ``vehicle.wheelbase_m``) with
``source`` 'defaults', which its crossing reports carry as ``vehicle_params``.

Errors are one line (ValueError) naming the file, the vehicle, the key and, for a bad value,
its range; unknown keys name the allowed ones. Numbers may be written 1.2e6 (PyYAML, a YAML
1.1 reader, would take that for a string; the registry reads it as the number it is).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Mapping, Optional, Tuple

from cp_msgs_py.cli import read_yaml

from cp_estimator.crossing.cp_response import QuarterCar
from cp_estimator.crossing.rigid_body_cp import AXLE_FIELDS, Axle, TwoAxleVehicle

VEHICLE_KEYS = ("wheelbase_m", "body", "axles")
BODY_KEYS = ("mass_kg", "pitch_inertia_kg_m2", "cg_behind_front_axle_m")
REGISTRY, DEFAULTS = "registry", "defaults"

# key -> (lowest, lowest allowed?, unit); no upper bound but the wheelbase's
_RANGES = {
    "mass_kg": (0.0, False, "kg"), "pitch_inertia_kg_m2": (0.0, False, "kg m^2"),
    "axle_mass_kg": (0.0, False, "kg"), "suspension_stiffness_n_per_m": (0.0, False, "N/m"),
    "suspension_damping_n_s_per_m": (0.0, True, "N s/m"), "tyre_stiffness_n_per_m": (0.0, False, "N/m"),
}
MAX_WHEELBASE_M = 50.0


@dataclass(frozen=True)
class VehicleParams:
    """What the estimator uses for one vehicle: per axle (front first) the pipeline's QuarterCar,
    the wheelbase (0: one axle), the rigid body of a two-axle registry entry (else None) and
    where it all came from ('registry' or 'defaults')."""

    vehicle_id: str
    source: str
    wheelbase_m: float
    axles: Tuple[QuarterCar, ...]
    body: Optional[TwoAxleVehicle] = None

    def axle(self, j: int) -> QuarterCar:
        """Axle j's quarter car (a one-axle entry's for every axle)."""
        return self.axles[min(j, len(self.axles) - 1)]


@dataclass(frozen=True)
class VehicleRegistry:
    """Vehicle id -> VehicleParams from ``vehicles.file``, and the defaults for the others."""

    defaults: QuarterCar = field(default_factory=QuarterCar)
    default_wheelbase_m: float = 4.0
    entries: Mapping[str, VehicleParams] = field(default_factory=dict)
    path: str = ""

    def of(self, vehicle_id: str) -> VehicleParams:
        entry = self.entries.get(vehicle_id)
        if entry is not None:
            return entry
        return VehicleParams(vehicle_id, DEFAULTS, float(self.default_wheelbase_m),
                             (self.defaults, self.defaults))

    def wheelbase_of(self, vehicle_id: str) -> float:
        """The segmenter's wheelbase for this vehicle (crossing.vehicles.Fleet's wheelbase_of)."""
        return self.of(vehicle_id).wheelbase_m


def load_vehicles(path: str, defaults: QuarterCar = QuarterCar(),
                  default_wheelbase_m: float = 4.0) -> VehicleRegistry:
    """The registry of ``vehicles.file`` (``path`` '' = none: every vehicle gets the defaults)."""
    if not path:
        return VehicleRegistry(defaults, default_wheelbase_m)
    where = f"vehicles.file={path!r}"
    try:
        data = read_yaml(path)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{where}: must map vehicle ids (namespaces without '/') to entries "
                         f"with {', '.join(VEHICLE_KEYS)} (see docs/vehicles.md)")
    entries: Dict[str, VehicleParams] = {}
    for vehicle_id, entry in data.items():
        vid = "" if vehicle_id is None else str(vehicle_id).lstrip("/")
        entries[vid] = _entry(f"{where}: vehicle {vid!r}", vid, entry)
    return VehicleRegistry(defaults, default_wheelbase_m, entries, path)


def two_axle_params(vehicle_id: str, rigid: TwoAxleVehicle, source: str = REGISTRY) -> VehicleParams:
    """The VehicleParams of a rigid two-axle body: each axle's quarter car and the body."""
    return VehicleParams(vehicle_id, source, rigid.wheelbase_m, (rigid.quarter_car(0), rigid.quarter_car(1)), rigid)


def rigid_body_of(params: VehicleParams) -> Optional[TwoAxleVehicle]:
    """A vehicle's rigid two-axle body: the registry's, or for the defaults two of its axles
    under their bodies (`TwoAxleVehicle.from_quarter_car`); None for one axle."""
    if params.body is not None or not params.wheelbase_m > 0:
        return params.body
    return TwoAxleVehicle.from_quarter_car(params.axle(0), params.wheelbase_m)


def vehicle_entry(vehicle_id: str, entry, where: str = "vehicle entry") -> VehicleParams:
    """One entry of ``vehicles.file`` (its mapping, as the YAML has it) as its VehicleParams,
    with the file's checks (the fleet trials hand the monitor one this way)."""
    return _entry(f"{where}: vehicle {vehicle_id!r}", vehicle_id, entry)


def _keys(where: str, value, allowed, required=()) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"{where}: must be a mapping with keys {', '.join(allowed)}")
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
    missing = [k for k in required if k not in value]
    if missing:
        raise ValueError(f"{where}: missing key {missing[0]!r} (needs {', '.join(required)})")
    return value


def _number(where: str, name: str, value, lo: float, lo_ok: bool, unit: str, hi: float = math.inf,
            hi_ok: bool = False) -> float:
    if isinstance(value, str):
        # YAML 1.1 (PyYAML) reads 1.2e6 as a string (it wants 1.2e+6): take what YAML 1.2 and
        # every reader of the file would call a number
        try:
            value = float(value.strip())
        except ValueError:
            pass
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and (value >= lo if lo_ok else value > lo) and (value <= hi if hi_ok else value < hi)
    if not ok:
        rng = f"{'[' if lo_ok else '('}{lo:g}, {hi:g}{']' if hi_ok else ')'}"
        raise ValueError(f"{where}: {name}={value!r}: must be a number in {rng} {unit}")
    return float(value)


def _entry(where: str, vehicle_id: str, entry) -> VehicleParams:
    entry = _keys(where, entry, VEHICLE_KEYS, required=("body", "axles"))
    axles_raw = entry["axles"]
    if not isinstance(axles_raw, list) or len(axles_raw) not in (1, 2):
        raise ValueError(f"{where}: axles={axles_raw!r}: must be a list of 1 or 2 axles (front first)")
    axles = []
    for j, raw in enumerate(axles_raw):
        at = f"{where}, axles[{j}]"
        raw = _keys(at, raw, AXLE_FIELDS, required=AXLE_FIELDS)
        axles.append(Axle(**{k: _number(at, k, raw[k], *_RANGES[k]) for k in AXLE_FIELDS}))
    two = len(axles) == 2
    body_at = f"{where}, body"
    body = _keys(body_at, entry["body"], BODY_KEYS if two else ("mass_kg",),
                 required=BODY_KEYS if two else ("mass_kg",))
    mass = _number(body_at, "mass_kg", body["mass_kg"], *_RANGES["mass_kg"])
    if not two:
        if entry.get("wheelbase_m", 0) not in (0, 0.0):
            raise ValueError(f"{where}: wheelbase_m={entry['wheelbase_m']!r}: must be 0 or absent "
                             "for one axle (give two axles for a two-axle vehicle)")
        qc = QuarterCar(body_mass_kg=mass, **{k: getattr(axles[0], k) for k in AXLE_FIELDS})
        return VehicleParams(vehicle_id, REGISTRY, 0.0, (qc,))
    if "wheelbase_m" not in entry:
        raise ValueError(f"{where}: missing key 'wheelbase_m' (two axles need it)")
    wheelbase = _number(where, "wheelbase_m", entry["wheelbase_m"], 0.0, False, "m", MAX_WHEELBASE_M, True)
    inertia = _number(body_at, "pitch_inertia_kg_m2", body["pitch_inertia_kg_m2"], *_RANGES["pitch_inertia_kg_m2"])
    cg = _number(body_at, "cg_behind_front_axle_m", body["cg_behind_front_axle_m"], 0.0, False,
                 f"m (between the axles: wheelbase_m={wheelbase:g})", wheelbase)
    return two_axle_params(vehicle_id, TwoAxleVehicle(wheelbase, mass, inertia, cg, tuple(axles)))
