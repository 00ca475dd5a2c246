"""cubic_spline.CubicSpline is scipy.interpolate.CubicSpline (not-a-knot) to the bit.

It exists only to spare a fresh process scipy.interpolate's import (~0.7 s against ~0.3 s for
scipy.linalg); the two-axle delay, the mode-1 fit and the road learner use it, so any difference
would change the numbers they report."""
import numpy as np
import pytest
from scipy import interpolate

from cp_estimator.cubic_spline import CubicSpline


def _grids(n, rng):
    uniform = np.arange(n) * 0.0005 + 12.25
    uneven = np.cumsum(rng.uniform(0.2, 1.8, n)) * 1e-3
    return uniform, uneven


@pytest.mark.parametrize('n', [2, 3, 4, 5, 50, 16_001])
@pytest.mark.parametrize('extrapolate', [True, False])
def test_values_equal_scipy_to_the_bit(n, extrapolate):
    rng = np.random.default_rng(n)
    for x in _grids(n, rng):
        y = np.sin(2 * np.pi * 5.7 * x) + 0.1 * rng.standard_normal(n)
        span = x[-1] - x[0]
        # inside, on every knot, both ends exactly, beyond both ends, a NaN
        xe = np.concatenate((rng.uniform(x[0], x[-1], 300), x, [x[0], x[-1]],
                             [x[0] - 0.1 * span, x[-1] + 0.1 * span, np.nan]))
        ours = CubicSpline(x, y, extrapolate=extrapolate)(xe)
        ref = interpolate.CubicSpline(x, y, extrapolate=extrapolate)(xe)
        assert np.array_equal(ours, ref, equal_nan=True)


def test_several_records_along_an_axis_equal_scipy():
    rng = np.random.default_rng(7)
    x = np.arange(2_000) / 1000.0
    Q = rng.standard_normal((6, x.size)).cumsum(axis=1)
    xe = x[5:-5] - 0.000437        # a fractional delay, as the mode-1 fit and the two-axle use it
    for axis, Y in ((1, Q), (0, Q.T), (-1, Q)):
        ours = CubicSpline(x, Y, axis=axis)(xe)
        ref = interpolate.CubicSpline(x, Y, axis=axis)(xe)
        assert ours.shape == ref.shape
        assert np.array_equal(ours, ref)
    Y3 = rng.standard_normal((3, x.size, 2))
    grid_2d = xe[:40].reshape(8, 5)
    ours = CubicSpline(x, Y3, axis=1)(grid_2d)
    ref = interpolate.CubicSpline(x, Y3, axis=1)(grid_2d)
    assert ours.shape == ref.shape == (3, 8, 5, 2)
    assert np.array_equal(ours, ref)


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
        assert np.array_equal(a, b)
