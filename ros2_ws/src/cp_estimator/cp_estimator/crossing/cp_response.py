"""Contact-point (CP) acceleration from in-vehicle accelerations (paper Eqs 2–6).

Quarter car, Eq. 2 (axle row, Eq. 3):
    Mw ÿW + cV(ẏW − ẏV) + kV(yW − yV) + kT yW = kT u_cp
Solving for u_cp (Eq. 4) and differentiating twice gives Eq. 5:
    ü_cp = (Mw/kT) d²ÿW/dt² + (cV/kT)(dÿW/dt − dÿV/dt) + (kV/kT)(ÿW − ÿV) + ÿW

Summed form (same model, body row of Eq. 2: Mv ÿV = −cV(ẏV − ẏW) − kV(yV − yW)):
    u_cp = yW + (Mw ÿW + Mv ÿV)/kT
    ü_cp = ÿW + (Mw d²ÿW/dt² + Mv d²ÿV/dt²)/kT
It needs Mv instead of kV, cV, and no first derivatives; it is an exact
identity for the model, so it cross-checks Eq. 5.

Sprung mass (Yang et al. 2020, Eq. 6): one mass Mw on a tyre spring kT:
    ü_cp = ÿW + (Mw/kT) d²ÿW/dt²

All inputs are accelerations with gravity/offset already removed, in m/s²;
derivatives in m/s³ and m/s⁴ (see ``derivatives.band_limited_derivatives``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FORMULAS = ("eq5", "summed", "eq6")


def check_fields(obj, positive, non_negative) -> None:
    """ValueError naming the first field of ``obj`` that is not finite and > 0 (``positive``)
    or >= 0 (``non_negative``)."""
    for names, ok, rng in ((positive, lambda v: v > 0.0, "> 0"), (non_negative, lambda v: v >= 0.0, ">= 0")):
        for name in names:
            v = getattr(obj, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not (np.isfinite(v) and ok(v)):
                raise ValueError(f"{name}={v!r}: must be finite and {rng}")


@dataclass(frozen=True)
class QuarterCar:
    """Quarter-car properties; defaults are the paper's Table 2 (Cebon 1999)."""

    body_mass_kg: float = 8900.0
    axle_mass_kg: float = 1100.0
    suspension_stiffness_n_per_m: float = 2.0e6
    suspension_damping_n_s_per_m: float = 4.0e4
    tyre_stiffness_n_per_m: float = 3.5e6

    def __post_init__(self) -> None:
        check_fields(self, ("body_mass_kg", "axle_mass_kg", "suspension_stiffness_n_per_m",
                            "tyre_stiffness_n_per_m"), ("suspension_damping_n_s_per_m",))

    def scaled(self, **factors: float) -> "QuarterCar":
        """Copy with fields multiplied, e.g. ``scaled(tyre_stiffness_n_per_m=1.2)``."""
        kw = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k, f in factors.items():
            if k not in kw:
                raise ValueError(f"{k}: not a QuarterCar field; allowed {tuple(kw)}")
            kw[k] = kw[k] * f
        return QuarterCar(**kw)

    def natural_frequencies_hz(self) -> tuple[float, float]:
        """Undamped body-bounce and axle-hop frequencies of Eq. 2 (fixed contact point)."""
        m = np.diag([self.body_mass_kg, self.axle_mass_kg])
        kv, kt = self.suspension_stiffness_n_per_m, self.tyre_stiffness_n_per_m
        k = np.array([[kv, -kv], [-kv, kv + kt]])
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(m, k)).real)
        f = np.sqrt(w2) / (2.0 * np.pi)
        return float(f[0]), float(f[1])


def _same_shape(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    out = tuple(np.asarray(a, dtype=float) for a in arrays)
    shape = out[0].shape
    for a in out[1:]:
        if a.shape != shape:
            raise ValueError(f"arrays: all must have shape {shape}, got {a.shape}")
    return out


def cp_eq5(
    axle_acc: np.ndarray,
    axle_jerk: np.ndarray,
    axle_snap: np.ndarray,
    body_acc: np.ndarray,
    body_jerk: np.ndarray,
    vehicle: QuarterCar = QuarterCar(),
) -> np.ndarray:
    """Eq. 5: ü_cp = (Mw/kT)d²ÿW + (cV/kT)(dÿW − dÿV) + (kV/kT)(ÿW − ÿV) + ÿW  [m/s²]."""
    aw, jw, sw, av, jv = _same_shape(axle_acc, axle_jerk, axle_snap, body_acc, body_jerk)
    kt = vehicle.tyre_stiffness_n_per_m
    return (
        (vehicle.axle_mass_kg / kt) * sw
        + (vehicle.suspension_damping_n_s_per_m / kt) * (jw - jv)
        + (vehicle.suspension_stiffness_n_per_m / kt) * (aw - av)
        + aw
    )


def cp_summed(
    axle_acc: np.ndarray,
    axle_snap: np.ndarray,
    body_snap: np.ndarray,
    vehicle: QuarterCar = QuarterCar(),
) -> np.ndarray:
    """Summed form: ü_cp = ÿW + (Mw d²ÿW/dt² + Mv d²ÿV/dt²)/kT  [m/s²]."""
    aw, sw, sv = _same_shape(axle_acc, axle_snap, body_snap)
    kt = vehicle.tyre_stiffness_n_per_m
    return aw + (vehicle.axle_mass_kg * sw + vehicle.body_mass_kg * sv) / kt


def cp_eq6(
    axle_acc: np.ndarray,
    axle_snap: np.ndarray,
    axle_mass_kg: float = 1100.0,
    tyre_stiffness_n_per_m: float = 3.5e6,
) -> np.ndarray:
    """Eq. 6 (sprung mass): ü_cp = ÿW + (Mw/kT) d²ÿW/dt²  [m/s²]."""
    for name, v in (("axle_mass_kg", axle_mass_kg), ("tyre_stiffness_n_per_m", tyre_stiffness_n_per_m)):
        if not (np.isfinite(v) and v > 0.0):
            raise ValueError(f"{name}={v!r}: must be finite and > 0")
    aw, sw = _same_shape(axle_acc, axle_snap)
    return aw + (axle_mass_kg / tyre_stiffness_n_per_m) * sw


def cp_from_derivatives(
    formula: str,
    axle: tuple[np.ndarray, np.ndarray, np.ndarray],
    body: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    vehicle: QuarterCar = QuarterCar(),
) -> np.ndarray:
    """Dispatch on ``formula`` ('eq5' | 'summed' | 'eq6') with (acc, jerk, snap) tuples.

    For 'eq6' the sprung mass is taken as Mw on kT of ``vehicle`` (the paper's
    comparison uses the same Mw and kT as the quarter car); ``body`` may be None.
    """
    if formula not in FORMULAS:
        raise ValueError(f"formula={formula!r}: must be one of {FORMULAS}")
    aw, jw, sw = axle
    if formula == "eq6":
        return cp_eq6(aw, sw, vehicle.axle_mass_kg, vehicle.tyre_stiffness_n_per_m)
    if body is None:
        raise ValueError(f"body: required for formula={formula!r}")
    av, jv, sv = body
    if formula == "eq5":
        return cp_eq5(aw, jw, sw, av, jv, vehicle)
    return cp_summed(aw, sw, sv, vehicle)
