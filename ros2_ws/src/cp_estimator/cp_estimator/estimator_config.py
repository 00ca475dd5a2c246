"""The estimator's parameters in one table, shared by the live node and bag replay.

Parameter names mirror the configuration dataclasses, so there is one source of truth:
``vehicle.*`` are the `QuarterCar` fields, ``derivative.*`` the `DerivativeConfig` fields,
``spectrum.*`` the `SpectrumConfig` fields, ``pipeline.*`` the scalar `PipelineConfig` fields,
``segmentation.*`` the `SegmenterConfig` fields, ``fusion.*`` the scalar `FusionConfig` fields
(the fused per-bridge estimate over crossings, its CI and the damage alarm; ``fusion.band_low_hz``
/ ``fusion.band_high_hz``, ``fusion.grid_step_hz`` and ``fusion.modal_grid_step_hz`` are 0 =
derived per bridge from the registry by fusion/bridge_settings.py, nonzero = the user's value for
every bridge), plus ``bridges.ids`` / ``bridges.lengths_m`` (or ``bridges.file``, the bridge
registry of registry/bridges.py; ``gnss.registry_file`` is its deprecated older name) and
``baseline_crossings`` (the per-crossing f_cp drift of the report), ``alarm.*`` the
`alarm.AlarmConfig` fields (the alarm's life cycle over the fusion's test: how it recovers) and
``temperature.*`` the `temperature.TemperatureConfig` fields (a weather series CSV, how old a
reading may be), ``calibration.*`` the `drive_calibration.DriveCalibrationConfig` fields (the
per-vehicle self-calibration of the CP coefficients), ``thermal.*`` the
`thermal_baseline.ThermalConfig` fields (the bridge's learned f1(T) the alarm tests the
temperature-normalised change against). `build_configs` gives each registered bridge its own (PipelineConfig,
FusionConfig): ``EstimatorConfig.per_bridge``.

The node declares every entry as a ROS parameter; replay reads the same params YAML
(``config/estimator.yaml``, ``estimator: ros__parameters: ...``) through `load_params_file`.
Both then call `build_configs`, so a value means the same thing in both.

``vehicles.file`` (`registry.vehicles`): per vehicle id its wheelbase, body and axles; the
``vehicle.*`` parameters are the defaults of every vehicle not in it.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Tuple

import yaml
from cp_msgs_py import topics
from cp_msgs_py.cli import read_yaml

from cp_estimator.crossing.cp_response import QuarterCar
from cp_estimator.crossing.drive_calibration import DriveCalibrationConfig
from cp_estimator.registry.bridges import Bridge, RegistryWarning, load_bridges
from cp_estimator.signal.derivatives import DerivativeConfig
from cp_estimator.fusion.alarm import AlarmConfig
from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.crossing.temperature import TemperatureConfig, TemperatureSeries, load_series
from cp_estimator.fusion.thermal_baseline import ThermalConfig
from cp_estimator.crossing.pipeline import PipelineConfig
from cp_estimator.crossing.segmentation import SegmenterConfig
from cp_estimator.registry.vehicles import VehicleRegistry, load_vehicles
from cp_estimator.signal.spectrum import SpectrumConfig

NODE_NAME = "estimator"

_SECTIONS = {
    "vehicle": QuarterCar,
    "derivative": DerivativeConfig,
    "spectrum": SpectrumConfig,
}
_PIPELINE_SCALARS = [f.name for f in dataclasses.fields(PipelineConfig) if f.name not in _SECTIONS]
# bridge lengths, clock offsets and the wheelbase have parameters of their own (below)
_SEGMENTATION_SCALARS = [f.name for f in dataclasses.fields(SegmenterConfig)
                         if f.name not in ("bridge_lengths_m", "clock_offsets_s", "wheelbase_m")]

# the scalar FusionConfig fields are parameters; band_hz is two (fusion.band_low_hz/high_hz);
# those that depend on f1 default to 0 = derived per bridge (fusion/bridge_settings.py)
_FUSION_SCALARS = [f.name for f in dataclasses.fields(FusionConfig)
                   if isinstance(getattr(FusionConfig(), f.name), (bool, int, float, str))]
_FUSION_DERIVED = ("grid_step_hz", "modal_grid_step_hz")

DEFAULT_BRIDGES = {"sim_bridge": 15.0}
# the simulator's bridge as the registry knows it: Table 1, f1 within 4-8 Hz (its 5.66 Hz ± ~30 %)
DEFAULT_REGISTRY = {"sim_bridge": Bridge("sim_bridge", 15.0, f1_band_hz=(4.0, 8.0))}

# Parameters of the live node only (replay ignores them when it reads the same YAML).
NODE_PARAMS = {
    # longer than a reliable writer's heartbeat period (Fast DDS: 3 s): a lost last message
    # is repaired only at the next heartbeat, and closing before it cut the last crossing short
    "idle_timeout_s": (5.0, "wall seconds without any message after which an open crossing is closed"),
    "report_jsonl": ("", "if set, append every crossing report and the bridge state after it as "
                         "JSON lines (\"kind\": \"crossing\" / \"bridge_state\") to this file"),
    "state_file": ("", "if set, the fused per-bridge state is written here after every crossing and "
                       "read back at start (a restarted estimator continues)"),
    "vehicles": ([""], "vehicle ids (namespaces without '/', '' = none) subscribed at start"),
    "discover_vehicles": (True, "also take every other vehicle namespace found in the graph"),
    "heap_reserve_mb": (64, "MB of heap touched at start and kept with freed memory between "
                            "crossings (glibc), so a crossing's analysis does not page-fault; "
                            "0 = glibc's defaults (see cp_estimator/nodes/resident_heap.py)"),
}
DEFAULT_BASELINE_CROSSINGS = 3

_DESCRIPTIONS = {
    "vehicle.body_mass_kg": "Mv, vehicle body mass, kg (summed form only)",
    "vehicle.axle_mass_kg": "Mw, axle/wheel mass, kg",
    "vehicle.suspension_stiffness_n_per_m": "kV, suspension stiffness, N/m",
    "vehicle.suspension_damping_n_s_per_m": "cV, suspension damping, N s/m",
    "vehicle.tyre_stiffness_n_per_m": "kT, tyre stiffness, N/m",
    "derivative.cutoff_hz": "band limit of the derivatives, Hz (noise grows as (2 pi f)^2)",
    "spectrum.band_low_hz": "lowest frequency searched for the bridge peak, Hz",
    "spectrum.band_high_hz": "highest frequency searched for the bridge peak, Hz",
    "spectrum.background_excludes_hz": "the peak-to-median rule's median leaves out the lines this close to the "
                                        "peak, Hz; 0 = the whole band (the fusion's pooled rule uses v/L)",
    "pipeline.formula": "CP formula: eq5 (quarter car), summed, eq6 (sprung mass)",
    "bridges.ids": "bridge ids (header.frame_id of /vehicle/position)",
    "bridges.lengths_m": "bridge lengths in m, one per id",
    "bridges.file": "bridge registry YAML: id -> {span_m, optional entry/exit [lat, lon], design_f1_hz, "
                    "f1_band_hz, deck_depth_m} (overrides ids/lengths_m; docs/bridge_network.md)",
    "baseline_crossings": "valid crossings averaged into each bridge's baseline f_cp",
    "vehicle.wheelbase_m": "front-to-rear axle distance, m (two-axle crossings end at x = L + wheelbase)",
    "segmentation.sample_rate_hz": "analysis grid rate, Hz; 0 = the slowest IMU stream's median rate",
    "segmentation.max_gap_s": "longest gap (time without an IMU sample) bridged by interpolation, s",
    "segmentation.max_gap_periods": "... or this many of the stream's periods, if longer (one lost sample at any rate)",
    "segmentation.max_missing_fraction": "share of an IMU stream's samples that may be lost (bridged)",
    "segmentation.gravity_window_s": "time before the entry over which each IMU's gravity direction is estimated, s",
    "clock.streams": "IMUs with a clock offset: stream name (axle) or vehicle_id/stream",
    "clock.offsets_s": "per entry of clock.streams: how far that IMU's clock is behind the position clock, s",
    "fusion.band_low_hz": "band of every bridge's f1, low edge, Hz (the fused estimate is searched there); "
                          "0 = per bridge from the registry",
    "fusion.band_high_hz": "band of every bridge's f1, high edge, Hz; 0 = per bridge from the registry",
    "fusion.grid_step_hz": "spectrum-method grid step, Hz; 0 = per bridge (band low / 300)",
    "fusion.modal_grid_step_hz": "modal-fit candidate step, Hz; 0 = per bridge (0.5 % of the lowest candidate)",
    "fusion.baseline_crossings": "used crossings that make each bridge's baseline f1 (the reference state)",
    "fusion.window_crossings": "used crossings pooled for the current fused f1 (it follows a change within this)",
    "fusion.min_used": "fewer used crossings than this: no fused estimate yet",
    "fusion.n_bootstrap": "bootstrap replicates over crossings for the CI",
    "fusion.ci_level": "coverage of the fused f1's interval",
    "fusion.systematic_pct": "left-over bias (1 sigma, % of f1) added to the CI",
    "fusion.z_alarm": "change test: alarm when the change exceeds z_alarm x its standard error ...",
    "fusion.min_change_pct": "... and this many % of the baseline",
    "fusion.alarm_direction": "decrease (damage lowers f1: one-sided test) or both",
    "fusion.tau_error_term": "project what the error of the estimated axle delay leaves of the road (the "
                             "front CP's derivative, delayed) out of the two-axle fit (docs/traffic_speeds.md)",
    "fusion.cp_error_bound": "a vehicle whose CP parameters are only assumed (defaults, or not calibrated yet): "
                             "a fused f1 that moves by more than max_ci_halfwidth_pct when each CP may be off "
                             "by this fraction of its Mw/kT term is refused (an axle hop; "
                             "docs/vehicle_frequency.md); 0: no check",
    "fusion.cp_error_terms": "project each axle's snap (a CP of wrong parameters: the axle hop) out of the "
                             "two-axle mode-1 fit; for vehicles that never calibrate on wide-band bridges "
                             "(docs/vehicle_frequency.md)",
    "vehicles.file": "vehicle registry YAML: per vehicle id (namespace) wheelbase, body and axles "
                     "(docs/vehicles.md); vehicles not in it use vehicle.*",
    "gnss.registry_file": "deprecated: use bridges.file (the same registry; entry/exit for vehicle/fix)",
    "alarm.recovery_crossings": "a raised (or acknowledged) alarm returns to normal after this many "
                                "consecutive used crossings inside the recovery band",
    "alarm.recovery_fraction": "recovery band: the drop below this fraction of fusion.min_change_pct ...",
    "alarm.recovery_z": "... and the change's z below this (hysteresis: the test fires at fusion.z_alarm)",
    "temperature.file": "weather series CSV (time ISO-8601 or unix s, temperature_c[, bridge_id]) for "
                        "crossings without vehicle/temperature readings; '' = none",
    "calibration.enabled": "self-calibrate each two-axle vehicle's CP coefficients from the road before "
                           "each crossing (docs/self_calibration.md); false = registry/default parameters",
    "calibration.new_drive_gap_s": "IMU silence (s) after which a vehicle's calibration starts over (a stop: "
                                   "the payload may have changed)",
    "calibration.min_road_s": "road (s, usable) before the calibrated coefficients are used, besides the "
                              "identification's own tests",
    "calibration.max_relative_sigma": "identified when sigma/|value| of alpha_F, beta_FF, alpha_R, beta_RR "
                                      "are all below this",
    "calibration.min_sensitivity": "identified when the weakest combination moves the residual by at least "
                                   "this fraction of the axle acceleration (a symmetric vehicle: 0)",
    "calibration.min_blocks": "identified with at least this many 1 s blocks of road",
    "calibration.cp_formula": "the calibrated CP: eq5 (Eq. 5 per axle, tyre kT = Mw/alpha, body from the "
                              "coefficients) or summed (the coefficients' own summed form, noisier)",
    "temperature.max_age_s": "how far (s) from a crossing a temperature reading or the series' end may "
                             "be and still stand for it",
    "thermal.enable": "learn f1 against the air temperature per bridge and alarm on the "
                      "temperature-normalised change once learned (false: the raw change always)",
    "thermal.min_crossings": "fused states with a temperature before the model replaces the raw test",
    "thermal.slope_above_pct_per_c": "prior f1 slope above 0 C, % of f1 per C (Z24: about -0.15)",
    "thermal.slope_above_sigma_pct_per_c": "its prior sigma (the data fit the slope where they reach)",
    "thermal.slope_below_pct_per_c": "prior f1 slope below 0 C, % per C (Z24: about -1, much stiffer frozen)",
    "thermal.slope_below_sigma_pct_per_c": "its prior sigma (used as it is until data below freezing exist)",
    "thermal.coverage_margin_c": "baseline_covers_temperature: within the temperatures learned +- this, C",
}


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str


def parameter_table() -> Tuple[ParamSpec, ...]:
    """Every estimator parameter with its default (the dataclass defaults)."""
    specs = []
    for section, cls in _SECTIONS.items():
        defaults = cls()
        for f in dataclasses.fields(cls):
            specs.append(_spec(f"{section}.{f.name}", getattr(defaults, f.name)))
    pipeline = PipelineConfig()
    for name in _PIPELINE_SCALARS:
        specs.append(_spec(f"pipeline.{name}", getattr(pipeline, name)))
    segmentation = SegmenterConfig()
    for name in _SEGMENTATION_SCALARS:
        specs.append(_spec(f"segmentation.{name}", getattr(segmentation, name)))
    specs.append(_spec("vehicle.wheelbase_m", segmentation.wheelbase_m))
    fusion = FusionConfig()
    specs.append(_spec("fusion.band_low_hz", 0.0))
    specs.append(_spec("fusion.band_high_hz", 0.0))
    for name in _FUSION_SCALARS:
        specs.append(_spec(f"fusion.{name}", 0.0 if name in _FUSION_DERIVED else getattr(fusion, name)))
    for section, cls in (("alarm", AlarmConfig), ("temperature", TemperatureConfig),
                         ("calibration", DriveCalibrationConfig), ("thermal", ThermalConfig)):
        for f in dataclasses.fields(cls):
            specs.append(_spec(f"{section}.{f.name}", getattr(cls(), f.name)))
    specs.append(_spec("clock.streams", [""]))
    specs.append(_spec("clock.offsets_s", [0.0]))
    specs.append(_spec("gnss.registry_file", ""))
    specs.append(_spec("bridges.ids", list(DEFAULT_BRIDGES)))
    specs.append(_spec("bridges.lengths_m", [float(v) for v in DEFAULT_BRIDGES.values()]))
    specs.append(_spec("bridges.file", ""))
    specs.append(_spec("baseline_crossings", DEFAULT_BASELINE_CROSSINGS))
    specs.append(_spec("vehicles.file", ""))
    return tuple(specs)


def _spec(name, default):
    return ParamSpec(name, default, _DESCRIPTIONS.get(name, name.split(".")[-1].replace("_", " ")))


@dataclass(frozen=True)
class EstimatorConfig:
    segmenter: SegmenterConfig
    pipeline: PipelineConfig
    baseline_crossings: int
    gnss_registry_file: str = ""
    # bridge id -> registry Bridge with entry/exit (vehicle/fix is used only with those)
    registry: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    fusion: FusionConfig = dataclasses.field(default_factory=FusionConfig)
    # vehicle id -> its wheelbase and per-axle parameters (vehicles.file; defaults = vehicle.*)
    vehicles: VehicleRegistry = dataclasses.field(default_factory=VehicleRegistry)
    # the whole bridge registry (id -> Bridge) and each bridge's (PipelineConfig, FusionConfig)
    bridges: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    per_bridge: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    alarm: AlarmConfig = dataclasses.field(default_factory=AlarmConfig)
    temperature: TemperatureConfig = dataclasses.field(default_factory=TemperatureConfig)
    temperature_series: TemperatureSeries | None = None   # temperature.file, loaded
    calibration: DriveCalibrationConfig = dataclasses.field(default_factory=DriveCalibrationConfig)
    thermal: ThermalConfig = dataclasses.field(default_factory=ThermalConfig)


def build_configs(values: Mapping[str, Any]) -> EstimatorConfig:
    """Configs from flat parameter values; unknown names and bad values raise ValueError."""
    table = {spec.name: spec for spec in parameter_table()}
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ValueError(f"unknown parameter '{unknown[0]}' (known: see `--help` or config/estimator.yaml)")
    merged = {name: values.get(name, spec.default) for name, spec in table.items()}
    for name, value in merged.items():
        _check_type(name, value, table[name].default)
    sections = {
        section: _build(section, cls, {f.name: _cast(merged[f"{section}.{f.name}"], getattr(cls(), f.name))
                                       for f in dataclasses.fields(cls)
                                       if f"{section}.{f.name}" in merged})
        for section, cls in _SECTIONS.items()
    }
    pipeline = _build("pipeline", PipelineConfig,
                      {n: _cast(merged[f"pipeline.{n}"], getattr(PipelineConfig(), n)) for n in _PIPELINE_SCALARS},
                      **sections)
    known = bridge_registry(merged["bridges.ids"], merged["bridges.lengths_m"], merged["bridges.file"])
    if merged["gnss.registry_file"]:
        warnings.warn("gnss.registry_file is deprecated: give the same registry as bridges.file",
                      RegistryWarning, stacklevel=2)
        known.update(load_bridges(merged["gnss.registry_file"], "gnss.registry_file"))
    from cp_estimator.crossing.gnss import sites
    registry = sites(known)
    if merged["gnss.registry_file"] and not registry:
        raise ValueError(f"gnss.registry_file={merged['gnss.registry_file']!r}: no bridge has entry and exit")
    bridges = {bridge_id: b.span_m for bridge_id, b in known.items()}
    segmenter = _build("segmentation", SegmenterConfig,
                       {n: _cast(merged[f"segmentation.{n}"], getattr(SegmenterConfig(), n))
                        for n in _SEGMENTATION_SCALARS}, bridge_lengths_m=bridges,
                       clock_offsets_s=clock_offsets(merged["clock.streams"], merged["clock.offsets_s"]),
                       wheelbase_m=float(merged["vehicle.wheelbase_m"]))
    _check_band(segmenter, pipeline)
    baseline = merged["baseline_crossings"]
    if not (isinstance(baseline, int) and baseline >= 1):
        raise ValueError(f"baseline_crossings={baseline!r}: must be an integer >= 1")
    fusion = _build("fusion", FusionConfig,
                    {n: _cast(merged[f"fusion.{n}"], getattr(FusionConfig(), n)) for n in _FUSION_SCALARS
                     if n not in _FUSION_DERIVED})
    overrides = {n: float(merged[f"fusion.{n}"]) for n in ("band_low_hz", "band_high_hz") + _FUSION_DERIVED}
    for name, value in overrides.items():
        if value < 0:
            raise ValueError(f"fusion.{name}={value!r}: must be >= 0 Hz (0 = per bridge from the registry)")
    from cp_estimator.fusion.bridge_settings import settings_for, with_overrides
    pipeline, fusion = _build("fusion", with_overrides, {}, pipeline=pipeline, fusion=fusion, overrides=overrides)
    per_bridge = {k: _build("fusion", settings_for, {}, bridge=b, pipeline=pipeline, fusion=fusion,
                            overrides=overrides) for k, b in known.items()}
    vehicles = load_vehicles(merged["vehicles.file"], pipeline.vehicle, segmenter.wheelbase_m)
    alarm = _build("alarm", AlarmConfig, {f.name: _cast(merged[f"alarm.{f.name}"], getattr(AlarmConfig(), f.name))
                                          for f in dataclasses.fields(AlarmConfig)})
    temperature = _build("temperature", TemperatureConfig,
                         {f.name: _cast(merged[f"temperature.{f.name}"], getattr(TemperatureConfig(), f.name))
                          for f in dataclasses.fields(TemperatureConfig)})
    series = load_series(temperature.file) if temperature.file else None
    calibration = _build("calibration", DriveCalibrationConfig,
                         {f.name: _cast(merged[f"calibration.{f.name}"], getattr(DriveCalibrationConfig(), f.name))
                          for f in dataclasses.fields(DriveCalibrationConfig)})
    thermal = _build("thermal", ThermalConfig, {f.name: _cast(merged[f"thermal.{f.name}"], getattr(ThermalConfig(), f.name))
                                                for f in dataclasses.fields(ThermalConfig)})
    return EstimatorConfig(segmenter, pipeline, baseline, merged["gnss.registry_file"], registry, fusion,
                           vehicles, known, per_bridge, alarm, temperature, series, calibration, thermal)


def clock_offsets(streams, offsets) -> Dict[str, float]:
    """{stream or vehicle_id/stream: offset s} from the parallel clock.* lists ('' = unused)."""
    if len(streams) != len(offsets):
        raise ValueError(f"clock.streams has {len(streams)} entries but clock.offsets_s has {len(offsets)}")
    out = {}
    for key, value in zip(streams, offsets):
        if key == "":
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ValueError(f"clock.offsets_s for {key!r}={value!r}: must be a number of seconds")
        out[str(key)] = float(value)
    return out


def _build(section, cls, fields, **other):
    """cls(**fields, **other); a ValueError names the parameter with its section prefix."""
    try:
        return cls(**fields, **other)
    except ValueError as exc:
        message = str(exc)
        name = message.split("=", 1)[0].strip()
        if name in fields and not message.startswith(f"{section}."):
            message = f"{section}.{message}"
        raise ValueError(message) from None


def _check_band(segmenter: SegmenterConfig, pipeline: PipelineConfig) -> None:
    """A given grid rate must resolve every frequency the pipeline searches (Nyquist). The
    discontinuity band follows the rate (clipped to 0.4 x the rate in the pipeline). With the
    rate from the data (0) the band is checked against the contract's 2 kHz here (a band no
    IMU resolves is a typo) and per crossing, against the data's rate, by the pipeline."""
    rate = segmenter.sample_rate_hz or topics.SAMPLE_RATE_HZ
    nyquist = 0.5 * rate
    for name, value in (("spectrum.band_high_hz", pipeline.spectrum.band_high_hz),
                        ("derivative.cutoff_hz", pipeline.derivative.cutoff_hz)):
        if not value < nyquist:
            raise ValueError(
                f"{name}={value!r}: must be below the Nyquist frequency {nyquist:g} Hz of "
                f"segmentation.sample_rate_hz={rate!r} (raise the sampling rate "
                f"or lower {name})")


def _check_type(name, value, default):
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, list):
        ok = isinstance(value, (list, tuple))
    else:
        ok = True
    if not ok:
        raise ValueError(f"{name}={value!r}: must be of type {type(default).__name__} (default {default!r})")


def _cast(value, default):
    return float(value) if isinstance(default, float) else value


def bridge_registry(ids, lengths, path="") -> Dict[str, Bridge]:
    """Bridge id -> registry Bridge: the registry file (registry/bridges.py) if given, else the
    ids/lengths parameters (spans only; the default sim_bridge keeps its Table-1 band)."""
    if path:
        return load_bridges(path, "bridges.file")
    return {k: DEFAULT_REGISTRY[k] if k in DEFAULT_REGISTRY and DEFAULT_REGISTRY[k].span_m == v else Bridge(k, v)
            for k, v in bridge_lengths(ids, lengths).items()}


def bridge_lengths(ids, lengths) -> Dict[str, float]:
    """Bridge id -> length in m, from the ids/lengths parameters."""
    if len(ids) != len(lengths):
        raise ValueError(f"bridges.ids has {len(ids)} entries but bridges.lengths_m has {len(lengths)}")
    out = {}
    for bridge_id, length in zip(ids, lengths):
        if not isinstance(length, (int, float)) or isinstance(length, bool) or not math.isfinite(length) \
                or length <= 0:
            raise ValueError(f"length of bridge '{bridge_id}'={length!r}: must be a positive number of metres")
        out[str(bridge_id)] = float(length)
    return out


def load_params_file(path: str, node_name: str = NODE_NAME) -> Dict[str, Any]:
    """Flat parameter values from a ROS 2 params YAML (``node: ros__parameters: {...}``)."""
    try:
        data = read_yaml(path)
    except ValueError as exc:
        raise ValueError(f"params file {path!r}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"params file {path!r}: expected '{node_name}: ros__parameters: ...'")
    section = None
    for key in (node_name, "/" + node_name, "/**"):
        if isinstance(data.get(key), dict) and "ros__parameters" in data[key]:
            section = data[key]["ros__parameters"]
            break
    if not isinstance(section, dict):
        raise ValueError(f"params file {path!r}: no '{node_name}: ros__parameters:' section")
    return _flatten(section)


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> Dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


YAML_HEADER = """\
# Parameters of `ros2 run cp_estimator estimator` and of `ros2 run cp_estimator replay`
# (--params-file); every value here is the default. Names mirror the configuration
# dataclasses (cp_estimator/estimator_config.py): vehicle = QuarterCar (paper Table 2),
# derivative = DerivativeConfig, spectrum = SpectrumConfig, pipeline = PipelineConfig,
# segmentation = SegmenterConfig, fusion = FusionConfig, alarm = AlarmConfig (the alarm's
# life cycle), temperature = TemperatureConfig, calibration = DriveCalibrationConfig
# (self-calibration of two-axle vehicles), thermal = ThermalConfig (f1 against the air
# temperature, the normalised alarm). Units are in the names.
#   ros2 run cp_estimator estimator --ros-args --params-file \\
#       $(ros2 pkg prefix cp_estimator)/share/cp_estimator/config/estimator.yaml
# Regenerate after changing a default: python -m cp_estimator.estimator_config > config/estimator.yaml
"""


def default_params_yaml() -> str:
    """The params YAML with every default, nested as ROS 2 expects (config/estimator.yaml)."""
    tree: Dict[str, Any] = {}
    entries = [(spec.name, spec.default) for spec in parameter_table()]
    entries += [(name, default) for name, (default, _) in NODE_PARAMS.items()]
    leaves = {name for name, _ in entries if "." not in name}
    for name, default in entries:
        node = tree
        *parents, leaf = name.split(".")
        if parents and parents[0] in leaves:
            # 'vehicles' (the ids) and 'vehicles.file': a dotted key, as ROS 2 reads it too
            parents, leaf = [], name
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = default
    return YAML_HEADER + yaml.safe_dump({NODE_NAME: {"ros__parameters": tree}}, sort_keys=False)


if __name__ == "__main__":
    print(default_params_yaml(), end="")
