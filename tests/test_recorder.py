"""The recorder as a real process (``ros2 run cp_estimator recorder``) over DDS.

A paced publisher (``bench/bench_recorder.py publish``: both IMU topics at 2 kHz,
position at 200 Hz, latched bridge modes) runs in another process on the session's
isolated domain. SIGINT and SIGTERM must give a complete bag: per-topic counts equal
to what was published, readable by rosbags and by the mcap library, schemas carrying
the full message definitions, the publishers' offered QoS in the metadata. Error
paths: existing bag, unwritable directory, disk full (RLIMIT_FSIZE) - one line,
non-zero exit, nothing recorded lost or overwritten. The recordings that only wait on their
publishers are background jobs (ros_helpers.background_fixture), started at collection.
"""
import hashlib
import os
import resource
import signal
import subprocess
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_helpers import (ROOT, Proc, ProcGroup, background_fixture, isolated_env,  # noqa: E402
                         ros2_run_cmd)

pytest.importorskip('rclpy')
from cp_msgs_py import topics  # noqa: E402

pytestmark = pytest.mark.ros

PUBLISHER = os.path.join(ROOT, 'bench', 'bench_recorder.py')
IMU_TOPICS = (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)


def start_recorder(group, out_dir, bag_name, *params, name='recorder', **env):
    args = ['--ros-args', '-p', f'output_dir:={out_dir}', '-p', f'bag_name:={bag_name}']
    for p in params:
        args += ['-p', p]
    return group.ros2_run('cp_estimator', 'recorder', *args, name=name, **env)


def start_publisher(group, duration=2.0, rate=2000.0, name='publisher', wait_subs=1):
    proc = Proc([sys.executable, PUBLISHER, 'publish', '--duration', str(duration), '--rate',
                 str(rate), '--wait-subs', str(wait_subs)], isolated_env(), group.workdir, name)
    group.procs.append(proc)
    return proc


SIGNALS = (signal.SIGINT, signal.SIGTERM)


def record_signals(work, duration=2.0):
    """One publisher run recorded by one recorder per signal of SIGNALS (the publisher waits
    for all of them), each then stopped with its signal: {signal name: (published, the
    recorder's result, report, bag dir)}."""
    with ProcGroup(work) as group:
        recs = {sig.name: start_recorder(group, work / 'out', f'bag_{sig.name}',
                                         name=f'recorder_{sig.name}') for sig in SIGNALS}
        pub = start_publisher(group, duration, wait_subs=len(recs))
        assert pub.wait(timeout=duration + 40) == 0, group.report()
        published = pub.last_json()
        assert published['acked'], group.report()
        time.sleep(0.5)
        for sig in SIGNALS:
            recs[sig.name].p.send_signal(sig)
        for rec in recs.values():
            assert rec.wait(timeout=20) == 0, group.report()
        report = group.report()
        return {name: (published, rec.last_json(), report, str(work / 'out' / f'bag_{name}'))
                for name, rec in recs.items()}


signal_records = background_fixture('signal_records', record_signals)


def _metadata(bag_dir):
    from ruamel.yaml import YAML
    with open(os.path.join(bag_dir, 'metadata.yaml')) as f:
        return YAML(typ='safe').load(f)['rosbag2_bagfile_information']


@pytest.mark.parametrize('sig', SIGNALS, ids=['SIGINT', 'SIGTERM'])
def test_signal_gives_complete_bag(signal_records, sig):
    published, result, report, bag_dir = signal_records[sig.name]
    assert os.path.abspath(result['bag']) == bag_dir or result['bag'].endswith(
        f'out/bag_{sig.name}')
    assert result['status'] == 'ok'
    for topic, n in published['published'].items():
        assert result['counts'][topic] == n, (topic, report)
    assert published['published'][topics.BODY_IMU_TOPIC] == 4000

    # metadata.yaml: version 9, exact counts, the publishers' offered QoS
    meta = _metadata(bag_dir)
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    by_topic = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    for topic, n in published['published'].items():
        assert by_topic[topic]['message_count'] == n
    imu_qos = by_topic[topics.BODY_IMU_TOPIC]['topic_metadata']['offered_qos_profiles']
    assert imu_qos and imu_qos[0]['reliability'] == 'reliable'
    assert imu_qos[0]['durability'] == 'volatile'
    modes_qos = by_topic[topics.BRIDGE_MODES_TOPIC]['topic_metadata']['offered_qos_profiles']
    assert modes_qos[0]['durability'] == 'transient_local'
    assert by_topic[topics.BODY_IMU_TOPIC]['topic_metadata']['type'] == topics.IMU_TYPE

    # rosbags opens it
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag_dir)]) as reader:
        counts = {}
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        msg = next(reader.deserialize(raw, c.msgtype) for c, _, raw in
                   reader.messages([c for c in reader.connections
                                    if c.topic == topics.BODY_IMU_TOPIC]))
    assert {t: counts.get(t, 0) for t in published['published']} == published['published']
    assert msg.linear_acceleration.z == pytest.approx(topics.STANDARD_GRAVITY, abs=0.2)

    # the mcap library opens it; the schemas carry the full definitions (Foxglove)
    from mcap.reader import make_reader
    (mcap_name,) = meta['relative_file_paths']
    with open(os.path.join(bag_dir, mcap_name), 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        n = sum(1 for _ in reader.iter_messages())
    assert n == sum(published['published'].values())
    imu_schema = schemas[topics.IMU_TYPE]
    assert imu_schema.encoding == 'ros2msg'
    text = imu_schema.data.decode()
    for needle in ('geometry_msgs/Vector3 linear_acceleration', 'MSG: std_msgs/Header',
                   'MSG: builtin_interfaces/Time', 'MSG: geometry_msgs/Quaternion',
                   'float64[9] linear_acceleration_covariance'):
        assert needle in text
    assert 'MSG: std_msgs/MultiArrayLayout' in schemas[topics.BRIDGE_MODES_TYPE].data.decode()
    channels = {c.topic: c for c in summary.channels.values()}
    assert 'reliable' in channels[topics.BODY_IMU_TOPIC].metadata['offered_qos_profiles']


def test_log_times_are_receive_times_in_order(signal_records):
    published, result, _, _ = signal_records['SIGINT']
    from cp_estimator.bags.reader import open_bag
    from cp_msgs_py import imu
    with open_bag(result['bag'], strict=True) as bag:
        lags = []
        for m in bag.messages([topics.BODY_IMU_TOPIC]):
            stamp, _ = imu.imu_stamp_z_cdr(m.data)  # publisher stamps = wall time at send
            lags.append((m.log_time_ns - stamp) / 1e9)
    assert len(lags) == published['published'][topics.BODY_IMU_TOPIC]
    assert min(lags) > -0.01 and sorted(lags)[len(lags) // 2] < 0.5


def _tree_digest(path):
    h = hashlib.sha256()
    for root, _, files in sorted(os.walk(path)):
        for name in sorted(files):
            with open(os.path.join(root, name), 'rb') as f:
                h.update(name.encode() + f.read())
    return h.hexdigest()


def _one_error_line(proc):
    lines = [ln for ln in proc.stderr().splitlines() if 'recorder: error:' in ln]
    assert len(lines) == 1, proc.report()
    assert 'Traceback' not in proc.stderr(), proc.report()
    return lines[0]


def test_existing_bag_is_never_overwritten(tmp_path):
    existing = tmp_path / 'out' / 'bag'
    existing.mkdir(parents=True)
    (existing / 'metadata.yaml').write_text('precious\n')
    (existing / 'bag.mcap').write_bytes(b'precious data')
    before = _tree_digest(existing)
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'bag')
        assert rec.wait(timeout=20) != 0
        line = _one_error_line(rec)
    assert 'exists' in line
    assert _tree_digest(existing) == before


def test_unwritable_output_dir(tmp_path):
    if os.geteuid() == 0:   # root ignores permission bits: use a place nobody can write
        target = '/proc/cp_recorder_test'
    else:
        ro = tmp_path / 'ro'
        ro.mkdir()
        ro.chmod(0o555)
        target = str(ro / 'sub')
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, target, 'bag')
        assert rec.wait(timeout=20) != 0
        line = _one_error_line(rec)
    assert 'output_dir' in line


def test_output_dir_is_a_file(tmp_path):
    f = tmp_path / 'afile'
    f.write_text('x')
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, f, 'bag')
        assert rec.wait(timeout=20) != 0
        assert 'not a directory' in _one_error_line(rec)
    assert f.read_text() == 'x'


def test_geofence_without_a_registry_with_coordinates_is_refused(tmp_path):
    spans = tmp_path / 'bridges.yaml'
    spans.write_text('river: {span_m: 20.0}\n')
    for params, want in ((['geofence:=true'], 'needs bridges.file'),
                         (['geofence:=true', f'bridges.file:={spans}'], 'no bridge has entry/exit')):
        with ProcGroup(tmp_path) as group:
            rec = start_recorder(group, tmp_path / 'out', 'bag', *params)
            assert rec.wait(timeout=20) != 0
            assert want in _one_error_line(rec)
        assert not (tmp_path / 'out' / 'bag').exists()


def test_bad_argument_prints_usage(tmp_path):
    with ProcGroup(tmp_path) as group:
        rec = group.ros2_run('cp_estimator', 'recorder', 'bogus')
        assert rec.wait(timeout=20) == 2
        assert 'usage:' in rec.stderr() and 'bogus' in rec.stderr()


def _disk_full(tmp_path):
    """RLIMIT_FSIZE makes writes fail with EFBIG past 2 MiB, as a full disk does."""
    limit = 2 * 1024 * 1024

    def preexec():
        os.setsid()
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    # uncompressed chunks: 4 s of publishing is ~6 MiB, past the limit (zstd: ~0.7 MiB)
    argv, env_add = ros2_run_cmd('cp_estimator', 'recorder', '--ros-args', '-p',
                                 f'output_dir:={tmp_path / "out"}', '-p', 'bag_name:=full',
                                 '-p', 'compression:=none')
    with ProcGroup(tmp_path) as group:
        pub = start_publisher(group, duration=4.0)
        with open(tmp_path / 'rec.stderr', 'w') as err, open(tmp_path / 'rec.stdout', 'w') as out:
            rec = subprocess.Popen(argv, env=isolated_env(**env_add), stdout=out, stderr=err,
                                   preexec_fn=preexec)
            try:
                rc = rec.wait(timeout=40)
            finally:
                if rec.poll() is None:
                    rec.kill()
        pub.wait(timeout=30)
    errors = [ln for ln in (tmp_path / 'rec.stderr').read_text().splitlines()
              if 'recorder: error:' in ln]
    assert rc != 0 and len(errors) == 1, (tmp_path / 'rec.stderr').read_text()
    assert 'File too large' in errors[0] or 'No space' in errors[0]
    assert 'bag_repair' in errors[0]
    mcap = tmp_path / 'out' / 'full' / 'full.mcap'
    assert mcap.stat().st_size == limit  # everything up to the limit is on disk
    # what was written is recoverable
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(tmp_path / 'out' / 'full'),
                             '--output', str(tmp_path / 'repaired'))
        assert rep.wait(timeout=30) == 0, rep.report()
        result = rep.last_json()
    assert result['recovered'][topics.BODY_IMU_TOPIC] > 2000


disk_full_run = background_fixture('disk_full_run', _disk_full)


def test_disk_full_keeps_what_was_recorded(disk_full_run):
    """(the run and its checks: _disk_full, a background job)"""


TALKER = '''
import sys, time, rclpy
from std_msgs.msg import String
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('talker')
pub = node.create_publisher(String, '/chatter',
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
t = time.time()
while pub.get_subscription_count() < 1 and time.time() - t < 20:
    time.sleep(0.05)
time.sleep(0.3)
for i in range(50):
    pub.publish(String(data=f'hi {i}'))
    time.sleep(0.01)
time.sleep(0.5)
print('{"published": 50}', flush=True)
'''


def _other_topics(tmp_path):
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'other',
                             "topics:=['/chatter', '/vehicle/position']")
        talker = Proc([sys.executable, '-c', TALKER], isolated_env(), group.workdir, 'talker')
        group.procs.append(talker)
        assert talker.wait(timeout=40) == 0, group.report()
        time.sleep(0.3)
        rec.p.send_signal(signal.SIGINT)
        assert rec.wait(timeout=20) == 0, group.report()
        result = rec.last_json()
    assert result['counts'] == {'/chatter': 50, topics.POSITION_TOPIC: 0}
    from cp_estimator.bags.reader import open_bag
    with open_bag(result['bag'], required=()) as bag:
        assert bag.topics['/chatter'].type_name == 'std_msgs/msg/String'
        assert bag.topics['/chatter'].offered_qos_profiles[0]['reliability'] == 'best_effort'
        assert [m.data.data for m in bag.messages(['/chatter'], raw=False)][:2] == ['hi 0', 'hi 1']


other_topics_run = background_fixture('other_topics_run', _other_topics)


def test_topics_parameter_records_other_topics_with_their_qos(other_topics_run):
    """(the run and its checks: _other_topics, a background job)"""


def _record_simulator(tmp_path):
    """The recorder's counts of one bridge_pass run, what it published, the body IMU stamps."""
    import shutil
    if not shutil.which('ros2'):
        pytest.skip('needs the ros2 launcher')
    sim_args = ['-p', 'speed_mps:=5.0', '-p', 'approach_m:=5.0', '-p', 'runout_m:=2.0',
                '-p', 'real_time_factor:=1.0', '-p', 'wait_for_subscribers_s:=20.0']
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'sim')
        sim = group.ros2_run('cp_sim', 'bridge_pass', '--ros-args', *sim_args)
        assert sim.wait(timeout=60) == 0, group.report()
        sent = sim.last_json()['published']
        time.sleep(0.5)
        rec.p.send_signal(signal.SIGINT)
        assert rec.wait(timeout=20) == 0, group.report()
        got = rec.last_json()['counts']
    from cp_estimator.bags.reader import open_bag
    from cp_msgs_py import imu
    with open_bag(tmp_path / 'out' / 'sim', strict=True) as bag:
        stamps = [imu.imu_stamp_z_cdr(m.data)[0] for m in bag.messages([topics.BODY_IMU_TOPIC])]
    return sent, got, stamps


simulator_record = background_fixture('simulator_record', _record_simulator)


def test_records_the_simulator_exactly(simulator_record):
    """``ros2 run cp_sim bridge_pass`` (one short pass at real time) -> every message."""
    sent, got, stamps = simulator_record
    for topic, n in sent.items():
        assert got[topic] == n, (topic, got, sent)
    # receive order = publish order: the 2 kHz sample grid without a gap
    assert stamps == [k * topics.SAMPLE_PERIOD_NS + stamps[0] for k in range(len(stamps))]


def _record_vehicles(tmp_path):
    """Two vehicles' publishers, one recorder: (published, recorded counts, metadata)."""
    with ProcGroup(tmp_path) as group:
        rec = start_recorder(group, tmp_path / 'out', 'fleet')
        pubs = []
        for vehicle in ('truck1', 'truck2'):
            proc = Proc([sys.executable, PUBLISHER, 'publish', '--duration', '1.5', '--vehicle',
                         vehicle, '--no-modes', '--noise'], isolated_env(), group.workdir, vehicle)
            group.procs.append(proc)
            pubs.append(proc)
        published = {}
        for proc in pubs:
            assert proc.wait(timeout=60) == 0, group.report()
            published.update(proc.last_json()['published'])
        time.sleep(0.5)
        rec.p.send_signal(signal.SIGINT)
        assert rec.wait(timeout=20) == 0, group.report()
        counts = rec.last_json()['counts']
    return published, counts, _metadata(tmp_path / 'out' / 'fleet')


vehicles_record = background_fixture('vehicles_record', _record_vehicles)


def test_records_every_vehicle_with_the_contract_qos(vehicles_record):
    """Two vehicles as namespaces (/truck1/vehicle/..., /truck2/vehicle/...) discovered from
    the graph: every message of each, the contract type and offered QoS in the metadata."""
    published, counts, meta = vehicles_record
    assert set(published) == {topics.vehicle_topic(s, v) for v in ('truck1', 'truck2')
                              for s in ('body', 'axle', 'position')}
    for topic, n in published.items():
        assert counts[topic] == n, (topic, counts, published)
    by_topic = {t['topic_metadata']['name']: t['topic_metadata']
                for t in meta['topics_with_message_count']}
    imu = by_topic['/truck2/vehicle/axle/imu']
    assert imu['type'] == topics.IMU_TYPE
    assert imu['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert imu['offered_qos_profiles'][0]['durability'] == 'volatile'  # (DDS does not carry depth)
    assert by_topic['/truck1/vehicle/position']['type'] == topics.POSITION_TYPE
