"""Start-up cost of the product's entry modules and the per-crossing analysis time.

Prints JSON:
  import_s        median over fresh interpreters of the time to import each entry
                  module (the console scripts' modules and the pipeline), and
                  process_s, the wall time of that whole fresh process
                  (interpreter + site + import);
  first_crossing_s  fresh process: import cp_estimator.commands.replay, then one
                  process_crossing on 15 s at 2 kHz: what a replay pays before its
                  first report, lazy imports included;
  heavy           which of scipy / matplotlib / yaml / rosbags / rclpy / numba each
                  import leaves loaded;
  dominant        the largest direct imports of cp_estimator.commands.replay
                  (``python -X importtime``, cumulative µs);
  process_crossing  bench_pipeline.run() in a fresh process: medians and per stage.
  entry_s         (the built workspace only) how a user starts a replay, ``--help`` so that
                  no bag is read: the console script itself and ``ros2 run cp_estimator
                  replay``, against ``import cp_estimator.commands.replay``; the differences are the
                  script's entry-point lookup (``importlib.metadata``) and the ``ros2``
                  launcher (its own interpreter, then exec).

``--ref REV`` measures the same for the cp_estimator / cp_msgs_py / cp_sim sources
of git revision REV, interleaved with the worktree run by run, so load on a shared
machine hits both alike; compare medians and ratios, not absolute numbers.

    python bench/bench_startup.py --repeats 7 --ref HEAD~3
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
PACKAGES = ("cp_estimator", "cp_msgs_py", "cp_sim")
MODULES = ("cp_estimator.commands.replay", "cp_estimator.nodes.estimator", "cp_estimator.nodes.recorder",
           "cp_estimator.crossing.pipeline", "cp_sim.bridge_pass.node")
HEAVY = ("scipy", "matplotlib", "yaml", "rosbags", "rclpy", "numba")

_IMPORT_PROBE = """
import json, sys, time
t0 = time.perf_counter()
import {mod}
dt = time.perf_counter() - t0
top = {{m.split('.')[0] for m in sys.modules}}
print(json.dumps({{"s": dt, "heavy": sorted(h for h in {heavy!r} if h in top)}}))
"""

_FIRST_CROSSING_PROBE = """
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, {bench!r})
import cp_estimator.commands.replay  # what the replay entry point imports
from cp_estimator.crossing.pipeline import process_crossing
t1 = time.perf_counter()
import bench_pipeline
t, body, axle = bench_pipeline.make_crossing()
t2 = time.perf_counter()
process_crossing(t, body, axle, 1.0)
t3 = time.perf_counter()
print(json.dumps({{"import_s": t1 - t0, "first_call_s": t3 - t2, "total_s": (t1 - t0) + (t3 - t2)}}))
"""

_PIPELINE_PROBE = """
import json, sys
sys.path.insert(0, {bench!r})
import bench_pipeline
print(json.dumps(bench_pipeline.run({repeats})))
"""


def _env(src_root: str) -> dict:
    env = dict(os.environ)
    paths = [os.path.join(src_root, "ros2_ws", "src", p) for p in PACKAGES]
    env["PYTHONPATH"] = os.pathsep.join(paths + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["CP_BENCH_NO_SRC_PATH"] = "1"
    return env


def _run_json(code: str, env: dict) -> tuple[dict, float]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"probe failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def _dominant(env: dict, mod: str = "cp_estimator.commands.replay", top: int = 8) -> list:
    """Largest direct children of ``mod`` (and of the interpreter start) by cumulative µs."""
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {mod}"], env=env,
                         capture_output=True, text=True)
    rows = []
    for line in out.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, name = line.split("|", 2)
        try:
            cum_us = int(cum.strip())
        except ValueError:
            continue
        depth = (len(name) - len(name.lstrip(" "))) // 2
        if depth == 1:  # children of the top-level import
            rows.append((cum_us, name.strip()))
    rows.sort(reverse=True)
    return [{"module": n, "cumulative_ms": round(c / 1e3, 1)} for c, n in rows[:top]]


def _entry_points(repeats: int) -> dict | None:
    """Median wall (s) of fresh processes started as a user starts the replay (module doc),
    in the sourced workspace; None where there is no ``ros2`` or no installed script."""
    import shutil
    ros2 = shutil.which("ros2")
    if not ros2:
        return None
    # the package's prefix as ros2 itself resolves it (our launcher or ros2cli)
    found = subprocess.run([ros2, "pkg", "prefix", "cp_estimator"], capture_output=True, text=True)
    script = os.path.join(found.stdout.strip(), "lib", "cp_estimator", "replay")
    if found.returncode != 0 or not os.access(script, os.X_OK):
        return None
    commands = {"(python -c pass)": [sys.executable, "-c", "pass"],
                "import cp_estimator.commands.replay": [sys.executable, "-c", "import cp_estimator.commands.replay"],
                "console script --help": [script, "--help"],
                "ros2 run cp_estimator replay --help": [ros2, "run", "cp_estimator", "replay", "--help"]}
    walls = {k: [] for k in commands}
    for _ in range(repeats):
        for name, cmd in commands.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            walls[name].append(time.perf_counter() - t0)
    med = {k: round(float(np.median(v)), 4) for k, v in walls.items()}
    med["entry_point_lookup_and_argparse"] = round(
        med["console script --help"] - med["import cp_estimator.commands.replay"], 4)
    med["ros2_launcher"] = round(med["ros2 run cp_estimator replay --help"] - med["console script --help"], 4)
    return med


def _extract(rev: str, dest: str) -> str:
    paths = [f"ros2_ws/src/{p}" for p in PACKAGES]
    archive = subprocess.run(["git", "-C", ROOT, "archive", rev, *paths], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", dest], input=archive.stdout, check=True)
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="fresh processes per module (median)")
    ap.add_argument("--pipeline-repeats", type=int, default=20, help="process_crossing calls per process")
    ap.add_argument("--pipeline-rounds", type=int, default=3, help="fresh bench_pipeline processes per tree")
    ap.add_argument("--ref", default=None, help="git revision to compare against (its sources)")
    args = ap.parse_args(argv)
    bench_dir = os.path.join(ROOT, "bench")

    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        trees = {"worktree": ROOT}
        if args.ref:
            trees[args.ref] = _extract(args.ref, tmp)
        envs = {k: _env(v) for k, v in trees.items()}
        raw = {k: {m: {"s": [], "wall": [], "heavy": None} for m in ("(python -c pass)",) + MODULES}
               for k in trees}
        first = {k: [] for k in trees}
        order = list(envs.items())
        for r in range(args.repeats):  # interleaved: run r of every tree and module back to back,
            for k, env in (order if r % 2 == 0 else order[::-1]):  # trees in turn first
                _, wall = _run_json("print('{}')", env)
                raw[k]["(python -c pass)"]["wall"].append(wall)
                for mod in MODULES:
                    res, wall = _run_json(_IMPORT_PROBE.format(mod=mod, heavy=HEAVY), env)
                    raw[k][mod]["s"].append(res["s"])
                    raw[k][mod]["wall"].append(wall)
                    raw[k][mod]["heavy"] = res["heavy"]
                first[k].append(_run_json(_FIRST_CROSSING_PROBE.format(bench=bench_dir), env)[0])
        pipe = {k: [] for k in trees}
        for r in range(args.pipeline_rounds):
            for k, env in (order if r % 2 == 0 else order[::-1]):
                pipe[k].append(_run_json(_PIPELINE_PROBE.format(bench=bench_dir, repeats=args.pipeline_repeats),
                                         env)[0])
        dominant = {k: _dominant(env) for k, env in envs.items()}

    def med(v):
        return round(float(np.median(v)), 4) if len(v) else None

    out = {"python": sys.version.split()[0], "repeats": args.repeats, "trees": {}}
    for k in trees:
        tree = {"import_s": {}, "process_s": {}, "heavy": {}}
        for mod, r in raw[k].items():
            if r["s"]:
                tree["import_s"][mod] = med(r["s"])
                tree["heavy"][mod] = r["heavy"]
            tree["process_s"][mod] = med(r["wall"])
        tree["first_crossing_s"] = {key: med([f[key] for f in first[k]]) for key in first[k][0]}
        runs = pipe[k]
        tree["process_crossing"] = {
            name: {"median_s": med([r[name]["median_s"] for r in runs]),
                   "first_call_s": med([r[name]["first_call_s"] for r in runs]),
                   "f_cp_hz": runs[0][name]["f_cp_hz"], "valid": runs[0][name]["valid"]}
            for name in ("default", "no_discontinuity_removal")
        }
        tree["process_crossing"]["default_new_length_each_call_median_s"] = med(
            [r["default_new_length_each_call"]["median_s"] for r in runs if "default_new_length_each_call" in r])
        tree["process_crossing"]["stages_ms"] = {
            s: med([r["stages_ms"][s] for r in runs]) for s in runs[0]["stages_ms"]
        }
        tree["dominant_imports_of_replay"] = dominant[k]
        out["trees"][k] = tree
    if args.ref:
        a, b = out["trees"][args.ref], out["trees"]["worktree"]
        out["ratio_ref_over_worktree"] = {
            "import_s": {m: round(a["import_s"][m] / b["import_s"][m], 2) for m in MODULES},
            "process_s": {m: round(a["process_s"][m] / b["process_s"][m], 2) for m in MODULES},
            "first_crossing_total": round(a["first_crossing_s"]["total_s"] / b["first_crossing_s"]["total_s"], 2),
            "process_crossing_default": round(a["process_crossing"]["default"]["median_s"]
                                              / b["process_crossing"]["default"]["median_s"], 2),
            "process_crossing_no_discontinuity_removal": round(
                a["process_crossing"]["no_discontinuity_removal"]["median_s"]
                / b["process_crossing"]["no_discontinuity_removal"]["median_s"], 2),
        }
    out["entry_s"] = _entry_points(args.repeats)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
