"""cubic_spline.CubicSpline is scipy.interpolate.CubicSpline (not-a-knot) to rounding.

It exists only to spare a fresh process scipy's import (scipy.interpolate ~0.7 s, scipy.linalg
~0.19 s); the two-axle delay, the mode-1 fit and the road learner use it, so any difference
beyond rounding would change the numbers they report. The slopes are solved by cyclic
reduction instead of LAPACK, so the values agree to a few ulp of the data, not to the bit."""
from fractions import Fraction

import numpy as np
import pytest
from scipy import interpolate, linalg

from cp_estimator.signal.cubic_spline import CubicSpline, solve_tridiagonal

# |ours - scipy| / (max|y| + |scipy|) on the grids below: measured <= 8e-16 (far outside, an
# extrapolated end cubic reaches 1e9); 1e-13 leaves room for other BLAS / numpy builds and
# still fails on a wrong row (an error there is O(1e-3) or more)
RTOL = 1e-13


def _close(ours, ref, scale):
    err = np.abs(ours - ref) - RTOL * (scale + np.abs(ref))
    return ours.shape == ref.shape and np.array_equal(np.isnan(ours), np.isnan(ref)) and \
        np.nanmax(err, initial=-1.0) <= 0.0


def _grids(n, rng):
    uniform = np.arange(n) * 0.0005 + 12.25
    uneven = np.cumsum(rng.uniform(0.2, 1.8, n)) * 1e-3
    return uniform, uneven


@pytest.mark.parametrize('n', [2, 3, 4, 5, 50, 16_001])
@pytest.mark.parametrize('extrapolate', [True, False])
def test_values_equal_scipy_to_rounding(n, extrapolate):
    rng = np.random.default_rng(n)
    for x in _grids(n, rng):
        y = np.sin(2 * np.pi * 5.7 * x) + 0.1 * rng.standard_normal(n)
        span = x[-1] - x[0]
        # inside, on every knot, both ends exactly, beyond both ends, a NaN
        xe = np.concatenate((rng.uniform(x[0], x[-1], 300), x, [x[0], x[-1]],
                             [x[0] - 0.1 * span, x[-1] + 0.1 * span, np.nan]))
        ours = CubicSpline(x, y, extrapolate=extrapolate)(xe)
        ref = interpolate.CubicSpline(x, y, extrapolate=extrapolate)(xe)
        assert _close(ours, ref, np.abs(y).max())


def test_several_records_along_an_axis_equal_scipy_to_rounding():
    rng = np.random.default_rng(7)
    x = np.arange(2_000) / 1000.0
    Q = rng.standard_normal((6, x.size)).cumsum(axis=1)
    xe = x[5:-5] - 0.000437        # a fractional delay, as the mode-1 fit and the two-axle use it
    for axis, Y in ((1, Q), (0, Q.T), (-1, Q)):
        ours = CubicSpline(x, Y, axis=axis)(xe)
        ref = interpolate.CubicSpline(x, Y, axis=axis)(xe)
        assert _close(ours, ref, np.abs(Y).max())
    Y3 = rng.standard_normal((3, x.size, 2))
    grid_2d = xe[:40].reshape(8, 5)
    ours = CubicSpline(x, Y3, axis=1)(grid_2d)
    ref = interpolate.CubicSpline(x, Y3, axis=1)(grid_2d)
    assert ours.shape == (3, 8, 5, 2)
    assert _close(ours, ref, np.abs(Y3).max())


def test_interpolates_and_is_exact_for_cubics():
    x = np.array([0.0, 0.3, 1.1, 1.5, 2.9, 3.0])
    cubic = lambda v: 2 * v**3 - v**2 + 0.5 * v - 4     # noqa: E731 - not-a-knot reproduces cubics
    s = CubicSpline(x, cubic(x))
    assert np.allclose(s(x), cubic(x), rtol=0, atol=1e-12)
    v = np.linspace(-1.0, 4.0, 101)
    assert np.allclose(s(v), cubic(v), rtol=0, atol=1e-10)


@pytest.mark.parametrize('x, y, match', [
    ([0.0], [1.0], 'at least 2'),
    ([0.0, 1.0, 1.0], [1.0, 2.0, 3.0], 'strictly increasing'),
    ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], 'strictly increasing'),
    ([0.0, np.nan, 1.0], [1.0, 2.0, 3.0], 'not all finite'),
    ([0.0, 1.0, 2.0], [1.0, 2.0], 'does not have 3 points'),
    ([[0.0, 1.0]], [1.0, 2.0], '1-D'),
])
def test_bad_input_is_a_clear_error(x, y, match):
    with pytest.raises(ValueError, match=match):
        CubicSpline(x, y)


def test_scalar_and_empty_points_are_shaped_as_scipy_shapes_them():
    x = np.linspace(0.0, 1.0, 11)
    y = np.cos(3 * x)
    ours, ref = CubicSpline(x, y), interpolate.CubicSpline(x, y)
    for xe in (0.37, np.float64(1.0), np.zeros(0), np.array([[0.1, 0.9]])):
        a, b = ours(xe), ref(xe)
        assert a.shape == b.shape
        assert _close(np.asarray(a), np.asarray(b), 1.0)


@pytest.mark.parametrize('n', [1, 2, 3, 5, 32, 33, 34, 65, 1_000, 1_001, 30_001])
def test_cyclic_reduction_equals_lapack_banded_solve(n):
    """solve_tridiagonal against scipy.linalg.solve_banded on random row-dominant systems,
    one and several right-hand sides; the ignored corners lower_0, upper_{n-1} set to junk."""
    rng = np.random.default_rng(n)
    lower, upper = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    diag = (np.abs(lower) + np.abs(upper) + rng.uniform(0.05, 1.0, n)) * rng.choice([-1, 1], n)
    lower[0], upper[-1] = 1e6, -1e6            # outside the matrix: must not matter
    ab = np.zeros((3, n))
    ab[0, 1:], ab[1], ab[2, :-1] = upper[:-1], diag, lower[1:]
    for m in (1, 3):
        rhs = rng.standard_normal((n, m))
        want = linalg.solve_banded((1, 1), ab, rhs)
        got = solve_tridiagonal(lower, diag, upper, rhs)
        assert got.shape == (n, m)
        assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()


def _exact_slopes(x, y):
    """The not-a-knot slopes in rational arithmetic: scipy's system, solved exactly."""
    X, Y = [Fraction(v) for v in x], [Fraction(v) for v in y]
    n = len(X)
    dx = [X[i + 1] - X[i] for i in range(n - 1)]
    m = [(Y[i + 1] - Y[i]) / dx[i] for i in range(n - 1)]
    A = [[Fraction(0)] * n for _ in range(n)]
    b = [Fraction(0)] * n
    for i in range(1, n - 1):
        A[i][i - 1], A[i][i], A[i][i + 1] = dx[i], 2 * (dx[i - 1] + dx[i]), dx[i - 1]
        b[i] = 3 * (dx[i] * m[i - 1] + dx[i - 1] * m[i])
    d = X[2] - X[0]
    A[0][0], A[0][1] = dx[1], d
    b[0] = ((dx[0] + 2 * d) * dx[1] * m[0] + dx[0] ** 2 * m[1]) / d
    d = X[-1] - X[-3]
    A[-1][-1], A[-1][-2] = dx[-2], d
    b[-1] = (dx[-1] ** 2 * m[-2] + (2 * d + dx[-1]) * dx[-2] * m[-1]) / d
    M = [row + [b[i]] for i, row in enumerate(A)]
    for c in range(n):                           # Gauss-Jordan; exact, so any nonzero pivot
        p = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[p] = M[p], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [a - f * e for a, e in zip(M[r], M[c])]
    return np.array([float(M[i][n] / M[i][i]) for i in range(n)])


def test_slopes_as_accurate_as_lapack_on_wildly_uneven_knots():
    """Knot spacings spread over five decades (an ill-conditioned system): against the exact
    slopes, cyclic reduction's error stays within a small factor of LAPACK's (measured: the
    same order, 1e-17 to 1e-12 of the largest slope), so dropping LAPACK loses nothing."""
    rng = np.random.default_rng(1)
    for n in range(4, 14):
        x = np.cumsum(10 ** rng.uniform(-4, 1, n))
        y = np.sin(x) + 0.1 * rng.standard_normal(n)
        exact = _exact_slopes(x, y)
        scale = np.abs(exact).max()
        ours = np.abs(CubicSpline(x, y)._c[2] - exact[:-1]).max() / scale
        scipys = np.abs(interpolate.CubicSpline(x, y).c[2] - exact[:-1]).max() / scale
        assert ours <= 10 * scipys + 1e-14, (n, ours, scipys)
