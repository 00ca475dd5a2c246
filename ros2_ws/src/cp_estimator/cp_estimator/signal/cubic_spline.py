"""Not-a-knot cubic spline: ``scipy.interpolate.CubicSpline(x, y, axis)`` to rounding, free of
scipy.

Why not scipy's own: ``import scipy.interpolate`` takes ~0.7 s of a fresh process on the dev
machine (it pulls scipy.special, scipy.optimize and fitpack), and ``scipy.linalg``, which would
solve the spline's system, ~0.19 s: a third of a fresh replay of a one-crossing bag, for the one
class the analysis uses. Everything here is scipy's arithmetic, in scipy's order, except the
linear solve:

- the slopes s_i: the same tridiagonal system, A s = b, with the not-a-knot end rows
  (``_cubic.CubicSpline.__init__``); scipy solves it by LAPACK (gtsv through
  ``solve_banded``), this module by cyclic reduction (``solve_tridiagonal``) after taking the
  end rows out exactly, so the slopes agree to a few ulp, not to the bit;
- the coefficients on [x_i, x_{i+1}), with m_i the chord slope and t = (s_i + s_{i+1} − 2 m_i)/Δx_i:
  c0 = t/Δx_i, c1 = (m_i − s_i)/Δx_i − t, c2 = s_i, c3 = y_i (``CubicHermiteSpline``);
- the value at u = x − x_i, summed as scipy's PPoly sums it (``_ppoly.evaluate_poly1``):
  c3 + c2·u + c1·u² + c0·u³, with u² = u·u and u³ = u²·u; the interval as PPoly finds it
  (x_i ≤ x < x_{i+1}, the last one closed on the right); outside [x_0, x_n], NaN without
  extrapolation, the end polynomials with it.

tests/test_cubic_spline.py compares the values with scipy's (to 1e-13 of the data's scale),
and the solve with ``solve_banded``.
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
        return np.linalg.solve(A, b.reshape(3, -1)).reshape(b.shape)
    # row i of 1..n-2: dx_i s_{i-1} + 2 (dx_{i-1} + dx_i) s_i + dx_{i-1} s_{i+1} = b_i
    # (lower's first and upper's last entry fall outside the reduced system: ignored there)
    lower, diag, upper = dx[1:], 2 * (dx[:-1] + dx[1:]), dx[:-1]
    b = np.empty((n,) + shape[1:])
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    # not-a-knot: the third derivative is continuous across x_1 and x_{n-2}. Row 0 reads
    # dx_1 s_0 + d s_1 = b_0 with d = x_2 - x_0 = dx_0 + dx_1; row 1 less row 0 is then
    # d s_1 + dx_0 s_2 = b_1 - b_0 (s_0 drops out exactly), and the same at the far end.
    d0 = x[2] - x[0]
    b[0] = ((dxr[0] + 2 * d0) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d0
    d1 = x[-1] - x[-3]
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d1 + dxr[-1]) * dxr[-2] * slope[-1]) / d1
    diag[0], diag[-1] = d0, d1
    rhs = b[1:-1].reshape(n - 2, -1).copy()
    rhs[0] -= b[0].reshape(-1)
    rhs[-1] -= b[-1].reshape(-1)
    s = np.empty((n, rhs.shape[1]))
    s[1:-1] = solve_tridiagonal(lower, diag, upper, rhs)
    s[0] = (b[0].reshape(-1) - d0 * s[1]) / dx[1]
    s[-1] = (b[-1].reshape(-1) - d1 * s[-2]) / dx[-2]
    return s.reshape(b.shape)


#: systems of at most this many rows are solved densely (np.linalg.solve): below it a level of
#: cyclic reduction costs more in numpy calls than the dense LU of what is left
_DENSE_ROWS = 32


def solve_tridiagonal(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray,
                      rhs: np.ndarray) -> np.ndarray:
    """x of shape rhs.shape (n, m) with lower_i x_{i-1} + diag_i x_i + upper_i x_{i+1} = rhs_i
    (lower_0 and upper_{n-1} are ignored), by cyclic reduction.

    For a matrix strictly diagonally dominant by rows, as the spline's reduced system is
    (|2 (dx_{i-1} + dx_i)| > dx_{i-1} + dx_i; the end rows d > dx), each reduction keeps the
    dominance, so no pivoting is needed and the rounding stays at a few ulp (Heller 1976,
    SIAM J. Numer. Anal. 13(4)). Why not ``scipy.linalg.solve_banded``: importing
    scipy.linalg is ~0.19 s of a fresh process here, a third of a one-crossing replay, and
    this solve is all the replay wanted of it. It costs ~0.25 ms against LAPACK's ~0.1 ms at
    n = 3000, and 0.28 against 0.23 ms at n = 500 with 32 right-hand sides (the mode-1 fit's
    blocks); tests/test_cubic_spline.py checks it against solve_banded.
    """
    n = diag.size
    # decoupled rows x = 0 appended up to (q + 1) 2^j - 1 rows, q + 1 <= _DENSE_ROWS + 1: every
    # reduction then halves an odd count to an odd count, down to q rows (at most n / 32 added)
    j = 0
    while -(-(n + 1) // 2 ** j) > _DENSE_ROWS + 1:
        j += 1
    pad = -(-(n + 1) // 2 ** j) * 2 ** j - 1 - n
    if pad:
        lower = np.concatenate((lower, np.zeros(pad)))
        diag = np.concatenate((diag, np.ones(pad)))
        upper = np.concatenate((upper[:-1], np.zeros(pad + 1)))
        rhs = np.concatenate((rhs, np.zeros((pad,) + rhs.shape[1:])))
    return _cyclic_reduction(lower, diag, upper, rhs)[:n]


def _cyclic_reduction(lower, diag, upper, rhs):
    n = diag.size
    if n <= _DENSE_ROWS:
        a = np.diag(diag)
        i = np.arange(n - 1)
        a[i + 1, i] = lower[1:]
        a[i, i + 1] = upper[:-1]
        return np.linalg.solve(a, rhs)
    # n odd: keep the odd rows, each less multiples of its even neighbours 2k and 2k + 2
    left = -lower[1::2] / diag[0:-1:2]
    right = -upper[1::2] / diag[2::2]
    x = np.empty_like(rhs)
    x[1::2] = _cyclic_reduction(
        left * lower[0:-1:2],
        diag[1::2] + left * upper[0:-1:2] + right * lower[2::2],
        right * upper[2::2],
        rhs[1::2] + left[:, None] * rhs[0:-1:2] + right[:, None] * rhs[2::2])
    even = rhs[0::2].copy()
    even[1:] -= lower[2::2, None] * x[1::2]
    even[:-1] -= upper[0:-1:2, None] * x[1::2]
    x[0::2] = even / diag[0::2, None]
    return x
