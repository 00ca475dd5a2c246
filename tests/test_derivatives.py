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


# --- the numpy implementation equals the scipy reference it replaced --------
# (scipy stays a test dependency; the product no longer imports it on this path)

def _scipy_reference(x, fs, config):
    """The previous implementation: scipy detrend + polyfit end padding + sosfiltfilt."""
    from scipy import signal

    from cp_estimator.signal.derivatives import _pad

    x0 = signal.detrend(x, type=config.detrend)
    sos = signal.butter(config.filter_order, config.cutoff_hz, btype="low", fs=fs, output="sos")
    n_fit = int(round(config.end_fit_s * fs))
    n_pad = int(round(config.pad_cycles * fs / config.cutoff_hz))
    n_pad = min(n_pad, x0.size - 1)
    k_fit, k_res, k_ext = np.arange(n_fit, dtype=float), np.arange(n_pad + 1.0), np.arange(-n_pad, 0.0)
    P = np.polynomial.polynomial
    ends = []
    for seg in (x0, x0[::-1]):
        c = P.polyfit(k_fit, seg[:n_fit], config.end_fit_degree)
        res = seg[: n_pad + 1] - P.polyval(k_res, c)
        ends.append(2.0 * res[0] - res[n_pad:0:-1] + P.polyval(k_ext, c))
    xp = np.concatenate([ends[0], x0, ends[1][::-1]])
    assert np.allclose(xp, _pad(x0, fs, config), rtol=0, atol=1e-12 * np.abs(xp).max())
    xf = signal.sosfiltfilt(sos, xp, padtype=None)
    d1 = np.gradient(xf, 1 / fs, edge_order=2)
    d2 = np.gradient(d1, 1 / fs, edge_order=2)
    return xf[n_pad : n_pad + x.size], d1[n_pad : n_pad + x.size], d2[n_pad : n_pad + x.size]


# measured max |new − scipy| / max |scipy| for d²: 1.0e-12 at 30 Hz, 1.6e-13 at
# 300 Hz, 1.5e-10 at 5 Hz (a 25 000-sample impulse response; both implementations
# lose digits as the poles approach z = 1, and 1/dt² amplifies it in d²)
@pytest.mark.parametrize("cutoff_hz, order, n, rtol", [(30.0, 4, 20000, 1e-11), (300.0, 4, 20000, 1e-11),
                                                        (30.0, 2, 20000, 1e-11), (30.0, 8, 20000, 1e-11),
                                                        (30.0, 4, 3000, 1e-11), (5.0, 4, 20000, 1e-9)])
def test_butter_path_equals_scipy_sosfiltfilt_to_round_off(cutoff_hz, order, n, rtol):
    rng = np.random.default_rng(7)
    x = _truth(T[:n])[0] + 9.81 + 0.02 * rng.standard_normal(n)
    cfg = DerivativeConfig(cutoff_hz=cutoff_hz, filter_order=order)
    for got, ref in zip(band_limited_derivatives(x, FS, cfg), _scipy_reference(x, FS, cfg)):
        assert np.max(np.abs(got - ref)) < rtol * np.max(np.abs(ref))


@pytest.mark.parametrize("n", [5, 40, 700, 6000, 30400])
def test_zero_phase_filter_equals_sosfiltfilt_both_code_paths(n):
    # n < 4·len(h): two passes; longer: one FFT pair + end correction
    from scipy import signal

    from cp_estimator.signal.derivatives import _butter_impulse, _zero_phase

    rng = np.random.default_rng(n)
    x = np.cumsum(rng.standard_normal(n)) * 0.01 + rng.standard_normal(n) + 5.0
    for order, fc in ((4, 30.0), (4, 300.0), (1, 30.0), (12, 30.0), (4, 800.0)):
        ref = signal.sosfiltfilt(signal.butter(order, fc, fs=FS, output="sos"), x, padtype=None)
        assert np.max(np.abs(_zero_phase(x, order, fc, FS) - ref)) < 1e-12 * np.max(np.abs(ref))
        h = _butter_impulse(order, fc, FS)[0]
        imp = np.zeros(h.size)
        imp[0] = 1.0
        h_ref = signal.sosfilt(signal.butter(order, fc, fs=FS, output="sos"), imp)
        assert np.max(np.abs(h - h_ref)) < 1e-12 * np.max(np.abs(h_ref))


def test_remove_offset_equals_scipy_detrend():
    from scipy import signal

    rng = np.random.default_rng(4)
    for n in (2, 3, 1000, 30001):
        x = 9.81 + 0.3 * np.arange(n) / n + rng.standard_normal(n)
        for mode in ("linear", "constant"):
            assert np.allclose(remove_offset(x, mode), signal.detrend(x, type=mode), rtol=0, atol=1e-12)
    x2 = rng.standard_normal((3, 500)) + 1.0  # along the last axis, like scipy
    assert np.allclose(remove_offset(x2), signal.detrend(x2, type="linear"), rtol=0, atol=1e-12)


def test_default_analysis_does_not_import_scipy():
    # a fresh replay pays ~0.5 s for scipy.signal: the default pipeline must not need it
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from cp_estimator.crossing.pipeline import process_crossing\n"
        "t = np.arange(6000) / 2000.0\n"
        "x = 9.81 + np.sin(2 * np.pi * 5.66 * t) + 0.01 * np.sin(2 * np.pi * 300 * t)\n"
        "r = process_crossing(t, 0.5 * x, x, 2.0)\n"
        "assert r.valid, r.reason\n"
        "print(sorted(m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_end_fit_matrices_are_numpy_polynomials_to_the_bit():
    """The end padding's Vandermonde matrices come from np.vander (no numpy.polynomial import);
    they must be polyvander's exactly, and the fit matrix must solve polyfit's problem."""
    from cp_estimator.signal.derivatives import _end_fit_matrices
    n_fit, n_pad, degree = 400, 1333, 3
    fit, v_res, v_ext = _end_fit_matrices(n_fit, n_pad, degree)
    pv = np.polynomial.polynomial.polyvander
    assert np.array_equal(v_res, pv(np.arange(n_pad + 1, dtype=float), degree))
    assert np.array_equal(v_ext, pv(np.arange(-n_pad, 0, dtype=float), degree))
    y = np.random.default_rng(0).standard_normal(n_fit)
    k = np.arange(n_fit, dtype=float)
    want = np.polynomial.polynomial.polyfit(k, y, degree)
    # the fitted curves, not the coefficients (k**3 reaches 6e7: the coefficients are
    # ill-conditioned, the fit is not); measured 3e-11 apart on unit-variance data
    assert np.abs(pv(k, degree) @ (fit @ y) - pv(k, degree) @ want).max() <= 1e-9
