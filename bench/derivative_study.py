"""Measure derivative schemes vs cut-off on a signal with known derivatives.

Prints JSON: NRMSE of the first and second derivative vs the analytic truth,
for each scheme and cut-off, with 2 % white noise (mean of 3 seeds).
The table in cp_estimator/signal/derivatives.py comes from this script.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "ros2_ws", "src", "cp_estimator"))
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives  # noqa: E402

FS_HZ = 2000.0
T_S = 15.0
FREQS_HZ = np.array([1.3, 1.9, 3.1, 5.66, 7.4, 9.2, 11.35, 15.0])
NOISE_RATIO = 0.02


def truth(t):
    rng = np.random.default_rng(0)
    amp = rng.uniform(0.5, 1.5, FREQS_HZ.size)
    ph = rng.uniform(0, 2 * np.pi, FREQS_HZ.size)
    w = 2 * np.pi * FREQS_HZ
    arg = np.outer(t, w) + ph
    x = (np.sin(arg) * amp).sum(1)
    d1 = (np.cos(arg) * amp * w).sum(1)
    d2 = (-np.sin(arg) * amp * w**2).sum(1)
    return x, d1, d2


def nrmse(a, b, trim=0):
    s = slice(trim, a.size - trim if trim else None)
    return float(np.sqrt(np.mean((a[s] - b[s]) ** 2)) / np.sqrt(np.mean(b[s] ** 2)))


def main():
    t = np.arange(int(T_S * FS_HZ)) / FS_HZ
    x, d1, d2 = truth(t)
    trim = int(0.5 * FS_HZ)
    out = {}
    for method in ("butter", "spectral", "savgol"):
        for fc in (15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 60.0):
            cfg = DerivativeConfig(cutoff_hz=fc, method=method)
            e1 = e2 = e2i = 0.0
            for seed in range(3):
                rng = np.random.default_rng(100 + seed)
                xn = x + 9.81 + NOISE_RATIO * np.std(x) * rng.standard_normal(x.size)
                _, g1, g2 = band_limited_derivatives(xn, FS_HZ, cfg)
                e1 += nrmse(g1, d1) / 3
                e2 += nrmse(g2, d2) / 3
                e2i += nrmse(g2, d2, trim) / 3
            out[f"{method}@{fc:g}"] = {"d1": round(e1, 4), "d2": round(e2, 4), "d2_interior": round(e2i, 4)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
