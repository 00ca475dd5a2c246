"""Years of monitoring under the weather (issue 23's trials; docs/weather.md).

Per simulated year k (its weather and road seeded by k, a start on a random day of the year):

* ``intact``: two years of crossings (the second shows the seasonal baseline once it spans a year);
* ``crack20`` / ``crack10``: one year, a 20 % / 10 % midspan crack from a random crossing after
  the first month (f1 −5.1 % / −2.4 %).

Each runs through the product's code path (`fleet_trials.run_trial`: bridge_pass's messages,
the product's cut, `fusion.monitor.BridgeMonitor` with the vehicle's thermometer). Its fused
states are then fed to the product's alarm book three ways (`alarm_runs`): temperature-normalised
(the monitor's own; checked equal), raw (``thermal.enable`` false: no compensation) and without
a temperature (the seasonal baseline). `measure` counts false alarms (raises on the intact
bridge, per 1000 crossings) and the crossings from the crack to the alarm.

    ros2 run cp_sim year --out year_out                 # one year of each case, the plots
    ros2 run cp_sim year --out year_out --years 20      # the trials table of docs/weather.md
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PER_DAY = 2
# the climate: seasonal ±12 °C around 10 °C, daily ±5 °C; the anomaly (fronts, cold and
# warm spells of a few days, σ 3 °C) and the phases stay the model's (cp_sim.model.weather)
CLIMATE = dict(mean_c=10.0, seasonal_amplitude_c=12.0, daily_amplitude_c=5.0)
CASES = {"intact": (0.0, 2), "crack20": (0.2, 1), "crack10": (0.1, 1)}    # crack depth, years
DETECT_WITHIN = {"crack20": 24, "crack10": 60}                           # the targets (crossings)
MODES = ("normalised", "raw", "no temperature")


@dataclass(frozen=True)
class YearPlan:
    """What year k draws: the first crossing's day of the year and the crack's crossing."""

    year: int
    start_day: float
    crack_index: dict

    @classmethod
    def of(cls, year: int) -> "YearPlan":
        rng = np.random.default_rng([int(year), 23])
        start = float(rng.integers(0, 365))
        n = 365 * PER_DAY
        first = 30 * PER_DAY        # the temperature model needs its first weeks of crossings
        crack = {case: int(rng.integers(first, n - within)) for case, within in DETECT_WITHIN.items()}
        return cls(int(year), start, crack)


def trial_config(case: str, plan: YearPlan, vehicle: str = "half_car"):
    from cp_sim.study.fleet_trials import FleetTrialConfig
    depth, years = CASES[case]
    n = 365 * PER_DAY * years
    n_baseline = plan.crack_index[case] if depth > 0 else n
    return FleetTrialConfig(vehicle=vehicle, n_baseline=n_baseline, n_after=n - n_baseline, crack_depth_frac=depth,
                            crossings_per_day=PER_DAY, start_day_of_year=plan.start_day, weather=dict(CLIMATE))


def run_case(job) -> dict:
    """One trial (case, year, out directory): its record written to OUT/trials/, returned."""
    case, year, out = job
    from cp_sim.study.fleet_trials import run_trial
    t0 = time.perf_counter()
    rec = run_trial(trial_config(case, YearPlan.of(year)), year)
    rec.update(case=case, year=year, wall_s=time.perf_counter() - t0)
    path = Path(out) / "trials" / f"{case}_year{year:02d}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec))
    tmp.replace(path)
    return rec


def alarm_runs(trial: dict, mode: str) -> list:
    """The trial's fused states through the product's thermal and alarm books, as the monitor
    runs them: per crossing dict(latched, raised, basis, covers, spans)."""
    from cp_estimator.fusion.alarm import AlarmBook
    from cp_estimator.fusion.fleet_fusion import FusionConfig
    from cp_estimator.fusion.thermal_baseline import ThermalBook, ThermalConfig
    from cp_sim.study.fleet_trials import FleetTrialConfig, trial_settings
    _, fc = trial_settings(FleetTrialConfig(**trial["config"]), FusionConfig())
    book = AlarmBook(min_change_pct=fc.min_change_pct, direction=fc.alarm_direction)
    thermal = ThermalBook(ThermalConfig(enable=mode != "raw"))
    rows = []
    for s, c in zip(trial["states"], trial["crossings"]):
        t_s = c["day"] * 86400.0
        temperature = None if mode == "no temperature" else c["temperature_c"]
        test, extra = thermal.observe("b1", s, temperature, book.alarm("b1").latched, fc, t_s)
        events = book.observe("b1", test, t_s)
        rows.append(dict(latched=book.alarm("b1").latched, raised=any(e["to"] == "raised" for e in events),
                         basis=extra["alarm_basis"], covers=extra["baseline_covers_temperature"],
                         spans=extra["baseline_spans_seasons"], day=c["day"], extra=extra))
    return rows


def measure(trial: dict) -> dict:
    """Per alarm mode: false alarms (raises before the crack or on the intact bridge) per 1000
    crossings and in all; for a crack, the crossings from it to the first latched state."""
    n_b = trial["config"]["n_baseline"]
    n = len(trial["states"])
    out = dict(case=trial["case"], year=trial["year"], start_day=trial["config"]["start_day_of_year"],
               n=n, n_baseline=n_b, crack_day=trial["crossings"][n_b]["day"] if n_b < n else None)
    for mode in MODES:
        rows = alarm_runs(trial, mode)
        before = rows[:n_b]
        m = dict(false_alarms=sum(r["raised"] for r in before), n_before=len(before),
                 alarm_crossings_before=sum(r["latched"] for r in before),
                 covered=sum(r["covers"] for r in rows) / n)
        spanned = [r for r in before if r["spans"]]
        m.update(false_alarms_spanned=sum(r["raised"] for r in spanned), n_spanned=len(spanned))
        if n_b < n:
            after = rows[n_b:]
            first = next((i for i, r in enumerate(after) if r["latched"]), None)
            m.update(latched_at_crack=bool(before and before[-1]["latched"]),
                     crossings_to_alarm=None if first is None else first + 1)
        out[mode] = m
    mon = [bool(s.get("alarm_latched")) for s in trial["states"]]
    out["replay_matches_monitor"] = mon == [r["latched"] for r in alarm_runs(trial, "normalised")]
    return out


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.0f} %)" if n else "—"


def table(results: list) -> str:
    """The markdown trials table over every year measured."""
    lines = ["| case | alarm basis | trials | false alarms raised (per 1000 crossings) | intact crossings in alarm | "
             "detected within the target | crossings to alarm (median, max) |", "|---|---|---|---|---|---|---|"]
    for case in CASES:
        rs = [r for r in results if r["case"] == case]
        if not rs:
            continue
        for mode in MODES:
            ms = [r[mode] for r in rs]
            fa = sum(m["false_alarms"] for m in ms)
            nb = sum(m["n_before"] for m in ms)
            fa_txt = f"{fa} ({1000.0 * fa / nb:.2f})" if nb else "—"
            if mode == "no temperature":
                fs, ns = sum(m["false_alarms_spanned"] for m in ms), sum(m["n_spanned"] for m in ms)
                fa_txt += f"; once the baseline spans a year: {fs} ({1000.0 * fs / ns:.2f})" if ns else ""
            det = dly = "—"
            if case in DETECT_WITHIN:
                within = DETECT_WITHIN[case]
                ok = [m for m in ms if not m["latched_at_crack"] and m["crossings_to_alarm"] is not None
                      and m["crossings_to_alarm"] <= within]
                det = f"{_pct(len(ok), len(ms))} within {within}"
                got = sorted(m["crossings_to_alarm"] for m in ms if m["crossings_to_alarm"] is not None)
                missed = len(ms) - len(got)
                dly = (f"{int(np.median(got))}, {got[-1]}" if got else "never") + (f"; {missed} never" if got and missed else "")
            inal = sum(m["alarm_crossings_before"] for m in ms)
            lines.append(f"| {case} | {mode} | {len(rs)} | {fa_txt} | {inal} ({100.0 * inal / nb:.1f} %) | {det} | {dly} |")
    return "\n".join(lines) + "\n"


def plots(trial: dict, out: Path) -> list:
    """The owner's two trend figures (commands/trend_plots.py) of a trial, dated in 2026."""
    from datetime import datetime, timezone
    from cp_estimator.commands.trend_plots import plot_trends
    t0 = datetime(2026, 1, 1, tzinfo=timezone.utc).timestamp()
    name = f"{trial['case']}_year{trial['year']:02d}"
    rows = alarm_runs(trial, "normalised")
    recs = [dict(bridge_id=name, t_exit=t0 + c["day"] * 86400.0, valid=bool(c["residual_valid"]),
                 f_cp_hz=c["f_residual_hz"] if c["f_residual_hz"] is not None else math.nan)
            for c in trial["crossings"]]
    states = [{**s, **r["extra"], "alarm": r["latched"], "temperature_c": c["temperature_c"]}
              for s, r, c in zip(trial["states"], rows, trial["crossings"])]
    out.mkdir(parents=True, exist_ok=True)
    return plot_trends(out, recs, states)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="ros2 run cp_sim year", description="Simulated years of monitoring under the weather: per year an intact bridge "
        "(two years), a 20 % and a 10 % midspan crack on a random day; the product's monitor with its "
        "temperature-normalised alarm, against the raw alarm and the alarm without a temperature. Writes "
        "OUT/trials/*.json, OUT/year_table.md, OUT/year_results.json and the owner's plots of year 1.",
        epilog="One year (the default) takes about 3 minutes on 2 cores; --years 20 about an hour.")
    ap.add_argument("--out", required=True, help="output directory (created)")
    ap.add_argument("--years", type=int, default=1, help="number of simulated years (default 1)")
    ap.add_argument("--first-year", type=int, default=1, help="seed of the first year (default 1)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--reuse", action="store_true", help="keep trials already in OUT/trials")
    a = ap.parse_args(argv)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or a.years < 1 or a.jobs < 1:
        ap.error(f"--cases {bad} not of {list(CASES)}" if bad else "--years and --jobs must be >= 1")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    years = range(a.first_year, a.first_year + a.years)
    jobs = [(c, y, str(out)) for y in years for c in cases]
    done, todo = [], []
    for job in jobs:
        p = out / "trials" / f"{job[0]}_year{job[1]:02d}.json"
        (done if a.reuse and p.exists() else todo).append(p if a.reuse and p.exists() else job)
    trials = [json.loads(p.read_text()) for p in done]
    t0 = time.perf_counter()
    print(f"year: {len(todo)} trials to run ({len(trials)} reused) on {a.jobs} processes", flush=True)
    import multiprocessing as mp
    with mp.get_context("spawn").Pool(a.jobs) as pool:
        for k, rec in enumerate(pool.imap_unordered(run_case, todo), 1):
            trials.append(rec)
            print(f"[{k}/{len(todo)}] {rec['case']} year {rec['year']}: {len(rec['states'])} crossings in "
                  f"{rec['wall_s']:.0f} s ({time.perf_counter() - t0:.0f} s so far)", flush=True)
    trials.sort(key=lambda r: (r["year"], list(CASES).index(r["case"])))
    results = [measure(t) for t in trials]
    (out / "year_results.json").write_text(json.dumps(results, indent=1))
    text = table(results)
    (out / "year_table.md").write_text(text)
    print(text)
    mismatch = [f"{r['case']} year {r['year']}" for r in results if not r["replay_matches_monitor"]]
    if mismatch:
        print(f"year: the alarm replay differs from the monitor's own on {mismatch}", file=sys.stderr)
    for t in trials:
        if t["year"] == a.first_year:
            for p in plots(t, out / "plots"):
                print(f"wrote {p}")
    return 1 if mismatch else 0


if __name__ == "__main__":
    sys.exit(main())
