"""What an owner looks at: per bridge, the fused f1 over the calendar and against the air
temperature (matplotlib, Agg; called by `fleet.plot_trends`, so ``fleet --out`` writes both).

``trend_<bridge>.png``: f1 against the DATE (matplotlib dates from ``t_exit``, read as unix
seconds UTC: a vehicle with wall-clock stamps, or the simulator's ``stamp_origin:=wall`` or
``weather``; a stamp clock from zero gives dates from 1 Jan 1970),
each fused state a dot coloured by the air temperature it was measured at (the window's mean,
``temperature_window_c``, else the crossing's ``temperature_c``), the single crossings' f_cp in
grey, the expected band f1_expected ± 1.96 σ of the learned f1(T) (fusion/thermal_baseline.py),
the raw baseline, the latched alarm (red triangles) and the 95 % CI.

``trend_<bridge>_temperature.png``: f1 against temperature with the learned law (the last state's
f0 and slopes, knee at 0 °C) and the expected band of every state, the alarms in red.
"""
from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path

from cp_estimator.commands.fleet import _finite


def _date(t_s: float):
    return datetime.fromtimestamp(float(t_s), tz=timezone.utc)


def _temperature(s: dict):
    for key in ('temperature_window_c', 'temperature_c'):
        if _finite(s.get(key)):
            return float(s[key])
    return math.nan


def _law(s: dict, t):
    """The learned f1(T) of a state (its f0 and slopes), or None."""
    keys = ('thermal_f0_hz', 'thermal_slope_above_pct_per_c', 'thermal_slope_below_pct_per_c')
    if not all(_finite(s.get(k)) for k in keys):
        return None
    import numpy as np
    f0, a, b = (float(s[k]) for k in keys)
    t = np.asarray(t, dtype=float)
    return f0 * (1 + a / 100 * np.maximum(t, 0) + b / 100 * np.minimum(t, 0))


def plot_trends(out: Path, records: list, states: list) -> list:
    """Both figures for every bridge in ``records`` (crossing records; ``states``: the bridge
    state after each, or None); the paths written."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt
    import numpy as np

    from cp_estimator.commands.replay import _safe_name
    paths = []
    for bridge in sorted({r.get('bridge_id', '') for r in records}):
        rows = [(r, s) for r, s in zip(records, states) if r.get('bridge_id', '') == bridge
                and _finite(r.get('t_exit'))]
        fused = [(r, s) for r, s in rows if s is not None and _finite(s.get('f1_hz'))]
        single = [r for r, _ in rows if r.get('valid') and _finite(r.get('f_cp_hz'))]
        temps = [_temperature(s) for _, s in fused]
        known = [t for t in temps if math.isfinite(t)]
        norm = plt.Normalize(min(known, default=0.0), max(known, default=1.0) + 1e-9)
        cmap = plt.get_cmap('coolwarm')

        fig, ax = plt.subplots(figsize=(10, 4.6))
        if single:
            ax.plot([_date(r['t_exit']) for r in single], [r['f_cp_hz'] for r in single], '.', ms=3,
                    color='0.6', alpha=0.5, label='f_cp of a single crossing')
        if fused:
            d = [_date(r['t_exit']) for r, _ in fused]
            f1 = np.array([s['f1_hz'] for _, s in fused])
            lo = [s['f1_ci_low_hz'] if _finite(s.get('f1_ci_low_hz')) else s['f1_hz'] for _, s in fused]
            hi = [s['f1_ci_high_hz'] if _finite(s.get('f1_ci_high_hz')) else s['f1_hz'] for _, s in fused]
            ax.fill_between(d, lo, hi, color='C1', alpha=0.12, step='mid', label='95 % CI of the fused f1')
            exp = [(dd, s['f1_expected_hz'], s.get('sigma_expected_hz')) for dd, (_, s) in zip(d, fused)
                   if _finite(s.get('f1_expected_hz')) and _finite(s.get('sigma_expected_hz'))]
            if exp:
                de, fe, se = zip(*exp)
                fe, se = np.array(fe), np.array(se)
                ax.fill_between(de, fe - 1.96 * se, fe + 1.96 * se, color='C2', alpha=0.25, step='mid',
                                label='expected at that temperature (95 %)')
            sc = ax.scatter(d, f1, c=[t if math.isfinite(t) else np.nan for t in temps], cmap=cmap, norm=norm,
                            s=10, zorder=3, plotnonfinite=True, label='fused f1 (colour: air °C)')
            if known:
                fig.colorbar(sc, ax=ax, pad=0.01).set_label('air temperature (°C)')
            base = [s['baseline_f1_hz'] for _, s in fused if _finite(s.get('baseline_f1_hz'))]
            if base:
                ax.axhline(base[-1], color='k', ls='--', lw=0.8, label=f'raw baseline {base[-1]:.3f} Hz')
            alarms = [(dd, s['f1_hz']) for dd, (_, s) in zip(d, fused) if s.get('alarm')]
            if alarms:
                ax.plot(*zip(*alarms), 'rv', ms=5, label='alarm (latched)', zorder=4)
            # the axis follows f1 and its expected band: a lopsided bootstrap CI (a replicate
            # on another lobe) would otherwise squeeze the year into a strip
            span = [f1.min(), f1.max()] + ([float((fe - 1.96 * se).min()), float((fe + 1.96 * se).max())] if exp else [])
            pad = 0.15 * (max(span) - min(span)) + 0.005 * f1.mean()
            ax.set_ylim(min(span) - pad, max(span) + pad)
        if not single and not fused:
            ax.text(0.5, 0.5, 'no valid crossing', transform=ax.transAxes, ha='center')
        loc = mdates.AutoDateLocator()
        ax.xaxis.set_major_locator(loc)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
        basis = fused[-1][1].get('alarm_basis', 'raw') if fused else 'raw'
        paths.append(_finish(fig, ax, out / f'trend_{_safe_name(bridge)}.png', 'date (UTC, from t_exit)',
                             f'{bridge}: {len(rows)} crossings, alarm on the {basis} change'))

        fig, ax = plt.subplots(figsize=(6.5, 4.6))
        pts = [(t, s) for t, (_, s) in zip(temps, fused) if math.isfinite(t)]
        if pts:
            t = np.array([p for p, _ in pts])
            ax.scatter(t, [s['f1_hz'] for _, s in pts], s=8, color='C0', alpha=0.6, label='fused f1')
            band = sorted((p, s['f1_expected_hz'], s['sigma_expected_hz']) for p, s in pts
                          if _finite(s.get('f1_expected_hz')) and _finite(s.get('sigma_expected_hz')))
            if band:
                bt, bf, bs = (np.array(v) for v in zip(*band))
                ax.fill_between(bt, bf - 1.96 * bs, bf + 1.96 * bs, color='C2', alpha=0.2,
                                label='expected band (95 %, as each state saw it)')
            last = next((s for _, s in reversed(pts) if _law(s, 0.0) is not None), None)
            if last is not None:
                grid = np.linspace(min(t.min(), -5.0), max(t.max(), 25.0), 200)
                ax.plot(grid, _law(last, grid), 'C2-', lw=2,
                        label=(f"learned: {last['thermal_slope_above_pct_per_c']:+.2f} %/°C above 0, "
                               f"{last['thermal_slope_below_pct_per_c']:+.2f} below"))
                ax.axvline(0.0, color='0.5', lw=0.8, ls=':')
            alarms = [(p, s['f1_hz']) for p, s in pts if s.get('alarm')]
            if alarms:
                ax.plot(*zip(*alarms), 'rv', ms=4, label='alarm (latched)')
        else:
            ax.text(0.5, 0.5, 'no fused state with a temperature', transform=ax.transAxes, ha='center')
        paths.append(_finish(fig, ax, out / f'trend_{_safe_name(bridge)}_temperature.png',
                             'air temperature (°C)', f'{bridge}: f1 against temperature'))
    return paths


def _finish(fig, ax, path: Path, xlabel: str, title: str) -> str:
    """Labels, grid, legend; saved and closed; the path."""
    import matplotlib.pyplot as plt
    ax.set_xlabel(xlabel)
    ax.set_ylabel('first bridge frequency (Hz)')
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='best')
    fig.tight_layout()
    # tight_layout leaves a placeholder layout engine, for which savefig draws once more
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
