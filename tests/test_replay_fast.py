"""The columnar replay path gives exactly what the per-message path gives.

* ``imu_stamp_z_columns`` (vectorised) equals ``imu_stamp_z_cdr`` on every message, whatever
  the frame id; irregular messages (big-endian, XCDR2, truncated) are left to the parser.
* ``Bag.columns`` holds the messages of ``Bag.messages`` - same order, log times, bytes - for
  bags of every writer, several files, unchunked files and damaged bags, with the same
  ``problems`` (and the same strict-mode error).
* ``CrossingSegmenter.add_imu_batch`` leaves the segmenter as ``add_imu`` per sample does:
  same segments for clean and broken data (the cases of test_segmentation), same samples and
  counters, however the samples are split into batches.
* ``replay_bag`` (columns + batches) equals the reference per-message loop - what the live
  node does with the same messages in the same order - report for report, array for array.
"""
import functools
import math
import os
import struct

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from test_bag_io import _mcap_of, _messages, write_bag, write_mcap_lib, write_rosbags  # noqa: E402
from test_segmentation import FS, stream_messages  # noqa: E402
from test_segmentation import feed as feed_single  # noqa: E402

from cp_estimator.bags import reader as bag_io  # noqa: E402
from cp_estimator.bags.reader import BagCorruptError, imu_stamp_z_columns, open_bag  # noqa: E402
from cp_estimator.fusion.monitor import BridgeMonitor  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.commands.replay import replay_bag  # noqa: E402
from cp_estimator.crossing.segmentation import CrossingSegmenter, SegmenterConfig  # noqa: E402
from cp_msgs_py import imu, position, topics  # noqa: E402
from cp_msgs_py.imu import imu_stamp_xyz, imu_stamp_z_cdr  # noqa: E402
from cp_msgs_py.modes import parse_bridge_modes_by_id  # noqa: E402
from cp_msgs_py.position import parse_position  # noqa: E402

IMU_TOPICS = (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)
T0 = 1_765_000_000 * 1_000_000_000


# --- helpers ---------------------------------------------------------------------------

def imu_cdr(stamp_ns, z, frame_id='imu', order='<', align=8, encapsulation=None):
    """Imu CDR bytes in any byte order / alignment (the rmw writers only use CDR_LE)."""
    enc = encapsulation if encapsulation is not None else {
        ('<', 8): 0x0001, ('>', 8): 0x0000, ('<', 4): 0x0007, ('>', 4): 0x0006}[(order, align)]
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    raw = frame_id.encode() + b'\x00'
    body = struct.pack(order + 'iII', sec, nanosec, len(raw)) + raw
    body += b'\x00' * ((-len(body)) % align)
    doubles = [0.0] * 37
    doubles[4] = -1.0                   # orientation_covariance[0]
    doubles[17] = -1.0                  # angular_velocity_covariance[0]
    doubles[27] = z                     # linear_acceleration.z
    body += struct.pack(order + '37d', *doubles)
    return struct.pack('>H', enc) + b'\x00\x00' + body


def recorder_bag(path, speed=5.0, crossings=1, frame_ids=None, writer='recorder', seed=0,
                 gap_s=1.0, chunk_size=64 * 1024, extra=(), max_latency_ns=300_000):
    """A bag of `crossings` passes of the default 15 m bridge, receive-ordered log times."""
    rng = np.random.default_rng(seed)
    body_w = imu.ImuCdrWriter(frame_ids[0] if frame_ids else topics.BODY_IMU_FRAME_ID)
    axle_w = imu.ImuCdrWriter(frame_ids[1] if frame_ids else topics.AXLE_IMU_FRAME_ID)
    pos_w = position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID)
    per = int(round((15.0 + 2 * 0.5 * speed) / speed * FS + gap_s * FS))
    n = per * crossings
    t = np.arange(n) / FS
    x = -0.5 * speed + speed * (t % (per / FS))
    body = np.sin(2 * np.pi * 5.6 * t) + 0.1 * rng.standard_normal(n)
    axle = np.cos(2 * np.pi * 5.6 * t) + 0.3 * rng.standard_normal(n)
    lat = rng.integers(30_000, max_latency_ns, size=(3, n))
    msgs = []
    for k in range(n):
        s = T0 + k * topics.SAMPLE_PERIOD_NS
        msgs.append((topics.BODY_IMU_TOPIC, topics.IMU_TYPE, s + int(lat[0, k]),
                     body_w.pack(s, float(body[k]))))
        msgs.append((topics.AXLE_IMU_TOPIC, topics.IMU_TYPE, s + int(lat[1, k]),
                     axle_w.pack(s, float(axle[k]))))
        if k % topics.POSITION_DECIMATION == 0:
            msgs.append((topics.POSITION_TOPIC, topics.POSITION_TYPE, s + int(lat[2, k]),
                         pos_w.pack(s, float(x[k]))))
    msgs.extend(extra)
    msgs.sort(key=lambda m: m[2])
    write_bag(path, msgs, writer, chunk_size=chunk_size)
    return msgs


def column_rows(bag, wanted=None):
    """[(topic, log time, (stamp, z) or bytes)] of Bag.columns."""
    rows = []
    for block in bag.columns(wanted):
        assert isinstance(block, bag_io.MessageColumns)
        assert block.rows == block.topic.size == block.log_time_ns.size == len(block.data)
        for i in range(block.rows):
            topic = block.topics[block.topic[i]]
            if block.parsed[i]:
                assert topic in IMU_TOPICS and block.data[i] is None
                rows.append((topic, int(block.log_time_ns[i]),
                             (int(block.stamp_ns[i]), float(block.z[i]))))
            else:
                rows.append((topic, int(block.log_time_ns[i]), block.data[i]))
    return rows


def message_rows(bag, wanted=None):
    """The same rows from Bag.messages and the per-message parser."""
    rows = []
    for m in bag.messages(wanted):
        value = m.data
        if m.topic in IMU_TOPICS:
            try:
                value = imu_stamp_z_cdr(m.data)
            except (struct.error, ValueError):
                pass
        rows.append((m.topic, m.log_time_ns, value))
    return rows


def same_rows(a, b):
    """Row lists equal, NaN z equal to NaN z."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if x != y:
            assert x[:2] == y[:2] and isinstance(x[2], tuple) and isinstance(y[2], tuple), (x, y)
            assert x[2][0] == y[2][0] and math.isnan(x[2][1]) and math.isnan(y[2][1]), (x, y)
    return True


def reference_replay(path, config):
    """The per-message replay loop (replay_bag before the columnar path; the live node's
    callbacks do the same with the messages in the same order)."""
    segmenter = CrossingSegmenter(config.segmenter)
    monitor = BridgeMonitor.from_config(config)
    results, modes, states, events, modes_by_id = [], [], [], [], {}
    counts = {"body": 0, "axle": 0, "rear_body": 0, "rear_axle": 0, "position": 0, "fix": 0, "temperature": 0}
    modes_per_crossing = []
    stream_of = {topics.BODY_IMU_TOPIC: "body", topics.AXLE_IMU_TOPIC: "axle"}

    def handle(segments):
        for segment in segments:
            outcome, state = monitor.process(segment)
            results.append((outcome.report, outcome.estimate))
            states.append(state)
            events.append(list(monitor.events))
            modes_per_crossing.append(modes)

    with open_bag(path) as bag:
        wanted = [t for t in (*IMU_TOPICS, topics.POSITION_TOPIC, topics.BRIDGE_MODES_TOPIC)
                  if t in bag.topics]
        for msg in bag.messages(wanted, raw=True):
            stream = stream_of.get(msg.topic)
            if stream is not None:
                stamp_ns, x, y, z = imu_stamp_xyz(msg.data)
                segmenter.add_imu(stream, stamp_ns, (x, y, z))
                counts[stream] += 1
            elif msg.topic == topics.POSITION_TOPIC:
                p = parse_position(msg.data)
                counts["position"] += 1
                handle(segmenter.add_position(p.stamp_ns, p.bridge_id, p.x_m))
            elif msg.topic == topics.BRIDGE_MODES_TOPIC:
                from cp_msgs_py.bag import deserialize
                bridge_id, modes = parse_bridge_modes_by_id(
                    deserialize(msg.data, topics.BRIDGE_MODES_TYPE))
                modes_by_id[bridge_id] = modes
        handle(segmenter.flush())
        problems = list(bag.problems)
    return results, {"counts": counts, "bridge_modes_hz": modes,
                     "bridge_modes_by_id": modes_by_id, "problems": problems,
                     "bridge_modes_per_crossing": modes_per_crossing, "vehicles": [""], "states": states,
                     "events": events}


def same_value(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def assert_same_replay(got, want):
    (res_a, info_a), (res_b, info_b) = got, want
    info_a, info_b = dict(info_a), dict(info_b)
    info_a.pop("evidence", None)     # arrays: the states fused from them are compared instead
    states_a, states_b = info_a.pop("states"), info_b.pop("states")
    assert info_a == info_b
    assert len(states_a) == len(states_b)
    for sa, sb in zip(states_a, states_b):
        da, db = sa.to_dict(), sb.to_dict()
        assert da.keys() == db.keys()
        for k in da:
            assert same_value(da[k], db[k]), (k, da[k], db[k])
    assert len(res_a) == len(res_b)
    for (ra, ea), (rb, eb) in zip(res_a, res_b):
        da, db = ra.to_dict(), rb.to_dict()
        assert da.keys() == db.keys()
        for k in da:
            assert same_value(da[k], db[k]), (k, da[k], db[k])
        assert (ea is None) == (eb is None)
        if ea is not None:
            for name in ('t_s', 'body_acc_mps2', 'axle_acc_mps2', 'cp_acc_mps2'):
                np.testing.assert_array_equal(getattr(ea, name), getattr(eb, name))


# --- vectorised IMU extraction -----------------------------------------------------------

@pytest.mark.parametrize('frame_id', ['', 'a', 'imu', 'vehicle_body_imu', 'x' * 7, 'y' * 8,
                                      'z' * 13, 'ü' * 5, 'f' * 300])
def test_vectorised_imu_fields_equal_the_parser(frame_id):
    rng = np.random.default_rng(len(frame_id))
    w = imu.ImuCdrWriter(frame_id)
    stamps = T0 + rng.integers(-10**12, 10**12, 500)
    stamps[:3] = [0, 1, 2**31 * 10**9 - 1]
    values = rng.standard_normal(500) * 50
    values[:4] = [np.nan, np.inf, -np.inf, -0.0]
    msgs = [w.pack(int(s), float(v)) for s, v in zip(stamps, values)]
    # in one buffer at arbitrary (unaligned) offsets, as in a chunk
    buf, starts = b'', []
    for k, m in enumerate(msgs):
        buf += b'\xaa' * (k % 11)
        starts.append(len(buf))
        buf += m
    st, z, ok = imu_stamp_z_columns(buf, np.array(starts, np.int64),
                                    np.array([len(m) for m in msgs], np.int64))
    assert ok.all()
    for i, m in enumerate(msgs):
        s_ref, z_ref = imu_stamp_z_cdr(m)
        assert st[i] == s_ref
        assert struct.pack('<d', z[i]) == struct.pack('<d', z_ref)


@pytest.mark.parametrize('pad', [0, 3, 8])
def test_vectorised_imu_vector_equals_the_parser(pad):
    """x, y, z of linear_acceleration (the tilted-mount path), at aligned and unaligned offsets."""
    from cp_estimator.bags.columns import imu_stamp_xyz_columns
    rng = np.random.default_rng(pad)
    w = imu.ImuCdrWriter('vehicle_axle_imu')
    vec = rng.standard_normal((200, 3)) * 9.81
    msgs = [w.pack_vector(T0 + k * 500_000, *v) for k, v in enumerate(vec.tolist())]
    buf, starts = b'', []
    for m in msgs:
        buf += b'\x55' * pad
        starts.append(len(buf))
        buf += m
    st, xyz, ok = imu_stamp_xyz_columns(buf, np.array(starts, np.int64),
                                        np.array([len(m) for m in msgs], np.int64))
    assert ok.all()
    for i, m in enumerate(msgs):
        s_ref, *v_ref = imu.imu_stamp_xyz_cdr(m)
        assert st[i] == s_ref and list(xyz[i]) == v_ref


def test_irregular_imu_messages_are_left_to_the_parser():
    good = imu_cdr(T0 + 5, 1.5, 'body')
    msgs = [good, imu_cdr(T0 + 6, 2.5, 'body', order='>'), imu_cdr(T0 + 7, 3.5, 'b', align=4),
            imu_cdr(T0 + 8, 4.5, 'body', order='>', align=4), good[:100], good[:15], b'',
            imu_cdr(T0 + 9, 5.5, 'body', encapsulation=0x0003), good + b'\x00' * 9]
    assert imu_stamp_z_cdr(msgs[1]) == (T0 + 6, 2.5)     # the parser reads them all
    assert imu_stamp_z_cdr(msgs[2]) == (T0 + 7, 3.5)
    buf = b''.join(msgs)
    starts = np.cumsum([0] + [len(m) for m in msgs[:-1]]).astype(np.int64)
    st, z, ok = imu_stamp_z_columns(buf, starts, np.array([len(m) for m in msgs], np.int64))
    assert ok.tolist() == [True, False, False, False, False, False, False, False, True]
    assert (st[0], z[0]) == imu_stamp_z_cdr(good) and (st[8], z[8]) == imu_stamp_z_cdr(good)


def test_irregular_imu_messages_in_a_bag(tmp_path):
    """Big-endian / XCDR2 messages come parsed (per message), broken ones as bytes - and
    replay fails on a broken one exactly as the per-message loop does."""
    msgs = _messages(400, with_position=False)
    odd = {50: imu_cdr(T0, 1.0, 'be', order='>'), 51: imu_cdr(T0 + 1, 2.0, 'x2', align=4),
           120: b'\x00\x01\x00\x00' + b'\x00' * 20}
    msgs = [(t, ty, lt, odd.get(i, d)) for i, (t, ty, lt, d) in enumerate(msgs)]
    path = write_rosbags(str(tmp_path / 'bag'), msgs)
    with open_bag(path) as bag:
        got, want = column_rows(bag), message_rows(bag)
    assert same_rows(got, want)
    assert got[50][2] == (T0, 1.0) and got[51][2] == (T0 + 1, 2.0)
    assert got[120][2] == odd[120]
    config = build_configs({})
    with pytest.raises(struct.error) as fast:
        replay_bag(path, config)
    with pytest.raises(struct.error) as ref:
        reference_replay(path, config)
    assert str(fast.value) == str(ref.value)


# --- Bag.columns == Bag.messages ----------------------------------------------------------

@pytest.mark.parametrize('writer', ['rosbags', 'recorder', 'mcap-zstd', 'mcap-lz4', 'mcap-none'])
def test_columns_equal_messages_on_good_bags(tmp_path, writer):
    path = str(tmp_path / 'bag')
    recorder_bag(path, speed=10.0, writer=writer, frame_ids=('body', 'vehicle_axle_imu'))
    with open_bag(path, strict=True) as bag:
        got = column_rows(bag)
        assert same_rows(got, message_rows(bag))
        wanted = [topics.AXLE_IMU_TOPIC, topics.POSITION_TOPIC]
        assert same_rows(column_rows(bag, wanted), message_rows(bag, wanted))
        assert bag.problems == []
    assert sum(1 for r in got if isinstance(r[2], tuple)) == sum(1 for r in got
                                                                 if r[0] in IMU_TOPICS)


def test_columns_of_several_files_unchunked_and_overlapping(tmp_path):
    """Two .mcap files whose chunks overlap in time, plus an unchunked file; ties in log
    time between files."""
    from mcap.writer import Writer
    from cp_msgs_py import bag as cp_bag
    d = tmp_path / 'multi'
    d.mkdir()
    msgs = _messages(1500)
    parts = [msgs[0::2], msgs[1::2]]
    parts[1] = [(t, ty, lt - (lt % 7000), dd) for t, ty, lt, dd in parts[1]]  # ties, overlap
    for i, part in enumerate(parts + [msgs[::5]]):
        with open(d / f'part_{i}.mcap', 'wb') as f:
            w = Writer(f, chunk_size=8 * 1024, use_chunking=i < 2)
            w.start(profile='ros2', library='test')
            sids, cids = {}, {}
            for topic, typ, lt, data in part:
                if typ not in sids:
                    sids[typ] = w.register_schema(typ, 'ros2msg', cp_bag.msgdef(typ).encode())
                if topic not in cids:
                    cids[topic] = w.register_channel(topic, 'cdr', sids[typ])
                w.add_message(cids[topic], log_time=lt, data=data, publish_time=lt)
            w.finish()
    with open_bag(d, strict=True) as bag:
        assert len(bag.scans) == 3
        assert same_rows(column_rows(bag), message_rows(bag))


@pytest.mark.parametrize('writer', ['rosbags', 'recorder', 'mcap-none', 'mcap-zstd'])
@pytest.mark.parametrize('where', ['chunk_header', 'chunk_data', 'message_index', 'truncated'])
def test_columns_equal_messages_on_damaged_bags(tmp_path, writer, where):
    msgs = _messages()
    path = str(tmp_path / 'bag')
    write_bag(path, msgs, writer)
    fname = _mcap_of(path)
    scan = bag_io.McapScan(bag_io.Path(fname), full_scan=True)
    chunks = list(scan.chunks)
    scan.close()
    bad = chunks[len(chunks) // 2]
    with open(fname, 'r+b') as f:
        if where == 'chunk_header':
            f.seek(bad.offset)
            f.write(b'\xff' * 16)
        elif where == 'chunk_data' and writer == 'mcap-zstd':
            f.seek(bad.data_offset + 40)
            f.write(os.urandom(64))
        elif where == 'chunk_data':
            # uncompressed: the length of a message record in the middle of the chunk
            f.seek(bad.data_offset)
            records = f.read(bad.full_len)
            pos = 0
            while pos < len(records) // 2:
                pos += 9 + struct.unpack_from('<Q', records, pos + 1)[0]
            f.seek(bad.data_offset + pos + 1)
            f.write(struct.pack('<Q', 10**6))
        elif where == 'message_index':
            # the index after the chunk is wrong: the records decide, not the index
            f.seek(bad.data_offset + bad.full_len + 9 + 6 + 16 * 3 + 8)
            f.write(struct.pack('<Q', 12345))
        else:
            f.truncate(bad.data_offset + bad.full_len // 2)
    for full_scan in (False, True):
        with open_bag(path, full_scan=full_scan) as a, open_bag(path, full_scan=full_scan) as b:
            assert same_rows(column_rows(a), message_rows(b))
            assert a.problems == b.problems
            if where != 'message_index':
                assert a.problems
    for full_scan in (False, True):   # strict: the same error, from open or while reading
        errors = []
        for read in (column_rows, message_rows):
            try:
                with open_bag(path, strict=True, full_scan=full_scan) as bag:
                    read(bag)
                errors.append(None)
            except BagCorruptError as exc:
                errors.append(str(exc))
        assert errors[0] == errors[1]


def test_chunk_index_start_later_than_its_messages(tmp_path):
    """A foreign writer's chunk index with a wrong start time: the order stays messages()'s."""
    msgs = _messages(2000)
    path = str(tmp_path / 'bag')
    write_mcap_lib(path, msgs, compression='none', chunk_size=16 * 1024)
    with open_bag(path) as bag:
        for ref in bag.scans[0].chunks[1::2]:
            ref.start += 3 * topics.SAMPLE_PERIOD_NS
        assert same_rows(column_rows(bag), message_rows(bag))


# --- add_imu_batch == add_imu per sample --------------------------------------------------

def feed_batched(seg, msgs, rng, max_batch=40):
    """Like test_segmentation.feed, the IMU samples between two position messages given as
    batches of random sizes (per stream; the streams do not interact between positions)."""
    out = []
    pending = {"body": ([], []), "axle": ([], [])}

    def drain():
        for name, (st, va) in pending.items():
            i = 0
            while i < len(st):
                k = int(rng.integers(1, max_batch + 1))
                seg.add_imu_batch(name, np.array(st[i:i + k], dtype=np.int64),
                                  np.array(va[i:i + k], dtype=float))
                i += k
            st.clear()
            va.clear()
    for kind, ns, payload in msgs:
        if kind == "pos":
            drain()
            out += seg.add_position(ns, *payload)
        else:
            pending[kind][0].append(ns)
            pending[kind][1].append(payload)
    drain()
    return out + seg.flush()


def assert_same_segments(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.bridge_id, x.crossing_index, x.problems, dict(x.stats)) == \
            (y.bridge_id, y.crossing_index, y.problems, dict(y.stats))
        for v, w in ((x.t_enter_s, y.t_enter_s), (x.t_exit_s, y.t_exit_s), (x.speed_mps, y.speed_mps)):
            assert same_value(v, w)
        np.testing.assert_array_equal(x.t_s, y.t_s)
        np.testing.assert_array_equal(x.body, y.body)
        np.testing.assert_array_equal(x.axle, y.axle)


def assert_same_state(a, b):
    for name in a.streams:
        sa, sb = a.streams[name], b.streams[name]
        assert (sa.latest_ns, sa.out_of_order, sa.duplicates) == \
            (sb.latest_ns, sb.out_of_order, sb.duplicates)
        assert len(sa.samples) == len(sb.samples)
        assert all(p[0] == q[0] and np.array_equal(p[1], q[1], equal_nan=True)
                   for p, q in zip(sa.samples, sb.samples))


def _broken_cases():
    """The message sequences of test_segmentation, clean and broken (each a new list)."""
    return {name: list(msgs) for name, msgs in _broken_case_lists().items()}


@functools.lru_cache(maxsize=1)
def _broken_case_lists():
    cases = {"clean": stream_messages(speed=5.0)}
    msgs = stream_messages(speed=5.0)
    imu_msgs = [m for m in msgs if m[0] != "pos"]
    pos = [m for m in msgs if m[0] == "pos"]
    cases["position_late"] = sorted(imu_msgs + pos, key=lambda m: m[1] + (int(0.3e9) if m[0] == "pos" else 0))
    cases["imu_late"] = sorted(msgs, key=lambda m: m[1] + (int(2.0e9) if m[0] != "pos" else 0))
    cases["two_passes"] = stream_messages(t0=0.0) + stream_messages(t0=10.0)
    mid = int(1.9e9)
    cases["gap"] = [m for m in msgs if m[0] == "pos" or not (mid <= m[1] < mid + int(0.02e9))]
    cases["no_axle"] = [m for m in stream_messages() if m[0] != "axle"]
    nan = stream_messages()
    i = next(k for k, m in enumerate(nan) if m[0] == "body" and m[1] > 1.5e9)
    nan[i] = ("body", nan[i][1], float("nan"))
    cases["nan"] = nan
    dup = stream_messages()
    j = next(k for k, m in enumerate(dup) if m[0] == "axle" and m[1] > 1.5e9)
    dup.insert(j + 1, dup[j])
    cases["duplicate"] = dup
    swapped = stream_messages()
    k = next(k for k, m in enumerate(swapped) if m[0] == "body" and m[1] > 1.5e9)
    k2 = next(n for n in range(k + 1, len(swapped)) if swapped[n][0] == "body")
    swapped[k], swapped[k2] = swapped[k2], swapped[k]
    cases["out_of_order"] = swapped
    stop = int(2.0e9)
    cases["cut_short"] = [m for m in msgs if m[0] != "pos" or m[1] < stop]
    cases["backwards"] = [m if m[0] != "pos" or m[1] < stop else ("pos", m[1], ("sim_bridge", 3.0))
                          for m in msgs]
    cases["unknown_bridge"] = stream_messages(bridge="elsewhere")
    two = stream_messages(t0=0.0) + stream_messages(t0=10.0)
    cases["joined_mid_crossing"] = [m for m in two if m[1] > 1.5e9]
    # disorder off the bridge (counted, then reset) and duplicates right at entry / exit
    rng = np.random.default_rng(3)
    messy = stream_messages(speed=5.0)
    for _ in range(60):
        a = int(rng.integers(0, len(messy) - 30))
        b = a + int(rng.integers(1, 30))
        messy[a], messy[b] = messy[b], messy[a]
    for _ in range(40):
        a = int(rng.integers(0, len(messy)))
        if messy[a][0] != "pos":
            messy.insert(a, messy[a])
    cases["messy"] = messy
    return cases


@pytest.mark.parametrize("case", list(_broken_cases()))
def test_batches_give_the_segments_of_per_sample_feeding(case):
    msgs = _broken_cases()[case]
    for max_batch, config in ((1, SegmenterConfig()), (7, SegmenterConfig()),
                              (40, SegmenterConfig()), (5000, SegmenterConfig()),
                              (40, SegmenterConfig(max_crossing_s=1.0))):
        single, batched = CrossingSegmenter(config), CrossingSegmenter(config)
        a = feed_single(single, msgs)
        b = feed_batched(batched, msgs, np.random.default_rng(max_batch), max_batch)
        assert a, case
        assert_same_segments(a, b)
        assert_same_state(single, batched)


def test_batches_mixed_with_single_samples_and_state_looked_at_midway():
    """Batches, single adds and looks at the state in any mix: the same as per sample."""
    msgs = _broken_cases()["messy"] + stream_messages(t0=6.0)
    rng = np.random.default_rng(11)
    single, mixed = CrossingSegmenter(), CrossingSegmenter()
    out_a, out_b = [], []
    buf = {"body": [], "axle": []}
    for n, (kind, ns, payload) in enumerate(msgs):
        if kind == "pos":
            for name, items in buf.items():
                while items:
                    k = int(rng.integers(1, 25))
                    part, items[:k] = items[:k], []
                    if rng.random() < 0.2:
                        for s, v in part:
                            mixed.add_imu(name, s, v)
                    else:
                        mixed.add_imu_batch(name, [s for s, _ in part], [v for _, v in part])
            out_a += single.add_position(ns, *payload)
            out_b += mixed.add_position(ns, *payload)
            if rng.random() < 0.01:
                assert_same_state(single, mixed)
        else:
            single.add_imu(kind, ns, payload)
            buf[kind].append((ns, payload))
    for name, items in buf.items():
        mixed.add_imu_batch(name, [s for s, _ in items], [v for _, v in items])
    assert_same_segments(out_a + single.flush(), out_b + mixed.flush())
    assert_same_state(single, mixed)


def test_batch_argument_checks_and_empty_batch():
    seg = CrossingSegmenter()
    seg.add_imu_batch("body", [], [])
    seg.add_imu_batch("body", np.zeros(0, np.int64), np.zeros(0))
    assert seg.streams["body"].latest_ns is None and not seg.streams["body"].samples
    with pytest.raises(ValueError, match="3 stamps but 2 values"):
        seg.add_imu_batch("body", [1, 2, 3], [1.0, 2.0])
    with pytest.raises(KeyError):
        seg.add_imu_batch("wheel", [1], [1.0])
    stamps = np.array([5, 6, 7], np.int64)
    seg.add_imu_batch("axle", stamps, np.ones(3))
    stamps[:] = 0                      # the caller's array is not kept
    assert [s for s, _ in seg.streams["axle"].samples] == [5, 6, 7]


def test_idle_memory_stays_bounded_with_batches():
    seg = CrossingSegmenter()
    stamps = np.arange(0, 400_000) * topics.SAMPLE_PERIOD_NS
    for a in range(0, stamps.size, 1000):
        seg.add_imu_batch("body", stamps[a:a + 1000], np.zeros(1000))
        s = seg.streams["body"]
        # the buffer holds the margin plus at most one doubling, whatever was fed before
        assert s._t.size <= max(s._MIN_CAPACITY, 4 * (FS * seg.config.margin_s + 1000))
    assert len(seg.streams["body"].samples) == FS * seg.config.margin_s + 1


# --- replay_bag == the per-message loop ---------------------------------------------------

@pytest.fixture(scope='module')
def crossing_bags(tmp_path_factory):
    d = tmp_path_factory.mktemp('replay')
    out = {}
    out['recorder'] = str(d / 'recorder')
    recorder_bag(out['recorder'], speed=5.0, crossings=2)
    out['mcap-zstd'] = str(d / 'zstd')
    recorder_bag(out['mcap-zstd'], speed=7.5, crossings=1, writer='mcap-zstd',
                 frame_ids=('b', 'axle_with_a_long_frame_id'))
    # receive jitter beyond a sample period: samples out of order, crossings invalid
    out['jittery'] = str(d / 'jittery')
    recorder_bag(out['jittery'], speed=10.0, crossings=2, max_latency_ns=900_000, seed=4)
    return out


@pytest.mark.parametrize('name', ['recorder', 'mcap-zstd', 'jittery'])
def test_replay_equals_the_per_message_loop(crossing_bags, name):
    config = build_configs({})
    got = replay_bag(crossing_bags[name], config)
    assert_same_replay(got, reference_replay(crossing_bags[name], config))
    results, info = got
    assert info['problems'] == [] and len(results) == (1 if name == 'mcap-zstd' else 2)
    if name == 'jittery':
        assert all('out of order' in r.reason for r, _ in results)
    else:
        assert all(r.valid for r, _ in results), [r.reason for r, _ in results]


def test_replay_equals_the_per_message_loop_on_a_damaged_bag(crossing_bags, tmp_path):
    import shutil
    path = str(tmp_path / 'damaged')
    shutil.copytree(crossing_bags['recorder'], path)
    fname = _mcap_of(path)
    scan = bag_io.McapScan(bag_io.Path(fname), full_scan=True)
    chunks = list(scan.chunks)
    scan.close()
    with open(fname, 'r+b') as f:      # a CRC'd chunk in the first crossing is lost
        f.seek(chunks[len(chunks) // 4].data_offset + 500)
        f.write(os.urandom(100))
    config = build_configs({})
    got = replay_bag(path, config)
    assert_same_replay(got, reference_replay(path, config))
    results, info = got
    assert info['problems'] and not results[0][0].valid and results[1][0].valid


def _bridge_modes_cdr(freqs, label=None):
    """CDR of a /sim/bridge_modes message, as rosbags writes it (``label``: the dim's)."""
    from cp_msgs_py import bag as cp_bag
    store = cp_bag.typestore()
    dims = [] if label is None else [store.types['std_msgs/msg/MultiArrayDimension'](
        label=label, size=len(freqs), stride=len(freqs))]
    return cp_bag.serialize(store.types[topics.BRIDGE_MODES_TYPE](
        layout=store.types['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0),
        data=np.array(freqs)), topics.BRIDGE_MODES_TYPE)


def test_replay_keeps_modes_per_bridge_id(tmp_path):
    """A route's /sim/bridge_modes (one message per bridge, the id in the label): each crossing
    gets its own bridge's modes, not the latest message's."""
    path = str(tmp_path / 'bag')
    own = _bridge_modes_cdr([5.659, 22.6], f'mode_hz:{topics.DEFAULT_BRIDGE_ID}')
    other = _bridge_modes_cdr([3.39], 'mode_hz:rail_25m')
    recorder_bag(path, speed=10.0, writer='rosbags', crossings=2,
                 extra=[(topics.BRIDGE_MODES_TOPIC, topics.BRIDGE_MODES_TYPE, T0 + 10**9, own),
                        (topics.BRIDGE_MODES_TOPIC, topics.BRIDGE_MODES_TYPE, T0 + 10**9 + 1, other)])
    config = build_configs({})
    results, info = replay_bag(path, config)
    assert info['bridge_modes_by_id'] == {topics.DEFAULT_BRIDGE_ID: [5.659, 22.6], 'rail_25m': [3.39]}
    assert info['bridge_modes_hz'] == [3.39]                 # the latest message, as before
    assert len(results) == 2 and info['bridge_modes_per_crossing'] == [[5.659, 22.6]] * 2


def test_replay_equals_the_per_message_loop_with_bridge_modes(tmp_path):
    modes_msg = _bridge_modes_cdr([5.659, 21.9])
    path = str(tmp_path / 'bag')
    recorder_bag(path, speed=10.0, writer='rosbags',
                 extra=[(topics.BRIDGE_MODES_TOPIC, topics.BRIDGE_MODES_TYPE, T0 + 10**9, modes_msg)])
    config = build_configs({})
    got = replay_bag(path, config)
    assert_same_replay(got, reference_replay(path, config))
    assert got[1]['bridge_modes_hz'][:1] == [5.659]


def test_log_times_beyond_int64(tmp_path):
    """A (foreign or damaged) log time >= 2**63: ordered as messages() orders it."""
    msgs = _messages(300)
    msgs[100] = (msgs[100][0], msgs[100][1], 2**64 - 5, msgs[100][3])
    msgs[200] = (msgs[200][0], msgs[200][1], 2**63 + 7, msgs[200][3])
    path = str(tmp_path / 'bag')
    write_mcap_lib(path, msgs, compression='none', chunk_size=8 * 1024)
    with open_bag(path, strict=True) as bag:
        got = column_rows(bag)
        assert same_rows(got, message_rows(bag))
    assert [r[1] for r in got[-2:]] == [2**63 + 7, 2**64 - 5]


def test_vehicles_are_those_with_data(tmp_path):
    """A recorder lists every topic it subscribed to; a vehicle whose topics stayed silent is
    not one of the bag's vehicles (replay once said '2 vehicles ((none), truck1)')."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from cp_msgs_py import bag as cp_bag
    from test_bag_io import _messages
    path = str(tmp_path / 'bag')
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for stream in ('body', 'axle', 'position'):      # truck2: subscribed, never heard
            topic = topics.vehicle_topic(stream, 'truck2')
            typ = topics.POSITION_TYPE if stream == 'position' else topics.IMU_TYPE
            w.add_connection(topic, typ, typestore=cp_bag.typestore())
        conns = {}
        for topic, typ, t, data in _messages():
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=cp_bag.typestore())
            w.write(conns[topic], t, data)
    _, info = replay_bag(path, build_configs({}))
    assert info['vehicles'] == ['']


def test_replay_stops_quietly_when_its_reader_goes(tmp_path):
    """`replay BAG --json | head -1`: stdout closed under it is no traceback (exit 1)."""
    import subprocess
    import sys
    path = str(tmp_path / 'bag')
    recorder_bag(path, speed=10.0, crossings=2)
    proc = subprocess.Popen([sys.executable, '-m', 'cp_estimator.commands.replay', path, '--json'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()          # gone before the first line (imports alone take > 0.1 s)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1
    assert 'Traceback' not in err and 'BrokenPipe' not in err, err


def test_a_damaged_bridge_modes_message_is_named_not_fatal(tmp_path):
    """A truncated /sim/bridge_modes message: the replay goes on, names it among the problems
    and keeps the modes of the last good message."""
    good = _bridge_modes_cdr([5.659, 21.9])
    path = str(tmp_path / 'bag')
    recorder_bag(path, speed=10.0, writer='rosbags',
                 extra=[(topics.BRIDGE_MODES_TOPIC, topics.BRIDGE_MODES_TYPE, T0 + 10**9, good),
                        (topics.BRIDGE_MODES_TOPIC, topics.BRIDGE_MODES_TYPE, T0 + 2 * 10**9,
                         good[:-8])])
    results, info = replay_bag(path, build_configs({}))
    assert results and results[0][0].valid
    assert info['bridge_modes_hz'] == [5.659, 21.9]
    assert any(p.startswith(topics.BRIDGE_MODES_TOPIC) and 'malformed' in p for p in info['problems'])
