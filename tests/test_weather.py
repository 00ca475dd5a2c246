"""The simulator's weather (cp_sim.model.weather): the bilinear stiffness law with its knee at
0 °C, f ∝ sqrt(E) on the FE bridge, and the seasonal series' statistics."""
import math

import numpy as np
import pytest

from cp_sim.model.bridge_fe import BridgeParams, natural_frequencies_hz
from cp_sim.model.weather import (StiffnessLaw, WeatherParams, air_temperature_c, bridge_at, crossing_days,
                                  frequency_factor, stiffness_factor)


def test_bilinear_law_knee_at_zero():
    law = StiffnessLaw(e_slope_above=-0.003, e_slope_below=-0.02, reference_c=10.0)
    g10 = 1 - 0.03
    assert stiffness_factor(10.0, law) == pytest.approx(1.0)
    assert stiffness_factor(0.0, law) == pytest.approx(1.0 / g10)
    assert stiffness_factor(20.0, law) == pytest.approx((1 - 0.06) / g10)
    assert stiffness_factor(-5.0, law) == pytest.approx((1 + 0.10) / g10)
    # continuous at the knee, slopes differ on either side
    eps = 1e-6
    above = (stiffness_factor(eps, law) - stiffness_factor(0.0, law)) / eps
    below = (stiffness_factor(0.0, law) - stiffness_factor(-eps, law)) / eps
    assert above == pytest.approx(-0.003 / g10, rel=1e-4)
    assert below == pytest.approx(-0.02 / g10, rel=1e-4)
    # the frequency slope is half the stiffness slope (first order)
    assert (frequency_factor(11.0, law) - 1) == pytest.approx(0.5 * (stiffness_factor(11.0, law) - 1), rel=0.01)
    with pytest.raises(ValueError):
        stiffness_factor(-60.0, StiffnessLaw(e_slope_below=0.02))


def test_frequency_scales_with_sqrt_e_on_fe_model():
    bridge = BridgeParams()
    f_ref = natural_frequencies_hz(bridge, None, n_modes=3)
    for t in (-8.0, 0.0, 25.0):
        f = natural_frequencies_hz(bridge_at(bridge, t), None, n_modes=3)
        np.testing.assert_allclose(f / f_ref, math.sqrt(stiffness_factor(t)), rtol=1e-9)
    # the default law: a summer day (25 °C) against a frosty one (-8 °C): several per cent
    drop = 1 - math.sqrt(stiffness_factor(25.0) / stiffness_factor(-8.0))
    assert 0.08 < drop < 0.15


def test_seasonal_series_statistics():
    p = WeatherParams(seed=3)
    days = np.arange(0, 365, 1.0 / 24)
    t = air_temperature_c(days, p)
    assert np.mean(t) == pytest.approx(p.mean_c, abs=1.0)
    daily = t.reshape(365, 24).mean(axis=1)
    jan, jul = daily[:31].mean(), daily[181:212].mean()
    assert jan == pytest.approx(0.5, abs=2.5) and jul == pytest.approx(18.5, abs=2.5)
    # the daily cycle: warmest mid-afternoon, range ~ 2 x amplitude
    hourly = t.reshape(365, 24).mean(axis=0)
    assert 13 <= int(np.argmax(hourly)) <= 17
    assert np.ptp(hourly) == pytest.approx(2 * p.daily_amplitude_c, rel=0.1)
    # day-to-day anomaly: std and persistence of the de-seasoned daily means
    season = -p.seasonal_amplitude_c * np.cos(2 * np.pi * (np.arange(365) + 0.5 - p.coldest_day) / 365.25)
    a = daily - p.mean_c - season
    assert np.std(a) == pytest.approx(p.anomaly_std_c, rel=0.3)
    r1 = np.corrcoef(a[:-1], a[1:])[0, 1]
    assert r1 == pytest.approx(math.exp(-1 / p.anomaly_days), abs=0.15)
    frost_days = int(np.sum(t.reshape(365, 24).min(axis=1) < 0))
    assert 60 <= frost_days <= 130
    # seeded: the same year again, another with another seed
    np.testing.assert_array_equal(t, air_temperature_c(days, p))
    assert not np.allclose(t, air_temperature_c(days, WeatherParams(seed=4)))


def test_crossing_days():
    d = crossing_days(3, 2, start_day=10)
    np.testing.assert_allclose(d, [10 + 7.5 / 24, 10 + 17.5 / 24, 11 + 7.5 / 24, 11 + 17.5 / 24,
                                   12 + 7.5 / 24, 12 + 17.5 / 24])
    assert crossing_days(1, 1)[0] == pytest.approx(12.5 / 24)


def test_bridge_pass_weather_parameters():
    """bridge_pass weather_*: each pass's bridge at its air temperature, a vehicle/temperature
    stream in its plan carrying that value; off by default; not with a route."""
    from cp_msgs_py.temperature import parse_temperature_cdr, TemperatureCdrWriter
    from cp_sim.bridge_pass import config, sim
    assert sim.pass_weather(config.validate({})) == []
    cfg = config.validate({"weather_enable": True, "n_passes": 3, "start_day_of_year": 200.0,
                           "crossings_per_day": 2, "weather_seed": 5, "bridge_length_m": 10.0})
    weather = sim.pass_weather(cfg)
    assert [int(d) for d, _ in weather] == [200, 200, 201]
    expected = air_temperature_c(np.array([d for d, _ in weather]), WeatherParams(seed=5))
    np.testing.assert_allclose([t for _, t in weather], expected)
    scs = sim.build_scenarios(cfg)
    for sc, (_, t) in zip(scs, weather):
        assert sc.bridge.youngs_modulus_pa == pytest.approx(35e9 * stiffness_factor(t))
    data = sim.simulate_pass(scs[0])
    (st,) = [s for s in sim.plan_streams(cfg, data, 0, 10**9) if s.key == "temperature"]
    assert st.values[0] and set(st.values[0]) == {weather[0][1]}
    assert st.stamps_ns[0] == 10**9 and len(st.stamps_ns) == pytest.approx(data.t_s[-1] * 1.0, abs=1.01)
    sample = parse_temperature_cdr(TemperatureCdrWriter().pack(st.stamps_ns[0], st.values[0][0]))
    assert sample.temperature_c == weather[0][1]
    with pytest.raises(config.ConfigError, match="route_file"):
        config.validate({"weather_enable": True, "route_file": "r.yaml"})


def test_fleet_trial_year_option():
    """crossings_per_day: crossing i on day start + i // per_day at that moment's temperature,
    the FE truth of each crossing follows it, the monitor's state says its alarm basis."""
    from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial, weather_of
    cfg = FleetTrialConfig(n_baseline=5, n_after=1, crossings_per_day=2, start_day_of_year=180.0,
                           speed_min_mps=8.0, speed_max_mps=10.0)
    days, temps = weather_of(cfg, 1)
    assert [int(d) for d in days] == [180, 180, 181, 181, 182, 182]
    rec = run_trial(cfg, 1)
    for c, t in zip(rec["crossings"], temps):
        assert c["temperature_c"] == pytest.approx(t)
        assert c["f_true_hz"] == pytest.approx(5.659 * math.sqrt(stiffness_factor(t)), rel=2e-3)
    assert rec["states"][-1]["alarm_basis"] == "raw"    # 6 crossings: no temperature model yet
    assert weather_of(FleetTrialConfig(), 1)[0].size == 0


def test_bridge_pass_stamps_on_the_weather_calendar():
    """stamp_origin 'weather': pass k stamped at its moment of weather_year (unix ns, on the
    sample grid), so the owner's plots show the simulated year's dates."""
    from datetime import datetime, timezone
    from cp_sim.bridge_pass import config, sim
    cfg = config.validate({"weather_enable": True, "n_passes": 3, "stamp_origin": "weather",
                           "start_day_of_year": 31.0, "weather_year": 2026})
    starts = [sim.weather_start_ns(cfg, k) for k in range(3)]
    first = datetime.fromtimestamp(starts[0] / 1e9, tz=timezone.utc)
    assert (first.month, first.day, first.hour, first.minute) == (2, 1, 7, 30)
    assert starts[1] - starts[0] == 10 * 3600 * 10**9 and starts[2] - starts[0] == 86400 * 10**9
    assert all(s % 500_000 == 0 for s in starts)        # the 2 kHz sample grid
    with pytest.raises(config.ConfigError, match="weather_enable"):
        config.validate({"stamp_origin": "weather"})
