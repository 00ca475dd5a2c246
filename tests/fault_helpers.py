"""Helpers for the fault tests: run executables, check their errors, make bad-data bags.

* :func:`run` / :func:`run_many` - ``ros2 run PKG EXE ARGS`` to completion (several at
  once: the error-path runs are short and mostly start-up), on the session's isolated
  DDS domain.
* :func:`assert_clean_error` - non-zero exit, no traceback, one line on stderr naming
  the parameter and its value.
* :func:`crossing_events` / :func:`write_bag` - synthetic drives from the simulator
  (``cp_sim.model.vbi``): one good crossing per call, optionally with one fault (NaN, Inf,
  stamps out of order or duplicated, a stream missing, a gap, the position stopping or
  going back, another bridge id) and written as a rosbag2 MCAP bag with CRCs.
* ``python tests/fault_helpers.py play BAG [--rate-factor F]`` - a paced publisher of a
  bag's contract topics as raw CDR (the live-node tests play the same bags to the
  estimator that replay reads).
"""
from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from ros_helpers import ROOT, isolated_env, ros2_run_cmd  # noqa: E402

for _pkg in ('cp_msgs_py', 'cp_sim', 'cp_estimator'):
    _p = os.path.join(ROOT, 'ros2_ws', 'src', _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)

from cp_msgs_py import imu, position, temperature, topics  # noqa: E402

PERIOD_NS = topics.SAMPLE_PERIOD_NS
BRIDGE_L = 15.0
GOOD_SPEED = 8.0          # 15 m in 1.9 s: a short valid crossing
APPROACH_M, RUNOUT_M = 1.0, 0.5
F1_HZ = 5.659             # Table 1 bridge, intact


# --- running executables --------------------------------------------------------------

def run(package, executable, *args, timeout=60, cwd=None, env=None, fsize_limit=None):
    """``ros2 run`` to completion; a CompletedProcess with text stdout/stderr.

    A run still going after ``timeout`` s (e.g. a node that accepted a bad parameter and
    runs on) is killed with its process group; its returncode is then None and
    ``timed_out`` True. It gets SIGABRT first: with PYTHONFAULTHANDLER set, Python prints
    where each of its threads was, so the failure message shows where it hung.
    """
    argv, env_add = ros2_run_cmd(package, executable, *args)
    full_env = isolated_env(**env_add)
    full_env.setdefault('PYTHONFAULTHANDLER', '1')
    if env:
        full_env.update(env)
    def preexec():   # own process group; RLIMIT_FSIZE: writes fail as on a full disk
        os.setsid()
        if fsize_limit is not None:
            import resource
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_limit, fsize_limit))

    p = subprocess.Popen(argv, env=full_env, cwd=cwd or HERE, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
                         preexec_fn=preexec)
    timed_out = False
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        out, err = _stop_hung(p)
    res = subprocess.CompletedProcess(argv, None if timed_out else p.returncode, out, err)
    res.timed_out = timed_out
    return res


def _signal_group(p, sig):
    try:
        os.killpg(p.pid, sig)
    except ProcessLookupError:
        pass


def _stop_hung(p):
    """SIGABRT (faulthandler's traceback of every thread), then SIGKILL: (stdout, stderr)."""
    _signal_group(p, signal.SIGABRT)
    try:
        return p.communicate(timeout=5.0)
    except subprocess.TimeoutExpired:
        _signal_group(p, signal.SIGKILL)
        return p.communicate()


def run_many(commands, jobs=3, timeout=60):
    """[(package, executable, *args), ...] -> CompletedProcess list, ``jobs`` at a time."""
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(lambda c: run(*c, timeout=timeout), commands))


def assert_clean_error(res, *needles, one_line=True):
    """Non-zero exit, no Python traceback, an error line on stderr containing ``needles``."""
    err = res.stderr
    desc = f'rc={res.returncode}\n--- stderr\n{err[-3000:]}\n--- stdout\n{res.stdout[-1000:]}'
    assert not getattr(res, 'timed_out', False), f'still running (bad input accepted?)\n{desc}'
    assert res.returncode != 0, desc
    assert 'Traceback' not in err and 'Traceback' not in res.stdout, desc
    lines = [ln for ln in err.splitlines() if ln.strip()]
    hits = [ln for ln in lines if all(n in ln for n in needles)]
    assert hits, f'no stderr line names {needles}\n{desc}'
    if one_line:
        assert len(lines) == 1, f'expected one line on stderr\n{desc}'
    return hits[0]


# --- synthetic drives -------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _simulated(speed, seed):
    from cp_sim.model.vbi import Scenario, simulate
    c = simulate(Scenario(speed_mps=speed, road=None, approach_m=APPROACH_M, runout_m=RUNOUT_M,
                          noise_ratio=0.02, noise_seed=seed))
    return c.x_m.copy(), c.body_acc_meas_mps2.copy(), c.axle_acc_meas_mps2.copy()


FAULTS = ('nan', 'inf', 'out_of_order', 'duplicate', 'no_axle', 'no_body', 'gap',
          'position_stops', 'position_back', 'position_back_and_on', 'unknown_bridge')


def crossing_events(t0_ns, speed=GOOD_SPEED, fault=None, seed=0,
                    bridge_id=topics.DEFAULT_BRIDGE_ID):
    """Messages of one drive over the bridge from stamp t0_ns: (events, end stamp ns).

    An event is (log time ns, topic, stamp ns, value, bridge id); value is the dynamic
    z acceleration (IMU) or x in m (position). Log times are the nominal sample slots
    (receive order), so a fault that moves a stamp changes the stamp, not the order.
    """
    x, body, axle = _simulated(speed, seed)
    x, body, axle = x.copy(), body.copy(), axle.copy()
    n = x.size
    stamps = [t0_ns + i * PERIOD_NS for i in range(n)]
    mid = int(next(i for i in range(n) if x[i] >= BRIDGE_L / 2))
    body_st, axle_st = list(stamps), list(stamps)
    keep_body = [True] * n
    keep_axle = [True] * n
    pos_x = {i: float(x[i]) for i in range(0, n, topics.POSITION_DECIMATION)}
    if fault == 'nan':
        body[mid] = float('nan')
    elif fault == 'inf':
        axle[mid:mid + 3] = float('inf')
    elif fault == 'out_of_order':
        body_st[mid], body_st[mid + 1] = body_st[mid + 1], body_st[mid]
    elif fault == 'duplicate':
        axle_st[mid + 1] = axle_st[mid]
    elif fault == 'no_axle':
        keep_axle = [False] * n
    elif fault == 'no_body':
        keep_body = [False] * n
    elif fault == 'gap':          # 50 ms lost on both streams mid-bridge
        for i in range(mid, mid + 100):
            keep_body[i] = keep_axle[i] = False
    elif fault == 'position_stops':
        pos_x = {i: v for i, v in pos_x.items() if i <= mid}
    elif fault == 'position_back':  # reverses at midspan and drives off the entry
        pos_x = {i: (v if i <= mid else float(2 * x[mid] - x[i])) for i, v in pos_x.items()}
    elif fault == 'position_back_and_on':
        # backs up 0.16 m at midspan (0.04 m per position sample, each step within
        # backwards_tolerance_m), then drives on over the exit
        r = 40
        back = {i: float(x[mid] - 0.04 * (i - mid) / topics.POSITION_DECIMATION)
                for i in pos_x if mid < i <= mid + r}
        offset = float(x[mid + r] - x[mid]) + 0.16
        pos_x = {i: back.get(i, v if i <= mid else float(x[i] - offset))
                 for i, v in pos_x.items()}
    elif fault == 'unknown_bridge':
        bridge_id = 'unknown_bridge'
    elif fault is not None:
        raise ValueError(fault)
    ev = []
    for i in range(n):
        if keep_body[i]:
            ev.append((stamps[i] + 1000, topics.BODY_IMU_TOPIC, body_st[i], float(body[i]), None))
        if keep_axle[i]:
            ev.append((stamps[i] + 2000, topics.AXLE_IMU_TOPIC, axle_st[i], float(axle[i]), None))
        if i in pos_x:
            ev.append((stamps[i] + 3000, topics.POSITION_TOPIC, stamps[i], pos_x[i], bridge_id))
    return ev, stamps[-1]


def drive(plan, t0_ns=0, gap_s=0.3):
    """Events of consecutive drives; plan = [(speed, fault), ...]. Returns (events, windows)
    with windows[k] = (first stamp, last stamp) of drive k in s."""
    events, windows = [], []
    t = t0_ns
    for k, (speed, fault) in enumerate(plan):
        ev, end = crossing_events(t, speed, fault, seed=k)
        events.extend(ev)
        windows.append((t * 1e-9, end * 1e-9))
        t = end + int(gap_s * 1e9)
    return events, windows


def write_bag(path, events, topics_wanted=None, wrong_type=None):
    """A rosbag2 MCAP bag (CRC'd chunks, metadata v9) of the events.

    ``topics_wanted`` restricts the topics; ``wrong_type`` = a topic whose messages are
    written as std_msgs/msg/Float64 instead.
    """
    from cp_estimator.bags import reader as bag_io
    from cp_msgs_py import bag as cp_bag
    from rosbags.rosbag2 import StoragePlugin
    store = cp_bag.typestore()
    writers = {topics.BODY_IMU_TOPIC: imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID).pack,
               topics.AXLE_IMU_TOPIC: imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID).pack,
               # value = deg C
               topics.TEMPERATURE_TOPIC: temperature.TemperatureCdrWriter(topics.TEMPERATURE_FRAME_ID).pack}
    pos_writers = {}
    f64 = cp_bag.serialize(store.types['std_msgs/msg/Float64'](data=1.0))
    conns = {}
    with bag_io.crc_writer_class()(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for log_ns, topic, stamp, value, bridge_id in sorted(events, key=lambda e: e[0]):
            if topics_wanted is not None and topic not in topics_wanted:
                continue
            typ = 'std_msgs/msg/Float64' if topic == wrong_type else topics.TOPIC_TYPES[topic]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=store,
                                                offered_qos_profiles=cp_bag.offered_qos(topic))
            if topic == wrong_type:
                data = f64
            elif topic == topics.POSITION_TOPIC:
                pw = pos_writers.get(bridge_id)
                if pw is None:
                    pw = pos_writers[bridge_id] = position.PositionCdrWriter(bridge_id).pack
                data = pw(stamp, value)
            else:
                data = writers[topic](stamp, value)
            w.write(conns[topic], log_ns, data)
    return path


def reports_in(reports, window):
    """Reports whose crossing lies inside a drive's stamp window (s)."""
    lo, hi = window
    return [r for r in reports
            if r.get('t_enter') is not None and lo - 1e-6 <= r['t_enter'] <= hi + 1e-6]


def json_lines(text):
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith('{'):
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if record.get('kind') != 'bridge_state':   # crossing lines (and node summaries) only
                out.append(record)
    return out


def rss_bytes(pid='self'):
    with open(f'/proc/{pid}/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


# --- a paced player of a bag, as a ROS publisher ---------------------------------------

def play(argv) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog='fault_helpers.py play')
    ap.add_argument('bag')
    ap.add_argument('--rate-factor', type=float, default=2.0)
    ap.add_argument('--wait-timeout', type=float, default=30.0)
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.duration import Duration
    from cp_estimator.bags import reader as bag_io
    from cp_estimator.nodes.recorder import message_class
    from cp_msgs_py import qos
    with bag_io.open_bag(a.bag) as bag:
        specs = [s for s in (topics.BODY_IMU, topics.AXLE_IMU, topics.POSITION, topics.TEMPERATURE)
                 if s.name in bag.topics]
        msgs = [(m.topic, m.log_time_ns, m.data) for m in bag.messages([s.name for s in specs])]
    rclpy.init()
    node = rclpy.create_node('fault_player')
    pubs = {s.name: node.create_publisher(message_class(s.type_name), s.name, qos.profile_for(s))
            for s in specs}
    deadline = time.monotonic() + a.wait_timeout
    while any(p.get_subscription_count() < 1 for p in pubs.values()):
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'no subscriber'}), flush=True)
            return 1
        time.sleep(0.05)
    time.sleep(1.0)   # the reader side of discovery may lag the writer side
    first = msgs[0][1]
    t0 = time.monotonic()
    counts = {}
    i = 0
    while i < len(msgs):
        due_ns = first + (time.monotonic() - t0) * a.rate_factor * 1e9
        while i < len(msgs) and msgs[i][1] <= due_ns:
            topic, _, data = msgs[i]
            pubs[topic].publish(data)
            counts[topic] = counts.get(topic, 0) + 1
            i += 1
        time.sleep(0.004)
    acked = all(p.wait_for_all_acked(Duration(seconds=10.0)) for p in pubs.values())
    print(json.dumps({'published': counts, 'acked': acked,
                      'wall_s': round(time.monotonic() - t0, 3)}), flush=True)
    time.sleep(0.3)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'play':
        sys.exit(play(sys.argv[2:]))
    sys.exit(f'usage: {sys.argv[0]} play BAG [--rate-factor F]')
