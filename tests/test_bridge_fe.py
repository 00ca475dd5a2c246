"""FE bridge against closed forms (paper Table 1; DESIGN.md 'Numbers to check')."""
import numpy as np
import pytest

from cp_sim.model import bridge_fe as fe
from cp_sim.model.bridge_fe import BridgeParams

B = BridgeParams()


def test_frequencies_match_analytic_and_paper():
    f = fe.natural_frequencies_hz(B, n_modes=3)
    fa = fe.analytic_frequencies_hz(B, 3)
    assert np.allclose(fa, [5.659, 22.64, 50.93], atol=0.006)
    assert np.all(np.abs(f / fa - 1) < 1e-4)  # < 0.01 % (DESIGN.md)
    assert abs(f[0] / fa[0] - 1) < 1e-6


def test_static_midspan_deflection_pl3_48ei():
    P = 98.1e3
    w = fe.static_deflection_m(B, P, 7.5, [7.5])[0]
    closed = P * B.length_m**3 / (48 * B.flexural_rigidity_n_m2)
    assert closed == pytest.approx(0.56e-3, abs=0.005e-3)
    assert -w == pytest.approx(closed, rel=1e-9)  # Hermite cubics are exact for point loads at nodes


def test_static_deflection_off_node_closed_form():
    # Load at a = 4 m, evaluated at x = 11.3 m (between nodes): w = P a (L−x)(2Lx − x² − a²)/(6 L EI)
    P, a, x, L, EI = 5e4, 4.0, 11.3, B.length_m, B.flexural_rigidity_n_m2
    w = -fe.static_deflection_m(B, P, a, [x])[0]
    closed = P * a * (L - x) * (2 * L * x - x**2 - a**2) / (6 * L * EI)
    assert w == pytest.approx(closed, rel=1e-3)


def test_modes_mass_normalised_and_orthogonal():
    mm = fe.modal_model(B, n_modes=8)
    M = fe.assemble_mass(B)
    K = fe.assemble_stiffness(B)
    Phi = mm.shapes_full
    assert np.allclose(Phi.T @ M @ Phi, np.eye(8), atol=1e-9)
    assert np.allclose(Phi.T @ K @ Phi, np.diag(mm.omega_rad_s**2), rtol=1e-8, atol=1e-3)
    assert np.allclose(Phi[[0, -2]], 0.0)  # supports


def test_rayleigh_damping_ratios():
    mm = fe.modal_model(B, n_modes=5)
    assert np.allclose(mm.damping_ratios[:2], 0.02, rtol=1e-12)
    assert np.all(mm.damping_ratios[2:] > 0.02)  # Rayleigh grows with ω above mode 2
    M, K, _ = fe.reduced_matrices(B)
    C = fe.rayleigh_damping_matrix(B, M, K)
    Phi = mm.shapes_full[fe.free_dofs(B)]
    assert np.allclose(np.diag(Phi.T @ C @ Phi), 2 * mm.damping_ratios * mm.omega_rad_s, rtol=1e-8)
    zero = fe.modal_model(BridgeParams(damping_ratio=0.0), n_modes=3)
    assert np.all(zero.damping_ratios == 0.0)


def test_hermite_reproduces_cubic_and_derivatives():
    b = BridgeParams(length_m=3.0, n_elements=7)
    xn = np.linspace(0, 3.0, 8)
    u = np.empty(b.n_dof)
    u[0::2], u[1::2] = xn**3 - 2 * xn, 3 * xn**2 - 2
    x = np.linspace(0, 3.0, 1001)
    assert np.allclose(fe.shape_matrix(b, x, 0) @ u, x**3 - 2 * x, atol=1e-12)
    assert np.allclose(fe.shape_matrix(b, x, 1) @ u, 3 * x**2 - 2, atol=1e-11)
    assert np.allclose(fe.shape_matrix(b, x, 2) @ u, 6 * x, atol=1e-9)


def test_modal_rows_equals_dense_interpolation():
    mm = fe.modal_model(B, n_modes=6)
    x = np.random.default_rng(0).uniform(0, 15, 500)
    for d in (0, 1, 2):
        assert np.allclose(fe.modal_rows(B, mm.shapes_full, x, d),
                           fe.shape_matrix(B, x, d) @ mm.shapes_full, atol=1e-12)


def test_uncracked_element_stiffness_is_textbook():
    le, EI = B.element_length_m, B.flexural_rigidity_n_m2
    k = EI / le**3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                                [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
    assert np.allclose(fe.element_stiffness(B, 3), k, rtol=1e-12)


@pytest.mark.parametrize("kw,needle", [
    ({"length_m": -1}, "length_m=-1"), ({"n_elements": 1}, "n_elements=1"),
    ({"damping_ratio": 1.2}, "damping_ratio=1.2"), ({"inertia_m4": 0}, "inertia_m4=0"),
])
def test_validation_messages(kw, needle):
    with pytest.raises(ValueError, match=needle):
        BridgeParams(**kw)
