"""Wheel contact models: point, contact patch, rigid disk (Chang et al. 2011)."""
import numpy as np
import pytest

from cp_sim.model.road import RoadParams, generate_profile
from cp_sim.model.wheel import Wheel, contact

PROFILE = generate_profile(RoadParams(roughness_class="C"), -2.0, 12.0)  # rough: disk bridges dips
X = np.arange(0.0, 10.0, 0.001)


class Flat:
    is_smooth = False

    def r(self, x, derivative=0):
        return np.zeros_like(np.asarray(x, dtype=float))


class CircularCap:
    """Bump of height b made of a circular arc of radius rho, flat ground elsewhere."""
    is_smooth = False

    def __init__(self, b=0.01, rho=0.3):
        self.b, self.rho = b, rho
        self.x0 = np.sqrt(rho**2 - (rho - b) ** 2)

    def r(self, x, derivative=0):
        x = np.asarray(x, dtype=float)
        on = np.abs(x) < self.x0
        q = np.sqrt(np.maximum(self.rho**2 - x**2, 1e-30))
        if derivative == 0:
            v = q - (self.rho - self.b)
        elif derivative == 1:
            v = -x / q
        else:
            v = -self.rho**2 / q**3
        return np.where(on, v, 0.0)


def test_point_is_profile():
    c = contact(Wheel("point"), PROFILE, X)
    assert np.array_equal(c.h_m, PROFILE.r(X)) and np.array_equal(c.contact_x_m, X)


def test_patch_is_moving_average():
    w = Wheel("patch", patch_length_m=0.2)
    xs = X[::50]
    c = contact(w, PROFILE, xs)
    off = np.linspace(-0.1, 0.1, 2001)
    ref = np.trapezoid(PROFILE.r(xs[:, None] + off), off, axis=1) / 0.2
    assert np.allclose(c.h_m, ref, atol=1e-10)
    assert np.array_equal(c.contact_x_m, xs)
    hh = 1e-4
    fd = (contact(w, PROFILE, xs + hh).h_m - contact(w, PROFILE, xs - hh).h_m) / (2 * hh)
    assert np.allclose(c.dh_dx, fd, atol=1e-7)


def test_disk_rides_over_profile_and_touches_it():
    R = 0.4
    c = contact(Wheel("disk", diameter_m=0.8), PROFILE, X)
    xs = X[::37]
    off = np.linspace(-R, R, 4001)
    F = PROFILE.r(xs[:, None] + off) + np.sqrt(R**2 - off**2) - R
    # the disk is never below the road anywhere under it: h ≥ F(ξ) (≥ r(x) in particular)
    assert np.all(c.h_m[::37][:, None] >= F.max(axis=1)[:, None] - 1e-12)
    assert np.all(c.h_m >= PROFILE.r(X) - 1e-12)
    # ...and touches it at x_c (gap 0), matching a brute-force maximum
    d = c.contact_x_m - X
    gap = c.h_m - (PROFILE.r(c.contact_x_m) + np.sqrt(R**2 - d**2) - R)
    assert np.abs(gap).max() < 1e-12
    assert np.abs(c.h_m[::37] - F.max(axis=1)).max() < 5e-8  # brute grid is 2e-4 m
    assert np.abs(d).max() > 0.01  # the contact is not always under the centre
    assert (c.h_m - PROFILE.r(X)).max() > 1e-4  # and it does bridge dips on a class-C road


def test_disk_derivatives_match_finite_differences():
    c = contact(Wheel("disk"), PROFILE, X)
    dx = X[1] - X[0]
    fd1 = np.gradient(c.h_m, dx)
    fd2 = np.diff(c.h_m, 2) / dx**2
    smooth = np.abs(np.diff(c.contact_x_m)) < 5 * dx  # away from contact jumps
    assert np.allclose(c.dh_dx[1:-1][smooth[1:]], fd1[1:-1][smooth[1:]], atol=1e-5)
    assert np.median(np.abs(c.d2h_dx2_per_m[1:-1] - fd2)[smooth[1:]]) < 1e-4


def test_disk_on_flat_road():
    c = contact(Wheel("disk"), Flat(), X[:2000])
    assert np.abs(c.h_m).max() < 1e-15
    assert np.allclose(c.contact_x_m, X[:2000], atol=1e-12)


def test_disk_over_circular_bump_analytic_envelope():
    bump = CircularCap(b=0.01, rho=0.3)
    R = 0.4
    x = np.linspace(-0.8, 0.8, 3201)
    c = contact(Wheel("disk", diameter_m=2 * R, search_spacing_m=0.01), bump, x)
    # Centre on the circle of radius R+rho about the arc centre, or on flat ground.
    exact = np.maximum(0.0, -(bump.rho - bump.b) + np.sqrt(np.maximum((R + bump.rho) ** 2 - x**2, 0)) - R)
    assert np.abs(c.h_m - exact).max() < 1e-9
    on_cap = exact > 1e-6
    assert np.allclose(c.contact_x_m[on_cap], x[on_cap] * bump.rho / (R + bump.rho), atol=1e-7)
    # the disk meets the bump well before its centre reaches it
    assert exact[np.abs(x) < 0.11].min() > 0 and bump.x0 < 0.08


@pytest.mark.parametrize("kw,needle", [
    ({"model": "tyre"}, "wheel='tyre'"), ({"diameter_m": 0.0}, "wheel_diameter=0.0"),
    ({"patch_length_m": -0.1}, "patch_length=-0.1"),
])
def test_validation(kw, needle):
    with pytest.raises(ValueError, match=needle):
        Wheel(**kw)


@pytest.mark.parametrize("speed", [2.037, 7.13])
def test_disk_envelope_table_matches_direct_evaluation(speed):
    """The speed-independent table + quintic Hermite vs the disk evaluated at every sample:
    the profile acceleration (2nd difference at 2 kHz) far below a 2 % noise level."""
    from cp_sim.model.wheel import disk_envelope
    w = Wheel("disk")
    env = disk_envelope(w, PROFILE, -1.0, 11.0)
    x = np.arange(0.0, 10.0, speed / 2000.0)
    a, b = env.contact(x), contact(w, PROFILE, x)
    assert np.abs(a.h_m - b.h_m).max() < 1e-9   # measured 2e-11 (class C)
    fs = 2000.0
    pa, pb = np.diff(a.h_m, 2) * fs**2, np.diff(b.h_m, 2) * fs**2   # profile acceleration
    noise = 0.02 * np.sqrt(np.mean(pb**2))
    assert np.sqrt(np.mean((pa - pb) ** 2)) < 0.01 * noise   # measured ≤ 1e-3
    assert np.abs(pa - pb).max() < 0.1 * noise               # measured ≤ 1.2e-2
    assert np.median(np.abs(a.contact_x_m - b.contact_x_m)) < 1e-9
    assert np.allclose(a.dh_dx, b.dh_dx, atol=1e-5)
    with pytest.raises(ValueError, match="outside the tabulated envelope"):
        env.contact([12.0])


def test_envelope_spacing_validation():
    with pytest.raises(ValueError, match="envelope_spacing_m=0.5"):
        Wheel(envelope_spacing_m=0.5)
    assert Wheel(envelope_spacing_m=None).envelope_spacing_m is None
