"""Vehicle models (paper Table 2, Eq. 2, Fig. 3; sprung mass of Fig. 12; a two-axle half car).

Displacements are about the static equilibrium on flat rigid ground, z up. Every model
exposes the same small interface to the solver (vbi.py):

* ``mass_matrix()``, ``damping_matrix_without_tyre()``, ``stiffness_matrix_without_tyre()``
  — vehicle DOFs only, the tyres excluded (the solver couples each to its contact point);
* per axle j (front first): ``axle_offsets_m`` (along the track, relative to the front
  axle: 0, −wheelbase), ``tyre_dofs`` (the vehicle DOF the tyre spring acts on),
  ``tyre_stiffnesses_n_per_m``, ``tyre_dampings_n_s_per_m``, ``static_axle_loads_n(g)``
  (the static tyre force W_j), ``body_dofs`` (the body point above the axle, or None);
* single-axle models keep ``tyre_stiffness_n_per_m``, ``tyre_damping_n_s_per_m`` (the tyre
  DOF is the last one) and ``gross_weight_n(g)`` (= the one static tyre force).

Half car (``HalfCar``) — two axles (each as a QuarterCar's) under one rigid body in bounce
and pitch. DOFs y = (yF, yR, wF, wR): the body points above the front and rear axles (where the body
IMUs sit, so they read them directly) and the two axles. With a = front axle to CG,
b = CG to rear axle, l = a + b, body CG heave yc = (b yF + a yR)/l and pitch (nose up)
θ = (yF − yR)/l, the body's kinetic energy ½ M ẏc² + ½ J θ̇² gives the body mass matrix in
body-point coordinates (``body_mass_matrix()``)

    Mb = M/l² [b², ab; ab, a²] + J/l² [1, −1; −1, 1]

which is diagonal, diag(M b/l, M a/l), exactly when J = M a b (dynamic index r²/(ab) = 1,
r = radius of gyration): then each end is the paper's quarter car with body mass M b/l
(8900 kg for the default 17800 kg, CG midway). Each axle j has its own Mw_j, kV_j, cV_j
(between body point j and axle j) and kT_j (between axle and road); by default both are
the Table 2 values. Static tyre loads: W_F = M g b/l + Mw_F g, W_R = M g a/l + Mw_R g.

Eq. 5 per axle holds for ANY pitch inertia: it uses only the axle equation
    Mw_j ẅj + cV_j(ẇj − ẏj) + kV_j(wj − yj) = kT_j (u_cp,j − wj),
whose suspension force is set by the body point yj above that axle, whatever the body does.
The "summed" form u_cp,j = wj + (Mw_j ẅj + (Mb ÿ)_j)/kT_j needs the body row j of Mb, i.e. the
general force split (Mb ÿ)_j = Mb[j, F] ÿF + Mb[j, R] ÿR — both body IMUs unless the
dynamic index is 1.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg


def _check(name, value, allow_zero=False):
    ok = np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}={value!r}: must be a finite number {rng}")


@dataclass(frozen=True)
class QuarterCar:
    """Two-DOF quarter car: body Mv on suspension (kV, cV) on axle Mw on tyre kT (Table 2).

    DOFs (yV, yW). Paper Eq. 2:
        [Mv 0; 0 Mw] ÿ + [cV −cV; −cV cV] ẏ + [kV −kV; −kV kV+kT] y = [0; kT u_cp]
    """

    body_mass_kg: float = 8900.0
    axle_mass_kg: float = 1100.0
    suspension_stiffness_n_per_m: float = 2e6
    suspension_damping_n_s_per_m: float = 4e4
    tyre_stiffness_n_per_m: float = 3.5e6

    def __post_init__(self):
        _check("body_mass_kg", self.body_mass_kg)
        _check("axle_mass_kg", self.axle_mass_kg)
        _check("suspension_stiffness_n_per_m", self.suspension_stiffness_n_per_m)
        _check("suspension_damping_n_s_per_m", self.suspension_damping_n_s_per_m, allow_zero=True)
        _check("tyre_stiffness_n_per_m", self.tyre_stiffness_n_per_m)

    n_dof = 2
    tyre_damping_n_s_per_m = 0.0  # the paper's tyre is a pure spring
    axle_offsets_m = (0.0,)
    tyre_dofs = (1,)
    body_dofs = (0,)

    @property
    def tyre_stiffnesses_n_per_m(self):
        return (float(self.tyre_stiffness_n_per_m),)

    @property
    def tyre_dampings_n_s_per_m(self):
        return (0.0,)

    def static_axle_loads_n(self, gravity_mps2: float = 9.80665):
        return (self.gross_weight_n(gravity_mps2),)

    @property
    def total_mass_kg(self) -> float:
        return self.body_mass_kg + self.axle_mass_kg

    def gross_weight_n(self, gravity_mps2: float = 9.80665) -> float:
        return self.total_mass_kg * gravity_mps2

    def mass_matrix(self) -> np.ndarray:
        return np.diag([self.body_mass_kg, self.axle_mass_kg])

    def damping_matrix_without_tyre(self) -> np.ndarray:
        c = self.suspension_damping_n_s_per_m
        return np.array([[c, -c], [-c, c]])

    def stiffness_matrix_without_tyre(self) -> np.ndarray:
        k = self.suspension_stiffness_n_per_m
        return np.array([[k, -k], [-k, k]])

    def matrices(self):
        """(M, C, K) of paper Eq. 2, tyre included in K."""
        K = self.stiffness_matrix_without_tyre().copy()
        K[-1, -1] += self.tyre_stiffness_n_per_m
        return self.mass_matrix(), self.damping_matrix_without_tyre(), K

    def undamped_frequencies_hz(self) -> np.ndarray:
        """Body bounce and axle hop on rigid ground (1.887 and 11.35 Hz for Table 2)."""
        M, _, K = self.matrices()
        return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)) / (2 * np.pi)


@dataclass(frozen=True)
class SprungMass:
    """Single DOF of Fig. 12 (Yang et al. 2020): mass Mw on the tyre spring kT (+ dashpot)."""

    mass_kg: float = 1100.0
    stiffness_n_per_m: float = 3.5e6
    damping_n_s_per_m: float = 0.0

    def __post_init__(self):
        _check("mass_kg", self.mass_kg)
        _check("stiffness_n_per_m", self.stiffness_n_per_m)
        _check("damping_n_s_per_m", self.damping_n_s_per_m, allow_zero=True)

    n_dof = 1
    axle_offsets_m = (0.0,)
    tyre_dofs = (0,)
    body_dofs = (None,)

    @property
    def tyre_stiffnesses_n_per_m(self):
        return (float(self.stiffness_n_per_m),)

    @property
    def tyre_dampings_n_s_per_m(self):
        return (float(self.damping_n_s_per_m),)

    def static_axle_loads_n(self, gravity_mps2: float = 9.80665):
        return (self.gross_weight_n(gravity_mps2),)

    @property
    def tyre_stiffness_n_per_m(self) -> float:
        return self.stiffness_n_per_m

    @property
    def tyre_damping_n_s_per_m(self) -> float:
        return self.damping_n_s_per_m

    @property
    def total_mass_kg(self) -> float:
        return self.mass_kg

    def gross_weight_n(self, gravity_mps2: float = 9.80665) -> float:
        return self.mass_kg * gravity_mps2

    def mass_matrix(self) -> np.ndarray:
        return np.array([[self.mass_kg]])

    def damping_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((1, 1))

    def stiffness_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((1, 1))

    def undamped_frequencies_hz(self) -> np.ndarray:
        return np.array([np.sqrt(self.stiffness_n_per_m / self.mass_kg) / (2 * np.pi)])


@dataclass(frozen=True)
class MovingForce:
    """A constant downward force and no vehicle DOFs (Frýba's moving-load check)."""

    force_n: float = 98.1e3

    def __post_init__(self):
        _check("force_n", self.force_n, allow_zero=True)

    n_dof = 0
    tyre_stiffness_n_per_m = 0.0
    tyre_damping_n_s_per_m = 0.0
    axle_offsets_m = (0.0,)
    tyre_dofs = (None,)   # the force acts on the bridge only
    body_dofs = (None,)
    tyre_stiffnesses_n_per_m = (0.0,)
    tyre_dampings_n_s_per_m = (0.0,)

    def static_axle_loads_n(self, gravity_mps2: float = 9.80665):
        return (self.gross_weight_n(gravity_mps2),)

    def gross_weight_n(self, gravity_mps2: float = 9.80665) -> float:
        return self.force_n

    def mass_matrix(self) -> np.ndarray:
        return np.zeros((0, 0))

    def damping_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((0, 0))

    def stiffness_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((0, 0))


@dataclass(frozen=True)
class HalfCar:
    """Two-axle vehicle: rigid body (bounce + pitch) on two axles (module docstring).

    DOFs (yF, yR, wF, wR): body points above the front / rear axle, front / rear axle.
    ``front_axle_to_cg_m`` None = CG midway (a = b = wheelbase/2). Pitch inertia: explicit
    ``pitch_inertia_kg_m2``, else J = dynamic_index · M a b (``dynamic_index`` default 1:
    each end is the paper's quarter car, Eq. 5 per axle with the body IMU above that axle).

    Per axle: the unprefixed axle fields are the FRONT axle; each ``rear_*`` field is the
    rear axle's value, None = the same as the front (so the default is two Table 2 axles,
    and a real truck — front ≈ 5 t, rear ≈ 12 t on the road — is e.g. ``HalfCar(
    body_mass_kg=15500, pitch_inertia_kg_m2=51000, front_axle_to_cg_m=2.84, axle_mass_kg=700,
    rear_axle_mass_kg=1400, ...)``). The per-axle tuples (front, rear) are ``axle_masses_kg``,
    ``suspension_stiffnesses_n_per_m``, ``suspension_dampings_n_s_per_m`` and
    ``tyre_stiffnesses_n_per_m``. The tyres are pure springs (the paper's).
    """

    body_mass_kg: float = 17800.0
    axle_mass_kg: float = 1100.0
    suspension_stiffness_n_per_m: float = 2e6
    suspension_damping_n_s_per_m: float = 4e4
    tyre_stiffness_n_per_m: float = 3.5e6
    wheelbase_m: float = 4.0
    front_axle_to_cg_m: Optional[float] = None
    pitch_inertia_kg_m2: Optional[float] = None
    dynamic_index: float = 1.0
    rear_axle_mass_kg: Optional[float] = None
    rear_suspension_stiffness_n_per_m: Optional[float] = None
    rear_suspension_damping_n_s_per_m: Optional[float] = None
    rear_tyre_stiffness_n_per_m: Optional[float] = None

    def __post_init__(self):
        _check("body_mass_kg", self.body_mass_kg)
        for name, zero in (("axle_mass_kg", False), ("suspension_stiffness_n_per_m", False),
                           ("suspension_damping_n_s_per_m", True), ("tyre_stiffness_n_per_m", False)):
            _check(name, getattr(self, name), allow_zero=zero)
            rear = getattr(self, "rear_" + name)
            if rear is not None:  # None: the same as the front axle
                _check("rear_" + name, rear, allow_zero=zero)
        _check("wheelbase_m", self.wheelbase_m)
        if self.wheelbase_m > 50.0:
            raise ValueError(f"wheelbase_m={self.wheelbase_m!r}: must be in (0, 50] m")
        a = self.front_axle_to_cg_m
        if a is not None and not (np.isfinite(a) and 0.0 < a < self.wheelbase_m):
            raise ValueError(f"front_axle_to_cg_m={a!r}: must be in (0, wheelbase_m="
                             f"{self.wheelbase_m!r}) m, or None for midway")
        if self.pitch_inertia_kg_m2 is not None:
            _check("pitch_inertia_kg_m2", self.pitch_inertia_kg_m2)
        _check("dynamic_index", self.dynamic_index)

    n_dof = 4
    tyre_damping_n_s_per_m = 0.0  # the paper's tyre is a pure spring
    tyre_dofs = (2, 3)
    body_dofs = (0, 1)

    def _per_axle(self, name: str) -> tuple:
        """(front, rear) of an axle field: the rear_* value, or the front's when None."""
        front, rear = getattr(self, name), getattr(self, "rear_" + name)
        return (float(front), float(front if rear is None else rear))

    @property
    def axle_masses_kg(self):
        return self._per_axle("axle_mass_kg")

    @property
    def suspension_stiffnesses_n_per_m(self):
        return self._per_axle("suspension_stiffness_n_per_m")

    @property
    def suspension_dampings_n_s_per_m(self):
        return self._per_axle("suspension_damping_n_s_per_m")

    @property
    def a_m(self) -> float:
        """Front axle to CG."""
        return 0.5 * self.wheelbase_m if self.front_axle_to_cg_m is None else float(self.front_axle_to_cg_m)

    @property
    def b_m(self) -> float:
        """CG to rear axle."""
        return self.wheelbase_m - self.a_m

    @property
    def pitch_inertia(self) -> float:
        """J about the CG, kg m² (explicit, or dynamic_index · M a b)."""
        if self.pitch_inertia_kg_m2 is not None:
            return float(self.pitch_inertia_kg_m2)
        return self.dynamic_index * self.body_mass_kg * self.a_m * self.b_m

    @property
    def axle_offsets_m(self):
        return (0.0, -float(self.wheelbase_m))

    @property
    def tyre_stiffnesses_n_per_m(self):
        return self._per_axle("tyre_stiffness_n_per_m")

    @property
    def tyre_dampings_n_s_per_m(self):
        return (0.0, 0.0)

    @property
    def total_mass_kg(self) -> float:
        mf, mr = self.axle_masses_kg
        return self.body_mass_kg + mf + mr

    def gross_weight_n(self, gravity_mps2: float = 9.80665) -> float:
        return self.total_mass_kg * gravity_mps2

    def static_axle_loads_n(self, gravity_mps2: float = 9.80665):
        """(W_front, W_rear): body weight split by the lever rule, plus each axle's own."""
        l, g = self.wheelbase_m, gravity_mps2
        mf, mr = self.axle_masses_kg
        return (self.body_mass_kg * g * self.b_m / l + mf * g,
                self.body_mass_kg * g * self.a_m / l + mr * g)

    def body_mass_matrix(self) -> np.ndarray:
        """Mb in body-point coordinates (yF, yR): M/l² [b², ab; ab, a²] + J/l² [1, −1; −1, 1]."""
        a, b, l, M, J = self.a_m, self.b_m, self.wheelbase_m, self.body_mass_kg, self.pitch_inertia
        t = np.array([b, a]) / l
        d = np.array([1.0, -1.0]) / l
        return M * np.outer(t, t) + J * np.outer(d, d)

    def mass_matrix(self) -> np.ndarray:
        Mm = np.zeros((4, 4))
        Mm[:2, :2] = self.body_mass_matrix()
        Mm[2, 2], Mm[3, 3] = self.axle_masses_kg
        return Mm

    @staticmethod
    def _suspension(ks) -> np.ndarray:
        # ks[j] (kV or cV of axle j) between body point j and axle j, j = front, rear
        S = np.zeros((4, 4))
        for (i, w), k in zip(((0, 2), (1, 3)), ks):
            S[i, i] += k; S[w, w] += k; S[i, w] -= k; S[w, i] -= k  # noqa: E702
        return S

    def damping_matrix_without_tyre(self) -> np.ndarray:
        return self._suspension(self.suspension_dampings_n_s_per_m)

    def stiffness_matrix_without_tyre(self) -> np.ndarray:
        return self._suspension(self.suspension_stiffnesses_n_per_m)

    def matrices(self):
        """(M, C, K) on rigid ground, tyres included in K."""
        K = self.stiffness_matrix_without_tyre().copy()
        kf, kr = self.tyre_stiffnesses_n_per_m
        K[2, 2] += kf
        K[3, 3] += kr
        return self.mass_matrix(), self.damping_matrix_without_tyre(), K

    def undamped_frequencies_hz(self) -> np.ndarray:
        """Bounce, pitch and the two axle hops on rigid ground (ascending). For dynamic
        index 1 and the defaults: 1.887, 1.887, 11.35, 11.35 Hz (two uncoupled quarter cars)."""
        M, _, K = self.matrices()
        return np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)) / (2 * np.pi)

    def quarter_car(self, axle: int = 0) -> QuarterCar:
        """The quarter car of one axle (body mass = the diagonal of Mb; exact for index 1)."""
        return QuarterCar(body_mass_kg=float(self.body_mass_matrix()[axle, axle]),
                          axle_mass_kg=self.axle_masses_kg[axle],
                          suspension_stiffness_n_per_m=self.suspension_stiffnesses_n_per_m[axle],
                          suspension_damping_n_s_per_m=self.suspension_dampings_n_s_per_m[axle],
                          tyre_stiffness_n_per_m=self.tyre_stiffnesses_n_per_m[axle])
