"""Pipeline time per crossing: 15 s at 2 kHz (30 000 samples per channel).

Prints JSON. Input: a quarter car (paper Eq. 2, scipy lsim) driven by a
5.66 Hz 'bridge' CP plus broadband content, with +g and 2 % noise, so the
timed work is the real one (offset removal, two derivative bands, Eq. 5,
discontinuity check, three spectra). The first call (filter design cache,
FFT plans) is reported separately.
"""
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", "cp_estimator"))
sys.path.insert(0, os.path.join(ROOT, "tests"))
from qc_ode import quarter_car_response, sines  # noqa: E402

from cp_estimator.pipeline import PipelineConfig, process_crossing  # noqa: E402

FS_HZ = 2000.0
DURATION_S = 15.0
REPEATS = 20


def main():
    t = np.arange(int(DURATION_S * FS_HZ)) / FS_HZ
    ub, _ = sines(t, [5.659], 0.05, seed=1)
    ur, _ = sines(t, np.linspace(1.2, 18, 30), 0.004, seed=2)
    body, axle = quarter_car_response(t, ub + ur, x0=np.array([2e-3, 1e-4, 0.0, 0.0]))
    rng = np.random.default_rng(0)
    body = body + 9.81 + 0.02 * body.std() * rng.standard_normal(t.size)
    axle = axle + 9.81 + 0.02 * axle.std() * rng.standard_normal(t.size)
    out = {"n_samples": int(t.size), "duration_s": DURATION_S, "fs_hz": FS_HZ, "repeats": REPEATS}
    for name, cfg in (("default", PipelineConfig()),
                      ("no_discontinuity_removal", PipelineConfig(remove_discontinuities=False))):
        t0 = time.perf_counter()
        r = process_crossing(t, body, axle, 1.0, cfg)
        first = time.perf_counter() - t0
        times = []
        for _ in range(REPEATS):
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
    print(json.dumps(out))


if __name__ == "__main__":
    main()
