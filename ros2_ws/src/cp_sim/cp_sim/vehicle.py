"""Vehicle models (paper Table 2, Eq. 2, Fig. 3; sprung mass of Fig. 12).

Displacements are about the static equilibrium on flat rigid ground, z up. Every model
exposes the same small interface to the solver (vbi.py):

* ``mass_matrix()``, ``damping_matrix_without_tyre()``, ``stiffness_matrix_without_tyre()``
  — vehicle DOFs only, the tyre excluded (the solver couples it to the contact point);
* ``tyre_stiffness_n_per_m``, ``tyre_damping_n_s_per_m``; the tyre DOF is the last one;
* ``gross_weight_n(g)`` — the static tyre force W.
"""
from __future__ import annotations

from dataclasses import dataclass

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

    def gross_weight_n(self, gravity_mps2: float = 9.80665) -> float:
        return self.force_n

    def mass_matrix(self) -> np.ndarray:
        return np.zeros((0, 0))

    def damping_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((0, 0))

    def stiffness_matrix_without_tyre(self) -> np.ndarray:
        return np.zeros((0, 0))
