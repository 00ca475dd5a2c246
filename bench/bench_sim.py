#!/usr/bin/env python3
"""Benchmark the VBI solver; prints one JSON object (no assertions — see DESIGN.md).

(a) one default crossing: 2 m/s, class-A road, 0.8 m rigid disk, 10 modes, fs = 2 kHz;
(b) a batch of 100 crossings (speeds 1..10 m/s × crack depths 0..40 % at midspan and ¾
    span) through ``simulate_batch``; steps/s = total time steps of all crossings / wall time;
(c) the same two figures for the two-axle HalfCar (rank-2 Woodbury fold), batch of 20;
(d) set-up time (road + contact kinematics, caches cleared) of one default 2 m/s crossing
    and of 24 crossings at random speeds 2–10 m/s on one road, with the disk envelope
    tabulated once (default) and evaluated at every sample (``envelope_spacing_m=None``).

Both figures include everything ``simulate`` does (road, contact kinematics, modal
analysis, integration, output signals); ``loop_only`` separates the time-stepping loop.

Usage: python bench/bench_sim.py [--quick]
"""
import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", "cp_sim"))

from cp_sim import vbi  # noqa: E402
from cp_sim.damage import Crack  # noqa: E402
from cp_sim.vehicle import HalfCar  # noqa: E402
from cp_sim.wheel import Wheel  # noqa: E402


def _setup_s(scenarios, reps=3):
    """Best-of-reps wall time of the contact kinematics of all scenarios, caches cleared."""
    best = float("inf")
    for _ in range(reps):
        vbi._kinematics.cache_clear()
        vbi._envelope.cache_clear()
        t0 = time.perf_counter()
        for sc in scenarios:
            vbi.kinematics(sc)
        best = min(best, time.perf_counter() - t0)
    return best


def _time_loop_only(scenarios):
    """Wall time of the integration loop alone (precomputation excluded)."""
    t_total = 0.0
    orig = vbi._integrate

    def wrap(fn):
        def inner(*a, **k):
            nonlocal t_total
            t0 = time.perf_counter()
            fn(*a, **k)
            t_total += time.perf_counter() - t0
        return inner

    vbi._integrate = wrap(orig)
    try:
        vbi.simulate_batch(scenarios)
    finally:
        vbi._integrate = orig
    return t_total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="batch of 20 crossings instead of 100")
    args = ap.parse_args(argv)

    sc = vbi.Scenario()
    vbi.simulate(sc)  # warm-up: imports, modal cache
    reps = 3
    t0 = time.perf_counter()
    for _ in range(reps):
        c = vbi.simulate(sc)
    t_single = (time.perf_counter() - t0) / reps
    loop_single = _time_loop_only([sc])
    n_single = c.t_s.size

    speeds = [1.0 + i for i in range(10)]
    cracks = [None] + [Crack(0.5, d) for d in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4)] + \
             [Crack(0.75, 0.2), Crack(0.75, 0.4)]
    batch = [vbi.Scenario(speed_mps=v, crack=cr, road=vbi.RoadParams(seed=j))
             for v in speeds for j, cr in enumerate(cracks)]
    if args.quick:
        batch = batch[::5]
    t0 = time.perf_counter()
    res = vbi.simulate_batch(batch)
    t_batch = time.perf_counter() - t0
    n_batch = sum(r.t_s.size for r in res)
    loop_batch = _time_loop_only(batch)

    hsc = vbi.Scenario(vehicle=HalfCar())
    vbi.simulate(hsc)
    t0 = time.perf_counter()
    for _ in range(reps):
        hc = vbi.simulate(hsc)
    t_hsingle = (time.perf_counter() - t0) / reps
    loop_hsingle = _time_loop_only([hsc])
    hbatch = [vbi.Scenario(speed_mps=v, crack=cr, vehicle=HalfCar(), road=vbi.RoadParams(seed=j))
              for v in speeds for j, cr in enumerate(cracks)][::5]
    t0 = time.perf_counter()
    hres = vbi.simulate_batch(hbatch)
    t_hbatch = time.perf_counter() - t0
    n_hbatch = sum(r.t_s.size for r in hres)
    loop_hbatch = _time_loop_only(hbatch)

    import numpy as np
    speeds24 = np.random.default_rng(1).uniform(2.0, 10.0, 24)
    setup = {}
    for label, wheel in (("tabulated", Wheel()), ("per_sample", Wheel(envelope_spacing_m=None))):
        setup[label] = {
            "default_2mps_s": round(_setup_s([vbi.Scenario(wheel=wheel)]), 4),
            "24_random_speeds_s": round(_setup_s([vbi.Scenario(wheel=wheel, speed_mps=float(v))
                                                  for v in speeds24]), 4)}

    out = {
        "single": {"n_steps": n_single, "wall_s": round(t_single, 4),
                   "steps_per_s": round(n_single / t_single),
                   "loop_only_steps_per_s": round(n_single / loop_single),
                   "target_steps_per_s": 50000},
        "batch": {"n_crossings": len(batch), "n_steps_total": n_batch, "wall_s": round(t_batch, 3),
                  "steps_per_s": round(n_batch / t_batch),
                  "loop_only_steps_per_s": round(n_batch / loop_batch),
                  "target_steps_per_s": 200000},
        "half_car_single": {"n_steps": hc.t_s.size, "wall_s": round(t_hsingle, 4),
                            "steps_per_s": round(hc.t_s.size / t_hsingle),
                            "loop_only_steps_per_s": round(hc.t_s.size / loop_hsingle)},
        "half_car_batch": {"n_crossings": len(hbatch), "n_steps_total": n_hbatch,
                           "wall_s": round(t_hbatch, 3), "steps_per_s": round(n_hbatch / t_hbatch),
                           "loop_only_steps_per_s": round(n_hbatch / loop_hbatch)},
        "setup_kinematics": setup,
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
