"""Fast crossings (issue 21, item 5): the CPs' end transients are left out of the mode-1 fit, the
ceiling study measures what a fast crossing carries, and a short urban trial gives an estimate."""
import numpy as np
import pytest

from cp_estimator.fusion.modal_fit import ModalFitConfig, modal_profile, mode_shape

L = 15.0
F1 = 5.66


def _bridge(t, x, P, f1=F1, zeta=0.02):
    from scipy import signal
    w = 2 * np.pi * f1
    _, q, _ = signal.lsim(([1.0], [1.0, 2 * zeta * w, w * w]), mode_shape(x, L) * P, t)
    dt = t[1] - t[0]
    return np.gradient(np.gradient(mode_shape(x, L) * q, dt), dt)


def test_default_trim_is_three_periods_of_the_cp_band_limit():
    from cp_estimator.signal.derivatives import DerivativeConfig
    assert ModalFitConfig().edge_trim_s == pytest.approx(3.0 / DerivativeConfig().cutoff_hz)
    with pytest.raises(ValueError, match="edge_trim_s"):
        ModalFitConfig(edge_trim_s=-0.1)


@pytest.mark.parametrize("v", [12.0, 20.0])
def test_a_transient_at_the_record_ends_is_left_out(v):
    """A fast crossing's residual = the bridge + an end transient 100x its RMS in the first and last
    50 ms (what the band-limited derivatives leave at a window edge): untrimmed the fit explains
    little and misses f1; with the default trim it finds f1."""
    fs, k = 2000.0, 10
    t = np.arange(0, L / v, 1 / fs)
    x = v * t
    P = 98.1e3 + 3e3 * np.sin(2 * np.pi * 1.9 * t)
    g = _bridge(t, x, P)
    rng = np.random.default_rng(int(v))
    burst = np.zeros_like(t)
    for sl in (slice(0, int(0.05 * fs)), slice(t.size - int(0.05 * fs), t.size)):
        n = sl.stop - sl.start
        burst[sl] = 100 * np.std(g) * rng.normal(size=n) * np.hanning(n)
    r = (g + 0.2 * np.std(g) * rng.normal(size=t.size) + burst)[::k]
    f = np.arange(4.0, 8.0001, 0.02)
    ts, xs, Ps = t[::k], x[::k], P[::k]
    raw = modal_profile(ts, [xs], [Ps], ts, r, f, L, config=ModalFitConfig(edge_trim_s=0.0))
    cut = modal_profile(ts, [xs], [Ps], ts, r, f, L)
    assert raw.max() < 0.7                  # most of the band-passed record is the transient
    assert cut.max() > 0.9
    assert abs(f[np.argmax(cut)] - F1) / F1 < 0.005


def test_ceiling_study_at_urban_speed():
    """speed_ceiling on 4 two-axle crossings at 12–14 m/s: the mode-1 fit of the noise-free
    bridge signal (CEILING) is within 1 %; the product's residual carries the bridge (SNR in
    3–12 Hz measured, finite); the comb gain and τ error are reported."""
    from cp_sim.study.fleet_trials import FleetTrialConfig
    from cp_sim.study.speed_ceiling import crossing_rows, speed_table
    cfg = FleetTrialConfig(vehicle="half_car", speed_min_mps=12.0, speed_max_mps=14.0, n_baseline=4, n_after=0)
    rows = crossing_rows(cfg, 0)
    assert len(rows) == 4
    for r in rows:
        assert abs(r["truth_fit_pct"]) < 1.0
        assert np.isfinite(r["snr_db"]) and 0 <= r["comb"] <= 2 and np.isfinite(r["tau_err_us"])
        assert r["cycles"] == pytest.approx(r["T_s"] * rows[0]["cycles"] / rows[0]["T_s"])
    (row,) = speed_table(rows, [12, 14], rows[0]["cycles"] / rows[0]["T_s"])
    assert row["n"] == 4 and row["truth_within_1pct"] == 1.0


def test_a_short_urban_trial_gives_a_fused_estimate():
    """10 two-axle crossings at 8–15 m/s (about 10 s of driving on the span): a valid fused f1
    within 1 % (before the end-transient trim: no estimate, 'band edge at 4.00 Hz')."""
    from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial
    cfg = FleetTrialConfig(vehicle="half_car", speed_min_mps=8.0, speed_max_mps=15.0, n_baseline=10, n_after=0)
    tr = run_trial(cfg, 0, keep_states=False)
    st = tr["states"][-1]
    assert sum(15.0 / c["speed_mps"] for c in tr["crossings"]) < 30.0
    assert st["valid"], st["reason"]
    assert abs(st["f1_hz"] / st["f_true_hz"] - 1) < 0.01


def test_delay_estimate_ignores_end_transients_at_the_same_times():
    """Two CPs = one road τ apart + a strong transient at the SAME times at both window ends (the
    band-limited derivatives' edge): τ is found within 20 µs; the default trim is 3 periods of
    the CP band limit."""
    from cp_estimator.crossing.two_axle import TwoAxleConfig, estimate_delay
    cfg = TwoAxleConfig()
    assert cfg.edge_trim_s == pytest.approx(3.0 / cfg.derivative.cutoff_hz)
    fs, v, d = 2000.0, 22.0, 4.0
    tau = d / v
    t = np.arange(0, (L + d) / v, 1 / fs)
    rng = np.random.default_rng(5)
    from cp_estimator.signal.filters import zero_phase_butter
    tt = np.arange(-0.5, t[-1] + 0.5, 1 / fs)
    road = zero_phase_butter(rng.normal(size=tt.size), fs, (0.5, 25.0))
    front = np.interp(t, tt, road)
    rear = np.interp(t - tau, tt, road)
    edge = np.zeros_like(t)
    n = int(0.05 * fs)
    edge[:n] = 20 * np.std(front) * np.hanning(2 * n)[n:] * np.cos(2 * np.pi * 15 * t[:n])
    edge[-n:] = 20 * np.std(front) * np.hanning(2 * n)[:n] * np.cos(2 * np.pi * 15 * t[-n:])
    got, _ = estimate_delay(t, front + edge, rear + edge, tau * 1.05, fs, cfg)
    assert abs(got - tau) < 20e-6


def test_the_delay_error_left_in_the_residual_is_projected_out():
    """A two-axle residual at 20 m/s whose τ is 0.3 ms off: the road, 50x the bridge's RMS,
    leaves c_f(t − τ) − c_f(t − τ − δ) in it. The fit alone peaks 3 % low (5.48 Hz); with the
    delayed front CP's derivative projected out (FusionConfig.tau_error_term) it finds f1."""
    from scipy import signal
    from scipy.interpolate import CubicSpline
    fs, v, d = 200.0, 20.0, 4.0
    tau, delta = d / v, 3e-4
    t = np.arange(0.0, (L + d) / v, 1 / fs)
    x = v * t
    rng = np.random.default_rng(2)
    P = signal.filtfilt(*signal.butter(2, 20, fs=fs), 8e4 + 4e3 * rng.standard_normal(t.size))
    w = 2 * np.pi * F1
    _, q, _ = signal.lsim(([1.0], [1.0, 2 * 0.02 * w, w * w]), (mode_shape(x, L) + mode_shape(x - d, L)) * P, t)
    under = [CubicSpline(t, np.gradient(np.gradient(mode_shape(xa, L) * q, t), t)) for xa in (x, x - d)]
    tr = t[t >= tau]
    bridge = under[1](tr) - under[0](tr - tau)
    road = signal.filtfilt(*signal.butter(4, [0.5, 25], btype="band", fs=fs), rng.standard_normal(3 * t.size))
    c = CubicSpline(np.arange(road.size) / fs - 1.0, road * 50 * np.std(bridge) / np.std(road))
    r = bridge + c(tr - tau) - c(tr - tau - delta)
    f = np.arange(4.0, 8.0, 0.02)
    plain = modal_profile(t, [x, x - d], [P, P], tr, r, f, L, tau, ModalFitConfig())
    proj = modal_profile(t, [x, x - d], [P, P], tr, r, f, L, tau, ModalFitConfig(),
                         projected=c(tr - tau - delta, 1)[None, :])
    assert abs(f[np.argmax(plain)] / F1 - 1) > 0.02
    assert abs(f[np.argmax(proj)] / F1 - 1) < 0.005 and proj.max() > 0.99


def test_the_fused_ceiling_is_the_products_pooling_on_perfect_evidence():
    """cp_sim.study.fused_ceiling on 6 two-axle crossings at 15–25 m/s: the noise-free bridge
    share pooled by BridgeFusion gives a valid f1 within 1 % of FE (a CEILING, simulator truth)."""
    from cp_sim.study.fleet_trials import FleetTrialConfig
    from cp_sim.study.fused_ceiling import fused_ceiling
    cfg = FleetTrialConfig(vehicle="half_car", speed_min_mps=15.0, speed_max_mps=25.0, n_baseline=6, n_after=0)
    out = fused_ceiling(cfg, 0)
    assert out["n"] == 6 and out["valid"], out["reason"]
    assert abs(out["err_pct"]) < 1.0 and out["ci_hz"][0] < out["f1_hz"] < out["ci_hz"][1]
