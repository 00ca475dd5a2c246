"""Band-limited derivatives: accuracy vs analytic truth, offsets, ends, band limit."""
import numpy as np
import pytest

from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives, low_pass, remove_offset

FS = 2000.0
T = np.arange(int(10 * FS)) / FS
F_HZ = np.array([1.3, 1.9, 5.66, 9.2, 11.35, 15.0])


def _truth(t=T):
    rng = np.random.default_rng(0)
    a = rng.uniform(0.5, 1.5, F_HZ.size)
    ph = rng.uniform(0, 2 * np.pi, F_HZ.size)
    w = 2 * np.pi * F_HZ
    arg = np.outer(t, w) + ph
    return (a * np.sin(arg)).sum(1), (a * w * np.cos(arg)).sum(1), (-a * w**2 * np.sin(arg)).sum(1)


def _nrmse(a, b):
    return np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2))


@pytest.mark.parametrize("method", ["butter", "spectral"])
def test_clean_signal_derivatives_match_truth_over_whole_record(method):
    x, d1, d2 = _truth()
    xf, g1, g2 = band_limited_derivatives(x + 9.81, FS, DerivativeConfig(method=method))
    # measured: 0.37 / 0.33 % (d1) and 0.66 / 0.55 % (d2, butter / spectral), ends included
    assert _nrmse(g1, d1) < 0.01
    assert _nrmse(g2, d2) < 0.015
    assert _nrmse(xf, remove_offset(x, "linear")) < 0.01


def test_noisy_second_derivative_error_matches_the_documented_table():
    x, _, d2 = _truth()
    rng = np.random.default_rng(1)
    xn = x + 9.81 + 0.02 * x.std() * rng.standard_normal(x.size)
    _, _, g2 = band_limited_derivatives(xn, FS)
    assert _nrmse(g2, d2) < 0.025  # table: 0.015 at 30 Hz
    # without a band limit the same noise swamps the second derivative
    raw = np.gradient(np.gradient(xn, 1 / FS), 1 / FS)
    assert _nrmse(raw, d2) > 5


def test_savgol_option_runs_and_is_worse_at_same_cutoff():
    x, _, d2 = _truth()
    rng = np.random.default_rng(2)
    xn = x + 0.02 * x.std() * rng.standard_normal(x.size)
    e_b = _nrmse(band_limited_derivatives(xn, FS)[2], d2)
    e_s = _nrmse(band_limited_derivatives(xn, FS, DerivativeConfig(method="savgol"))[2], d2)
    assert e_b < e_s


def test_gravity_offset_and_drift_are_removed():
    x = 9.81 + 0.05 + 0.01 * T  # gravity + bias + slow drift
    xf, d1, d2 = band_limited_derivatives(x, FS)
    assert np.max(np.abs(xf)) < 1e-9 and np.max(np.abs(d1)) < 1e-7 and np.max(np.abs(d2)) < 1e-4
    assert abs(remove_offset(x, "constant").mean()) < 1e-12
    assert np.allclose(remove_offset(x, "none"), x)


def test_band_limit_suppresses_high_frequency():
    x = np.sin(2 * np.pi * 100 * T)
    xf, _, d2 = band_limited_derivatives(x, FS)
    assert np.std(xf[200:-200]) < 1e-3 * np.std(x)
    # gain is 0.5 at the cut-off (definition of cutoff_hz)
    y = np.sin(2 * np.pi * 30.0 * T)
    g = np.std(low_pass(y, FS)[2000:-2000]) / np.std(y[2000:-2000])
    assert abs(g - 0.5) < 0.01


def test_short_record_and_ends_are_handled():
    t = np.arange(300) / FS  # 0.15 s: shorter than the default padding needs
    x = np.sin(2 * np.pi * 5 * t)
    xf, d1, d2 = band_limited_derivatives(x, FS)
    assert xf.shape == d1.shape == d2.shape == x.shape and np.all(np.isfinite(d2))


@pytest.mark.parametrize(
    "kw",
    [dict(cutoff_hz=0.0), dict(cutoff_hz=np.nan), dict(method="fd"), dict(filter_order=0),
     dict(pad_cycles=-1.0), dict(detrend="quadratic"), dict(end_fit_s=-0.1), dict(savgol_polyorder=1)],
)
def test_bad_config_raises_value_error_naming_the_parameter(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        DerivativeConfig(**kw)


def test_cutoff_above_nyquist_raises():
    with pytest.raises(ValueError, match="cutoff_hz"):
        band_limited_derivatives(np.zeros(100), 50.0)


# --- the scheme: the forward-backward Butterworth, then central differences -------------

@pytest.mark.parametrize("cutoff_hz, order", [(30.0, 4), (300.0, 4), (30.0, 2), (30.0, 8), (5.0, 4)])
@pytest.mark.parametrize("ratio", [0.2, 1.0, 2.0])
def test_a_sine_comes_out_scaled_by_the_zero_phase_gain_and_differentiated(cutoff_hz, order, ratio):
    """Away from the ends, a sine at f = ratio x cutoff comes out of the band limit scaled by
    the digital Butterworth's squared gain 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^(2n))
    (0.5 at the cut-off) with no phase shift, and its derivatives are np.gradient's central
    differences of it (a factor sin(w dt) / (w dt) each). Measured: within 3e-11."""
    t = T[:20000]
    cfg = DerivativeConfig(cutoff_hz=cutoff_hz, filter_order=order, detrend="none")
    f = ratio * cutoff_hz
    w, dt = 2 * np.pi * f, 1 / FS
    x = np.sin(w * t + 0.3)
    gain = 1 / (1 + (np.tan(np.pi * f / FS) / np.tan(np.pi * cutoff_hz / FS)) ** (2 * order))
    c = np.sin(w * dt) / (w * dt)
    xf, d1, d2 = band_limited_derivatives(x, FS, cfg)
    trim = int(FS * max(1.0, 15.0 / cutoff_hz))       # 1 s, or 15 periods of the cut-off
    inner = slice(trim, -trim)
    assert np.max(np.abs(xf - gain * x)[inner]) < 1e-9
    assert np.max(np.abs(d1 - gain * c * w * np.cos(w * t + 0.3))[inner]) < 1e-9 * w
    assert np.max(np.abs(d2 + gain * c * c * w * w * x)[inner]) < 1e-9 * w * w
    assert np.max(np.abs(low_pass(x, FS, cfg) - gain * x)[inner]) < 1e-9


def test_remove_offset_equals_scipy_detrend():
    from scipy import signal

    rng = np.random.default_rng(4)
    for n in (2, 3, 1000, 30001):
        x = 9.81 + 0.3 * np.arange(n) / n + rng.standard_normal(n)
        for mode in ("linear", "constant"):
            assert np.allclose(remove_offset(x, mode), signal.detrend(x, type=mode), rtol=0, atol=1e-12)
    x2 = rng.standard_normal((3, 500)) + 1.0  # along the last axis, like scipy
    assert np.allclose(remove_offset(x2), signal.detrend(x2, type="linear"), rtol=0, atol=1e-12)
