"""The table of docs/weather.md from the year trials of bench/weather/run_year.py.

Each trial's fused states (the fusion's raw test after every crossing) are fed to the
product's alarm book twice: on the raw test, and on the temperature-normalised one
(fusion.thermal_baseline.ThermalBook in front of it, as fusion/monitor.py does); counted:

* alarm days: days with the latched alarm on after any of that day's crossings;
* on the crack year (crack from crossing n_baseline): alarm states (crossings latched) before
  the crack, the share of crossings latched after it, the days from the crack to the first
  raise after it (a raise before the crack and never lowered: 'latched before').

    python bench/weather/measure.py /tmp/thermal_year/*.json > table.md
"""
import json
import math
import sys
from collections import defaultdict

from cp_estimator.fusion.alarm import AlarmBook
from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.fusion.thermal_baseline import ThermalBook, ThermalConfig


def replay(trial, normalised: bool, thermal=ThermalConfig()):
    fc = FusionConfig()
    book, thermal_book = AlarmBook(), ThermalBook(thermal)
    out = []
    for s, c in zip(trial["states"], trial["crossings"]):
        fused = {k: v for k, v in s.items()}
        alarm = book.alarm("b1")
        test, extra = thermal_book.observe("b1", fused, c["temperature_c"], alarm.latched, fc)
        events = book.observe("b1", test if normalised else fused, c["day"])
        out.append(dict(day=c["day"], latched=book.alarm("b1").latched, raised=any(e["to"] == "raised" for e in events),
                        basis=extra["alarm_basis"], covers=extra["baseline_covers_temperature"],
                        change=extra["change_normalised_pct"], state={**fused, **extra, "alarm": book.alarm("b1").latched},
                        crossing=c))
    return out


def counts(trial, normalised):
    rows = replay(trial, normalised)
    n_b = trial["config"]["n_baseline"]
    crack = trial["config"]["crack_depth_frac"] > 0
    days = defaultdict(bool)
    for r in rows:
        days[int(r["day"])] |= r["latched"]
    res = dict(alarm_days=sum(days.values()), n_days=len(days),
               covered=sum(r["covers"] for r in rows) / len(rows))
    if crack:
        before, after = rows[:n_b], rows[n_b:]
        res["states_before"] = sum(r["latched"] for r in before)
        res["share_after"] = sum(r["latched"] for r in after) / max(len(after), 1)
        first = next((r["day"] for r in after if r["raised"]), None)
        res["days_to_alarm"] = ("latched before" if after and after[0]["latched"] and first is None
                                else (None if first is None else first - after[0]["day"]))
    return res


def plots(trial, out):
    """The owner's trend figures (commands/trend_plots.py) of a trial, dated from 1 January 2026."""
    from datetime import datetime, timezone
    from pathlib import Path
    from cp_estimator.commands.trend_plots import plot_trends
    t0 = datetime(2026, 1, 1, tzinfo=timezone.utc).timestamp()
    rows = replay(trial, True)
    name = f"road{trial['road_seed']}_" + ("crack" if trial["config"]["crack_depth_frac"] > 0 else "intact")
    recs = [dict(bridge_id=name, t_exit=t0 + r["day"] * 86400, valid=bool(r["crossing"]["residual_valid"]),
                 f_cp_hz=r["crossing"]["f_residual_hz"] or math.nan) for r in rows]
    Path(out).mkdir(parents=True, exist_ok=True)
    return plot_trends(Path(out), recs, [r["state"] for r in rows])


def main(paths):
    if paths and paths[0] == "--plots":
        for p in paths[2:]:
            print(plots(json.load(open(p)), paths[1]))
        return
    trials = [json.load(open(p)) for p in paths]
    print("| trial | basis | alarm days (of 365) | alarm states before the crack | crossings in alarm after it | days to alarm |")
    print("|---|---|---|---|---|---|")
    for p, t in zip(paths, trials):
        name = f"road {t['road_seed']}, " + (f"{100 * t['config']['crack_depth_frac']:.0f} % crack from day {t['config']['n_baseline'] // 2}"
                                         if t["config"]["crack_depth_frac"] > 0 else "intact")
        for basis, norm in (("raw", False), ("normalised", True)):
            r = counts(t, norm)
            crack = "states_before" in r
            dta = r.get("days_to_alarm")
            dta = "—" if not crack else ("never" if dta is None else (dta if isinstance(dta, str) else f"{dta:.1f}"))
            share = f"{100 * r['share_after']:.0f} %" if crack else "—"
            print(f"| {name} | {basis} | {r['alarm_days'] if not crack else '—'} | "
                  f"{r['states_before'] if crack else '—'} | {share} | {dta} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
