"""Settings of the parametric study (``ros2 run cp_sim study``), validated once.

Defaults are the paper's grid: speeds 1–10 m/s, crack depth 0–40 % in 5 % steps at
midspan and at ¾ span, ISO 8608 class A with Gd(n0) = 32e-6 m³ as the paper states it,
800 mm rigid disk, 2 % noise, 2 % bridge damping; 3 road realisations per case.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from typing import Tuple

WHEELS = ("point", "patch", "disk")


def _default_speeds() -> Tuple[float, ...]:
    return tuple(float(v) for v in range(1, 11))


def _default_depths() -> Tuple[float, ...]:
    return tuple(round(0.05 * i, 2) for i in range(9))


@dataclass(frozen=True)
class StudyConfig:
    """One study run. Units: m/s, fractions (depth of section, location of span), m³."""

    speeds_mps: Tuple[float, ...] = field(default_factory=_default_speeds)
    depths: Tuple[float, ...] = field(default_factory=_default_depths)
    locations: Tuple[float, ...] = (0.5, 0.75)
    seeds: Tuple[int, ...] = (0, 1, 2)
    jobs: int = 0                      # 0 = all cores
    noise_ratio: float = 0.02
    gd_n0_m3: float = 32e-6
    wheel_model: str = "disk"
    wheel_diameter_m: float = 0.8
    damping_ratio: float = 0.02
    reference_speed_mps: float = 0.5   # survey pass of the road-reference method
    success_tolerance: float = 0.02    # |f − f1_true| / f1_true for a success
    figures: bool = True

    def __post_init__(self):
        def each(name, values, lo, hi, unit, lo_open=False):
            if len(values) == 0:
                raise ValueError(f"{name}: needs at least one value")
            for v in values:
                ok = (lo < v if lo_open else lo <= v) and v <= hi
                if not ok or v != v:
                    b = "(" if lo_open else "["
                    raise ValueError(f"{name} {v:g}: each value must be in {b}{lo:g}, {hi:g}] {unit}".rstrip())
        each("--speeds", self.speeds_mps, 0.1, 40.0, "m/s")
        each("--depths", self.depths, 0.0, 0.9, "(fraction of section depth)")
        each("--locations", self.locations, 0.05, 0.95, "(fraction of span)")
        for s in self.seeds:
            if not isinstance(s, int) or not 0 <= s <= 2**31 - 1:
                raise ValueError(f"--seeds {s}: each seed must be an integer in [0, 2147483647]")
        if not self.seeds:
            raise ValueError("--seeds: needs at least one value")
        for flag, vals in (("--speeds", self.speeds_mps), ("--depths", self.depths),
                           ("--locations", self.locations), ("--seeds", self.seeds)):
            if len(set(vals)) != len(vals):
                raise ValueError(f"{flag} {','.join(f'{v:g}' for v in vals)}: values must be distinct")
        if not isinstance(self.jobs, int) or not 0 <= self.jobs <= 256:
            raise ValueError(f"--jobs {self.jobs}: must be an integer in [0, 256] (0 = all cores)")
        if not 0.0 <= self.noise_ratio <= 1.0:
            raise ValueError(f"--noise {self.noise_ratio:g}: must be in [0, 1] (fraction of signal rms)")
        if not 0.0 <= self.gd_n0_m3 <= 1e-2:
            raise ValueError(f"--gd-n0 {self.gd_n0_m3:g}: must be in [0, 0.01] m^3 (class A = 32e-6)")
        if self.wheel_model not in WHEELS:
            raise ValueError(f"--wheel {self.wheel_model}: must be one of {', '.join(WHEELS)}")
        if not 0.05 <= self.wheel_diameter_m <= 5.0:
            raise ValueError(f"--wheel-diameter {self.wheel_diameter_m:g}: must be in [0.05, 5] m")
        if not 0.0 <= self.damping_ratio < 1.0:
            raise ValueError(f"--damping {self.damping_ratio:g}: must be in [0, 1) (fraction of critical)")
        if not 0.05 <= self.reference_speed_mps <= 0.8:
            raise ValueError(f"--reference-speed {self.reference_speed_mps:g}: must be in [0.05, 0.8] m/s "
                             "(bridge f1 / speed must stay above the 6 cycles/m spatial stop edge)")
        if not 0.0 < self.success_tolerance < 1.0:
            raise ValueError(f"--tolerance {self.success_tolerance:g}: must be in (0, 1)")

    @property
    def n_jobs(self) -> int:
        return self.jobs if self.jobs > 0 else max(1, os.cpu_count() or 1)

    def damage_cases(self):
        """[(location or None, depth)]: the intact bridge once, then each location × depth > 0."""
        cases = [(None, 0.0)]  # the intact bridge is the depth-0 point of every damage curve
        for loc in self.locations:
            for d in self.depths:
                if d > 0.0:
                    cases.append((float(loc), float(d)))
        return cases


YAML_KEYS = {f.name for f in fields(StudyConfig)}
