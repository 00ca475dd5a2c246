"""Windowed, zero-padded FFT, interpolated peak and the validity rule."""
import numpy as np
import pytest

from cp_estimator.spectrum import SpectrumConfig, amplitude_spectrum, identify_frequency

FS = 2000.0


def _t(duration_s):
    return np.arange(int(duration_s * FS)) / FS


@pytest.mark.parametrize("f0, duration", [(5.659, 7.5), (5.1, 15.0), (11.35, 1.5), (3.3, 3.0)])
def test_single_tone_frequency_and_resolution(f0, duration):
    t = _t(duration)
    est, spec = identify_frequency(np.sin(2 * np.pi * f0 * t + 0.3), FS)
    assert est.valid, est.reason
    assert abs(est.frequency_hz - f0) < 0.01 * est.resolution_hz + 1e-4
    assert est.resolution_hz == pytest.approx(1.0 / duration, rel=1e-3)
    assert est.n_samples == t.size
    # amplitude spectrum is calibrated: unit sine -> peak ~1 (Hann scalloping with padding < 1 %)
    assert est.peak_amplitude == pytest.approx(1.0, abs=0.01)


def test_normalised_spectrum_for_plotting():
    t = _t(7.5)
    spec = amplitude_spectrum(3 * np.sin(2 * np.pi * 5.66 * t) + np.sin(2 * np.pi * 11.35 * t), FS)
    f, a = spec.normalised(20.0)
    assert f[-1] <= 20.0 and f[-1] > 19.9 and a.max() == pytest.approx(1.0)
    assert a[np.argmin(np.abs(f - 11.35))] == pytest.approx(1 / 3, abs=0.02)


def test_noise_only_is_invalid():
    for seed in range(5):
        est, _ = identify_frequency(np.random.default_rng(seed).standard_normal(int(15 * FS)), FS)
        assert not est.valid and np.isnan(est.frequency_hz) and "no dominant peak" in est.reason


def test_two_equal_peaks_are_invalid():
    t = _t(7.5)
    est, _ = identify_frequency(np.sin(2 * np.pi * 5.66 * t) + 0.95 * np.sin(2 * np.pi * 11.35 * t), FS)
    assert not est.valid and est.prominence < 2 and np.isfinite(est.candidate_hz)
    assert est.second_peak_hz == pytest.approx(11.35, abs=0.05)


def test_peak_outside_band_is_invalid():
    t = _t(7.5)
    # a strong 0.9 Hz component (quasi-static content) whose main lobe spills over the 1 Hz edge
    est, _ = identify_frequency(np.sin(2 * np.pi * 0.9 * t) + 0.001 * np.sin(2 * np.pi * 7 * t), FS)
    assert not est.valid and "band edge" in est.reason


def test_band_is_configurable():
    t = _t(7.5)
    x = np.sin(2 * np.pi * 5.66 * t) + 0.5 * np.sin(2 * np.pi * 22.6 * t)
    est, _ = identify_frequency(x, FS, SpectrumConfig(band_low_hz=15.0, band_high_hz=30.0))
    assert est.valid and est.frequency_hz == pytest.approx(22.6, abs=0.01)


@pytest.mark.parametrize(
    "kw",
    [dict(window="nope"), dict(zero_pad_factor=0), dict(band_low_hz=-1.0), dict(band_high_hz=0.5),
     dict(min_prominence_ratio=0.5), dict(min_peak_to_median=0.0), dict(plot_max_hz=0.0)],
)
def test_bad_config(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        SpectrumConfig(**kw)
