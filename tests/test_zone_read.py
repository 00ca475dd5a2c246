"""Replay's zone read (bags/zone_scan.py, crossing/zones.py): on a bag with long off-bridge
stretches only the chunks around the bridge zones are read, and the crossings, the fused states
and the alarm events are those of a full read."""
import json
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('rosbags')

from long_drive import drive_bag  # noqa: E402

from cp_estimator.bags.mcap_scan import decode_chunk, first_messages  # noqa: E402
from cp_estimator.bags.reader import open_bag  # noqa: E402
from cp_estimator.commands.replay import replay_bag, report_json, state_line  # noqa: E402
from cp_estimator.crossing import zones  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.registry.bridges import Bridge  # noqa: E402
from cp_msgs_py import geo  # noqa: E402


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    path = tmp_path_factory.mktemp('drive') / 'bag'
    info = drive_bag(str(path), n_crossings=3, spacing_s=90.0)
    return str(path), info


def _lines(results, info):
    out = []
    for (report, _), state, events in zip(results, info['states'], info['events']):
        out.append(report_json(report))
        out.append(state_line(state))
        out.extend(json.dumps(str(e)) for e in events)
    return out


def test_zone_read_gives_the_full_reads_crossings_and_states(drive):
    path, made = drive
    config = build_configs({})
    full, full_info = replay_bag(path, config, zone_read=False)
    zoned, zoned_info = replay_bag(path, build_configs({}), zone_read=True)
    assert 'zone_read' not in full_info
    assert zoned_info['zone_read']['spans'] == 3
    # a fraction of the drive read: the IMU messages counted are those of the chunks read
    assert zoned_info['zone_read']['seconds'] < 0.5 * made['duration_s']
    assert zoned_info['counts']['body'] < 0.5 * full_info['counts']['body']
    assert len(full) == 3 and all(r.valid for r, _ in full)
    assert _lines(zoned, zoned_info) == _lines(full, full_info)
    for (a, ea), (b, eb) in zip(full, zoned):
        assert np.array_equal(ea.cp_acc_mps2, eb.cp_acc_mps2)


def test_zone_read_declines_when_the_zones_are_most_of_the_bag(tmp_path):
    path = tmp_path / 'bag'
    drive_bag(str(path), n_crossings=1, spacing_s=40.0)
    results, info = replay_bag(str(path), build_configs({}))
    assert 'zone_read' not in info and len(results) == 1


def test_first_messages_are_the_chunks_first_of_each_channel(drive):
    path, _ = drive
    with open_bag(path) as bag:
        scan = bag.scans[0]
        cids = {cid for cid, ch in scan.channels.items() if ch.topic.endswith('position')}
        for ref in scan.chunks[:20]:
            msgs, problems = decode_chunk(scan, ref)
            assert not problems
            want = next(m for m in msgs if m[2] in cids)
            got = first_messages(scan, ref, cids)
            (cid, (log_time, data)), = got.items()
            assert (cid, log_time, data) == (want[2], want[0], bytes(want[3]))


def test_gate_from_positions_and_fixes():
    gate = zones.ZoneGate({'b': 15.0}, margin_m=50.0)
    assert gate.at_positions('b', [-50.1, -50.0, 0.0, 65.0, 65.1]).tolist() == \
        [False, True, True, True, False]
    assert not gate.at_positions('unknown', [0.0])[0]
    entry = (48.137, 11.575)
    exit_ = tuple(float(v) for v in geo.from_local_m(15.0, 0.0, *entry))
    fix_gate = zones.ZoneGate({}, {'b': Bridge('b', 15.0, entry, exit_)}, margin_m=50.0)
    east = np.array([-60.0, -40.0, 7.0, 60.0, 70.0, 7.0])
    north = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 20.0])     # the last: off the road (corridor)
    lat, lon = geo.from_local_m(east, north, *entry)
    assert fix_gate.at_fixes(lat, lon).tolist() == [False, True, True, True, False, False]
    assert not fix_gate.at_fixes([math.nan], [math.nan])[0]


def test_spans_reach_the_neighbouring_samples_and_merge():
    t = np.array([0, 10, 20, 30, 40, 50, 60])
    inside = np.array([0, 1, 1, 0, 0, 0, 1], bool)
    assert zones.spans_of(t, inside, 1, 2, -5, 99) == [(-1, 32), (49, 101)]
    assert zones.spans_of(t, inside, 1, 20, -5, 99) == [(-1, 119)]
    spans = [(0, 10), (20, 30)]
    assert zones.overlaps(spans, 5, 6) and zones.overlaps(spans, 10, 19)
    assert not zones.overlaps(spans, 11, 19) and not zones.overlaps(spans, 31, 40)


def test_a_chunk_without_messages_is_sampled_as_empty(drive):
    # rosbags closes a chunk holding only a late channel record: start INT64_MAX, end 0, no
    # message index; it must not make the zone read give up (the route simulator's bags)
    import dataclasses
    path, _ = drive
    with open_bag(path) as bag:
        scan = bag.scans[0]
        empty = dataclasses.replace(scan.chunks[0], start=(1 << 63) - 1, end=0)
        assert first_messages(scan, empty, set(scan.channels)) == {}
