"""``ros2 run cp_sim modes`` — natural frequencies of the FE bridge, intact or cracked, as JSON.

Prints {"frequencies_hz": [...], "analytic_intact_hz": [...], "bridge": {...}, "crack": {...}|null}.
Bad input: one line on stderr naming the parameter, its value and the allowed range; exit 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Optional, Sequence

from cp_sim.model.bridge_fe import BridgeParams, analytic_frequencies_hz, natural_frequencies_hz
from cp_sim.model.damage import Crack, half_width_m

_DESCRIPTION = """\
Natural frequencies of the simply supported Euler-Bernoulli FE bridge (Hermite elements,
consistent mass), optionally with a crack modelled as a linear loss of flexural rigidity
around the crack (Sinha et al. 2002, paper Eq. 1): I_c = I_0 (1 - depth)^3 at the crack,
back to I_0 at +/- half-width (default 1.5 x section depth). Defaults are the paper's
Table 1 bridge (f1 = 5.659 Hz). Output is one JSON object on stdout.
"""

_EPILOG = """\
examples:
  modes                                   # intact Table 1 bridge, 5 modes
  modes --crack-depth 0.4                 # 40 % crack at midspan
  modes --crack-location 0.75 --crack-depth 0.2 --n-modes 3
"""


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as one line and exit code 2 (no usage dump needed)."""

    def error(self, message):
        sys.stderr.write(f"modes: error: {message} (see modes --help)\n")
        raise SystemExit(2)


def _build_parser() -> argparse.ArgumentParser:
    d = BridgeParams()
    p = _Parser(prog="modes", description=_DESCRIPTION, epilog=_EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--crack-location", type=float, default=None, metavar="FRAC",
                   help="crack position as a fraction of the span, in (0, 1); default 0.5 "
                        "when --crack-depth is given")
    p.add_argument("--crack-depth", type=float, default=None, metavar="FRAC",
                   help="crack depth as a fraction of the section depth, in [0, 1); no crack if omitted")
    p.add_argument("--crack-half-width", type=float, default=None, metavar="M",
                   help="half-width of the stiffness-loss zone in m (> 0); default 1.5 x section depth")
    p.add_argument("--length", type=float, default=d.length_m, metavar="M", help=f"span in m (default {d.length_m})")
    p.add_argument("--n-elements", type=int, default=d.n_elements, metavar="N",
                   help=f"number of beam elements, 2..2000 (default {d.n_elements})")
    p.add_argument("--youngs-modulus", type=float, default=d.youngs_modulus_pa, metavar="PA",
                   help=f"Young's modulus in Pa (default {d.youngs_modulus_pa:g})")
    p.add_argument("--area", type=float, default=d.area_m2, metavar="M2",
                   help=f"cross-section area in m^2 (default {d.area_m2})")
    p.add_argument("--inertia", type=float, default=d.inertia_m4, metavar="M4",
                   help=f"second moment of area in m^4 (default {d.inertia_m4})")
    p.add_argument("--density", type=float, default=d.density_kg_per_m3, metavar="KG_M3",
                   help=f"density in kg/m^3 (default {d.density_kg_per_m3:g})")
    p.add_argument("--section-depth", type=float, default=d.section_depth_m, metavar="M",
                   help=f"section depth in m, sets the default crack zone (default {d.section_depth_m})")
    p.add_argument("--n-modes", type=int, default=5, metavar="N", help="number of modes to report (default 5)")
    return p


# Validation messages name dataclass fields ("length_m=-1: ..."); show them as CLI flags.
_FIELD_TO_FLAG = {
    "length_m": "--length", "n_elements": "--n-elements", "youngs_modulus_pa": "--youngs-modulus",
    "area_m2": "--area", "inertia_m4": "--inertia", "density_kg_per_m3": "--density",
    "section_depth_m": "--section-depth", "damping_ratio": "--damping-ratio",
    "crack_location": "--crack-location", "crack_depth": "--crack-depth",
    "crack_half_width": "--crack-half-width", "n-modes": "--n-modes",
}


def _as_flag(message: str) -> str:
    name, sep, rest = message.partition("=")
    if sep and name in _FIELD_TO_FLAG:
        return f"{_FIELD_TO_FLAG[name]} {rest}"
    return message


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _attach_negative_values(argv: Sequence[str]) -> list:
    """``--flag -3.5e9`` -> ``--flag=-3.5e9``: argparse takes '-3.5e9' for an option
    (it only recognises plain negative numbers like -1), and the range check would never
    see the value."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if (a.startswith("--") and "=" not in a and i + 1 < len(argv)
                and argv[i + 1].startswith("-") and _is_number(argv[i + 1])):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = _attach_negative_values(list(sys.argv[1:] if argv is None else argv))
    try:
        args = _build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error already reported on one line (2)
        return int(exc.code or 0)
    try:
        bridge = BridgeParams(length_m=args.length, n_elements=args.n_elements,
                              youngs_modulus_pa=args.youngs_modulus, area_m2=args.area,
                              inertia_m4=args.inertia, density_kg_per_m3=args.density,
                              section_depth_m=args.section_depth)
        crack = None
        if args.crack_depth is not None or args.crack_location is not None or args.crack_half_width is not None:
            crack = Crack(location_frac=0.5 if args.crack_location is None else args.crack_location,
                          depth_frac=0.0 if args.crack_depth is None else args.crack_depth,
                          zone_half_width_m=args.crack_half_width)
        n_free = 2 * bridge.n_elements
        if not 1 <= args.n_modes <= n_free:
            raise ValueError(f"n-modes={args.n_modes}: must be in [1, {n_free}] for {bridge.n_elements} elements")
        freqs = natural_frequencies_hz(bridge, crack, args.n_modes)
    except ValueError as exc:
        sys.stderr.write(f"modes: error: {_as_flag(str(exc))}\n")
        return 2
    out = {
        "frequencies_hz": [round(float(f), 6) for f in freqs],
        "analytic_intact_hz": [round(float(f), 6) for f in analytic_frequencies_hz(bridge, args.n_modes)],
        "bridge": dataclasses.asdict(bridge),
        "crack": None if crack is None else {**dataclasses.asdict(crack),
                                             "zone_half_width_m": half_width_m(bridge, crack)},
    }
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
