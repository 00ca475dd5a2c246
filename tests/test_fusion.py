"""Fusion over crossings (cp_estimator.fusion.fleet_fusion): CI coverage, alarm, state round trip.

Synthetic two-axle crossings (fast): road h''(x) (the same for every pass) 25–100× the
bridge, a bridge φ(x)·q(t) ringing at f1 with a random phase and amplitude, white noise.
Bias model and systematic term set to 0 here: the test checks the bootstrap itself.
"""
import json

import numpy as np
import pytest

from cp_estimator.fusion.fleet_fusion import (BridgeFusion, CrossingEvidence, FleetFusion, FusionConfig, pooled_peak)

FS = 1000.0
L = 15.0
D = 4.0
# the spectral method (the synthetic crossings carry no tyre force for the modal fit)
ZERO_BIAS = dict(bias_pct_at_zero=(("single_axle", 0.0), ("two_axle", 0.0)),
                 bias_pct_per_mps=(("single_axle", 0.0), ("two_axle", 0.0)), systematic_pct=0.0,
                 method="spectrum", max_ci_halfwidth_pct=50.0)


def _road(seed):
    rng = np.random.default_rng(seed)
    n = rng.uniform(0.2, 2.8, 60)
    ph = rng.uniform(0, 2 * np.pi, 60)
    a = 0.02 / np.sqrt(60)
    return lambda x: a * np.sum(np.cos(2 * np.pi * n[:, None] * x[None, :] + ph[:, None]), axis=0)


def synthetic_evidence(h2, f1, index, rng, noise=0.01, kind="two_axle"):
    v = rng.uniform(2, 10)
    t = np.arange(0, (L + D) / v, 1 / FS)
    xf = v * t
    ph = rng.uniform(0, 2 * np.pi)
    amp = 0.02 * rng.uniform(0.5, 1.5)
    q = amp * np.sin(2 * np.pi * f1 * t + ph) + 0.01 * np.sin(2 * np.pi * 1.9 * t + ph)   # + forced bounce

    def phi(x):
        return np.where((x >= 0) & (x <= L), np.sin(np.pi * np.clip(x, 0, L) / L), 0.0)
    cf = v * v * h2(xf) + phi(xf) * q + rng.normal(0, noise, t.size)
    cr = v * v * h2(xf - D) + phi(xf - D) * q + rng.normal(0, noise, t.size)
    return CrossingEvidence(bridge_id="b", vehicle_id="truck", crossing_index=index, t_exit_s=float(index),
                            speed_mps=v, kind=kind, fs_hz=FS, t_s=t, cp_front=cf, cp_rear=cr, wheelbase_m=D)


def test_pooled_peak_least_squares_recovers_a_peak_under_combs():
    f = np.linspace(3, 12, 901)
    A, G = [], []
    for tau in (0.4, 0.55, 0.7, 1.1):
        g = 2 * np.abs(np.sin(np.pi * f * tau))
        A.append(g * np.exp(-0.5 * ((f - 5.66) / 0.1) ** 2) + 0.02)
        G.append(g)
    _, pk = pooled_peak(np.array(A), np.array(G), f, None, 0.3)
    assert abs(pk[0] - 5.66) < 0.02


def test_ci_covers_truth_at_nominal_rate():
    """40 independent fleets (own road each), 10 crossings: the 95 % bootstrap CI holds the
    truth in ≥ 85 % (binomial 95 % band for 40 trials at p = 0.95 is ≈ 0.85–1)."""
    cfg = FusionConfig(baseline_crossings=10, window_crossings=10, min_used=4, n_bootstrap=200, **ZERO_BIAS)
    hits, widths, n_valid = 0, [], 0
    for trial in range(40):
        rng = np.random.default_rng(100 + trial)
        h2 = _road(trial)
        f1 = rng.uniform(5.0, 6.5)
        bf = BridgeFusion("b", cfg, L)
        for i in range(10):
            st = bf.add(synthetic_evidence(h2, f1, i, rng, noise=0.02))
        if st.valid:
            n_valid += 1
            hits += st.f1_ci_low_hz <= f1 <= st.f1_ci_high_hz
            widths.append((st.f1_ci_high_hz - st.f1_ci_low_hz) / f1)
    cover = hits / max(n_valid, 1)
    print(f"coverage {cover:.3f}, valid {n_valid}/40, median CI width {100 * np.median(widths):.2f} % of f1")
    assert n_valid >= 36
    assert cover >= 0.85
    assert np.median(widths) < 0.05    # and the interval is informative, not a fixed wide band


def test_alarm_on_crack_and_not_on_intact_run():
    cfg = FusionConfig(baseline_crossings=20, window_crossings=20, **ZERO_BIAS)
    rng = np.random.default_rng(7)
    h2 = _road(7)
    f_intact, f_crack = 5.659, 5.659 * (1 - 0.051)
    crack, intact = BridgeFusion("b", cfg, L), BridgeFusion("b", cfg, L)
    first = None
    for i in range(44):
        f = f_intact if i < 20 else f_crack
        rs = np.random.default_rng(1000 + i)
        st_c = crack.add(synthetic_evidence(h2, f, i, rs, noise=0.05))
        st_i = intact.add(synthetic_evidence(h2, f_intact, i, np.random.default_rng(5000 + i), noise=0.05))
        assert not st_i.alarm, f"false alarm at crossing {i}: change {st_i.change_pct:.2f} %"
        if i < 20:
            assert not st_c.alarm
        elif st_c.alarm and first is None:
            first = i - 19
    assert first is not None and first <= 24, first
    assert abs(st_c.f1_hz - f_crack) / f_crack < 0.01      # f1 follows the new state within a window
    assert st_c.baseline_f1_hz == pytest.approx(f_intact, rel=0.01)


def test_state_round_trip_gives_the_same_next_state():
    cfg = FusionConfig(baseline_crossings=6, window_crossings=8, method="spectrum")
    rng = np.random.default_rng(3)
    h2 = _road(3)
    evs = [synthetic_evidence(h2, 5.66, i, rng) for i in range(13)]
    ff = FleetFusion(cfg)
    for e in evs[:12]:
        ff.add(e)
    blob = json.dumps(ff.to_dict())
    ff2 = FleetFusion.from_dict(json.loads(blob), cfg)
    a = ff.add(evs[12]).to_dict()
    b = ff2.add(evs[12]).to_dict()
    assert a == b
    assert a["n_crossings"] == 13 and a["baseline_ready"]


def test_invalid_evidence_counts_but_is_not_used():
    cfg = FusionConfig(baseline_crossings=4, window_crossings=4, method="spectrum")
    bf = BridgeFusion("b", cfg, L)
    ev = CrossingEvidence("b", "car", 0, 0.0, 5.0, "two_axle", float("nan"), np.zeros(0), np.zeros(0),
                          None, None, valid=False, reason="front: too few samples")
    st = bf.add(ev)
    assert st.n_crossings == 1 and st.n_used == 0 and not st.valid
    assert st.reason.endswith("; the last crossing was not used: front: too few samples"), st.reason
    for key in ("bridge_id", "n_crossings", "n_used", "f1_hz", "f1_ci_low_hz", "f1_ci_high_hz",
                "baseline_f1_hz", "change_pct", "alarm", "valid", "reason", "method"):
        assert key in st.to_dict()


def test_an_unused_crossing_leaves_the_fused_state_as_it_was():
    """The bootstrap is seeded by the pooled crossings, not by how many arrived: an invalid
    crossing in between must not redraw it (it moved the CI low end by 1 % before)."""
    cfg = FusionConfig(baseline_crossings=20, window_crossings=20, **ZERO_BIAS)
    bad = CrossingEvidence("b", "truck", 99, 0.0, 5.0, "two_axle", float("nan"), np.zeros(0), np.zeros(0),
                           None, None, valid=False, reason="crossing cut short")
    rng = np.random.default_rng(2)
    h2 = _road(2)
    bf = BridgeFusion("b", cfg, L)
    for i in range(6):
        before = bf.add(synthetic_evidence(h2, 5.66, i, rng)).to_dict()
    after = bf.add(bad).to_dict()
    assert after["n_crossings"] == before["n_crossings"] + 1
    for key in ("n_used", "f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "sigma_hz", "valid"):
        assert after[key] == before[key], key


def test_config_validation():
    with pytest.raises(ValueError, match="band_hz"):
        FusionConfig(band_hz=(5.0, 3.0))
    with pytest.raises(ValueError, match="min_used"):
        FusionConfig(min_used=30)
    with pytest.raises(ValueError, match="method"):
        FusionConfig(method="magic")
    with pytest.raises(ValueError, match="prior_band_hz"):
        FusionConfig(prior_band_hz=(2.0, 8.0))
