"""Two-axle road cancellation (cp_estimator.crossing.two_axle): synthetic and simulator truth."""
import numpy as np
import pytest

from cp_estimator.crossing.two_axle import TwoAxleConfig, comb_gain, estimate_delay, two_axle_residual

FS = 2000.0
L = 15.0
D = 4.0
F1 = 5.66


def synthetic(v, seed=0, bridge_amp=0.02, road_amp=1.0, noise=0.0):
    """c_f = v² h''(x) + φ(x) q(t), c_r = v² h''(x − d) + φ(x − d) q(t) over the front window
    0 … L + d. h'' band-limited random (0.1–2.8 cycles/m), q a 5.66 Hz oscillation."""
    rng = np.random.default_rng(seed)
    n = rng.uniform(0.1, 2.8, 60)
    ph = rng.uniform(0, 2 * np.pi, 60)
    amp = road_amp / np.sqrt(60)

    def h2(x):
        return amp * np.sum(np.cos(2 * np.pi * n[:, None] * x[None, :] + ph[:, None]), axis=0)

    t = np.arange(0, (L + D) / v, 1 / FS)
    xf = v * t
    xr = xf - D
    q = bridge_amp * np.sin(2 * np.pi * F1 * t + 0.3)

    def phi(x):
        return np.where((x >= 0) & (x <= L), np.sin(np.pi * np.clip(x, 0, L) / L), 0.0)

    cf = v * v * h2(xf) / v**2 * v**2 / v**2 * 1.0  # road term is v² h''; amplitude set per road_amp
    cf = h2(xf) + phi(xf) * q
    cr = h2(xr) + phi(xr) * q
    if noise:
        cf = cf + rng.normal(0, noise, t.size)
        cr = cr + rng.normal(0, noise, t.size)
    return t, cf, cr, phi(xr) * q


def test_comb_gain_zeros_every_one_over_tau():
    tau = 0.8
    f = np.array([0.0, 1 / tau, 2 / tau, 0.5 / tau])
    assert np.allclose(comb_gain(f, tau), [0, 0, 0, 2], atol=1e-12)


@pytest.mark.parametrize("v", [2.0, 5.0, 9.0])
def test_synthetic_road_cancels_and_f1_found(v):
    # road 50x the bridge in RMS: one axle alone cannot see f1
    t, cf, cr, _ = synthetic(v, seed=int(v), bridge_amp=0.02, road_amp=1.0)
    res = two_axle_residual(t, cf, cr, v, D, FS)
    assert abs(res.tau_s - D / v) * v < 1e-3          # delay within 1 mm of travel (measured 0.05-0.5 mm)
    assert res.road_cancellation > 20
    # f1 within 2 % unless f1 sits on a comb zero (5.66 m/s for d = 4 m)
    assert abs(res.f_residual_hz - F1) / F1 < 0.02, res.reason


def test_delay_found_with_a_wrong_nominal_speed():
    v = 6.0
    t, cf, cr, _ = synthetic(v, seed=3)
    tau, peak = estimate_delay(t, cf, cr, D / (v * 1.1), FS)   # speed reported 10 % high
    assert abs(tau - D / v) * v < 1e-3
    assert peak > 0.9


def test_invalid_when_window_too_short():
    t, cf, cr, _ = synthetic(5.0)
    k = int(0.5 * D / 5.0 * FS)
    res = two_axle_residual(t[:k], cf[:k], cr[:k], 5.0, D, FS)
    assert not res.residual_valid and "too short" in res.reason


def test_config_validation():
    with pytest.raises(ValueError, match="comb_floor"):
        TwoAxleConfig(comb_floor=0)
    with pytest.raises(ValueError, match="speed_mps"):
        two_axle_residual(np.arange(10.0), np.zeros(10), np.zeros(10), 0.0, 4.0, FS)


def test_delay_is_the_signal_earlier_and_nan_outside_the_record():
    """delay(t, y, τ, t_eval) = y(t_eval − τ) by the spline (a 30 Hz-limited CP sampled at 2 kHz
    is smooth on the grid), NaN where t_eval − τ falls outside the record: estimate_delay and
    the residual drop those samples rather than extrapolate."""
    from cp_estimator.crossing.two_axle import delay
    t = np.arange(0, 3.0, 1 / FS)
    y = np.sin(2 * np.pi * 5.66 * t) + 0.3 * np.cos(2 * np.pi * 17.0 * t)
    tau = 0.123456
    te = np.array([-0.01, 0.0, 0.05, tau + 1e-9, 1.5, 2.9, t[-1] + tau - 1e-9, t[-1] + tau + 0.001])
    got = delay(t, y, tau, te)
    inside = (te - tau >= t[0]) & (te - tau <= t[-1])
    assert np.array_equal(np.isnan(got), ~inside)
    want = np.sin(2 * np.pi * 5.66 * (te - tau)) + 0.3 * np.cos(2 * np.pi * 17.0 * (te - tau))
    assert np.max(np.abs(got - want)[inside]) < 1e-6


def test_simulator_truth_road_share_reduced():
    """HalfCar on the class-A road: the residual of the TRUE CPs minus the residual of the
    TRUE bridge accelerations under the tyres (= what is left of the road) is ≥ 30× smaller
    than the road share of one axle's CP (measured ~1e2–1e4×)."""
    vbi = pytest.importorskip("cp_sim.model.vbi")
    from cp_sim.model.vehicle import HalfCar
    from cp_sim.model.road import RoadParams
    from cp_estimator.signal.derivatives import low_pass
    from cp_estimator.crossing.two_axle import _band_pass, delay
    ratios = []
    for v in (3.0, 8.0):
        c = vbi.simulate(vbi.Scenario(speed_mps=v, vehicle=HalfCar(), road=RoadParams(seed=2)))
        m = (c.x_m >= 0) & (c.x_m <= L + c.wheelbase_m)
        t = c.t_s[m]
        cf, cr = low_pass(c.cp_acc_mps2[m], FS), low_pass(c.rear_cp_acc_mps2[m], FS)
        bf, br = c.bridge_acc_at_contact_mps2[m], c.rear_bridge_acc_at_contact_mps2[m]
        res = two_axle_residual(t, cf, cr, v, c.wheelbase_m, FS)
        keep = t >= t[0] + res.tau_s
        te = t[keep]
        rb = br[keep] - delay(t, low_pass(bf, FS), res.tau_s, te)
        rb = low_pass(br, FS)[keep] - delay(t, low_pass(bf, FS), res.tau_s, te)
        ok = np.isfinite(rb)
        road_left = _band_pass((res.residual_mps2 - rb[ok][: res.residual_mps2.size]), FS, (1.0, 20.0))
        road_before = _band_pass((cr - low_pass(br, FS))[keep][ok][: res.residual_mps2.size], FS, (1.0, 20.0))
        ratios.append(np.std(road_before) / np.std(road_left))
    print("road share reduced (3, 8 m/s):", np.round(ratios, 1))
    assert min(ratios) > 30, ratios
