"""The interface contract (cp_msgs_py) round-trips for all three input kinds.

Input kinds: rclpy message objects, raw CDR bytes (as a ``raw=True`` subscription or a
bag gives them) and rosbags-deserialised messages. No DDS traffic except in the last
test (in-process, on the session's isolated domain).
"""
import dataclasses
import math
import os
import struct
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cp_msgs_py import bag, imu, modes, position, qos, report, stamps, topics  # noqa: E402

FRAME_IDS = ['', 'a', 'abc', 'abcdefg', 'abcdefgh', topics.BODY_IMU_FRAME_ID,
             topics.AXLE_IMU_FRAME_ID, 'brücke_ü']  # lengths across every padding case
STAMPS_NS = [0, 1, 499_999_999, 1_000_000_000, 123_456_789_012_345, 2**31 * 10**9 - 1]


def three_kinds(msg, type_name):
    """The same message as rclpy object, raw CDR bytes and rosbags object."""
    raw = serialize_message(msg)
    return [msg, raw, bag.deserialize(raw, type_name)]


def test_contract_table_matches_design():
    assert topics.TOPIC_TYPES == {
        '/vehicle/body/imu': 'sensor_msgs/msg/Imu',
        '/vehicle/axle/imu': 'sensor_msgs/msg/Imu',
        '/vehicle/position': 'geometry_msgs/msg/PointStamped',
        '/cp/bridge_frequency': 'std_msgs/msg/Float64',
        '/cp/crossing_report': 'diagnostic_msgs/msg/DiagnosticArray',
        '/sim/bridge_modes': 'std_msgs/msg/Float64MultiArray',
        # contract v2
        '/vehicle/rear_body/imu': 'sensor_msgs/msg/Imu',
        '/vehicle/rear_axle/imu': 'sensor_msgs/msg/Imu',
        '/vehicle/fix': 'sensor_msgs/msg/NavSatFix',
        '/cp/bridge_state': 'diagnostic_msgs/msg/DiagnosticArray',
        # contract v3
        '/vehicle/temperature': 'sensor_msgs/msg/Temperature',
        '/cp/alarm_command': 'std_msgs/msg/String',
    }
    assert topics.SAMPLE_RATE_HZ == 2000.0
    assert topics.SAMPLE_PERIOD_NS * topics.SAMPLE_RATE_HZ == 1e9
    assert topics.POSITION_RATE_HZ >= 100.0
    assert topics.STANDARD_GRAVITY == 9.80665


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    p = qos.profile_for(topics.BODY_IMU_TOPIC)
    assert p.reliability == ReliabilityPolicy.RELIABLE
    assert p.history == HistoryPolicy.KEEP_LAST
    assert p.depth >= 2 * topics.SAMPLE_RATE_HZ  # seconds of samples, absorbs bursts
    latched = qos.profile_for(topics.BRIDGE_MODES)
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.describe(p) == qos.spec_for(topics.AXLE_IMU)
    for spec in topics.CONTRACT:
        (offered,) = bag.offered_qos(spec)
        assert offered.depth == qos.spec_for(spec)['depth']


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('stamp_ns', STAMPS_NS)
def test_imu_round_trip_three_kinds(frame_id, stamp_ns):
    msg = imu.build_imu(stamp_ns, -0.123456789, frame_id, acc_z_variance=4e-4)
    # REP-145: specific force incl. gravity; unprovided fields flagged with -1
    assert msg.linear_acceleration.z == pytest.approx(topics.STANDARD_GRAVITY - 0.123456789)
    assert msg.orientation_covariance[0] == -1.0
    assert msg.angular_velocity_covariance[0] == -1.0
    assert msg.linear_acceleration_covariance[8] == 4e-4
    expected = imu.ImuSample(stamp_ns, 0.0, 0.0, -0.123456789 + topics.STANDARD_GRAVITY,
                             frame_id)
    for kind in three_kinds(msg, topics.IMU_TYPE):
        assert imu.parse_imu(kind) == expected
        assert imu.imu_stamp_z(kind) == (stamp_ns, expected.acc_z_mps2)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_raw_cdr_extractor_equals_full_deserialisation(frame_id):
    from sensor_msgs.msg import Imu
    rng = np.random.default_rng(7)
    for _ in range(50):
        msg = Imu()
        msg.header.frame_id = frame_id
        stamps.set_stamp(msg.header, int(rng.integers(0, 2**62)) % (2**31 * 10**9))
        msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
            rng.normal(size=3) * 10)
        msg.orientation.x = rng.normal()
        msg.angular_velocity.z = rng.normal()
        msg.linear_acceleration_covariance = list(rng.normal(size=9))
        raw = serialize_message(msg)
        full = deserialize_message(raw, Imu)
        got = imu.parse_imu_cdr(raw)
        assert got.stamp_ns == stamps.stamp_to_ns(full.header.stamp)
        assert got.frame_id == full.header.frame_id
        assert (got.acc_x_mps2, got.acc_y_mps2, got.acc_z_mps2) == (
            full.linear_acceleration.x, full.linear_acceleration.y, full.linear_acceleration.z)
        assert imu.imu_stamp_z_cdr(raw) == (got.stamp_ns, full.linear_acceleration.z)
        assert imu.imu_stamp_z_cdr(memoryview(raw)) == (got.stamp_ns, got.acc_z_mps2)


def test_raw_cdr_extractor_reads_xcdr2_and_big_endian():
    # XCDR2 aligns doubles to 4, XCDR1 to 8: frame 'abcde' (len 6) ends the header at
    # body offset 18, so the quaternion starts at 20 (XCDR2) or 24 (XCDR1).
    frame = b'abcde\x00'
    body = struct.pack('<iII', 5, 7, len(frame)) + frame + b'\x00' * 2
    body += struct.pack('<25d', *([0.0] * 25)) + struct.pack('<3d', 1.0, 2.0, 3.5)
    body += struct.pack('<9d', *([0.0] * 9))
    xcdr2 = b'\x00\x07\x00\x00' + body
    assert imu.parse_imu_cdr(xcdr2) == imu.ImuSample(5 * 10**9 + 7, 1.0, 2.0, 3.5, 'abcde')
    assert imu.imu_stamp_z_cdr(xcdr2) == (5 * 10**9 + 7, 3.5)
    body_be = struct.pack('>iII', 5, 7, len(frame)) + frame + b'\x00' * 6
    body_be += struct.pack('>25d', *([0.0] * 25)) + struct.pack('>3d', 1.0, 2.0, 3.5)
    body_be += struct.pack('>9d', *([0.0] * 9))
    assert imu.imu_stamp_z_cdr(b'\x00\x00\x00\x00' + body_be) == (5 * 10**9 + 7, 3.5)
    assert imu.parse_imu_cdr(b'\x00\x00\x00\x00' + body_be).frame_id == 'abcde'
    with pytest.raises(ValueError):
        imu.parse_imu_cdr(b'\x00\x03\x00\x00' + body)  # parameter-list CDR: refused


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_fast_imu_writer_matches_rclpy(frame_id):
    from sensor_msgs.msg import Imu
    writer = imu.ImuCdrWriter(frame_id, acc_z_variance=2.5e-3)
    for stamp_ns, acc in [(0, 0.0), (1_500_000, -3.25), (98_765_432_100, 1e-9)]:
        raw = writer.pack(stamp_ns, acc)
        ref = imu.build_imu(stamp_ns, acc, frame_id, acc_z_variance=2.5e-3)
        assert len(raw) == len(serialize_message(ref))
        assert deserialize_message(raw, Imu) == ref
        assert bag.deserialize(raw, topics.IMU_TYPE).linear_acceleration_covariance[8] == 2.5e-3
    unknown = deserialize_message(imu.ImuCdrWriter('x').pack(0, 0.0), Imu)
    assert list(unknown.linear_acceleration_covariance) == [0.0] * 9  # "unknown"


def test_imu_arrays():
    msgs = [imu.build_imu(k * topics.SAMPLE_PERIOD_NS, 0.01 * k, 'f') for k in range(5)]
    raws = [serialize_message(m) for m in msgs]
    for batch in (msgs, raws, [bag.deserialize(r, topics.IMU_TYPE) for r in raws]):
        t, z = imu.imu_arrays(batch, remove_gravity=True)
        assert t.dtype == np.int64 and list(t) == [k * 500_000 for k in range(5)]
        np.testing.assert_allclose(z, 0.01 * np.arange(5), atol=1e-12)


@pytest.mark.parametrize('bridge_id', ['', topics.DEFAULT_BRIDGE_ID, 'abcdefgh', 'b7'])
def test_position_round_trip_three_kinds(bridge_id):
    from geometry_msgs.msg import PointStamped
    msg = position.build_position(2_000_500_000, -3.75, bridge_id)
    expected = position.PositionSample(2_000_500_000, -3.75, bridge_id)
    for kind in three_kinds(msg, topics.POSITION_TYPE):
        assert position.parse_position(kind) == expected
    raw = position.PositionCdrWriter(bridge_id).pack(2_000_500_000, -3.75)
    assert deserialize_message(raw, PointStamped) == msg


def test_position_run_parser_equals_the_message_parser():
    w = position.PositionCdrWriter('bridge_7')
    stamps = [2_000_500_000 + k * 5_000_000 for k in range(300)] + [-1_500_000_000, 2**40]
    xs = list(np.linspace(-5.0, 20.0, 300)) + [1e-300, -0.0]
    bufs = [w.pack(t, x) for t, x in zip(stamps, xs)]
    t, x, bridge = position.parse_position_run(bufs)
    one = [position.parse_position(b) for b in bufs]
    assert t.dtype == np.int64 and t.tolist() == [p.stamp_ns for p in one]
    assert x.tolist() == [p.x_m for p in one] and bridge == 'bridge_7'
    # not alike: another frame id, another length, a broken first message -> None
    other = position.PositionCdrWriter('bridge_8').pack(0, 1.0)
    longer = position.PositionCdrWriter('bridge_77').pack(0, 1.0)
    for run in (bufs[:3] + [other], bufs[:3] + [longer], [b'\x00\x01'] + bufs[:3], []):
        assert position.parse_position_run(run) is None


def test_bridge_modes_round_trip_three_kinds():
    freqs = [5.659, 22.64, 50.93]
    msg = modes.build_bridge_modes(np.array(freqs))
    assert msg.layout.dim[0].size == 3
    for kind in three_kinds(msg, topics.BRIDGE_MODES_TYPE):
        assert modes.parse_bridge_modes(kind) == freqs


@pytest.mark.parametrize('labels, freqs', [
    ([], []), (['mode_hz'], [5.659]), (['mode_hz'], [5.659, 22.64, 50.93]),
    (['a'], [1.0, 2.0]), (['ab', 'abc', ''], [3.5]), (['x' * 7], list(np.linspace(1, 9, 17))),
])
def test_bridge_modes_cdr_read_directly_as_the_typestore_reads_it(labels, freqs):
    """parse_bridge_modes_cdr against rclpy's and rosbags' own deserialisation: label
    lengths that shift the alignment of data, no dims, no data, both byte orders."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lab, size=len(freqs), stride=1) for lab in labels]
    msg.layout.data_offset = 3
    msg.data = freqs
    raw = serialize_message(msg)
    assert modes.parse_bridge_modes_cdr(raw) == list(deserialize_message(raw, Float64MultiArray).data)
    with pytest.raises(ValueError, match='malformed'):
        modes.parse_bridge_modes_cdr(raw[:len(raw) - 8])     # the last value (or count) cut
    if not freqs:
        return   # rosbags refuses rclpy's padding of an empty array ("size mismatch")
    store = bag.typestore()
    big = bytes(store.serialize_cdr(bag.deserialize(raw, topics.BRIDGE_MODES_TYPE),
                                    topics.BRIDGE_MODES_TYPE, little_endian=False))
    assert big[:2] == b'\x00\x00'                           # CDR_BE
    assert modes.parse_bridge_modes_cdr(big) == freqs


def test_bridge_frequency_round_trip_three_kinds():
    for f in (5.123, math.nan):
        msg = report.build_bridge_frequency(f)
        for kind in three_kinds(msg, topics.BRIDGE_FREQUENCY_TYPE):
            got = report.parse_bridge_frequency(kind)
            assert got == f or (math.isnan(f) and math.isnan(got))


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def test_crossing_report_round_trip_three_kinds():
    good = report.CrossingReport(crossing_index=3, speed_mps=2.0, f_cp_hz=5.6123456789012,
                                 f_axle_hz=11.3, f_body_hz=1.9, n_samples=15000,
                                 t_enter=12.25, t_exit=19.75, valid=True,
                                 bridge_id='b1', hardware_id='cp_estimator',
                                 extra={'f_true_hz': 5.659})
    bad = {'crossing_index': np.int64(4), 'speed_mps': np.float64(9.0), 'f_cp_hz': math.nan,
           'f_axle_hz': 11.2, 'f_body_hz': 1.8, 'n_samples': 100, 't_enter': 30.0,
           't_exit': 31.5, 'valid': False, 'reason': 'no peak above the noise floor',
           'bridge_id': 'b1', 'level': 'WARN'}
    msg = report.build_crossing_report([good, bad], stamp_ns=31_500_000_000)
    assert msg.status[0].name == 'b1' and msg.status[0].level == b'\x00'
    assert msg.status[1].level == bytes([report.WARN])
    keys = [kv.key for kv in msg.status[0].values]
    assert keys[:len(report.REPORT_KEYS)] == list(report.REPORT_KEYS)
    for kind in three_kinds(msg, topics.CROSSING_REPORT_TYPE):
        first, second = report.parse_crossing_report(kind)
        assert first.message.startswith('crossing 3: f_cp = 5.612 Hz')  # auto summary
        assert dataclasses.replace(first, message='', extra=good.extra) == good
        assert isinstance(first.crossing_index, int) and isinstance(first.valid, bool)
        assert isinstance(first.n_samples, int) and isinstance(first.f_cp_hz, float)
        assert first.extra == {'f_true_hz': '5.659'}  # extras come back as strings
        assert second.level == report.WARN and second.valid is False
        assert second.reason == 'no peak above the noise floor'
        assert math.isnan(second.f_cp_hz) and second.crossing_index == 4
        expected = report.CrossingReport.from_dict(bad).to_dict()
        for k, v in second.to_dict().items():
            if k != 'message':
                assert _same(v, expected[k]), k


def test_crossing_report_missing_key_is_an_error():
    msg = report.build_crossing_report({'crossing_index': 0, 'speed_mps': 1.0})
    del msg.status[0].values[2]
    with pytest.raises(ValueError, match='f_cp_hz'):
        report.parse_crossing_report(msg)


def test_bag_typestore_and_schemas():
    for type_name in set(topics.TOPIC_TYPES.values()):
        name, encoding, data = bag.mcap_schema(type_name)
        assert name == type_name and encoding == 'ros2msg'
        assert data.decode().splitlines()[0]  # first line of the type's own .msg
        assert bag.type_hash(type_name).startswith('RIHS01_')
    assert 'linear_acceleration_covariance' in bag.msgdef(topics.IMU_TYPE)
    # rosbags serialisation round trip of an rclpy-made message
    raw = serialize_message(imu.build_imu(10, 1.0, 'f'))
    obj = bag.deserialize(raw, topics.IMU_TYPE)
    assert deserialize_message(bag.serialize(obj), type(imu.build_imu(0, 0.0, ''))) == \
        deserialize_message(raw, type(imu.build_imu(0, 0.0, '')))


def test_stamps():
    assert stamps.ns_to_stamp(1_500_000_000) == (1, 500_000_000)
    assert stamps.ns_to_stamp(-1) == (-1, 999_999_999)
    assert stamps.s_to_ns(0.0005) == topics.SAMPLE_PERIOD_NS


@pytest.mark.ros
def test_rx_pattern_receives_numbers_in_process(monkeypatch):
    """cp_msgs_py.rx: raw subscription + extractor hands plain numbers to the callback."""
    import time

    import rclpy
    from rclpy.context import Context

    from ros_helpers import session_domain_id
    from cp_msgs_py import rx
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=session_domain_id())
    try:
        node = rclpy.create_node('rx_test', context=ctx)
        got_imu, got_pos = [], []
        rx.subscribe_imu(node, topics.AXLE_IMU, lambda t, z: got_imu.append((t, z)))
        rx.subscribe_position(node, got_pos.append)
        pub = node.create_publisher(topics.message_class(topics.IMU_TYPE),
                                    topics.AXLE_IMU_TOPIC, qos.imu_qos())
        pos = node.create_publisher(topics.message_class(topics.POSITION_TYPE),
                                    topics.POSITION_TOPIC, qos.position_qos())
        executor = rx.make_executor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while (pub.get_subscription_count() < 1 or pos.get_subscription_count() < 1) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        writer = imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID)
        for k in range(100):
            pub.publish(writer.pack(k * topics.SAMPLE_PERIOD_NS, 0.001 * k))
        pos.publish(position.build_position(0, -10.0, 'b'))
        while (len(got_imu) < 100 or not got_pos) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert [t for t, _ in got_imu] == [k * topics.SAMPLE_PERIOD_NS for k in range(100)]
        assert got_imu[10][1] == pytest.approx(0.01 + topics.STANDARD_GRAVITY)
        assert got_pos == [position.PositionSample(0, -10.0, 'b')]
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


# --- contract v2 ------------------------------------------------------------------------

def test_vehicle_topics_are_namespaces():
    assert topics.vehicle_topic('body') == '/vehicle/body/imu'
    assert topics.vehicle_topic('rear_axle', 'truck1') == '/truck1/vehicle/rear_axle/imu'
    assert topics.vehicle_topic('fix', '/fleet/bus7') == '/fleet/bus7/vehicle/fix'
    assert topics.parse_vehicle_topic('/truck1/vehicle/axle/imu') == ('truck1', 'axle')
    assert topics.parse_vehicle_topic('/vehicle/position') == ('', 'position')
    assert topics.parse_vehicle_topic('/fleet/bus7/vehicle/fix') == ('fleet/bus7', 'fix')
    for other in ('/cp/crossing_report', '/vehicle/body', '/truck1/vehicle/body/imu/x', 'vehicle/fix'):
        assert topics.parse_vehicle_topic(other) is None
    for stream in topics.VEHICLE_STREAMS:
        name = topics.vehicle_topic(stream, 'v1')
        assert topics.parse_vehicle_topic(name) == ('v1', stream)
        assert qos.spec_for(name) == qos.spec_for(topics.vehicle_topic(stream))
    assert qos.spec_for(topics.BRIDGE_STATE)['durability'] == 'transient_local'


def test_navsatfix_writer_matches_rclpy_and_parses():
    from rclpy.serialization import serialize_message
    from cp_msgs_py import navsat
    for frame in ('g', 'vehicle_gnss', 'abc'):
        msg = navsat.build_fix(1_234_567_890_123, 52.1, -4.3, 7.5, frame, horizontal_std_m=2.0)
        ref = serialize_message(msg)
        ours = navsat.FixCdrWriter(frame, 2.0).pack(1_234_567_890_123, 52.1, -4.3, 7.5)
        assert len(ours) == len(ref)
        assert navsat.parse_fix_cdr(ours) == navsat.parse_fix_cdr(ref) == navsat.parse_fix(msg)
        s = navsat.parse_fix(ref)
        assert (s.latitude_deg, s.longitude_deg, s.altitude_m, s.status) == (52.1, -4.3, 7.5, 0)
        assert s.horizontal_variance_m2 == 4.0 and s.frame_id == frame


def test_imu_vector_fast_path():
    from rclpy.serialization import serialize_message
    msg = imu.build_imu(5_000, 1.0, topics.BODY_IMU_FRAME_ID)
    msg.linear_acceleration.x, msg.linear_acceleration.y = 0.3, -0.2
    ref = serialize_message(msg)
    ours = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID).pack_vector(5_000, 0.3, -0.2, 1.0 + topics.STANDARD_GRAVITY)
    assert len(ours) == len(ref)
    assert imu.imu_stamp_xyz_cdr(ref) == imu.imu_stamp_xyz_cdr(ours) == imu.imu_stamp_xyz(msg)
    assert imu.imu_stamp_xyz_cdr(ref) == (5_000, 0.3, -0.2, 1.0 + topics.STANDARD_GRAVITY)


def test_geo_round_trip_and_along_track():
    from cp_msgs_py import geo
    lat0, lon0 = 53.35, -6.26
    lat, lon = geo.from_local_m([0.0, 100.0, -30.0], [0.0, 50.0, 12.0], lat0, lon0)
    e, n = geo.to_local_m(lat, lon, lat0, lon0)
    assert np.allclose(e, [0.0, 100.0, -30.0], atol=1e-6) and np.allclose(n, [0.0, 50.0, 12.0], atol=1e-6)
    entry = (lat0, lon0)
    exit_ = tuple(float(v) for v in geo.from_local_m(9.0, 12.0, lat0, lon0))   # a 15 m span
    a, c = geo.along_track_m(*geo.from_local_m([4.5 - 0.8, 9.0], [6.0 + 0.6, 12.0], lat0, lon0), entry, exit_)
    assert np.allclose(a, [7.5, 15.0], atol=1e-6) and np.allclose(c, [1.0, 0.0], atol=1e-6)


def test_crossing_report_vehicle_id_round_trip():
    r = report.CrossingReport(crossing_index=2, speed_mps=3.0, f_cp_hz=5.7, valid=True,
                              vehicle_id='truck1', extra={'f_residual_hz': 5.66, 'tau_s': 1.33})
    (back,) = report.parse_crossing_report(report.build_crossing_report(r))
    assert back.vehicle_id == 'truck1' and back.extra['f_residual_hz'] == '5.66'
    status = report.build_status(r)
    status.values = [kv for kv in status.values if kv.key != 'vehicle_id']   # a v1 report
    assert report.parse_status(status).vehicle_id == ''


def test_bridge_state_round_trip():
    s = report.BridgeState(bridge_id='b1', n_crossings=7, n_used=5, f1_hz=5.66, f1_ci_low_hz=5.6,
                           f1_ci_high_hz=5.72, baseline_f1_hz=5.70, change_pct=-0.7, alarm=True,
                           valid=True, reason='', method='pooled', extra={'bias_pct': 0.3})
    msg = report.build_bridge_state([s, report.BridgeState(bridge_id='b2', reason='no crossing')])
    a, b = report.parse_bridge_state(msg)
    keys = [kv.key for kv in msg.status[0].values]
    assert keys[:len(report.BRIDGE_STATE_KEYS)] == list(report.BRIDGE_STATE_KEYS)
    assert (a.bridge_id, a.n_crossings, a.n_used, a.f1_hz, a.alarm, a.valid, a.method) == \
        ('b1', 7, 5, 5.66, True, True, 'pooled')
    assert a.extra == {'bias_pct': '0.3'}
    assert b.bridge_id == 'b2' and not b.valid and math.isnan(b.f1_hz)
    assert report.BridgeState.from_dict(dict(s.to_dict(), kind='bridge_state')).f1_hz == 5.66
