"""bag_io: reading good bags from two writers, and a clear error for each bad input.

Bags are made here without ROS transport: with rosbags' writer (what the recorder
uses) and with the mcap library's writer as a stand-in for "a bag from elsewhere"
(rosbag2's C++ storage plugin writes the same kind of file: CRCs, schemas and
channels in the summary, optionally zstd/lz4 chunks). Bad inputs are real files:
truncated, overwritten in the middle, garbage, a folder of random files.
"""
import os
import shutil

import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from cp_estimator.bags import reader as bag_io  # noqa: E402
from cp_estimator.bags.reader import (BagCorruptError, BagNotFoundError,  # noqa: E402
                                 MissingTopicsError, NotABagError, TopicTypeError, open_bag)
from cp_msgs_py import bag as cp_bag  # noqa: E402
from cp_msgs_py import imu, position, topics  # noqa: E402

N = 3000                     # IMU samples per topic (1.5 s at 2 kHz)
PERIOD = topics.SAMPLE_PERIOD_NS
T0 = 1_700_000_000_000_000_000


def _messages(n=N, with_position=True):
    """(topic, type, log time, CDR) in time order, as a recorder would receive them."""
    body = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID)
    axle = imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID)
    pos = position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID)
    out = []
    for k in range(n):
        t = T0 + k * PERIOD
        out.append((topics.BODY_IMU_TOPIC, topics.IMU_TYPE, t + 1000, body.pack(k, 0.01 * k)))
        out.append((topics.AXLE_IMU_TOPIC, topics.IMU_TYPE, t + 2000, axle.pack(k, -0.01 * k)))
        if with_position and k % topics.POSITION_DECIMATION == 0:
            out.append((topics.POSITION_TOPIC, topics.POSITION_TYPE, t + 3000,
                        pos.pack(k, 0.001 * k)))
    return out


def write_rosbags(path, msgs, crc=False):
    """With rosbags' Writer (no chunk CRC) or, crc=True, the recorder's CRC variant."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    if crc:
        Writer = bag_io.crc_writer_class()  # noqa: N806
    conns = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for topic, typ, t, data in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=cp_bag.typestore(),
                                                offered_qos_profiles=cp_bag.offered_qos(topic)
                                                if topic in topics.BY_NAME else [])
            w.write(conns[topic], t, data)
    return path


def write_mcap_lib(path, msgs, compression='zstd', chunk_size=64 * 1024, metadata=True):
    """A rosbag2-style bag written by the mcap library (CRCs on), with metadata.yaml."""
    from mcap.writer import CompressionType, Writer
    os.makedirs(path)
    fname = os.path.join(path, os.path.basename(path) + '_0.mcap')
    comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
            'none': CompressionType.NONE}[compression]
    counts = {}
    with open(fname, 'wb') as f:
        w = Writer(f, chunk_size=chunk_size, compression=comp)
        w.start(profile='ros2', library='libmcap test')
        schemas, chans = {}, {}
        for topic, typ, t, data in msgs:
            if typ not in schemas:
                schemas[typ] = w.register_schema(typ, 'ros2msg',
                                                 cp_bag.msgdef(typ).encode())
            if topic not in chans:
                chans[topic] = w.register_channel(topic, 'cdr', schemas[typ], metadata={
                    'offered_qos_profiles': '', 'topic_type_hash': cp_bag.type_hash(typ)})
            w.add_message(chans[topic], log_time=t, data=data, publish_time=t)
            counts[(topic, typ)] = counts.get((topic, typ), 0) + 1
        w.finish()
    if metadata:
        lines = ['rosbag2_bagfile_information:', '  version: 9', '  storage_identifier: mcap',
                 f'  relative_file_paths: [{os.path.basename(fname)}]',
                 f'  message_count: {sum(counts.values())}',
                 '  topics_with_message_count:']
        for (topic, typ), n in counts.items():
            lines += ['    - topic_metadata:', f'        name: {topic}', f'        type: {typ}',
                      '        serialization_format: cdr', '        offered_qos_profiles: []',
                      f'      message_count: {n}']
        lines += ["  compression_format: ''", "  compression_mode: ''"]
        with open(os.path.join(path, 'metadata.yaml'), 'w') as f:
            f.write('\n'.join(lines) + '\n')
    return fname



def write_bag(path, msgs, writer, chunk_size=64 * 1024):
    """A bag of ``msgs`` by one of the writers the tests use: 'rosbags', 'recorder' (rosbags
    with chunk CRCs, as the recorder writes) or 'mcap-<compression>' (the mcap library)."""
    if writer in ('rosbags', 'recorder'):
        write_rosbags(path, msgs, crc=writer == 'recorder')
    else:
        write_mcap_lib(path, msgs, compression=writer.split('-')[1], chunk_size=chunk_size)

def _mcap_of(bagdir):
    (name,) = [f for f in os.listdir(bagdir) if f.endswith('.mcap')]
    return os.path.join(bagdir, name)


def _read_all(path, **kw):
    with open_bag(path, **kw) as bag:
        msgs = list(bag.messages())
        return bag, msgs


# --- good bags -------------------------------------------------------------------------

@pytest.mark.parametrize('writer', ['rosbags', 'recorder', 'mcap-zstd', 'mcap-lz4', 'mcap-none'])
def test_reads_good_bags_from_either_writer(tmp_path, writer):
    msgs = _messages()
    path = str(tmp_path / 'bag')
    write_bag(path, msgs, writer)
    bag, got = _read_all(path, strict=True)
    assert bag.problems == []
    assert bag.counts()[topics.BODY_IMU_TOPIC] == N
    assert bag.counts()[topics.POSITION_TOPIC] == N // topics.POSITION_DECIMATION
    assert len(got) == len(msgs)
    assert [(m.topic, m.log_time_ns, m.data) for m in got] == [(t, lt, d) for t, _, lt, d in msgs]
    assert bag.topics[topics.BODY_IMU_TOPIC].type_name == topics.IMU_TYPE
    assert 'MSG: std_msgs/Header' in bag.topics[topics.BODY_IMU_TOPIC].msgdef


def test_chosen_topics_time_order_and_deserialised(tmp_path):
    path = write_rosbags(str(tmp_path / 'bag'), _messages())
    with open_bag(path) as bag:
        got = list(bag.messages([topics.AXLE_IMU_TOPIC], raw=False))
        assert len(got) == N
        assert all(m.topic == topics.AXLE_IMU_TOPIC for m in got)
        times = [m.log_time_ns for m in got]
        assert times == sorted(times)
        assert got[10].data.linear_acceleration.z == pytest.approx(-0.1 + topics.STANDARD_GRAVITY)
        assert bag.topics[topics.BODY_IMU_TOPIC].offered_qos_profiles[0]['reliability'] == \
            'reliable'


def test_bare_mcap_and_dir_without_metadata(tmp_path):
    fname = write_mcap_lib(str(tmp_path / 'bag'), _messages(), metadata=False)
    bag, got = _read_all(fname, strict=True)
    assert len(got) == len(_messages())
    bag, got = _read_all(str(tmp_path / 'bag'), strict=True)
    assert len(got) == len(_messages())


def test_garbage_metadata_yaml_falls_back_to_the_mcap(tmp_path):
    path = write_rosbags(str(tmp_path / 'bag'), _messages())
    with open(os.path.join(path, 'metadata.yaml'), 'w') as f:
        f.write('{{{ not yaml ::')
    bag, got = _read_all(path)
    assert len(got) == len(_messages())
    assert 'metadata.yaml' in bag.problems[0]


# --- bad inputs ------------------------------------------------------------------------

def _one_line(exc):
    text = str(exc.value)
    assert text and '\n' not in text and 'Traceback' not in text
    return text


def test_missing_path(tmp_path):
    with pytest.raises(BagNotFoundError) as exc:
        open_bag(tmp_path / 'nope')
    assert 'no such file' in _one_line(exc)


def test_folder_that_is_not_a_bag(tmp_path):
    d = tmp_path / 'junk'
    d.mkdir()
    (d / 'notes.txt').write_text('hello')
    (d / 'data.bin').write_bytes(os.urandom(5000))
    with pytest.raises(NotABagError) as exc:
        open_bag(d)
    assert 'not a bag' in _one_line(exc)


@pytest.mark.parametrize('name', ['garbage.mcap', 'garbage.bin'])
def test_garbage_file(tmp_path, name):
    f = tmp_path / name
    f.write_bytes(os.urandom(10000))
    with pytest.raises(NotABagError) as exc:
        open_bag(f)
    assert 'not an MCAP' in _one_line(exc)
    d = tmp_path / 'dir'
    d.mkdir()
    shutil.copy(f, d / 'x.mcap')
    with pytest.raises(NotABagError):
        open_bag(d)


@pytest.mark.parametrize('writer', ['rosbags', 'mcap-zstd'])
def test_truncated_mcap(tmp_path, writer):
    msgs = _messages()
    path = str(tmp_path / 'bag')
    if writer == 'rosbags':
        write_rosbags(path, msgs)
    else:
        write_mcap_lib(path, msgs, compression='zstd')
    fname = _mcap_of(path)
    size = os.path.getsize(fname)
    with open(fname, 'r+b') as f:
        f.truncate(size // 2)
    with pytest.raises(BagCorruptError) as exc:
        open_bag(path, strict=True)
    assert 'truncated' in _one_line(exc)
    # tolerant (default): the complete messages before the cut, in order, and a report
    bag, got = _read_all(path)
    assert bag.problems and any('truncated' in p for p in bag.problems)
    assert 0.3 * len(msgs) < len(got) < 0.6 * len(msgs)
    assert [(m.topic, m.log_time_ns, m.data) for m in got] == \
        [(t, lt, d) for t, _, lt, d in msgs[:len(got)]]
    # cut inside the first records: nothing readable is a clear error
    with open(fname, 'r+b') as f:
        f.truncate(30)
    with pytest.raises(BagCorruptError) as exc:
        open_bag(path)
    _one_line(exc)
    with open(fname, 'r+b') as f:
        f.truncate(0)
    with pytest.raises(BagCorruptError) as exc:
        open_bag(path)
    _one_line(exc)


def _chunks(fname):
    """[(file offset, messages)] of the chunks of an MCAP."""
    scan = bag_io.McapScan(bag_io.Path(fname), full_scan=True)
    out = [(c.offset, len(bag_io.decode_chunk(scan, c)[0])) for c in scan.chunks]
    scan.close()
    return out


@pytest.mark.parametrize('writer', ['rosbags', 'recorder', 'mcap-none', 'mcap-zstd'])
@pytest.mark.parametrize('where', ['chunk_header', 'chunk_data'])
def test_damage_in_the_middle(tmp_path, writer, where):
    msgs = _messages()
    path = str(tmp_path / 'bag')
    write_bag(path, msgs, writer)
    fname = _mcap_of(path)
    chunks = _chunks(fname)
    assert len(chunks) >= 3
    bad, n_bad = chunks[len(chunks) // 2]
    n_first = sum(n for off, n in chunks if off < bad)
    with open(fname, 'r+b') as f:
        if where == 'chunk_header':
            f.seek(bad)
            f.write(b'\xff' * 16)           # opcode + length destroyed
        elif writer == 'rosbags':
            # rosbags writes no chunk CRC: only damage to the record framing is detectable
            f.seek(bad + 9 + 28 + 4 + 8)
            f.write(b'\xee' * 16)
        else:
            f.seek(bad + 200)
            f.write(os.urandom(64))         # inside the records / compressed data: CRC
    with pytest.raises(BagCorruptError) as exc:  # strict: at open or when reading it
        with open_bag(path, strict=True) as bag:
            list(bag.messages())
    _one_line(exc)
    for full_scan in (False, True):
        with open_bag(path, full_scan=full_scan) as bag:
            got = list(bag.messages())
            assert bag.problems, 'damage must be reported'
        expected = [(t, lt, d) for t, _, lt, d in msgs]
        got_t = [(m.topic, m.log_time_ns, m.data) for m in got]
        # everything before the damaged chunk, complete and in order ...
        assert got_t[:n_first] == expected[:n_first]
        # ... nothing that was not written, at most the damaged chunk lost, the chunks
        # after the damage recovered
        assert set(got_t) <= set(expected)
        assert len(expected) - n_bad <= len(got_t) < len(expected)
        assert got_t[-1] == expected[-1]


def test_bag_without_imu_topics(tmp_path):
    only_pos = [m for m in _messages() if m[0] == topics.POSITION_TOPIC]
    path = write_rosbags(str(tmp_path / 'bag'), only_pos)
    with pytest.raises(MissingTopicsError) as exc:
        open_bag(path)
    text = _one_line(exc)
    assert topics.BODY_IMU_TOPIC in text and topics.AXLE_IMU_TOPIC in text
    with open_bag(path, required=()) as bag:   # still readable when nothing is required
        assert bag.counts()[topics.POSITION_TOPIC] == len(only_pos)


def test_topic_of_the_wrong_type(tmp_path):
    msgs = _messages(200, with_position=False)
    f64 = cp_bag.serialize(cp_bag.typestore().types['std_msgs/msg/Float64'](data=1.0))
    msgs = [(t, 'std_msgs/msg/Float64', lt, f64) if t == topics.BODY_IMU_TOPIC else (t, ty, lt, d)
            for t, ty, lt, d in msgs]
    path = write_rosbags(str(tmp_path / 'bag'), msgs)
    with pytest.raises(TopicTypeError) as exc:
        open_bag(path)
    text = _one_line(exc)
    assert 'std_msgs/msg/Float64' in text and topics.IMU_TYPE in text
    with open_bag(path, required=[topics.AXLE_IMU_TOPIC]) as bag:
        with pytest.raises(TopicTypeError):
            list(bag.messages([topics.BODY_IMU_TOPIC]))


def test_unknown_type_deserialised_from_the_bags_schema(tmp_path):
    from mcap.writer import Writer
    fname = str(tmp_path / 'custom.mcap')
    definition = 'float64 value\nstring label\n'
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(definition, 'my_pkg/msg/Thing'))
    data = bytes(store.serialize_cdr(store.types['my_pkg/msg/Thing'](value=2.5, label='ok'),
                                     'my_pkg/msg/Thing'))
    with open(fname, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('my_pkg/msg/Thing', 'ros2msg', definition.encode())
        cid = w.register_channel('/thing', 'cdr', sid)
        w.add_message(cid, log_time=5, data=data, publish_time=5)
        w.finish()
    with open_bag(fname, required=()) as bag:
        (m,) = list(bag.messages(raw=False))
    assert m.msgtype == 'my_pkg/msg/Thing' and m.data.value == 2.5 and m.data.label == 'ok'


def test_unchunked_mcap(tmp_path):
    from mcap.writer import Writer
    fname = str(tmp_path / 'flat.mcap')
    msgs = _messages(100, with_position=False)
    with open(fname, 'wb') as f:
        w = Writer(f, use_chunking=False)
        w.start(profile='ros2', library='test')
        sid = w.register_schema(topics.IMU_TYPE, 'ros2msg', cp_bag.msgdef(topics.IMU_TYPE).encode())
        chans = {t: w.register_channel(t, 'cdr', sid) for t in topics.BY_NAME
                 if t in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)}
        for t, _, lt, d in msgs:
            w.add_message(chans[t], log_time=lt, data=d, publish_time=lt)
        w.finish()
    bag, got = _read_all(fname, strict=True)
    assert [m.data for m in got] == [d for *_, d in msgs]
