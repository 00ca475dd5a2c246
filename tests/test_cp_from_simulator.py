"""The estimation core against the VBI simulator's truth (cp_sim.model.vbi).

Numbers measured with the default PipelineConfig (2 m/s, 15 m bridge, on-bridge
samples only, 15001 samples, resolution 1/T = 0.133 Hz):
  * smooth road, no noise: Eq. 5 vs true CP (both band-limited, detrended):
    corr 0.999998, NRMSE 0.19 %; 2 % noise: NRMSE 0.9 % (Eq. 5), 3.1 % (summed
    form: Mv/kT = 8 × Mw/kT amplifies the body noise's second derivative).
  * sprung mass + Eq. 6: corr 0.999997, NRMSE 0.24 %.
  * smooth road, no bridge damping (Fig. 4): CP 5.676, axle 5.677, body 5.675 Hz
    vs FE f1 = 5.659 Hz (|Δ| = 0.017 Hz = 0.13 bin; the moving 10 t vehicle).
  * Mw, kT, kV, cV (and Mv for the summed form) each ±20 %: |Δf_cp| ≤ 0.0002 Hz
    (2 m/s, 2 % noise) and ≤ 0.0001 Hz at 1 m/s; the CP waveform NRMSE grows
    to 6.6–12 % but the peak stays (prominence ≥ 268 for Eq. 5, ≥ 170 for the
    summed form; default threshold 2).
"""
import numpy as np
import pytest

vbi = pytest.importorskip("cp_sim.model.vbi")
from cp_sim.model.bridge_fe import BridgeParams  # noqa: E402
from cp_sim.model.vehicle import SprungMass  # noqa: E402
from qc_ode import detrend  # noqa: E402

from cp_estimator.crossing.cp_response import QuarterCar  # noqa: E402
from cp_estimator.signal.derivatives import low_pass  # noqa: E402
from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing  # noqa: E402

G = 9.80665


@pytest.fixture(scope="module")
def sims():
    scs = {
        "smooth": vbi.Scenario(speed_mps=2.0, road=None, noise_ratio=0.0),
        "smooth_noisy": vbi.Scenario(speed_mps=2.0, road=None, noise_ratio=0.02, noise_seed=3),
        "undamped": vbi.Scenario(speed_mps=2.0, road=None, bridge=BridgeParams(damping_ratio=0.0)),
        "sprung": vbi.Scenario(speed_mps=2.0, road=None, vehicle=SprungMass()),
    }
    out = vbi.simulate_batch(list(scs.values()))
    return dict(zip(scs, out))


def _run(c, config=PipelineConfig(), measured=False):
    m = c.on_bridge
    body = c.body_acc_meas_mps2 if measured else c.body_acc_mps2
    axle = c.axle_acc_meas_mps2 if measured else c.axle_acc_mps2
    body = np.zeros(int(m.sum())) if body is None else body[m]
    # REP-145: the sensors report +g
    return process_crossing(c.t_s[m], body + G, axle[m] + G, c.speed_mps, config)


def _vs_truth(r, c):
    truth = detrend(low_pass(c.cp_acc_mps2[c.on_bridge], c.fs_hz))
    est = detrend(r.cp_acc_mps2)
    return float(np.corrcoef(est, truth)[0, 1]), float(np.std(est - truth) / np.std(truth))


def test_eq5_matches_simulated_cp(sims):
    r = _run(sims["smooth"])
    corr, nrmse = _vs_truth(r, sims["smooth"])
    assert corr >= 0.999 and nrmse <= 0.02
    assert r.discontinuities_replaced == 0


def test_eq5_and_summed_form_with_noise(sims):
    c = sims["smooth_noisy"]
    r5 = _run(c, measured=True)
    rs = _run(c, PipelineConfig(formula="summed"), measured=True)
    c5, n5 = _vs_truth(r5, c)
    cs, ns = _vs_truth(rs, c)
    assert c5 >= 0.999 and n5 <= 0.02
    assert cs >= 0.999 and ns <= 0.05
    assert abs(r5.f_cp_hz - rs.f_cp_hz) < 0.01
    corr = np.corrcoef(r5.cp_acc_mps2, rs.cp_acc_mps2)[0, 1]
    assert corr >= 0.999


def test_eq6_recovers_sprung_mass_cp(sims):
    c = sims["sprung"]
    r = _run(c, PipelineConfig(formula="eq6"))
    corr, nrmse = _vs_truth(r, c)
    assert corr >= 0.999 and nrmse <= 0.02


def test_fig4_all_spectra_peak_at_f1(sims):
    c = sims["undamped"]
    r = _run(c)
    f1 = float(c.frequencies_hz[0])
    for est in (r.cp, r.axle, r.body):
        assert est.valid, est.reason
        assert abs(est.frequency_hz - f1) < 0.5 * est.resolution_hz


@pytest.mark.parametrize(
    "field",
    ["axle_mass_kg", "tyre_stiffness_n_per_m", "suspension_stiffness_n_per_m", "suspension_damping_n_s_per_m"],
)
@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_parameter_errors_do_not_move_the_frequency(sims, field, factor):
    c = sims["smooth_noisy"]
    base = _run(c, measured=True)
    r = _run(c, PipelineConfig(vehicle=QuarterCar().scaled(**{field: factor})), measured=True)
    assert r.valid, r.reason
    # measured |Δf| ≤ 0.0002 Hz; allow 10x, still 1/60 of a bin
    assert abs(r.f_cp_hz - base.f_cp_hz) <= 0.002
    assert r.cp.prominence > 100  # measured ≥ 268
