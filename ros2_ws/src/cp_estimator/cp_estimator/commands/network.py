"""The fleet's network table: one row per bridge, ranked by concern (``fleet --out DIR``:
network.csv and network.txt; the text table also ends every fleet run).

    network_rows(records, final_states, spans) -> rows (ranked)
    network_csv(rows) / network_text(rows)    -> the two renderings

Columns: rank, bridge, span_m with where it came from (``span_source``: 'bridges.file',
'gnss registry', 'bridges.lengths_m', or 'default' = the 15 m the fusion assumes for a bridge
it has no length of), crossings seen (records of the bridge, valid or not) and used (the
fusion's n_used), f1 with its 95 % CI (Hz, 3 decimals), change against the baseline (%, 2
decimals), z (the signed change over its uncertainty, ``z_change`` with the sign of the
change), alarm, last seen (the newest crossing's t_exit).

Rank (most concern first): bridges in alarm, then bridges with an estimate by signed z
ascending (the most negative change relative to its uncertainty first: damage lowers f1;
an estimate before the baseline is frozen has no z and follows those that have one), then
bridges with no estimate (seen, or in the bridge registry and never crossed). Ties: bridge id.

t_exit is seconds on the stamp clock (cp_msgs_py.report: ``t_exit float ... s (stamp
clock)``): seconds since the epoch for recorded bags (ROS time; the simulated archives of
bench/bench_fleet_archive.py too), seconds of simulated time for a simulator run on its own
clock. ``last_seen`` is an ISO 8601 UTC date-time when t_exit is at least 1e9 s (2001-09-09),
else ``t=<s> s`` (a clock that does not start at the epoch).
"""
from __future__ import annotations

import csv
import io
import math
from datetime import datetime, timezone

COLUMNS = ('rank', 'bridge', 'span_m', 'span_source', 'crossings', 'used', 'f1_hz',
           'f1_ci_low_hz', 'f1_ci_high_hz', 'change_pct', 'z', 'alarm', 'last_seen')
EPOCH_CLOCK_MIN_S = 1e9     # a stamp clock this far from 0 is the epoch's, not a sim clock's
DEFAULT_SPAN_M = 15.0       # fleet_fusion.CrossingEvidence.length_m's default


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
        and math.isfinite(v) else None


def last_seen(t_exit_s) -> str:
    """ISO 8601 UTC of a stamp-clock t_exit (s), or 't=... s' on a clock not from the epoch."""
    t = _num(t_exit_s)
    if t is None:
        return ''
    if t < EPOCH_CLOCK_MIN_S:
        return f't={t:.1f} s'
    return datetime.fromtimestamp(t, tz=timezone.utc).isoformat(timespec='seconds').replace('+00:00', 'Z')


def spans_of(config, values: dict) -> dict:
    """{bridge: (span_m, source)} of the configuration: the bridge lengths the estimator uses
    (``config.segmenter.bridge_lengths_m``), each named by where it came from."""
    lengths = dict(config.segmenter.bridge_lengths_m)
    if values.get('bridges.file'):
        source = 'bridges.file'
    else:
        source = 'bridges.lengths_m'
    out = {b: (float(v), source) for b, v in lengths.items()}
    for b, site in dict(getattr(config, 'registry', {}) or {}).items():
        out[b] = (float(site.span_m), 'gnss registry')
    return out


def registry_bridges(config, values: dict) -> list:
    """The bridges of a bridge registry given to the run (``bridges.file``, the GNSS
    registry): listed in the table even when no crossing of theirs was seen."""
    out = list(config.segmenter.bridge_lengths_m) if values.get('bridges.file') else []
    return out + [b for b in dict(getattr(config, 'registry', {}) or {}) if b not in out]


def network_rows(records: list, final_states: dict, spans: dict,
                 registry_bridges=()) -> list:
    """The ranked rows (dicts with COLUMNS' keys, numbers unrounded) of every bridge seen in
    ``records`` (and of ``registry_bridges`` never seen)."""
    seen: dict = {}
    for rec in records:
        b = rec.get('bridge_id', '')
        row = seen.setdefault(b, {'crossings': 0, 't_last': None})
        row['crossings'] += 1
        t = _num(rec.get('t_exit'))
        if t is not None and (row['t_last'] is None or t > row['t_last']):
            row['t_last'] = t
    for b in registry_bridges:
        seen.setdefault(b, {'crossings': 0, 't_last': None})
    rows = []
    for b, info in seen.items():
        s = final_states.get(b) or {}
        f1 = _num(s.get('f1_hz'))
        change = _num(s.get('change_pct'))
        z = _num(s.get('z_change'))
        signed_z = None if z is None or change is None else math.copysign(z, change)
        span, source = spans.get(b, (DEFAULT_SPAN_M, 'default'))
        rows.append({'bridge': b, 'span_m': span, 'span_source': source,
                     'crossings': info['crossings'], 'used': int(s.get('n_used') or 0),
                     'f1_hz': f1, 'f1_ci_low_hz': _num(s.get('f1_ci_low_hz')) if f1 is not None else None,
                     'f1_ci_high_hz': _num(s.get('f1_ci_high_hz')) if f1 is not None else None,
                     'change_pct': change, 'z': signed_z, 'alarm': bool(s.get('alarm')),
                     'last_seen': last_seen(info['t_last'])})

    def concern(r):
        if r['alarm']:
            group = 0
        elif r['f1_hz'] is not None:
            group = 1
        else:
            group = 2
        z = r['z'] if r['z'] is not None else math.inf
        return (group, z, r['bridge'])
    rows.sort(key=concern)
    for i, r in enumerate(rows, 1):
        r['rank'] = i
    return rows


def _cells(r: dict) -> dict:
    """The row as the table prints it: f1 and CI 3 decimals, change and z 2, span 1."""
    def fmt(v, spec):
        return '' if v is None else format(v, spec)
    return {'rank': str(r['rank']), 'bridge': r['bridge'], 'span_m': fmt(r['span_m'], '.1f'),
            'span_source': r['span_source'], 'crossings': str(r['crossings']), 'used': str(r['used']),
            'f1_hz': fmt(r['f1_hz'], '.3f'), 'f1_ci_low_hz': fmt(r['f1_ci_low_hz'], '.3f'),
            'f1_ci_high_hz': fmt(r['f1_ci_high_hz'], '.3f'), 'change_pct': fmt(r['change_pct'], '+.2f'),
            'z': fmt(r['z'], '+.2f'), 'alarm': 'ALARM' if r['alarm'] else 'no',
            'last_seen': r['last_seen']}


def network_csv(rows: list) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator='\n')
    w.writeheader()
    for r in rows:
        w.writerow(_cells(r))
    return buf.getvalue()


TEXT_HEADERS = {'rank': '#', 'bridge': 'bridge', 'span_m': 'span m', 'span_source': 'span from',
                'crossings': 'seen', 'used': 'used', 'f1_hz': 'f1 Hz', 'ci': '95 % CI Hz',
                'change_pct': 'change %', 'z': 'z', 'alarm': 'alarm', 'last_seen': 'last seen (UTC)'}
_RIGHT = {'rank', 'span_m', 'crossings', 'used', 'f1_hz', 'ci', 'change_pct', 'z'}


def network_text(rows: list) -> str:
    """A fixed-width table (the CI as one column '[low, high]'); 'no bridge' when empty."""
    keys = ('rank', 'bridge', 'span_m', 'span_source', 'crossings', 'used', 'f1_hz', 'ci',
            'change_pct', 'z', 'alarm', 'last_seen')
    table = []
    for r in rows:
        c = _cells(r)
        c['ci'] = f"[{c['f1_ci_low_hz']}, {c['f1_ci_high_hz']}]" if c['f1_ci_low_hz'] else ''
        if not c['f1_hz']:
            c['f1_hz'] = '-'
        table.append(c)
    width = {k: max([len(TEXT_HEADERS[k])] + [len(c[k]) for c in table]) for k in keys}

    def line(c):
        return '  '.join(c[k].rjust(width[k]) if k in _RIGHT else c[k].ljust(width[k])
                         for k in keys).rstrip()
    out = ['network: ' + (f'{len(rows)} bridges, ranked by concern (alarm, then the most negative '
                          'change over its uncertainty, then no estimate)' if rows else 'no bridge'),
           line(TEXT_HEADERS)]
    out.append('  '.join('-' * width[k] for k in keys))
    out += [line(c) for c in table]
    return '\n'.join(out)
