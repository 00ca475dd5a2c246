"""Figures of the fleet trials (RESULTS.md, fleet section), from `bench/bench_fleet.py --records`.

    python -m cp_sim.study.fleet_figures --out docs/figures qc_crack.json hc_crack.json

Each input is one bench_fleet JSON (one vehicle type and setting, with its per-trial records).
Writes, per input label, and one comparison over all of them:

* fleet_f1_vs_crossings.png — fused f1 error against the FE truth of the moment (%) over the
  crossing number: median and 5–95 % of the trials, and the median 95 % CI half-width;
* fleet_timelines.png — share of trials whose fused f1 is valid and within 1 %, and share in
  alarm, per crossing (the crack, if any, after the baseline);
* fleet_single_crossing.png — one crossing's success (valid and within 2 %) per speed for the
  estimator's per-crossing evidence next to the ceiling (the noise-free true bridge acceleration
  under the tyre, the product's dominant-peak rule).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


def _label(data: dict) -> str:
    cfg = data["config"]
    who = "two-axle" if cfg["vehicle"] == "half_car" else "quarter car"
    extra = []
    if cfg.get("wander_std_m"):
        extra.append(f"wander {cfg['wander_std_m']:g} m")
    if cfg.get("position_error_std_m"):
        extra.append(f"position error {cfg['position_error_std_m']:g} m")
    if cfg.get("crack_depth_frac"):
        extra.append(f"{cfg['crack_depth_frac'] * 100:.0f} % crack after {cfg['n_baseline']}")
    return who + (" (" + ", ".join(extra) + ")" if extra else "")


def _num(v):
    return float(v) if isinstance(v, (int, float)) and v is not None else math.nan


def _series(trial: dict):
    """Per crossing: (error %, CI half-width %, valid, alarm) of the fused state."""
    err, half, valid, alarm = [], [], [], []
    for s in trial["states"]:
        truth = s["f_true_hz"]
        f = _num(s.get("f1_hz"))
        ok = bool(s.get("valid")) and math.isfinite(f)
        err.append(100.0 * (f / truth - 1.0) if ok else math.nan)
        lo, hi = _num(s.get("f1_ci_low_hz")), _num(s.get("f1_ci_high_hz"))
        half.append(50.0 * (hi - lo) / truth if ok and math.isfinite(lo) and math.isfinite(hi) else math.nan)
        valid.append(ok)
        alarm.append(bool(s.get("alarm")))
    return np.array(err), np.array(half), np.array(valid), np.array(alarm)


def _save(fig, path: str) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    # tight_layout leaves a placeholder layout engine, for which savefig draws once more
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def make_figures(inputs: list[dict], out_dir: str) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    written = []
    colors = ["C1", "C0", "C2", "C3"]

    fig, axes = plt.subplots(len(inputs), 1, figsize=(9, 3.4 * len(inputs)), squeeze=False, sharex=True)
    for ax, data, color in zip(axes[:, 0], inputs, colors):
        rows = [_series(t) for t in data["trials"]]
        n = min(len(r[0]) for r in rows)
        err = np.array([r[0][:n] for r in rows])
        half = np.array([r[1][:n] for r in rows])
        k = np.arange(1, n + 1)
        with np.errstate(all="ignore"):
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(err, axis=0)
                lo, hi = np.nanpercentile(err, 5, axis=0), np.nanpercentile(err, 95, axis=0)
                hw = np.nanmedian(half, axis=0)
        ax.fill_between(k, lo, hi, color=color, alpha=0.25, label="5–95 % of the trials")
        ax.plot(k, med, "-", color=color, lw=2, label="median error of the fused f1")
        ax.plot(k, hw, ":", color="k", lw=1.2, label="median 95 % CI half-width")
        ax.plot(k, -hw, ":", color="k", lw=1.2)
        ax.axhspan(-1, 1, color="0.85", zorder=0, label="±1 %")
        cfg = data["config"]
        if cfg.get("crack_depth_frac"):
            ax.axvline(cfg["n_baseline"] + 0.5, color="r", ls="--", lw=1, label="crack (truth changes)")
        ax.set_ylim(-8, 8)
        ax.set_ylabel("fused f1 − FE f1 (%)")
        ax.set_title(f"{_label(data)}: {len(rows)} roads", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left", ncol=2)
    axes[-1, 0].set_xlabel("crossings of the bridge (random speeds 2–10 m/s, class-A road, 2 % noise)")
    written.append(_save(fig, os.path.join(out_dir, "fleet_f1_vs_crossings.png")))

    fig, ax = plt.subplots(figsize=(9, 4))
    for data, color in zip(inputs, colors):
        rows = [_series(t) for t in data["trials"]]
        n = min(len(r[0]) for r in rows)
        k = np.arange(1, n + 1)
        within = np.mean([(r[2][:n] & (np.abs(np.nan_to_num(r[0][:n], nan=99.0)) < 1.0)) for r in rows], axis=0)
        alarm = np.mean([r[3][:n] for r in rows], axis=0)
        ax.plot(k, within, "-", color=color, lw=2, label=f"valid and within 1 %: {_label(data)}")
        ax.plot(k, alarm, "--", color=color, lw=1.5, label=f"in alarm: {_label(data)}")
        if data["config"].get("crack_depth_frac"):
            ax.axvline(data["config"]["n_baseline"] + 0.5, color="r", ls=":", lw=1)
    ax.set_xlabel("crossings of the bridge")
    ax.set_ylabel("share of trials")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("Success and alarm timelines (a crack after the baseline: the truth moves −5.1 %)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center right")
    written.append(_save(fig, os.path.join(out_dir, "fleet_timelines.png")))

    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / (2 * len(inputs))
    for j, (data, color) in enumerate(zip(inputs, colors)):
        per = data["single_crossing_per_speed"]
        x = np.arange(len(per))
        ax.bar(x + (2 * j) * width - 0.4 + width / 2, [p["residual_success"] for p in per], width,
               color=color, label=f"estimator, one crossing: {_label(data)}")
        ax.bar(x + (2 * j + 1) * width - 0.4 + width / 2, [p["ceiling_success"] for p in per], width,
               color=color, alpha=0.35, hatch="//", label=f"ceiling (true bridge acc.): {_label(data)}")
        ax.set_xticks(x, [p["speed_bin"] for p in per])
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("single crossing valid and within 2 %")
    ax.set_title("One crossing on the class-A road: the road-free evidence vs the spectral-peak ceiling", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    written.append(_save(fig, os.path.join(out_dir, "fleet_single_crossing.png")))
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cp_sim.study.fleet_figures", description=__doc__.split("\n\n")[0])
    parser.add_argument("inputs", nargs="+", metavar="JSON", help="bench/bench_fleet.py --records outputs")
    parser.add_argument("--out", required=True, metavar="DIR", help="where the PNGs go")
    args = parser.parse_args(argv)
    inputs = []
    for path in args.inputs:
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, ValueError) as exc:
            print(f"fleet_figures: error: {path}: {exc}", file=sys.stderr)
            return 2
        if not data.get("trials"):
            print(f"fleet_figures: error: {path}: no per-trial records (run bench_fleet.py with --records)",
                  file=sys.stderr)
            return 2
        inputs.append(data)
    for path in make_figures(inputs, args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
