"""The baseline that knows the weather (cp_estimator.fusion.thermal_baseline): the robust
bilinear f1(T) fit with its physical prior, the prediction interval widened where the data do
not reach, the temperature-normalised test, and its place in BridgeMonitor (alarm_basis, state
keys, restart)."""
import math

import numpy as np
import pytest

from cp_estimator.fusion.fleet_fusion import BridgeState as Fused, FusionConfig
from cp_estimator.fusion.thermal_baseline import (NORMALISED, NOT_COMPENSATED, RAW, SEASONAL, ThermalBook,
                                                  ThermalConfig, fit)

F0 = 5.70


def law(t, above=-0.15, below=-1.0):
    t = np.asarray(t, dtype=float)
    return F0 * (1 + above / 100 * np.maximum(t, 0) + below / 100 * np.minimum(t, 0))


def test_fit_learns_the_slope_above_freezing_robustly():
    rng = np.random.default_rng(1)
    t = rng.uniform(1, 25, 200)
    f = law(t, above=-0.25) + rng.normal(0, 0.01, t.size)
    f[:10] -= 0.5                                   # outliers (a lobe jump) do not pull the law
    m = fit(t, f, np.full(t.size, 0.01), correlation=1)
    above, below = m.slopes_pct_per_c()
    assert above == pytest.approx(-0.25, abs=0.02)
    assert below == pytest.approx(-1.0, abs=1e-6 + 0.05)     # no data below 0: the prior
    assert m.theta[0] == pytest.approx(F0, rel=2e-3)
    assert m.sigma_r_hz == pytest.approx(0.01, rel=0.3)


def test_prediction_interval_widens_outside_the_data():
    rng = np.random.default_rng(2)
    t = rng.uniform(2, 8, 60)                       # a mild spring only
    f = law(t) + rng.normal(0, 0.01, t.size)
    cfg = ThermalConfig()
    m = fit(t, f, np.full(t.size, 0.01), cfg, correlation=1)
    _, s_in = m.predict(5.0)
    _, s_hot = m.predict(25.0)
    mean_cold, s_cold = m.predict(-8.0)
    assert s_in < 0.015
    assert s_hot > 3 * s_in                         # the slope's uncertainty times the distance
    # below freezing: the prior slope and (at least) its sigma, not the line above extended
    assert mean_cold == pytest.approx(float(law(-8.0)), rel=0.01)
    assert s_cold >= 0.9 * 8 * cfg.slope_below_sigma_pct_per_c / 100 * F0
    assert m.covers(5.0, 2.0) and not m.covers(25.0, 2.0) and not m.covers(-8.0, 2.0)
    # correlated points (a fusion window of 20) count as fewer: a wider interval
    _, s_hot20 = fit(t, f, np.full(t.size, 0.01), cfg, correlation=20).predict(25.0)
    assert s_hot20 > s_hot


def fused(n, f1, sigma=0.01, valid=True, raw_alarm=False):
    return Fused(bridge_id="b", n_crossings=n, n_used=n, f1_hz=f1 if valid else None, f1_ci_low_hz=None,
                 f1_ci_high_hz=None, baseline_f1_hz=F0, change_pct=100 * (f1 - F0) / F0, alarm=raw_alarm,
                 valid=valid, reason="", method="m", sigma_hz=sigma, z_change=1.0, n_window=1).to_dict()


def year(rng, n_days=365, crack_day=None, drop=0.04):
    """(T, f1) of a slowly varying year (daily means), intact or with a drop from crack_day."""
    days = np.arange(n_days)
    t = 9.5 - 9.5 * np.cos(2 * np.pi * (days - 20) / 365.25) + rng.normal(0, 1.0, n_days)
    f = law(t) + rng.normal(0, 0.008, n_days)
    if crack_day is not None:
        f[crack_day:] *= 1 - drop
    return t, f


def test_normalised_test_silent_on_an_intact_year_and_alarms_on_damage():
    fc = FusionConfig(window_crossings=4)
    rng = np.random.default_rng(3)
    t, f = year(rng)
    book = ThermalBook(ThermalConfig(min_crossings=20))
    bases, alarms, raw = [], [], 0
    for i, (ti, fi) in enumerate(zip(t, f)):
        test, extra = book.observe("b", fused(i + 1, fi), ti, False, fc)
        bases.append(extra["alarm_basis"])
        alarms.append(test["alarm"])
        raw += (F0 - fi) / F0 > 0.02
    assert bases[:19] == [RAW] * 19 and set(bases[20:]) == {NORMALISED}
    assert raw > 80                                 # the raw change sees the summer
    assert sum(alarms) <= 3
    assert extra["baseline_covers_temperature"] and math.isfinite(extra["f1_expected_hz"])
    # a 4 % drop from day 200: the normalised test fires within days, and the drop is not learned
    rng = np.random.default_rng(3)
    t, f = year(rng, crack_day=200)
    book = ThermalBook(ThermalConfig(min_crossings=20))
    fired, latched = [], False
    for i, (ti, fi) in enumerate(zip(t, f)):
        test, extra = book.observe("b", fused(i + 1, fi), ti, latched, fc)
        latched = latched or test["alarm"]
        fired.append(test["alarm"])
    assert sum(fired[:200]) <= 2
    first = next(i for i in range(200, 365) if fired[i])
    assert first - 200 <= 3
    assert sum(fired[200:]) > 0.9 * 165
    assert extra["change_normalised_pct"] == pytest.approx(-4.0, abs=1.0)


def test_disabled_or_without_temperature_is_raw():
    fc = FusionConfig(window_crossings=4)
    book = ThermalBook(ThermalConfig(enable=False))
    test, extra = book.observe("b", fused(1, 5.5, raw_alarm=True), 5.0, False, fc)
    assert test["alarm"] and extra["alarm_basis"] == RAW and extra["alarm_test_raw"]
    book = ThermalBook(ThermalConfig(min_crossings=3))
    for i in range(5):
        book.observe("b", fused(i + 1, F0), 5.0 + i, False, fc)
    test, extra = book.observe("b", fused(6, 5.4, raw_alarm=True), math.nan, False, fc)
    assert extra["alarm_basis"] == RAW and test["alarm"]


def test_without_a_thermometer_the_seasonal_baseline_learns_a_year_then_the_season_alone_is_silent():
    """No temperature: the state says "not temperature-compensated"; the baseline is the spread
    of the f1 seen; it learns a year first, then the season no longer fires, a 6 % drop does."""
    fc = FusionConfig(window_crossings=4)
    rng = np.random.default_rng(5)
    t1, f1 = year(rng)
    t2, f2 = year(rng, crack_day=250, drop=0.06)
    f = np.concatenate([f1, f2])
    book = ThermalBook(ThermalConfig(min_crossings=20))
    latched, rows = False, []
    for i, fi in enumerate(f):
        test, extra = book.observe("b", fused(i + 1, fi), None, latched, fc, t_s=i * 86400.0)
        latched = latched or test["alarm"]
        rows.append((test["alarm"], extra))
    assert {e["temperature_compensation"] for _, e in rows} == {NOT_COMPENSATED}
    assert [e["alarm_basis"] for _, e in rows[20:]] == [SEASONAL] * (len(f) - 20)
    assert not rows[300][1]["baseline_spans_seasons"] and rows[400][1]["baseline_spans_seasons"]
    assert not any(a for a, _ in rows[366:365 + 250])     # year 2 before the drop: the season alone
    assert any(a for a, _ in rows[365 + 250:365 + 260])
    # the raw change against the first weeks sees the summer (what the seasonal baseline avoids)
    assert sum((F0 - fi) / F0 > 0.02 for fi in f2[:250]) > 20


def test_monitor_tests_the_normalised_change_and_restores_it(tmp_path):
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.fusion.fleet_fusion import CrossingEvidence
    from cp_estimator.fusion.monitor import BridgeMonitor
    config = build_configs({"thermal.min_crossings": 5})
    path = str(tmp_path / "state.json")
    monitor = BridgeMonitor.from_config(config, path)
    temps = [0.0, 2.0, 4.0, 1.0, 3.0, 5.0, 20.0]
    f1s = [float(law(t)) for t in temps]
    seq = iter(range(1, 100))

    def add(ev):    # the fusion's state after each crossing: the last one a warm day, raw -2.9 %
        n = next(seq)
        return Fused(**fused(n, f1s[n - 1], sigma=0.005, raw_alarm=(F0 - f1s[n - 1]) / F0 > 0.02))
    monitor.fusion.add = add
    ev = CrossingEvidence(bridge_id="b", vehicle_id="v", crossing_index=0, t_exit_s=1.0, speed_mps=5.0,
                          kind="single_axle", fs_hz=2000.0, t_s=np.zeros(0), cp_front=np.zeros(0),
                          valid=False, reason="", length_m=15.0)
    states = [monitor.fuse(ev, t, "vehicle") for t in temps]
    last = states[-1]
    assert states[3].extra["alarm_basis"] == RAW
    assert last.extra["alarm_basis"] == NORMALISED
    assert last.extra["alarm_test_raw"] is True and last.extra["alarm_test"] is False and not last.alarm
    assert not last.extra["baseline_covers_temperature"]
    assert last.extra["f1_expected_hz"] == pytest.approx(float(law(20.0)), rel=0.01)
    restored = BridgeMonitor.from_config(config, path)
    assert restored.thermal.bridges["b"].points == monitor.thermal.bridges["b"].points



def test_trend_plots_by_date_and_against_temperature(tmp_path):
    """fleet --out's figures: f1 over the date (t_exit as unix s) and against temperature."""
    from cp_estimator.commands.trend_plots import plot_trends
    rng = np.random.default_rng(4)
    t0 = 1767225600.0       # 2026-01-01T00:00Z
    t, f = year(rng, n_days=120)
    fc = FusionConfig(window_crossings=4)
    book = ThermalBook(ThermalConfig(min_crossings=20))
    records, states = [], []
    for i, (ti, fi) in enumerate(zip(t, f)):
        test, extra = book.observe("b", fused(i + 1, fi), ti, False, fc)
        records.append(dict(bridge_id="north", t_exit=t0 + 86400 * i, valid=True, f_cp_hz=fi))
        states.append({**test, **extra, "temperature_c": ti, "baseline_f1_hz": F0})
    paths = plot_trends(tmp_path, records, states)
    assert [p.split("/")[-1] for p in paths] == ["trend_north.png", "trend_north_temperature.png"]
    assert all((tmp_path / p.split("/")[-1]).stat().st_size > 10_000 for p in paths)
