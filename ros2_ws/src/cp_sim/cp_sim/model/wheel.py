"""Wheel–road contact: the effective road input h(x) seen by the tyre spring.

For a wheel centre (axle) at x the models give h(x) (the path of the wheel bottom: the
wheel-centre height minus the radius) and the contact location x_c(x):

* ``point`` — h = r(x), x_c = x (the usual VBI assumption).
* ``patch`` — moving average of r over a contact length l (default 0.2 m, González 2010),
  h = (1/l) ∫ r over [x − l/2, x + l/2]; x_c = x.
* ``disk`` — rigid disk of radius R (Chang et al. 2011; paper Figs 8–9, 0.8 m diameter):

      h(x) = max_{ξ ∈ [x−R, x+R]} r(ξ) + sqrt(R² − (ξ − x)²) − R,   x_c = argmax,

  so the tyre rides over the crests and the contact is not under the centre. The maximum
  is found on a coarse grid of ξ (``search_spacing_m``), then the best few local maxima are
  polished by Newton on F'(ξ) = r'(ξ) − (ξ−x)/sqrt(R² − (ξ−x)²) = 0 using the smooth spline
  derivatives, so h is exact to round-off (a grid maximum alone would leave O(δ²/R)
  steps that the second time-derivative turns into noise). By the envelope theorem
  h'(x) = (x_c − x)/s with s = sqrt(R² − (x_c − x)²), and
  h''(x) = (R²/s³) r''(x_c) / (R²/s³ − r''(x_c)) away from contact jumps.

Speed-independent set-up (``disk_envelope``): the disk's h depends on road, wheel and the
lateral offset, not on speed, so vbi tabulates h, h', h'' once on a uniform grid
(``Wheel.envelope_spacing_m``, 2.5 mm = half the road grid) and every speed (and both axles
of a half car) interpolates it with the C² quintic Hermite through h, h', h'' at the two
cell ends; the contact location follows from the interpolated slope, x_c − x =
R h'/sqrt(1 + h'²) (inverting h' = (x_c − x)/s). Measured against direct evaluation on
class A and C roads at 2.0–9.9 m/s: h within 4e-10 m, the profile acceleration (second
difference at 2 kHz) within 0.1 % rms / 0.8 % max of a 2 % noise level (0.4 % / 5 % at a 5 mm
grid); a cell that straddles a contact jump smooths the kink over one cell.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numba
import numpy as np

WHEEL_MODELS = ("point", "patch", "disk")


@dataclass(frozen=True)
class Wheel:
    """Contact model and its size."""

    model: str = "disk"
    diameter_m: float = 0.8
    patch_length_m: float = 0.2
    search_spacing_m: float = 0.02  # coarse ξ grid for the disk; Newton polishes after
    envelope_spacing_m: Optional[float] = 0.0025  # disk table for vbi; None = evaluate per sample

    def __post_init__(self):
        if self.model not in WHEEL_MODELS:
            raise ValueError(f"wheel={self.model!r}: must be one of {', '.join(WHEEL_MODELS)}")
        if not np.isfinite(self.diameter_m) or not 0.05 <= self.diameter_m <= 5.0:
            raise ValueError(f"wheel_diameter={self.diameter_m!r}: must be in [0.05, 5] m")
        if not np.isfinite(self.patch_length_m) or not 0.0 < self.patch_length_m <= 2.0:
            raise ValueError(f"patch_length={self.patch_length_m!r}: must be in (0, 2] m")
        if not 0.0 < self.search_spacing_m <= self.diameter_m / 8:
            raise ValueError(f"search_spacing_m={self.search_spacing_m!r}: must be in (0, diameter/8]")
        e = self.envelope_spacing_m
        if e is not None and not (np.isfinite(e) and 0.0 < e <= 0.01):
            raise ValueError(f"envelope_spacing_m={e!r}: must be in (0, 0.01] m, or None")

    @property
    def reach_m(self) -> float:
        """How far from the centre the model reads the road (for the profile extent)."""
        if self.model == "disk":
            return 0.5 * self.diameter_m
        if self.model == "patch":
            return 0.5 * self.patch_length_m
        return 0.0


@dataclass(frozen=True)
class Contact:
    """Road input at wheel-centre positions x: h, dh/dx, d²h/dx² and contact location."""

    h_m: np.ndarray
    dh_dx: np.ndarray
    d2h_dx2_per_m: np.ndarray
    contact_x_m: np.ndarray


def contact(wheel: Wheel, profile, x_m, chunk: int = 8192) -> Contact:
    """Evaluate the contact model at wheel-centre positions (vectorised, chunked for the disk).

    ``profile`` is anything with ``r(x, derivative)`` (road.RoadProfile), plus ``integral(a, b)``
    for the patch model and ``is_smooth``.
    """
    x = np.asarray(x_m, dtype=float).ravel()
    if getattr(profile, "is_smooth", False):
        z = np.zeros_like(x)
        return Contact(z, z.copy(), z.copy(), x.copy())
    if wheel.model == "point":
        return Contact(profile.r(x, 0), profile.r(x, 1), profile.r(x, 2), x.copy())
    if wheel.model == "patch":
        half = 0.5 * wheel.patch_length_m
        lo, hi = x - half, x + half
        h = profile.integral(lo, hi) / wheel.patch_length_m
        dh = (profile.r(hi, 0) - profile.r(lo, 0)) / wheel.patch_length_m
        d2h = (profile.r(hi, 1) - profile.r(lo, 1)) / wheel.patch_length_m
        return Contact(h, dh, d2h, x.copy())
    parts = [_disk_chunk(wheel, profile, x[i:i + chunk]) for i in range(0, x.size, chunk)]
    if not parts:
        e = np.zeros(0)
        return Contact(e, e, e, e)
    return Contact(*(np.concatenate([p[k] for p in parts]) for k in range(4)))


def _disk_chunk(wheel: Wheel, profile, x: np.ndarray, n_newton: int = 5):
    R = 0.5 * wheel.diameter_m
    sp = wheel.search_spacing_m
    # Coarse search on one global ξ grid (the road is read once per grid point, not once per
    # wheel position); every wheel position looks at the K grid points inside [x − R, x + R].
    xi0 = np.floor((x.min() - R) / sp) * sp
    n_grid = int(np.floor((x.max() + R - xi0) / sp + 1e-9)) + 1
    xi = xi0 + sp * np.arange(n_grid)
    r_grid = profile.r(xi, 0)
    K = int(np.floor(2 * R / sp)) + 2
    # the two highest coarse local maxima per wheel position (compiled: an (n, K) array pass
    # per step in numpy was most of the envelope's time)
    dc, Fc, valid = _coarse_candidates(x, xi, r_grid, float(R), float(xi0), float(sp), K)

    lim = R * (1.0 - 1e-9)
    d0 = np.clip(dc, -lim, lim)
    lo = np.maximum(d0 - sp, -lim)
    hi = np.minimum(d0 + sp, lim)
    d = d0
    xx = x[:, None]
    for _ in range(n_newton):
        s = np.sqrt(R * R - d * d)
        g = profile.r(xx + d, 1) - d / s
        gp = profile.r(xx + d, 2) - R * R / s**3
        # Safeguard: where F is not locally concave, nudge uphill instead of a Newton step.
        step = np.where(gp < 0, -g / np.where(gp < 0, gp, -1.0), np.sign(g) * 0.25 * sp)
        d = np.clip(d + step, lo, hi)
    Fr = profile.r(xx + d, 0) + np.sqrt(R * R - d * d) - R
    use_coarse = Fc > Fr  # polishing must never lose height
    d = np.where(use_coarse, d0, d)
    Fr = np.where(use_coarse, Fc, Fr)
    Fr = np.where(valid, Fr, -np.inf)
    rows = np.arange(x.size)
    best = np.argmax(Fr, axis=1)
    d_best = d[rows, best]
    h = Fr[rows, best]
    s = np.sqrt(R * R - d_best**2)
    xc = x + d_best
    dh = d_best / s
    r2 = profile.r(xc, 2)
    a = R * R / s**3
    d2h = a * r2 / (a - r2)
    return h, dh, d2h, xc


@dataclass(frozen=True)
class Envelope:
    """The rigid-disk road input tabulated at x_i = x0 + i·Δ (h, h', h'' from ``contact``);
    ``contact(x)`` interpolates it (quintic Hermite, C²) — see the module docstring."""

    x0_m: float
    spacing_m: float
    radius_m: float
    h_m: np.ndarray
    dh_dx: np.ndarray
    d2h_dx2_per_m: np.ndarray

    def contact(self, x_m) -> Contact:
        x = np.asarray(x_m, dtype=float).ravel()
        dx = self.spacing_m
        n = self.h_m.size
        u = (x - self.x0_m) / dx
        if x.size and (u.min() < -1e-9 or u.max() > n - 1 + 1e-9):
            raise ValueError(f"x outside the tabulated envelope [{self.x0_m:.3f}, "
                             f"{self.x0_m + (n - 1) * dx:.3f}] m")
        if x.size >= 256:   # compiled, the same operations in the same order: same bits
            h, d1, d2, xc = (np.empty_like(x) for _ in range(4))
            _hermite5_contact(x, float(self.x0_m), float(dx), float(self.radius_m), self.h_m,
                              self.dh_dx, self.d2h_dx2_per_m, h, d1, d2, xc)
            return Contact(h, d1, d2, xc)
        i = np.clip(u.astype(np.intp), 0, n - 2)
        t = u - i
        p0, p1 = self.h_m[i], self.h_m[i + 1]
        m0, m1 = self.dh_dx[i] * dx, self.dh_dx[i + 1] * dx
        a0, a1 = self.d2h_dx2_per_m[i] * dx * dx, self.d2h_dx2_per_m[i + 1] * dx * dx
        t2 = t * t
        t3 = t2 * t
        t4 = t3 * t
        t5 = t4 * t
        # quintic Hermite basis: value, slope, curvature at t = 0 and t = 1
        h = ((1 - 10 * t3 + 15 * t4 - 6 * t5) * p0 + (t - 6 * t3 + 8 * t4 - 3 * t5) * m0
             + (0.5 * t2 - 1.5 * t3 + 1.5 * t4 - 0.5 * t5) * a0 + (0.5 * t3 - t4 + 0.5 * t5) * a1
             + (-4 * t3 + 7 * t4 - 3 * t5) * m1 + (10 * t3 - 15 * t4 + 6 * t5) * p1)
        d1 = ((-30 * t2 + 60 * t3 - 30 * t4) * (p0 - p1) + (1 - 18 * t2 + 32 * t3 - 15 * t4) * m0
              + (t - 4.5 * t2 + 6 * t3 - 2.5 * t4) * a0 + (1.5 * t2 - 4 * t3 + 2.5 * t4) * a1
              + (-12 * t2 + 28 * t3 - 15 * t4) * m1) / dx
        d2 = ((-60 * t + 180 * t2 - 120 * t3) * (p0 - p1) + (-36 * t + 96 * t2 - 60 * t3) * m0
              + (1 - 9 * t + 18 * t2 - 10 * t3) * a0 + (3 * t - 12 * t2 + 10 * t3) * a1
              + (-24 * t + 84 * t2 - 60 * t3) * m1) / (dx * dx)
        R = self.radius_m
        xc = x + R * d1 / np.sqrt(1.0 + d1 * d1)   # h' = (x_c − x)/sqrt(R² − (x_c − x)²)
        return Contact(h, d1, d2, xc)


def disk_envelope(wheel: Wheel, profile, x_lo_m: float, x_hi_m: float,
                  spacing_m: Optional[float] = None) -> Envelope:
    """Tabulate the rigid-disk contact over [x_lo, x_hi] (grid start x_lo, spacing default
    ``wheel.envelope_spacing_m``); the profile must cover [x_lo − R, x_hi + R]."""
    if wheel.model != "disk":
        raise ValueError(f"wheel={wheel.model!r}: the envelope table is for the disk model")
    dx = float(spacing_m if spacing_m is not None else wheel.envelope_spacing_m)
    n = int(np.ceil((x_hi_m - x_lo_m) / dx - 1e-9)) + 1
    xg = x_lo_m + dx * np.arange(n)
    c = contact(wheel, profile, xg)
    return Envelope(float(x_lo_m), dx, 0.5 * wheel.diameter_m, c.h_m, c.dh_dx, c.d2h_dx2_per_m)


@numba.njit(cache=True)
def _hermite5_contact(x, x0, dx, R, hp, dhp, d2hp, h, d1o, d2o, xco):  # pragma: no cover
    """Envelope.contact's quintic Hermite, one sample at a time (its numpy expressions
    verbatim, so every sample gets the same floating-point operations)."""
    n = hp.size
    for k in range(x.size):
        u = (x[k] - x0) / dx
        i = min(max(int(u), 0), n - 2)
        t = u - i
        p0, p1 = hp[i], hp[i + 1]
        m0, m1 = dhp[i] * dx, dhp[i + 1] * dx
        a0, a1 = d2hp[i] * dx * dx, d2hp[i + 1] * dx * dx
        t2 = t * t
        t3 = t2 * t
        t4 = t3 * t
        t5 = t4 * t
        hv = ((1 - 10 * t3 + 15 * t4 - 6 * t5) * p0 + (t - 6 * t3 + 8 * t4 - 3 * t5) * m0
              + (0.5 * t2 - 1.5 * t3 + 1.5 * t4 - 0.5 * t5) * a0 + (0.5 * t3 - t4 + 0.5 * t5) * a1
              + (-4 * t3 + 7 * t4 - 3 * t5) * m1 + (10 * t3 - 15 * t4 + 6 * t5) * p1)
        d1 = ((-30 * t2 + 60 * t3 - 30 * t4) * (p0 - p1) + (1 - 18 * t2 + 32 * t3 - 15 * t4) * m0
              + (t - 4.5 * t2 + 6 * t3 - 2.5 * t4) * a0 + (1.5 * t2 - 4 * t3 + 2.5 * t4) * a1
              + (-12 * t2 + 28 * t3 - 15 * t4) * m1) / dx
        d2 = ((-60 * t + 180 * t2 - 120 * t3) * (p0 - p1) + (-36 * t + 96 * t2 - 60 * t3) * m0
              + (1 - 9 * t + 18 * t2 - 10 * t3) * a0 + (3 * t - 12 * t2 + 10 * t3) * a1
              + (-24 * t + 84 * t2 - 60 * t3) * m1) / (dx * dx)
        h[k] = hv
        d1o[k] = d1
        d2o[k] = d2
        xco[k] = x[k] + R * d1 / np.sqrt(1.0 + d1 * d1)


@numba.njit(cache=True)
def _coarse_candidates(x, xi, r_grid, R, xi0, sp, K):  # pragma: no cover
    """For each wheel position x[k], F(ξ) = r(ξ) + sqrt(R² − (ξ − x)²) − R on the K grid
    points ξ = xi[j] from the first one at or above x − R (−inf past the grid or beyond R);
    the highest local maximum of F (the ends count when not below their one neighbour) and
    the next highest: their offsets ξ − x, their F, and whether each is finite (no second
    maximum: the first grid point, −inf). The numpy expressions it replaced, in the same
    order, so the same bits."""
    n = x.size
    n_grid = xi.size
    dc = np.empty((n, 2))
    Fc = np.empty((n, 2))
    valid = np.empty((n, 2), dtype=np.bool_)
    F = np.empty(K)
    d = np.empty(K)
    score = np.empty(K)
    RR = R * R
    for k in range(n):
        j_lo = int(math.ceil((x[k] - R - xi0) / sp - 1e-12))
        for c in range(K):
            j = j_lo + c
            inside = j < n_grid
            j = min(j, n_grid - 1)
            d[c] = xi[j] - x[k]
            if inside and abs(d[c]) <= R:
                F[c] = r_grid[j] + math.sqrt(max(RR - d[c] * d[c], 0.0)) - R
            else:
                F[c] = -np.inf
        for c in range(K):
            left = F[c - 1] if c > 0 else -np.inf
            right = F[c + 1] if c < K - 1 else -np.inf
            score[c] = F[c] if (F[c] >= left and F[c] >= right) else -np.inf
        i1 = 0                       # np.argmax: the first of the largest
        for c in range(1, K):
            if score[c] > score[i1]:
                i1 = c
        score[i1] = -np.inf
        i2 = 0
        for c in range(1, K):
            if score[c] > score[i2]:
                i2 = c
        dc[k, 0], dc[k, 1] = d[i1], d[i2]
        Fc[k, 0], Fc[k, 1] = F[i1], F[i2]
        valid[k, 0] = np.isfinite(F[i1])
        valid[k, 1] = np.isfinite(score[i2])
    return dc, Fc, valid
