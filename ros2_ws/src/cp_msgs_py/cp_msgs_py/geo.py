"""Geodetic <-> local east/north (metres) around an anchor, for GNSS fixes near a bridge.

A bridge is tens to hundreds of metres long, so a local tangent plane at the anchor is exact to
well under a millimetre: east = (lon - lon0) * N(lat0) cos(lat0), north = (lat - lat0) * M(lat0),
with the WGS84 radii of curvature in the meridian (M) and the prime vertical (N). The simulator
publishes fixes with it (cp_sim) and the estimator maps them back (cp_estimator), so both sides
use one formula.
"""
from __future__ import annotations

import math

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)


def radii_m(lat_deg: float) -> tuple[float, float]:
    """(meridian radius M, prime-vertical radius N) in m at a latitude."""
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - _E2 * s * s)
    return WGS84_A_M * (1.0 - _E2) / w ** 3, WGS84_A_M / w


def to_local_m(lat_deg, lon_deg, lat0_deg: float, lon0_deg: float):
    """(east, north) in m of lat/lon (scalars or arrays) relative to the anchor."""
    m, n = radii_m(lat0_deg)
    lat = np.asarray(lat_deg, dtype=float)
    lon = np.asarray(lon_deg, dtype=float)
    east = np.radians(lon - lon0_deg) * n * math.cos(math.radians(lat0_deg))
    north = np.radians(lat - lat0_deg) * m
    return east, north


def from_local_m(east_m, north_m, lat0_deg: float, lon0_deg: float):
    """(lat, lon) in degrees of local (east, north) metres around the anchor."""
    m, n = radii_m(lat0_deg)
    lat = lat0_deg + np.degrees(np.asarray(north_m, dtype=float) / m)
    lon = lon0_deg + np.degrees(np.asarray(east_m, dtype=float) / (n * math.cos(math.radians(lat0_deg))))
    return lat, lon


def along_track_m(lat_deg, lon_deg, entry: tuple[float, float], exit_: tuple[float, float]):
    """(along, cross) in m of fixes relative to the line entry -> exit (lat, lon pairs):
    along = distance past the entry measured along the bridge axis, cross = signed offset
    to the left of it."""
    e, n = to_local_m(lat_deg, lon_deg, entry[0], entry[1])
    ex, nx = to_local_m(exit_[0], exit_[1], entry[0], entry[1])
    length = math.hypot(float(ex), float(nx))
    if length == 0.0:
        raise ValueError("bridge entry and exit coordinates coincide")
    ux, uy = float(ex) / length, float(nx) / length
    return e * ux + n * uy, -e * uy + n * ux
