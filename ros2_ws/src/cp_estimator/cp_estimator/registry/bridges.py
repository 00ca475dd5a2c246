"""The bridge registry (``bridges.file``, Contract v3) and the prior f1 of each bridge.

Format (YAML; ``bridges: {...}`` around it is accepted too), per bridge id:

    river_bridge:
      span_m: 32.5                      # required, (0, 500] m
      entry: [48.137000, 11.575000]     # optional, lat, lon (deg, WGS84) of the entry joint ...
      exit:  [48.137000, 11.575440]     # ... and of the exit joint (both or neither)
      design_f1_hz: 3.1                 # optional prior knowledge: the design model's f1,
      f1_band_hz: [2.0, 4.5]            #   a band f1 is known to lie in,
      deck_depth_m: 1.6                 #   the structural depth of the deck

Old forms, still read (with a ``RegistryWarning``): ``id: 15.0`` (id -> span in m, the former
``bridges.file``); the former ``gnss.registry_file`` is this form without the priors. Every
bad entry is one ``ValueError`` line naming the bridge and what to write instead.

Prior f1 (``prior_f1``): a central value and a prediction interval, from the best knowledge
given, in this order:

1. ``design_f1_hz``: f_d × [1 − 0.2, 1 + 0.2] (``DESIGN_TOLERANCE``: measured first
   frequencies of concrete bridges commonly differ from the design model's by 10–20 %, stiffer
   concrete and non-structural parts raising them), cut to ``f1_band_hz`` when both are given.
2. ``f1_band_hz``: that band, centre its geometric mean.
3. ``deck_depth_m`` d: the simply supported Euler–Bernoulli beam, f1 = (π / 2L²) √(EI / m)
   (e.g. Blevins, *Formulas for natural frequency and mode shape*, 1979, table 8-1); for a
   solid rectangular concrete section (I / A = d² / 12, E = 35 GPa, ρ = 2500 kg/m³)
   f1 = (π d / 2L²) √(E / 12ρ) ≈ 1697 d / L² Hz; interval × [0.75, 1.5] for voided slabs and
   boxes (a larger radius of gyration: higher), surfacing and parapets (mass: lower), E of
   30–45 GPa. (This is the simulator's Table-1 slab: 5.66 Hz for 15 m, d = 0.75 m.)
4. ``span_m`` alone: the road-bridge regression of Cantieni (1984, 224 Swiss road bridges;
   quoted in Paultre, Chaallal & Proulx, Can. J. Civ. Eng. 19, 1992) f1 ≈ 95.4 L^-0.933 Hz,
   interval a factor 2.5 either side (its scatter is wide: the Table-1 slab sits at 0.74 ×,
   the same 0.75 m section stretched to 25 m, a slender L/33 deck, at 0.43 ×), joined with the
   EN 1991-2 §6.4.4 bounds of railway bridges (upper 94.76 L^-0.748; lower 80 / L for 4–20 m,
   23.58 L^-0.592 for 20–100 m; DESIGN.md). For 8–40 m this gives 1.2–34 Hz (the search is cut
   to what the CP resolves, bridge_settings.py).

The prior may narrow the search (fusion/bridge_settings.py); a bridge with only a span is
searched over its wide interval and must still come out right (docs/bridge_network.md).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

KEYS = ("span_m", "entry", "exit", "design_f1_hz", "f1_band_hz", "deck_depth_m")
MAX_SPAN_M = 500.0
DESIGN_TOLERANCE = 0.20
# the deck-depth form: f1 = DEPTH_COEFF * d / L^2 (solid concrete slab, see the docstring)
DEPTH_COEFF_HZ_M = 0.5 * math.pi * math.sqrt(35e9 / (12.0 * 2500.0))
DEPTH_INTERVAL = (0.75, 1.5)
SPAN_FACTOR = 2.5


class RegistryWarning(UserWarning):
    """An old registry form, or a bridge id the registry does not know."""


@dataclass(frozen=True)
class Bridge:
    """One registry entry (the gnss FixTracker's site when entry/exit are given)."""

    bridge_id: str
    span_m: float
    entry: Optional[Tuple[float, float]] = None     # lat, lon (deg) of the entry joint
    exit: Optional[Tuple[float, float]] = None
    design_f1_hz: Optional[float] = None
    f1_band_hz: Optional[Tuple[float, float]] = None
    deck_depth_m: Optional[float] = None

    @property
    def has_site(self) -> bool:
        return self.entry is not None


@dataclass(frozen=True)
class F1Prior:
    """Prior f1 of a bridge: central value, prediction interval, and where it came from."""

    f1_hz: float
    low_hz: float
    high_hz: float
    source: str


def _number(bridge_id, key, value, lo, hi, unit, lo_open=True) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        raise ValueError(f"bridge registry: '{bridge_id}': {key}={value!r}: must be a number in "
                         f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}")
    return float(value)


def _point(bridge_id, key, value) -> Tuple[float, float]:
    try:
        lat, lon = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"bridge registry: '{bridge_id}': {key}={value!r}: must be [lat, lon] in degrees") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180):
        raise ValueError(f"bridge registry: '{bridge_id}': {key}={value!r}: lat must be in [-90, 90], "
                         f"lon in [-180, 180] degrees")
    return lat, lon


def parse_entry(bridge_id, entry) -> Bridge:
    """One bridge from its YAML value (a mapping; a bare number is the old id -> span form)."""
    bid = str(bridge_id)
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        return Bridge(bid, _number(bid, "span_m", entry, 0.0, MAX_SPAN_M, "m"))
    if not isinstance(entry, dict):
        raise ValueError(f"bridge registry: '{bid}': must be a mapping with span_m (and optionally "
                         f"{', '.join(KEYS[1:])}), got {entry!r}")
    unknown = sorted(str(k) for k in entry if k not in KEYS)
    if unknown:
        raise ValueError(f"bridge registry: '{bid}': unknown key '{unknown[0]}' (allowed: {', '.join(KEYS)})")
    if ("entry" in entry) != ("exit" in entry):
        raise ValueError(f"bridge registry: '{bid}' needs entry: [lat, lon] and exit: [lat, lon] together "
                         f"(only {'entry' if 'entry' in entry else 'exit'} given)")
    if "span_m" not in entry:
        raise ValueError(f"bridge registry: '{bid}': span_m missing (required: the span in m)")
    span = _number(bid, "span_m", entry["span_m"], 0.0, MAX_SPAN_M, "m")
    p0 = p1 = None
    if "entry" in entry:
        p0, p1 = _point(bid, "entry", entry["entry"]), _point(bid, "exit", entry["exit"])
        if p0 == p1:
            raise ValueError(f"bridge registry: '{bid}': entry and exit coincide ({list(p0)})")
    design = _number(bid, "design_f1_hz", entry["design_f1_hz"], 0.0, 100.0, "Hz") \
        if "design_f1_hz" in entry else None
    band = None
    if "f1_band_hz" in entry:
        b = entry["f1_band_hz"]
        if not (isinstance(b, (list, tuple)) and len(b) == 2):
            raise ValueError(f"bridge registry: '{bid}': f1_band_hz={b!r}: must be [low, high] in Hz")
        lo = _number(bid, "f1_band_hz low", b[0], 0.0, 100.0, "Hz")
        hi = _number(bid, "f1_band_hz high", b[1], 0.0, 100.0, "Hz")
        if not lo < hi:
            raise ValueError(f"bridge registry: '{bid}': f1_band_hz={list(b)!r}: must be increasing (low < high)")
        band = (lo, hi)
        if design is not None and not lo <= design <= hi:
            raise ValueError(f"bridge registry: '{bid}': design_f1_hz={design:g} is outside f1_band_hz={list(b)!r}")
    depth = _number(bid, "deck_depth_m", entry["deck_depth_m"], 0.0, min(20.0, span), "m") \
        if "deck_depth_m" in entry else None
    return Bridge(bid, span, p0, p1, design, band, depth)


def parse_bridges(data, source: str = "bridge registry") -> Dict[str, Bridge]:
    """{id: Bridge} from parsed YAML; one-line ValueError for a bad entry, RegistryWarning for
    the old id -> span form."""
    if isinstance(data, dict) and isinstance(data.get("bridges"), dict):
        data = data["bridges"]
    if not isinstance(data, dict) or not data:
        raise ValueError("bridge registry: must map bridge ids to {span_m: metres, entry, exit, "
                         "design_f1_hz, f1_band_hz, deck_depth_m}")
    out = {str(k): parse_entry(k, v) for k, v in data.items()}
    old = [str(k) for k, v in data.items() if not isinstance(v, dict)]
    if old:
        warnings.warn(f"{source}: '{old[0]}: {data[old[0]]}' is the old id -> length form; write "
                      f"'{old[0]}: {{span_m: {data[old[0]]}}}' (Contract v3)", RegistryWarning, stacklevel=2)
    return out


def load_bridges(path: str, parameter: str = "bridges.file") -> Dict[str, Bridge]:
    """The registry in a YAML file; errors start with the parameter and the path."""
    from cp_msgs_py.cli import read_yaml
    try:
        return parse_bridges(read_yaml(path), f"{parameter}={path!r}")
    except ValueError as exc:
        raise ValueError(f"{parameter}={path!r}: {exc}") from None


def warn_unknown(bridge_id: str, known) -> None:
    """A bridge id seen in the data that the registry does not name: a warning, not an error
    (its crossings are reported as such by the segmenter)."""
    warnings.warn(f"bridge id '{bridge_id}' is not in the bridge registry (known: "
                  f"{', '.join(sorted(known)) or 'none'}): its crossings are not analysed",
                  RegistryWarning, stacklevel=2)


def span_regression_hz(span_m: float) -> float:
    """Cantieni (1984): f1 ≈ 95.4 L^-0.933 Hz for road bridges."""
    return 95.4 * span_m ** -0.933


def en1991_bounds_hz(span_m: float) -> Tuple[float, float]:
    """EN 1991-2 §6.4.4 (railway bridges, 4–100 m): (lower, upper) limit of f1 in Hz."""
    upper = 94.76 * span_m ** -0.748
    lower = 80.0 / span_m if span_m <= 20.0 else 23.58 * span_m ** -0.592
    return lower, upper


def prior_f1(bridge: Bridge) -> F1Prior:
    """The prior f1 and its prediction interval (the order of the module docstring)."""
    if bridge.design_f1_hz is not None:
        f = bridge.design_f1_hz
        lo, hi = f * (1 - DESIGN_TOLERANCE), f * (1 + DESIGN_TOLERANCE)
        if bridge.f1_band_hz is not None:
            lo, hi = max(lo, bridge.f1_band_hz[0]), min(hi, bridge.f1_band_hz[1])
        return F1Prior(f, lo, hi, f"design_f1_hz ± {100 * DESIGN_TOLERANCE:g} %")
    if bridge.f1_band_hz is not None:
        lo, hi = bridge.f1_band_hz
        return F1Prior(math.sqrt(lo * hi), lo, hi, "f1_band_hz")
    L = bridge.span_m
    if bridge.deck_depth_m is not None:
        f = DEPTH_COEFF_HZ_M * bridge.deck_depth_m / L ** 2
        return F1Prior(f, f * DEPTH_INTERVAL[0], f * DEPTH_INTERVAL[1], "solid slab 1697 d / L^2")
    f = span_regression_hz(L)
    en_lo, en_hi = en1991_bounds_hz(L)
    return F1Prior(f, min(f / SPAN_FACTOR, en_lo), max(f * SPAN_FACTOR, en_hi),
                   "span: 95.4 L^-0.933 (Cantieni) x/÷ 2.5, with EN 1991-2 bounds")
