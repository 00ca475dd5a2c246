"""Finite-element model of the simply supported bridge (paper Table 1, Fig. 1).

Euler–Bernoulli beam, Hermite cubic elements, consistent mass, two DOFs per node
(w = vertical displacement, z up; θ = dw/dx). Global DOF order is
``[w0, θ0, w1, θ1, ..., wN, θN]``; the simply supported ends fix w0 and wN.

Checks (tests/test_bridge_fe.py): f1..f3 against the closed form
f_n = (nπ/L)² sqrt(EI/ρA) / 2π (5.659, 22.64, 50.93 Hz), and the static
midspan deflection P L³ / 48 EI (0.56 mm under 98.1 kN).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg

from cp_sim.model import damage as _damage

# 2-point Gauss–Legendre on [0, 1]. The element stiffness integrand EI(x)·N''ᵀN'' is
# (linear EI) × (quadratic N''ᵀN'') = cubic on each piece where EI is linear, and
# 2-point Gauss is exact for cubics, so splitting at the EI kinks makes it exact.
_GAUSS_S = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])
_GAUSS_W = np.array([0.5, 0.5])


@dataclass(frozen=True)
class BridgeParams:
    """Simply supported slab bridge; defaults are the paper's Table 1."""

    length_m: float = 15.0
    n_elements: int = 20
    youngs_modulus_pa: float = 35e9
    area_m2: float = 7.5
    inertia_m4: float = 0.352
    density_kg_per_m3: float = 2500.0
    damping_ratio: float = 0.02
    section_depth_m: float = 0.75

    def __post_init__(self):
        _positive("length_m", self.length_m)
        if not isinstance(self.n_elements, (int, np.integer)) or not 2 <= self.n_elements <= 2000:
            raise ValueError(f"n_elements={self.n_elements!r}: must be an integer in [2, 2000]")
        _positive("youngs_modulus_pa", self.youngs_modulus_pa)
        _positive("area_m2", self.area_m2)
        _positive("inertia_m4", self.inertia_m4)
        _positive("density_kg_per_m3", self.density_kg_per_m3)
        _positive("section_depth_m", self.section_depth_m)
        if not (0.0 <= self.damping_ratio < 1.0):
            raise ValueError(f"damping_ratio={self.damping_ratio!r}: must be in [0, 1) (fraction of critical)")

    @property
    def mass_per_length_kg_per_m(self) -> float:
        return self.density_kg_per_m3 * self.area_m2

    @property
    def flexural_rigidity_n_m2(self) -> float:
        return self.youngs_modulus_pa * self.inertia_m4

    @property
    def element_length_m(self) -> float:
        return self.length_m / self.n_elements

    @property
    def n_dof(self) -> int:
        """Number of unconstrained DOFs (2 per node)."""
        return 2 * (self.n_elements + 1)


def _positive(name, value):
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name}={value!r}: must be a finite number > 0")


# ---------------------------------------------------------------------------
# Hermite shape functions
# ---------------------------------------------------------------------------

def hermite_local(s: np.ndarray, le: float, derivative: int = 0) -> np.ndarray:
    """Hermite cubics of one element at local coordinates s = ξ/le ∈ [0, 1].

    Returns shape (len(s), 4) for DOFs (w_a, θ_a, w_b, θ_b); ``derivative`` is taken
    with respect to the physical coordinate x (0: N, 1: N', 2: N'').
    """
    s = np.asarray(s, dtype=float)
    if derivative == 0:
        cols = (1 - 3 * s**2 + 2 * s**3, le * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, le * (-s**2 + s**3))
    elif derivative == 1:
        cols = ((-6 * s + 6 * s**2) / le, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / le, -2 * s + 3 * s**2)
    elif derivative == 2:
        cols = ((-6 + 12 * s) / le**2, (-4 + 6 * s) / le, (6 - 12 * s) / le**2, (-2 + 6 * s) / le)
    else:
        raise ValueError(f"derivative={derivative!r}: must be 0, 1 or 2")
    return np.stack(cols, axis=-1)


def element_shape(bridge: BridgeParams, x_m, derivative: int = 0):
    """Element index and Hermite values for arbitrary positions along the span.

    Positions are clipped to [0, L]. Returns ``(elem (nx,), values (nx, 4))``; the DOFs of
    element e are ``2e .. 2e+3``.
    """
    x = np.clip(np.asarray(x_m, dtype=float).ravel(), 0.0, bridge.length_m)
    le = bridge.element_length_m
    elem = np.minimum((x // le).astype(np.int64), bridge.n_elements - 1)
    s = (x - elem * le) / le
    return elem, hermite_local(s, le, derivative)


def shape_matrix(bridge: BridgeParams, x_m, derivative: int = 0) -> np.ndarray:
    """Dense interpolation matrix N(x): (nx, n_dof) so that w(x) = N(x) @ u (vectorised)."""
    elem, vals = element_shape(bridge, x_m, derivative)
    out = np.zeros((elem.size, bridge.n_dof))
    rows = np.arange(elem.size)[:, None]
    out[rows, 2 * elem[:, None] + np.arange(4)] = vals
    return out


def modal_rows(bridge: BridgeParams, shapes_full: np.ndarray, x_m, derivative: int = 0) -> np.ndarray:
    """φ_i(x) (or its derivatives) for many x: (nx, n_modes), without a dense N matrix."""
    elem, vals = element_shape(bridge, x_m, derivative)
    dofs = 2 * elem[:, None] + np.arange(4)
    return np.einsum("xk,xkm->xm", vals, shapes_full[dofs])


# ---------------------------------------------------------------------------
# Assembly
# ---------------------------------------------------------------------------

def element_mass(bridge: BridgeParams) -> np.ndarray:
    """Consistent mass matrix of one element, ρA le / 420 [...] (Hermite cubics)."""
    le = bridge.element_length_m
    m = bridge.mass_per_length_kg_per_m * le / 420.0
    return m * np.array([
        [156, 22 * le, 54, -13 * le],
        [22 * le, 4 * le**2, 13 * le, -3 * le**2],
        [54, 13 * le, 156, -22 * le],
        [-13 * le, -3 * le**2, -22 * le, 4 * le**2],
    ])


def element_stiffness(bridge: BridgeParams, e: int, crack=None) -> np.ndarray:
    """K_e = ∫ EI(x) N''(x)ᵀ N''(x) dx over element e.

    EI(x) is the cracked rigidity of paper Eq. 1 (piecewise linear); the element is
    split at the kinks ζ1, ζc, ζ2 and each piece integrated with 2-point Gauss, which
    is exact (see _GAUSS_S). With no crack this reproduces EI/le³ [12, 6le, ...].
    """
    le = bridge.element_length_m
    xa, xb = e * le, (e + 1) * le
    cuts = [xa, xb]
    if crack is not None:
        cuts += [k for k in _damage.kink_points_m(bridge, crack) if xa < k < xb]
    cuts = np.sort(np.array(cuts))
    ke = np.zeros((4, 4))
    for a, b in zip(cuts[:-1], cuts[1:]):
        xg = a + (b - a) * _GAUSS_S
        wg = (b - a) * _GAUSS_W
        ei = _damage.flexural_rigidity_n_m2(bridge, crack, xg)
        B = hermite_local((xg - xa) / le, le, derivative=2)  # (2, 4)
        ke += np.einsum("g,gi,gj->ij", wg * ei, B, B)
    return ke


def assemble_mass(bridge: BridgeParams) -> np.ndarray:
    """Global consistent mass matrix, unconstrained (n_dof × n_dof)."""
    M = np.zeros((bridge.n_dof, bridge.n_dof))
    me = element_mass(bridge)
    for e in range(bridge.n_elements):
        M[2 * e:2 * e + 4, 2 * e:2 * e + 4] += me
    return M


def assemble_stiffness(bridge: BridgeParams, crack=None) -> np.ndarray:
    """Global stiffness, unconstrained; ``crack`` (damage.Crack) varies EI per Eq. 1."""
    K = np.zeros((bridge.n_dof, bridge.n_dof))
    for e in range(bridge.n_elements):
        K[2 * e:2 * e + 4, 2 * e:2 * e + 4] += element_stiffness(bridge, e, crack)
    return K


def free_dofs(bridge: BridgeParams) -> np.ndarray:
    """DOFs left after the simply supported BCs (w = 0 at both ends; rotations free)."""
    fixed = {0, 2 * bridge.n_elements}
    return np.array([d for d in range(bridge.n_dof) if d not in fixed])


def reduced_matrices(bridge: BridgeParams, crack=None):
    """(M_ff, K_ff, free) with the support DOFs removed."""
    free = free_dofs(bridge)
    M = assemble_mass(bridge)[np.ix_(free, free)]
    K = assemble_stiffness(bridge, crack)[np.ix_(free, free)]
    return M, K, free


# ---------------------------------------------------------------------------
# Modes, damping, closed forms
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ModalModel:
    """Modal basis of the (possibly cracked) bridge.

    ``shapes_full`` is (n_dof, n_modes), mass-normalised (Φᵀ M Φ = I) and expanded to the
    unconstrained DOFs (zeros at the supports); ``damping_ratios`` are the Rayleigh
    ratios ζ_i = a0 / 2ω_i + a1 ω_i / 2 implied by ζ on modes 1 and 2.
    """

    frequencies_hz: np.ndarray
    omega_rad_s: np.ndarray
    shapes_full: np.ndarray
    damping_ratios: np.ndarray


def modal_model(bridge: BridgeParams, crack=None, n_modes: Optional[int] = None) -> ModalModel:
    """Solve K φ = ω² M φ on the free DOFs (scipy eigh, symmetric-definite)."""
    M, K, free = reduced_matrices(bridge, crack)
    n_free = free.size
    if n_modes is None:
        n_modes = n_free
    if not 1 <= n_modes <= n_free:
        raise ValueError(f"n_modes={n_modes!r}: must be in [1, {n_free}] for {bridge.n_elements} elements")
    lam, vec = scipy.linalg.eigh(K, M, subset_by_index=[0, n_modes - 1])
    omega = np.sqrt(np.maximum(lam, 0.0))
    shapes = np.zeros((bridge.n_dof, n_modes))
    shapes[free] = vec  # eigh returns M-orthonormal vectors
    # Deterministic sign: largest |w| of each mode positive.
    w = shapes[0::2]
    sign = np.sign(w[np.argmax(np.abs(w), axis=0), np.arange(n_modes)])
    shapes *= np.where(sign == 0, 1.0, sign)
    om_all = np.sqrt(np.maximum(scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, 1]), 0))
    a0, a1 = rayleigh_coefficients(om_all[0], om_all[1], bridge.damping_ratio)
    zeta = a0 / (2 * omega) + a1 * omega / 2
    return ModalModel(omega / (2 * np.pi), omega, shapes, zeta)


def natural_frequencies_hz(bridge: BridgeParams, crack=None, n_modes: int = 5) -> np.ndarray:
    """First ``n_modes`` natural frequencies (Hz) of the FE bridge (cracked if given)."""
    return modal_model(bridge, crack, n_modes).frequencies_hz


def mode_shapes(bridge: BridgeParams, crack=None, n_modes: int = 5) -> np.ndarray:
    """Mass-normalised mode shapes on the unconstrained DOFs, (n_dof, n_modes)."""
    return modal_model(bridge, crack, n_modes).shapes_full


def rayleigh_coefficients(omega1: float, omega2: float, zeta: float):
    """(a0, a1) of C = a0 M + a1 K giving ratio ζ at ω1 and ω2 (Clough & Penzien).

    ζ = 0 gives (0, 0): no damping.
    """
    a0 = 2 * zeta * omega1 * omega2 / (omega1 + omega2)
    a1 = 2 * zeta / (omega1 + omega2)
    return a0, a1


def rayleigh_damping_matrix(bridge: BridgeParams, M: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Rayleigh C = a0 M + a1 K for the given (reduced) matrices, ζ on modes 1 and 2."""
    om = np.sqrt(np.maximum(scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, 1]), 0))
    a0, a1 = rayleigh_coefficients(om[0], om[1], bridge.damping_ratio)
    return a0 * M + a1 * K


def analytic_frequencies_hz(bridge: BridgeParams, n_modes: int = 5) -> np.ndarray:
    """Intact simply supported beam: f_n = (nπ/L)² sqrt(EI/ρA) / 2π."""
    n = np.arange(1, n_modes + 1)
    return (n * np.pi / bridge.length_m) ** 2 * np.sqrt(
        bridge.flexural_rigidity_n_m2 / bridge.mass_per_length_kg_per_m) / (2 * np.pi)


def static_deflection_m(bridge: BridgeParams, force_n: float, x_load_m: float, x_eval_m, crack=None):
    """Static w(x_eval) under a downward point load at x_load (z up → negative values)."""
    K = assemble_stiffness(bridge, crack)
    free = free_dofs(bridge)
    f = -force_n * shape_matrix(bridge, [x_load_m])[0]
    u = np.zeros(bridge.n_dof)
    u[free] = np.linalg.solve(K[np.ix_(free, free)], f[free])
    return shape_matrix(bridge, np.atleast_1d(x_eval_m)) @ u
