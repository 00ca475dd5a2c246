"""band_filters.zero_phase_butter is scipy's sosfiltfilt of the same butter design, to the bit.

It only caches the design and the initial conditions, and runs the same two sosfilt passes
over the same odd extension: any difference would change the two-axle delay and the mode-1
fit, whose numbers the fleet trials and the demo report."""
import numpy as np
import pytest
from scipy import signal

from cp_estimator.signal.filters import zero_phase_butter


def scipy_reference(x, fs, band, order=4, axis=-1):
    lo, hi = band
    sos = (signal.butter(order, [lo, hi], btype='band', fs=fs, output='sos') if lo > 0
           else signal.butter(order, hi, btype='low', fs=fs, output='sos'))
    return signal.sosfiltfilt(sos, x, axis=axis)


@pytest.mark.parametrize('fs, band, order, n', [
    (1000.0, (3.0, 12.0), 4, 16_000),     # the mode-1 fit's band at 1 kHz, a 16 s crossing
    (2000.0, (1.0, 20.0), 4, 3_001),      # the two-axle delay band, a fast crossing
    (1000.0, (0.0, 30.0), 4, 500),        # low-pass
    (500.0, (2.0, 40.0), 2, 200),
])
def test_equals_scipy_to_the_bit(fs, band, order, n):
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n) + 3.0
    assert np.array_equal(zero_phase_butter(x, fs, band, order), scipy_reference(x, fs, band, order))
    rows = rng.standard_normal((7, n))
    assert np.array_equal(zero_phase_butter(rows, fs, band, order, axis=1),
                          scipy_reference(rows, fs, band, order, axis=1))
    assert np.array_equal(zero_phase_butter(rows.T, fs, band, order, axis=0),
                          scipy_reference(rows.T, fs, band, order, axis=0))
    # a second call (cached design) is the same again
    assert np.array_equal(zero_phase_butter(x, fs, band, order), scipy_reference(x, fs, band, order))


def test_too_short_a_record_is_an_error_as_in_scipy():
    x = np.ones(20)
    with pytest.raises(ValueError):
        scipy_reference(x, 1000.0, (3.0, 12.0))
    with pytest.raises(ValueError, match='needs more than 27'):
        zero_phase_butter(x, 1000.0, (3.0, 12.0))
