#!/usr/bin/env python3
"""Benchmark the VBI solver; prints one JSON object (no assertions — see DESIGN.md).

Every figure is a median over repetitions (2 shared cores: single runs are noise), and the
slow figures are measured interleaved with their yardstick so a load change hits both.

(a) ``first_call`` (fresh process): ``import cp_sim.model.vbi`` (numpy, scipy, numba), the first
    ``simulate`` of the default crossing (numba's on-disk cache load + modal analysis +
    road/envelope + integration), then a second one of the same scenario;
(b) ``single``: one default crossing (2 m/s, class-A road, 0.8 m rigid disk, 10 modes,
    fs = 2 kHz, 30 001 steps) through ``simulate`` — ``cold``: the module caches (modal
    model, kinematics, disk envelope) cleared before each call, i.e. everything ``simulate``
    does for a scenario it has never seen; ``warm``: the same scenario again (caches hit);
    ``stages_cold_s``: where the cold call spends its time;
(c) ``dense_yardstick``: the independent plain dense coupled Newmark solver
    (``cp_sim.model.dense_reference.simulate_dense``: full FE DOFs, assemble + ``np.linalg.solve``
    every step). It is slow, so it runs a 3 001-step crossing of the same bridge, vehicle,
    road and wheel (10 m/s, no approach / run-out; its cost per step does not depend on the
    speed), all in; its steps/s × the default crossing's 30 001 steps = its time for the
    default crossing. ``ratio`` = that time / ``single.cold`` median (the issue's "N×");
(d) ``batch``: 100 crossings (speeds 1..10 m/s × crack depths 0..40 % at midspan and ¾ span,
    one road seed per crack case) through ``simulate_batch``, module caches cleared first;
    steps/s = total steps of all crossings / wall time; ``stages_s`` as in (b);
(e) the two-axle HalfCar (rank-2 Woodbury fold): one crossing (warm) and a batch of 20;
(f) set-up time (road + contact kinematics, caches cleared) of one default 2 m/s crossing
    and of 24 crossings at random speeds 2–10 m/s on one road, with the disk envelope
    tabulated once (default) and evaluated at every sample (``envelope_spacing_m=None``).

``loop_only`` separates the compiled time-stepping kernel (``vbi._integrate``).

Usage: python bench/bench_sim.py [--quick] [--src DIR]
  --quick   3 repetitions instead of 7 (batch of 100: 3 instead of 5); --src: measure the
            cp_sim package under DIR (another checkout's ros2_ws/src/cp_sim) with this script
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_SRC = os.path.join(ROOT, "ros2_ws", "src", "cp_sim")

FIRST_CALL = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
t0 = time.perf_counter()
from cp_sim.model import vbi
t1 = time.perf_counter()
vbi.simulate(vbi.Scenario())
t2 = time.perf_counter()
vbi.simulate(vbi.Scenario())
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_simulate_s": t2 - t1, "second_simulate_s": t3 - t2}))
"""


def _med(xs, nd=4):
    return round(statistics.median(xs), nd)


def _clear(vbi):
    for name in dir(vbi):
        f = getattr(vbi, name)
        if callable(getattr(f, "cache_clear", None)):
            f.cache_clear()


class _Stages:
    """Wall time spent inside some vbi functions while ``simulate_batch`` runs (the module
    attributes are wrapped, so nested calls count in both: ``prepare`` includes kinematics
    and modal analysis)."""

    NAMES = ("_modal", "kinematics", "_Prepared", "_integrate", "build_crossing")

    def __init__(self, vbi):
        self.vbi, self.t, self.orig = vbi, {}, {}

    def __enter__(self):
        for n in self.NAMES:
            if not hasattr(self.vbi, n):
                continue
            fn = self.orig[n] = getattr(self.vbi, n)
            self.t[n] = 0.0

            def inner(*a, _fn=fn, _n=n, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    self.t[_n] += time.perf_counter() - t0
            setattr(self.vbi, n, inner)
        return self

    def __exit__(self, *exc):
        for n, fn in self.orig.items():
            setattr(self.vbi, n, fn)

    def report(self, total):
        t = self.t
        out = {"modal_analysis": t.get("_modal"), "kinematics": t.get("kinematics"),
               "prepare_total": t.get("_Prepared"), "integrate": t.get("_integrate"),
               "build_crossing": t.get("build_crossing")}
        known = (t.get("_Prepared", 0.0) + t.get("_integrate", 0.0) + t.get("build_crossing", 0.0))
        out["other"] = total - known
        return {k: (None if v is None else round(v, 4)) for k, v in out.items()}


def _time_loop_only(vbi, scenarios):
    """Wall time of the integration kernel alone (precomputation excluded)."""
    with _Stages(vbi) as st:
        vbi.simulate_batch(scenarios)
    return st.t["_integrate"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--src", default=DEFAULT_SRC, help="cp_sim package directory to measure")
    args = ap.parse_args(argv)
    src = os.path.abspath(args.src)
    sys.path.insert(0, src)
    reps = 3 if args.quick else 7
    breps = 3 if args.quick else 5

    first = [json.loads(subprocess.run([sys.executable, "-c", FIRST_CALL, src], check=True,
                                       capture_output=True, text=True).stdout)
             for _ in range(3 if args.quick else 5)]

    import numpy as np
    from cp_sim.model import vbi
    from cp_sim.model.damage import Crack
    from cp_sim.model.dense_reference import simulate_dense
    from cp_sim.model.vehicle import HalfCar
    from cp_sim.model.wheel import Wheel

    sc = vbi.Scenario()
    dense_sc = vbi.Scenario(speed_mps=10.0, approach_m=0.0, runout_m=0.0)
    vbi.simulate(sc)  # warm-up: imports, numba cache load
    simulate_dense(dense_sc)
    cold, warm, dense_sps, stages = [], [], [], []
    for _ in range(reps):   # interleaved: the yardstick sees the same load
        _clear(vbi)
        with _Stages(vbi) as st:
            t0 = time.perf_counter()
            c = vbi.simulate(sc)
            dt = time.perf_counter() - t0
        cold.append(dt)
        stages.append(st.report(dt))
        t0 = time.perf_counter()
        vbi.simulate(sc)
        warm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        d = simulate_dense(dense_sc)
        dense_sps.append(d.t_s.size / (time.perf_counter() - t0))
    n_single = c.t_s.size
    loop_single = statistics.median(_time_loop_only(vbi, [sc]) for _ in range(reps))
    dense_med = statistics.median(dense_sps)
    dense_s_default = n_single / dense_med

    speeds = [1.0 + i for i in range(10)]
    cracks = [None] + [Crack(0.5, d) for d in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4)] + \
             [Crack(0.75, 0.2), Crack(0.75, 0.4)]
    batch = [vbi.Scenario(speed_mps=v, crack=cr, road=vbi.RoadParams(seed=j))
             for v in speeds for j, cr in enumerate(cracks)]
    tb, bstages = [], []
    for _ in range(breps):
        _clear(vbi)
        with _Stages(vbi) as st:
            t0 = time.perf_counter()
            res = vbi.simulate_batch(batch)
            dt = time.perf_counter() - t0
        tb.append(dt)
        bstages.append(st.report(dt))
    n_batch = sum(r.t_s.size for r in res)
    loop_batch = _time_loop_only(vbi, batch)
    t_batch = statistics.median(tb)

    hsc = vbi.Scenario(vehicle=HalfCar())
    vbi.simulate(hsc)
    th = []
    for _ in range(reps):
        t0 = time.perf_counter()
        hc = vbi.simulate(hsc)
        th.append(time.perf_counter() - t0)
    t_hsingle = statistics.median(th)
    loop_hsingle = _time_loop_only(vbi, [hsc])
    hbatch = [vbi.Scenario(speed_mps=v, crack=cr, vehicle=HalfCar(), road=vbi.RoadParams(seed=j))
              for v in speeds for j, cr in enumerate(cracks)][::5]
    _clear(vbi)
    t0 = time.perf_counter()
    hres = vbi.simulate_batch(hbatch)
    t_hbatch = time.perf_counter() - t0
    n_hbatch = sum(r.t_s.size for r in hres)
    loop_hbatch = _time_loop_only(vbi, hbatch)

    def setup_s(scenarios, n=3):
        best = []
        for _ in range(n):
            _clear(vbi)
            t0 = time.perf_counter()
            for s in scenarios:
                vbi.kinematics(s)
            best.append(time.perf_counter() - t0)
        return statistics.median(best)

    speeds24 = np.random.default_rng(1).uniform(2.0, 10.0, 24)
    setup = {}
    for label, wheel in (("tabulated", Wheel()), ("per_sample", Wheel(envelope_spacing_m=None))):
        setup[label] = {
            "default_2mps_s": round(setup_s([vbi.Scenario(wheel=wheel)]), 4),
            "24_random_speeds_s": round(setup_s([vbi.Scenario(wheel=wheel, speed_mps=float(v))
                                                 for v in speeds24]), 4)}

    def stage_medians(rows):
        return {k: (None if rows[0][k] is None else _med([r[k] for r in rows])) for k in rows[0]}

    out = {
        "src": src,
        "first_call": {k: _med([f[k] for f in first], 3) for k in first[0]},
        "single": {"n_steps": n_single, "reps": reps,
                   "cold_s": _med(cold), "warm_s": _med(warm),
                   "steps_per_s": round(n_single / statistics.median(cold)),
                   "warm_steps_per_s": round(n_single / statistics.median(warm)),
                   "loop_only_steps_per_s": round(n_single / loop_single),
                   "stages_cold_s": stage_medians(stages)},
        "dense_yardstick": {"solver": "cp_sim.model.dense_reference.simulate_dense",
                            "measured_on_steps": d.t_s.size, "steps_per_s": round(dense_med),
                            "default_crossing_s_scaled": round(dense_s_default, 3),
                            "ratio_dense_over_simulate_cold": round(dense_s_default / statistics.median(cold), 1),
                            "ratio_dense_over_simulate_warm": round(dense_s_default / statistics.median(warm), 1)},
        "batch": {"n_crossings": len(batch), "n_steps_total": n_batch, "reps": breps,
                  "wall_s": round(t_batch, 3), "steps_per_s": round(n_batch / t_batch),
                  "loop_only_steps_per_s": round(n_batch / loop_batch),
                  "stages_s": stage_medians(bstages)},
        "half_car_single": {"n_steps": hc.t_s.size, "wall_s": round(t_hsingle, 4),
                            "steps_per_s": round(hc.t_s.size / t_hsingle),
                            "loop_only_steps_per_s": round(hc.t_s.size / loop_hsingle)},
        "half_car_batch": {"n_crossings": len(hbatch), "n_steps_total": n_hbatch,
                           "wall_s": round(t_hbatch, 3), "steps_per_s": round(n_hbatch / t_hbatch),
                           "loop_only_steps_per_s": round(n_hbatch / loop_hbatch)},
        "setup_kinematics": setup,
        "cpu_count": os.cpu_count(),
        "load_avg": [round(x, 2) for x in os.getloadavg()],
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
