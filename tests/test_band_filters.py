"""filters.zero_phase_butter: the forward-backward Butterworth the two-axle delay and the mode-1
fit compare records with: no phase shift, gain 1 in the band, attenuation outside it, each row
of a block its own record."""
import numpy as np
import pytest

from cp_estimator.signal.filters import zero_phase_butter


def _digital_gain(f, fs, lo, hi, order):
    """|H|² of the bilinear Butterworth band-pass (lo > 0) or low-pass (lo = 0) at f."""
    w = np.tan(np.pi * f / fs)
    if lo == 0:
        return 1 / (1 + (w / np.tan(np.pi * hi / fs)) ** (2 * order))
    wl, wh = np.tan(np.pi * lo / fs), np.tan(np.pi * hi / fs)
    return 1 / (1 + ((w * w - wl * wh) / (w * (wh - wl))) ** (2 * order))


@pytest.mark.parametrize('fs, band, order', [
    (1000.0, (3.0, 12.0), 4),     # the mode-1 fit's band
    (2000.0, (1.0, 20.0), 4),     # the two-axle delay's band
    (1000.0, (0.0, 30.0), 4),     # a low-pass
    (500.0, (2.0, 40.0), 2),
])
def test_a_sine_is_scaled_by_the_zero_phase_gain(fs, band, order):
    """Away from the ends: the sine times |H(f)|², in phase; ~1 in the band, small outside."""
    t = np.arange(int(40 * fs)) / fs
    lo, hi = band
    centre = np.sqrt(lo * hi) if lo > 0 else 0.3 * hi
    inner = slice(int(10 * fs), -int(10 * fs))
    for f, expect in ((centre, 'pass'), (0.3 * lo, 'stop'), (3.0 * hi, 'stop')):
        if f <= 0 or f >= 0.45 * fs:
            continue
        x = np.sin(2 * np.pi * f * t + 0.4) + 3.0 * (lo > 0)        # an offset the band-pass removes
        g = _digital_gain(f, fs, lo, hi, order)
        y = zero_phase_butter(x, fs, band, order)
        assert np.max(np.abs(y - g * np.sin(2 * np.pi * f * t + 0.4))[inner]) < 1e-6
        assert (g > 0.99) if expect == 'pass' else (g < 0.03), (f, g)


def test_each_row_is_its_own_record_along_either_axis():
    rng = np.random.default_rng(7)
    rows = rng.standard_normal((7, 3001)).cumsum(axis=1)
    one_by_one = np.array([zero_phase_butter(r, 2000.0, (1.0, 20.0)) for r in rows])
    assert np.allclose(zero_phase_butter(rows, 2000.0, (1.0, 20.0), axis=1), one_by_one, rtol=0, atol=1e-12)
    assert np.allclose(zero_phase_butter(rows.T, 2000.0, (1.0, 20.0), axis=0), one_by_one.T, rtol=0, atol=1e-12)


def test_too_short_a_record_is_an_error():
    with pytest.raises(ValueError):
        zero_phase_butter(np.ones(20), 1000.0, (3.0, 12.0))
