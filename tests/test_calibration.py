"""Self-calibration of the CP coefficients from road driving (crossing.calibration), checked on
the simulator's own truth (cp_sim.study.self_calibration; docs/self_calibration.md).

Measured here (HalfCar dynamic index 0.8, 10 m/s, 200 m of class-A road after the start
transient): noise-free every coefficient within 0.04 % (the derivative scheme's (2πf/fs)²),
z ≤ 0.4 with the 0.1 % floor; 2 % noise: α ± 4.1 %, β_jj ± 0.28 %, all |z| ≤ 0.4;
payload ±50 % re-estimated per drive; dynamic index 1 (alike, uncoupled ends): refused as
not identifiable.
"""
import numpy as np
import pytest

from cp_estimator.crossing import calibration as cal
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives
from cp_estimator.signal import noise_floor
from cp_sim.model.vbi import Scenario, simulate
from cp_sim.model.vehicle import HalfCar
from cp_sim.study import self_calibration as study

V = 10.0


@pytest.fixture(scope="module")
def clean():
    return study.drive(study.BASE, V, 200.0)


@pytest.fixture(scope="module")
def noisy():
    return study.drive(study.BASE, V, 200.0, noise=0.02)


def _z(res, truth):
    return (res.coefficients - truth) / res.sigma


def test_true_coefficients_are_the_models():
    th = study.true_coefficients(HalfCar(dynamic_index=0.8))
    Mb = HalfCar(dynamic_index=0.8).body_mass_matrix()
    assert th[0] == pytest.approx(1100 / 3.5e6) and th[3] == th[0]
    assert th[[1, 2, 4, 5]] == pytest.approx(np.array([Mb[0, 0], Mb[0, 1], Mb[1, 0], Mb[1, 1]]) / 3.5e6)
    assert th[2] > 0.1 * th[1]  # coupled body: Mb off-diagonal


def test_noise_free_recovers_the_model_within_its_uncertainty(clean):
    res = cal.combine([study.stretch(clean)])
    truth = study.true_coefficients(study.BASE)
    assert res.identified, res.reason
    assert np.all(np.abs(_z(res, truth)) < 2.0)
    assert res.coefficients == pytest.approx(truth, rel=1e-3)
    assert res.sensitivities[0] > 3 * cal.CalibrationConfig().min_sensitivity


def test_two_percent_noise_recovers_within_two_sigma(noisy):
    res = cal.combine([study.stretch(noisy)])
    truth = study.true_coefficients(study.BASE)
    z = _z(res, truth)
    assert np.all(np.abs(z) < 2.0), z
    rel = res.sigma / np.abs(truth)
    assert rel[0] < 0.08 and rel[1] < 0.01 and rel[5] < 0.01   # α weakest, β_jj to < 1 %
    # errors-in-variables: plain least squares (no noise correction) is biased on α
    st0 = cal.stretch_statistics(*_road(noisy), noisy.fs_hz, speed_mps=V, wheelbase_m=4.0,
                                 noise_psd=0.0)
    plain = cal.combine([st0])
    assert abs(plain.coefficients[0] / truth[0] - 1) > abs(res.coefficients[0] / truth[0] - 1)


def _road(c, t0=None, t1=None):
    m = study.road_mask(c)
    if t0 is not None:
        m &= (c.t_s >= t0) & (c.t_s < t1)
    return (c.t_s[m],) + study.measured(c, m)


def test_calibrated_cp_matches_the_true_cp_and_the_nominal_does_not(noisy):
    res = cal.combine([study.stretch(noisy)])
    e_cal = study.cp_errors(noisy, res.coefficients)
    e_nom = study.cp_errors(noisy, study.true_coefficients(study.nominal(study.BASE)))
    assert max(e_cal) < 0.06 and min(e_nom) > 0.3


def test_tau_from_the_cross_correlation(clean):
    st = study.stretch(clean, tau_from="xcorr")
    assert st.tau_source == "xcorr+residual"
    assert st.tau_s == pytest.approx(4.0 / V, abs=2e-6)
    res = cal.combine([st])
    assert np.all(np.abs(_z(res, study.true_coefficients(study.BASE))) < 2.0)


def test_a_speed_error_is_fitted_away(clean):
    # τ from a speed 0.1 % off: held, α is off by half; fitted (Gauss-Newton on τ), it is not
    t, *acc = _road(clean)
    tau = 4.0 / V * 1.001
    truth = study.true_coefficients(study.BASE)
    held = cal.CalibrationConfig(fit_tau=False)
    r0 = cal.combine([cal.stretch_statistics(t, *acc, clean.fs_hz, tau_s=tau, config=held)], held)
    assert abs(r0.coefficients[0] / truth[0] - 1) > 0.3
    st = cal.stretch_statistics(t, *acc, clean.fs_hz, tau_s=tau)
    assert st.tau_free and st.tau_start_s == tau
    assert st.tau_s == pytest.approx(4.0 / V, abs=1e-5)   # from 0.4 ms off to < 0.02 samples
    res = cal.combine([st])
    assert np.all(np.abs(_z(res, truth)) < 2.0) and res.tau_sigma_s[0] > 0


def test_a_gnss_speed_error_of_two_percent_is_searched_within_the_tolerance(noisy):
    # a speed from GNSS fixes is 1-3 % off: τ then lies ~16 samples from wheelbase/v, beyond
    # the Gauss-Newton step; the identity's residual is searched within speed_tolerance first
    t, *acc = _road(noisy)
    truth = study.true_coefficients(study.BASE)
    st = cal.stretch_statistics(t, *acc, noisy.fs_hz, speed_mps=V * 1.02, wheelbase_m=4.0)
    assert st.tau_source == "speed+residual" and st.tau_start_s == pytest.approx(4.0 / (V * 1.02))
    assert st.tau_s == pytest.approx(4.0 / V, abs=2e-5)
    assert np.all(np.abs(_z(cal.combine([st]), truth)) < 2.0)
    trusted = cal.CalibrationConfig(speed_tolerance=0.0)      # the speed taken as exact: far off
    r0 = cal.combine([cal.stretch_statistics(t, *acc, noisy.fs_hz, speed_mps=V * 1.02, wheelbase_m=4.0,
                                             config=trusted)], trusted)
    assert np.max(np.abs(_z(r0, truth))) > 10.0 and abs(r0.coefficients[0] / truth[0] - 1) > 0.3
    # an exact speed keeps its τ (a flat residual is not searched away)
    exact = cal.stretch_statistics(t, *acc, noisy.fs_hz, speed_mps=V, wheelbase_m=4.0)
    assert exact.tau_start_s == pytest.approx(4.0 / V) and exact.tau_s == pytest.approx(4.0 / V, abs=2e-5)


def test_too_short_and_too_smooth_are_refused_with_a_reason(clean):
    t, *acc = _road(clean, clean.t_s[0] + 11.0, clean.t_s[0] + 13.0)  # 2 s − τ − edges
    st = cal.stretch_statistics(t, *acc, clean.fs_hz, speed_mps=V, wheelbase_m=4.0)
    assert not st.valid and st.reason.startswith("too short") and "need 2 s" in st.reason
    smooth = simulate(Scenario(speed_mps=V, vehicle=study.BASE, road=None, approach_m=40.0))
    m = smooth.rear_x_m < -1.0
    st2 = cal.stretch_statistics(smooth.t_s[m], *study.measured(smooth, m), smooth.fs_hz,
                                 speed_mps=V, wheelbase_m=4.0)
    assert not st2.valid and st2.reason.startswith("too smooth")
    res = cal.combine([st, st2])
    assert not res.identified and "no usable road" in res.reason and "too smooth" in res.reason


def test_alike_uncoupled_axles_are_not_identifiable():
    c = study.drive(HalfCar(), V, 200.0)   # dynamic index 1, CG midway: two equal quarter cars
    res = cal.combine([study.stretch(c)])
    assert not res.identified and res.reason.startswith("not identifiable")
    assert res.sensitivities[0] < cal.CalibrationConfig().min_sensitivity
    w = res.weakest_combination
    assert abs(w[0]) > 0.2 and w[0] == pytest.approx(w[3], abs=0.05)   # common α: a null direction


def test_payload_is_re_estimated_per_drive():
    drive = cal.DriveCalibration()
    found = {}
    for f in (0.5, 1.5):
        v = study.with_payload(study.BASE, f)
        c = study.drive(v, V, 300.0, noise=0.02, seed=3)
        drive.new_drive()
        # the road in 3 stretches, as the approaches of three crossings would give it
        t = c.t_s[study.road_mask(c)]
        cuts = np.linspace(t[0], t[-1], 4)
        for a, b in zip(cuts[:-1], cuts[1:]):
            tt, *acc = _road(c, a, b)
            assert drive.add(cal.stretch_statistics(tt, *acc, c.fs_hz, speed_mps=V, wheelbase_m=4.0))
        res = drive.coefficients()
        truth = study.true_coefficients(v)
        assert np.all(np.abs(_z(res, truth)) < 2.5), _z(res, truth)
        found[f] = res
    ratio = found[1.5].coefficients[1] / found[0.5].coefficients[1]
    assert ratio == pytest.approx(3.0, rel=0.02)


def test_drive_calibration_needs_enough_road(clean):
    drive = cal.DriveCalibration()
    assert not drive.enough_road and "no road yet" in drive.coefficients().reason
    t, *acc = _road(clean, clean.t_s[0] + 10.0, clean.t_s[0] + 11.0)
    assert not drive.add(cal.stretch_statistics(t, *acc, clean.fs_hz, speed_mps=V, wheelbase_m=4.0))
    assert drive.refused and drive.refused[0].startswith("too short")
    t, *acc = _road(clean, clean.t_s[0] + 10.0, clean.t_s[0] + 14.0)
    assert drive.add(cal.stretch_statistics(t, *acc, clean.fs_hz, speed_mps=V, wheelbase_m=4.0))
    assert not drive.enough_road and "not enough road" in drive.coefficients().reason
    t, *acc = _road(clean, clean.t_s[0] + 14.0, clean.t_s[0] + 30.0)
    drive.add(cal.stretch_statistics(t, *acc, clean.fs_hz, speed_mps=V, wheelbase_m=4.0))
    assert drive.enough_road and drive.road_s > 15.0


def test_physical_parameters_given_the_axle_masses(clean):
    res = cal.combine([study.stretch(clean)])
    p = cal.physical_parameters(res, (1100.0, 1100.0), 4.0, n_draws=500)
    v = study.BASE
    assert p["tyre_stiffness_front_n_per_m"][0] == pytest.approx(3.5e6, rel=2e-3)
    assert p["body_mass_kg"][0] == pytest.approx(v.body_mass_kg, rel=2e-3)
    assert p["front_axle_to_cg_m"][0] == pytest.approx(v.a_m, abs=0.01)
    assert p["pitch_inertia_kg_m2"][0] == pytest.approx(v.pitch_inertia, rel=0.01)
    assert abs(p["mb_asymmetry_kg"][0]) < 3 * p["mb_asymmetry_kg"][1] + 1.0


def test_noise_covariance_matches_filtered_white_noise():
    rng = np.random.default_rng(1)
    fs, n, sd = 2000.0, 400_000, 0.01
    deriv = DerivativeConfig(cutoff_hz=20.0)
    x = rng.normal(0.0, sd, n)
    a, _, s = band_limited_derivatives(x, fs, deriv)
    psd = sd * sd / (0.5 * fs)
    assert noise_floor.white_noise_psd(x, fs, (100.0, 900.0)) == pytest.approx(psd, rel=0.05)
    r = noise_floor.filtered_noise_covariance(psd, fs, deriv)
    k = slice(5000, n - 5000)
    assert np.var(s[k]) == pytest.approx(r[1, 1], rel=0.03)
    assert np.mean(a[k] * s[k]) == pytest.approx(r[0, 1], rel=0.05)
    lag = 40
    rl = noise_floor.filtered_noise_covariance(psd, fs, deriv, lag / fs)
    assert np.mean(s[k][lag:] * s[k][:-lag]) == pytest.approx(rl[1, 1], rel=0.1, abs=0.02 * r[1, 1])


def test_noise_not_measurable_at_a_low_rate_is_refused(clean):
    t, *acc = _road(clean)
    st = cal.stretch_statistics(t[::10], *(a[::10] for a in acc), 200.0, speed_mps=V, wheelbase_m=4.0)
    assert not st.valid and st.reason.startswith("noise not measurable")
    st2 = cal.stretch_statistics(t[::10], *(a[::10] for a in acc), 200.0, speed_mps=V, wheelbase_m=4.0,
                                 noise_psd=0.0)
    assert st2.valid and cal.combine([st2]).coefficients[1] == pytest.approx(
        study.true_coefficients(study.BASE)[1], rel=0.01)


def test_bad_arguments_raise():
    t = np.arange(1000) / 2000.0
    z = np.zeros_like(t)
    with pytest.raises(ValueError, match="tau_s, or wheelbase_m"):
        cal.stretch_statistics(t, z, z, z, z, 2000.0)
    with pytest.raises(ValueError, match="equal length"):
        cal.stretch_statistics(t, z[:-1], z, z, z, 2000.0, tau_s=0.4)
    with pytest.raises(ValueError, match="min_blocks"):
        cal.CalibrationConfig(min_blocks=1)
    with pytest.raises(ValueError, match="must be 0"):
        cal.combine([]).axle(2)


def _unequal_half_car(t, h_front, h_rear, mw, kt, kv, cv, Mb):
    """Accelerations (wF, yF, wR, yR) of a half car with unequal axles driven by the two
    contact-point displacements (scipy lsim; independent of cp_sim, whose HalfCar has equal
    axles). DOFs (yF, yR, wF, wR); the identity needs nothing but this model."""
    from scipy import signal
    M = np.zeros((4, 4)); M[:2, :2] = Mb; M[2, 2], M[3, 3] = mw   # noqa: E702
    K = np.zeros((4, 4)); C = np.zeros((4, 4))                     # noqa: E702
    for j, (b, w) in enumerate(((0, 2), (1, 3))):
        for S, k in ((K, kv[j]), (C, cv[j])):
            S[b, b] += k; S[w, w] += k; S[b, w] -= k; S[w, b] -= k  # noqa: E702
        K[w, w] += kt[j]
    F = np.zeros((4, 2)); F[2, 0], F[3, 1] = kt                    # noqa: E702
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((4, 2)), Mi @ F])
    Cout, D = np.hstack([-Mi @ K, -Mi @ C]), Mi @ F
    _, acc, _ = signal.lsim((A, B, Cout, D), np.column_stack([h_front, h_rear]), t)
    return acc[:, 2], acc[:, 0], acc[:, 3], acc[:, 1]


def test_unequal_axles_per_axle_coefficients():
    fs, tau_n = 2000.0, 800                       # τ = 0.4 s: 4 m at 10 m/s
    t = np.arange(int(40 * fs)) / fs
    rng = np.random.default_rng(7)
    from scipy import signal
    sos = signal.butter(4, (0.5, 25.0), "bandpass", fs=fs, output="sos")
    road = signal.sosfiltfilt(sos, rng.normal(0, 1, t.size + tau_n)) * 2e-3   # ~mm road
    h_front, h_rear = road[tau_n:], road[:-tau_n]                            # rear = front delayed
    mw, kt = (900.0, 1300.0), (3.0e6, 4.8e6)
    l, a, M = 4.0, 1.7, 16000.0
    Mb = M * np.outer([l - a, a], [l - a, a]) / l**2 + 0.75 * M * a * (l - a) * np.outer([1, -1], [1, -1]) / l**2
    acc = _unequal_half_car(t, h_front, h_rear, mw, kt, (1.8e6, 2.4e6), (3.5e4, 4.5e4), Mb)
    k = t > 10.0                                  # the start from rest has died out
    noise = [a_ + rng.normal(0, 0.01 * np.std(a_), a_.size) for a_ in acc]
    truth = cal.coefficients_from_parameters(mw, kt, Mb)
    for sig in (acc, noise):
        res = cal.calibrate(t[k], *(s[k] for s in sig), fs, tau_s=tau_n / fs)
        z = (res.coefficients - truth) / res.sigma
        assert res.identified, res.reason
        assert np.all(np.abs(z) < 2.5), z
    assert truth[0] != pytest.approx(truth[3], rel=0.1)   # the two axles really differ
    p = cal.physical_parameters(res, mw, l, n_draws=500)
    assert p["tyre_stiffness_rear_n_per_m"][0] == pytest.approx(kt[1], abs=3 * p["tyre_stiffness_rear_n_per_m"][1])
    assert p["body_mass_kg"][0] == pytest.approx(M, abs=3 * p["body_mass_kg"][1])
