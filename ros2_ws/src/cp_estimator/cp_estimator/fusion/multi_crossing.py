"""Separate road and bridge with several crossings: road-reference subtraction.

Why: the CP response of one crossing is  ü_cp(t) ≈ v² h''(x(t)) + ü_bridge(t).
The road term is a function of *position* (h is the path of the wheel over the
pavement, the same at every speed, rigid disk included), the bridge term a
function of *time* (free vibration at f1, forced response at the vehicle
frequencies). On a class-A road the road term is 25–160 × the bridge's in RMS
and its temporal band reaches v·n_max (2.83·v Hz), so above ~2 m/s it covers f1
and one crossing cannot separate them.

Method (pure numpy, no ROS):

1. Reference (``road_reference``): one slow crossing over the same wheel path
   (a "survey pass", default 0.5 m/s). Its CP divided by v_ref² and mapped to
   position is h''(x) plus the bridge term / v_ref². In space, the bridge's f1
   sits at f1 / v_ref cycles/m (11 c/m at 0.5 m/s) and its forced response at
   the body bounce at 1.9 / v_ref (3.8 c/m), while the road lives below n_max
   (2.83 c/m; the rigid disk adds small harmonics up to ~5 c/m). A spatial
   low-pass (pass ``spatial_pass_cycles_per_m``, raised-cosine roll-off to
   ``spatial_stop_cycles_per_m``) keeps the road and drops the bridge f1.
2. Subtraction (``subtract_road``): for any other crossing at speed v,
   ü_cp(t) − H[v² ĥ''(x(t))], where H is the same zero-phase band limit the
   pipeline applied to the CP (``derivatives.low_pass``), so road content near
   the 30 Hz cut-off is removed with the gain it was measured with.
3. Identification (``identify_with_reference``): the usual dominant-peak rule
   (``spectrum.identify_peak``) on the residual, in a band that starts above
   the body bounce (3 Hz) and stops at 12 Hz, below the axle hop and where the
   (2πf)²-amplified measurement noise of Eq. 5 overtakes the bridge.

The bridge state is irrelevant to the reference (its bridge content is filtered
out), so one survey pass serves every later crossing of the same wheel path.
In the field the wheel path must be repeatable to well under the shortest road
wavelength kept (1/5 m) and the position x(t) known to a few mm: misalignment δx
leaves v² h'''·δx. Those are the practical limits, not tested here.

Measured on cp_sim (class A 32e-6 m³, 0.8 m disk, 2 % noise): see RESULTS.md and
tests/test_multi_crossing.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cp_estimator.signal.derivatives import DerivativeConfig, low_pass
from cp_estimator.signal.spectrum import BandLimit, FrequencyEstimate, Spectrum, SpectrumConfig, identify_frequency


def _method_band() -> SpectrumConfig:
    return SpectrumConfig(band_low_hz=3.0, band_high_hz=12.0)


@dataclass(frozen=True)
class RoadSubtractionConfig:
    """Settings of the road-reference method (wavenumbers in cycles/m).

    road_max_wavenumber_cycles_per_m: upper end of the road spectrum (ISO 8608: 2.83).
    spatial_pass_cycles_per_m / spatial_stop_cycles_per_m: the reference's spatial
        low-pass: gain 1 up to pass, raised cosine to 0 at stop. Pass ≥ the road
        maximum (the disk adds harmonics above it); stop must stay below the
        lowest bridge frequency / reference speed (checked by ``road_reference``
        when ``min_bridge_frequency_hz`` is given).
    spectrum: peak-search band and validity rule applied to the residual.
    derivative: the band limit H the pipeline applied to the CP (same default).
    """

    road_max_wavenumber_cycles_per_m: float = 2.83
    spatial_pass_cycles_per_m: float = 5.0
    spatial_stop_cycles_per_m: float = 6.0
    spectrum: SpectrumConfig = field(default_factory=_method_band)
    derivative: DerivativeConfig = field(default_factory=DerivativeConfig)

    def __post_init__(self) -> None:
        n_max = self.road_max_wavenumber_cycles_per_m
        if not (np.isfinite(n_max) and n_max > 0):
            raise ValueError(f"road_max_wavenumber_cycles_per_m={n_max!r}: must be finite and > 0 cycles/m")
        p, s = self.spatial_pass_cycles_per_m, self.spatial_stop_cycles_per_m
        if not (np.isfinite(p) and p >= n_max):
            raise ValueError(f"spatial_pass_cycles_per_m={p!r}: must be finite and >= "
                             f"road_max_wavenumber_cycles_per_m={n_max!r}")
        if not (np.isfinite(s) and s > p):
            raise ValueError(f"spatial_stop_cycles_per_m={s!r}: must be finite and > spatial_pass_cycles_per_m={p!r}")
        if not isinstance(self.spectrum, SpectrumConfig):
            raise ValueError(f"spectrum={self.spectrum!r}: must be a SpectrumConfig")
        if not isinstance(self.derivative, DerivativeConfig):
            raise ValueError(f"derivative={self.derivative!r}: must be a DerivativeConfig")


@dataclass(frozen=True)
class RoadReference:
    """Estimated road curvature h''(x) (1/m) on a uniform grid of wheel positions."""

    x_m: np.ndarray = field(repr=False)
    curvature_per_m: np.ndarray = field(repr=False)
    speed_mps: float
    spatial_pass_cycles_per_m: float
    spatial_stop_cycles_per_m: float

    @property
    def x_range_m(self) -> tuple[float, float]:
        return float(self.x_m[0]), float(self.x_m[-1])


def _check_xy(x_m, y, name: str) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x_m, dtype=float)
    a = np.asarray(y, dtype=float)
    if x.ndim != 1 or a.ndim != 1 or x.size != a.size:
        raise ValueError(f"x_m, {name}: must be 1-D of equal length, got {x.shape} and {a.shape}")
    if x.size < 16:
        raise ValueError(f"x_m: need >= 16 samples, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(a))):
        raise ValueError(f"x_m, {name}: must be finite")
    if np.any(np.diff(x) <= 0):
        raise ValueError("x_m: positions must be strictly increasing (constant forward speed)")
    return x, a


def spatial_low_pass(y: np.ndarray, dx_m: float, pass_cpm: float, stop_cpm: float) -> np.ndarray:
    """Zero-phase FFT low-pass of a uniformly sampled y(x): gain 1 ≤ pass, raised cosine to 0 at stop.

    The record is even-extended before the FFT so its ends join without a jump
    (a plain periodic FFT would ring from the step between the two ends).
    """
    y = np.asarray(y, dtype=float)
    z = np.concatenate([y, y[::-1]])
    n = np.fft.rfftfreq(z.size, dx_m)
    g = np.clip((n - pass_cpm) / (stop_cpm - pass_cpm), 0.0, 1.0)
    g = 0.5 * (1.0 + np.cos(np.pi * g))
    return np.fft.irfft(np.fft.rfft(z) * g, z.size)[: y.size]


def max_reference_speed_mps(min_bridge_frequency_hz: float, config: RoadSubtractionConfig = RoadSubtractionConfig()) -> float:
    """Fastest survey pass whose bridge f1 still falls above the spatial stop band edge."""
    return float(min_bridge_frequency_hz) / config.spatial_stop_cycles_per_m


def road_reference(x_m, cp_acc_mps2, speed_mps: float,
                   config: RoadSubtractionConfig = RoadSubtractionConfig(),
                   min_bridge_frequency_hz: float | None = None) -> RoadReference:
    """h''(x) from one slow crossing: its CP / v² in space, low-passed to the road band.

    x_m: wheel-centre positions of the CP samples (m); cp_acc_mps2: the pipeline's
    CP (``CrossingEstimate.cp_acc_mps2``); speed_mps: constant speed of that pass.
    min_bridge_frequency_hz: if given, refuse a pass too fast to keep the bridge
    out of the road band (f_min / v_ref must exceed the spatial stop edge).
    """
    x, a = _check_xy(x_m, cp_acc_mps2, "cp_acc_mps2")
    if not (np.isscalar(speed_mps) and np.isfinite(speed_mps) and speed_mps > 0):
        raise ValueError(f"speed_mps={speed_mps!r}: must be finite and > 0")
    if min_bridge_frequency_hz is not None:
        vmax = max_reference_speed_mps(min_bridge_frequency_hz, config)
        if speed_mps > vmax:
            raise ValueError(
                f"speed_mps={speed_mps:g}: a reference pass must be <= {vmax:.3g} m/s so that "
                f"{min_bridge_frequency_hz:g} Hz maps above {config.spatial_stop_cycles_per_m:g} cycles/m")
    dx = float(np.median(np.diff(x)))
    xu = x[0] + dx * np.arange(int(np.floor((x[-1] - x[0]) / dx + 1e-9)) + 1)
    au = np.interp(xu, x, a)
    curv = spatial_low_pass(au / speed_mps**2, dx, config.spatial_pass_cycles_per_m,
                            config.spatial_stop_cycles_per_m)
    return RoadReference(xu, curv, float(speed_mps), config.spatial_pass_cycles_per_m,
                         config.spatial_stop_cycles_per_m)


def predicted_road_acc(x_m, speed_mps: float, fs_hz: float, reference: RoadReference,
                       derivative: DerivativeConfig = DerivativeConfig()) -> np.ndarray:
    """H[v² ĥ''(x(t))]: the road's share of a crossing's band-limited CP (m/s²)."""
    x = np.asarray(x_m, dtype=float)
    lo, hi = reference.x_range_m
    tol = 1e-6 + 2.0 * (reference.x_m[1] - reference.x_m[0])
    if x.min() < lo - tol or x.max() > hi + tol:
        raise ValueError(f"x_m spans [{x.min():.3f}, {x.max():.3f}] m, outside the reference "
                         f"[{lo:.3f}, {hi:.3f}] m")
    road = speed_mps**2 * np.interp(x, reference.x_m, reference.curvature_per_m)
    return low_pass(road, fs_hz, derivative)


def subtract_road(x_m, cp_acc_mps2, speed_mps: float, fs_hz: float, reference: RoadReference,
                  config: RoadSubtractionConfig = RoadSubtractionConfig()) -> np.ndarray:
    """CP minus the predicted road share: what is left is bridge + noise (m/s²)."""
    x, a = _check_xy(x_m, cp_acc_mps2, "cp_acc_mps2")
    if not (np.isscalar(speed_mps) and np.isfinite(speed_mps) and speed_mps > 0):
        raise ValueError(f"speed_mps={speed_mps!r}: must be finite and > 0")
    return a - predicted_road_acc(x, speed_mps, fs_hz, reference, config.derivative)


def identify_with_reference(x_m, cp_acc_mps2, speed_mps: float, fs_hz: float, reference: RoadReference,
                            config: RoadSubtractionConfig = RoadSubtractionConfig(),
                            band_limit: BandLimit | None = None
                            ) -> tuple[FrequencyEstimate, np.ndarray, Spectrum]:
    """Bridge frequency of one crossing after road subtraction: (estimate, residual, spectrum).

    ``band_limit``: the CP's (``PipelineConfig().derivative.band_limit()`` for
    ``process_crossing``'s); the road share is low-passed by ``config.derivative``, so the
    residual is known to be band-limited only when the two are the same filter."""
    residual = subtract_road(x_m, cp_acc_mps2, speed_mps, fs_hz, reference, config)
    limit = band_limit if band_limit == config.derivative.band_limit() else None
    est, spec = identify_frequency(residual, fs_hz, config.spectrum, limit)
    return est, residual, spec


def speed_aware_spectrum(speed_mps: float, base: SpectrumConfig = SpectrumConfig(),
                         road_max_wavenumber_cycles_per_m: float = 2.83, guard: float = 1.1
                         ) -> SpectrumConfig | None:
    """Single-crossing alternative: search only above guard·v·n_max, where the road has no
    energy. None when that floor reaches the top of the band (no band left)."""
    floor = max(base.band_low_hz, guard * speed_mps * road_max_wavenumber_cycles_per_m)
    if floor >= 0.95 * base.band_high_hz:
        return None
    kw = {k: getattr(base, k) for k in base.__dataclass_fields__}
    kw["band_low_hz"] = floor
    return SpectrumConfig(**kw)


def band_of(spec: Spectrum, config: SpectrumConfig, margin_bins: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(f, A / max in-band A) over the search band plus a few bins either side (for pooling)."""
    f, a = spec.frequencies_hz, spec.amplitude
    lo = max(int(np.searchsorted(f, config.band_low_hz, side="left")) - margin_bins, 0)
    hi = min(int(np.searchsorted(f, config.band_high_hz, side="right")) + margin_bins, f.size)
    inb = (f[lo:hi] >= config.band_low_hz) & (f[lo:hi] <= config.band_high_hz)
    top = float(a[lo:hi][inb].max()) if inb.any() else 0.0
    return f[lo:hi].copy(), (a[lo:hi] / top if top > 0 else np.zeros(hi - lo))


def pooled_estimate(bands: list[tuple[np.ndarray, np.ndarray]], resolution_hz: float, n_samples: int,
                    config: SpectrumConfig = _method_band(), scale_peak_to_median: bool = True
                    ) -> FrequencyEstimate:
    """Dominant peak of the mean of several crossings' normalised residual spectra.

    The bridge peak stays at f1 from pass to pass while the noise, the left-over road
    (mapped from position to time with each pass's own speed) and the side lobes of the
    moving contact change, so averaging the normalised spectra raises the bridge peak
    above the rest. ``bands`` are ``band_of`` outputs; they are interpolated onto the
    finest grid among them. ``resolution_hz`` is the coarsest 1/T of the passes (the
    validity rule's peak separation), ``n_samples`` the smallest record.

    Peak-to-median threshold: averaging N normalised spectra does not lower the floor's
    level, only its spread (by √N), so the single-crossing margin m = min_peak_to_median
    is kept in units of that spread: m_N = 1 + (m − 1)/√N (8 → 5.0 for 3 passes, 2.3 for
    30). ``scale_peak_to_median=False`` keeps m. The prominence rule is unchanged.
    """
    from cp_estimator.signal.spectrum import identify_peak
    if not bands:
        raise ValueError("bands: need at least one spectrum")
    lo = max(float(b[0][0]) for b in bands)
    hi = min(float(b[0][-1]) for b in bands)
    df = min(float(b[0][1] - b[0][0]) for b in bands)
    if hi <= lo:
        raise ValueError("bands: the spectra do not overlap")
    f = lo + df * np.arange(int(np.floor((hi - lo) / df)) + 1)
    mean = np.mean([np.interp(f, fb, ab) for fb, ab in bands], axis=0)
    spec = Spectrum(frequencies_hz=f, amplitude=mean, resolution_hz=float(resolution_hz), n_samples=int(n_samples))
    if scale_peak_to_median and len(bands) > 1:
        kw = {k: getattr(config, k) for k in config.__dataclass_fields__}
        kw["min_peak_to_median"] = max(1.0, 1.0 + (config.min_peak_to_median - 1.0) / np.sqrt(len(bands)))
        config = SpectrumConfig(**kw)
    return identify_peak(spec, config)
