"""The recorder's geofence (nodes/geofence.py): the IMU only inside the bridge zones, the
seconds before a zone from the rolling buffer, and a replay of the geofenced bag that gives the
full bag's crossings and states. ROS-free: the bag's messages, in log-time order, go through the
Geofence as the recorder's callbacks hand them over; ``geofence:=true`` without a registry with
coordinates is refused with one line."""
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('rosbags')

from long_drive import drive_bag  # noqa: E402
from test_zone_read import _lines  # noqa: E402

from cp_estimator.bags.reader import open_bag  # noqa: E402
from cp_estimator.bags.writer import writer_class  # noqa: E402
from cp_estimator.commands.replay import replay_bag  # noqa: E402
from cp_estimator.crossing.zones import ZoneGate  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.nodes.geofence import Geofence  # noqa: E402
from cp_estimator.nodes.recorder import RecorderError, make_geofence  # noqa: E402
from cp_msgs_py import bag as cp_bag  # noqa: E402
from cp_msgs_py import position, topics  # noqa: E402


def geofenced_copy(src, dst, gate, buffer_s=5.0):
    """What the recorder with geofence:=true writes of the messages of bag src."""
    kept = []
    fence = Geofence(gate, kept.append, buffer_s)
    with open_bag(src) as bag:
        names = list(bag.topics)
        push = [fence.push_for(t) for t in names]
        index = {t: i for i, t in enumerate(names)}
        types = {t: bag.topics[t].type_name for t in names}
        for m in bag.messages():
            push[index[m.topic]]((index[m.topic], m.log_time_ns, m.data))
    kept.sort(key=lambda k: k[1])
    from rosbags.rosbag2 import StoragePlugin
    with writer_class('zstd')(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(t, types[t], typestore=cp_bag.typestore(),
                                  offered_qos_profiles=cp_bag.offered_qos(t)) for t in names]
        for i, log, data in kept:
            w.write(conns[i], log, data)
    return fence


def _size(path):
    return sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))


def test_geofenced_bag_replays_as_the_full_bag(tmp_path):
    full = str(tmp_path / 'full')
    drive_bag(full, n_crossings=2, spacing_s=90.0)
    fenced = str(tmp_path / 'fenced')
    fence = geofenced_copy(full, fenced, ZoneGate({topics.DEFAULT_BRIDGE_ID: 15.0}))
    assert fence.vehicles[''].zones_started == 2
    with open_bag(full) as a, open_bag(fenced) as b:
        ca, cb = a.counts(), b.counts()
    assert cb[topics.POSITION_TOPIC] == ca[topics.POSITION_TOPIC]     # low-rate: always
    # zone: 115 m at 5 m/s = 23 s, + 5 s of buffer, of each 90 s
    assert cb[topics.BODY_IMU_TOPIC] == pytest.approx(ca[topics.BODY_IMU_TOPIC] * 2 * 28 / 180, rel=0.02)
    assert _size(fenced) < 0.4 * _size(full)
    r_full, i_full = replay_bag(full, build_configs({}), zone_read=False)
    r_fenced, i_fenced = replay_bag(fenced, build_configs({}), zone_read=False)
    assert len(r_full) == 2 and all(r.valid for r, _ in r_full)
    assert _lines(r_fenced, i_fenced) == _lines(r_full, i_full)


def test_buffer_flushes_the_seconds_before_the_zone_once():
    kept = []
    fence = Geofence(ZoneGate({'b': 15.0}, margin_m=10.0), kept.append, buffer_s=1.0)
    imu = fence.push_for(topics.vehicle_topic('axle', 'truck1'))
    pos = fence.push_for(topics.vehicle_topic('position', 'truck1'))
    other = fence.push_for(topics.vehicle_topic('body', 'truck2'))
    w = position.PositionCdrWriter('b')
    for k in range(1200):           # 10 ms steps at 2 m/s: x = -20 + 0.02 k, a position each 0.1 s
        t = k * 10_000_000
        imu((0, t, b'imu%d' % k))
        other((2, t, b'other'))
        if k % 10 == 0:
            pos((1, t, w.pack(t, -20.0 + 0.02 * k)))
    imus = [int(d[3:]) for i, _, d in kept if i == 0]
    # the zone is x in [-10, 25]: from the position at k = 500 on (to k = 2250, past the end);
    # the buffer brings the 1 s before it, k = 400 ... 499: every sample once, in order
    assert imus == list(range(400, 1200))
    assert not any(i == 2 for i, _, _ in kept)     # truck2 never sent a position: no zone


def test_geofence_without_coordinates_is_refused_with_one_line(tmp_path):
    p = dict(bridges_file='', zone_margin_m=50.0, geofence_buffer_s=5.0)
    with pytest.raises(RecorderError, match='needs bridges.file'):
        make_geofence(p, list().append)
    spans_only = tmp_path / 'bridges.yaml'
    spans_only.write_text('river: {span_m: 20.0}\n')
    with pytest.raises(RecorderError, match='no bridge has entry/exit') as exc:
        make_geofence(dict(p, bridges_file=str(spans_only)), list().append)
    assert '\n' not in str(exc.value)
    located = tmp_path / 'located.yaml'
    located.write_text('river: {span_m: 20.0, entry: [48.1, 11.5], exit: [48.1, 11.5003]}\n')
    assert make_geofence(dict(p, bridges_file=str(located)), list().append).gate.sites
    with pytest.raises(RecorderError, match='zone_margin_m'):
        make_geofence(dict(p, bridges_file=str(located), zone_margin_m=-1.0), list().append)
