"""Replay's silence rule on bags whose log times say a topic was late, not stopped.

A reliable DDS reader delivers in order: one lost packet holds its topic back until the writer
repairs it, and then the held messages come in a burst, late in receive (log) time while their
header stamps stay regular. The recorder writes them so. Here one crossing is recorded at
real-time factor 4 (stamps advance 4 s per log second, as a simulator runs ahead), and one topic
is held back 1.5 s of log time - 6 s of stamps, more than position_timeout_s (5 s) behind the IMU
for vehicle/position, more than exit_wait_s (2 s) behind the body IMU past the exit for the axle
IMU. Judged by stamps alone that topic stopped; by log time it was heard 1.5 s ago. Replay must
give the crossing of the same bag with on-time log times, and still cut a crossing whose topic
really stops.
"""
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
pytest.importorskip('rosbags')

from test_bag_io import write_bag  # noqa: E402
from test_replay_fast import T0, recorder_bag  # noqa: E402

from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.commands.replay import replay_bag  # noqa: E402
from cp_msgs_py import imu, position, topics  # noqa: E402

RTF = 4            # stamp seconds per log second
LATE_S = 1.5       # log seconds a held-back topic is late
SPEED = 2.0        # m/s: on the 15 m bridge from stamp 0.5 s to EXIT_S
EXIT_S = 8.0
BURST_NS = 20_000  # the burst is logged in the last 20 us before the release (IMU: every 125 us)
# (topic, stamps held back [s), as a burst at the end; the stamp from which the topic stops)
CASES = {
    'position': (topics.POSITION_TOPIC, (1.0, 1.0 + RTF * LATE_S), 1.0),   # mid-bridge
    'axle': (topics.AXLE_IMU_TOPIC, (7.0, 7.0 + RTF * LATE_S), 7.0),       # over the exit
}


def _stamp_s(topic, data):
    if topic == topics.POSITION_TOPIC:
        stamp_ns = position.parse_position(data).stamp_ns
    else:
        stamp_ns = imu.imu_stamp_z_cdr(data)[0]
    return (stamp_ns - T0) * 1e-9


def _log_ns(t_s):
    return T0 + int(round(t_s * 1e9)) // RTF


def _bag(msgs, path, topic=None, held=None, stop_s=None):
    """The recorder's messages at RTF 4; `topic`'s messages stamped in `held` logged in one burst
    just before its first one after, or none from `stop_s` on."""
    out, n_held = [], 0
    for name, type_name, log_ns, data in msgs:
        log_ns = T0 + (log_ns - T0) // RTF        # stamp + transport latency, RTF times faster
        if name == topic:
            t = _stamp_s(name, data)
            if stop_s is not None and t >= stop_s:
                continue
            if held is not None and held[0] <= t < held[1]:
                # in order, 1 ns apart, after every message logged before the release
                log_ns = _log_ns(held[1]) - BURST_NS + n_held
                n_held += 1
        out.append((name, type_name, log_ns, data))
    out.sort(key=lambda m: m[2])
    assert n_held < BURST_NS
    write_bag(path, out, 'recorder')
    return out


def _one(path):
    results, info = replay_bag(path, build_configs({}))
    assert info['problems'] == []
    assert len(results) == 1, [r.reason for r, _ in results]
    return results[0][0]


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """The messages of one crossing (long run-out: > position_timeout_s of log time after the
    entry) and the report of their on-time bag."""
    d = tmp_path_factory.mktemp('late_topic')
    msgs = recorder_bag(str(d / 'real_time'), speed=SPEED, gap_s=14.5)
    _bag(msgs, str(d / 'on_time'))
    on_time = _one(str(d / 'on_time'))
    assert on_time.valid, on_time.reason
    return msgs, on_time, d


@pytest.mark.parametrize('case', sorted(CASES))
def test_a_topic_the_recorder_got_late_gives_the_on_time_crossing(recorded, case):
    msgs, on_time, d = recorded
    topic, held, _ = CASES[case]
    path = str(d / f'late_{case}')
    rows = _bag(msgs, path, topic, held=held)
    # the premise: just before the burst, by stamps the topic has stopped (the body IMU is
    # further ahead of its last position / past the exit than the stamp rule allows), by log
    # time it was heard only LATE_S ago, less than that rule's silence
    before = [r for r in rows if r[2] < _log_ns(held[1]) - BURST_NS]
    last_log, last_stamp = max((r[2], _stamp_s(r[0], r[3])) for r in before if r[0] == topic)
    newest_body = max(_stamp_s(r[0], r[3]) for r in before if r[0] == topics.BODY_IMU_TOPIC)
    config = build_configs({}).segmenter
    if case == 'position':
        ahead, limit = newest_body - last_stamp, config.position_timeout_s
    else:
        ahead, limit = newest_body - EXIT_S, config.exit_wait_s
    assert ahead > limit
    assert (before[-1][2] - last_log) * 1e-9 == pytest.approx(LATE_S, abs=0.01) and LATE_S < limit
    report = _one(path)
    assert report.valid, report.reason
    assert report.f_cp_hz == on_time.f_cp_hz
    assert report.to_dict() == on_time.to_dict()


@pytest.mark.parametrize('case, reason', [
    ('position', 'crossing cut short: the position stream stopped on the bridge'),
    ('axle', 'axle samples missing')])
def test_a_topic_that_stops_still_makes_the_crossing_invalid(recorded, case, reason):
    """The control: the topic really stops (nothing more of it), the others run on for more
    than the timeout in log time too, and the crossing is invalid with the reason."""
    msgs, _, d = recorded
    topic, _, stop_s = CASES[case]
    path = str(d / f'stopped_{case}')
    _bag(msgs, path, topic, stop_s=stop_s)
    report = _one(path)
    assert not report.valid
    assert reason in report.reason
