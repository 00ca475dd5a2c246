"""What a real vehicle's sensors do to the simulated signals (pure numpy; no rclpy).

The simulator gives ideal accelerometers: one clock, 2 kHz, every sample, mounted level. A
real vehicle has devices with their own rate and clock, stamps that jitter, messages that
never arrive, tilted mounts and a GNSS receiver with metres of error. Each function here
does one of these to plain arrays; bridge_pass applies them per pass and per stream.

* :func:`resample` — another sample rate from the 2 kHz signal, band-limited first (an
  accelerometer's own anti-alias filter): `scipy.signal.resample_poly` for a rational ratio
  with small terms (500, 400, 1000 Hz ...), else a zero-phase low-pass at 0.45 x the lower
  rate followed by cubic interpolation of that band-limited signal at the new instants.
* :func:`stamps_ns` — the stamp a device writes: true sample time + clock offset + white
  jitter (the sample itself is taken at the true time; only the stamp is wrong).
* :func:`keep_mask` — which messages survive independent drops with probability p.
* :func:`tilt` — the whole specific-force vector (gravity included) in the axes of a
  sensor pitched by θ about its y axis: f = (-sin θ, 0, cos θ) (g + a_z). Projecting it on
  the gravity direction the sensor sees at rest recovers g + a_z exactly.
* :func:`gnss_fixes` — fix instants and noisy lat/lon of a point moving along the bridge
  axis (east/north through cp_msgs_py.geo.from_local_m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

#: largest up/down factor for which the polyphase (exact rational) path is used.
MAX_POLY_FACTOR = 200


@dataclass(frozen=True)
class ImuSpec:
    """One accelerometer's imperfections (defaults: the ideal sensor)."""

    rate_hz: float = 2000.0
    clock_offset_s: float = 0.0
    jitter_s: float = 0.0
    drop_probability: float = 0.0
    mount_pitch_deg: float = 0.0

    def is_ideal(self, fs_hz: float) -> bool:
        """True when it changes nothing of a stream sampled at fs_hz."""
        return (self.rate_hz == fs_hz and self.clock_offset_s == 0 and self.jitter_s == 0
                and self.drop_probability == 0 and self.mount_pitch_deg == 0)


def n_resampled(n_in: int, fs_in: float, fs_out: float) -> int:
    """Samples at fs_out within the time span of n_in samples at fs_in (both ends incl.)."""
    if n_in <= 0:
        return 0
    return int(math.floor((n_in - 1) * fs_out / fs_in + 1e-9)) + 1


def sample_times_s(n_in: int, fs_in: float, fs_out: float) -> np.ndarray:
    """True instants (s from the first input sample) of the resampled stream."""
    return np.arange(n_resampled(n_in, fs_in, fs_out)) / fs_out


def resample(x, fs_in: float, fs_out: float) -> np.ndarray:
    """x (sampled at fs_in from t = 0) at the instants `sample_times_s`, anti-aliased.

    fs_out == fs_in returns a copy."""
    import scipy.interpolate
    import scipy.signal

    x = np.asarray(x, dtype=float)
    n_out = n_resampled(x.size, fs_in, fs_out)
    if fs_out == fs_in or x.size < 2:
        return x[:n_out].copy()
    ratio = Fraction(fs_out / fs_in).limit_denominator(MAX_POLY_FACTOR)
    if (abs(float(ratio) - fs_out / fs_in) < 1e-12 and ratio.numerator <= MAX_POLY_FACTOR
            and ratio.denominator <= MAX_POLY_FACTOR):
        # 'line' padding: the record starts and ends mid-signal, not at zero
        y = scipy.signal.resample_poly(x, ratio.numerator, ratio.denominator, padtype='line')
        if y.size < n_out:   # rounding of the length at the end: repeat the last sample
            y = np.concatenate([y, np.full(n_out - y.size, y[-1] if y.size else 0.0)])
        return y[:n_out]
    # any other rate: band-limit below both Nyquists, then interpolate (smooth at 2 kHz)
    cutoff = 0.45 * min(fs_in, fs_out)
    if cutoff < 0.5 * fs_in * 0.999:
        sos = scipy.signal.butter(8, cutoff, fs=fs_in, output='sos')
        x = scipy.signal.sosfiltfilt(sos, x, padtype='odd', padlen=min(x.size - 1, 600))
    t_in = np.arange(x.size) / fs_in
    t_out = np.arange(n_out) / fs_out
    t_out = np.minimum(t_out, t_in[-1])
    return scipy.interpolate.CubicSpline(t_in, x)(t_out) if x.size >= 4 else np.interp(
        t_out, t_in, x)


def stamps_ns(t_true_s, origin_ns: int, clock_offset_s: float = 0.0, jitter_s: float = 0.0,
              rng: np.random.Generator | None = None) -> np.ndarray:
    """int64 stamps: origin + round((t + offset + N(0, jitter²)) in ns), never below 0."""
    t = np.asarray(t_true_s, dtype=float) + clock_offset_s
    if jitter_s > 0:
        t = t + rng.normal(0.0, jitter_s, size=t.shape)
    st = origin_ns + np.rint(t * 1e9).astype(np.int64)
    return np.maximum(st, 0)


def keep_mask(n: int, drop_probability: float, rng: np.random.Generator | None = None):
    """Boolean (n,): True = published. Independent drops with the given probability."""
    if drop_probability <= 0:
        return np.ones(n, dtype=bool)
    return rng.random(n) >= drop_probability


def tilt(acc_z_dynamic_mps2, mount_pitch_deg: float, gravity_mps2: float):
    """(fx, fy, fz) specific force in the axes of a sensor pitched about y (gravity incl.)."""
    f = np.asarray(acc_z_dynamic_mps2, dtype=float) + gravity_mps2
    th = math.radians(mount_pitch_deg)
    return -math.sin(th) * f, np.zeros_like(f), math.cos(th) * f


def project_on_gravity(fx, fy, fz, n_rest: int | None = None):
    """The vertical specific force recovered from a tilted sensor: the vector projected on
    the mean direction of its first n_rest samples (the estimator's way; all if None)."""
    fx, fy, fz = (np.asarray(a, dtype=float) for a in (fx, fy, fz))
    sl = slice(None) if n_rest is None else slice(0, n_rest)
    g = np.array([fx[sl].mean(), fy[sl].mean(), fz[sl].mean()])
    u = g / np.linalg.norm(g)
    return fx * u[0] + fy * u[1] + fz * u[2]


def bridge_axis(heading_deg: float) -> tuple[float, float]:
    """(east, north) unit vector of a heading clockwise from north."""
    h = math.radians(heading_deg)
    return math.sin(h), math.cos(h)


def local_en_m(along_m, lateral_m, heading_deg: float):
    """(east, north) in m of points `along_m` past the entry and `lateral_m` to the left."""
    ue, un = bridge_axis(heading_deg)
    along = np.asarray(along_m, dtype=float)
    lat = np.asarray(lateral_m, dtype=float)
    # left of the heading direction (ue, un) is (-un, ue)
    return along * ue - lat * un, along * un + lat * ue


def gnss_fixes(t_s, x_m, fix_rate_hz: float, anchor_lat_deg: float, anchor_lon_deg: float,
               heading_deg: float, noise_m: float, lateral_m: float = 0.0,
               rng: np.random.Generator | None = None):
    """(t_fix_s, lat, lon) of fixes of a point at x_m(t_s) along the bridge axis.

    Fixes at k / fix_rate_hz within [t_s[0], t_s[-1]]; each with independent N(0, noise_m²)
    errors east and north."""
    from cp_msgs_py import geo

    t_s = np.asarray(t_s, dtype=float)
    t_fix = np.arange(math.floor((t_s[-1] - t_s[0]) * fix_rate_hz + 1e-9) + 1) / fix_rate_hz
    t_fix = t_fix + t_s[0]
    x = np.interp(t_fix, t_s, np.asarray(x_m, dtype=float))
    east, north = local_en_m(x, np.full_like(x, lateral_m), heading_deg)
    if noise_m > 0:
        east = east + rng.normal(0.0, noise_m, size=east.shape)
        north = north + rng.normal(0.0, noise_m, size=north.shape)
    lat, lon = geo.from_local_m(east, north, anchor_lat_deg, anchor_lon_deg)
    return t_fix, np.asarray(lat), np.asarray(lon)
