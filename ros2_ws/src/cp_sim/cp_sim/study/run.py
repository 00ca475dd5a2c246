"""``ros2 run cp_sim study`` — the seed paper's parametric study, in-process (no ROS).

Grid (defaults = the paper): speeds 1–10 m/s × crack depth 0–40 % (5 % steps) at midspan
and ¾ span × road realisations (seeds), class A road with Gd(n0) = 32e-6 m³, 800 mm rigid
disk, 2 % noise, 2 % damping. Every crossing goes through the product's own estimator
(``cp_estimator.crossing.pipeline.process_crossing``, unchanged defaults) and through the
road-reference method of ``cp_estimator.fusion.multi_crossing`` (one 0.5 m/s survey pass per road
realisation). Writes DIR/results.json and the figures (PNG).

Work is split into batches of crossings at one speed and seed-major (the crossings of a
road seed share its contact kinematics) spread over ``--jobs`` processes; the survey passes
are tasks of their own, each batch is queued as soon as its seeds' references are in, and
the main process draws the paper figures (dedicated crossings) while the workers run.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence

import numpy as np

from cp_sim.study.config import YAML_KEYS, StudyConfig
from cp_sim.study.scenarios import RUNOUT_M, noise_seed_for, scenario

PROG = "study"
REFERENCE_WINDOW_M = 3.0      # survey pass processed over [−3, L + 3] m: filter ends off the bridge
REFERENCE_GRID_M = 1e-3       # ĥ'' kept on a 1 mm grid (road content ≤ 6 cycles/m)
MAX_STEPS_PER_BATCH = 600_000  # bounds the state history held per batch (~36 floats per step)

_DESCRIPTION = """\
Run the seed paper's parametric study of the contact-point (CP) response in-process:
every (speed, crack location, crack depth, road seed) crossing is simulated with the VBI
model (cp_sim.model.vbi), processed with the product's estimator (cp_estimator.crossing.pipeline, default
settings = the paper's processing) and with the road-reference method
(cp_estimator.fusion.multi_crossing: CP minus v^2 h''(x) learned from a slow survey pass).
Writes OUT/results.json (one record per crossing + summaries per speed and per damage case)
and the figures as PNG (paper Figs 4-7, 10, 11, 13-16 and the method comparison).
Flags override the --config YAML (keys: %s).
""" % ", ".join(sorted(YAML_KEYS))

_EPILOG = """\
examples:
  study --out /tmp/study                       # the default grid (~13 s on 2 idle cores)
  study --out /tmp/s --speeds 1,7 --depths 0,0.2,0.4 --locations 0.5 --seeds 0
  study --out /tmp/s --config $(ros2 pkg prefix cp_sim)/share/cp_sim/config/study.yaml
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # "argument --x: --x 'v': ..." (our type errors already name the flag) -> "--x 'v': ..."
        head, sep, rest = message.partition(": ")
        if sep and head.startswith("argument ") and rest.startswith(head[len("argument "):].split("/")[0]):
            message = rest
        sys.stderr.write(f"{PROG}: error: {message} (see {PROG} --help)\n")
        raise SystemExit(2)


class _UsageError(ValueError):
    pass


def _list_of(flag, cast, what):
    """argparse type: a comma-separated list of `what` (numbers / integers) for `flag`."""
    def parse(text):
        try:
            vals = tuple(cast(s) for s in text.split(",") if s.strip() != "")
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: must be a comma-separated list of {what}s")
        if not vals:
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: needs at least one {what}")
        return vals
    return parse


def _floats(flag):
    return _list_of(flag, float, "number")


def _ints(flag):
    return _list_of(flag, int, "integer")


def _build_parser() -> argparse.ArgumentParser:
    d = StudyConfig()
    p = _Parser(prog=PROG, description=_DESCRIPTION, epilog=_EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--config", metavar="YAML", help="study settings file (yaml.safe_load); flags override it")
    p.add_argument("--speeds", type=_floats("--speeds"), metavar="LIST",
                   help="vehicle speeds in m/s, each in [0.1, 40] (default 1,2,...,10)")
    p.add_argument("--depths", type=_floats("--depths"), metavar="LIST",
                   help="crack depths as fractions of the section depth, each in [0, 0.9] "
                        "(default 0,0.05,...,0.4; 0 = intact)")
    p.add_argument("--locations", type=_floats("--locations"), metavar="LIST",
                   help="crack locations as fractions of the span, each in [0.05, 0.95] (default 0.5,0.75)")
    p.add_argument("--seeds", type=_ints("--seeds"), metavar="LIST",
                   help="road-profile seeds, one realisation each (default 0,1,2)")
    p.add_argument("--jobs", type=int, metavar="N", help="worker processes, 0 = all cores (default 0)")
    p.add_argument("--noise", type=float, metavar="RATIO",
                   help=f"measurement noise std / signal rms, in [0, 1] (default {d.noise_ratio})")
    p.add_argument("--gd-n0", type=float, metavar="M3",
                   help=f"road roughness Gd(n0) in m^3, 0 = smooth (default {d.gd_n0_m3:g}: ISO class A as the paper)")
    p.add_argument("--wheel", metavar="MODEL", help=f"tyre-road contact: point, patch or disk (default {d.wheel_model})")
    p.add_argument("--wheel-diameter", type=float, metavar="M", help=f"rigid-disk diameter in m (default {d.wheel_diameter_m})")
    p.add_argument("--damping", type=float, metavar="RATIO", help=f"bridge damping ratio (default {d.damping_ratio})")
    p.add_argument("--reference-speed", type=float, metavar="MPS",
                   help=f"speed of the survey pass of the road-reference method (default {d.reference_speed_mps})")
    p.add_argument("--tolerance", type=float, metavar="FRAC",
                   help=f"success = |f - f1_true| / f1_true below this (default {d.success_tolerance})")
    p.add_argument("--no-figures", action="store_true", help="write results.json only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


_FLAG_TO_KEY = {"speeds": "speeds_mps", "depths": "depths", "locations": "locations", "seeds": "seeds",
                "jobs": "jobs", "noise": "noise_ratio", "gd_n0": "gd_n0_m3", "wheel": "wheel_model",
                "wheel_diameter": "wheel_diameter_m", "damping": "damping_ratio",
                "reference_speed": "reference_speed_mps", "tolerance": "success_tolerance"}


def _load_yaml(path: str) -> dict:
    import yaml
    try:
        with open(path, "r", encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise _UsageError(f"--config {path}: cannot read ({exc.strerror})")
    except yaml.YAMLError as exc:
        raise _UsageError(f"--config {path}: not valid YAML ({str(exc).splitlines()[0]})")
    if data is None:
        return {}
    if isinstance(data, dict) and "study" in data and isinstance(data["study"], dict):
        data = data["study"]
    if not isinstance(data, dict):
        raise _UsageError(f"--config {path}: must be a mapping of study settings")
    unknown = sorted(set(data) - YAML_KEYS)
    if unknown:
        raise _UsageError(f"--config {path}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(YAML_KEYS))}")
    out = {}
    for k, v in data.items():
        if k in ("speeds_mps", "depths", "locations"):
            vals = v if isinstance(v, (list, tuple)) else [v]
            try:
                out[k] = tuple(float(x) for x in vals)
            except (TypeError, ValueError):
                raise _UsageError(f"--config {path}: {k} must be a list of numbers, got {v!r}")
        elif k == "seeds":
            vals = v if isinstance(v, (list, tuple)) else [v]
            if not all(isinstance(x, int) and not isinstance(x, bool) for x in vals):
                raise _UsageError(f"--config {path}: seeds must be a list of integers, got {v!r}")
            out[k] = tuple(vals)
        elif k == "jobs":
            if not isinstance(v, int) or isinstance(v, bool):
                raise _UsageError(f"--config {path}: jobs must be an integer, got {v!r}")
            out[k] = v
        elif k == "figures":
            if not isinstance(v, bool):
                raise _UsageError(f"--config {path}: figures must be true or false, got {v!r}")
            out[k] = v
        elif k == "wheel_model":
            out[k] = str(v)
        else:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                raise _UsageError(f"--config {path}: {k} must be a number, got {v!r}")
            out[k] = float(v)
    return out


def config_from_args(args) -> StudyConfig:
    kw = _load_yaml(args.config) if args.config else {}
    for flag, key in _FLAG_TO_KEY.items():
        v = getattr(args, flag)
        if v is not None:
            kw[key] = v
    if args.no_figures:
        kw["figures"] = False
    return StudyConfig(**kw)


# ---------------------------------------------------------------------------
# Simulation + estimation of one batch (runs in the workers)
# ---------------------------------------------------------------------------

def _num(x) -> Optional[float]:
    x = float(x)
    return round(x, 6) if math.isfinite(x) else None


def _reference_job(args):
    """Survey pass at the reference speed on road ``seed`` (intact bridge): ĥ''(x)."""
    cfg, seed = args
    from cp_estimator.fusion.multi_crossing import RoadReference, road_reference
    from cp_estimator.crossing.pipeline import process_crossing
    from cp_sim.model.vbi import simulate
    c = simulate(scenario(cfg, cfg.reference_speed_mps, None, 0.0, seed, noise_seed_for(seed, 0.0, 10**6),
                          runout_m=REFERENCE_WINDOW_M + 1.0))
    L = c.scenario.bridge.length_m
    m = (c.x_m >= -REFERENCE_WINDOW_M) & (c.x_m <= L + REFERENCE_WINDOW_M)
    est = process_crossing(c.t_s[m], c.body_acc_meas_mps2[m], c.axle_acc_meas_mps2[m], c.speed_mps)
    ref = road_reference(c.x_m[m], est.cp_acc_mps2, c.speed_mps, min_bridge_frequency_hz=4.0)
    k = max(1, int(round(REFERENCE_GRID_M / (ref.x_m[1] - ref.x_m[0]))))
    ref = RoadReference(ref.x_m[::k].copy(), ref.curvature_per_m[::k].copy(), ref.speed_mps,
                        ref.spatial_pass_cycles_per_m, ref.spatial_stop_cycles_per_m)
    return seed, ref


def _low_passed_profile(c, cache: Optional[dict]):
    """low_pass of the true road input on the bridge. It is the same for every damage case of
    a road seed at one speed, so a batch filters it once: ``cache`` maps seed -> (input,
    output), reused only when the input is equal (bit for bit)."""
    from cp_estimator.signal.derivatives import low_pass
    x = c.profile_acc_mps2[c.on_bridge]
    if cache is None:
        return low_pass(x, c.fs_hz)
    key = (c.scenario.road.seed if c.scenario.road is not None else None, c.fs_hz)
    hit = cache.get(key)
    if hit is not None and np.array_equal(hit[0], x):
        return hit[1]
    out = low_pass(x, c.fs_hz)
    cache[key] = (x, out)
    return out


def analyse_crossing(c, reference, cfg: StudyConfig, profile_cache: Optional[dict] = None) -> dict:
    """All estimates of one simulated crossing (only the on-bridge samples are used);
    ``profile_cache`` (a dict per batch) shares the filtered road input between cases."""
    from cp_estimator.signal.derivatives import DerivativeConfig, low_pass
    from cp_estimator.fusion.multi_crossing import (RoadSubtractionConfig, band_of, identify_with_reference,
                                             speed_aware_spectrum)
    from cp_estimator.crossing.pipeline import process_crossing
    from cp_estimator.signal.spectrum import amplitude_spectrum, identify_frequency
    m = c.on_bridge
    v, fs = c.speed_mps, c.fs_hz
    est = process_crossing(c.t_s[m], c.body_acc_meas_mps2[m], c.axle_acc_meas_mps2[m], v)
    rsc = RoadSubtractionConfig()
    # every spectrum below is of a signal low-passed by the pipeline's default filter (the CP,
    # the ceilings' low_pass): its lines come from every D-th sample (spectrum.decimation_step)
    limit = DerivativeConfig().band_limit()
    nan = float("nan")
    band = band_cp = None
    out = dict(f_method_hz=nan, method_valid=False, method_candidate_hz=nan,
               f_cp_speed_aware_hz=nan, cp_speed_aware_valid=False,
               f_ceiling_bridge_truth_hz=nan, ceiling_bridge_truth_valid=False,
               f_ceiling_road_removed_hz=nan, ceiling_road_removed_valid=False,
               rms_residual_mps2=nan)
    prof = _low_passed_profile(c, profile_cache)
    bridge = c.bridge_acc_at_contact_mps2[m]
    if est.cp_acc_mps2.size:
        cp = est.cp_acc_mps2
        # control for pooling: the CP itself (no road subtraction) in the method's band
        # band_of reads the band plus 2 lines: a spectrum to fs/n (≥ 8 lines) past its top
        # is enough, and cheaper than the full grid (same values)
        band_cp = band_of(amplitude_spectrum(cp, fs, rsc.spectrum, max_hz=rsc.spectrum.band_high_hz + fs / cp.size,
                                             band_limit=limit), rsc.spectrum)
        if reference is not None:
            em, resid, spec = identify_with_reference(c.x_m[m], cp, v, fs, reference, rsc, limit)
            band = band_of(spec, rsc.spectrum)
            out.update(f_method_hz=em.frequency_hz, method_valid=em.valid, method_candidate_hz=em.candidate_hz,
                       rms_residual_mps2=float(np.std(resid)))
        sa = speed_aware_spectrum(v)
        if sa is not None:
            e2, _ = identify_frequency(cp, fs, sa, limit)
            out.update(f_cp_speed_aware_hz=e2.frequency_hz, cp_speed_aware_valid=e2.valid)
        # Ceilings (use simulator truth, not available in the field): the true bridge
        # acceleration under the tyre, and the measured CP minus the true road share.
        e3, _ = identify_frequency(low_pass(bridge, fs), fs, rsc.spectrum, limit)
        e4, _ = identify_frequency(cp - prof, fs, rsc.spectrum, limit)
        out.update(f_ceiling_bridge_truth_hz=e3.frequency_hz, ceiling_bridge_truth_valid=e3.valid,
                   f_ceiling_road_removed_hz=e4.frequency_hz, ceiling_road_removed_valid=e4.valid)
    sc = c.scenario
    rec = dict(
        speed_mps=float(v),
        damage_location=None if sc.crack is None else float(sc.crack.location_frac),
        damage_depth=0.0 if sc.crack is None else float(sc.crack.depth_frac),
        seed=int(sc.road.seed) if sc.road is not None else None,
        noise_seed=int(sc.noise_seed),
        f1_true_hz=float(c.frequencies_hz[0]),
        f_cp_hz=est.f_cp_hz, f_axle_hz=est.f_axle_hz, f_body_hz=est.f_body_hz,
        cp_valid=bool(est.valid), axle_valid=bool(est.axle.valid) if est.axle else False,
        body_valid=bool(est.body.valid) if est.body else False,
        cp_candidate_hz=est.cp.candidate_hz if est.cp else nan,
        axle_candidate_hz=est.axle.candidate_hz if est.axle else nan,
        cp_prominence=est.cp.prominence if est.cp else nan,
        cp_reason=est.reason,
        discontinuities_replaced=int(est.discontinuities_replaced),
        rms_profile_acc_mps2=float(np.std(prof)),
        rms_bridge_acc_mps2=float(np.std(bridge)),
        rms_cp_mps2=float(np.std(est.cp_acc_mps2)) if est.cp_acc_mps2.size else nan,
        road_band_top_hz=float(v * 2.83),
        **out,
    )
    rec = {k: (_num(x) if isinstance(x, float) else x) for k, x in rec.items()}
    # kept for pooling in the main process, not written to results.json
    for key, b in (("_band", band), ("_band_cp", band_cp)):
        if b is not None:
            rec[key] = (b[0].astype(np.float32), b[1].astype(np.float32))
    rec["_resolution_hz"] = float(fs / int(m.sum()))
    rec["_n_samples"] = int(m.sum())
    return rec


def _batch_job(args):
    cfg, speed, items, refs = args
    from cp_sim.model.vbi import simulate_batch
    scs = [scenario(cfg, speed, loc, depth, seed, noise_seed_for(seed, speed, ci)) for ci, loc, depth, seed in items]
    crossings = simulate_batch(scs)
    recs = []
    profile_cache: dict = {}
    for c, (ci, loc, depth, seed) in zip(crossings, items):
        r = analyse_crossing(c, refs.get(seed), cfg, profile_cache)
        if loc is None:
            r["damage_location"] = None
        recs.append(r)
    return recs


def plan_batches(cfg: StudyConfig):
    """[(speed, [(case_index, location, depth, seed), ...])], balanced for the workers."""
    from cp_sim.model.vbi import Scenario
    cases = cfg.damage_cases()
    items = [(ci, loc, d, s) for s in cfg.seeds for ci, (loc, d) in enumerate(cases)]  # seed-major: shared kinematics
    steps = {v: Scenario(speed_mps=v, runout_m=RUNOUT_M).n_steps for v in cfg.speeds_mps}
    total = sum(steps[v] for v in cfg.speeds_mps) * len(items)
    target = max(1, min(MAX_STEPS_PER_BATCH, total // (4 * cfg.n_jobs)))
    batches = []
    for v in sorted(cfg.speeds_mps):
        size = max(1, min(len(items), target // steps[v]))
        for i in range(0, len(items), size):
            batches.append((v, items[i:i + size], steps[v] * len(items[i:i + size])))
    batches.sort(key=lambda b: -b[2])     # longest first: better load balance
    return [(v, it) for v, it, _ in batches]


# ---------------------------------------------------------------------------
# Summaries
# ---------------------------------------------------------------------------

ESTIMATORS = {
    "axle": ("f_axle_hz", "axle_valid"),
    "cp": ("f_cp_hz", "cp_valid"),
    "cp_speed_aware": ("f_cp_speed_aware_hz", "cp_speed_aware_valid"),
    "method": ("f_method_hz", "method_valid"),
    "ceiling_road_removed": ("f_ceiling_road_removed_hz", "ceiling_road_removed_valid"),
    "ceiling_bridge_truth": ("f_ceiling_bridge_truth_hz", "ceiling_bridge_truth_valid"),
}


def _stats(recs: List[dict], tol: float) -> dict:
    out = {"n_crossings": len(recs)}
    for name, (fk, vk) in ESTIMATORS.items():
        errs = [100.0 * (r[fk] - r["f1_true_hz"]) / r["f1_true_hz"] for r in recs if r[vk] and r[fk] is not None]
        n_ok = sum(abs(e) < 100.0 * tol for e in errs)
        out[name] = {
            "n_valid": len(errs),
            "valid_rate": _num(len(errs) / len(recs)) if recs else None,
            "success_rate": _num(n_ok / len(recs)) if recs else None,
            "mean_error_pct": _num(np.mean(errs)) if errs else None,
            "mean_abs_error_pct": _num(np.mean(np.abs(errs))) if errs else None,
        }
    return out


def summarise(records: List[dict], cfg: StudyConfig) -> dict:
    tol = cfg.success_tolerance
    per_speed = []
    for v in sorted({r["speed_mps"] for r in records}):
        rs = [r for r in records if r["speed_mps"] == v]
        ratio = [r["rms_profile_acc_mps2"] / r["rms_bridge_acc_mps2"] for r in rs if r["rms_bridge_acc_mps2"]]
        per_speed.append({"speed_mps": v, "road_band_top_hz": round(v * 2.83, 3),
                          "median_rms_profile_acc_mps2": _num(np.median([r["rms_profile_acc_mps2"] for r in rs])),
                          "median_rms_bridge_acc_mps2": _num(np.median([r["rms_bridge_acc_mps2"] for r in rs])),
                          "median_profile_to_bridge_rms": _num(np.median(ratio)) if ratio else None,
                          **_stats(rs, tol)})
    per_case = []
    keys = sorted({(r["damage_location"] if r["damage_location"] is not None else -1.0, r["damage_depth"]) for r in records})
    for loc, d in keys:
        rs = [r for r in records if (r["damage_location"] if r["damage_location"] is not None else -1.0) == loc
              and r["damage_depth"] == d]
        f1 = rs[0]["f1_true_hz"]
        per_case.append({"damage_location": None if loc < 0 else loc, "damage_depth": d, "f1_true_hz": f1,
                         **_stats(rs, tol)})
    return {"success_tolerance": tol, "per_speed": per_speed, "per_damage_case": per_case,
            "overall": _stats(records, tol)}


# ---------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------

class _Progress:
    def __init__(self, total: int, enabled: bool, label: str):
        self.total, self.done, self.enabled, self.label = total, 0, enabled, label
        self.t0 = time.monotonic()
        self._draw()

    def step(self, n: int = 1):
        self.done += n
        self._draw()

    def _draw(self):
        if not self.enabled:
            return
        w = 30
        f = self.done / self.total if self.total else 1.0
        bar = "#" * int(round(w * f)) + "-" * (w - int(round(w * f)))
        sys.stderr.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {time.monotonic() - self.t0:5.1f} s")
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run_study(cfg: StudyConfig, progress: bool = True, while_pool_runs=None) -> dict:
    """Simulate and estimate the whole grid; returns {'records', 'summary', ...}.

    With worker processes the main process would only wait, so it runs
    ``while_pool_runs()`` meanwhile (the study passes the paper figures, which need no grid
    result); its return value is ``result['while_pool_runs']``. Each survey pass is its own
    task, queued first; a batch is queued as soon as the survey passes of its road seeds are
    in (from the pool's result thread), so no worker waits for the slowest survey pass."""
    refs_jobs = [(cfg, s) for s in cfg.seeds]
    batches = plan_batches(cfg)
    n_jobs = cfg.n_jobs
    pb = _Progress(len(refs_jobs) + len(batches), progress, "study")
    records: List[dict] = []
    side = None
    if n_jobs == 1:
        refs = {}
        for a in refs_jobs:
            s, r = _reference_job(a)
            refs[s] = r
            pb.step()
        for v, items in batches:
            records.extend(_batch_job((cfg, v, items, refs)))
            pb.step()
        side = while_pool_runs() if while_pool_runs is not None else None
    else:
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
        refs: Dict[int, object] = {}
        waiting = list(batches)
        n_left = [len(batches)]
        done = threading.Event()
        failure: List[BaseException] = []

        def fail(exc):
            failure.append(exc)
            done.set()

        def on_batch(recs):  # pool result thread: one callback at a time
            records.extend(recs)
            pb.step()
            n_left[0] -= 1
            if n_left[0] == 0:
                done.set()

        def on_ref(res):
            s, r = res
            refs[s] = r
            pb.step()
            still = []
            for v, items in waiting:
                seeds = {it[3] for it in items}
                if seeds <= refs.keys():
                    pool.apply_async(_batch_job, ((cfg, v, items, {k: refs[k] for k in seeds}),),
                                     callback=on_batch, error_callback=fail)
                else:
                    still.append((v, items))
            waiting[:] = still

        with ctx.Pool(min(n_jobs, len(refs_jobs) + len(batches))) as pool:
            for a in refs_jobs:
                pool.apply_async(_reference_job, (a,), callback=on_ref, error_callback=fail)
            if not batches:
                done.set()
            try:
                side = while_pool_runs() if while_pool_runs is not None else None
            finally:
                done.wait()
        if failure:
            raise failure[0]
    pb.close()
    records.sort(key=lambda r: (r["speed_mps"], -1 if r["damage_location"] is None else r["damage_location"],
                                r["damage_depth"], r["seed"] if r["seed"] is not None else -1))
    pooled = pool_passes(records, cfg, "_band")
    pooled_cp = pool_passes(records, cfg, "_band_cp")
    for r in records:
        for k in ("_band", "_band_cp", "_resolution_hz", "_n_samples"):
            r.pop(k, None)
    summary = summarise(records, cfg)
    summary["method_pooled"] = pooled_summary(pooled)
    summary["cp_pooled_control"] = pooled_summary(pooled_cp)
    return {"records": records, "summary": summary, "references": refs, "pooled": pooled,
            "while_pool_runs": side}


def _case_key(r):
    return (-1.0 if r["damage_location"] is None else r["damage_location"], r["damage_depth"])


SPEED_GROUPS_MPS = ((1.0, 3.0), (4.0, 6.0), (7.0, 10.0))


def pool_passes(records: List[dict], cfg: StudyConfig, band_key: str = "_band") -> dict:
    """Method with several passes pooled (``multi_crossing.pooled_estimate``): per damage case
    over (a) the road seeds at one speed (repeated passes, each with its own survey reference),
    (b) the seeds and the speeds of a speed group, (c) everything."""
    from cp_estimator.fusion.multi_crossing import pooled_estimate
    tol = cfg.success_tolerance

    def one(rs):
        rs = [r for r in rs if band_key in r]
        if not rs:
            return None
        e = pooled_estimate([(r[band_key][0].astype(float), r[band_key][1].astype(float)) for r in rs],
                            max(r["_resolution_hz"] for r in rs), min(r["_n_samples"] for r in rs))
        f1 = rs[0]["f1_true_hz"]
        ok = bool(e.valid and abs(e.frequency_hz - f1) / f1 < tol)
        return {"damage_location": rs[0]["damage_location"], "damage_depth": rs[0]["damage_depth"],
                "f1_true_hz": f1, "f_method_pooled_hz": _num(e.frequency_hz), "valid": bool(e.valid),
                "candidate_hz": _num(e.candidate_hz), "prominence": _num(e.prominence),
                "peak_to_median": _num(e.peak_to_median), "success": ok, "n_passes": len(rs)}

    def grouped(select):
        groups: Dict[tuple, List[dict]] = {}
        for r in records:
            g = select(r)
            if g is not None:
                groups.setdefault((g,) + _case_key(r), []).append(r)
        out = []
        for k in sorted(groups):
            p = one(groups[k])
            if p is not None:
                out.append({"group": k[0], **p})
        return out

    def speed_group(r):
        for lo, hi in SPEED_GROUPS_MPS:
            if lo <= r["speed_mps"] <= hi:
                return f"{lo:g}-{hi:g} m/s"
        return None

    return {"per_speed": grouped(lambda r: r["speed_mps"]),
            "per_speed_group": grouped(speed_group),
            "all_speeds": grouped(lambda r: "all")}


def _pooled_rows(items: List[dict]) -> List[dict]:
    rows = []
    for g in sorted({p["group"] for p in items}, key=lambda x: (isinstance(x, str), x)):
        ps = [p for p in items if p["group"] == g]
        errs = [100 * (p["f_method_pooled_hz"] - p["f1_true_hz"]) / p["f1_true_hz"] for p in ps if p["valid"]]
        rows.append({"group": g, "n_cases": len(ps), "passes_per_case": ps[0]["n_passes"],
                     "success_rate": _num(np.mean([p["success"] for p in ps])),
                     "valid_rate": _num(np.mean([p["valid"] for p in ps])),
                     "mean_abs_error_pct": _num(np.mean(np.abs(errs))) if errs else None})
    return rows


def pooled_summary(pooled: dict) -> dict:
    return {k: {"summary": _pooled_rows(v), "cases": v} for k, v in pooled.items()}


def _config_json(cfg: StudyConfig) -> dict:
    d = dataclasses.asdict(cfg)
    d["jobs_used"] = cfg.n_jobs
    d["road"] = {"standard": "ISO 8608", "gd_n0_m3": cfg.gd_n0_m3, "n0_cycles_per_m": 0.1, "waviness": 2.0,
                 "n_min_cycles_per_m": 0.011, "n_max_cycles_per_m": 2.83,
                 "note": "class A as the paper states it (32e-6 m^3 = ISO upper bound of class A)"}
    d["pipeline"] = "cp_estimator.crossing.pipeline.PipelineConfig() defaults (Eq. 5, 30 Hz band limit, 1-20 Hz search)"
    d["method"] = ("cp_estimator.fusion.multi_crossing: road-reference subtraction, survey pass at "
                   f"{cfg.reference_speed_mps} m/s per road seed, spatial low-pass 5/6 cycles/m, search 3-12 Hz")
    return d


def main(argv: Optional[Sequence[str]] = None) -> int:
    t_start = time.monotonic()
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        cfg = config_from_args(args)
    except (ValueError, TypeError) as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    out_dir = args.out
    try:
        os.makedirs(out_dir, exist_ok=True)
        probe = os.path.join(out_dir, ".write_test")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as exc:
        sys.stderr.write(f"{PROG}: error: --out {out_dir}: cannot write there ({exc.strerror})\n")
        return 2
    show = not args.quiet

    def paper_figures():
        # the dedicated crossings and Figs 4-13 need no grid result: drawn while the
        # workers run the grid (the main process would only wait)
        from cp_sim.study import figures as study_figures
        return study_figures.paper_part(cfg, out_dir)

    res = run_study(cfg, progress=show, while_pool_runs=paper_figures if cfg.figures else None)
    figures: List[str] = []
    if cfg.figures:
        from cp_sim.study import figures as study_figures
        figures = study_figures.make_all(cfg, res["records"], res["summary"], res["references"], out_dir,
                                         progress=show, pooled=res["pooled"], paper=res["while_pool_runs"],
                                         helper_process=cfg.n_jobs > 1)
    wall = time.monotonic() - t_start
    doc = {
        "description": "CP drive-by parametric study (seed paper Figs 14-16) + road-reference method",
        "config": _config_json(cfg),
        "n_crossings": len(res["records"]),
        "wall_time_s": round(wall, 2),
        "summary": res["summary"],
        "figures": figures,
        "records": res["records"],
        "fields": {
            "f_*_hz": "identified frequency, null when the estimate is not valid",
            "f_ceiling_*": "simulator-truth ceilings (not available in the field): the true bridge acceleration "
                           "under the tyre, and the measured CP minus the true road share, same band as the method",
            "success": f"valid and |f - f1_true| / f1_true < {cfg.success_tolerance}",
        },
    }
    path = os.path.join(out_dir, "results.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    sys.stdout.write(f"{PROG}: wrote {path} ({len(res['records'])} crossings) and {len(figures)} figures "
                     f"in {wall:.1f} s wall time\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
