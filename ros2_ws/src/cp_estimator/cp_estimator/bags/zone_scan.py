"""Replay's first pass over a long bag: the log-time spans of its bridge zones.

Only the low-rate topics are read (every vehicle's vehicle/position and vehicle/fix), and of
those one message per chunk: the chunk index lists the chunks, each chunk's message index
gives the first record of those channels, and only the chunk's head up to it is decompressed
(``mcap_scan.first_messages``; ~1/10 of a recorder chunk). Each sample is judged with
``crossing.zones.ZoneGate``; a zone's span runs from the sample before its first in-zone
sample to the one after its last (the vehicle was somewhere in between: a chunk of 0.5 s,
while a zone is 100 m and more), padded with ``zones.zone_pad_ns``. Replay then reads only
the chunks that overlap a span (``Bag.columns(chunk_wanted=...)``), so its time follows the
zones, not the hours, and its memory is a chunk or two whatever the bag's length. A sample
that cannot be read counts as in a zone (read around it; the full pass names the damage);
damage in the chunks not read is not looked for.

``zone_spans`` declines (None: read everything) when the zones cannot be known for every
vehicle with IMU data (no position stream, and no fix stream with a registry with joints), or
when the spans would cover most of the bag anyway (a bag of one crossing: the first pass
would only add time).
"""
from __future__ import annotations

from typing import List, Optional, Tuple

import numpy as np

from cp_msgs_py import topics
from cp_msgs_py.navsat import parse_fix
from cp_msgs_py.position import parse_position

from cp_estimator.bags.mcap_scan import first_messages
from cp_estimator.crossing import zones

#: read everything when the zones cover more than this part of the bag's time
MAX_ZONE_FRACTION = 0.5


def _samples(bag, names):
    """{topic: [(log time, data)]}: each chunk's first message of each topic, in time order;
    None when a chunk cannot be sampled (no message index: a bag without summary, damage)."""
    out = {t: [] for t in names}
    for scan in bag.scans:
        cids = {cid: ch.topic for cid, ch in scan.channels.items() if ch.topic in out}
        for ref in sorted(scan.chunks, key=lambda r: r.start):
            got = first_messages(scan, ref, cids)
            if got is None:
                return None
            for cid, (log_time, data) in got.items():
                out[cids[cid]].append((log_time, data))
    for rows in out.values():
        rows.sort(key=lambda r: r[0])
    return out


def _inside(gate, stream, rows) -> np.ndarray:
    """In a zone, per sample; an unreadable sample counts as in a zone (read around it)."""
    inside = np.ones(len(rows), bool)
    for i, (_, data) in enumerate(rows):
        try:
            if stream == "position":
                p = parse_position(data)
                inside[i] = gate.at_positions(p.bridge_id, [p.x_m])[0]
            else:
                f = parse_fix(data)
                inside[i] = gate.at_fixes([f.latitude_deg], [f.longitude_deg])[0]
        except Exception:  # noqa: BLE001 - damaged: the full read of its zone names it
            pass
    return inside


def zone_spans(bag, config, imu_vehicles) -> Optional[List[Tuple[int, int]]]:
    """Log-time spans [ns] to read, merged and sorted; None to read the whole bag."""
    by_vehicle = {}
    for name in bag.topics:
        parsed = topics.parse_vehicle_topic(name)
        if parsed is not None and parsed[1] in ("position", "fix") and bag.topics[name].count:
            by_vehicle.setdefault(parsed[0], []).append(name)
    sites = config.registry or {}
    for v in imu_vehicles:
        streams = {topics.parse_vehicle_topic(t)[1] for t in by_vehicle.get(v, [])}
        if "position" not in streams and not ("fix" in streams and sites):
            return None
    chunks = [r for s in bag.scans for r in s.chunks]
    if not chunks or any(s.loose for s in bag.scans):
        return None
    first, last = min(r.start for r in chunks), max(r.end for r in chunks)
    samples = _samples(bag, [t for names in by_vehicle.values() for t in names])
    if samples is None:
        return None
    gate = zones.ZoneGate(config.segmenter.bridge_lengths_m, sites)
    before, after = zones.zone_pad_ns(config.segmenter)
    spans = []
    for name, rows in samples.items():
        if rows:
            t = np.array([r[0] for r in rows], np.int64)
            stream = topics.parse_vehicle_topic(name)[1]
            spans += zones.spans_of(t, _inside(gate, stream, rows), before, after, first, last)
    spans = zones.merge_spans(spans)
    covered = sum(min(b, last) - max(a, first) for a, b in spans if b > first and a < last)
    if covered > MAX_ZONE_FRACTION * max(last - first, 1):
        return None
    return spans
