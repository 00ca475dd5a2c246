"""Eqs 5, summed form and 6 against the paper's Eq. 2 integrated with scipy (no cp_sim)."""
import numpy as np
import pytest
from qc_ode import detrend, quarter_car_response, quarter_car_steady_x0, sines, sprung_mass_response

from cp_estimator.crossing.cp_response import QuarterCar, cp_eq5, cp_eq6, cp_from_derivatives, cp_summed
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives, low_pass

FS = 2000.0
T = np.arange(int(15 * FS)) / FS
F_HZ = [1.0, 2.5, 4.0, 5.66, 7.0, 9.0, 11.35, 13.0, 15.0]
SEED = 3


def _metrics(est, truth):
    # both sides detrended: the pipeline removes a line from each input, which
    # moves the CP by a line (Eq. 5 is linear) and nothing else
    a, b = detrend(est), detrend(truth)
    return float(np.corrcoef(a, b)[0, 1]), float(np.sqrt(np.mean((a - b) ** 2)) / np.std(b))


@pytest.fixture(scope="module")
def qc():
    u, u_acc = sines(T, F_HZ, 0.05, seed=SEED)
    x0 = quarter_car_steady_x0(F_HZ, 0.05, SEED)
    body, axle = quarter_car_response(T, u, x0=x0)
    return u_acc, body, axle


def _cp(formula, body, axle, vehicle=QuarterCar()):
    w = band_limited_derivatives(axle, FS)
    v = band_limited_derivatives(body, FS)
    return cp_from_derivatives(formula, w, v, vehicle)


def test_table2_frequencies():
    fb, fa = QuarterCar().natural_frequencies_hz()
    assert abs(fb - 1.887) < 0.005 and abs(fa - 11.35) < 0.01


def test_eq5_recovers_prescribed_cp(qc):
    u_acc, body, axle = qc
    truth = low_pass(u_acc, FS, DerivativeConfig())
    corr, nrmse = _metrics(_cp("eq5", body, axle), truth)
    # measured: corr 0.999993, NRMSE 0.37 % (whole record, ends included)
    assert corr >= 0.999 and nrmse <= 0.02


def test_eq5_cancels_free_vibration_of_the_vehicle(qc):
    # start 1 mm off equilibrium: body bounce and axle hop ring, ~50x the CP level
    u, u_acc = sines(T, F_HZ, 0.05, seed=SEED)
    x0 = quarter_car_steady_x0(F_HZ, 0.05, SEED) + np.array([1e-3, -1e-3, 0, 0])
    body, axle = quarter_car_response(T, u, x0=x0)
    truth = low_pass(u_acc, FS, DerivativeConfig())
    k = slice(int(0.5 * FS), -int(0.5 * FS))  # ends: the ringing start is a one-sided transient
    corr, nrmse = _metrics(_cp("eq5", body, axle)[k], truth[k])
    assert corr >= 0.999 and nrmse <= 0.02  # measured 0.9999998 / 0.07 %


def test_eq5_with_noise(qc):
    u_acc, body, axle = qc
    rng = np.random.default_rng(5)
    bn = body + 9.81 + 0.02 * body.std() * rng.standard_normal(body.size)
    an = axle + 9.81 + 0.02 * axle.std() * rng.standard_normal(axle.size)
    corr, nrmse = _metrics(_cp("eq5", bn, an), low_pass(u_acc, FS, DerivativeConfig()))
    assert corr >= 0.999 and nrmse <= 0.03  # measured 0.99984 / 1.8 %


def test_summed_form_agrees_with_eq5(qc):
    u_acc, body, axle = qc
    c5, cs = _cp("eq5", body, axle), _cp("summed", body, axle)
    corr, nrmse = _metrics(cs, c5)
    assert corr >= 0.999 and nrmse <= 0.005  # measured 0.9999998 / 0.06 %
    corr_t, nrmse_t = _metrics(cs, low_pass(u_acc, FS, DerivativeConfig()))
    assert corr_t >= 0.999 and nrmse_t <= 0.02


def test_explicit_functions_equal_dispatch(qc):
    _, body, axle = qc
    w = band_limited_derivatives(axle, FS)
    v = band_limited_derivatives(body, FS)
    assert np.allclose(cp_eq5(w[0], w[1], w[2], v[0], v[1]), cp_from_derivatives("eq5", w, v))
    assert np.allclose(cp_summed(w[0], w[2], v[2]), cp_from_derivatives("summed", w, v))
    assert np.allclose(cp_eq6(w[0], w[2]), cp_from_derivatives("eq6", w, None))


def test_eq6_recovers_cp_of_a_sprung_mass():
    u, u_acc = sines(T, F_HZ, 0.05, seed=SEED)
    # steady start for a 1-DOF system: zero-mean sines from rest ring at 8.98 Hz,
    # which Eq. 6 must cancel anyway; compare away from the start transient
    acc = sprung_mass_response(T, u)
    w = band_limited_derivatives(acc, FS)
    k = slice(int(0.5 * FS), -int(0.5 * FS))
    corr, nrmse = _metrics(cp_eq6(w[0], w[2])[k], low_pass(u_acc, FS, DerivativeConfig())[k])
    assert corr >= 0.999 and nrmse <= 0.02  # measured 0.99988 / 1.6 % (undamped ringing)


def test_eq6_on_a_quarter_car_is_wrong(qc):
    # the paper's Fig. 13 point: ignoring the suspension breaks the CP
    u_acc, body, axle = qc
    corr, nrmse = _metrics(_cp("eq6", body, axle), low_pass(u_acc, FS, DerivativeConfig()))
    assert nrmse > 0.5  # measured corr 0.59, NRMSE 82 %


def test_bad_parameters():
    with pytest.raises(ValueError, match="tyre_stiffness_n_per_m"):
        QuarterCar(tyre_stiffness_n_per_m=0.0)
    with pytest.raises(ValueError, match="suspension_damping_n_s_per_m"):
        QuarterCar(suspension_damping_n_s_per_m=-1.0)
    with pytest.raises(ValueError, match="formula"):
        cp_from_derivatives("eq7", (np.zeros(3),) * 3, (np.zeros(3),) * 3)
    with pytest.raises(ValueError, match="shape"):
        cp_summed(np.zeros(3), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="nope"):
        QuarterCar().scaled(nope=1.2)
    assert QuarterCar().scaled(axle_mass_kg=1.2).axle_mass_kg == pytest.approx(1320.0)
