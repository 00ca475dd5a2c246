"""CEILING of the fused f1 on the trials of bench_vehicle_trials.py (cp_sim.study.fused_ceiling):
the product's pooling and validity rules on perfect evidence (simulator truth: the noise-free
bridge share under each tyre, true τ, true forces). JSON lines, one per (case, road), or
--table to print the Markdown summary.

    python bench/bench_fused_ceiling.py --cases highway --seeds 0-19 > ceiling.jsonl
    python bench/bench_fused_ceiling.py --cases highway --seeds 0-19 --known span >> ceiling.jsonl
    python bench/bench_fused_ceiling.py --table ceiling.jsonl
"""
import argparse
import dataclasses
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))

from bench_fleet import seeds_arg  # noqa: E402
from bench_vehicle_trials import CASES, TOLERANCE_PCT, config  # noqa: E402
from cp_sim.study.fused_ceiling import fused_ceiling  # noqa: E402


def table(rows) -> str:
    out = ["| case | registry | roads | CEILING valid | CEILING within tolerance | errors % (median, worst) | refused as |",
           "|---|---|---|---|---|---|---|"]
    groups = {}
    for r in rows:
        groups.setdefault((r["case"], r["known"]), []).append(r)
    for (case, known), rs in groups.items():
        tol = TOLERANCE_PCT.get(case, 1.0)
        errs = sorted((r["err_pct"] for r in rs if r["valid"]), key=abs)
        within = sum(1 for r in rs if r["valid"] and abs(r["err_pct"]) <= tol)
        med = f"{sorted(errs)[len(errs) // 2]:+.2f}, {errs[-1]:+.2f}" if errs else "—"
        why = sorted({r["reason"].split(":")[0] + (": " + r["reason"].split(":")[1] if ":" in r["reason"] else "")
                      for r in rs if not r["valid"]})
        out.append(f"| {case} (tol {tol:g} %) | {known} | {len(rs)} | {sum(r['valid'] for r in rs)}/{len(rs)} | "
                   f"{within}/{len(rs)} | {med} | {'; '.join(why) or '—'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="highway", help=f"comma-separated, of {CASES}")
    ap.add_argument("--seeds", type=seeds_arg, default=[0, 1, 2])
    ap.add_argument("--known", default="", choices=("", "table1", "span"),
                    help="what the registry knows of the bridge (default: the case's own)")
    ap.add_argument("--table", nargs="+", metavar="JSONL", help="print the Markdown table of these results")
    a = ap.parse_args(argv)
    if a.table:
        print(table([json.loads(line) for p in a.table for line in open(p) if line.strip()]))
        return 0
    for case in a.cases.split(","):
        if case not in CASES:
            ap.error(f"--cases: {case!r} not one of {CASES}")
        for seed in a.seeds:
            cfg, _ = config(case, seed)
            if a.known:
                cfg = dataclasses.replace(cfg, known=a.known)
            t0 = time.time()
            r = fused_ceiling(cfg, seed)
            print(json.dumps(dict(case=case, known=cfg.known, seed=seed, **r, wall_s=round(time.time() - t0, 1))),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
