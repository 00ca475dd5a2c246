"""Mode-1 output-error profile driven by the tyre force (cp_estimator.fusion.modal_fit), synthetic.

The synthetic bridge is integrated at 2 kHz with scipy's ODE-exact lsim (not the
module's own bilinear filter), so the test checks the physics model, not the code
against itself."""
import numpy as np
import pytest
from scipy import signal

from cp_estimator.signal.derivatives import low_pass
from cp_estimator.fusion.modal_fit import ModalFitConfig, modal_profile, mode_shape, tyre_force, tyre_force_parts

L = 15.0
F1 = 5.66
ZETA = 0.02


def bridge_at_contact(t, xs, Ps, f1=F1, zeta=ZETA):
    """d²/dt²[φ(x_a) q] per axle, q from lsim of q'' + 2ζω q' + ω² q = Σ φ(x_a) P_a."""
    w = 2 * np.pi * f1
    p = sum(mode_shape(x, L) * P for x, P in zip(xs, Ps))
    _, q, _ = signal.lsim(([1.0], [1.0, 2 * zeta * w, w * w]), p, t)
    fs = 1 / (t[1] - t[0])
    return [np.gradient(np.gradient(mode_shape(x, L) * q, 1 / fs), 1 / fs) for x in xs]


def _peak(f, fe):
    i = int(np.argmax(fe))
    y0, y1, y2 = np.log(fe[i - 1:i + 2])
    return f[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (f[1] - f[0])


@pytest.mark.parametrize("v", [2.5, 8.0])
def test_single_axle_profile_peaks_at_f1(v):
    rng = np.random.default_rng(int(v))
    fs = 2000.0
    t = np.arange(0, L / v, 1 / fs)
    x = v * t
    P = 98.1e3 + 3e3 * np.sin(2 * np.pi * 1.9 * t) + 1e3 * rng.normal(size=t.size).cumsum() / np.sqrt(t.size)
    (g,) = bridge_at_contact(t, [x], [P])
    r = g * 1e-5 + rng.normal(0, 0.3 * np.std(g * 1e-5), t.size)   # unknown modal scale, 30 % noise
    k = 10
    f = np.arange(4.0, 8.0, 0.02)
    fe = modal_profile(t[::k], [x[::k]], [P[::k]], t[::k], r[::k], f, L)
    assert abs(_peak(f, fe) - F1) / F1 < 0.003
    assert fe.max() > 0.5


def test_two_axle_profile_peaks_at_f1():
    rng = np.random.default_rng(1)
    fs, v, d = 2000.0, 6.0, 4.0
    t = np.arange(0, (L + d) / v, 1 / fs)
    xf, xr = v * t, v * t - d
    Pf = 49e3 + 2e3 * np.sin(2 * np.pi * 1.9 * t)
    Pr = 49e3 + 2e3 * np.sin(2 * np.pi * 1.9 * t + 1.0)
    gf, gr = bridge_at_contact(t, [xf, xr], [Pf, Pr])
    tau = d / v
    tr = t[t >= tau]
    r = np.interp(tr, t, gr) - np.interp(tr - tau, t, gf)
    # the rear axle enters a vibrating bridge: a kink in φ(x_r) q, a spike in its second
    # derivative; the product's CP is band-limited at 30 Hz before it is decimated
    r = low_pass(r, fs)
    r = r + rng.normal(0, 0.2 * np.std(r), r.size)
    k = 10
    f = np.arange(4.0, 8.0, 0.02)
    fe = modal_profile(t[::k], [xf[::k], xr[::k]], [Pf[::k], Pr[::k]], tr[::k], r[::k], f, L, tau_s=tau)
    assert abs(_peak(f, fe) - F1) / F1 < 0.003


def _band_noise(rng, t, lo, hi, fs):
    b, a = signal.butter(2, [lo / (fs / 2), hi / (fs / 2)], "band")
    return signal.lfilter(b, a, rng.normal(size=t.size))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_force_parts_free_the_fit_from_the_assumed_mass_ratio(seed):
    # A light body (1 t per axle) on an 8.9 t assumption: the assumed total force weights the
    # body's part 8.9 x too much, which moves the peak; the parts, a scale each, do not care.
    rng = np.random.default_rng(seed)
    fs, v = 2000.0, 4.0
    t = np.arange(0, L / v, 1 / fs)
    x = v * t
    ab = 0.8 * _band_noise(rng, t, 1.0, 9.0, fs)
    aw = 2.0 * _band_noise(rng, t, 4.0, 15.0, fs)
    mb, mw = 1000.0, 1100.0
    P_true = tyre_force(ab, aw, mb, mw)
    (g,) = bridge_at_contact(t, [x], [P_true])
    r = g * 1e-5
    r = r + rng.normal(0, 0.2 * np.std(r), t.size)
    k, f = 10, np.arange(4.0, 8.0, 0.01)
    assumed = tyre_force(ab, aw, 8900.0, mw)
    parts = tyre_force_parts(ab, aw, 8900.0, mw)
    assert np.allclose(parts.sum(axis=0), assumed)
    fe_parts = modal_profile(t[::k], [x[::k]], [parts[:, ::k]], t[::k], r[::k], f, L)
    fe_true = modal_profile(t[::k], [x[::k]], [P_true[::k]], t[::k], r[::k], f, L)
    fe_assumed = modal_profile(t[::k], [x[::k]], [assumed[::k]], t[::k], r[::k], f, L)
    assert abs(_peak(f, fe_parts) - F1) / F1 < 0.003
    # the parts span the true force: they explain at least what it does, at every candidate
    assert np.all(fe_parts >= fe_true - 1e-9)
    assert fe_parts.max() > 0.6
    assert fe_assumed.max() < fe_parts.max()
    assert abs(_peak(f, fe_assumed) - F1) / F1 > 0.004     # the bias the parts remove (0.6-2.3 %)


def test_force_parts_of_one_total_reduce_to_the_total_fit():
    # parts that are proportional to one force: the same explained fraction as that force
    rng = np.random.default_rng(5)
    fs, v = 200.0, 5.0
    t = np.arange(0, L / v, 1 / fs)
    P = 98e3 + 2e3 * _band_noise(rng, t, 1.0, 20.0, fs)
    (g,) = bridge_at_contact(t, [v * t], [P])
    f = np.arange(4.0, 8.0, 0.05)
    one = modal_profile(t, [v * t], [P], t, g, f, L)
    two = modal_profile(t, [v * t], [np.stack([0.3 * P, 0.7 * P])], t, g, f, L)
    np.testing.assert_allclose(two, one, rtol=1e-6, atol=1e-9)


def test_tyre_force_static_and_config():
    assert tyre_force(np.zeros(3), np.zeros(3), 8900.0, 1100.0)[0] == pytest.approx(10000 * 9.80665)
    with pytest.raises(ValueError, match="damping_ratio"):
        ModalFitConfig(damping_ratio=0.7)


@pytest.mark.parametrize("fs", [200.0, 1000.0, 2000.0])
@pytest.mark.parametrize("f_hz", [3.0, 5.66, 12.0])
def test_closed_form_bilinear_equals_scipy(fs, f_hz):
    """_sdof_coefficients is signal.bilinear of the prewarped SDOF, in closed form."""
    from cp_estimator.fusion.modal_fit import _sdof_coefficients
    b, a = _sdof_coefficients(fs, f_hz, ZETA)
    w = 2 * fs * np.tan(np.pi * f_hz / fs)
    b_ref, a_ref = signal.bilinear([1.0], [1.0, 2 * ZETA * w, w * w], fs)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("tau", [None, 0.6])
@pytest.mark.parametrize("trim", [0.0, 0.1])
def test_blocked_profile_equals_one_candidate_at_a_time(tau, trim):
    """modal_profile (blocks of candidates, one spline per block) against the plain loop it
    replaced: per f, scipy's bilinear SDOF, its own CubicSpline, the second derivative."""
    from scipy.interpolate import CubicSpline
    rng = np.random.default_rng(3)
    fs, v = 500.0, 6.0
    t = np.arange(0, (L + 4.0) / v, 1 / fs)
    xs = [v * t] if tau is None else [v * t, v * t - 4.0]
    Ps = [98e3 + 2e3 * rng.normal(size=t.size) for _ in xs]
    tr = t if tau is None else t[: t.size - int(tau * fs)] + tau
    r = rng.normal(size=tr.size)
    f_grid = np.linspace(4.0, 8.0, 70)      # three blocks, the last one partial
    cfg = ModalFitConfig(edge_trim_s=trim)
    got = modal_profile(t, xs, Ps, tr, r, f_grid, L, tau, cfg)

    if trim:    # the residual's ends are left out before the band-pass, the model is not cut
        keep = (tr >= tr[0] + trim) & (tr <= tr[-1] - trim)
        tr, r = tr[keep], r[keep]
    sos = signal.butter(4, cfg.band_hz, btype="band", fs=fs, output="sos")
    rb = signal.sosfiltfilt(sos, r - r.mean())
    p = sum(mode_shape(x, L) * P for x, P in zip(xs, Ps))
    if tau is None:
        ph_r = mode_shape(np.interp(tr, t, xs[0]), L)
    else:
        ph_r = mode_shape(np.interp(tr, t, xs[1]), L)
        ph_f = mode_shape(np.interp(tr - tau, t, xs[0]), L)
    want = []
    for f in f_grid:
        w = 2 * fs * np.tan(np.pi * f / fs)
        q = signal.lfilter(*signal.bilinear([1.0], [1.0, 2 * cfg.damping_ratio * w, w * w], fs), p)
        qs = CubicSpline(t, q)
        u = ph_r * qs(tr) if tau is None else ph_r * qs(tr) - ph_f * qs(tr - tau)
        s = np.gradient(np.gradient(u, 1 / fs), 1 / fs)
        sb = signal.sosfiltfilt(sos, s - s.mean())
        want.append((sb @ rb) ** 2 / ((sb @ sb) * (rb @ rb)))
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-14)
