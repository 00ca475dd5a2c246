"""Crack model: local loss of flexural rigidity (Sinha et al. 2002; paper Eq. 1, Fig. 2).

A crack of depth δ (fraction of the section depth h) at ζc reduces the second moment of
area at the crack to that of the equivalent rectangular section of depth h(1 − δ):

    I_c = I_0 (1 − δ)³

and EI varies linearly from E·I_0 at ζ1 = ζc − l_c and ζ2 = ζc + l_c to E·I_c at ζc
(Eq. 1). Sinha et al. (2002) take the influence length l_c = 1.5 h either side of the
crack; that is our default ``zone_half_width_m`` (1.125 m for the 0.75 m slab). Where the
zone would reach past a support it is simply cut off there (EI(x) is only evaluated on
[0, L]).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

# Sinha et al. (2002): stiffness loss spreads over 1.5 × section depth each side.
SINHA_HALF_WIDTH_PER_DEPTH = 1.5


@dataclass(frozen=True)
class Crack:
    """One crack: location and depth as fractions of span and section depth."""

    location_frac: float = 0.5
    depth_frac: float = 0.0
    zone_half_width_m: Optional[float] = None  # None → 1.5 × section depth (Sinha)

    def __post_init__(self):
        if not np.isfinite(self.location_frac) or not 0.0 < self.location_frac < 1.0:
            raise ValueError(f"crack_location={self.location_frac!r}: must be in (0, 1) (fraction of span)")
        if not np.isfinite(self.depth_frac) or not 0.0 <= self.depth_frac < 1.0:
            raise ValueError(f"crack_depth={self.depth_frac!r}: must be in [0, 1) (fraction of section depth)")
        if self.zone_half_width_m is not None and (
                not np.isfinite(self.zone_half_width_m) or self.zone_half_width_m <= 0):
            raise ValueError(f"crack_half_width={self.zone_half_width_m!r}: must be a number > 0 (m), or unset")


def half_width_m(bridge, crack: Crack) -> float:
    """l_c: the given half-width, or Sinha's 1.5 × section depth."""
    if crack.zone_half_width_m is not None:
        return float(crack.zone_half_width_m)
    return SINHA_HALF_WIDTH_PER_DEPTH * bridge.section_depth_m


def kink_points_m(bridge, crack: Crack):
    """(ζ1, ζc, ζ2): where EI(x) changes slope (used to split the element integration)."""
    zc = crack.location_frac * bridge.length_m
    lc = half_width_m(bridge, crack)
    return (zc - lc, zc, zc + lc)


def flexural_rigidity_n_m2(bridge, crack: Optional[Crack], x_m) -> np.ndarray:
    """EI_e(x) of paper Eq. 1, vectorised over x. ``crack=None`` → uniform E I_0."""
    x = np.asarray(x_m, dtype=float)
    ei0 = bridge.youngs_modulus_pa * bridge.inertia_m4
    if crack is None or crack.depth_frac == 0.0:
        return np.full_like(x, ei0)
    z1, zc, z2 = kink_points_m(bridge, crack)
    ic = bridge.inertia_m4 * (1.0 - crack.depth_frac) ** 3
    drop = bridge.youngs_modulus_pa * (bridge.inertia_m4 - ic)
    # Linear from 1 at ζc to 0 at ζ1/ζ2 (both sides have the same half-width).
    frac = np.clip(1.0 - np.abs(x - zc) / (z2 - zc), 0.0, 1.0)
    return ei0 - drop * frac
