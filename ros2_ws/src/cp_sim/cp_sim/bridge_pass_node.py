"""bridge_pass: simulate vehicle crossings and publish them as the vehicle's sensors would.

``ros2 run cp_sim bridge_pass --ros-args --params-file config/bridge_pass.yaml -p speed_mps:=1.0``

For each pass (one per ``speeds_mps`` entry, else ``n_passes`` at ``speed_mps``) the node
runs the VBI model (``cp_sim.vbi``) and publishes, paced by ``real_time_factor``:

* ``/vehicle/body/imu`` and ``/vehicle/axle/imu`` at 2 kHz (REP-145: z incl. +g), the
  measured (noisy) accelerations, body and axle of one instant with the same stamp;
* ``/vehicle/position`` at 200 Hz (frame_id = bridge id, point.x = axle past the entry);
* ``/sim/bridge_modes`` once, latched: the simulated bridge's natural frequencies (Hz).

Stamps follow the clock convention of :mod:`cp_msgs_py.topics`: sim time since the start
of the run (pass k continues after pass k-1 plus ``pass_gap_s``), plus 0 or the wall time
at the start (``stamp_origin``). The same road profile (``road_seed``) is used on every
pass - it is the same pavement; the noise differs per pass (``noise_seed + pass index``).

Pacing: every ``batch_period_s`` the node publishes all samples that are due, so timing
is batch-accurate (5 ms), not per-sample. ``real_time_factor`` 1 = real time, > 1
faster; 0 = "as fast as subscribers take without loss". A publisher cannot see that
from DDS (a reliable reader acknowledges what reached its history, not what the
application took), so 0 runs at ``lossless_rate_factor`` x real time: default 4, half of
the highest lossless factor bench/bench_transport.py measured for the recommended
subscriber pattern (cp_msgs_py.rx: raw CDR + EventsExecutor, lossless up to 8x). A
textbook rclpy subscriber (SingleThreadedExecutor, deserialised Imu) is only lossless
at 1x: run such subscribers at real_time_factor 1. After every pass the node waits until
all samples are acknowledged.

It waits up to ``wait_for_subscribers_s`` for ``min_subscribers`` on each stream (else
exits 1 unless ``publish_without_subscribers``), exits 0 when done, 2 on a bad parameter
(one line on stderr naming it, its value and the allowed range). Logs go to stderr; the
last line on stdout is a JSON summary with the number of messages published per topic.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from cp_msgs_py import imu, modes, position, qos, stamps, topics
from cp_msgs_py.cli import check_ros_args

NODE_NAME = 'bridge_pass'
EXIT_OK, EXIT_NO_SUBSCRIBERS, EXIT_BAD_PARAMETER, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_FAILED = 1


class ConfigError(Exception):
    """A parameter is invalid; the message is the one line shown to the user."""


# --- parameters: the one place they are declared -------------------------------------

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


PARAMS = (
    Param('bridge_id', topics.DEFAULT_BRIDGE_ID, 'bridge id: /vehicle/position frame_id'),
    Param('speed_mps', 2.0, 'vehicle speed, m/s', 0.01, 100.0),
    Param('speeds_mps', [], 'one pass per speed, m/s (empty: n_passes at speed_mps)',
          0.01, 100.0),
    Param('n_passes', 1, 'number of passes at speed_mps (if speeds_mps is empty)', 1, 10000),
    Param('pass_gap_s', 1.0, 'sim time between passes, s (wall: gap / real_time_factor)',
          0.0, 3600.0),
    Param('approach_m', 10.0, 'run-in on the road before the bridge, m', 0.0, 1000.0),
    Param('runout_m', 5.0, 'run-out after the bridge, m', 0.0, 1000.0),
    # bridge (paper Table 1)
    Param('bridge_length_m', 15.0, 'span, m', 0.0, 500.0, open_lo=True),
    Param('bridge_n_elements', 20, 'Euler-Bernoulli elements', 2, 2000),
    Param('bridge_youngs_modulus_pa', 35e9, "Young's modulus, Pa", 0.0, None, open_lo=True),
    Param('bridge_area_m2', 7.5, 'cross-section area, m^2', 0.0, None, open_lo=True),
    Param('bridge_inertia_m4', 0.352, 'second moment of area, m^4', 0.0, None, open_lo=True),
    Param('bridge_density_kg_per_m3', 2500.0, 'density, kg/m^3', 0.0, None, open_lo=True),
    Param('bridge_damping_ratio', 0.02, 'modal damping, fraction of critical', 0.0, 1.0,
          open_hi=True),
    Param('bridge_section_depth_m', 0.75, 'section depth (crack model), m', 0.0, None,
          open_lo=True),
    Param('n_modes', 10, 'bridge modes kept in the VBI model and published', 1, 4000),
    # damage
    Param('crack_location', 0.5, 'crack location, fraction of span', 0.0, 1.0,
          open_lo=True, open_hi=True),
    Param('crack_depth', 0.0, 'crack depth, fraction of section depth (0 = intact)',
          0.0, 1.0, open_hi=True),
    # vehicle (paper Table 2)
    Param('vehicle_model', 'quarter_car', 'quarter_car, or sprung_mass (axle IMU only: '
          'axle_mass_kg on the tyre)',
          choices=('quarter_car', 'sprung_mass')),
    Param('body_mass_kg', 8900.0, 'body mass Mv, kg', 0.0, None, open_lo=True),
    Param('axle_mass_kg', 1100.0, 'axle/wheel mass Mw, kg', 0.0, None, open_lo=True),
    Param('suspension_stiffness_n_per_m', 2e6, 'kv, N/m', 0.0, None, open_lo=True),
    Param('suspension_damping_n_s_per_m', 4e4, 'cv, N s/m', 0.0, None),
    Param('tyre_stiffness_n_per_m', 3.5e6, 'kT, N/m', 0.0, None, open_lo=True),
    # road (ISO 8608; class letter = upper bound of its ISO range, A = 32e-6 m^3 as the paper)
    Param('roughness_class', 'A', 'ISO 8608 class (A = 32e-6 m^3, as the paper)',
          choices=tuple('ABCDEFGH') + ('smooth',)),
    Param('gd_n0_m3', 0.0, 'Gd(n0) at n0 = 0.1 cycles/m, m^3; 0 = from roughness_class',
          0.0, 1.0),
    Param('road_seed', 0, 'road profile seed (same pavement on every pass)', 0, 2**31 - 1),
    # wheel
    Param('wheel_model', 'disk', 'tyre-road contact: point, patch or disk (rigid disk)',
          choices=('point', 'patch', 'disk')),
    Param('wheel_diameter_m', 0.8, 'rigid-disk diameter, m', 0.05, 5.0),
    Param('patch_length_m', 0.2, 'contact-patch length (wheel_model patch), m', 0.0, 2.0,
          open_lo=True),
    # measurement noise
    Param('noise_ratio', 0.02, 'noise std as a fraction of each signal rms', 0.0, 1.0),
    Param('noise_seed', 0, 'noise seed of pass 0 (pass k uses noise_seed + k)', 0, 2**31 - 1),
    # transport
    Param('real_time_factor', 1.0, '1 = real time, > 1 faster, 0 = as fast as lossless',
          0.0, 1000.0),
    Param('lossless_rate_factor', 4.0, 'x real time used when real_time_factor = 0',
          0.01, 1000.0),
    Param('batch_period_s', 0.005, 'publish the due samples every this many s', 0.001, 0.1),
    Param('wait_for_subscribers_s', 10.0, 'how long to wait for subscribers, s', 0.0, 86400.0),
    Param('min_subscribers', 1, 'subscribers needed on each of the IMU and position topics',
          1, 1000),
    Param('publish_without_subscribers', False, 'publish anyway when the wait times out'),
    Param('settle_s', 0.5, 'pause after subscribers matched (reader-side discovery), s',
          0.0, 60.0),
    Param('ack_timeout_s', 10.0, 'max wait for subscribers to acknowledge a pass, s',
          0.0, 3600.0),
    Param('stamp_origin', 'zero', 'stamps = origin + sim time: zero, or wall (start of run)',
          choices=('zero', 'wall')),
)


def _fmt_range(p: Param) -> str:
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
        raise ConfigError(f'{p.name}={v!r}: must be a finite number {_fmt_range(p)} '
                          f'({p.description})')
    bad = ((p.lo is not None and (v < p.lo or (p.open_lo and v == p.lo)))
           or (p.hi is not None and (v > p.hi or (p.open_hi and v == p.hi))))
    if bad:
        raise ConfigError(f'{p.name}={v!r}: must be {_fmt_range(p)} ({p.description})')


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
                raise ConfigError(f'{p.name}={value!r}: must be {_fmt_range(p)} '
                                  f'({p.description})')
            return value
        else:  # list of floats; an empty YAML list arrives as None (NOT_SET)
            if value is None:
                return []
            if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
                raise TypeError
            v = [float(x) for x in value]
            for x in v:
                _check_number(p, x)
            return v
    except (TypeError, ValueError):
        want = {bool: 'true or false', int: 'an integer', float: 'a number',
                str: 'a string', list: 'a list of numbers'}[kind]
        rng = '' if kind in (bool, str) and not p.choices else ' ' + _fmt_range(p)
        raise ConfigError(f'{p.name}={value!r}: must be {want}{rng} '
                          f'({p.description})') from None
    _check_number(p, v)
    return v


def _descriptor(p: Param) -> ParameterDescriptor:
    ptype = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_DOUBLE_ARRAY}[type(p.default)]
    d = ParameterDescriptor(name=p.name, type=ptype, read_only=True,
                            description=p.description,
                            additional_constraints=_fmt_range(p) if (
                                p.choices or p.lo is not None or p.hi is not None) else '')
    if type(p.default) is float and p.lo is not None and p.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                     to_value=float(p.hi))]
    elif type(p.default) is int and p.lo is not None and p.hi is not None:
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi))]
    return d


# --- the physics, behind one thin adapter --------------------------------------------

@dataclass
class PassData:
    """What the node needs from one simulated crossing (plain numpy / floats)."""

    t_s: object              # (n,) s from the start of the pass, step 1/fs
    x_m: object              # (n,) axle past the entry joint, m
    body_acc_mps2: object    # (n,) measured, gravity excluded; None if no body
    axle_acc_mps2: object    # (n,) measured, gravity excluded
    body_noise_var: float | None
    axle_noise_var: float | None
    frequencies_hz: list


def build_scenarios(cfg: dict) -> list:
    """cp_sim.vbi Scenarios from validated parameters (raises ValueError on bad combos)."""
    from cp_sim.bridge_fe import BridgeParams
    from cp_sim.damage import Crack
    from cp_sim.road import RoadParams
    from cp_sim.vbi import Scenario
    from cp_sim.vehicle import QuarterCar, SprungMass
    from cp_sim.wheel import Wheel

    bridge = BridgeParams(length_m=cfg['bridge_length_m'], n_elements=cfg['bridge_n_elements'],
                          youngs_modulus_pa=cfg['bridge_youngs_modulus_pa'],
                          area_m2=cfg['bridge_area_m2'], inertia_m4=cfg['bridge_inertia_m4'],
                          density_kg_per_m3=cfg['bridge_density_kg_per_m3'],
                          damping_ratio=cfg['bridge_damping_ratio'],
                          section_depth_m=cfg['bridge_section_depth_m'])
    crack = (Crack(location_frac=cfg['crack_location'], depth_frac=cfg['crack_depth'])
             if cfg['crack_depth'] > 0 else None)
    if cfg['vehicle_model'] == 'quarter_car':
        vehicle = QuarterCar(body_mass_kg=cfg['body_mass_kg'], axle_mass_kg=cfg['axle_mass_kg'],
                             suspension_stiffness_n_per_m=cfg['suspension_stiffness_n_per_m'],
                             suspension_damping_n_s_per_m=cfg['suspension_damping_n_s_per_m'],
                             tyre_stiffness_n_per_m=cfg['tyre_stiffness_n_per_m'])
    else:
        vehicle = SprungMass(mass_kg=cfg['axle_mass_kg'],
                             stiffness_n_per_m=cfg['tyre_stiffness_n_per_m'])
    if cfg['roughness_class'] == 'smooth' and cfg['gd_n0_m3'] == 0:
        road = None
    else:
        road = RoadParams(roughness_class=cfg['roughness_class'],
                          gd_n0_m3=cfg['gd_n0_m3'] or None, seed=cfg['road_seed'])
    wheel = Wheel(model=cfg['wheel_model'], diameter_m=cfg['wheel_diameter_m'],
                  patch_length_m=cfg['patch_length_m'])
    return [Scenario(speed_mps=v, bridge=bridge, crack=crack, vehicle=vehicle, road=road,
                     wheel=wheel, noise_ratio=cfg['noise_ratio'],
                     noise_seed=cfg['noise_seed'] + k, fs_hz=topics.SAMPLE_RATE_HZ,
                     approach_m=cfg['approach_m'], runout_m=cfg['runout_m'],
                     n_modes=min(cfg['n_modes'], 2 * cfg['bridge_n_elements']))
            for k, v in enumerate(cfg['speeds'])]


def bridge_frequencies_hz(scenario) -> list:
    """True natural frequencies of the (damaged) bridge, Hz."""
    from cp_sim.bridge_fe import natural_frequencies_hz
    return [float(f) for f in natural_frequencies_hz(scenario.bridge, scenario.crack,
                                                     n_modes=scenario.n_modes)]


def simulate_pass(scenario) -> PassData:
    """Run one crossing; the only place that knows cp_sim.vbi's result fields."""
    from cp_sim.vbi import simulate
    c = simulate(scenario)

    def noise_var(meas, true):
        # cp_sim.noise: std = ratio * rms(true signal)
        if meas is None or true is None:
            return None
        return float((scenario.noise_ratio ** 2) * np.mean(np.square(true)))

    return PassData(t_s=c.t_s, x_m=c.x_m, body_acc_mps2=c.body_acc_meas_mps2,
                    axle_acc_mps2=c.axle_acc_meas_mps2,
                    body_noise_var=noise_var(c.body_acc_meas_mps2, c.body_acc_mps2),
                    axle_noise_var=noise_var(c.axle_acc_meas_mps2, c.axle_acc_mps2),
                    frequencies_hz=[float(f) for f in c.frequencies_hz])


# --- the node --------------------------------------------------------------------------

class BridgePass(Node):
    """Declares and validates the parameters, then publishes passes from :meth:`run`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.cfg = self._declare_parameters()
        cfg = self.cfg
        cfg['speeds'] = cfg['speeds_mps'] or [cfg['speed_mps']] * cfg['n_passes']
        try:
            self.scenarios = build_scenarios(cfg)
        except ValueError as e:   # cross-parameter checks of the physics dataclasses
            raise ConfigError(str(e)) from None
        self.fs = topics.SAMPLE_RATE_HZ
        self.rate_factor = cfg['real_time_factor'] or cfg['lossless_rate_factor']

        def publisher(spec):
            return self.create_publisher(topics.message_class(spec.type_name), spec.name,
                                         qos.profile_for(spec))
        self.pub_body = publisher(topics.BODY_IMU)
        self.pub_axle = publisher(topics.AXLE_IMU)
        self.pub_pos = publisher(topics.POSITION)
        self.pub_modes = publisher(topics.BRIDGE_MODES)
        self.streams = {topics.BODY_IMU_TOPIC: self.pub_body,
                        topics.AXLE_IMU_TOPIC: self.pub_axle,
                        topics.POSITION_TOPIC: self.pub_pos}
        self.published = {spec.name: 0 for spec in topics.SIM_TOPICS}
        self.pos_writer = position.PositionCdrWriter(cfg['bridge_id'])
        self.passes = []
        self.all_acked = True
        self.late_s_max = 0.0

    def _declare_parameters(self) -> dict:
        overrides = self._parameter_overrides
        cfg = {}
        for p in PARAMS:
            value = overrides[p.name].value if p.name in overrides else p.default
            cfg[p.name] = coerce(p, value)
            self.declare_parameter(p.name, cfg[p.name], _descriptor(p), ignore_override=True)
        unknown = sorted(set(overrides) - {p.name for p in PARAMS} - {'use_sim_time'})
        if unknown:
            raise ConfigError(f'unknown parameter(s) {", ".join(unknown)}: see '
                              f'config/bridge_pass.yaml for the {len(PARAMS)} parameters')
        return cfg

    # -- run ------------------------------------------------------------------------

    def run(self) -> int:
        cfg, log = self.cfg, self.get_logger()
        t_wall0, cpu0 = time.monotonic(), time.process_time()
        freqs = bridge_frequencies_hz(self.scenarios[0])
        self.pub_modes.publish(modes.build_bridge_modes(freqs))
        self.published[topics.BRIDGE_MODES_TOPIC] += 1
        log.info(f'bridge {cfg["bridge_id"]!r}: L = {cfg["bridge_length_m"]:g} m, crack depth '
                 f'{cfg["crack_depth"]:g} at {cfg["crack_location"]:g} L, f1..f3 = '
                 + ', '.join(f'{f:.3f}' for f in freqs[:3]) + ' Hz')
        log.info(f'{len(self.scenarios)} pass(es) at '
                 + ', '.join(f'{v:g}' for v in cfg['speeds']) + ' m/s, pacing '
                 + (f'x{cfg["real_time_factor"]:g} real time' if cfg['real_time_factor']
                    else f'as fast as lossless (x{self.rate_factor:g} real time)'))
        origin_ns = time.time_ns() if cfg['stamp_origin'] == 'wall' else 0
        next_start_ns = 0  # sim-time ns of the next pass's first sample
        gap_ns = round(cfg['pass_gap_s'] * self.fs) * topics.SAMPLE_PERIOD_NS
        for k, sc in enumerate(self.scenarios):
            t = time.monotonic()
            data = simulate_pass(sc)
            log.info(f'pass {k + 1}/{len(self.scenarios)}: v = {sc.speed_mps:g} m/s, '
                     f'{len(data.t_s)} samples ({len(data.t_s) / self.fs:.2f} s), '
                     f'simulated in {time.monotonic() - t:.2f} s')
            if k == 0 and not self._wait_for_subscribers():
                return EXIT_NO_SUBSCRIBERS
            if k > 0 and cfg['real_time_factor'] > 0:
                time.sleep(cfg['pass_gap_s'] / cfg['real_time_factor'])
            if not rclpy.ok():
                return EXIT_INTERRUPTED
            start_ns = origin_ns + next_start_ns
            self._publish_pass(k, sc, data, start_ns)
            next_start_ns += len(data.t_s) * topics.SAMPLE_PERIOD_NS + gap_ns
        summary = {
            'node': NODE_NAME, 'done': True, 'published': self.published,
            'passes': self.passes, 'all_acked': self.all_acked,
            'real_time_factor': cfg['real_time_factor'], 'rate_factor': self.rate_factor,
            'max_lag_s': round(self.late_s_max, 4),
            'wall_s': round(time.monotonic() - t_wall0, 3),
            'cpu_s': round(time.process_time() - cpu0, 3),
            'bridge_modes_hz': freqs,
        }
        log.info('done: published ' + ', '.join(f'{n} on {t}' for t, n in self.published.items()))
        print(json.dumps(summary), flush=True)
        return EXIT_OK

    def _wait_for_subscribers(self) -> bool:
        cfg, log = self.cfg, self.get_logger()
        need, timeout = cfg['min_subscribers'], cfg['wait_for_subscribers_s']
        deadline, announced = time.monotonic() + timeout, False

        def missing():
            return {t: p.get_subscription_count() for t, p in self.streams.items()
                    if p.get_subscription_count() < need}
        while missing() and time.monotonic() < deadline and rclpy.ok():
            if not announced:
                log.info(f'waiting up to {timeout:g} s for {need} subscriber(s) on '
                         + ', '.join(missing()))
                announced = True
            time.sleep(0.02)
        lacking = missing()
        if lacking:
            detail = ', '.join(f'{t} has {n}' for t, n in lacking.items())
            if not cfg['publish_without_subscribers']:
                log.error(f'no subscribers after {timeout:g} s ({detail}); exiting '
                          '(set publish_without_subscribers:=true to publish anyway)')
                return False
            log.warn(f'publishing without subscribers ({detail})')
        else:
            time.sleep(cfg['settle_s'])  # reader side of discovery may lag the writer side
        return True

    def _publish_pass(self, k: int, sc, data: PassData, start_ns: int) -> None:
        cfg, log = self.cfg, self.get_logger()
        n = len(data.t_s)
        # precompute plain Python values: the hot loop is pure CDR packing + publish
        stamps_ns = [start_ns + i * topics.SAMPLE_PERIOD_NS for i in range(n)]
        axle = data.axle_acc_mps2.tolist()
        body = data.body_acc_mps2.tolist() if data.body_acc_mps2 is not None else None
        xs = data.x_m.tolist()
        w_axle = imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID, data.axle_noise_var)
        w_body = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID, data.body_noise_var)
        pack_axle, pack_body, pack_pos = w_axle.pack, w_body.pack, self.pos_writer.pack
        pub_axle, pub_body, pub_pos = (self.pub_axle.publish, self.pub_body.publish,
                                       self.pub_pos.publish)
        dec = topics.POSITION_DECIMATION
        rate = self.fs * self.rate_factor
        # never more than a quarter of the history in one batch
        max_batch = max(1, qos.IMU_DEPTH // 4)
        period = cfg['batch_period_s']
        counts = [0, 0, 0]
        i, t0, cpu0 = 0, time.monotonic(), time.process_time()
        next_log = t0 + 5.0
        while i < n:
            now = time.monotonic()
            due = min(n, int((now - t0) * rate) + 1, i + max_batch)
            lag = (now - t0) - i / rate
            if lag > self.late_s_max:
                self.late_s_max = lag
            for j in range(i, due):
                s = stamps_ns[j]
                if body is not None:
                    pub_body(pack_body(s, body[j]))
                pub_axle(pack_axle(s, axle[j]))
                if j % dec == 0:
                    pub_pos(pack_pos(s, xs[j]))
                    counts[2] += 1
            counts[1] += due - i
            if body is not None:
                counts[0] += due - i
            i = due
            if now >= next_log:
                log.info(f'pass {k + 1}: {100 * i / n:.0f} % ({i}/{n} samples, '
                         f'x = {xs[i - 1]:.2f} m)')
                next_log = now + 5.0
            if not rclpy.ok():
                break
            if i < n:
                time.sleep(max(0.0, min(period, t0 + i / rate - time.monotonic() + period)))
        wall, cpu = time.monotonic() - t0, time.process_time() - cpu0
        self.published[topics.BODY_IMU_TOPIC] += counts[0]
        self.published[topics.AXLE_IMU_TOPIC] += counts[1]
        self.published[topics.POSITION_TOPIC] += counts[2]
        acked = self._wait_acked()
        x, L = np.asarray(data.x_m), sc.bridge.length_m
        enter = int(np.argmax(x >= 0.0)) if (x >= 0.0).any() else None
        exit_ = int(np.argmax(x > L)) if (x > L).any() else None
        self.passes.append({
            'index': k, 'speed_mps': sc.speed_mps, 'n_samples': n,
            't_start': stamps.ns_to_s(start_ns),
            't_enter': stamps.ns_to_s(stamps_ns[enter]) if enter is not None else None,
            't_exit': stamps.ns_to_s(stamps_ns[exit_]) if exit_ is not None else None,
            'wall_s': round(wall, 3), 'cpu_s': round(cpu, 3), 'acked': acked,
            'published': {topics.BODY_IMU_TOPIC: counts[0], topics.AXLE_IMU_TOPIC: counts[1],
                          topics.POSITION_TOPIC: counts[2]}})
        log.info(f'pass {k + 1} published in {wall:.2f} s (x{n / self.fs / max(wall, 1e-9):.2f} '
                 f'real time): {counts[0]} body, {counts[1]} axle, {counts[2]} position'
                 + ('' if acked else '; NOT all acknowledged'))

    def _wait_acked(self) -> bool:
        timeout = Duration(seconds=self.cfg['ack_timeout_s'])
        ok = True
        for topic, pub in self.streams.items():
            if pub.get_subscription_count() and not pub.wait_for_all_acked(timeout):
                self.get_logger().warn(f'{topic}: not all messages acknowledged within '
                                       f'{self.cfg["ack_timeout_s"]:g} s')
                ok = False
        self.all_acked &= ok
        return ok


def usage() -> str:
    lines = [f'usage: ros2 run cp_sim {NODE_NAME} [--ros-args --params-file FILE '
             '-p NAME:=VALUE ...]', '', 'parameters (default; allowed; meaning):']
    for p in PARAMS:
        lines.append(f'  {p.name} = {p.default!r}; {_fmt_range(p)}; {p.description}')
    lines += ['', 'exit status: 0 done, 1 no subscribers or failure, 2 bad parameter, '
              '130 interrupted',
              'stdout: one JSON summary line (messages published per topic)']
    return '\n'.join(lines)


def main(args=None) -> int:
    code = check_ros_args(args, NODE_NAME, usage())
    if code is not None:
        return code
    try:
        rclpy.init(args=args)
    except Exception as e:  # e.g. a malformed --ros-args / params file
        print(f'{NODE_NAME}: error: {e}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    node = None
    code = EXIT_OK
    try:
        node = BridgePass()
        code = node.run()
    except ConfigError as e:
        print(f'{NODE_NAME}: error: {e}', file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
    except Exception as e:  # one actionable line; CP_TRACEBACK=1 shows the traceback
        if os.environ.get('CP_TRACEBACK'):
            raise
        print(f'{NODE_NAME}: error: {type(e).__name__}: {e} (CP_TRACEBACK=1 for details)',
              file=sys.stderr, flush=True)
        code = EXIT_FAILED
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
