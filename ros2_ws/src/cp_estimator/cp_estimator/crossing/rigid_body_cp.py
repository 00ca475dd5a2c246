"""CP response of each axle of a rigid two-axle body (a truck: unequal axles, any pitch inertia).

Model (about the static equilibrium, z up; the simulator's ``HalfCar``). Body points yF, yR
above the front / rear axle (where the body IMUs sit), axles wF, wR, contact points uF, uR.
a = front axle to CG, b = l − a, l = wheelbase. The body's heave yc = (b yF + a yR)/l and pitch
θ = (yF − yR)/l give T = ½ M ẏc² + ½ J θ̇² = ½ ẏᵀ Mb ẏ with

    Mb = M/l² [b², ab; ab, a²] + J/l² [1, −1; −1, 1]                    (body_mass_matrix)

Each axle j has its own Mw_j, kV_j, cV_j (body point j to axle j) and kT_j (axle to road).
Suspension force on the body at j: S_j = kV_j (w_j − y_j) + cV_j (ẇ_j − ẏ_j).

    body (2 rows):   Mb ÿ = S                       (Lagrange in body-point coordinates)
    axle j:          Mw_j ẅ_j + S_j = kT_j (u_j − w_j)

Eliminating S_j with the body row j gives the summed form, exact for any Mb:

    u_j = w_j + (Mw_j ẅ_j + (Mb ÿ)_j) / kT_j,   (Mb ÿ)_j = Mb[j, F] ÿF + Mb[j, R] ÿR
    ü_j = ẅ_j + (Mw_j d²ẅ_j/dt² + Mb[j, F] d²ÿF/dt² + Mb[j, R] d²ÿR/dt²) / kT_j

(`cp_rigid_body`; θ = (Mw_j, Mb[j, F], Mb[j, R]) / kT_j per axle, `coefficients_from_parameters`,
and the CP from any θ, `calibrated_cp`, which the self-calibration's θ uses too): both body IMUs enter each axle's CP unless Mb is diagonal, i.e. unless the
dynamic index J/(M a b) is 1, when (Mb ÿ)_j = Mb[j, j] ÿ_j and each end is the paper's quarter
car with body mass M b/l (front) or M a/l (rear). Eq. 5 per axle (`cp_eq5_per_axle`) keeps
S_j in its spring/damper form instead:

    ü_j = (Mw_j/kT_j) d²ẅ_j + (cV_j/kT_j)(dẅ_j − dÿ_j) + (kV_j/kT_j)(ẅ_j − ÿ_j) + ẅ_j

which needs that axle's own Mw_j, kV_j, cV_j, kT_j and the body IMU above it, never M, J or
the CG: exact for any body. (It is `cp_response.cp_eq5` with `TwoAxleVehicle.quarter_car(j)`.)

Gravity and static loads. The measured signals are specific force (REP-145: +g at rest).
Written about the static equilibrium, the static tyre loads W_j = M g (b or a)/l + Mw_j g
balance gravity and drop out of every equation above (they are the deflections' constant
part). What is left of g in the accelerations is a constant (or, with a slow mount drift, a
line), which the pipeline removes from every input (`derivatives.remove_offset`) before
differentiating: it vanishes from the jerks and snaps, and in ü_j its only trace, through the
un-differentiated ẅ_j, is that offset, removed likewise. So the formulas take the
offset-free, band-limited accelerations the pipeline produces (tests/test_unequal_truck.py
feeds the simulator's IMU signals with +g through the same path).

Checked on the simulator's own truth (tests/test_unequal_truck.py): the issue's truck (axles
700 / 1400 kg, J = 51000 kg m², CG 2.84 m behind the front axle of 4.0 m), noise off, 2 m/s,
smooth road; relative RMS error of the CP acceleration on each axle's on-bridge samples
(front, rear): Eq. 5 per axle 5.5e-4, 6.4e-4; rigid-body summed form 4.9e-4, 5.3e-4. With
J = 35000 kg m² (index 0.685) the same for both, while the summed form with Mb's diagonal
only (the quarter-car body mass Mb[j, j]) is off by 5 % and 17 %.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cp_estimator.crossing.cp_response import QuarterCar, check_fields, cp_eq5

COEFFICIENTS = ("alpha_F", "beta_FF", "beta_FR", "alpha_R", "beta_RF", "beta_RR")
AXLE_FIELDS = ("axle_mass_kg", "suspension_stiffness_n_per_m", "suspension_damping_n_s_per_m",
               "tyre_stiffness_n_per_m")


@dataclass(frozen=True)
class Axle:
    """One axle: its mass, the suspension between it and the body point above it, its tyre."""

    axle_mass_kg: float = 1100.0
    suspension_stiffness_n_per_m: float = 2.0e6
    suspension_damping_n_s_per_m: float = 4.0e4
    tyre_stiffness_n_per_m: float = 3.5e6

    def __post_init__(self) -> None:
        check_fields(self, ("axle_mass_kg", "suspension_stiffness_n_per_m", "tyre_stiffness_n_per_m"),
                     ("suspension_damping_n_s_per_m",))


def body_mass_matrix(mass_kg: float, pitch_inertia_kg_m2: float, cg_behind_front_axle_m: float,
                     wheelbase_m: float) -> np.ndarray:
    """Mb (2 × 2) in body-point coordinates (front, rear): M/l² [b², ab; ab, a²] + J/l² [1, −1; −1, 1]."""
    a, l = float(cg_behind_front_axle_m), float(wheelbase_m)
    t = np.array([l - a, a]) / l
    d = np.array([1.0, -1.0]) / l
    return mass_kg * np.outer(t, t) + pitch_inertia_kg_m2 * np.outer(d, d)


@dataclass(frozen=True)
class TwoAxleVehicle:
    """A rigid body in bounce and pitch on two axles (front first); SI units in the names."""

    wheelbase_m: float
    body_mass_kg: float
    pitch_inertia_kg_m2: float
    cg_behind_front_axle_m: float
    axles: tuple = (Axle(), Axle())

    def __post_init__(self) -> None:
        check_fields(self, ("wheelbase_m", "body_mass_kg", "pitch_inertia_kg_m2"), ())
        a = self.cg_behind_front_axle_m
        if not (np.isfinite(a) and 0.0 < a < self.wheelbase_m):
            raise ValueError(f"cg_behind_front_axle_m={a!r}: must be in (0, wheelbase_m={self.wheelbase_m!r}) m")
        if len(self.axles) != 2 or not all(isinstance(x, Axle) for x in self.axles):
            raise ValueError(f"axles={self.axles!r}: must be two Axle (front, rear)")

    @classmethod
    def from_quarter_car(cls, vehicle: QuarterCar, wheelbase_m: float) -> "TwoAxleVehicle":
        """Two of the quarter car's axles under a body of 2 Mv, CG midway, dynamic index 1
        (what today's single ``vehicle.*`` parameters say about a two-axle vehicle)."""
        half = 0.5 * wheelbase_m
        axle = Axle(**{name: getattr(vehicle, name) for name in AXLE_FIELDS})
        return cls(wheelbase_m, 2.0 * vehicle.body_mass_kg, 2.0 * vehicle.body_mass_kg * half * half,
                   half, (axle, axle))

    def coefficients(self) -> np.ndarray:
        """θ (COEFFICIENTS) of these parameters: the 'nominal' CP coefficients."""
        return coefficients_from_parameters([x.axle_mass_kg for x in self.axles],
                                            [x.tyre_stiffness_n_per_m for x in self.axles],
                                            self.body_mass_matrix())

    def body_mass_matrix(self) -> np.ndarray:
        return body_mass_matrix(self.body_mass_kg, self.pitch_inertia_kg_m2, self.cg_behind_front_axle_m,
                                self.wheelbase_m)

    @property
    def dynamic_index(self) -> float:
        """J / (M a b): 1 = Mb diagonal (each end a quarter car)."""
        a = self.cg_behind_front_axle_m
        return self.pitch_inertia_kg_m2 / (self.body_mass_kg * a * (self.wheelbase_m - a))

    def quarter_car(self, axle: int) -> QuarterCar:
        """Axle j as the pipeline's QuarterCar: its own Mw, kV, cV, kT (all Eq. 5 needs) and the
        body mass Mb[j, j] (the summed form's, exact when the dynamic index is 1)."""
        x = self.axles[axle]
        return QuarterCar(body_mass_kg=float(self.body_mass_matrix()[axle, axle]),
                          **{name: float(getattr(x, name)) for name in AXLE_FIELDS})


def _pair(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[0] != 2:
        raise ValueError(f"{name}: must have shape (2, n) (front, rear), got {a.shape}")
    return a


def coefficients_from_parameters(axle_masses_kg, tyre_stiffnesses_n_per_m, body_mass_matrix) -> np.ndarray:
    """θ = (Mw_F/kT_F, Mb_FF/kT_F, Mb_FR/kT_F, Mw_R/kT_R, Mb_RF/kT_R, Mb_RR/kT_R) (COEFFICIENTS):
    all the summed form needs of a vehicle (``calibration`` identifies the same θ from the road)."""
    mw = np.asarray(axle_masses_kg, dtype=float)
    kt = np.asarray(tyre_stiffnesses_n_per_m, dtype=float)
    mb = np.asarray(body_mass_matrix, dtype=float)
    if mw.shape != (2,) or kt.shape != (2,) or mb.shape != (2, 2):
        raise ValueError("axle_masses_kg, tyre_stiffnesses_n_per_m: 2 values; body_mass_matrix: 2 x 2")
    return np.array([mw[0], mb[0, 0], mb[0, 1], mw[1], mb[1, 0], mb[1, 1]]) / np.repeat(kt, 3)


def calibrated_cp(theta, j: int, axle_acc, axle_snap, body_snap_front, body_snap_rear) -> np.ndarray:
    """ü_cp,j = a_w,j + α_j ä_w,j + β_jF ä_yF + β_jR ä_yR  [m/s²] with θ (order COEFFICIENTS): the
    summed form of axle j, from the registry's parameters (`coefficients_from_parameters`) or
    from the self-calibration alike."""
    a, bf, br = np.asarray(theta, dtype=float)[3 * j:3 * j + 3]
    return (np.asarray(axle_acc) + a * np.asarray(axle_snap) + bf * np.asarray(body_snap_front)
            + br * np.asarray(body_snap_rear))


def cp_rigid_body(axle_acc, axle_snap, body_snap, vehicle: TwoAxleVehicle) -> np.ndarray:
    """Summed form per axle with the full body mass matrix (module docstring), (2, n) in m/s²:
    `calibrated_cp` with the vehicle's θ (`TwoAxleVehicle.coefficients`).

    axle_acc, axle_snap, body_snap: (2, n) arrays, row 0 front, row 1 rear."""
    aw, sw, sv = _pair("axle_acc", axle_acc), _pair("axle_snap", axle_snap), _pair("body_snap", body_snap)
    if not aw.shape == sw.shape == sv.shape:
        raise ValueError(f"arrays: all must have shape {aw.shape}, got {sw.shape}, {sv.shape}")
    theta = vehicle.coefficients()
    return np.stack([calibrated_cp(theta, j, aw[j], sw[j], sv[0], sv[1]) for j in (0, 1)])


def cp_eq5_per_axle(axle_acc, axle_jerk, axle_snap, body_acc, body_jerk,
                    vehicle: TwoAxleVehicle) -> np.ndarray:
    """Eq. 5 per axle with that axle's own Mw, kV, cV, kT, (2, n) in m/s² (rows front, rear)."""
    arrays = [_pair(n, x) for n, x in (("axle_acc", axle_acc), ("axle_jerk", axle_jerk),
                                       ("axle_snap", axle_snap), ("body_acc", body_acc),
                                       ("body_jerk", body_jerk))]
    return np.stack([cp_eq5(*(a[j] for a in arrays), vehicle.quarter_car(j)) for j in (0, 1)])


def tyre_forces(axle_acc, body_acc, vehicle: TwoAxleVehicle, gravity_mps2: float = 9.80665) -> np.ndarray:
    """Tyre force of each axle (compression, N, (2, n)): P_j = W_j + Mw_j ẅ_j + (Mb ÿ)_j, with
    the static load W_j = (Mw_j + Σ_k Mb[j, k]) g (the row sums of Mb are M b/l and M a/l: the
    lever rule). The modal fit of the fusion is driven by it (the quarter car's is
    `fusion.modal_fit.tyre_force`); accelerations offset-free, rows front, rear."""
    aw, av = _pair("axle_acc", axle_acc), _pair("body_acc", body_acc)
    Mb = vehicle.body_mass_matrix()
    mw = np.array([x.axle_mass_kg for x in vehicle.axles])
    static = (mw + Mb.sum(axis=1)) * gravity_mps2
    return static[:, None] + mw[:, None] * aw + Mb @ av


def tyre_force_parts(axle_acc, body_acc, vehicle: TwoAxleVehicle, gravity_mps2: float = 9.80665) -> np.ndarray:
    """`tyre_forces` as its body and axle parts, (2 axles, 2 parts, n): [Σ_k Mb[j, k] (g + ÿ_k),
    Mw_j (g + ẅ_j)]; their sum over the parts is `tyre_forces`. The modal fit then gives each
    part a scale of its own (fusion.modal_fit.tyre_force_parts: masses only assumed)."""
    aw, av = _pair("axle_acc", axle_acc), _pair("body_acc", body_acc)
    Mb = vehicle.body_mass_matrix()
    mw = np.array([x.axle_mass_kg for x in vehicle.axles])
    body = Mb.sum(axis=1)[:, None] * gravity_mps2 + Mb @ av
    axle = mw[:, None] * (gravity_mps2 + aw)
    return np.stack([body, axle], axis=1)
