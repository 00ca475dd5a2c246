"""bridge_pass's parameters in one table: ROS parameters, ``--help`` text and config YAML.

Each :class:`Param` says its default, unit (in the description) and allowed range; the node
declares exactly these (read-only, with descriptors), `validate` turns the raw values into
one plain dict (``ConfigError`` with one line naming parameter, value and range otherwise),
`usage` is the ``--help`` text and `default_params_yaml` writes config/bridge_pass.yaml:

    python -m cp_sim.bridge_pass.config > ros2_ws/src/cp_sim/config/bridge_pass.yaml

No rclpy here (the descriptors import rcl_interfaces when asked for), so the table is
usable by tests and tools without a ROS context.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from cp_msgs_py import topics

NODE_NAME = 'bridge_pass'

#: the IMU streams, in the order of the per-stream sensor lists.
IMU_STREAMS = ('body', 'axle', 'rear_body', 'rear_axle')


class ConfigError(Exception):
    """A parameter is invalid; the message is the one line shown to the user."""


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str          # includes the unit
    lo: float | None = None   # numeric range (inclusive unless open_lo / open_hi)
    hi: float | None = None
    choices: tuple = ()
    open_lo: bool = False
    open_hi: bool = False
    sizes: tuple = ()         # list parameters: the allowed lengths (() = any)


_PER_IMU = '; per IMU: 1, 2 or 4 values'

# (comment lines of the section in the YAML, params)
SECTIONS = (
    (['identity and passes'], (
        Param('bridge_id', topics.DEFAULT_BRIDGE_ID, 'bridge id: /vehicle/position frame_id'),
        Param('speed_mps', 2.0, 'vehicle speed, m/s', 0.01, 100.0),
        Param('speeds_mps', [], 'one pass per speed, m/s (empty: n_passes at speed_mps)',
              0.01, 100.0),
        Param('n_passes', 1, 'number of passes at speed_mps (if speeds_mps is empty)', 1, 10000),
        Param('speed_range_mps', [], '[lo, hi]: n_passes at speeds drawn uniformly from it '
              '(realism_seed), m/s; empty = off', 0.01, 100.0, sizes=(0, 2)),
        Param('pass_gap_s', 1.0, 'sim time between passes, s (wall: gap / real_time_factor)',
              0.0, 3600.0),
        Param('approach_m', 10.0, 'run-in on the road before the bridge, m', 0.0, 1000.0),
        Param('runout_m', 5.0, 'run-out after the bridge, m', 0.0, 1000.0),
    )),
    (['route (docs/route.md): bridges in order, each with its own span, section, crack and',
      'speed, the road between them; bridge_n_elements, bridge_damping_ratio, approach_m',
      '(lead-in), runout_m (after the last), geo_anchor, bridge_heading_deg are its defaults'], (
        Param('route_file', '', "a route's YAML file ('' = the one bridge below)"),
        Param('registry_out', '', "write the route's bridge registry (YAML) to this path at "
              "start ('' = no)"),
    )),
    (["bridge: the paper's Table 1 (FE f1 = 5.659 Hz)"], (
        Param('bridge_length_m', 15.0, 'span, m', 0.0, 500.0, open_lo=True),
        Param('bridge_n_elements', 20, 'Euler-Bernoulli elements', 2, 2000),
        Param('bridge_youngs_modulus_pa', 35e9, "Young's modulus, Pa", 0.0, None, open_lo=True),
        Param('bridge_area_m2', 7.5, 'cross-section area, m^2', 0.0, None, open_lo=True),
        Param('bridge_inertia_m4', 0.352, 'second moment of area, m^4', 0.0, None,
              open_lo=True),
        Param('bridge_density_kg_per_m3', 2500.0, 'density, kg/m^3', 0.0, None, open_lo=True),
        Param('bridge_damping_ratio', 0.02, 'modal damping, fraction of critical', 0.0, 1.0,
              open_hi=True),
        Param('bridge_section_depth_m', 0.75, 'section depth (crack model), m', 0.0, None,
              open_lo=True),
        Param('n_modes', 10, 'bridge modes kept in the VBI model and published', 1, 4000),
    )),
    (['damage (Sinha et al. 2002 crack model); crack_depth 0 = intact'], (
        Param('crack_location', 0.5, 'crack location, fraction of span', 0.0, 1.0,
              open_lo=True, open_hi=True),
        Param('crack_depth', 0.0, 'crack depth, fraction of section depth (0 = intact)',
              0.0, 1.0, open_hi=True),
        Param('crack_depths', [], 'crack depth per pass, fraction of section depth (empty: '
              'crack_depth on every pass; else one value per pass)', 0.0, 1.0, open_hi=True),
    )),
    (["vehicle: the paper's Table 2 quarter car (1.887 Hz bounce, 11.35 Hz axle hop)",
      'half_car: two such axles under one body (bounce + pitch), wheelbase_m apart; the',
      'unprefixed axle values are the front axle, rear_* the rear (0 = as the front)'], (
        Param('vehicle_model', 'quarter_car', 'quarter_car; sprung_mass (axle IMU only: '
              'axle_mass_kg on the tyre); half_car (two axles, rear IMUs too)',
              choices=('quarter_car', 'sprung_mass', 'half_car')),
        Param('body_mass_kg', 8900.0, 'body mass Mv, kg (half_car: per axle, the body is 2 x '
              'this unless half_car_body_mass_kg)', 0.0, None, open_lo=True),
        Param('axle_mass_kg', 1100.0, 'axle/wheel mass Mw, kg (half_car: front axle)', 0.0, None,
              open_lo=True),
        Param('suspension_stiffness_n_per_m', 2e6, 'kv, N/m (half_car: front)', 0.0, None, open_lo=True),
        Param('suspension_damping_n_s_per_m', 4e4, 'cv, N s/m (half_car: front)', 0.0, None),
        Param('tyre_stiffness_n_per_m', 3.5e6, 'kT, N/m (half_car: front)', 0.0, None, open_lo=True),
        Param('wheelbase_m', 4.0, 'half_car: front to rear axle, m', 0.0, 50.0, open_lo=True),
        Param('pitch_dynamic_index', 1.0, 'half_car: pitch inertia J / (M a b) (1 = each end '
              'is a quarter car)', 0.0, 10.0, open_lo=True),
        Param('half_car_body_mass_kg', 0.0, 'half_car: the whole body mass M, kg (0 = 2 x '
              'body_mass_kg)', 0.0, None),
        Param('pitch_inertia_kg_m2', 0.0, 'half_car: body pitch inertia J about the CG, kg m^2 '
              '(0 = pitch_dynamic_index x M a b)', 0.0, None),
        Param('front_axle_to_cg_m', 0.0, 'half_car: front axle to CG a, m (0 = midway; must '
              'be < wheelbase_m)', 0.0, 50.0),
        Param('rear_axle_mass_kg', 0.0, 'half_car: rear axle mass, kg (0 = axle_mass_kg)',
              0.0, None),
        Param('rear_suspension_stiffness_n_per_m', 0.0, 'half_car: rear kv, N/m (0 = '
              'suspension_stiffness_n_per_m)', 0.0, None),
        Param('rear_suspension_damping_n_s_per_m', -1.0, 'half_car: rear cv, N s/m (-1 = '
              'suspension_damping_n_s_per_m)', -1.0, None),
        Param('rear_tyre_stiffness_n_per_m', 0.0, 'half_car: rear kT, N/m (0 = '
              'tyre_stiffness_n_per_m)', 0.0, None),
    )),
    (['road: ISO 8608 class A with Gd(n0) = 32e-6 m^3 as the paper states',
      '(cp_sim.model.road: a class letter means the upper bound of its ISO range)'], (
        Param('roughness_class', 'A', 'ISO 8608 class (A = 32e-6 m^3, as the paper)',
              choices=tuple('ABCDEFGH') + ('smooth',)),
        Param('gd_n0_m3', 0.0, 'Gd(n0) at n0 = 0.1 cycles/m, m^3; 0 = from roughness_class',
              0.0, 1.0),
        Param('road_seed', 0, 'road profile seed (same pavement on every pass)', 0, 2**31 - 1),
        Param('wheel_path_wander_m', 0.0, 'std of the lateral track per pass, m (the road is '
              'realised at that offset; 0 = the same track every pass)', 0.0, 2.0),
    )),
    (["wheel: the paper's 800 mm rigid disk"], (
        Param('wheel_model', 'disk', 'tyre-road contact: point, patch or disk (rigid disk)',
              choices=('point', 'patch', 'disk')),
        Param('wheel_diameter_m', 0.8, 'rigid-disk diameter, m', 0.05, 5.0),
        Param('patch_length_m', 0.2, 'contact-patch length (wheel_model patch), m', 0.0, 2.0,
              open_lo=True),
    )),
    (["measurement noise: the paper's 2 % (std = ratio x rms of each signal)"], (
        Param('noise_ratio', 0.02, 'noise std as a fraction of each signal rms', 0.0, 1.0),
        Param('noise_seed', 0, 'noise seed of pass 0 (pass k uses noise_seed + k)', 0,
              2**31 - 1),
    )),
    (['sensors as a real vehicle has them (all off by default: the ideal 2 kHz IMUs)',
      'per-IMU lists: 1 value for all, 2 for (body, axle) at front and rear alike, or 4 for',
      '(body, axle, rear_body, rear_axle)'], (
        Param('imu_rate_hz', [topics.SAMPLE_RATE_HZ], 'IMU sample rate, Hz (other than 2000: '
              'anti-aliased resampling of the simulated 2 kHz signal)' + _PER_IMU,
              10.0, 4000.0, sizes=(1, 2, 4)),
        Param('imu_clock_offset_s', [0.0], 'offset of the IMU clock (added to its stamps), s'
              + _PER_IMU, -10.0, 10.0, sizes=(1, 2, 4)),
        Param('imu_jitter_s', [0.0], 'std of the stamp jitter, s (stamps only: the sample '
              'is taken at the true time; stamps may then be out of order)' + _PER_IMU, 0.0, 0.01, sizes=(1, 2, 4)),
        Param('imu_drop_probability', [0.0], 'probability that a message is never published'
              + _PER_IMU, 0.0, 0.9, sizes=(1, 2, 4)),
        Param('imu_mount_pitch_deg', [0.0], 'pitch of the sensor mount, deg (non-zero: the '
              'whole specific-force vector in sensor axes, x = -sin, z = cos of it)'
              + _PER_IMU, -45.0, 45.0, sizes=(1, 2, 4)),
        Param('position_error_m', 0.0, 'std of a per-pass bias added to vehicle/position, m',
              0.0, 50.0),
        Param('publish_position', True, 'publish vehicle/position (false: GNSS fixes only, '
              'as a real vehicle)'),
        Param('fix_rate_hz', 0.0, 'GNSS fixes on vehicle/fix, Hz (0 = off, else 1-20)',
              0.0, 20.0),
        Param('fix_noise_m', 2.0, 'std of the horizontal GNSS error per fix and axis, m',
              0.0, 100.0),
        Param('geo_anchor', [53.3083, -6.2236], '[lat, lon] of the bridge entry joint, deg '
              '(WGS84)', -180.0, 180.0, sizes=(2,)),
        Param('bridge_heading_deg', 90.0, 'direction entry -> exit, deg clockwise from north',
              0.0, 360.0, open_hi=True),
        Param('realism_seed', 0, 'seed of the sensor imperfections, wander, position bias, '
              'fix noise and random speeds', 0, 2**31 - 1),
    )),
    (['transport'], (
        Param('real_time_factor', 1.0, '1 = real time, > 1 faster, 0 = as fast as lossless',
              0.0, 1000.0),
        Param('lossless_rate_factor', 4.0, 'x real time used when real_time_factor = 0',
              0.01, 1000.0),
        Param('batch_period_s', 0.005, 'publish the due samples every this many s', 0.001,
              0.1),
        Param('wait_for_subscribers_s', 10.0, 'how long to wait for subscribers, s', 0.0,
              86400.0),
        Param('min_subscribers', 1, 'subscribers needed on each vehicle topic published '
              '(IMUs, position, fix)', 1, 1000),
        Param('publish_without_subscribers', False, 'publish anyway when the wait times out'),
        Param('settle_s', 0.5, 'pause after subscribers matched (reader-side discovery), s',
              0.0, 60.0),
        Param('ack_timeout_s', 10.0, 'max wait for subscribers to acknowledge a pass, s',
              0.0, 3600.0),
        Param('stamp_origin', 'zero', 'stamps = origin + sim time: zero, wall (start of '
              'run), or weather (each pass at its moment of weather_year, unix time: needs '
              'weather_enable)', choices=('zero', 'wall', 'weather')),
    )),
    (['weather (docs/weather.md, cp_sim.model.weather): each pass at the air temperature of its',
      'moment in a simulated year, the bridge E by the bilinear law (knee at 0 C), the reading on',
      'vehicle/temperature'], (
        Param('weather_enable', False, 'vary the bridge with the air temperature of each pass '
              'and publish vehicle/temperature (sensor_msgs/Temperature)'),
        Param('weather_seed', 0, 'seed of the simulated year (its day-to-day anomalies)', 0,
              2**31 - 1),
        Param('start_day_of_year', 0.0, 'day of the first pass, days since 1 January 00:00',
              0.0, 366.0),
        Param('crossings_per_day', 2, 'passes per simulated day, 07:30 to 17:30 (pass k: day '
              'start_day_of_year + k // crossings_per_day)', 1, 1000),
        Param('temperature_rate_hz', 1.0, 'vehicle/temperature readings during a pass, Hz',
              0.01, 100.0),
        Param('weather_year', 2026, 'calendar year of stamp_origin weather (day 0 = 1 January '
              '00:00 UTC of it)', 1970, 2200),
    )),
)

PARAMS = tuple(p for _, params in SECTIONS for p in params)
BY_NAME = {p.name: p for p in PARAMS}


# --- checking values ---------------------------------------------------------------------

def fmt_range(p: Param) -> str:
    if p.choices:
        return 'one of ' + ', '.join(p.choices)
    if isinstance(p.default, bool):
        return 'true or false'
    if p.lo is None and p.hi is None:
        return 'any'
    lo = '-inf' if p.lo is None else f'{p.lo:.10g}'
    hi = 'inf' if p.hi is None else f'{p.hi:.10g}'
    return f"in {'(' if p.open_lo else '['}{lo}, {hi}{')' if p.open_hi else ']'}"


def _check_number(p: Param, v) -> None:
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(f'{p.name}={v!r}: must be a finite number {fmt_range(p)} '
                          f'({p.description})')
    bad = ((p.lo is not None and (v < p.lo or (p.open_lo and v == p.lo)))
           or (p.hi is not None and (v > p.hi or (p.open_hi and v == p.hi))))
    if bad:
        raise ConfigError(f'{p.name}={v!r}: must be {fmt_range(p)} ({p.description})')


def coerce(p: Param, value):
    """Value of type p.default from a ROS parameter value; ConfigError if impossible."""
    kind = type(p.default)
    try:
        if kind is bool:
            if not isinstance(value, bool):
                raise TypeError
            return value
        if kind is int:
            if isinstance(value, bool) or not float(value).is_integer():
                raise TypeError
            v = int(value)
        elif kind is float:
            if isinstance(value, (bool, str)):
                raise TypeError
            v = float(value)
        elif kind is str:
            if not isinstance(value, str):
                raise TypeError
            if p.choices and value not in p.choices:
                raise ConfigError(f'{p.name}={value!r}: must be {fmt_range(p)} '
                                  f'({p.description})')
            return value
        else:  # list of floats; an empty YAML list arrives as None (NOT_SET)
            if value is None:
                value = []
            if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
                raise TypeError
            v = [float(x) for x in value]
            if isinstance(value, (list, tuple)) and any(isinstance(x, bool) for x in value):
                raise TypeError
            if p.sizes and len(v) not in p.sizes:
                sizes = [str(s) for s in p.sizes]
                n = ', '.join(sizes[:-1]) + ' or ' + sizes[-1] if len(sizes) > 1 else sizes[0]
                raise ConfigError(f'{p.name}={v!r}: must have {n} value(s) ({p.description})')
            for x in v:
                _check_number(p, x)
            return v
    except (TypeError, ValueError):
        want = {bool: 'true or false', int: 'an integer', float: 'a number',
                str: 'a string', list: 'a list of numbers'}[kind]
        rng = '' if kind in (bool, str) and not p.choices else ' ' + fmt_range(p)
        raise ConfigError(f'{p.name}={value!r}: must be {want}{rng} '
                          f'({p.description})') from None
    _check_number(p, v)
    return v


def per_imu(cfg: dict, name: str) -> dict:
    """stream -> value of a per-IMU list (1, 2 or 4 values; see the table)."""
    v = cfg[name]
    if len(v) == 1:
        v = v * 4
    elif len(v) == 2:
        v = v * 2
    return dict(zip(IMU_STREAMS, v))


def validate(raw: dict) -> dict:
    """Plain config dict from raw parameter values (defaults for the missing ones).

    Adds ``speeds`` (one per pass, m/s) and ``crack_depth_per_pass``. Raises ConfigError."""
    unknown = sorted(set(raw) - set(BY_NAME) - {'use_sim_time'})
    if unknown:
        raise ConfigError(f'unknown parameter(s) {", ".join(unknown)}: see '
                          f'config/bridge_pass.yaml for the {len(PARAMS)} parameters')
    cfg = {p.name: coerce(p, raw.get(p.name, p.default)) for p in PARAMS}
    return _cross_checks(cfg)


def _cross_checks(cfg: dict) -> dict:
    fix = cfg['fix_rate_hz']
    if fix != 0 and not 1.0 <= fix <= 20.0:
        raise ConfigError(f'fix_rate_hz={fix!r}: must be 0 (off) or in [1, 20] '
                          f'({BY_NAME["fix_rate_hz"].description})')
    lat, lon = cfg['geo_anchor']
    if not -89.0 <= lat <= 89.0:
        raise ConfigError(f'geo_anchor={cfg["geo_anchor"]!r}: latitude {lat!r} must be in '
                          f'[-89, 89] ({BY_NAME["geo_anchor"].description})')
    if not cfg['publish_position'] and fix == 0:
        raise ConfigError('publish_position=False: needs fix_rate_hz in [1, 20] (else the '
                          'vehicle publishes no position at all)')
    rng = cfg['speed_range_mps']
    if rng and cfg['speeds_mps']:
        raise ConfigError(f'speed_range_mps={rng!r}: give either speeds_mps or '
                          'speed_range_mps, not both')
    if rng and rng[0] > rng[1]:
        raise ConfigError(f'speed_range_mps={rng!r}: must be [lo, hi] with lo <= hi, m/s')
    if cfg['speeds_mps']:
        speeds = list(cfg['speeds_mps'])
    elif rng:
        import numpy as np
        gen = np.random.default_rng([cfg['realism_seed'], 7])
        speeds = [float(v) for v in gen.uniform(rng[0], rng[1], cfg['n_passes'])]
    else:
        speeds = [cfg['speed_mps']] * cfg['n_passes']
    cfg['speeds'] = speeds
    depths = cfg['crack_depths']
    if depths and len(depths) != len(speeds):
        raise ConfigError(f'crack_depths={depths!r}: has {len(depths)} value(s) but the run '
                          f'has {len(speeds)} pass(es) (one depth per pass, or empty)')
    cfg['crack_depth_per_pass'] = list(depths) if depths else [cfg['crack_depth']] * len(speeds)
    cv = cfg['rear_suspension_damping_n_s_per_m']
    if cv != -1.0 and cv < 0.0:
        raise ConfigError(f'rear_suspension_damping_n_s_per_m={cv!r}: must be -1 (as the front) '
                          'or >= 0 (half_car: rear cv, N s/m)')
    if cfg['stamp_origin'] == 'weather' and not cfg['weather_enable']:
        raise ConfigError("stamp_origin='weather': needs weather_enable=True (the passes' moments)")
    if cfg['weather_enable'] and cfg['route_file']:
        raise ConfigError('weather_enable=True: not with route_file (one bridge only, for now)')
    a = cfg['front_axle_to_cg_m']
    if a and not a < cfg['wheelbase_m']:
        raise ConfigError(f'front_axle_to_cg_m={a!r}: must be 0 (midway) or below '
                          f'wheelbase_m={cfg["wheelbase_m"]!r} ({BY_NAME["front_axle_to_cg_m"].description})')
    return cfg


def descriptor(p: Param):
    """rcl_interfaces ParameterDescriptor of a table entry (read-only; units and range)."""
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                    ParameterType)
    ptype = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_DOUBLE_ARRAY}[type(p.default)]
    d = ParameterDescriptor(name=p.name, type=ptype, read_only=True,
                            description=p.description,
                            additional_constraints=fmt_range(p) if (
                                p.choices or p.lo is not None or p.hi is not None) else '')
    if type(p.default) is float and p.lo is not None and p.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                     to_value=float(p.hi))]
    elif type(p.default) is int and p.lo is not None and p.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi))]
    return d


# --- text ------------------------------------------------------------------------------

def usage() -> str:
    lines = [f'usage: ros2 run cp_sim {NODE_NAME} [--ros-args --params-file FILE '
             '-p NAME:=VALUE ... -r __ns:=/VEHICLE]', '',
             'parameters (default; allowed; meaning):']
    for p in PARAMS:
        lines.append(f'  {p.name} = {p.default!r}; {fmt_range(p)}; {p.description}')
    lines += ['', 'topics: vehicle/... relative to the node namespace (-r __ns:=/truck1 gives '
              '/truck1/vehicle/body/imu); /sim/bridge_modes absolute',
              'exit status: 0 done, 1 no subscribers or failure, 2 bad parameter, '
              '130 interrupted',
              'stdout: one JSON summary line (messages published per topic)']
    return '\n'.join(lines)


YAML_HEADER = """\
# bridge_pass parameters, with the values of the seed paper.
#   ros2 run cp_sim bridge_pass --ros-args --params-file \\
#       $(ros2 pkg prefix cp_sim)/share/cp_sim/config/bridge_pass.yaml
# (or this file's path in the source tree); override any entry with -p NAME:=VALUE.
# `ros2 run cp_sim bridge_pass --help` lists the same table.
# Generated from cp_sim/bridge_pass/config.py (the one table):
#   python -m cp_sim.bridge_pass.config > config/bridge_pass.yaml
bridge_pass:
  ros__parameters:
"""


def _yaml_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return '[' + ', '.join(_yaml_value(x) for x in v) + ']'
    return repr(v)


def default_params_yaml() -> str:
    """config/bridge_pass.yaml: every parameter at its default, documented."""
    out = [YAML_HEADER]
    for comments, params in SECTIONS:
        out += [f'    # {c}\n' for c in comments]
        for p in params:
            entry = f'    {p.name}: {_yaml_value(p.default)}'
            note = f'{p.description}; {fmt_range(p)}'
            if len(entry) + len(note) + 4 > 100:
                out.append(f'    # {note}\n{entry}\n')
            else:
                out.append(f'{entry}  # {note}\n')
    return ''.join(out)


if __name__ == '__main__':
    print(default_params_yaml(), end='')
