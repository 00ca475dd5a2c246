"""process_crossing end to end on Eq. 2 solved with scipy, plus input validation."""
import numpy as np
import pytest
from qc_ode import quarter_car_response, sines

from cp_estimator.crossing.cp_response import QuarterCar, cp_from_derivatives
from cp_estimator.signal.derivatives import band_limited_derivatives
from cp_estimator.crossing.pipeline import CrossingEstimate, PipelineConfig, process_crossing

FS = 2000.0
T = np.arange(int(7.5 * FS)) / FS  # 15 m at 2 m/s
F_BRIDGE = 5.659


@pytest.fixture(scope="module")
def crossing():
    """CP = a 5.66 Hz 'bridge' plus weak broadband content; the vehicle starts
    off equilibrium so body bounce and axle hop ring in the measurements."""
    ub, _ = sines(T, [F_BRIDGE], 0.05, seed=1)
    ur, _ = sines(T, np.linspace(1.2, 18, 30), 0.004, seed=2)
    u = ub + ur
    body, axle = quarter_car_response(T, u, x0=np.array([2e-3, 1e-4, 0.0, 0.0]))
    rng = np.random.default_rng(7)
    # as measured: REP-145 +g, a bias, 2 % noise
    body_m = body + 9.81 + 0.03 + 0.02 * body.std() * rng.standard_normal(T.size)
    axle_m = axle + 9.81 - 0.02 + 0.02 * axle.std() * rng.standard_normal(T.size)
    return body_m, axle_m


def test_cp_finds_bridge_where_vehicle_signals_show_the_vehicle(crossing):
    body, axle = crossing
    r = process_crossing(T, body, axle, 2.0)
    assert isinstance(r, CrossingEstimate)
    assert r.valid, r.reason
    assert abs(r.f_cp_hz - F_BRIDGE) < 0.5 * r.cp.resolution_hz
    fb, fa = QuarterCar().natural_frequencies_hz()
    assert abs(r.body.candidate_hz - fb) < 0.2  # body bounce dominates the body
    assert r.n_samples == T.size and r.duration_s == pytest.approx(7.5)
    assert r.fs_hz == pytest.approx(FS) and r.speed_mps == 2.0
    assert r.t_start_s == 0.0 and r.t_end_s == pytest.approx(T[-1])
    assert r.cp_acc_mps2.shape == T.shape and r.cp_spectrum.shape == r.spectrum_frequencies_hz.shape
    assert r.spectrum_frequencies_hz[-1] <= 20.0 and r.cp_spectrum.max() == pytest.approx(1.0)
    assert abs(np.mean(r.axle_acc_mps2)) < 1e-3  # gravity and bias removed


@pytest.mark.parametrize("formula", ["eq5", "summed"])
def test_formulas_agree(crossing, formula):
    body, axle = crossing
    r = process_crossing(T, body, axle, 2.0, PipelineConfig(formula=formula))
    assert r.valid and abs(r.f_cp_hz - F_BRIDGE) < 0.5 * r.cp.resolution_hz


def test_discontinuity_stage_is_transparent_for_smooth_data(crossing):
    body, axle = crossing
    on = process_crossing(T, body, axle, 2.0)
    off = process_crossing(T, body, axle, 2.0, PipelineConfig(remove_discontinuities=False))
    assert on.discontinuities_replaced == 0
    assert np.allclose(on.cp_acc_mps2, off.cp_acc_mps2)
    # and the wide-then-narrow CP equals the CP from band-limited derivatives
    w = band_limited_derivatives(axle, FS)
    v = band_limited_derivatives(body, FS)
    direct = cp_from_derivatives("eq5", w, v)
    err = np.std(on.cp_acc_mps2 - direct) / np.std(direct)
    assert err < 0.01


def test_kinked_wheel_path_needs_discontinuity_removal():
    """Paper Figs 10-11: kinks in the wheel path put spikes into the CP that
    drown the bridge peak; removing them restores it (noise-free, as in the paper)."""
    ub, _ = sines(T, [F_BRIDGE], 0.05, seed=1)
    ur, _ = sines(T, np.linspace(1.2, 18, 30), 0.004, seed=2)
    kinks = np.zeros_like(T)
    for c in np.arange(0.3, 7.3, 0.25):  # V-shaped dips: three slope jumps each
        kinks -= 1e-4 * np.maximum(0.0, 1.0 - np.abs(T - c) / 0.005)
    body, axle = quarter_car_response(T, ub + ur + kinks, x0=np.array([2e-3, 1e-4, 0.0, 0.0]))
    off = process_crossing(T, body + 9.81, axle + 9.81, 2.0, PipelineConfig(remove_discontinuities=False))
    on = process_crossing(T, body + 9.81, axle + 9.81, 2.0)
    assert not off.valid
    assert on.discontinuities_replaced > 0
    assert on.valid and abs(on.f_cp_hz - F_BRIDGE) < 0.5 * on.cp.resolution_hz


def _reason(r):
    assert not r.valid and np.isnan(r.f_cp_hz) and r.reason
    return r.reason


def test_data_problems_give_invalid_results(crossing):
    body, axle = crossing
    b = body.copy()
    b[10] = np.nan
    assert "NaN" in _reason(process_crossing(T, b, axle, 2.0))
    a = axle.copy()
    a[-1] = np.inf
    assert "NaN/Inf" in _reason(process_crossing(T, body, a, 2.0))
    assert "length mismatch" in _reason(process_crossing(T, body[:-1], axle, 2.0))
    assert "too few samples" in _reason(process_crossing(T[:100], body[:100], axle[:100], 2.0))
    t = T.copy()
    t[5000:] += 1 / FS  # a dropped sample
    assert "non-uniform" in _reason(process_crossing(t, body, axle, 2.0))
    assert "increasing" in _reason(process_crossing(T[::-1], body, axle, 2.0))
    assert "speed" in _reason(process_crossing(T, body, axle, float("nan")))
    t_slow = np.arange(T.size) / 50.0
    assert "too slow" in _reason(process_crossing(t_slow, body, axle, 2.0))


def test_no_dominant_peak_is_invalid():
    rng = np.random.default_rng(3)
    n = T.size
    r = process_crossing(T, 9.81 + rng.standard_normal(n), 9.81 + rng.standard_normal(n), 10.0)
    assert "no dominant peak" in _reason(r) or "band edge" in r.reason
    assert r.cp is not None and np.isfinite(r.cp.candidate_hz)


def test_programmer_errors_raise(crossing):
    body, axle = crossing
    with pytest.raises(ValueError, match="config"):
        process_crossing(T, body, axle, 2.0, config={"formula": "eq5"})
    with pytest.raises(ValueError, match="body_acc"):
        process_crossing(T, np.vstack([body, body]), axle, 2.0)
    with pytest.raises(ValueError, match="formula"):
        PipelineConfig(formula="eq9")
    with pytest.raises(ValueError, match="discontinuity_cutoff_hz"):
        PipelineConfig(discontinuity_cutoff_hz=10.0)
    with pytest.raises(ValueError, match="min_samples"):
        PipelineConfig(min_samples=2)


def test_the_three_spectra_come_from_every_dth_sample(crossing, monkeypatch):
    # the CP, axle and body signals are low-passed by the derivative filter, so their lines are
    # computed from every 4th sample at 2 kHz; the same as the full-rate lines to ~1e-8
    from cp_estimator.signal import spectrum

    body, axle = crossing
    fast = process_crossing(T, body, axle, 2.0)
    steps = []
    real_step = spectrum.decimation_step
    monkeypatch.setattr(spectrum, "decimation_step", lambda *a, **k: steps.append(real_step(*a, **k)) or 1)
    full = process_crossing(T, body, axle, 2.0)
    assert steps == [4, 4, 4]
    for name in ("cp", "axle", "body"):
        a, b = getattr(full, name), getattr(fast, name)
        assert a.valid == b.valid and abs(a.candidate_hz - b.candidate_hz) < 1e-7
        sa, sb = getattr(full, f"{name}_spectrum"), getattr(fast, f"{name}_spectrum")
        assert sa.shape == sb.shape and np.max(np.abs(sa - sb)) < 1e-7
    assert np.array_equal(full.spectrum_frequencies_hz, fast.spectrum_frequencies_hz)
    assert np.array_equal(full.cp_acc_mps2, fast.cp_acc_mps2)
