"""A route for bridge_pass: its file's loader, its geometry and the bridge registry it implies.

A route (``route_file``, YAML; docs/route.md has every key) is bridges in order, each with
its own id, span, section, damping and crack, the road after it, its speed; plus a geo anchor
(the route's start and a heading). ``load_route(path, defaults)`` gives a frozen :class:`Route`
(``RouteError`` with one line naming the bad key, value and range otherwise); ``places`` each
bridge's distances along the route and its entry/exit [lat, lon]; ``latlon_at`` the geo
position of any route distance (the vehicle/fix of the node); ``registry`` / ``write_registry``
the product's bridge registry of the route (``id: {span_m, entry, exit}``, the form
cp_estimator.registry reads; not imported from here). As a command:

    python -m cp_sim.bridge_pass.route ROUTE.yaml [--registry BRIDGES.yaml]

prints the bridges' places as JSON and writes the registry. The route is straight along each
bridge's heading (the road before a bridge follows that bridge's heading); the geo positions
are chained vertex to vertex with cp_msgs_py.geo's local plane, so a long route stays exact.
No rclpy here; the simulation of a route is cp_sim.bridge_pass.route_sim.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from cp_msgs_py import geo, qos

#: a deck given only its depth: Table 1's slab (A = b h, I = b h^3 / 12 with b = 10 m:
#: 0.75 m gives the paper's 7.5 m^2 and 0.352 m^4), concrete of 35 GPa and 2500 kg/m^3.
TABLE1_WIDTH_M = 10.0
TABLE1_SECTION = dict(youngs_modulus_pa=35e9, area_m2=7.5, inertia_m4=0.352,
                      density_kg_per_m3=2500.0, depth_m=0.75)
#: longest road between two bridges, m: each bridge's scenario carries half of it (the VBI
#: Scenario's approach / run-out are at most 1000 m each)
MAX_ROAD_M = 2000.0

_TOP_KEYS = ('anchor', 'lead_in_m', 'road', 'speed_mps', 'speed_range_mps', 'bridges')
_ANCHOR_KEYS = ('lat', 'lon', 'heading_deg')
_ROAD_KEYS = ('roughness_class', 'gd_n0_m3', 'seed')
_BRIDGE_KEYS = ('id', 'span_m', 'section', 'n_elements', 'damping_ratio', 'crack',
                'speed_mps', 'speed_range_mps', 'road_after_m', 'heading_deg',
                'design_f1_hz', 'f1_band_hz')
_SECTION_KEYS = ('depth_m', 'width_m', 'youngs_modulus_pa', 'inertia_m4', 'area_m2',
                 'mass_per_length_kg_per_m', 'density_kg_per_m3')
_CRACK_KEYS = ('location', 'depth', 'from_pass', 'depth_per_pass')
_CLASSES = tuple('ABCDEFGH') + ('smooth',)


class RouteError(ValueError):
    """The route file is invalid; the message is the one line shown to the user."""


@dataclass(frozen=True)
class Section:
    """The FE beam's section (cp_sim.model.bridge_fe.BridgeParams)."""

    youngs_modulus_pa: float
    inertia_m4: float
    area_m2: float
    density_kg_per_m3: float
    depth_m: float                   # the crack model's section depth
    depth_given: bool = False        # the route names the depth (the registry's deck_depth_m)

    @property
    def mass_per_length_kg_per_m(self) -> float:
        return self.area_m2 * self.density_kg_per_m3


@dataclass(frozen=True)
class CrackSpec:
    """A crack whose depth may change with the pass: pass k (0 = first) has
    ``depth_per_pass[min(k, len - 1)]`` (the last value holds for the later passes)."""

    location: float
    depth_per_pass: tuple

    def depth_at(self, k: int) -> float:
        return self.depth_per_pass[min(k, len(self.depth_per_pass) - 1)]


@dataclass(frozen=True)
class RouteBridge:
    id: str
    span_m: float
    section: Section
    n_elements: int
    damping_ratio: float
    crack: CrackSpec | None
    speed_mps: float | None          # None: speed_range_mps, else the route's / node's speed
    speed_range_mps: tuple | None
    road_after_m: float              # road to the next bridge (the last: to the route's end)
    heading_deg: float
    registry_extra: tuple = ()       # (key, value) copied to the registry (design f1, band)


@dataclass(frozen=True)
class Route:
    bridges: tuple
    lead_in_m: float                 # road before the first bridge
    lat_deg: float                   # the route's start
    lon_deg: float
    heading_deg: float
    road: tuple | None               # (roughness_class, gd_n0_m3, seed); None = the node's
    speed_mps: float | None
    speed_range_mps: tuple | None

    @property
    def length_m(self) -> float:
        return self.lead_in_m + sum(b.span_m + b.road_after_m for b in self.bridges)


@dataclass(frozen=True)
class Place:
    """Where a bridge is: route distances of its joints and their [lat, lon]."""

    id: str
    s_entry_m: float
    s_exit_m: float
    entry: tuple
    exit: tuple
    heading_deg: float


# --- loading -------------------------------------------------------------------------------

def _where(ctx: str, key: str) -> str:
    return f'{ctx}.{key}' if ctx else key


def _keys(d, allowed, ctx):
    if not isinstance(d, dict):
        raise RouteError(f'{ctx or "route"}={d!r}: must be a mapping with keys '
                         + ', '.join(allowed))
    unknown = sorted(set(d) - set(allowed), key=str)
    if unknown:
        raise RouteError(f'{_where(ctx, str(unknown[0]))}: unknown key (allowed: '
                         + ', '.join(allowed) + ')')


def _number(d, key, ctx, default=None, lo=None, hi=None, open_lo=False, open_hi=False,
            integer=False):
    name = _where(ctx, key)
    if key not in d or d[key] is None:
        if default is None:
            raise RouteError(f'{name}: missing (required)')
        return default
    v = d[key]
    lo_s = '-inf' if lo is None else f'{lo:g}'
    hi_s = 'inf' if hi is None else f'{hi:g}'
    rng = f"{'(' if open_lo else '['}{lo_s}, {hi_s}{')' if open_hi else ']'}"
    kind = 'an integer' if integer else 'a number'
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (
            integer and not float(v).is_integer()) or not math.isfinite(v):
        raise RouteError(f'{name}={v!r}: must be {kind} in {rng}')
    if ((lo is not None and (v < lo or (open_lo and v == lo)))
            or (hi is not None and (v > hi or (open_hi and v == hi)))):
        raise RouteError(f'{name}={v!r}: must be in {rng}')
    return int(v) if integer else float(v)


def _pair(d, key, ctx, lo, hi):
    v = d.get(key)
    if v is None:
        return None
    name = _where(ctx, key)
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise RouteError(f'{name}={v!r}: must be [lo, hi]')
    a = _number({key: v[0]}, key, ctx, lo=lo, hi=hi)
    b = _number({key: v[1]}, key, ctx, lo=lo, hi=hi)
    if a > b:
        raise RouteError(f'{name}={v!r}: must be [lo, hi] with lo <= hi')
    return (a, b)


def _section(d, ctx) -> Section:
    d = {} if d is None else d
    _keys(d, _SECTION_KEYS, ctx)
    depth = _number(d, 'depth_m', ctx, 0.0, 0.0, 20.0, open_lo=True) or None
    width = _number(d, 'width_m', ctx, TABLE1_WIDTH_M, 0.0, 100.0, open_lo=True)
    if 'width_m' in d and depth is None:
        raise RouteError(f'{_where(ctx, "width_m")}: needs depth_m (a rectangular slab)')
    base = dict(TABLE1_SECTION)
    if depth is not None:
        base.update(area_m2=width * depth, inertia_m4=width * depth ** 3 / 12.0, depth_m=depth)
    pos = dict(lo=0.0, open_lo=True)
    e = _number(d, 'youngs_modulus_pa', ctx, base['youngs_modulus_pa'], **pos)
    inertia = _number(d, 'inertia_m4', ctx, base['inertia_m4'], **pos)
    rho = _number(d, 'density_kg_per_m3', ctx, base['density_kg_per_m3'], **pos)
    if 'area_m2' in d and 'mass_per_length_kg_per_m' in d:
        raise RouteError(f'{_where(ctx, "mass_per_length_kg_per_m")}: give area_m2 or '
                         'mass_per_length_kg_per_m, not both')
    area = _number(d, 'area_m2', ctx, base['area_m2'], **pos)
    if 'mass_per_length_kg_per_m' in d:
        area = _number(d, 'mass_per_length_kg_per_m', ctx, **pos) / rho
    return Section(e, inertia, area, rho, base['depth_m'], depth is not None)


def _crack(d, ctx) -> CrackSpec | None:
    if d is None:
        return None
    _keys(d, _CRACK_KEYS, ctx)
    loc = _number(d, 'location', ctx, 0.5, 0.0, 1.0, open_lo=True, open_hi=True)
    if 'depth_per_pass' in d:
        if 'depth' in d or 'from_pass' in d:
            raise RouteError(f'{_where(ctx, "depth_per_pass")}: give depth_per_pass, or depth '
                             '(and from_pass), not both')
        v = d['depth_per_pass']
        if not isinstance(v, (list, tuple)) or not v:
            raise RouteError(f'{_where(ctx, "depth_per_pass")}={v!r}: must be a non-empty '
                             'list of depths in [0, 1)')
        depths = tuple(_number({'depth_per_pass': x}, 'depth_per_pass', ctx, lo=0.0, hi=1.0,
                               open_hi=True) for x in v)
    else:
        depth = _number(d, 'depth', ctx, lo=0.0, hi=1.0, open_hi=True)
        k = _number(d, 'from_pass', ctx, 0, 0, 100000, integer=True)
        depths = (0.0,) * k + (depth,)
    return CrackSpec(loc, depths)


def parse_route(doc, defaults: dict | None = None) -> Route:
    """A Route from the parsed YAML document. ``defaults`` (the node's validated parameters)
    fill what the route leaves out: bridge_n_elements, bridge_damping_ratio, approach_m
    (lead-in), runout_m (after the last bridge), geo_anchor, bridge_heading_deg."""
    from cp_sim.bridge_pass import config
    dflt = {p.name: p.default for p in config.PARAMS}
    dflt.update(defaults or {})
    _keys(doc, _TOP_KEYS, '')
    anchor = doc.get('anchor') or {}
    _keys(anchor, _ANCHOR_KEYS, 'anchor')
    lat = _number(anchor, 'lat', 'anchor', float(dflt['geo_anchor'][0]), -89.0, 89.0)
    lon = _number(anchor, 'lon', 'anchor', float(dflt['geo_anchor'][1]), -180.0, 180.0)
    heading = _number(anchor, 'heading_deg', 'anchor', float(dflt['bridge_heading_deg']),
                      0.0, 360.0, open_hi=True)
    road = doc.get('road')
    if road is not None:
        _keys(road, _ROAD_KEYS, 'road')
        cls = road.get('roughness_class', dflt['roughness_class'])
        if cls not in _CLASSES:
            raise RouteError(f'road.roughness_class={cls!r}: must be one of ' + ', '.join(_CLASSES))
        road = (cls, _number(road, 'gd_n0_m3', 'road', 0.0, 0.0, 1.0),
                _number(road, 'seed', 'road', int(dflt['road_seed']), 0, 2**31 - 1, integer=True))
    speed = _number(doc, 'speed_mps', '', 0.0, 0.01, 100.0) or None
    speed_range = _pair(doc, 'speed_range_mps', '', 0.01, 100.0)
    if speed and speed_range:
        raise RouteError('speed_range_mps: give speed_mps or speed_range_mps, not both')
    lead_in = _number(doc, 'lead_in_m', '', float(dflt['approach_m']), 0.0, 1000.0)
    items = doc.get('bridges')
    if not isinstance(items, list) or not items:
        raise RouteError(f'bridges={items!r}: must be a non-empty list of bridges (each with '
                         'id and span_m)')
    if len(items) > qos.BRIDGE_MODES_DEPTH:
        raise RouteError(f'bridges: {len(items)} bridges: at most {qos.BRIDGE_MODES_DEPTH} (the '
                         'depth of the latched /sim/bridge_modes, one message per bridge)')
    bridges, seen = [], set()
    for i, b in enumerate(items):
        ctx = f'bridges[{i}]'
        if not isinstance(b, dict):
            raise RouteError(f'{ctx}={b!r}: must be a mapping with keys ' + ', '.join(_BRIDGE_KEYS))
        if 'id' not in b or not isinstance(b['id'], (str, int)) or str(b['id']).strip() == '':
            raise RouteError(f'{ctx}.id={b.get("id")!r}: missing or empty (a bridge id, the '
                             'vehicle/position frame_id)')
        bid = str(b['id'])
        if bid in seen:
            raise RouteError(f'{ctx}.id={bid!r}: duplicate bridge id (each bridge needs its own)')
        seen.add(bid)
        ctx = f'bridges[{i}] ({bid})'
        _keys(b, _BRIDGE_KEYS, ctx)
        span = _number(b, 'span_m', ctx, lo=0.0, hi=500.0, open_lo=True)
        b_speed = _number(b, 'speed_mps', ctx, 0.0, 0.01, 100.0) or None
        b_range = _pair(b, 'speed_range_mps', ctx, 0.01, 100.0)
        if b_speed and b_range:
            raise RouteError(f'{ctx}.speed_range_mps: give speed_mps or speed_range_mps, not both')
        last = i == len(items) - 1
        road_after = _number(b, 'road_after_m', ctx, float(dflt['runout_m']) if last else None,
                             0.0, 1000.0 if last else MAX_ROAD_M)
        extra = []
        if 'design_f1_hz' in b:
            extra.append(('design_f1_hz', _number(b, 'design_f1_hz', ctx, lo=0.0, open_lo=True)))
        band = _pair(b, 'f1_band_hz', ctx, 0.0, None)
        if band is not None:
            extra.append(('f1_band_hz', list(band)))
        bridges.append(RouteBridge(
            id=bid, span_m=span, section=_section(b.get('section'), f'{ctx}.section'),
            n_elements=_number(b, 'n_elements', ctx, int(dflt['bridge_n_elements']), 2, 2000,
                               integer=True),
            damping_ratio=_number(b, 'damping_ratio', ctx, float(dflt['bridge_damping_ratio']),
                                  0.0, 1.0, open_hi=True),
            crack=_crack(b.get('crack'), f'{ctx}.crack'),
            speed_mps=b_speed, speed_range_mps=b_range, road_after_m=road_after,
            # a turn holds: the road goes on at the previous bridge's heading
            heading_deg=_number(b, 'heading_deg', ctx,
                                bridges[-1].heading_deg if bridges else heading, 0.0, 360.0,
                                open_hi=True),
            registry_extra=tuple(extra)))
    return Route(tuple(bridges), lead_in, lat, lon, heading, road, speed, speed_range)


def load_route(path: str, defaults: dict | None = None) -> Route:
    """Route of a YAML file (RouteError: one line naming the file and the problem)."""
    import yaml
    try:
        with open(path, encoding='utf-8') as f:
            doc = yaml.safe_load(f)
    except OSError as e:
        raise RouteError(f'route_file={path!r}: cannot read it ({e.strerror})') from None
    except yaml.YAMLError as e:
        raise RouteError(f'route_file={path!r}: not YAML ({str(e).splitlines()[0]})') from None
    try:
        return parse_route(doc, defaults)
    except RouteError as e:
        raise RouteError(f'route_file={path!r}: {e}') from None


# --- geometry ------------------------------------------------------------------------------

def _legs(route: Route):
    """(s_start, length, heading) of the straight legs: per bridge the road before it and the
    bridge (its heading), then the road after the last bridge."""
    legs, s = [], 0.0
    before = route.lead_in_m
    for b in route.bridges:
        legs.append((s, before + b.span_m, b.heading_deg))
        s += before + b.span_m
        before = b.road_after_m
    legs.append((s, before, route.bridges[-1].heading_deg))
    return legs


def _leg_origins(route: Route, legs):
    """[lat, lon] of each leg's start, chained (each from the previous leg's local plane)."""
    out = [(route.lat_deg, route.lon_deg)]
    for s0, length, heading in legs[:-1]:
        lat0, lon0 = out[-1]
        h = math.radians(heading)
        lat, lon = geo.from_local_m(length * math.sin(h), length * math.cos(h), lat0, lon0)
        out.append((float(lat), float(lon)))
    return out


def latlon_at(route: Route, s_m, lateral_m=0.0):
    """(lat, lon) arrays of route distances s_m (the front axle), ``lateral_m`` to the left of
    the heading; before 0 / past the end along the first / last leg."""
    legs = _legs(route)
    origins = _leg_origins(route, legs)
    s = np.atleast_1d(np.asarray(s_m, dtype=float))
    lateral = np.broadcast_to(np.asarray(lateral_m, dtype=float), s.shape)
    starts = np.array([leg[0] for leg in legs])
    idx = np.clip(np.searchsorted(starts, s, side='right') - 1, 0, len(legs) - 1)
    lat, lon = np.empty_like(s), np.empty_like(s)
    for j in np.unique(idx):
        sel = idx == j
        s0, _, heading = legs[j]
        ue, un = math.sin(math.radians(heading)), math.cos(math.radians(heading))
        along, left = s[sel] - s0, lateral[sel]
        # left of the heading direction (ue, un) is (-un, ue)
        lat[sel], lon[sel] = geo.from_local_m(along * ue - left * un, along * un + left * ue,
                                              *origins[j])
    return lat, lon


def places(route: Route) -> tuple:
    """Each bridge's Place: route distances of entry and exit and their [lat, lon] (the exit
    is the end of the bridge's leg, the start of the next one: the same point)."""
    out, s = [], route.lead_in_m
    for b in route.bridges:
        lat, lon = latlon_at(route, [s, s + b.span_m])
        out.append(Place(b.id, s, s + b.span_m, (float(lat[0]), float(lon[0])),
                         (float(lat[1]), float(lon[1])), b.heading_deg))
        s += b.span_m + b.road_after_m
    return tuple(out)


# --- the bridge registry -------------------------------------------------------------------

def registry(route: Route) -> dict:
    """The product's bridge registry of the route: per bridge id span_m, entry, exit
    ([lat, lon]), deck_depth_m when the route names the depth, design_f1_hz / f1_band_hz when
    it gives them."""
    out = {}
    for b, p in zip(route.bridges, places(route)):
        entry = {'span_m': b.span_m, 'entry': [round(v, 9) for v in p.entry],
                 'exit': [round(v, 9) for v in p.exit]}
        if b.section.depth_given:
            entry['deck_depth_m'] = b.section.depth_m
        entry.update(dict(b.registry_extra))
        out[b.id] = entry
    return out


def registry_yaml(route: Route) -> str:
    import yaml
    head = ('# bridge registry of a bridge_pass route (cp_sim.bridge_pass.route): per bridge '
            'id span_m, entry/exit [lat, lon]\n')
    return head + yaml.safe_dump(registry(route), sort_keys=False, default_flow_style=None)


def write_registry(route: Route, path: str) -> None:
    with open(path, 'w', encoding='utf-8') as f:
        f.write(registry_yaml(route))


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog='python -m cp_sim.bridge_pass.route',
                                 description="A bridge_pass route's bridges (JSON) and its "
                                 'bridge registry.')
    ap.add_argument('route_file')
    ap.add_argument('--registry', metavar='BRIDGES.yaml', help='write the bridge registry')
    args = ap.parse_args(argv)
    try:
        route = load_route(args.route_file)
        if args.registry:
            write_registry(route, args.registry)
    except (RouteError, OSError) as e:
        print(f'route: error: {e}', file=sys.stderr)
        return 2
    print(json.dumps({'length_m': route.length_m,
                      'bridges': [vars(p) for p in places(route)]}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
