"""A route's passes as plain functions (no rclpy): the model run and the message plans.

One pass drives the whole route (cp_sim.bridge_pass.route): every bridge is one
cp_sim.model.vbi Scenario with that bridge's FE model, simulated as a single crossing is
(``simulate``), and the road between two bridges is the run-out of the one and the approach
of the next (split in the middle; on it the vehicle runs on rigid ground, the bridges are
not loaded). The scenarios are run in order and chained, so nothing restarts between them:

* the road is one pavement along the route: each scenario reads it at the route distance of
  its bridge's entry plus x (``Scenario.road_origin_m``), all with the period of the whole
  route (``RoadParams.period_m``), so the profiles agree where two scenarios meet;
* the vehicle continues in the state (y, ẏ) in which the previous scenario left it
  (``Scenario.initial_vehicle_state``; the bridge starts at rest, the vehicle being on the
  road); the next scenario starts at the previous one's last sample, which is dropped;
* time runs on at 2 kHz; only the speed may step where two scenarios meet (each bridge's
  segment has its speed).

Each pass starts at the route's start with the vehicle at rest (a bus starting its round).
The measurement noise is drawn over the whole pass (std = noise_ratio x rms of each signal
over the route), from noise_seed + pass index as a single crossing's. ``vehicle/position``
carries the current segment's bridge id and x from that bridge's entry (negative before it),
``vehicle/fix`` the route's geo position (``route.latlon_at``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cp_msgs_py import topics
from cp_sim.bridge_pass import route as rt
from cp_sim.bridge_pass import sim
from cp_sim.bridge_pass.config import IMU_STREAMS, ConfigError

# rng streams of a route pass: np.random.default_rng([realism_seed, purpose, pass, bridge])
_RNG_SPEED, _RNG_FIX = 8, 9
#: the road's period at most, m: a longer route repeats its pavement after this (the profile
#: of every window is then one irfft of ~4 M points); each window (< 2.5 km) still agrees
#: with its neighbours, so the road stays continuous
MAX_ROAD_PERIOD_M = 20000.0


@dataclass
class Segment:
    """The samples [i0, i1) of a pass that belong to one bridge's scenario."""

    bridge_id: str
    i0: int
    i1: int
    speed_mps: float
    crack_depth: float
    scenario: object


@dataclass
class RoutePass:
    data: sim.PassData     # the whole pass; x_m / rear_x_m from the current bridge's entry
    s_m: np.ndarray        # route distance of the front axle, m
    segments: list


def speeds_mps(cfg: dict, route: rt.Route, k: int) -> list:
    """Speed per bridge in pass k: the bridge's speed_mps or a draw from its speed_range_mps,
    else the route's, else the node's speed of pass k (speeds_mps / speed_range_mps / speed_mps)."""
    out = []
    for i, b in enumerate(route.bridges):
        v, rng = b.speed_mps, b.speed_range_mps
        if v is None and rng is None:
            v, rng = route.speed_mps, route.speed_range_mps
        if v is None and rng is not None:
            v = float(np.random.default_rng([cfg['realism_seed'], _RNG_SPEED, k, i])
                      .uniform(rng[0], rng[1]))
        out.append(float(v) if v is not None else float(cfg['speeds'][k]))
    return out


def bridge_params(cfg: dict, b: rt.RouteBridge):
    from cp_sim.model.bridge_fe import BridgeParams
    s = b.section
    return BridgeParams(length_m=b.span_m, n_elements=b.n_elements,
                        youngs_modulus_pa=s.youngs_modulus_pa, area_m2=s.area_m2,
                        inertia_m4=s.inertia_m4, density_kg_per_m3=s.density_kg_per_m3,
                        damping_ratio=b.damping_ratio, section_depth_m=s.depth_m)


def crack_of(cfg: dict, b: rt.RouteBridge, k: int):
    from cp_sim.model.damage import Crack
    depth = b.crack.depth_at(k) if b.crack is not None else 0.0
    return Crack(location_frac=b.crack.location, depth_frac=depth) if depth > 0 else None


def bridge_frequencies_hz(cfg: dict, route: rt.Route, k: int) -> dict:
    """bridge id -> true natural frequencies (Hz) of that bridge in pass k."""
    from cp_sim.model.bridge_fe import natural_frequencies_hz
    return {b.id: [float(f) for f in natural_frequencies_hz(
        bridge_params(cfg, b), crack_of(cfg, b, k),
        n_modes=min(cfg['n_modes'], 2 * b.n_elements))] for b in route.bridges}


def crack_depths(route: rt.Route, k: int) -> dict:
    return {b.id: (b.crack.depth_at(k) if b.crack is not None else 0.0) for b in route.bridges}


def _road(cfg: dict, route: rt.Route):
    from cp_sim.model.road import RoadParams
    cls, gd, seed = route.road or (cfg['roughness_class'], cfg['gd_n0_m3'], cfg['road_seed'])
    if cls == 'smooth' and gd == 0:
        return None
    # one period over the route and the wheel's reach beyond both ends: one pavement
    period = min(route.length_m + 2 * cfg['wheel_diameter_m'] + 20.0, MAX_ROAD_PERIOD_M)
    return RoadParams(roughness_class=cls, gd_n0_m3=gd or None, seed=seed, period_m=period)


def check(cfg: dict, route: rt.Route) -> None:
    """Cross-checks of a route against the node's vehicle (ConfigError, one line)."""
    wb = float(-min(sim.build_vehicle(cfg).axle_offsets_m))
    for i, b in enumerate(route.bridges):
        if b.road_after_m < wb:
            raise ConfigError(f'route_file: bridges[{i}] ({b.id}).road_after_m='
                              f'{b.road_after_m:g}: must be >= the wheelbase {wb:g} m (the '
                              'rear axle leaves a bridge before the front one meets the next)')


def simulate_route_pass(cfg: dict, route: rt.Route, k: int,
                        lateral_offset_m: float = 0.0) -> RoutePass:
    """Simulate pass k of the route (module docstring): one chained Scenario per bridge."""
    from cp_sim.model.noise import add_noise
    from cp_sim.model.vbi import Scenario, simulate
    from cp_sim.model.wheel import Wheel

    vehicle = sim.build_vehicle(cfg)
    wb = float(-min(vehicle.axle_offsets_m))
    road = _road(cfg, route)
    wheel = Wheel(model=cfg['wheel_model'], diameter_m=cfg['wheel_diameter_m'],
                  patch_length_m=cfg['patch_length_m'])
    extra = {'road_lateral_offset_m': lateral_offset_m} if lateral_offset_m else {}
    dt = 1.0 / topics.SAMPLE_RATE_HZ
    speeds = speeds_mps(cfg, route, k)
    depths = crack_depths(route, k)
    parts, segments = [], []
    s_start, state, n_total = 0.0, None, 0
    for i, (b, p) in enumerate(zip(route.bridges, rt.places(route))):
        last = i == len(route.bridges) - 1
        # the front axle's segment ends midway on the road after the bridge (the rear axle
        # off it), or at the route's end
        runout = b.road_after_m - wb if last else 0.5 * (b.road_after_m - wb)
        sc = Scenario(speed_mps=speeds[i], bridge=bridge_params(cfg, b),
                      crack=crack_of(cfg, b, k), vehicle=vehicle, road=road, wheel=wheel,
                      noise_ratio=0.0, fs_hz=topics.SAMPLE_RATE_HZ,
                      approach_m=p.s_entry_m - s_start, runout_m=runout,
                      n_modes=min(cfg['n_modes'], 2 * b.n_elements), road_origin_m=p.s_entry_m,
                      initial_vehicle_state=state, **extra)
        c = simulate(sc)
        d = sim.pass_data(c)
        drop = 0 if i == 0 else 1      # its first sample is the previous scenario's last
        n = d.t_s.size - drop
        parts.append((d, drop, p.s_entry_m))
        segments.append(Segment(b.id, n_total, n_total + n, speeds[i], depths[b.id], sc))
        n_total += n
        state = tuple(tuple(float(v) for v in a) for a in c.vehicle_state_end)
        s_start = p.s_entry_m + float(d.x_m[-1])
    t = np.arange(n_total) * dt
    x = np.concatenate([d.x_m[drop:] for d, drop, _ in parts])
    s = np.concatenate([d.x_m[drop:] + s0 for d, drop, s0 in parts])
    rear = (np.concatenate([d.rear_x_m[drop:] for d, drop, _ in parts])
            if parts[0][0].rear_x_m is not None else None)
    rng = np.random.default_rng(cfg['noise_seed'] + k)
    acc, var = {}, {}
    for stream in IMU_STREAMS:   # the order in which a single crossing draws its noise
        if stream not in parts[0][0].acc_mps2:
            continue
        true = np.concatenate([d.acc_mps2[stream][drop:] for d, drop, _ in parts])
        acc[stream] = add_noise(true, cfg['noise_ratio'], rng)
        var[stream] = float(cfg['noise_ratio'] ** 2 * np.mean(np.square(true)))
    data = sim.PassData(t_s=t, x_m=x, acc_mps2=acc, noise_var=var,
                        frequencies_hz=parts[0][0].frequencies_hz, rear_x_m=rear)
    return RoutePass(data, s, segments)


def fixes(cfg: dict, route: rt.Route, rp: RoutePass, k: int, lateral_m: float = 0.0):
    """(t_fix_s, lat, lon) of the GNSS fixes of pass k along the route (fix_rate_hz,
    fix_noise_m: isotropic, so drawn along and across the track)."""
    t = rp.data.t_s
    rate = cfg['fix_rate_hz']
    t_fix = t[0] + np.arange(math.floor((t[-1] - t[0]) * rate + 1e-9) + 1) / rate
    s = np.interp(t_fix, t, rp.s_m)
    left = np.full_like(s, lateral_m)
    if cfg['fix_noise_m'] > 0:
        gen = np.random.default_rng([cfg['realism_seed'], _RNG_FIX, k])
        s = s + gen.normal(0.0, cfg['fix_noise_m'], s.shape)
        left = left + gen.normal(0.0, cfg['fix_noise_m'], s.shape)
    lat, lon = rt.latlon_at(route, s, left)
    return t_fix, lat, lon


def plan_route_streams(cfg: dict, route: rt.Route, rp: RoutePass, k: int, start_ns: int,
                       position_bias_m: float = 0.0, lateral_offset_m: float = 0.0) -> list:
    """The messages of every vehicle topic of route pass k: the IMUs as sim.plan_streams
    plans them, one position stream per bridge segment (``info['frame_id']`` = its id), the
    fixes along the route."""
    data = rp.data
    streams = sim.plan_streams(dict(cfg, publish_position=False, fix_rate_hz=0.0), data, k,
                               start_ns)
    if cfg['publish_position']:
        idx = np.arange(0, data.t_s.size, topics.POSITION_DECIMATION)
        for seg in rp.segments:
            j = idx[(idx >= seg.i0) & (idx < seg.i1)]
            streams.append(sim.Stream(
                'position', 'position', data.t_s[j],
                [start_ns + int(i) * topics.SAMPLE_PERIOD_NS for i in j],
                ((data.x_m[j] + position_bias_m).tolist(),), info={'frame_id': seg.bridge_id}))
    if cfg['fix_rate_hz'] > 0:
        t_fix, lat, lon = fixes(cfg, route, rp, k, lateral_offset_m)
        streams.append(sim.Stream('fix', 'fix', t_fix,
                                  [start_ns + int(round(t * 1e9)) for t in t_fix],
                                  (lat.tolist(), lon.tolist())))
    return streams


def segment_summary(rp: RoutePass, start_ns: int) -> list:
    """Per bridge of a pass: id, speed, crack depth and the stamps (s) of entry and exit."""
    from cp_msgs_py import stamps
    out = []
    x = rp.data.x_m
    for seg in rp.segments:
        xs, L = x[seg.i0:seg.i1], seg.scenario.bridge.length_m
        enter = seg.i0 + int(np.argmax(xs >= 0.0)) if (xs >= 0.0).any() else None
        exit_ = seg.i0 + int(np.argmax(xs > L)) if (xs > L).any() else None
        out.append({'bridge_id': seg.bridge_id, 'speed_mps': seg.speed_mps,
                    'crack_depth': seg.crack_depth, 'span_m': L,
                    't_enter': None if enter is None else stamps.ns_to_s(
                        start_ns + enter * topics.SAMPLE_PERIOD_NS),
                    't_exit': None if exit_ is None else stamps.ns_to_s(
                        start_ns + exit_ * topics.SAMPLE_PERIOD_NS)})
    return out
