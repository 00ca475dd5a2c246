"""Windowed, zero-padded FFT, interpolated peak and the validity rule."""
import numpy as np
import pytest

from cp_estimator.signal.spectrum import Spectrum, SpectrumConfig, amplitude_spectrum, identify_frequency, identify_peak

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
     dict(min_prominence_ratio=0.5), dict(min_peak_to_median=0.0), dict(plot_max_hz=0.0),
     dict(background_excludes_hz=-0.1)],
)
def test_bad_config(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        SpectrumConfig(**kw)


# --- the lines are those of the padded rfft, on its grid -------------------------------

@pytest.mark.parametrize("n", [3000, 15000, 30000, 31234])
def test_band_limited_spectrum_equals_padded_rfft(n):
    # the band's lines are the first lines of the 8x padded rfft, on the same grid
    from scipy import fft as sp_fft
    from scipy import signal

    rng = np.random.default_rng(n)
    t = np.arange(n) / FS
    x = np.sin(2 * np.pi * 5.66 * t) + 0.3 * np.sin(2 * np.pi * 11.35 * t) + 0.05 * rng.standard_normal(n)
    w = signal.get_window("hann", n, fftbins=False)
    nfft = sp_fft.next_fast_len(8 * n, real=True)
    ref = np.abs(sp_fft.rfft(w * x, nfft)) * (2.0 / w.sum())
    spec = amplitude_spectrum(x, FS, max_hz=22.0)
    k = spec.amplitude.size
    assert spec.frequencies_hz[-1] > 22.0 and k < ref.size
    assert np.array_equal(spec.frequencies_hz, np.arange(k) * (FS / nfft))
    assert np.max(np.abs(spec.amplitude - ref[:k])) < 1e-13 * ref.max()
    full = amplitude_spectrum(x, FS)
    assert full.amplitude.size == ref.size and np.max(np.abs(full.amplitude - ref)) < 1e-13 * ref.max()
    est, s2 = identify_frequency(x, FS)
    assert est.valid and est.frequency_hz == pytest.approx(5.66, abs=0.01 * est.resolution_hz + 1e-4)
    assert s2.frequencies_hz[-1] >= SpectrumConfig().plot_max_hz


def test_other_windows_still_come_from_scipy():
    from scipy import fft as sp_fft
    from scipy import signal

    t = _t(3.0)
    x = np.sin(2 * np.pi * 5.66 * t)
    cfg = SpectrumConfig(window="blackman")
    w = signal.get_window("blackman", t.size, fftbins=False)
    nfft = sp_fft.next_fast_len(8 * t.size, real=True)
    ref = np.abs(sp_fft.rfft(w * x, nfft)) * (2.0 / w.sum())
    spec = amplitude_spectrum(x, FS, cfg, max_hz=25.0)
    assert np.max(np.abs(spec.amplitude - ref[: spec.amplitude.size])) < 1e-13 * ref.max()
    est, _ = identify_frequency(x, FS, cfg)
    assert est.valid and est.frequency_hz == pytest.approx(5.66, abs=0.01)


# --- band-limited signals: lines from every D-th sample (spectrum.decimation_step) -------------

def _pipeline_signals(duration_s=15.0, speed=2.0):
    """The CP, axle and body signals of process_crossing on a quarter-car crossing (Eq. 2 driven
    by a 5.66 Hz CP and broadband content, +g and 2 % noise): band-limited at 30 Hz."""
    from qc_ode import measured_crossing

    from cp_estimator.crossing.pipeline import process_crossing

    t = _t(duration_s)
    body, axle = measured_crossing(t)
    est = process_crossing(t, body, axle, speed)
    return est.cp_acc_mps2, est.axle_acc_mps2, est.body_acc_mps2


def test_decimation_step_rule():
    from cp_estimator.signal.derivatives import DerivativeConfig
    from cp_estimator.signal.spectrum import BandLimit, decimation_step

    limit = DerivativeConfig().band_limit()
    assert limit == BandLimit(30.0, 4)
    assert decimation_step(FS, 240000, 22.0, limit) == 4          # first alias at 478 Hz: 2.4e-10
    assert decimation_step(FS, 240000, 22.0, None) == 1           # not known to be band-limited
    assert decimation_step(FS, 3 * 5**7, 22.0, limit) == 3        # D must divide nfft
    assert decimation_step(FS, 3**11, 22.0, BandLimit(300.0, 4)) == 1  # a wide band: no room
    assert decimation_step(1000.0, 120000, 22.0, limit) == 2
    assert decimation_step(FS, 240000, 400.0, BandLimit(10.0, 4)) == 2  # top below the new Nyquist
    assert DerivativeConfig(method="savgol").band_limit() is None  # side lobes: no bound


@pytest.mark.parametrize("duration_s", [1.5, 4.0, 15.0])
def test_band_limited_lines_from_every_dth_sample_equal_the_full_rate_ones(duration_s):
    from cp_estimator.signal.derivatives import DerivativeConfig
    from cp_estimator.signal.spectrum import decimation_step, identify_peak

    limit = DerivativeConfig().band_limit()
    for x in _pipeline_signals(duration_s):
        full = amplitude_spectrum(x, FS, max_hz=22.0)
        fast = amplitude_spectrum(x, FS, max_hz=22.0, band_limit=limit)
        nfft = int(round(FS / full.frequencies_hz[1]))
        assert decimation_step(FS, nfft, full.frequencies_hz[-1], limit) > 1
        assert np.array_equal(fast.frequencies_hz, full.frequencies_hz)
        assert (fast.resolution_hz, fast.n_samples) == (full.resolution_hz, full.n_samples)
        # measured: up to 1.4e-8 of the peak, 9e-9 Hz, 2.4e-8 and 7e-8 relative (1.5 s; the
        # window's leakage over fs/D), 10-100x less at 15 s
        assert np.max(np.abs(fast.amplitude - full.amplitude)) < 1e-7 * full.amplitude.max()
        a, b = identify_peak(full), identify_peak(fast)
        assert a.valid == b.valid and abs(a.candidate_hz - b.candidate_hz) < 1e-7
        assert b.prominence == pytest.approx(a.prominence, rel=1e-6)
        assert b.peak_to_median == pytest.approx(a.peak_to_median, rel=1e-6)


def test_a_false_band_limit_shows_in_the_lines():
    # control: white noise is not band-limited; told that it is, its lines are aliased
    # (the check above would fail by orders of magnitude)
    from cp_estimator.signal.derivatives import DerivativeConfig

    x = np.sin(2 * np.pi * 5.66 * _t(15.0)) + np.random.default_rng(3).standard_normal(int(15 * FS))
    full = amplitude_spectrum(x, FS, max_hz=22.0)
    fast = amplitude_spectrum(x, FS, max_hz=22.0, band_limit=DerivativeConfig().band_limit())
    assert np.max(np.abs(fast.amplitude - full.amplitude)) > 1e-2 * full.amplitude.max()


#: a pooled modal-fit profile of 20 highway crossings (15-25 m/s) of the 15 m Table 1 bridge,
#: 4-8 Hz every 0.1 Hz, normalised (road 5 of docs/vehicle_trials.md; FE f1 5.659 Hz)
HIGHWAY_PROFILE = np.array([
    0.427, 0.483, 0.517, 0.537, 0.527, 0.511, 0.540, 0.589, 0.613, 0.628, 0.644, 0.678, 0.743, 0.826,
    0.905, 0.967, 0.999, 0.987, 0.931, 0.838, 0.723, 0.603, 0.499, 0.420, 0.366, 0.332, 0.307, 0.286,
    0.263, 0.238, 0.212, 0.187, 0.164, 0.144, 0.126, 0.113, 0.106, 0.104, 0.109, 0.120, 0.137])


def test_the_background_of_a_broad_lobe_in_a_narrow_band_leaves_the_lobe_out():
    """Fast crossings pool to a main lobe ~v/L wide: in a 4-8 Hz band the band median sits on the
    lobe's own flank and refuses a clear peak; measured beyond the lobe (the fastest crossing's
    v/L), the peak stands well over its background and passes. A profile without a peak is
    refused either way, and a band that lies inside the lobe has no background to measure."""
    f = np.linspace(4.0, 8.0, HIGHWAY_PROFILE.size)
    res_hz = 24.6 / 15.0
    pooled = Spectrum(f, HIGHWAY_PROFILE, res_hz, 16)
    rule = dict(band_low_hz=4.0, band_high_hz=8.0, min_prominence_ratio=1.5, min_peak_to_median=2.57)
    plain = identify_peak(pooled, SpectrumConfig(**rule))
    assert not plain.valid and "the band median (need" in plain.reason and plain.peak_to_median < 2.1
    lobe = identify_peak(pooled, SpectrumConfig(**rule, background_excludes_hz=res_hz))
    assert lobe.valid and lobe.frequency_hz == pytest.approx(5.63, abs=0.03) and lobe.peak_to_median > 5
    for seed in range(5):   # the same band and rule on a profile of noise alone
        noise = np.abs(np.random.default_rng(seed).standard_normal(f.size)) + 1.0
        assert not identify_peak(Spectrum(f, noise, res_hz, 16),
                                 SpectrumConfig(**rule, background_excludes_hz=res_hz)).valid
    narrow = identify_peak(pooled, SpectrumConfig(**dict(rule, band_low_hz=4.5, band_high_hz=7.0),
                                                  background_excludes_hz=res_hz))
    assert not narrow.valid and "no background" in narrow.reason
