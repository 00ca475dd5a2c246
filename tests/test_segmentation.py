"""Crossing segmentation: the same crossings whatever the message interleaving, and broken data
is flagged rather than analysed."""
import numpy as np
import pytest

from cp_estimator.crossing.segmentation import CrossingSegmenter, SegmenterConfig

FS = 2000.0
L = 15.0


def stream_messages(speed=5.0, approach=2.0, runout=2.0, position_rate=100.0, t0=0.0,
                    bridge="sim_bridge", fs=FS):
    """Messages of one pass as (kind, stamp_ns, payload), IMU and position interleaved by time."""
    duration = (approach + L + runout) / speed
    n = int(duration * fs)
    t = t0 + np.arange(n) / fs
    x = -approach + speed * (t - t0)
    msgs = []
    every = int(fs / position_rate)
    for i in range(n):
        ns = int(round(t[i] * 1e9))
        msgs.append(("body", ns, np.sin(2 * np.pi * 5.6 * t[i]) + 9.81))
        msgs.append(("axle", ns, np.cos(2 * np.pi * 5.6 * t[i]) + 9.81))
        if i % every == 0:
            msgs.append(("pos", ns, (bridge, x[i])))
    return msgs


def feed(seg, msgs):
    out = []
    for kind, ns, payload in msgs:
        if kind == "pos":
            out += seg.add_position(ns, *payload)
        else:
            seg.add_imu(kind, ns, payload)
    return out + seg.flush()


def test_one_clean_crossing_is_cut_at_entry_and_exit():
    segments = feed(CrossingSegmenter(), stream_messages(speed=5.0))
    assert len(segments) == 1
    s = segments[0]
    assert s.complete, s.problems
    assert s.t_enter_s == pytest.approx(2.0 / 5.0, abs=1 / FS)
    assert s.t_exit_s - s.t_enter_s == pytest.approx(L / 5.0, abs=2 / FS)
    assert s.speed_mps == pytest.approx(5.0, rel=1e-6)
    assert s.t_s.size == pytest.approx(L / 5.0 * FS, abs=2)
    assert s.t_s[0] >= 0 and np.all(np.diff(s.t_s) > 0)


def test_position_arriving_late_gives_the_same_crossing():
    msgs = stream_messages(speed=5.0)
    # Delay every position message by 0.3 s of IMU traffic (it arrives after newer IMU samples).
    imu = [m for m in msgs if m[0] != "pos"]
    pos = [m for m in msgs if m[0] == "pos"]
    delayed = sorted(imu + [("pos", ns, p) for _, ns, p in pos],
                     key=lambda m: m[1] + (int(0.3e9) if m[0] == "pos" else 0))
    a = feed(CrossingSegmenter(), msgs)[0]
    b = feed(CrossingSegmenter(), delayed)[0]
    assert b.complete
    np.testing.assert_array_equal(a.t_s, b.t_s)
    np.testing.assert_array_equal(a.body, b.body)


def test_imu_arriving_late_gives_the_same_crossing():
    """The IMU streams (10x the messages) may reach the node seconds behind the position."""
    msgs = stream_messages(speed=5.0)
    lagged = sorted(msgs, key=lambda m: m[1] + (int(2.0e9) if m[0] != "pos" else 0))
    a = feed(CrossingSegmenter(), msgs)[0]
    b = feed(CrossingSegmenter(), lagged)[0]
    assert b.complete, b.problems
    np.testing.assert_array_equal(a.t_s, b.t_s)
    np.testing.assert_array_equal(a.axle, b.axle)


def test_live_a_late_stream_is_not_taken_for_a_stopped_one():
    """Live, a reliable topic held back by a DDS repair lets the other stamps run ahead; with
    `silence_s` a stream counts as stopped only once nothing of it has arrived for the same
    time, so the crossing is cut as replay cuts it. Without it (replay) the stamps decide."""
    msgs = stream_messages(speed=2.0)
    t_mid = int(3.0e9)
    # the positions after t_mid arrive 6 s of IMU stamps late (> position_timeout_s)
    late = sorted(msgs, key=lambda m: m[1] + (int(6e9) if m[0] == "pos" and m[1] > t_mid else 0))
    reference = feed(CrossingSegmenter(), msgs)[0]
    assert reference.complete
    assert "position stream stopped" in feed(CrossingSegmenter(), late)[0].reason
    heard = {"position": 0.1, "body": 0.0, "axle": 0.0}     # s since each was last received
    s = feed(CrossingSegmenter(silence_s=heard.get), late)[0]
    assert s.complete, s.reason
    np.testing.assert_array_equal(s.body, reference.body)
    # really silent: cut short, as before
    heard["position"] = 6.0
    assert "position stream stopped" in feed(CrossingSegmenter(silence_s=heard.get), late)[0].reason
    # an IMU stream held back past the exit by more than exit_wait_s: waited for while heard
    msgs = stream_messages(speed=2.0, runout=8.0)
    reference = feed(CrossingSegmenter(), msgs)[0]
    lagging = sorted(msgs, key=lambda m: m[1] + (int(3e9) if m[0] == "body" else 0))
    assert "body samples missing" in feed(CrossingSegmenter(), lagging)[0].reason
    heard.update(position=0.0, body=0.1)
    s = feed(CrossingSegmenter(silence_s=heard.get), lagging)[0]
    assert s.complete, s.reason
    np.testing.assert_array_equal(s.body, reference.body)


def test_live_a_position_stream_late_at_the_entry_keeps_the_samples_it_needs():
    """Off the bridge the IMU is trimmed to margin_s behind its newest stamp; live, while the
    position stream is heard but lags further, the samples an entry it has yet to reveal needs
    are kept, so the crossing is the one replay cuts."""
    msgs = stream_messages(speed=2.0, approach=4.0)
    reference = feed(CrossingSegmenter(), msgs)[0]
    # the positions from 0.5 s on (1.5 s before the entry) arrive 7 s of IMU stamps late
    late = sorted(msgs, key=lambda m: m[1] + (int(7e9) if m[0] == "pos" and m[1] > 0.5e9 else 0))
    assert not feed(CrossingSegmenter(), late)[0].complete      # trimmed: margin_s is 5 s
    heard = {"position": 0.1, "body": 0.0, "axle": 0.0}
    s = feed(CrossingSegmenter(silence_s=heard.get), late)[0]
    assert s.complete, s.reason
    assert not s.notes
    np.testing.assert_array_equal(s.body, reference.body)
    np.testing.assert_array_equal(s.t_s, reference.t_s)


def test_a_gap_in_the_position_stamps_on_the_bridge_is_a_stop():
    """A position stream that resumes after more than position_timeout_s (of its own stamps)
    stopped on the bridge, whether or not IMU samples showed it first."""
    msgs = stream_messages(speed=1.0, runout=12.0)
    gap = (int(5.0e9), int(11.0e9))
    resumed = [m for m in msgs if not (m[0] == "pos" and gap[0] < m[1] < gap[1])]
    positions_only_first = sorted(resumed, key=lambda m: (m[0] != "pos", m[1]))   # no IMU in between
    for order in (resumed, positions_only_first):
        s = feed(CrossingSegmenter(silence_s=lambda n: 0.0), order)[0]
        assert s.reason == "crossing cut short: the position stream stopped on the bridge", s.reason


def test_passes_are_counted_per_bridge():
    msgs = stream_messages(t0=0.0) + stream_messages(t0=10.0)
    segments = feed(CrossingSegmenter(), msgs)
    assert [s.crossing_index for s in segments] == [0, 1]
    assert all(s.complete for s in segments)


def test_gap_is_reported_invalid():
    msgs = stream_messages(speed=5.0)
    # Drop 20 ms of both IMU streams in the middle of the bridge.
    mid = int(1.9e9)
    msgs = [m for m in msgs if m[0] == "pos" or not (mid <= m[1] < mid + int(0.02e9))]
    s = feed(CrossingSegmenter(), msgs)[0]
    assert not s.complete
    assert "missing" in s.reason


def test_gap_tolerance_follows_a_slow_stream_rate():
    """At 400 Hz one lost sample is a 5 ms gap (plus jitter), which max_gap_s (5 ms) alone would
    refuse; max_gap_periods (2.5) bridges it, and still refuses three lost in a row."""
    msgs = stream_messages(speed=5.0, fs=400.0)
    body = [m for m in msgs if m[0] == "body"]
    mid = len(body) // 2
    late = body[mid + 1]
    jittered = ("body", late[1] + 200_000, late[2])            # the next sample 0.2 ms late

    def without(lost, replace=None):
        out = [m for m in msgs if m not in lost]
        return [replace.get(m, m) for m in out] if replace else out

    s = feed(CrossingSegmenter(), without([body[mid]], {late: jittered}))[0]
    assert s.complete, s.reason
    assert s.stats["largest_gap_s"] == pytest.approx(0.0052, abs=1e-6)
    assert s.stats["n_body_missing"] == 1
    s = feed(CrossingSegmenter(), without(body[mid:mid + 3]))[0]
    assert not s.complete
    assert "largest gap 10.0 ms; tolerated: gaps up to 6.25 ms" in s.reason
    # the fixed floor still holds for a fast stream: at 2 kHz, 2.5 periods is only 1.25 ms
    s = feed(CrossingSegmenter(SegmenterConfig(max_gap_s=0.001)),
             [m for m in stream_messages(speed=5.0) if not (m[0] == "body" and 1_900_000_000 <= m[1] < 1_901_100_000)])[0]
    assert not s.complete and "tolerated: gaps up to 1.25 ms" in s.reason


def test_missing_axle_stream_is_reported():
    msgs = [m for m in stream_messages() if m[0] != "axle"]
    s = feed(CrossingSegmenter(), msgs)[0]
    assert "no axle samples" in s.reason


def test_nan_duplicates_and_disorder_are_reported():
    msgs = stream_messages()
    i = next(k for k, m in enumerate(msgs) if m[0] == "body" and m[1] > 1.5e9)
    msgs[i] = ("body", msgs[i][1], float("nan"))
    assert "non-finite" in feed(CrossingSegmenter(), msgs)[0].reason
    dup = stream_messages()
    j = next(k for k, m in enumerate(dup) if m[0] == "axle" and m[1] > 1.5e9)
    dup.insert(j + 1, dup[j])
    assert "duplicated axle" in feed(CrossingSegmenter(), dup)[0].reason
    swapped = stream_messages()
    k = next(k for k, m in enumerate(swapped) if m[0] == "body" and m[1] > 1.5e9)
    k2 = next(n for n in range(k + 1, len(swapped)) if swapped[n][0] == "body")
    swapped[k], swapped[k2] = swapped[k2], swapped[k]
    assert "out of order" in feed(CrossingSegmenter(), swapped)[0].reason


def test_cut_short_and_backwards_and_unknown_bridge():
    msgs = stream_messages()
    stop = int(2.0e9)
    cut = [m for m in msgs if m[0] != "pos" or m[1] < stop]
    s = feed(CrossingSegmenter(), cut)[0]
    assert "cut short" in s.reason
    back = [m if m[0] != "pos" or m[1] < stop else ("pos", m[1], ("sim_bridge", 3.0)) for m in msgs]
    assert "went back" in feed(CrossingSegmenter(), back)[0].reason
    unknown = feed(CrossingSegmenter(), stream_messages(bridge="elsewhere"))
    assert len(unknown) == 1 and "unknown bridge id 'elsewhere'" in unknown[0].reason


def test_joining_mid_crossing_reports_it_and_the_next_is_clean():
    msgs = stream_messages(t0=0.0) + stream_messages(t0=10.0)
    late = [m for m in msgs if m[1] > 1.5e9]
    segments = feed(CrossingSegmenter(), late)
    assert "joined mid-crossing" in segments[0].reason
    assert segments[1].complete


def test_too_long_crossing_is_abandoned_and_memory_is_released():
    seg = CrossingSegmenter(SegmenterConfig(max_crossing_s=1.0))
    s = feed(seg, stream_messages(speed=2.0))[0]
    assert "longer than max_crossing_s" in s.reason
    assert all(len(st.samples) <= 1.1 * FS * seg.config.margin_s + 10 for st in seg.streams.values())


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="bridge length for 'b'"):
        SegmenterConfig(bridge_lengths_m={"b": -1.0})
    with pytest.raises(ValueError, match="max_missing_fraction"):
        SegmenterConfig(max_missing_fraction=2.0)


def test_a_sender_clock_restart_between_runs_starts_the_streams_over():
    """A second simulator run restarts its stamps at 0: the next crossing is clean."""
    segments = feed(CrossingSegmenter(), stream_messages(t0=0.0) + stream_messages(t0=0.0))
    assert [s.crossing_index for s in segments] == [0, 1]
    assert all(s.complete for s in segments), [s.problems for s in segments]


def test_small_backward_jitter_is_disorder_not_a_restart():
    msgs = stream_messages()
    k = next(k for k, m in enumerate(msgs) if m[0] == "body" and m[1] > 1.5e9)
    msgs.insert(k + 1, ("body", msgs[k][1] - int(0.1e9), 9.81))
    assert "out of order" in feed(CrossingSegmenter(), msgs)[0].reason


def test_quiet_run_length_stops_where_add_position_would_change_the_state():
    """Replay's fast path takes a run of positions at once only while add_position would just
    append them: it stops at the exit, a backwards jump, a stamp going back, and refuses a
    run while IMU data is far ahead of the positions (a stall); off the bridge it stops at
    the entry."""
    seg = CrossingSegmenter()
    ms = 1_000_000
    assert seg.quiet_run_length(np.array([1]), np.array([1.0]), np.array([0])) == 0  # no position yet
    seg.add_position(0, "sim_bridge", -0.5)
    approach = np.array([-0.4, -0.3, -0.1, 0.1, 0.2])       # the entry at the 4th
    assert seg.quiet_run_length(np.arange(1, 6) * ms, approach, np.zeros(5, np.int64)) == 3
    seg.add_position(100 * ms, "sim_bridge", 0.5)          # entered
    assert seg.crossing is not None
    t = (200 + 100 * np.arange(10)) * ms
    x = 0.5 + 0.5 * np.arange(1, 11)
    imu = t - 50 * ms
    assert seg.quiet_run_length(t, x, imu) == 10
    x_exit = x.copy()
    x_exit[6:] = L + 0.1                                   # the exit at the 7th
    assert seg.quiet_run_length(t, x_exit, imu) == 6
    x_back = x.copy()
    x_back[3] = 0.2                                        # went back by more than the tolerance
    assert seg.quiet_run_length(t, x_back, imu) == 3
    t_back = t.copy()
    t_back[4] = t_back[3]                                  # a repeated stamp
    assert seg.quiet_run_length(t_back, x, imu) == 4
    stalled = imu.copy()
    stalled[0] = t[0] + int(seg.config.position_timeout_s * 1e9)   # IMU > timeout ahead
    assert seg.quiet_run_length(t, x, stalled) == 0
    # what it appends is what add_position would have appended
    seg.extend_quiet_run(t[:4], x[:4])
    assert seg.crossing.positions[-4:] == list(zip(t[:4].tolist(), x[:4].tolist()))
    assert seg.last_position == (int(t[3]), "sim_bridge", float(x[3]))
