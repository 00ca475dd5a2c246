"""Not-a-knot cubic spline: ``scipy.interpolate.CubicSpline(x, y, axis)``, bit for bit, at a
third of the import.

Why not scipy's own: ``import scipy.interpolate`` takes ~0.7 s of a fresh process on the dev
machine (it pulls scipy.special, scipy.optimize and fitpack), about half of a fresh replay of a
one-crossing bag, for the one class the analysis uses. ``scipy.linalg``, which solves the
spline's system, takes ~0.3 s. Everything else here is scipy's arithmetic, in scipy's order:

- the slopes s_i: the same tridiagonal system, A s = b, with the not-a-knot end rows
  (``_cubic.CubicSpline.__init__``), solved by the same call
  ``solve_banded((1, 1), ...)`` (LAPACK gtsv);
- the coefficients on [x_i, x_{i+1}), with m_i the chord slope and t = (s_i + s_{i+1} − 2 m_i)/Δx_i:
  c0 = t/Δx_i, c1 = (m_i − s_i)/Δx_i − t, c2 = s_i, c3 = y_i (``CubicHermiteSpline``);
- the value at u = x − x_i, summed as scipy's PPoly sums it (``_ppoly.evaluate_poly1``):
  c3 + c2·u + c1·u² + c0·u³, with u² = u·u and u³ = u²·u; the interval as PPoly finds it
  (x_i ≤ x < x_{i+1}, the last one closed on the right); outside [x_0, x_n], NaN without
  extrapolation, the end polynomials with it.

tests/test_cubic_spline.py compares values with scipy's with ``np.array_equal``.
"""
from __future__ import annotations

import numpy as np


class CubicSpline:
    """y(x) through (x_i, y_i) along ``axis`` of y; C², not-a-knot ends (scipy's default).

    x: strictly increasing, finite, at least 2 points (2 points: the straight line; 3: the
    parabola, as scipy). extrapolate: evaluate the end pieces outside [x_0, x_n] (True) or
    return NaN there (False).
    """

    def __init__(self, x, y, axis: int = 0, extrapolate: bool = True):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.ndim != 1:
            raise ValueError(f"x: {x.ndim}-D, must be 1-D")
        if x.size < 2:
            raise ValueError(f"x: {x.size} point(s), a spline needs at least 2")
        if not np.isfinite(x).all():
            raise ValueError("x: not all finite")
        axis = axis % max(y.ndim, 1)
        if y.ndim == 0 or y.shape[axis] != x.size:
            raise ValueError(f"y: shape {y.shape} does not have {x.size} points along axis {axis}")
        dx = np.diff(x)
        if not (dx > 0).all():
            raise ValueError("x: must be strictly increasing")
        y = np.moveaxis(y, axis, 0)
        self._axis = axis
        self._extrapolate = bool(extrapolate)
        self._x = x
        self._tail = y.shape[1:]
        dxr = dx.reshape((dx.size,) + (1,) * (y.ndim - 1))
        slope = np.diff(y, axis=0) / dxr      # chord slopes m_i
        s = _slopes(x, dx, dxr, slope, y.shape)
        t = (s[:-1] + s[1:] - 2 * slope) / dxr
        self._c = (t / dxr, (slope - s[:-1]) / dxr - t, s[:-1], y[:-1])

    def __call__(self, x_new) -> np.ndarray:
        """The spline at x_new: shape x_new.shape in place of y's ``axis``."""
        xn = np.asarray(x_new, dtype=float)
        flat = xn.reshape(-1)
        x = self._x
        i = np.clip(np.searchsorted(x, flat, side="right") - 1, 0, x.size - 2)
        u = (flat - x[i]).reshape((flat.size,) + (1,) * len(self._tail))
        c0, c1, c2, c3 = (c[i] for c in self._c)
        u2 = u * u
        out = c3 + c2 * u
        out += c1 * u2
        out += c0 * (u2 * u)
        if not self._extrapolate:
            outside = ~((flat >= x[0]) & (flat <= x[-1]))     # NaN x is outside too
            if outside.any():
                out[outside] = np.nan
        out = out.reshape(xn.shape + self._tail)
        # y's other axes stay where they were, the evaluation points take ``axis``'s place
        return np.moveaxis(out, tuple(range(xn.ndim)), tuple(range(self._axis, self._axis + xn.ndim)))


def _slopes(x: np.ndarray, dx: np.ndarray, dxr: np.ndarray, slope: np.ndarray,
            shape: tuple) -> np.ndarray:
    """dy/dx at the knots of the not-a-knot spline, of the given y ``shape`` (knots along
    axis 0); dxr: dx shaped to broadcast against y, slope: the chord slopes."""
    n = x.size
    if n == 2:
        return np.broadcast_to(slope[0], shape).copy()
    from scipy import linalg   # ~0.3 s to import: where a spline is first built
    if n == 3:
        A = np.zeros((3, 3))
        A[0, 0] = 1
        A[0, 1] = 1
        A[1, 0] = dx[1]
        A[1, 1] = 2 * (dx[0] + dx[1])
        A[1, 2] = dx[0]
        A[2, 1] = 1
        A[2, 2] = 1
        b = np.empty((3,) + shape[1:])
        b[0] = 2 * slope[0]
        b[1] = 3 * (dxr[0] * slope[1] + dxr[1] * slope[0])
        b[2] = 2 * slope[1]
        return linalg.solve(A, b.reshape(3, -1), overwrite_a=True, overwrite_b=True,
                            check_finite=False).reshape(b.shape)
    A = np.zeros((3, n))   # banded: upper diagonal, diagonal, lower diagonal
    b = np.empty((n,) + shape[1:])
    A[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
    A[0, 2:] = dx[:-1]
    A[-1, :-2] = dx[1:]
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    # not-a-knot: the third derivative is continuous across x_1 and x_{n-2}
    d = x[2] - x[0]
    A[1, 0] = dx[1]
    A[0, 1] = d
    b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
    d = x[-1] - x[-3]
    A[1, -1] = dx[-2]
    A[-1, -2] = d
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    return linalg.solve_banded((1, 1), A, b.reshape(n, -1), overwrite_ab=True, overwrite_b=True,
                               check_finite=False).reshape(b.shape)
