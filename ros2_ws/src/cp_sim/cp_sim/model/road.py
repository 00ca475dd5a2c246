"""Road roughness to ISO 8608 (paper Fig. 5) and a smooth evaluator r(x), r'(x), r''(x).

ISO 8608 displacement PSD (one-sided, m³ = m² per cycle/m):

    Gd(n) = Gd(n0) (n / n0)^(−w),   n0 = 0.1 cycles/m, w = 2,   n ∈ [0.011, 2.83] cycles/m

Class convention — implementations disagree on what "class A" means. ISO 8608 gives each
class as a range of Gd(n0) whose bounds grow ×4 per class (amplitude ×2); class A is
Gd(n0) < 32e-6 m³ with geometric mean 16e-6 m³ (some codes use 20e-6 or 16e-6). The paper
states "a geometric spatial mean of 32e-6 m³/cycle" for class A, i.e. the ISO upper bound.
**We follow the paper: each class letter maps to the upper bound of its ISO range**
(``ROUGHNESS_CLASS_GD_N0_M3``, A = 32e-6). The ISO geometric means are kept in
``ISO8608_GEOMETRIC_MEAN_GD_N0_M3``; pass ``gd_n0_m3`` explicitly to use any other value.

Generation is harmonic superposition with random phases (seedable numpy Generator),
evaluated by one inverse real FFT on a fine grid (``sample_spacing_m``, default 5 mm,
≈70 samples per shortest ISO wavelength 0.35 m). The profile is band-limited to n_max,
so a cubic spline through that grid gives r, r', r'' smoothly at any x. This matters:
a coarse, linearly interpolated profile has kinks whose second derivative (the "profile
acceleration" v² r'') floods the contact-point spectrum (DESIGN.md).

Lateral coherence (wheel-path wander, ``lateral_offset_m``). The road is taken as the
isotropic random surface of Dodds & Robson (1973, "The description of road surface
roughness", J. Sound Vib. 31(2)) and Kamash & Robson (1978, "The application of isotropy in
road surface modelling", J. Sound Vib. 57(1)): its 2-D PSD depends on |κ| only, and for the
ISO waviness w = 2 the 1-D PSD n^-2 comes from S2(n, m) ∝ (n² + m²)^(-3/2) (n along, m across
the track, cycles/m). Integrating S2 over m against e^{i2πmΔy} gives the cross-spectrum of
two parallel tracks Δy apart, normalised by the 1-D PSD:

    ρ(n, Δy) = z K1(z),   z = 2π n |Δy|   (K1: modified Bessel function of the 2nd kind),

1 at Δy = 0, falling to 0.5 at z = 1.257 (e.g. n = 0.4 cycles/m for Δy = 0.5 m): long waves are shared by the wheel paths, short
ones are not. (Used for w = 2 only; for other waviness the same ρ is kept as an
approximation.)

Construction (exact second-order statistics, and offset 0 is today's profile bit for bit):
per harmonic n_k the unit complex amplitude at y = 0 is the random phase e^{iφ_k} above; at
offset y it is

    Z_k(y) = ρ_k(y) e^{iφ_k} + X_k(y) − ρ_k(y) X_k(0),   ρ_k(y) = ρ(n_k, y),

with X_k(y) = L^-½ Σ_l exp(i(2π m_kl y + ψ_kl)) an independent random field whose lateral
wavenumbers m_kl are drawn from the normalised lateral spectrum (n_k²/2)(n_k² + m²)^(-3/2)
(a Student-t with 2 degrees of freedom scaled by n_k/√2, closed-form quantile) and ψ_kl
uniform: E[X_k(y1) X_k(y2)*] = ρ_k(y1 − y2) exactly (the characteristic function of that
density). Then E[Z_k(y1) Z_k(y2)*] = ρ_k(y1 − y2) for ANY two offsets, E|Z_k(y)|² = 1 (same
ISO PSD at every offset), Z_k(0) = e^{iφ_k}; the draws come from a second stream of the same
seed, so a given (seed, offset) is one deterministic profile.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import k1 as _bessel_k1

ISO_N0_CYCLES_PER_M = 0.1
ISO_WAVINESS = 2.0
LATERAL_COMPONENTS = 128        # lateral wavenumbers per harmonic (random-frequency sum)
_LATERAL_STREAM = 0x1A7E2A1     # second random stream of the road seed, for the lateral field

# Upper bounds of the ISO 8608 classes (paper's convention for "class A" = 32e-6 m³).
ROUGHNESS_CLASS_GD_N0_M3 = {c: 32e-6 * 4.0 ** i for i, c in enumerate("ABCDEFGH")}
# Geometric means of the ISO 8608 classes (A = 16e-6 m³), for reference / explicit use.
ISO8608_GEOMETRIC_MEAN_GD_N0_M3 = {c: 16e-6 * 4.0 ** i for i, c in enumerate("ABCDEFGH")}


@dataclass(frozen=True)
class RoadParams:
    """Roughness spectrum and realisation. ``roughness_class=None`` (or "smooth") with no
    ``gd_n0_m3`` gives a perfectly smooth road; an explicit ``gd_n0_m3`` overrides the class."""

    roughness_class: Optional[str] = "A"
    gd_n0_m3: Optional[float] = None
    n_min_cycles_per_m: float = 0.011
    n_max_cycles_per_m: float = 2.83
    sample_spacing_m: float = 0.005
    seed: int = 0
    waviness: float = ISO_WAVINESS
    # the realised surface repeats after max(window, 4 / n_min, period_m): a route sets it to
    # its whole length so that every window (one per bridge) is the same pavement
    period_m: float = 0.0

    def __post_init__(self):
        rc = self.roughness_class
        if rc is not None and rc != "smooth" and rc not in ROUGHNESS_CLASS_GD_N0_M3:
            raise ValueError(f"roughness_class={rc!r}: must be one of A..H, 'smooth' or None")
        if self.gd_n0_m3 is not None and (not np.isfinite(self.gd_n0_m3) or self.gd_n0_m3 < 0):
            raise ValueError(f"gd_n0_m3={self.gd_n0_m3!r}: must be a number >= 0 (m^3), or unset")
        if not (0 < self.n_min_cycles_per_m < self.n_max_cycles_per_m):
            raise ValueError(f"n_min_cycles_per_m={self.n_min_cycles_per_m!r}: must be in "
                             f"(0, n_max_cycles_per_m={self.n_max_cycles_per_m!r})")
        nyq = 0.5 / self.sample_spacing_m if self.sample_spacing_m > 0 else 0.0
        if not (self.sample_spacing_m > 0 and self.n_max_cycles_per_m <= nyq / 8):
            raise ValueError(f"sample_spacing_m={self.sample_spacing_m!r}: must be > 0 and "
                             f"<= 1/(16 n_max) = {1 / (16 * self.n_max_cycles_per_m):.4g} m "
                             "so the spline stays accurate for r''")
        if not np.isfinite(self.waviness) or self.waviness <= 0:
            raise ValueError(f"waviness={self.waviness!r}: must be > 0")
        if not np.isfinite(self.period_m) or not 0 <= self.period_m <= 1e6:
            raise ValueError(f"period_m={self.period_m!r}: must be in [0, 1e6] m (0 = the window's)")

    @property
    def gd_n0(self) -> float:
        """Gd(n0) in m³ actually used (0 for a smooth road)."""
        if self.gd_n0_m3 is not None:
            return float(self.gd_n0_m3)
        if self.roughness_class in (None, "smooth"):
            return 0.0
        return ROUGHNESS_CLASS_GD_N0_M3[self.roughness_class]

    @property
    def is_smooth(self) -> bool:
        return self.gd_n0 == 0.0

    def psd_m3(self, n_cycles_per_m) -> np.ndarray:
        """Target one-sided PSD Gd(n), zero outside [n_min, n_max]."""
        n = np.asarray(n_cycles_per_m, dtype=float)
        inside = (n >= self.n_min_cycles_per_m) & (n <= self.n_max_cycles_per_m)
        with np.errstate(divide="ignore"):
            g = self.gd_n0 * (np.where(n > 0, n, 1.0) / ISO_N0_CYCLES_PER_M) ** (-self.waviness)
        return np.where(inside, g, 0.0)


@dataclass(frozen=True)
class RoadProfile:
    """A realised profile on [x_start_m, x_end_m]; evaluate with ``r(x, derivative)``."""

    x_grid_m: np.ndarray
    height_grid_m: np.ndarray
    spline: Optional[CubicSpline] = field(default=None, repr=False)
    antiderivative: Optional[object] = field(default=None, repr=False)

    @property
    def is_smooth(self) -> bool:
        return self.spline is None

    def r(self, x_m, derivative: int = 0) -> np.ndarray:
        """r(x), r'(x) or r''(x) (m, -, 1/m) at arbitrary x, C² smooth.

        Same values as ``self.spline(x, derivative)``, but the grid is uniform so the
        interval index is arithmetic (no binary search): ~4× faster for the disk search.
        """
        x = np.asarray(x_m, dtype=float)
        if self.spline is None:
            return np.zeros_like(x)
        xg = self.x_grid_m
        lo, hi = xg[0], xg[-1]
        if x.size and (x.min() < lo - 1e-9 or x.max() > hi + 1e-9):
            raise ValueError(f"x outside the generated profile [{lo:.3f}, {hi:.3f}] m")
        dx = xg[1] - xg[0]
        u = (x - lo) / dx
        i = np.clip(u.astype(np.intp), 0, xg.size - 2)
        t = (u - i) * dx
        c = self.spline.c
        if derivative == 0:
            return ((c[0][i] * t + c[1][i]) * t + c[2][i]) * t + c[3][i]
        if derivative == 1:
            return (3.0 * c[0][i] * t + 2.0 * c[1][i]) * t + c[2][i]
        if derivative == 2:
            return 6.0 * c[0][i] * t + 2.0 * c[1][i]
        raise ValueError(f"derivative={derivative!r}: must be 0, 1 or 2")

    def integral(self, a_m, b_m) -> np.ndarray:
        """∫_a^b r dx (for the contact-patch moving average), exact for the spline."""
        a = np.asarray(a_m, dtype=float)
        b = np.asarray(b_m, dtype=float)
        if self.spline is None:
            return np.zeros(np.broadcast(a, b).shape)
        return self.antiderivative(b) - self.antiderivative(a)


def lateral_coherence(n_cycles_per_m, dy_m) -> np.ndarray:
    """ρ(n, Δy) = z K1(z), z = 2π n |Δy| (isotropic surface, w = 2); 1 at z = 0."""
    z = 2 * np.pi * np.abs(np.asarray(n_cycles_per_m, dtype=float)) * abs(float(dy_m))
    with np.errstate(invalid="ignore", over="ignore"):
        out = z * _bessel_k1(np.where(z > 0, z, 1.0))
    return np.where(z > 0, out, 1.0)


def lateral_amplitudes(n_k, phase, y_m: float, seed: int, n_lateral: int = LATERAL_COMPONENTS):
    """Z_k(y) = ρ_k e^{iφ_k} + X_k(y) − ρ_k X_k(0) for the harmonics n_k (module docstring)."""
    rng = np.random.default_rng([int(seed), _LATERAL_STREAM])
    u = rng.uniform(0.0, 1.0, size=(n_k.size, n_lateral))
    psi = rng.uniform(0.0, 2 * np.pi, size=(n_k.size, n_lateral))
    u = np.clip(u, 1e-12, 1 - 1e-12)
    # m = n t/√2, t ~ Student-t(2): F⁻¹(u) = (2u − 1)/sqrt(2u(1 − u))
    m = n_k[:, None] * (2 * u - 1) / (2 * np.sqrt(u * (1 - u)))
    X0 = np.exp(1j * psi).sum(axis=1) / np.sqrt(n_lateral)
    Xy = np.exp(1j * (2 * np.pi * m * y_m + psi)).sum(axis=1) / np.sqrt(n_lateral)
    rho = lateral_coherence(n_k, y_m)
    return rho * np.exp(1j * phase) + Xy - rho * X0


def generate_profile(params: Optional[RoadParams], x_start_m: float, x_end_m: float,
                     lateral_offset_m: float = 0.0) -> RoadProfile:
    """Realise the ISO 8608 profile over [x_start, x_end] (random phases, seeded), on the
    reference track or ``lateral_offset_m`` beside it (module docstring).

    r(x) = Σ_k A_k cos(2π n_k x + φ_k), A_k = sqrt(2 Gd(n_k) Δn), φ_k ~ U[0, 2π),
    on the harmonics n_k = k Δn of a period ≥ 4 / n_min, so the longest ISO wavelengths
    are represented; summed with one irfft. At an offset y the unit phasor e^{iφ_k} becomes
    the lateral field's Z_k(y).
    """
    if not np.isfinite(lateral_offset_m):
        raise ValueError(f"lateral_offset_m={lateral_offset_m!r}: must be a finite number (m)")
    if x_end_m <= x_start_m:
        raise ValueError(f"x_end_m={x_end_m!r}: must be > x_start_m={x_start_m!r}")
    if params is None or params.is_smooth:
        return RoadProfile(np.array([x_start_m, x_end_m]), np.zeros(2), None, None)
    dx = params.sample_spacing_m
    # Snap the grid to multiples of dx and reference the phases to x = 0, so the same seed
    # gives the same surface at the same place whatever window (approach length) is asked.
    j0 = int(np.floor(x_start_m / dx))
    x_start_m = j0 * dx
    n_pts = int(np.ceil((x_end_m - x_start_m) / dx)) + 1
    period_m = max(n_pts * dx, 4.0 / params.n_min_cycles_per_m, params.period_m)
    N = 1 << int(np.ceil(np.log2(period_m / dx)))
    dn = 1.0 / (N * dx)
    n_k = np.arange(N // 2 + 1) * dn
    amp = np.sqrt(2.0 * params.psd_m3(n_k) * dn)
    rng = np.random.default_rng(params.seed)
    phase = rng.uniform(0.0, 2 * np.pi, size=n_k.size)
    if lateral_offset_m == 0.0:
        # the reference track: exactly the expression the profile always had (bit for bit)
        coef = 0.5 * N * amp * np.exp(1j * (phase + 2 * np.pi * np.arange(n_k.size) * ((j0 % N) / N)))
    else:
        unit = np.exp(1j * phase)
        inb = np.nonzero(amp > 0)[0]
        unit[inb] = lateral_amplitudes(n_k[inb], phase[inb], lateral_offset_m, params.seed)
        coef = 0.5 * N * amp * unit * np.exp(1j * 2 * np.pi * np.arange(n_k.size) * ((j0 % N) / N))
    coef[0] = 0.0
    coef[-1] = 0.0  # Nyquist bin (never inside the ISO band at these spacings)
    heights = np.fft.irfft(coef, n=N)[:n_pts]
    x = x_start_m + dx * np.arange(n_pts)
    spline = CubicSpline(x, heights)
    return RoadProfile(x, heights, spline, spline.antiderivative())
