"""Amplitude spectrum of one crossing and identification of its dominant peak.

Spectrum: x is windowed (``scipy.signal.get_window`` names, Hann by default),
zero-padded to ≥ ``zero_pad_factor`` × N samples and transformed:
    A(f) = 2 |FFT(w·x)| / Σw        (single-sided amplitude, window gain undone)
For identification only the lines up to the band / plot top are kept; of a
signal the caller knows to be band-limited (the pipeline's, low-passed at
30 Hz) they are computed from every D-th sample (`decimation_step`: the same
lines to ~1e-8).
The resolution of one crossing is 1/T = fs/N (v/L: 0.13 Hz at 2 m/s on 15 m);
zero padding only interpolates the spectrum between those bins, it does not
resolve closer peaks. The peak is then refined by a parabola through the
three largest samples of ln A (for a Hann main lobe the log is close to a
parabola, so the error is a small fraction of the padded bin).

Search band (default 1–20 Hz): the paper plots 0–20 Hz; the lower edge keeps
out the quasi-static content of the crossing (the moving-load deflection has
its energy at v/(2L)–v/L, 0.07–0.67 Hz for 1–10 m/s) and what is left of the
offset after detrending; the upper edge keeps the search below the bridge's
second mode (22.6 Hz) and below the derivative band limit (30 Hz).

Validity (a crossing with no dominant peak is INVALID, not a number; the paper
discards its 8–10 m/s predictions):
  * the highest in-band value must be an interior local maximum (a maximum
    on the band edge means the energy lies outside the band);
  * prominence = A(highest peak) / A(highest other peak at least
    ``min_separation_bins``/T away) ≥ ``min_prominence_ratio`` (default 2);
  * peak-to-median = A(peak) / median A over the band ≥ ``min_peak_to_median``
    (default 8; with ``background_excludes_hz`` the median leaves out the peak's own lobe). For pure noise over ~300 independent bins (T = 15 s) the
    Rayleigh-distributed maximum is ≈ 2.9 × the median and the two largest
    rarely differ by 2 ×, so noise alone is rejected.

Calibration (cp_sim VBI, default pipeline, 2 % noise, 1–10 m/s; CP spectrum):
  smooth road: prominence 75–540, peak/median 670–3400 (all at f1);
  class A road (32e-6 m³), 0.8 m rigid disk, 3 road seeds: prominence
  1.02–1.88, peak/median 3.1–680, the peak at v × (a road wavenumber), never
  at f1. With the earlier (1.5, 4) two 10 m/s road peaks passed as "valid";
  (2, 8) rejects all of them and keeps every smooth-road crossing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import fft, signal


@dataclass(frozen=True)
class SpectrumConfig:
    """Spectrum and peak-search settings (band edges in Hz)."""

    window: str = "hann"
    zero_pad_factor: int = 8
    band_low_hz: float = 1.0
    band_high_hz: float = 20.0
    plot_max_hz: float = 20.0
    min_prominence_ratio: float = 2.0
    min_peak_to_median: float = 8.0
    min_separation_bins: float = 2.0
    # the median of the peak-to-median rule leaves out the lines within this many Hz of the
    # peak (0: the whole band). A pooled profile of fast crossings has a main lobe ~v/L wide,
    # a good part of a narrow band: the band median then measures the peak's own flank
    background_excludes_hz: float = 0.0

    def __post_init__(self) -> None:
        try:
            _window(self.window, 8)
        except Exception as exc:  # scipy raises ValueError/TypeError variously
            raise ValueError(f"window={self.window!r}: not a scipy.signal.get_window name ({exc})")
        if not (isinstance(self.zero_pad_factor, (int, np.integer)) and 1 <= self.zero_pad_factor <= 64):
            raise ValueError(f"zero_pad_factor={self.zero_pad_factor!r}: must be an integer in [1, 64]")
        if not (np.isfinite(self.band_low_hz) and self.band_low_hz >= 0.0):
            raise ValueError(f"band_low_hz={self.band_low_hz!r}: must be finite and >= 0 Hz")
        if not (np.isfinite(self.band_high_hz) and self.band_high_hz > self.band_low_hz):
            raise ValueError(
                f"band_high_hz={self.band_high_hz!r}: must be finite and > band_low_hz={self.band_low_hz!r}"
            )
        if not (np.isfinite(self.plot_max_hz) and self.plot_max_hz > 0.0):
            raise ValueError(f"plot_max_hz={self.plot_max_hz!r}: must be finite and > 0 Hz")
        if not (np.isfinite(self.min_prominence_ratio) and self.min_prominence_ratio >= 1.0):
            raise ValueError(f"min_prominence_ratio={self.min_prominence_ratio!r}: must be finite and >= 1")
        if not (np.isfinite(self.min_peak_to_median) and self.min_peak_to_median >= 1.0):
            raise ValueError(f"min_peak_to_median={self.min_peak_to_median!r}: must be finite and >= 1")
        if not (np.isfinite(self.min_separation_bins) and self.min_separation_bins > 0.0):
            raise ValueError(f"min_separation_bins={self.min_separation_bins!r}: must be finite and > 0")
        if not (np.isfinite(self.background_excludes_hz) and self.background_excludes_hz >= 0.0):
            raise ValueError(f"background_excludes_hz={self.background_excludes_hz!r}: must be finite and >= 0 Hz")


@dataclass(frozen=True)
class Spectrum:
    """Single-sided amplitude spectrum on the zero-padded grid.

    From 0 Hz up to fs/2, or up to the max_hz asked of ``amplitude_spectrum``
    (``identify_frequency`` asks for the band / plot top plus two bins of 1/T).
    """

    frequencies_hz: np.ndarray
    amplitude: np.ndarray  # same unit as the signal
    resolution_hz: float  # 1/T, the true resolution
    n_samples: int

    def normalised(self, max_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """(f, A/max A) for f ≤ max_hz, as the paper plots it (peak = 1)."""
        k = int(np.searchsorted(self.frequencies_hz, max_hz, side="right"))
        a = self.amplitude[:k]
        top = float(a.max()) if a.size else 0.0
        return self.frequencies_hz[:k], (a / top if top > 0.0 else np.zeros_like(a))


@dataclass(frozen=True)
class FrequencyEstimate:
    """Identified dominant frequency of one signal over one crossing.

    frequency_hz is NaN when not valid; candidate_hz keeps the highest in-band
    peak for diagnostics either way.
    """

    frequency_hz: float
    valid: bool
    reason: str
    prominence: float  # A(peak) / A(second peak)
    peak_to_median: float  # A(peak) / median in-band A
    resolution_hz: float  # 1/T
    n_samples: int
    candidate_hz: float
    second_peak_hz: float
    peak_amplitude: float


@lru_cache(maxsize=16)
def _window(name, n: int) -> np.ndarray:
    """``scipy.signal.get_window(name, n, fftbins=False)`` (symmetric), cached: the three
    spectra of a crossing share it. Shared: not to be modified."""
    return signal.get_window(name, n, fftbins=False)


@dataclass(frozen=True)
class BandLimit:
    """What a caller knows of x: the output of a zero-phase Butterworth low-pass (run forward
    and backward), whose amplitude gain is at most G(f) = 1 / (1 + (f / cutoff_hz)^(2 order))
    (the analog formula; the bilinear digital filter is below it at every f < fs/2)."""

    cutoff_hz: float
    order: int

    def gain(self, f_hz: float) -> float:
        return 1.0 / (1.0 + (f_hz / self.cutoff_hz) ** (2 * self.order))


#: Largest gain of the band limit at the first alias of the spectrum's top line for which
#: `amplitude_spectrum` takes every D-th sample (180 dB; see `decimation_step`).
MAX_ALIAS_GAIN = 1e-9


def decimation_step(fs_hz: float, nfft: int, top_hz: float, limit: BandLimit | None,
                    max_gain: float = MAX_ALIAS_GAIN) -> int:
    """Largest D ≤ 8 that divides nfft and keeps the aliases of the lines 0…top_hz at ≤ max_gain.

    Why it is allowed: every D-th sample of x at rate fs/D, zero-padded to nfft/D points, has
    its lines on the same grid f_k = k fs/nfft, and by the Poisson summation formula
        X_D(f_k) = (1/D) Σ_l X(f_k − l fs/D),   Σ_j w[Dj] ≈ (1/D) Σ_n w[n],
    so A = 2|X|/Σw is the full-rate line (l = 0) plus the windowed x's spectrum at
    |f_k − l fs/D| ≥ fs/D − top_hz (l ≠ 0): for a band-limited x at most G(fs/D − top_hz)
    times the content there before the band limit, plus the window's leakage of the in-band
    content that far away (Hann: ~ (fs/D · T)^-3 of it over a record of T s). Measured
    (tests/test_spectrum.py: the pipeline's 30 Hz CP, axle and body signals at 2 kHz, D = 4):
    the lines differ from the full-rate ones by ≤ 1.4e-8 of the peak over 1.5 s and ≤ 8e-11
    over 15 s, the identified frequency by ≤ 9e-9 Hz, prominence and peak-to-median by
    ≤ 7e-8 (relative). None (a signal not known to be band-limited): 1, every sample."""
    if limit is None:
        return 1
    for d in range(8, 1, -1):
        image_hz = fs_hz / d - top_hz
        # d divides nfft (the same grid), the top line below the new Nyquist, aliases small
        if (nfft % d == 0 and fs_hz / d >= 2.0 * top_hz and image_hz > limit.cutoff_hz
                and limit.gain(image_hz) <= max_gain):
            return d
    return 1


def amplitude_spectrum(
    x: np.ndarray, fs_hz: float, config: SpectrumConfig = SpectrumConfig(), max_hz: float | None = None,
    band_limit: BandLimit | None = None,
) -> Spectrum:
    """A(f) = 2|FFT(w·x)|/Σw on a grid zero-padded to ≥ zero_pad_factor × N.

    max_hz=None: the whole grid 0 … fs/2. Otherwise only the grid lines up to
    max_hz (plus the next one, so a search up to max_hz has one line of
    context), same f_k = k fs/nfft.

    band_limit (with max_hz): x is known to be band-limited so; the lines are then computed
    from every D-th sample (`decimation_step`: D = 4 for the pipeline's 30 Hz signals at
    2 kHz; the three spectra of `bench_pipeline`'s crossing 1.3–2.1 against 6.7–7.5 ms of CPU
    from every sample, its ``alternatives_ms``), on the same grid, equal to the full-rate lines
    to ~1e-8 of the peak (see there).
    """
    if not (np.isfinite(fs_hz) and fs_hz > 0.0):
        raise ValueError(f"fs_hz={fs_hz!r}: must be finite and > 0 Hz")
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"x: must be 1-D with at least 4 samples, got shape {x.shape}")
    n = x.size
    w = _window(config.window, n)
    nfft = fft.next_fast_len(config.zero_pad_factor * n, real=True)
    n_full = nfft // 2 + 1
    m = n_full
    step = 1
    if max_hz is not None:
        m = min(n_full, int(math.floor(max_hz * nfft / fs_hz)) + 2)
        step = decimation_step(fs_hz, nfft, (m - 1) * fs_hz / nfft, band_limit)
    # nfft points of x, or nfft/step points of every step-th sample: the same lines (see
    # decimation_step)
    if step > 1:
        w, x = w[::step], x[::step]
    spec = np.fft.rfft(w * x, nfft // step)[:m]
    amp = np.abs(spec) * (2.0 / w.sum())
    f = np.arange(amp.size) * (fs_hz / nfft)
    return Spectrum(frequencies_hz=f, amplitude=amp, resolution_hz=fs_hz / n, n_samples=n)


def _parabolic_log(f: np.ndarray, a: np.ndarray, i: int) -> float:
    """Vertex of the parabola through ln A at i−1, i, i+1 (uniform grid)."""
    if i <= 0 or i >= a.size - 1:
        return float(f[i])
    y0, y1, y2 = np.log(np.maximum(a[i - 1 : i + 2], 1e-300))
    den = y0 - 2.0 * y1 + y2
    if den >= 0.0:
        return float(f[i])
    delta = 0.5 * (y0 - y2) / den
    return float(f[i] + delta * (f[1] - f[0]))


def identify_peak(spec: Spectrum, config: SpectrumConfig = SpectrumConfig()) -> FrequencyEstimate:
    """Dominant in-band peak of ``spec`` with the validity rule in the module docstring."""
    f, a = spec.frequencies_hz, spec.amplitude
    lo = int(np.searchsorted(f, config.band_low_hz, side="left"))
    hi = int(np.searchsorted(f, config.band_high_hz, side="right"))
    nan = float("nan")

    def result(valid, reason, fc=nan, prom=nan, p2m=nan, f2=nan, amp=nan):
        return FrequencyEstimate(
            frequency_hz=fc if valid else nan,
            valid=valid,
            reason=reason,
            prominence=prom,
            peak_to_median=p2m,
            resolution_hz=spec.resolution_hz,
            n_samples=spec.n_samples,
            candidate_hz=fc,
            second_peak_hz=f2,
            peak_amplitude=amp,
        )

    if hi - lo < 3:
        return result(False, f"band {config.band_low_hz:g}-{config.band_high_hz:g} Hz holds < 3 spectral lines")
    band = a[lo:hi]
    if not np.all(np.isfinite(band)) or band.max() <= 0.0:
        return result(False, "spectrum is zero or not finite in the band")
    # local maxima with one sample of context either side of the band, so that
    # a peak exactly on an edge is still seen as a peak
    lo_c, hi_c = max(lo - 1, 0), min(hi + 1, a.size)
    pk = signal.find_peaks(a[lo_c:hi_c])[0] + lo_c
    pk = pk[(pk >= lo) & (pk < hi)]
    median = float(np.median(band))
    i_max = lo + int(np.argmax(band))
    if pk.size == 0 or a[pk].max() < band.max():
        fe = float(f[i_max])
        return result(
            False,
            f"no interior peak: maximum on the band edge at {fe:.2f} Hz",
            fc=fe,
            p2m=float(a[i_max] / median) if median > 0 else math.inf,
            amp=float(a[i_max]),
        )
    order = pk[np.argsort(a[pk])[::-1]]
    i1 = int(order[0])
    f1 = _parabolic_log(f, a, i1)
    sep_hz = config.min_separation_bins * spec.resolution_hz
    others = order[np.abs(f[order] - f[i1]) >= sep_hz]
    if others.size:
        i2 = int(others[0])
        prom, f2 = float(a[i1] / a[i2]), float(f[i2])
    else:
        prom, f2 = math.inf, nan
    what = "the band median"
    if config.background_excludes_hz > 0:
        outside = np.abs(f[lo:hi] - f[i1]) >= config.background_excludes_hz
        if not outside.any():
            return result(False, f"no background: the band {config.band_low_hz:g}-{config.band_high_hz:g} Hz lies "
                                 f"within {config.background_excludes_hz:.2f} Hz of the peak at {f1:.2f} Hz "
                                 f"(narrower than the record resolves)", fc=f1, prom=prom, f2=f2, amp=float(a[i1]))
        median = float(np.median(band[outside]))
        what = f"the band median beyond +-{config.background_excludes_hz:.2f} Hz"
    p2m = float(a[i1] / median) if median > 0 else math.inf
    common = dict(fc=f1, prom=prom, p2m=p2m, f2=f2, amp=float(a[i1]))
    if prom < config.min_prominence_ratio:
        return result(
            False,
            f"no dominant peak: {f1:.2f} Hz is only {prom:.2f}x the next peak at {f2:.2f} Hz"
            f" (need >= {config.min_prominence_ratio:g})",
            **common,
        )
    if p2m < config.min_peak_to_median:
        return result(
            False,
            f"no dominant peak: {f1:.2f} Hz is only {p2m:.2f}x {what}"
            f" (need >= {config.min_peak_to_median:g})",
            **common,
        )
    return result(True, "", **common)


def identify_frequency(
    x: np.ndarray, fs_hz: float, config: SpectrumConfig = SpectrumConfig(),
    band_limit: BandLimit | None = None,
) -> tuple[FrequencyEstimate, Spectrum]:
    """Spectrum of x and its dominant in-band peak.

    The spectrum covers 0 … max(band_high_hz, plot_max_hz) + 2 resolution
    bins (what the peak search, the plots and ``multi_crossing.band_of`` read),
    not up to fs/2: the search only sees in-band lines plus one either side.
    ``band_limit``: see `amplitude_spectrum`.
    """
    top = max(config.band_high_hz, config.plot_max_hz)
    spec = amplitude_spectrum(x, fs_hz, config, max_hz=top + 2.0 * fs_hz / np.asarray(x).size,
                              band_limit=band_limit)
    return identify_peak(spec, config), spec
