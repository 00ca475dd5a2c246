"""Paper Fig. 10 processing: adjacent differences flag spikes; flagged samples interpolated."""
import numpy as np
import pytest

from cp_estimator.signal.discontinuities import remove_discontinuities

FS = 2000.0
T = np.arange(int(5 * FS)) / FS


def _smooth():
    return np.sin(2 * np.pi * 5.66 * T) + 0.4 * np.sin(2 * np.pi * 2.3 * T + 1.0)


def test_isolated_spikes_are_replaced_by_neighbours():
    x = _smooth()
    y = x.copy()
    spikes = [1000, 4000, 7321]
    for i in spikes:
        y[i] += 5.0  # one-sample rigid-disk style spike
    z, n = remove_discontinuities(y)
    # each spike flags itself and the two samples whose differences touch it
    assert n == 3 * len(spikes)
    assert np.max(np.abs(z - x)) < 1e-3
    assert np.array_equal(z[:900], x[:900])  # untouched elsewhere


def test_clean_signal_and_noise_are_untouched():
    x = _smooth()
    z, n = remove_discontinuities(x)
    assert n == 0 and np.array_equal(z, x)
    rng = np.random.default_rng(0)
    noisy = x + 0.05 * rng.standard_normal(x.size)
    z, n = remove_discontinuities(noisy)
    assert n == 0


def test_run_at_the_end_takes_the_neighbour_value():
    x = _smooth()
    y = x.copy()
    y[-1] += 10.0
    z, n = remove_discontinuities(y)
    assert n == 2 and z[-1] == pytest.approx(x[-3]) and z[-2] == pytest.approx(x[-3])


def test_threshold_factor_controls_sensitivity():
    x = _smooth()
    y = x.copy()
    d = np.median(np.abs(np.diff(x)))
    y[5000] += 6 * d  # jump of ~6x the typical step
    assert remove_discontinuities(y, threshold_factor=10.0)[1] == 0
    assert remove_discontinuities(y, threshold_factor=3.0)[1] >= 3


def test_degenerate_inputs():
    assert remove_discontinuities(np.zeros(10)) [1] == 0
    assert remove_discontinuities(np.array([1.0, 2.0]))[1] == 0
    with pytest.raises(ValueError, match="threshold_factor"):
        remove_discontinuities(np.zeros(10), threshold_factor=0.0)
    with pytest.raises(ValueError, match="1-D"):
        remove_discontinuities(np.zeros((3, 3)))
