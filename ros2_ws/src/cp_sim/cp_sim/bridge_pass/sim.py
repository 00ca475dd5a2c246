"""bridge_pass's science side as plain functions: parameters -> scenarios -> message plans.

``build_scenarios(cfg)`` makes the cp_sim.model.vbi Scenarios of a run (one per pass),
``simulate_pass(scenario)`` the arrays of one crossing (``pass_data`` of an already simulated
one), ``plan_streams(...)`` what each vehicle topic carries in that pass: message instants
(for pacing), stamps and values, after the sensor imperfections of cp_sim.model.sensor_model;
``sent_columns`` the values as the messages carry them (gravity included) and
``next_pass_start_ns`` where the next pass starts on the run's clock. ``weather_enable``: pass k
at the air temperature of its moment (``pass_weather``: cp_sim.model.weather), the bridge's E
scaled to it and a ``temperature`` stream (vehicle/temperature) in its plan. No rclpy: the node only
packs and publishes; cp_sim.study.fleet_trials feeds the same plans to the estimator in process.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cp_msgs_py import topics
from cp_sim.model import sensor_model
from cp_sim.bridge_pass.config import IMU_STREAMS, ConfigError, per_imu

# rng streams of one pass: np.random.default_rng([realism_seed, purpose, pass, stream])
_RNG_WANDER, _RNG_BIAS, _RNG_STAMPS, _RNG_DROPS, _RNG_FIX = 1, 2, 3, 4, 5


def _rng(cfg, purpose, k=0, stream=0):
    return np.random.default_rng([cfg['realism_seed'], purpose, k, stream])


@dataclass
class PassData:
    """What the node needs from one simulated crossing (plain numpy / floats)."""

    t_s: np.ndarray          # (n,) s from the start of the pass, step 1/fs
    x_m: np.ndarray          # (n,) front axle past the entry joint, m
    acc_mps2: dict           # stream -> (n,) measured acceleration, gravity excluded
    noise_var: dict          # stream -> noise variance (m/s^2)^2 or None
    frequencies_hz: list
    rear_x_m: np.ndarray | None = None


@dataclass
class Stream:
    """The messages of one vehicle topic in one pass."""

    key: str                 # 'body', 'axle', 'rear_body', 'rear_axle', 'position', 'fix', 'temperature'
    kind: str                # 'z' (dynamic z), 'xyz' (vector as sent), 'position', 'fix', 'temperature'
    t_s: np.ndarray          # true sim instant of each message from the pass start (sorted)
    stamps_ns: list          # header stamps, int ns
    values: tuple            # lists of floats: (z,), (fx, fy, fz), (x,), (lat, lon) or (deg C,)
    noise_var: float | None = None
    n_dropped: int = 0
    info: dict = field(default_factory=dict)


def build_vehicle(cfg: dict):
    from cp_sim.model import vehicle as vm
    kw = dict(body_mass_kg=cfg['body_mass_kg'], axle_mass_kg=cfg['axle_mass_kg'],
              suspension_stiffness_n_per_m=cfg['suspension_stiffness_n_per_m'],
              suspension_damping_n_s_per_m=cfg['suspension_damping_n_s_per_m'],
              tyre_stiffness_n_per_m=cfg['tyre_stiffness_n_per_m'])
    model = cfg['vehicle_model']
    if model == 'quarter_car':
        return vm.QuarterCar(**kw)
    if model == 'sprung_mass':
        return vm.SprungMass(mass_kg=cfg['axle_mass_kg'],
                             stiffness_n_per_m=cfg['tyre_stiffness_n_per_m'])
    if not hasattr(vm, 'HalfCar'):
        raise ConfigError('vehicle_model=half_car: this build of cp_sim has no HalfCar model')
    kw['body_mass_kg'] = cfg['half_car_body_mass_kg'] or 2.0 * cfg['body_mass_kg']
    # the table's "0 = as the front" (-1 for the damping, where 0 is a value) is None here
    rear = {f'rear_{name}': (cfg[f'rear_{name}'] if cfg[f'rear_{name}'] != unset else None)
            for name, unset in (('axle_mass_kg', 0.0), ('suspension_stiffness_n_per_m', 0.0),
                                ('suspension_damping_n_s_per_m', -1.0),
                                ('tyre_stiffness_n_per_m', 0.0))}
    return vm.HalfCar(**kw, **rear, wheelbase_m=cfg['wheelbase_m'],
                      dynamic_index=cfg['pitch_dynamic_index'],
                      pitch_inertia_kg_m2=cfg['pitch_inertia_kg_m2'] or None,
                      front_axle_to_cg_m=cfg['front_axle_to_cg_m'] or None)


def lateral_offsets_m(cfg: dict) -> list:
    """Lateral track offset per pass (wheel-path wander), m; within the simulator's +-10 m."""
    sd, n = cfg['wheel_path_wander_m'], len(cfg['speeds'])
    if sd == 0:
        return [0.0] * n
    return [float(v) for v in np.clip(_rng(cfg, _RNG_WANDER).normal(0.0, sd, n), -10, 10)]


def position_biases_m(cfg: dict) -> list:
    """Per-pass bias of vehicle/position, m."""
    sd, n = cfg['position_error_m'], len(cfg['speeds'])
    if sd == 0:
        return [0.0] * n
    return [float(v) for v in _rng(cfg, _RNG_BIAS).normal(0.0, sd, n)]


def pass_weather(cfg: dict) -> list:
    """(day of year, air deg C) of every pass (weather_enable), else []."""
    if not cfg.get('weather_enable'):
        return []
    from cp_sim.model.weather import WeatherParams, air_temperature_c, crossing_days
    n, per_day = len(cfg['speeds']), cfg['crossings_per_day']
    days = crossing_days(-(-n // per_day), per_day, cfg['start_day_of_year'])[:n]
    return list(zip(days.tolist(), air_temperature_c(days, WeatherParams(seed=cfg['weather_seed'])).tolist()))


def weather_start_ns(cfg: dict, k: int) -> int:
    """stamp_origin 'weather': pass k's first stamp, the unix time of its moment in
    weather_year (on the sample grid; a day's passes are hours apart, so they never overlap)."""
    from datetime import datetime, timezone
    day = pass_weather(cfg)[k][0]
    origin_s = datetime(cfg['weather_year'], 1, 1, tzinfo=timezone.utc).timestamp()
    return int(round((origin_s + day * 86400.0) * topics.SAMPLE_RATE_HZ)) * topics.SAMPLE_PERIOD_NS


def build_scenarios(cfg: dict) -> list:
    """cp_sim.model.vbi Scenarios from validated parameters (raises ValueError on bad combos)."""
    from cp_sim.model.bridge_fe import BridgeParams
    from cp_sim.model.damage import Crack
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario
    from cp_sim.model.wheel import Wheel

    bridge = BridgeParams(length_m=cfg['bridge_length_m'], n_elements=cfg['bridge_n_elements'],
                          youngs_modulus_pa=cfg['bridge_youngs_modulus_pa'],
                          area_m2=cfg['bridge_area_m2'], inertia_m4=cfg['bridge_inertia_m4'],
                          density_kg_per_m3=cfg['bridge_density_kg_per_m3'],
                          damping_ratio=cfg['bridge_damping_ratio'],
                          section_depth_m=cfg['bridge_section_depth_m'])
    vehicle = build_vehicle(cfg)
    if cfg['roughness_class'] == 'smooth' and cfg['gd_n0_m3'] == 0:
        road = None
    else:
        road = RoadParams(roughness_class=cfg['roughness_class'],
                          gd_n0_m3=cfg['gd_n0_m3'] or None, seed=cfg['road_seed'])
    wheel = Wheel(model=cfg['wheel_model'], diameter_m=cfg['wheel_diameter_m'],
                  patch_length_m=cfg['patch_length_m'])
    offsets = lateral_offsets_m(cfg)
    if any(offsets):
        if 'road_lateral_offset_m' not in Scenario.__dataclass_fields__:
            raise ConfigError('wheel_path_wander_m: this build of cp_sim.model.vbi has no '
                              'road_lateral_offset_m')
    scenarios = []
    weather = pass_weather(cfg)
    from cp_sim.model.weather import bridge_at
    for k, (v, depth) in enumerate(zip(cfg['speeds'], cfg['crack_depth_per_pass'])):
        crack = (Crack(location_frac=cfg['crack_location'], depth_frac=depth)
                 if depth > 0 else None)
        extra = {'road_lateral_offset_m': offsets[k]} if offsets[k] else {}
        scenarios.append(Scenario(
            speed_mps=v, bridge=bridge_at(bridge, weather[k][1]) if weather else bridge, crack=crack, vehicle=vehicle, road=road, wheel=wheel,
            noise_ratio=cfg['noise_ratio'], noise_seed=cfg['noise_seed'] + k,
            fs_hz=topics.SAMPLE_RATE_HZ, approach_m=cfg['approach_m'],
            runout_m=cfg['runout_m'], n_modes=min(cfg['n_modes'], 2 * cfg['bridge_n_elements']),
            **extra))
    return scenarios


def bridge_frequencies_hz(scenario) -> list:
    """True natural frequencies of the (damaged) bridge, Hz."""
    from cp_sim.model.bridge_fe import natural_frequencies_hz
    return [float(f) for f in natural_frequencies_hz(scenario.bridge, scenario.crack,
                                                     n_modes=scenario.n_modes)]


def simulate_pass(scenario) -> PassData:
    """Run one crossing (`pass_data` of cp_sim.model.vbi.simulate)."""
    from cp_sim.model.vbi import simulate
    return pass_data(simulate(scenario))


def pass_data(c) -> PassData:
    """The PassData of one simulated cp_sim.model.vbi Crossing (``simulate``, or one of
    ``simulate_batch``'s); the only place that knows the Crossing's result fields."""
    ratio2 = c.scenario.noise_ratio ** 2
    fields = {'body': ('body_acc_meas_mps2', 'body_acc_mps2'),
              'axle': ('axle_acc_meas_mps2', 'axle_acc_mps2'),
              'rear_body': ('rear_body_acc_meas_mps2', 'rear_body_acc_mps2'),
              'rear_axle': ('rear_axle_acc_meas_mps2', 'rear_axle_acc_mps2')}
    acc, var = {}, {}
    for stream, (meas, true) in fields.items():
        m, t = getattr(c, meas, None), getattr(c, true, None)
        if m is None:
            continue
        acc[stream] = np.asarray(m)
        # cp_sim.model.noise: std = ratio * rms(true signal)
        var[stream] = float(ratio2 * np.mean(np.square(t))) if t is not None else None
    return PassData(t_s=np.asarray(c.t_s), x_m=np.asarray(c.x_m), acc_mps2=acc,
                    noise_var=var, frequencies_hz=[float(f) for f in c.frequencies_hz],
                    rear_x_m=getattr(c, 'rear_x_m', None))


def imu_specs(cfg: dict) -> dict:
    """stream -> sensor_model.ImuSpec from the per-IMU parameter lists."""
    cols = {name: per_imu(cfg, f'imu_{name}') for name in
            ('rate_hz', 'clock_offset_s', 'jitter_s', 'drop_probability', 'mount_pitch_deg')}
    return {s: sensor_model.ImuSpec(**{name: cols[name][s] for name in cols})
            for s in IMU_STREAMS}


def stamp_floor_s(cfg: dict) -> float:
    """Sim-clock origin shift so that no IMU clock offset makes a stamp negative, s."""
    return max(0.0, -min(cfg['imu_clock_offset_s']))


def next_pass_start_ns(cfg: dict, start_ns: int, n_samples: int) -> int:
    """Sim-clock stamp of the next pass's first sample: after this pass's n_samples,
    ``pass_gap_s`` later (on the sample grid)."""
    gap_ns = round(cfg['pass_gap_s'] * topics.SAMPLE_RATE_HZ) * topics.SAMPLE_PERIOD_NS
    return start_ns + n_samples * topics.SAMPLE_PERIOD_NS + gap_ns


def sent_columns(st: Stream) -> list:
    """The value columns of a stream as its messages carry them: an IMU's planned dynamic z
    ('z') plus g (REP-145 specific force: what imu.ImuCdrWriter.pack writes), a tilted
    IMU's vector ('xyz': gravity included already), a position or fix as planned."""
    cols = list(st.values)
    if st.kind == 'z':
        cols = [np.asarray(cols[0], dtype=np.float64) + topics.STANDARD_GRAVITY]
    return cols


def plan_streams(cfg: dict, data: PassData, k: int, start_ns: int,
                 position_bias_m: float = 0.0, lateral_offset_m: float = 0.0) -> list:
    """The messages of every vehicle topic of pass k, whose first sample is at start_ns."""
    fs = topics.SAMPLE_RATE_HZ
    n = data.t_s.size
    g = topics.STANDARD_GRAVITY
    specs = imu_specs(cfg)
    streams = []
    for idx, stream in enumerate(IMU_STREAMS):
        if stream not in data.acc_mps2:
            continue
        spec, acc = specs[stream], data.acc_mps2[stream]
        if spec.is_ideal(fs):   # the exact grid of the contract: k * SAMPLE_PERIOD_NS
            t = data.t_s
            st = [start_ns + i * topics.SAMPLE_PERIOD_NS for i in range(n)]
            streams.append(Stream(stream, 'z', t, st, (acc.tolist(),),
                                  data.noise_var[stream]))
            continue
        t = sensor_model.sample_times_s(n, fs, spec.rate_hz)
        z = sensor_model.resample(acc, fs, spec.rate_hz)
        stamps = sensor_model.stamps_ns(t, start_ns, spec.clock_offset_s, spec.jitter_s,
                                        _rng(cfg, _RNG_STAMPS, k, idx))
        keep = sensor_model.keep_mask(t.size, spec.drop_probability,
                                      _rng(cfg, _RNG_DROPS, k, idx))
        t, z, stamps = t[keep], z[keep], stamps[keep]
        if spec.mount_pitch_deg != 0:
            values, kind = tuple(a.tolist() for a in sensor_model.tilt(
                z, spec.mount_pitch_deg, g)), 'xyz'
        else:
            values, kind = (z.tolist(),), 'z'
        streams.append(Stream(stream, kind, t, stamps.tolist(), values,
                              data.noise_var[stream], int((~keep).sum()),
                              info={'rate_hz': spec.rate_hz}))
    if cfg['publish_position']:
        idx = np.arange(0, n, topics.POSITION_DECIMATION)
        streams.append(Stream('position', 'position', data.t_s[idx],
                              [start_ns + int(i) * topics.SAMPLE_PERIOD_NS for i in idx],
                              ((data.x_m[idx] + position_bias_m).tolist(),)))
    if cfg['fix_rate_hz'] > 0:
        lat0, lon0 = cfg['geo_anchor']
        t_fix, lat, lon = sensor_model.gnss_fixes(
            data.t_s, data.x_m, cfg['fix_rate_hz'], lat0, lon0, cfg['bridge_heading_deg'],
            cfg['fix_noise_m'], lateral_offset_m, _rng(cfg, _RNG_FIX, k))
        streams.append(Stream('fix', 'fix', t_fix,
                              [start_ns + int(round(t * 1e9)) for t in t_fix],
                              (lat.tolist(), lon.tolist())))
    weather = pass_weather(cfg)
    if weather:   # the thermometer: the pass's air temperature, over the whole pass
        t_th = np.arange(0.0, float(data.t_s[-1]) if n else 0.0, 1.0 / cfg['temperature_rate_hz'])
        streams.append(Stream('temperature', 'temperature', t_th,
                              [start_ns + int(round(t * 1e9)) for t in t_th],
                              ([weather[k][1]] * t_th.size,), info={'day': weather[k][0]}))
    return streams
