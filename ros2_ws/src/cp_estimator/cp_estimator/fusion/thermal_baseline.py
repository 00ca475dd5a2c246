"""A baseline that knows the weather (pure numpy; docs/weather.md): f1 against the air
temperature, learned per bridge from its fused states, so that the alarm tests the change the
weather does not explain.

Why: f1 moves with temperature by more than the damage to catch (Z24, Peeters & De Roeck
2001: several per cent between summer and winter, much stiffer below 0 °C). Against a January
baseline the raw test (fleet_fusion) alarms on an intact bridge all summer.

Model (`ThermalModel`), bilinear with its knee at 0 °C (the physical prior: frozen surfacing
and supports stiffen the deck below freezing):

    f(T) = f0 + s_above · max(T, 0) + s_below · min(T, 0)          (Hz; s in Hz/°C)

fitted by Bayesian linear regression: f0 free, each slope with a Gaussian prior (``thermal.*``:
above 0 °C −0.15 ± 0.15 %/°C of f1, below 0 °C −1.0 ± 0.5 %/°C — the Z24 slopes; the sigmas
wide, so the data decide where they reach), made robust by Huber reweighting (1.345 σ) of the
residuals. With no data below freezing the slope there *is* the prior with its σ; with data
spanning only a few degrees the slope above is mostly prior too.

Prediction interval: var(T) = xᵀ Σ x + σ_r² + var_out(T), x = (1, max(T,0), min(T,0)), Σ the
posterior covariance (the fitted slopes' uncertainty times the distance from the data, the
prior's below 0 °C while no data are there). var_out: past the temperatures seen, the law may
bend: the degrees outside them on each side of the knee times that side's prior σ (in Hz/°C),
squared, for a side the data do reach (on a side without data Σ already holds the prior). So an
extrapolation is as wide as the physical prior says, not a straight line drawn past the data. σ_r: the residual scatter of the fused f1 about the law
(1.4826 · MAD), never below the median of the fused estimates' own bootstrap σ. The points are
fused states (each pools the fusion's window of crossings, consecutive ones share all but one),
so each one's weight is divided by the window length: n points count as n / window independent
ones.

Data: one point per fused, valid state with a temperature: (mean air temperature of the
crossings the window pools, fused f1, its σ). The model is used from ``min_crossings`` points
on (before that: the raw test). It keeps learning: a point is added while the bridge's alarm
is not latched and the point lies inside the prediction interval (|z| < the fusion's z_alarm);
so the model reaches new temperatures as the seasons bring them, and a change the interval
calls damage is not learned. Limitation: a change that comes where the interval is wide
(temperatures never seen, extrapolation) can be learned as weather.

The test (`ThermalBook.observe`): change_normalised_pct = 100 (f1 − f_exp(T)) / f_exp(T) and
z = |f1 − f_exp(T)| / σ_pred(T) at the window's temperature; the fusion's one-sided logic
(z > z_alarm and drop > min_change_pct). The alarm book (alarm.py) gets the fused keys with
``change_pct``, ``z_change`` and ``alarm`` replaced by these (``alarm_basis``
"temperature-normalised"), or the raw ones (``alarm_basis`` "raw") when there is no model yet
or no temperature. ``baseline_covers_temperature``: the model exists and T lies within the
temperatures learned ± ``coverage_margin_c``.

Without a temperature (neither ``vehicle/temperature`` nor ``temperature.file`` for the
crossings of the window) the state says ``temperature_compensation`` "not
temperature-compensated" and the test is against a *seasonal* baseline (``alarm_basis``
"seasonal"): the same robust fit with every point at one temperature, i.e. a constant f1 whose
σ_r is the spread of all the fused f1 learned so far, the seasons' swing included, learned by
every estimate until its points span a year (``baseline_spans_seasons``, from the crossings'
stamps), then by the same rule as the model (these points are kept for every bridge, with or
without a thermometer). In that first year a season not yet seen can raise the alarm (and a
change in it is learned as a season); after it the season alone does not.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Dict, Mapping, Optional

import numpy as np

RAW, NORMALISED, SEASONAL = "raw", "temperature-normalised", "seasonal"
COMPENSATED, NOT_COMPENSATED, LEARNING, DISABLED = ("temperature-normalised", "not temperature-compensated",
                                                   "learning the temperature law", "disabled")
_YEAR_S = 365.25 * 86400.0
_HUBER_K = 1.345
_MAX_POINTS = 5000      # ~7 years of 2 crossings a day; the oldest go first


@dataclass(frozen=True)
class ThermalConfig:
    """Parameters ``thermal.*`` (module docstring): enable; min_crossings (fused states with a
    temperature before the model replaces the raw test); the slope priors of f1 in %/°C of f1
    above and below 0 °C and their sigmas; coverage_margin_c."""

    enable: bool = True
    min_crossings: int = 20
    slope_above_pct_per_c: float = -0.15
    slope_above_sigma_pct_per_c: float = 0.15
    slope_below_pct_per_c: float = -1.0
    slope_below_sigma_pct_per_c: float = 0.5
    coverage_margin_c: float = 2.0

    def __post_init__(self):
        if not (isinstance(self.min_crossings, int) and self.min_crossings >= 3):
            raise ValueError(f"min_crossings={self.min_crossings!r}: must be an integer >= 3")
        for name in ("slope_above_pct_per_c", "slope_below_pct_per_c"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}={getattr(self, name)!r}: must be finite")
        for name in ("slope_above_sigma_pct_per_c", "slope_below_sigma_pct_per_c"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be > 0 (a prior without uncertainty is not learned)")
        if not (math.isfinite(self.coverage_margin_c) and self.coverage_margin_c >= 0):
            raise ValueError(f"coverage_margin_c={self.coverage_margin_c!r}: must be >= 0 °C")


def _design(t_c) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t_c, dtype=float))
    return np.column_stack([np.ones_like(t), np.maximum(t, 0.0), np.minimum(t, 0.0)])


@dataclass
class ThermalModel:
    """A fitted f1(T) (module docstring): posterior mean ``theta`` = (f0, s_above, s_below),
    covariance ``cov``, residual σ ``sigma_r_hz``, the temperatures learned."""

    theta: np.ndarray
    cov: np.ndarray
    sigma_r_hz: float
    t_min_c: float
    t_max_c: float
    n: int
    prior_sd_hz: tuple = (0.0, 0.0)     # the slope priors' σ (Hz/°C) above, below 0 °C

    def _outside(self, t: np.ndarray) -> np.ndarray:
        """var_out (module docstring): the degrees beyond the data on each side of the knee."""
        var = np.zeros_like(t)
        for side, (a, b) in enumerate(((0.0, np.inf), (-np.inf, 0.0))):
            seen_lo, seen_hi = max(self.t_min_c, a), min(self.t_max_c, b)
            if seen_hi < seen_lo:
                continue    # no data on this side: the posterior there is the prior already
            tp = np.clip(t, a, b)           # the part of T's distance that lies on this side
            deg = np.maximum(tp - seen_hi, 0.0) + np.maximum(seen_lo - tp, 0.0)
            var += (deg * self.prior_sd_hz[side]) ** 2
        return var

    def predict(self, t_c):
        """(f_expected_hz, sigma_pred_hz) at T (arrays for an array T)."""
        x = _design(t_c)
        mean = x @ self.theta
        t = np.atleast_1d(np.asarray(t_c, dtype=float))
        var = np.einsum("ij,jk,ik->i", x, self.cov, x) + self.sigma_r_hz ** 2 + self._outside(t)
        if np.ndim(t_c) == 0:
            return float(mean[0]), float(np.sqrt(var[0]))
        return mean, np.sqrt(var)

    def covers(self, t_c: float, margin_c: float) -> bool:
        return bool(self.t_min_c - margin_c <= t_c <= self.t_max_c + margin_c)

    def slopes_pct_per_c(self) -> tuple:
        f0 = self.theta[0]
        return 100.0 * self.theta[1] / f0, 100.0 * self.theta[2] / f0


def fit(t_c, f_hz, sigma_hz, config: ThermalConfig = ThermalConfig(), correlation: float = 1.0,
        iterations: int = 20) -> ThermalModel:
    """The robust Bayesian bilinear fit of f1 against T (module docstring). ``correlation``:
    how many points make one independent one (the fusion's window)."""
    t, y, s = (np.asarray(a, dtype=float) for a in (t_c, f_hz, sigma_hz))
    if t.size < 2:
        raise ValueError(f"{t.size} points: need at least 2 to fit f1(T)")
    X = _design(t)
    f_ref = float(np.median(y))
    mu0 = np.array([f_ref, config.slope_above_pct_per_c, config.slope_below_pct_per_c]) * [1.0, f_ref / 100, f_ref / 100]
    sd0 = np.array([config.slope_above_sigma_pct_per_c, config.slope_below_sigma_pct_per_c]) * f_ref / 100
    P0 = np.diag([0.0, *(1.0 / sd0 ** 2)])          # f0: no prior (flat)
    floor = float(np.median(s[np.isfinite(s)])) if np.any(np.isfinite(s)) else 0.0
    infl = max(1.0, min(float(correlation), float(t.size)))
    w = np.ones_like(y)
    sigma_r = max(1.4826 * float(np.median(np.abs(y - f_ref))), floor, 1e-9 * f_ref)
    for _ in range(iterations):
        prec = w / (sigma_r ** 2 * infl)
        A = X.T @ (X * prec[:, None]) + P0
        theta = np.linalg.solve(A, X.T @ (prec * y) + P0 @ mu0)
        r = y - X @ theta
        sigma_new = max(1.4826 * float(np.median(np.abs(r))), floor, 1e-9 * f_ref)
        u = np.abs(r) / (_HUBER_K * sigma_new)
        w_new = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        done = abs(sigma_new - sigma_r) <= 1e-9 * f_ref and np.allclose(w_new, w)
        sigma_r, w = sigma_new, w_new
        if done:
            break
    prec = w / (sigma_r ** 2 * infl)
    A = X.T @ (X * prec[:, None]) + P0
    cov = np.linalg.inv(A)
    theta = cov @ (X.T @ (prec * y) + P0 @ mu0)
    return ThermalModel(theta, cov, sigma_r, float(t.min()), float(t.max()), int(t.size), tuple(map(float, sd0)))


class BridgeThermal:
    """One bridge's learned points, the temperatures of the crossings its window pools, the
    model fitted to the points."""

    def __init__(self, window: int = 20):
        self.temps: deque = deque(maxlen=max(int(window), 1))   # °C (NaN unknown) of used crossings
        self.points: list = []          # [T_window_c, f1_hz, sigma_hz]
        self.seasonal: list = []        # [t_s, f1_hz, sigma_hz]: the no-temperature baseline's points
        self.n_used = 0
        self.model: Optional[ThermalModel] = None
        self.seasonal_model: Optional[ThermalModel] = None

    def refit(self, config: ThermalConfig, window: int) -> None:
        self.model = self.seasonal_model = None
        if len(self.points) >= config.min_crossings:
            t, f, s = np.array(self.points).T
            self.model = fit(t, f, s, config, correlation=window)
        if len(self.seasonal) >= config.min_crossings:
            _, f, s = np.array(self.seasonal).T
            # every point at 0 °C: the slopes drop out (their design columns are 0), leaving a
            # robust constant whose residual σ is the spread of the f1 seen, seasons included
            self.seasonal_model = fit(np.zeros_like(f), f, s, config, correlation=window)

    def spans_seasons(self) -> bool:
        """The seasonal baseline's points span a year of stamps."""
        return len(self.seasonal) >= 2 and self.seasonal[-1][0] - self.seasonal[0][0] >= _YEAR_S

    def to_dict(self) -> dict:
        return {"temps": [None if not math.isfinite(v) else v for v in self.temps],
                "points": self.points, "seasonal": self.seasonal, "n_used": self.n_used}


class ThermalBook:
    """Every bridge's temperature model and the test on the temperature-normalised change."""

    def __init__(self, config: ThermalConfig = ThermalConfig()):
        self.config = config
        self.bridges: Dict[str, BridgeThermal] = {}

    def _bridge(self, bridge_id: str, window: int) -> BridgeThermal:
        b = self.bridges.get(bridge_id)
        if b is None or b.temps.maxlen != window:
            old, b = b, BridgeThermal(window)
            if old is not None:
                b.temps.extend(old.temps)
                b.points, b.n_used = old.points, old.n_used
            self.bridges[bridge_id] = b
        return b

    def observe(self, bridge_id: str, fused: Mapping, temperature_c: float, latched: bool,
                fusion, t_s: float = math.nan) -> tuple:
        """A fused state (fleet_fusion.BridgeState.to_dict) with this crossing's air
        temperature; ``latched``: the bridge's alarm before it; ``fusion``: the bridge's
        FusionConfig (window, z_alarm, min_change_pct, alarm_direction); ``t_s``: the
        crossing's time (stamp clock, s; for the seasonal baseline's span).

        Returns (the fused keys the alarm book is to test, the state's thermal extras)."""
        nan = math.nan
        cfg = self.config
        b = self._bridge(bridge_id, fusion.window_crossings)
        n_used = int(fused.get("n_used", 0))
        if n_used > b.n_used:   # this crossing joined the window
            b.temps.append(float(temperature_c) if temperature_c is not None else nan)
        b.n_used = n_used
        n_window = int(fused.get("n_window") or 0)
        pooled = [v for v in list(b.temps)[-n_window:] if math.isfinite(v)] if n_window else []
        t_window = float(np.mean(pooled)) if pooled and len(pooled) * 2 >= n_window else nan
        f1, sigma = fused.get("f1_hz"), fused.get("sigma_hz")
        estimate = bool(fused.get("valid")) and f1 is not None
        valid = estimate and math.isfinite(t_window)
        extra = dict(alarm_basis=RAW, f1_expected_hz=nan, sigma_expected_hz=nan, change_normalised_pct=nan,
                     z_normalised=nan, baseline_covers_temperature=False, temperature_window_c=t_window,
                     thermal_points=len(b.points), alarm_test_raw=bool(fused.get("alarm")),
                     temperature_compensation=DISABLED, baseline_spans_seasons=b.spans_seasons())
        if not cfg.enable:
            return dict(fused), extra
        if (b.model is None and len(b.points) >= cfg.min_crossings) or \
                (b.seasonal_model is None and len(b.seasonal) >= cfg.min_crossings):
            b.refit(cfg, fusion.window_crossings)    # a restored book
        extra["temperature_compensation"] = (NOT_COMPENSATED if not math.isfinite(t_window)
                                             else COMPENSATED if b.model is not None else LEARNING)
        test = dict(fused)
        z = z_seasonal = nan
        if b.seasonal_model is not None and estimate:
            f_s, s_s = b.seasonal_model.predict(0.0)
            z_seasonal = abs(f1 - f_s) / s_s
            if not math.isfinite(t_window):     # no thermometer: the test against the seasonal spread
                change = 100.0 * (f1 - f_s) / f_s
                test.update(self._test(change, z_seasonal, fusion))
                extra.update(alarm_basis=SEASONAL, alarm_test=test["alarm"], f1_expected_hz=f_s,
                             sigma_expected_hz=s_s, change_normalised_pct=change, z_normalised=z_seasonal)
        if b.model is not None and valid:
            f_exp, s_exp = b.model.predict(t_window)
            change = 100.0 * (f1 - f_exp) / f_exp
            z = abs(f1 - f_exp) / s_exp
            test.update(self._test(change, z, fusion))
            above, below = b.model.slopes_pct_per_c()
            extra.update(alarm_basis=NORMALISED, alarm_test=test["alarm"], f1_expected_hz=f_exp, sigma_expected_hz=s_exp,
                         change_normalised_pct=change, z_normalised=z,
                         baseline_covers_temperature=b.model.covers(t_window, cfg.coverage_margin_c),
                         thermal_f0_hz=float(b.model.theta[0]), thermal_slope_above_pct_per_c=above,
                         thermal_slope_below_pct_per_c=below)
        # learn: while training every point; then those inside the interval, alarm not latched
        changed = False
        if valid and sigma is not None and (b.model is None or (not latched and z < fusion.z_alarm)):
            b.points.append([t_window, float(f1), float(sigma)])
            del b.points[:-_MAX_POINTS]
            changed = True
        # the seasonal baseline learns every estimate until it spans a year (a bridge without a
        # thermometer needs its seasons seen once), then by the same rule as the model
        if estimate and sigma is not None and math.isfinite(t_s) and (
                not b.spans_seasons() or (not latched and (b.seasonal_model is None or z_seasonal < fusion.z_alarm))):
            b.seasonal.append([float(t_s), float(f1), float(sigma)])
            del b.seasonal[:-_MAX_POINTS]
            changed = True
        if changed:
            b.refit(cfg, fusion.window_crossings)
        extra["baseline_spans_seasons"] = b.spans_seasons()
        return test, extra

    @staticmethod
    def _test(change_pct: float, z: float, fusion) -> dict:
        """The fusion's one-sided test on a change against an expected f1."""
        drop = -change_pct if fusion.alarm_direction == "decrease" else abs(change_pct)
        return dict(change_pct=change_pct, z_change=z, alarm=bool(z > fusion.z_alarm and drop > fusion.min_change_pct))

    def to_dict(self) -> dict:
        return {k: b.to_dict() for k, b in self.bridges.items()}

    def load(self, d: Mapping, windows: Mapping[str, int]) -> None:
        """From `to_dict`; ``windows``: bridge id -> its fusion window (default 20)."""
        self.bridges = {}
        for k, v in d.items():
            b = BridgeThermal(windows.get(k, 20))
            b.temps.extend(math.nan if x is None else float(x) for x in v.get("temps", []))
            b.points = [list(map(float, p)) for p in v.get("points", [])]
            b.seasonal = [list(map(float, p)) for p in v.get("seasonal", [])]
            b.n_used = int(v.get("n_used", 0))
            self.bridges[k] = b
