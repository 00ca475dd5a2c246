"""Compressed bags: MCAP chunk compression (zstd, lz4, none) as the recorder writes it.

* ``bag_writer.writer_class(c)`` bags open in rosbags (AnyReader), in the mcap library (its
  zstd/lz4 decompressors, chunk CRCs checked) and in bag_io, with the standard MCAP chunk
  compression strings and metadata.yaml compression fields left '' (storage-level
  compression, as rosbag2's MCAP plugin writes it);
* replay of a compressed bag gives the records of the uncompressed bag of the same drive;
* a compressed bag cut inside a chunk (what a SIGKILL leaves) is repaired, compression kept;
* the recorder process with ``compression:=lz4`` killed with SIGKILL -> bag_repair recovers it,
  and a bad ``compression`` value is one error line.
"""
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from ros_helpers import background_fixture  # noqa: E402
from test_replay_fast import recorder_bag  # noqa: E402

from cp_estimator.bags import reader as bag_io

from cp_estimator.bags import repair as bag_repair  # noqa: E402
from cp_estimator.bags.writer import COMPRESSIONS, writer_class  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.commands.replay import replay_bag, report_json  # noqa: E402
from cp_msgs_py import bag as cp_bag  # noqa: E402
from cp_msgs_py import topics  # noqa: E402


def write_drive(path, msgs, compression='zstd', chunk_msgs=2100):
    """msgs [(topic, type, log time, cdr)] into a bag dir, a chunk per chunk_msgs messages
    (the recorder closes one per flush period: 0.5 s = 2100 messages)."""
    from rosbags.rosbag2 import StoragePlugin
    conns = {}
    with writer_class(compression)(Path(path), version=9,
                                   storage_plugin=StoragePlugin.MCAP) as w:
        for i, (topic, type_name, t_ns, data) in enumerate(msgs):
            if topic not in conns:
                conns[topic] = w.add_connection(
                    topic, type_name, msgdef=cp_bag.msgdef(type_name),
                    rihs01=cp_bag.type_hash(type_name),
                    offered_qos_profiles=cp_bag.offered_qos(topic)
                    if topics.parse_vehicle_topic(topic) or topic in topics.BY_NAME else [])
            w.write(conns[topic], t_ns, data)
            if (i + 1) % chunk_msgs == 0:
                w.storage.close_chunk()
    return Path(path)


def records(path):
    results, info = replay_bag(path, build_configs({}))
    return [report_json(r) for r, _ in results], info


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('drive')
    msgs = recorder_bag(tmp / 'reference', speed=5.0, crossings=2)
    bags = {c: write_drive(tmp / c, msgs, c) for c in COMPRESSIONS}
    return msgs, bags


def _mcap(bag_dir):
    (f,) = Path(bag_dir).glob('*.mcap')
    return f


@pytest.mark.parametrize('compression', list(COMPRESSIONS))
def test_opens_in_rosbags_mcap_and_bag_io(drive, compression):
    msgs, bags = drive
    bag_dir = bags[compression]
    want = {}
    for m in msgs:
        want[m[0]] = want.get(m[0], 0) + 1
    from rosbags.highlevel import AnyReader
    with AnyReader([bag_dir]) as reader:
        got = {}
        for conn, _, raw in reader.messages():
            got[conn.topic] = got.get(conn.topic, 0) + 1
        imu = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            [c for c in reader.connections if c.topic == topics.BODY_IMU_TOPIC]))
    assert got == want
    assert imu.header.frame_id == topics.BODY_IMU_FRAME_ID
    from mcap.reader import make_reader
    with open(_mcap(bag_dir), 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {COMPRESSIONS[compression]}
        data = [(m.log_time, bytes(m.data)) for _, _, m in reader.iter_messages(log_time_order=True)]
    assert len(data) == len(msgs)
    assert sorted(data) == sorted((m[2], m[3]) for m in msgs)
    with bag_io.open_bag(bag_dir, strict=True) as bag:
        assert bag.counts() == want
    from ruamel.yaml import YAML
    meta = YAML(typ='safe').load((bag_dir / 'metadata.yaml').read_text())
    meta = meta['rosbag2_bagfile_information']
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    assert meta['storage_identifier'] == 'mcap'


def test_compressed_bags_are_smaller_and_replay_the_same(drive):
    _, bags = drive
    size = {c: _mcap(p).stat().st_size for c, p in bags.items()}
    print('bag sizes', size, 'ratio zstd', size['none'] / size['zstd'],
          'lz4', size['none'] / size['lz4'])
    assert size['zstd'] < size['none'] / 4 and size['lz4'] < size['none'] / 3
    want, info = records(bags['none'])
    assert want and not info['problems']
    for c in ('zstd', 'lz4'):
        got, info_c = records(bags[c])
        assert got == want, c
        assert info_c['counts'] == info['counts']


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
@pytest.mark.parametrize('cut_fraction', [0.45, 0.8])
def test_cut_compressed_bag_is_repaired_with_its_compression(drive, tmp_path, compression,
                                                           cut_fraction):
    msgs, bags = drive
    src = tmp_path / 'cut'
    shutil.copytree(bags[compression], src)
    (src / 'metadata.yaml').unlink()            # a killed recorder writes none
    f = _mcap(src)
    f.write_bytes(f.read_bytes()[:int(f.stat().st_size * cut_fraction)])
    result = bag_repair.repair(src, tmp_path / 'fixed')
    assert result['action'] == 'repaired' and result['total'] > 0
    with bag_io.open_bag(tmp_path / 'fixed', strict=True) as bag:
        got = [(m.log_time_ns, bytes(m.data)) for m in bag.messages()]
        assert {c.compression for s in bag.scans for c in s.chunks} == \
            {COMPRESSIONS[compression]}
    ordered = sorted((m[2], m[3]) for m in msgs)
    assert got == ordered[:len(got)]            # a prefix of the drive, nothing invented
    # lost: at most the cut chunk (2100 messages) plus the chunks after the cut
    assert len(got) >= cut_fraction * len(msgs) - 2 * 2100 - 500


def test_recorder_rejects_a_bad_compression(tmp_path):
    pytest.importorskip('rclpy')
    from ros_helpers import ProcGroup
    with ProcGroup(tmp_path) as group:
        rec = group.ros2_run('cp_estimator', 'recorder', '--ros-args', '-p',
                             f'output_dir:={tmp_path}', '-p', 'compression:=gzip')
        assert rec.wait(timeout=30) != 0
        lines = [ln for ln in rec.stderr().splitlines() if 'recorder: error:' in ln]
    assert len(lines) == 1 and 'gzip' in lines[0] and 'zstd' in lines[0], rec.report()
    assert not list(tmp_path.glob('cp_*'))


def _lz4_sigkill_then_repair(tmp_path):
    """A real lz4 recording SIGKILLed mid-run, then bag_repair: (its result, the bag dir)."""
    pytest.importorskip('rclpy')
    from ros_helpers import ProcGroup
    from test_recorder import start_publisher, start_recorder
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'k', 'compression:=lz4')
        pub = start_publisher(group, duration=3.0)
        mcap = tmp_path / 'out' / 'k' / 'k.mcap'
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not mcap.exists() or mcap.stat().st_size < 5000):
            time.sleep(0.05)
        time.sleep(1.5)
        os.kill(rec.p.pid, signal.SIGKILL)
        rec.wait(timeout=10)
        assert pub.wait(timeout=40) == 0, group.report()
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(tmp_path / 'out' / 'k'))
        assert rep.wait(timeout=60) == 0, rep.report()
        result = rep.last_json()
    return result, tmp_path / 'out' / 'k'


lz4_killed = background_fixture('lz4_killed', _lz4_sigkill_then_repair)


def test_recorder_lz4_sigkill_then_repair(lz4_killed):
    """A real lz4 recording SIGKILLed mid-run: repair recovers what was flushed, lz4 kept
    (the recording is a background job, ros_helpers.background_fixture)."""
    result, bag_dir = lz4_killed
    assert result['recovered'][topics.BODY_IMU_TOPIC] > 2000, result
    from mcap.reader import make_reader
    with open(bag_dir / 'k.mcap', 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {'lz4'}
        assert sum(1 for _ in reader.iter_messages()) == result['total']
    from rosbags.highlevel import AnyReader
    with AnyReader([bag_dir]) as reader:
        assert sum(1 for _ in reader.messages()) == result['total']


def test_a_chunk_without_messages_is_not_damage(tmp_path):
    """rosbags closes a chunk that holds only a channel added after the last message, with the
    empty-chunk times (start INT64_MAX, end 0): a full scan (bag_repair's) reads the bag whole."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin
    from cp_msgs_py import imu as cp_imu
    stamps = [1_000_000_000 + k * 500_000 for k in range(50)]
    with writer_class('zstd')(tmp_path / 'late', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        body = w.add_connection(topics.BODY_IMU_TOPIC, topics.IMU_TYPE,
                                msgdef=cp_bag.msgdef(topics.IMU_TYPE), rihs01=cp_bag.type_hash(topics.IMU_TYPE))
        for t in stamps:
            w.write(body, t, serialize_message(cp_imu.build_imu(t, 0.0, 'body')))
        w.storage.close_chunk()
        w.add_connection(topics.BRIDGE_STATE_TOPIC, topics.BRIDGE_STATE_TYPE,
                         msgdef=cp_bag.msgdef(topics.BRIDGE_STATE_TYPE),
                         rihs01=cp_bag.type_hash(topics.BRIDGE_STATE_TYPE))
    with bag_io.open_bag(tmp_path / 'late', required=(), full_scan=True) as bag:
        assert not bag.problems, bag.problems
        assert [m.log_time_ns for m in bag.messages()] == stamps
    result = bag_repair.repair(tmp_path / 'late', tmp_path / 'fixed')
    assert not result['problems'] and result['total'] == len(stamps)
