"""The simulator's weather (pure numpy): the air temperature over a simulated year and the
bridge's stiffness against it.

Air temperature (`air_temperature_c`, `WeatherParams`), at time t (days since 1 January 00:00
of the simulated year, fractional):

    T(t) = mean_c − seasonal_amplitude_c · cos(2π (t − coldest_day) / 365.25)
                  + daily_amplitude_c · cos(2π (hour(t) − warmest_hour) / 24) + a(t)

a(t): the weather's day-to-day anomaly, an AR(1) series of daily values (stationary std
``anomaly_std_c``, lag-one correlation exp(−1 / ``anomaly_days``): fronts and highs last a
few days), linearly interpolated between noons; seeded (``seed``), so a year is repeatable.
Defaults: a mid-European lowland site (Swiss Plateau, near the Z24 bridge), from the
1991–2020 climate normals of Zurich/Bern (MeteoSwiss): annual mean ≈ 9.5 °C, January ≈ 0 °C,
July ≈ 19 °C (amplitude 9.5 °C), the coldest day ≈ 20 January (the seasonal minimum lags the
solstice by about four weeks), a mean daily range ≈ 8 °C (amplitude 4 °C, warmest ≈ 15 h);
daily-mean anomalies of σ ≈ 3 °C persisting ≈ 3 days (typical of central-European
station series). About 100 frost days (daily minimum below 0 °C) a year result, somewhat more
than Zurich's ≈ 80 (the model's winter nights are a little raw); `tests/test_weather.py`
checks the series' statistics.

Stiffness (`stiffness_factor`, `StiffnessLaw`): E(T)/E_ref, bilinear with its knee at 0 °C,

    g(T) = 1 + e_slope_above · max(T, 0) + e_slope_below · min(T, 0),   E(T)/E_ref = g(T)/g(T_ref)

Slopes: the Z24 bridge's year of monitoring (Peeters & De Roeck 2001, Earthquake Eng.
Struct. Dyn. 30: 149–171): above freezing f1 falls roughly linearly, ≈ −0.15 %/°C (f1 ≈ 3.9 Hz,
a few per cent between a cold spring and summer); below 0 °C the frozen asphalt layer and
supports make the deck much stiffer, f1 rising ≈ 1 %/°C colder (≈ +10 % at −10 °C). Regressions
over prestressed concrete bridges show the same bilinear shape with the knee near freezing.
f ∝ sqrt(E) (every mode: K scales with E, M does not), so the E slopes are twice the frequency
slopes: e_slope_above = −0.30 %/°C, e_slope_below = −2.0 %/°C (below 0 °C E *grows* as T
falls). ``reference_c`` = 10 °C: E_ref (the BridgeParams' E, Table 1's 35 GPa) holds at about
the annual mean, so the year's average bridge is the paper's.

`bridge_at` applies it to a `BridgeParams` (youngs_modulus_pa scaled; the FE model's K is
linear in E, `bridge_fe`); `crossing_days` gives the times of n crossings per day.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

DAYS_PER_YEAR = 365.25


@dataclass(frozen=True)
class WeatherParams:
    """Air temperature of a simulated year (°C; days since 1 January 00:00). Defaults: a
    mid-European lowland site (module docstring)."""

    mean_c: float = 9.5
    seasonal_amplitude_c: float = 9.5
    coldest_day: float = 20.0
    daily_amplitude_c: float = 4.0
    warmest_hour: float = 15.0
    anomaly_std_c: float = 3.0
    anomaly_days: float = 3.0
    seed: int = 0

    def __post_init__(self):
        for name in ("seasonal_amplitude_c", "daily_amplitude_c", "anomaly_std_c"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}={v!r}: must be finite and >= 0 °C")
        if not (math.isfinite(self.anomaly_days) and self.anomaly_days > 0):
            raise ValueError(f"anomaly_days={self.anomaly_days!r}: must be > 0 days")


@dataclass(frozen=True)
class StiffnessLaw:
    """E(T)/E_ref, bilinear with the knee at 0 °C (slopes per °C as fractions; module
    docstring for their source). Frequency slopes are half of these (f ∝ sqrt(E))."""

    e_slope_above: float = -0.0030
    e_slope_below: float = -0.020
    reference_c: float = 10.0

    def __post_init__(self):
        for name in ("e_slope_above", "e_slope_below", "reference_c"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}={getattr(self, name)!r}: must be finite")

    def g(self, t_c):
        t = np.asarray(t_c, dtype=float)
        return 1.0 + self.e_slope_above * np.maximum(t, 0.0) + self.e_slope_below * np.minimum(t, 0.0)


def _daily_anomaly(p: WeatherParams, n_days: int) -> np.ndarray:
    """AR(1) daily anomalies, stationary from the first day (seeded)."""
    rng = np.random.default_rng([int(p.seed), 8608])
    rho = math.exp(-1.0 / p.anomaly_days)
    e = rng.standard_normal(n_days)
    a = np.empty(n_days)
    a[0] = p.anomaly_std_c * e[0]
    innov = p.anomaly_std_c * math.sqrt(1.0 - rho * rho)
    for i in range(1, n_days):
        a[i] = rho * a[i - 1] + innov * e[i]
    return a


def air_temperature_c(days, p: WeatherParams = WeatherParams()) -> np.ndarray:
    """The air temperature (°C) at ``days`` (days since 1 January 00:00, any shape; the
    seasonal cycle repeats every 365.25 days, the anomaly series covers 0 … max(days))."""
    d = np.asarray(days, dtype=float)
    if d.size and not (np.all(np.isfinite(d)) and d.min() >= 0):
        raise ValueError("days: must be finite and >= 0 (days since 1 January 00:00)")
    n = int(math.floor(d.max())) + 2 if d.size else 2
    a = _daily_anomaly(p, n)
    # anomaly values belong to each day's noon; linear in between (constant before the first)
    anomaly = np.interp(d, np.arange(n) + 0.5, a)
    season = -p.seasonal_amplitude_c * np.cos(2.0 * np.pi * (d - p.coldest_day) / DAYS_PER_YEAR)
    hour = 24.0 * (d - np.floor(d))
    daily = p.daily_amplitude_c * np.cos(2.0 * np.pi * (hour - p.warmest_hour) / 24.0)
    return p.mean_c + season + daily + anomaly


def stiffness_factor(t_c, law: StiffnessLaw = StiffnessLaw()):
    """E(T)/E_ref (module docstring); a float for a scalar T."""
    f = law.g(t_c) / float(law.g(law.reference_c))
    if np.any(f <= 0):
        raise ValueError("stiffness factor <= 0: the slopes do not hold that far from 0 °C")
    return float(f) if np.ndim(f) == 0 else f


def frequency_factor(t_c, law: StiffnessLaw = StiffnessLaw()):
    """f(T)/f(T_ref) = sqrt(E(T)/E_ref) (K ∝ E, M independent of it)."""
    return np.sqrt(stiffness_factor(t_c, law))


def bridge_at(bridge, t_c: float, law: StiffnessLaw = StiffnessLaw()):
    """The bridge (a ``bridge_fe.BridgeParams``) at air temperature ``t_c``: E scaled."""
    return dataclasses.replace(bridge, youngs_modulus_pa=bridge.youngs_modulus_pa * stiffness_factor(t_c, law))


def crossing_days(n_days: int, per_day: int, start_day: float = 0.0, first_hour: float = 7.5,
                  last_hour: float = 17.5) -> np.ndarray:
    """Times (days since 1 January 00:00) of ``per_day`` crossings on each of ``n_days`` days
    from ``start_day`` (whole days), evenly from ``first_hour`` to ``last_hour`` (one per day:
    midway), as a vehicle on a working day's round."""
    if per_day < 1 or n_days < 0:
        raise ValueError(f"per_day={per_day!r}, n_days={n_days!r}: need per_day >= 1, n_days >= 0")
    hours = np.array([0.5 * (first_hour + last_hour)]) if per_day == 1 else np.linspace(first_hour, last_hour, per_day)
    days = math.floor(start_day) + np.arange(n_days)
    return (days[:, None] + hours[None, :] / 24.0).ravel()
