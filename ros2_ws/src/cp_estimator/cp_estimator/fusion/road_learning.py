"""Learn the road from the crossings themselves (single-axle vehicles, no survey pass).

Why: one crossing's CP is  c_j(t) ≈ H_j[v_j² h''(x(t))] + b_j(t) + n_j(t): the road term is
fixed in *space* and scales with v², the bridge term is fixed in *time* (f1 free vibration,
forced response). Mapped to position and divided by v_j²,

    y_j(x) = c_j(t(x)) / v_j² ≈ H(n v_j) h''(x) + (b_j + n_j)/v_j²

the road is the same in every crossing while the bridge's f1 lands at f1/v_j cycles/m,
a different wavenumber for every speed: averaging over crossings at different speeds
keeps h'' and does not add the bridge coherently.

Estimator (per wavenumber band k, edges ``band_edges_cycles_per_m``): H_j is the
pipeline's zero-phase band limit (|H|² of a 4th-order Butterworth at 30 Hz), read at the
band centre, H_jk = H(n_k v_j); per position x,

    ĥ''_k(x) = Σ_j w_j H_jk m_j(x) y_jk(x) / Σ_j w_j H_jk² m_j(x),   w_j = v_j^p

(least squares per band and position; m_j the crossing's coverage, y_jk its band-k part;
p = ``speed_weight_exponent``: the leakage (b_j + n_j)/v_j² falls with speed). Bands
where Σ w H² is tiny (no crossing resolves them) give 0. ĥ'' = Σ_k ĥ''_k.

Leave one out: crossing i is never cleaned with its own data (it would subtract its own
bridge): the sums without i are the stored sums minus i's own terms. Its residual is

    r_i(t) = c_i(t) − H_i[v_i² ĥ''_{−i}(x_i(t) + s_i)].

Alignment: the position a vehicle reports may be off by metres. Each new crossing is
cross-correlated (spatially, 1 cm grid) against the current estimate over lags ±
``max_shift_m``; the lag of the peak (parabolic refinement, then a golden-section search
of the band-limited mismatch energy) is its shift s_i. The first crossing defines the
frame (s = 0); shifts are relative, which is all the subtraction needs. A correlation
below ``min_correlation`` marks the crossing unaligned (not used, not learned from).

Limits: the wheel path must repeat (lateral wander decorrelates the short wavelengths);
speed must be constant over the crossing; the bridge's own forced response (1.5–3 Hz) is
also fixed in time and averages out the same way. Measured numbers: RESULTS of the fleet
trials (cp_sim/study/fleet_trials.py) and tests/test_road_learning.py.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from cp_estimator.signal.derivatives import DerivativeConfig, low_pass


@dataclass(frozen=True)
class RoadLearningConfig:
    """Settings of the learned road.

    grid_spacing_m: spatial grid of the estimate (the disk road reaches ~5 cycles/m).
    margin_m: the grid covers [−margin, L + margin] (room for position errors).
    max_shift_m: alignment search range either side of the reported position.
    band_edges_cycles_per_m: wavenumber bands of the per-band least squares.
    speed_weight_exponent: w_j = v_j^p.
    min_correlation: normalised correlation needed to accept an alignment.
    min_crossings: other crossings needed before a residual is computed.
    cutoff_hz, filter_order: the pipeline's band limit H (DerivativeConfig defaults).
    """

    grid_spacing_m: float = 0.01
    margin_m: float = 8.0
    max_shift_m: float = 6.0
    band_edges_cycles_per_m: tuple = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 6.0)
    speed_weight_exponent: float = 2.0
    min_correlation: float = 0.5
    min_crossings: int = 3
    cutoff_hz: float = 30.0
    filter_order: int = 4

    def __post_init__(self) -> None:
        if not (np.isfinite(self.grid_spacing_m) and 0.001 <= self.grid_spacing_m <= 0.05):
            raise ValueError(f"grid_spacing_m={self.grid_spacing_m!r}: must be in [0.001, 0.05] m")
        if not (np.isfinite(self.margin_m) and 0 <= self.margin_m <= 100):
            raise ValueError(f"margin_m={self.margin_m!r}: must be in [0, 100] m")
        if not (np.isfinite(self.max_shift_m) and 0 <= self.max_shift_m <= self.margin_m):
            raise ValueError(f"max_shift_m={self.max_shift_m!r}: must be in [0, margin_m={self.margin_m!r}] m")
        e = np.asarray(self.band_edges_cycles_per_m, dtype=float)
        if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0) or e[0] < 0:
            raise ValueError(f"band_edges_cycles_per_m={self.band_edges_cycles_per_m!r}: must be increasing, >= 0")
        if e[-1] >= 0.5 / self.grid_spacing_m:
            raise ValueError(f"band_edges_cycles_per_m: top {e[-1]:g} must be below the grid Nyquist {0.5 / self.grid_spacing_m:g}")
        if not (np.isfinite(self.speed_weight_exponent) and 0 <= self.speed_weight_exponent <= 8):
            raise ValueError(f"speed_weight_exponent={self.speed_weight_exponent!r}: must be in [0, 8]")
        if not (np.isfinite(self.min_correlation) and 0 <= self.min_correlation < 1):
            raise ValueError(f"min_correlation={self.min_correlation!r}: must be in [0, 1)")
        if not (isinstance(self.min_crossings, (int, np.integer)) and self.min_crossings >= 1):
            raise ValueError(f"min_crossings={self.min_crossings!r}: must be an integer >= 1")
        if not (np.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"cutoff_hz={self.cutoff_hz!r}: must be > 0 Hz")
        if not (isinstance(self.filter_order, (int, np.integer)) and 1 <= self.filter_order <= 10):
            raise ValueError(f"filter_order={self.filter_order!r}: must be an integer in [1, 10]")


def _h_gain(f_hz, cutoff_hz: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth gain |H|² = 1/(1 + (f/fc)^(2n)) (derivatives.low_pass)."""
    return 1.0 / (1.0 + (np.abs(f_hz) / cutoff_hz) ** (2 * order))


class RoadLearner:
    """Learned h''(x) of one wheel path, from crossings added one by one (see module doc).

    Stores per crossing its mapped record y_j on the grid (for leave-one-out), and the
    running per-band sums. ``add`` returns (key, shift_m, correlation, accepted).
    """

    def __init__(self, length_m: float, config: RoadLearningConfig = RoadLearningConfig()):
        if not isinstance(config, RoadLearningConfig):
            raise ValueError(f"config={config!r}: must be a RoadLearningConfig")
        if not (np.isfinite(length_m) and length_m > 0):
            raise ValueError(f"length_m={length_m!r}: must be > 0 m")
        self.config = config
        self.length_m = float(length_m)
        dx = config.grid_spacing_m
        n = int(np.ceil((length_m + 2 * config.margin_m) / dx)) + 1
        self.x_m = -config.margin_m + dx * np.arange(n)
        self.nfft = 1 << int(np.ceil(np.log2(2 * n)))
        self._n_wave = np.fft.rfftfreq(self.nfft, dx)
        e = np.asarray(config.band_edges_cycles_per_m, dtype=float)
        self._edges = e
        self._centres = 0.5 * (e[:-1] + e[1:])
        K = e.size - 1
        self.num = np.zeros((K, n))
        self.den = np.zeros((K, n))
        self.records: dict = {}          # key -> dict(y, mask, speed, shift, corr)

    # --- pieces ------------------------------------------------------------
    def _bands(self, y: np.ndarray) -> np.ndarray:
        Y = np.fft.rfft(y, self.nfft)
        out = np.empty((self._centres.size, y.size))
        for k in range(self._centres.size):
            sel = (self._n_wave >= self._edges[k]) & (self._n_wave < self._edges[k + 1])
            out[k] = np.fft.irfft(np.where(sel, Y, 0.0), self.nfft)[: y.size]
        return out

    def _gains(self, speed_mps: float) -> np.ndarray:
        return _h_gain(self._centres * speed_mps, self.config.cutoff_hz, self.config.filter_order)

    def _terms(self, rec) -> tuple[np.ndarray, np.ndarray]:
        w = rec["speed"] ** self.config.speed_weight_exponent
        H = self._gains(rec["speed"])[:, None]
        m = rec["mask"][None, :]
        return w * H * m * self._bands(rec["y"] * rec["mask"]), w * H * H * m

    def estimate(self, exclude=None) -> np.ndarray:
        """ĥ''(x) on ``x_m`` (1/m), without the crossing ``exclude`` (leave one out)."""
        num, den = self.num, self.den
        if exclude is not None and exclude in self.records and self.records[exclude]["accepted"]:
            a, b = self._terms(self.records[exclude])
            num, den = num - a, den - b
        dmax = float(den.max()) if den.size else 0.0
        ok = den > 1e-3 * max(dmax, 1e-300)
        est = np.where(ok, num / np.where(ok, den, 1.0), 0.0)
        return est.sum(axis=0)

    def n_accepted(self, exclude=None) -> int:
        return sum(1 for k, r in self.records.items() if r["accepted"] and k != exclude)

    def _map(self, x_m, cp, speed_mps, shift_m):
        """CP/v² on the grid at positions x + shift; mask 1 inside the record (tapered ends)."""
        xs = np.asarray(x_m, dtype=float) + shift_m
        cs = CubicSpline(xs, np.asarray(cp, dtype=float) / speed_mps**2, extrapolate=False)
        y = cs(self.x_m)
        inside = np.isfinite(y)
        y = np.where(inside, y, 0.0)
        mask = inside.astype(float)
        # 0.2 m raised-cosine taper at each end of the coverage
        nt = max(1, int(round(0.2 / self.config.grid_spacing_m)))
        idx = np.flatnonzero(inside)
        if idx.size > 2 * nt:
            ramp = 0.5 * (1 - np.cos(np.pi * (np.arange(nt) + 0.5) / nt))
            mask[idx[0]:idx[0] + nt] = ramp
            mask[idx[-1] - nt + 1:idx[-1] + 1] = ramp[::-1]
        return y, mask

    def align(self, x_m, cp, speed_mps, exclude=None) -> tuple[float, float]:
        """(shift_m, normalised correlation) of a crossing against the current estimate."""
        ref = self.estimate(exclude)
        y, mask = self._map(x_m, cp, speed_mps, 0.0)
        H = self._gains(speed_mps)
        refb = (self._bands(ref) * H[:, None]).sum(axis=0)     # the estimate as this crossing sees it
        yy = y * mask
        n = self.nfft
        xc = np.fft.irfft(np.fft.rfft(refb, n) * np.conj(np.fft.rfft(yy, n)), n)  # xc[k]=Σ ref[i+k] y[i]
        dx = self.config.grid_spacing_m
        kmax = int(round(self.config.max_shift_m / dx))
        lags = np.concatenate([np.arange(0, kmax + 1), np.arange(-kmax, 0)])
        vals = xc[lags % n]
        j = int(np.argmax(vals))
        k = lags[j]
        y0, y1, y2 = xc[(k - 1) % n], xc[k % n], xc[(k + 1) % n]
        den = y0 - 2 * y1 + y2
        frac = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0
        shift = (k + frac) * dx
        # normalised correlation at the integer lag
        rs = np.roll(refb, -k)
        norm = np.sqrt(np.sum(yy**2) * np.sum((rs * mask) ** 2))
        corr = float(y1 / norm) if norm > 0 else 0.0

        # golden-section refinement of the mismatch energy within ±1 grid step
        spl = CubicSpline(self.x_m, refb)
        xin = np.asarray(x_m, dtype=float)
        c = np.asarray(cp, dtype=float) / speed_mps**2
        sel = (xin + shift > self.x_m[0] + 0.5) & (xin + shift < self.x_m[-1] - 0.5)

        def energy(s):
            d = c[sel] - spl(xin[sel] + s)
            return float(np.mean(d * d))

        a, b = shift - dx, shift + dx
        g = (np.sqrt(5) - 1) / 2
        c1, d1 = b - g * (b - a), a + g * (b - a)
        e1, e2 = energy(c1), energy(d1)
        for _ in range(25):
            if e1 < e2:
                b, d1, e2 = d1, c1, e1
                c1 = b - g * (b - a)
                e1 = energy(c1)
            else:
                a, c1, e1 = c1, d1, e2
                d1 = a + g * (b - a)
                e2 = energy(d1)
        return 0.5 * (a + b), corr

    # --- public -------------------------------------------------------------
    def add(self, key, x_m, cp, speed_mps: float) -> tuple[float, float, bool]:
        """Align (against the others) and learn from one crossing: (shift_m, corr, accepted).

        x_m: the positions the vehicle reported for the CP samples (m past the entry);
        cp: the band-limited CP (m/s²); speed_mps: constant speed of the crossing.
        """
        if key in self.records:
            raise ValueError(f"key={key!r}: already added")
        if not (np.isfinite(speed_mps) and speed_mps > 0):
            raise ValueError(f"speed_mps={speed_mps!r}: must be finite and > 0")
        if self.n_accepted() == 0:
            shift, corr = 0.0, 1.0
        else:
            shift, corr = self.align(x_m, cp, speed_mps)
        accepted = bool(corr >= self.config.min_correlation)
        y, mask = self._map(x_m, cp, speed_mps, shift)
        rec = dict(y=y, mask=mask, speed=float(speed_mps), shift=float(shift), corr=float(corr), accepted=accepted)
        self.records[key] = rec
        if accepted:
            a, b = self._terms(rec)
            self.num += a
            self.den += b
        return shift, corr, accepted

    def forget(self, key) -> None:
        """Drop a crossing's stored record (its contribution to the sums stays)."""
        self.records.pop(key, None)

    def predicted_road(self, key, x_m, speed_mps: float, fs_hz: float) -> np.ndarray:
        """H[v² ĥ''_{−key}(x + s_key)] at the crossing's own sample positions (m/s²)."""
        rec = self.records.get(key)
        shift = rec["shift"] if rec is not None else 0.0
        est = self.estimate(exclude=key)
        road = speed_mps**2 * CubicSpline(self.x_m, est)(np.asarray(x_m, dtype=float) + shift)
        return low_pass(road, fs_hz, DerivativeConfig(cutoff_hz=self.config.cutoff_hz,
                                                      filter_order=self.config.filter_order))

    def residual(self, key, x_m, cp, speed_mps: float, fs_hz: float) -> np.ndarray:
        """r(t) = c(t) − H[v² ĥ''_{−key}(x(t) + s)] (m/s²)."""
        return np.asarray(cp, dtype=float) - self.predicted_road(key, x_m, speed_mps, fs_hz)

    # --- persistence -----------------------------------------------------------
    def to_dict(self) -> dict:
        return dict(length_m=self.length_m, num=self.num.tolist(), den=self.den.tolist(),
                    records={str(k): dict(y=r["y"].tolist(), mask=r["mask"].tolist(), speed=r["speed"],
                                          shift=r["shift"], corr=r["corr"], accepted=r["accepted"])
                             for k, r in self.records.items()})

    @classmethod
    def from_dict(cls, d: dict, config: RoadLearningConfig = RoadLearningConfig()) -> "RoadLearner":
        obj = cls(float(d["length_m"]), config)
        obj.num = np.asarray(d["num"], dtype=float).reshape(obj.num.shape)
        obj.den = np.asarray(d["den"], dtype=float).reshape(obj.den.shape)
        for k, r in d["records"].items():
            obj.records[int(k) if str(k).lstrip("-").isdigit() else k] = dict(
                y=np.asarray(r["y"], dtype=float), mask=np.asarray(r["mask"], dtype=float),
                speed=float(r["speed"]), shift=float(r["shift"]), corr=float(r["corr"]),
                accepted=bool(r["accepted"]))
        return obj
