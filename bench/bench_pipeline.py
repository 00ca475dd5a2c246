"""Pipeline time per crossing: 15 s at 2 kHz (30 000 samples per channel).

Prints JSON. Input: a quarter car (paper Eq. 2, scipy lsim) driven by a
5.66 Hz 'bridge' CP plus broadband content, with +g and 2 % noise, so the
timed work is the real one (offset removal, two derivative bands, Eq. 5,
discontinuity check, three spectra). The first call (filter design cache,
FFT plans) is reported separately.

"default_new_length_each_call": the default config on a crossing a few
samples shorter each call, as live crossings are (per-length caches miss).
"default_new_speed_each_call": lengths 0.95-0.6 of it, each never seen before
(a fleet's crossings at other speeds): the first call against the same again.

"stages_ms" times the steps process_crossing is made of, called the same way
it calls them (medians over the same repeats, so they add up to about the
whole): where the time of one crossing goes.

"alternatives_ms" times the analysis's own code against the library call it
stands for: the four offset removals of a crossing (``remove_offset``, a closed
form) against ``scipy.signal.detrend``, and the three spectra from every D-th
sample (``spectrum.decimation_step``) against the same from every sample.

Timings on a shared machine are noisy: compare medians taken in the same run
(bench/bench_startup.py --ref REV runs this against another revision).
"""
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
if os.environ.get("CP_BENCH_NO_SRC_PATH") != "1":  # bench_startup.py --ref sets its own path
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", "cp_estimator"))
sys.path.insert(0, os.path.join(ROOT, "tests"))

FS_HZ = 2000.0
DURATION_S = 15.0
REPEATS = 20


def make_crossing(duration_s: float = DURATION_S, fs_hz: float = FS_HZ):
    """(t, body, axle) as measured: quarter-car response + g + 2 % noise."""
    from qc_ode import measured_crossing

    t = np.arange(int(duration_s * fs_hz)) / fs_hz
    body, axle = measured_crossing(t)
    return t, body, axle


def _median_ms(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return round(1e3 * float(np.median(times)), 3)


def stage_times(t, body, axle, repeats=REPEATS):
    """Median ms of each step of process_crossing (default config)."""
    from cp_estimator.crossing.cp_response import cp_from_derivatives
    from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives
    from cp_estimator.signal.discontinuities import remove_discontinuities
    from cp_estimator.crossing.pipeline import PipelineConfig
    from cp_estimator.signal.spectrum import identify_frequency

    cfg = PipelineConfig()
    fs = 1.0 / float(np.median(np.diff(t)))
    d = cfg.derivative
    wide = DerivativeConfig(cutoff_hz=min(cfg.discontinuity_cutoff_hz, 0.4 * fs), method=d.method,
                            filter_order=d.filter_order, pad_cycles=d.pad_cycles, end_fit_s=d.end_fit_s,
                            end_fit_degree=d.end_fit_degree, detrend=d.detrend,
                            savgol_polyorder=d.savgol_polyorder)
    ax, bd = band_limited_derivatives(axle, fs, d), band_limited_derivatives(body, fs, d)
    axw, bdw = band_limited_derivatives(axle, fs, wide), band_limited_derivatives(body, fs, wide)
    cp = cp_from_derivatives(cfg.formula, ax, bd, cfg.vehicle)
    cpw = cp_from_derivatives(cfg.formula, axw, bdw, cfg.vehicle)
    win = max(8, int(round(cfg.discontinuity_window_s * fs)))

    def spectra():
        for x in (cp, ax[0], bd[0]):
            identify_frequency(x, fs, cfg.spectrum, d.band_limit())

    return {
        "input_checks": _median_ms(lambda: (np.count_nonzero(~np.isfinite(t)), np.count_nonzero(~np.isfinite(body)),
                                            np.count_nonzero(~np.isfinite(axle)), np.median(np.diff(t))), repeats),
        "derivatives_30hz_x2": _median_ms(lambda: (band_limited_derivatives(axle, fs, d),
                                                   band_limited_derivatives(body, fs, d)), repeats),
        "derivatives_wide_x2": _median_ms(lambda: (band_limited_derivatives(axle, fs, wide),
                                                   band_limited_derivatives(body, fs, wide)), repeats),
        "cp_eq5_x2": _median_ms(lambda: (cp_from_derivatives(cfg.formula, ax, bd, cfg.vehicle),
                                         cp_from_derivatives(cfg.formula, axw, bdw, cfg.vehicle)), repeats),
        "discontinuities": _median_ms(lambda: remove_discontinuities(cpw, cfg.discontinuity_threshold_factor, win),
                                      repeats),
        "spectra_x3": _median_ms(spectra, repeats),
    }


def alternative_times(t, body, axle, repeats=REPEATS):
    """Median ms of the analysis's own code and of the library call it stands for."""
    from scipy import signal

    from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing
    from cp_estimator.signal.derivatives import remove_offset
    from cp_estimator.signal.spectrum import identify_frequency

    fs = 1.0 / float(np.median(np.diff(t)))
    cfg = PipelineConfig()
    est = process_crossing(t, body, axle, 1.0, cfg)
    signals = (est.cp_acc_mps2, est.axle_acc_mps2, est.body_acc_mps2)
    limit = cfg.derivative.band_limit()
    # the pipeline removes the offset of each channel once per derivative band
    return {
        "remove_offset_x4": _median_ms(lambda: [remove_offset(x) for x in (axle, body, axle, body)], repeats),
        "scipy_signal_detrend_x4": _median_ms(
            lambda: [signal.detrend(x, type="linear") for x in (axle, body, axle, body)], repeats),
        "spectra_x3": _median_ms(lambda: [identify_frequency(x, fs, cfg.spectrum, limit) for x in signals],
                                 repeats),
        "spectra_x3_every_sample": _median_ms(lambda: [identify_frequency(x, fs, cfg.spectrum) for x in signals],
                                              repeats),
    }


def run(repeats=REPEATS):
    from cp_estimator.crossing.pipeline import PipelineConfig, process_crossing

    t, body, axle = make_crossing()
    out = {"n_samples": int(t.size), "duration_s": DURATION_S, "fs_hz": FS_HZ, "repeats": repeats}
    for name, cfg in (("default", PipelineConfig()),
                      ("no_discontinuity_removal", PipelineConfig(remove_discontinuities=False))):
        t0 = time.perf_counter()
        r = process_crossing(t, body, axle, 1.0, cfg)
        first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            process_crossing(t, body, axle, 1.0, cfg)
            times.append(time.perf_counter() - t0)
        out[name] = {
            "first_call_s": round(first, 4),
            "median_s": round(float(np.median(times)), 4),
            "max_s": round(float(np.max(times)), 4),
            "f_cp_hz": round(float(r.f_cp_hz), 4),
            "valid": bool(r.valid),
        }
    # Live crossings differ in length by a few samples, so per-length caches
    # (FFT plans, the window) miss: the same crossing cut 3 samples shorter each call.
    times = []
    for i in range(repeats):
        k = t.size - 3 * (i + 1)
        t0 = time.perf_counter()
        process_crossing(t[:k], body[:k], axle[:k], 1.0)
        times.append(time.perf_counter() - t0)
    out["default_new_length_each_call"] = {"median_s": round(float(np.median(times)), 4),
                                           "max_s": round(float(np.max(times)), 4)}
    # A fleet's crossings differ in speed, so in length by more than that: a crossing of a
    # length not seen before (FFT lengths, the window are new) against the
    # same crossing again (its caches hit), for lengths 0.95 ... 0.6 of this one
    first, again = [], []       # ms
    for frac in (0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6):
        k = int(t.size * frac)
        call = lambda: process_crossing(t[:k], body[:k], axle[:k], 1.0)  # noqa: E731
        first.append(_median_ms(call, 1))
        again.append(_median_ms(call, 3))
    out["default_new_speed_each_call"] = {
        "what": "lengths 0.95-0.6 of the crossing, each new: first call and the same again (median of 3)",
        "first_median_s": round(float(np.median(first)) * 1e-3, 4),
        "again_median_s": round(float(np.median(again)) * 1e-3, 4),
        "extra_ms_per_new_length": [round(a - b, 2) for a, b in zip(first, again)]}
    out["stages_ms"] = stage_times(t, body, axle, repeats)
    out["alternatives_ms"] = alternative_times(t, body, axle, repeats)
    return out


def main():
    print(json.dumps(run()))


if __name__ == "__main__":
    main()
