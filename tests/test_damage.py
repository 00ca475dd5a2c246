"""Crack model (Sinha et al. 2002, paper Eq. 1) and its effect on f1."""
import numpy as np
import pytest

from cp_sim.model import bridge_fe as fe
from cp_sim.model.bridge_fe import BridgeParams
from cp_sim.model.damage import Crack, flexural_rigidity_n_m2, kink_points_m

B = BridgeParams()
F0 = fe.natural_frequencies_hz(B, n_modes=1)[0]


def drop(crack, bridge=B):
    return 1 - fe.natural_frequencies_hz(bridge, crack, 1)[0] / F0


def test_ei_profile_eq1():
    c = Crack(0.5, 0.4)
    z1, zc, z2 = kink_points_m(B, c)
    assert (z1, zc, z2) == pytest.approx((7.5 - 1.125, 7.5, 7.5 + 1.125))  # l_c = 1.5 h
    ei0 = B.flexural_rigidity_n_m2
    ei = flexural_rigidity_n_m2(B, c, [z1, 0.5 * (z1 + zc), zc, 0.5 * (zc + z2), z2, 1.0, 14.0])
    eic = ei0 * 0.6**3
    assert ei == pytest.approx([ei0, 0.5 * (ei0 + eic), eic, 0.5 * (ei0 + eic), ei0, ei0, ei0])


def test_depth_zero_is_intact():
    assert fe.natural_frequencies_hz(B, Crack(0.5, 0.0), 3) == pytest.approx(
        fe.natural_frequencies_hz(B, None, 3), rel=1e-9)  # kink splits only reorder round-off


def test_f1_falls_monotonically_midspan_and_quarter():
    depths = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    mid = np.array([drop(Crack(0.5, d)) for d in depths])
    q34 = np.array([drop(Crack(0.75, d)) for d in depths])
    assert np.all(np.diff(mid) > 0) and np.all(np.diff(q34) > 0)
    assert np.all(q34 < mid)
    # Paper: "less than a 10 % change for 40 % damage at midspan". With Sinha's l_c = 1.5 h
    # each side we get 11.6 %; a half-width of ≈ 0.9 m would give just under 10 %.
    assert 0.10 < mid[-1] < 0.125
    assert 0.09 < drop(Crack(0.5, 0.4, zone_half_width_m=0.9)) < 0.10


def test_element_integration_is_exact_for_piecewise_linear_ei():
    # A narrow zone entirely inside one element: kinks at 7.6, 7.7, 7.8 m in element 10.
    c = Crack(7.7 / 15, 0.5, zone_half_width_m=0.1)
    e = 10
    ke = fe.element_stiffness(B, e, c)
    le = B.element_length_m
    xs = np.linspace(e * le, (e + 1) * le, 200001)
    Bm = fe.hermite_local((xs - e * le) / le, le, 2)
    integrand = flexural_rigidity_n_m2(B, c, xs)[:, None, None] * Bm[:, :, None] * Bm[:, None, :]
    ref = np.trapezoid(integrand, xs, axis=0)
    assert np.allclose(ke, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())


def test_mesh_convergence_cracked():
    c = Crack(0.5, 0.4)
    f = {n: fe.natural_frequencies_hz(BridgeParams(n_elements=n), c, 1)[0] for n in (20, 80, 160)}
    assert abs(f[80] / f[160] - 1) < 2e-4
    assert abs(f[20] / f[160] - 1) < 3e-3


@pytest.mark.parametrize("kw,needle", [
    ({"depth_frac": 1.5}, r"crack_depth=1.5: must be in \[0, 1\)"),
    ({"location_frac": 1.0}, r"crack_location=1.0: must be in \(0, 1\)"),
    ({"zone_half_width_m": -1.0}, "crack_half_width=-1.0"),
])
def test_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        Crack(**kw)
