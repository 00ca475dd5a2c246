#!/usr/bin/env python3
"""Recorder benchmark: messages published vs recorded, recorder CPU, max rate without loss.

    python bench/bench_recorder.py                 # the benchmark, one JSON document
    python bench/bench_recorder.py --quick         # shorter runs
    python bench/bench_recorder.py --compression-only   # zstd / lz4 / none: size, CPU, replay
    python bench/bench_recorder.py publish ...     # the paced test publisher alone

The ``publish`` sub-command is the test publisher used by tests/test_recorder.py and
tests/test_bag_repair.py too: both IMU topics at ``--rate`` Hz (stamps on the contract's
sample grid from the wall time at start, paced to real time), /vehicle/position every
``POSITION_DECIMATION``-th sample and the latched /sim/bridge_modes once. It waits for
``--wait-subs`` subscribers per topic, publishes for ``--duration`` s, waits until
every reliable sample is acknowledged and prints one JSON line: the published counts,
``t0_ns`` (the stamp of sample 0) and a timeline ``[[wall_ns, samples_published], ...]``
every 50 ms (so a test knows what had been sent at any instant).

Run it with the workspace sourced (``source ros2_ws/install/setup.bash``).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def publish(argv) -> int:
    ap = argparse.ArgumentParser(prog='bench_recorder.py publish')
    ap.add_argument('--rate', type=float, default=2000.0, help='IMU samples per s per topic')
    ap.add_argument('--duration', type=float, default=5.0, help='s of publishing')
    ap.add_argument('--wait-subs', type=int, default=1, help='subscribers to wait for')
    ap.add_argument('--wait-timeout', type=float, default=20.0)
    ap.add_argument('--no-position', action='store_true')
    ap.add_argument('--no-modes', action='store_true')
    ap.add_argument('--vehicle', default='',
                    help="vehicle id (namespace): publish /ID/vehicle/... ('' = none)")
    ap.add_argument('--noise', action='store_true',
                    help='gravity + Gaussian noise on z (as a real sensor; the default ramp '
                         'compresses unrealistically well)')
    a = ap.parse_args(argv)

    import rclpy
    from rclpy.duration import Duration
    from cp_msgs_py import imu, modes, position, qos, topics

    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    specs = [topics.vehicle_spec('body', a.vehicle), topics.vehicle_spec('axle', a.vehicle)]
    if not a.no_position:
        specs.append(topics.vehicle_spec('position', a.vehicle))
    body_topic, axle_topic, pos_topic = (topics.vehicle_topic(s, a.vehicle)
                                         for s in ('body', 'axle', 'position'))
    from cp_estimator.nodes.recorder import message_class
    pubs = {s.name: node.create_publisher(message_class(s.type_name), s.name,
                                          qos.profile_for(s)) for s in specs}
    if not a.no_modes:
        from std_msgs.msg import Float64MultiArray
        modes_pub = node.create_publisher(Float64MultiArray, topics.BRIDGE_MODES_TOPIC,
                                          qos.latched_qos())
        modes_pub.publish(modes.build_bridge_modes([5.659, 22.64, 50.93]))
    deadline = time.monotonic() + a.wait_timeout
    while any(p.get_subscription_count() < a.wait_subs for p in pubs.values()):
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'no subscriber'}), flush=True)
            return 1
        time.sleep(0.05)
    time.sleep(0.3)  # both ends matched

    body = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID)
    axle = imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID)
    pos = position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID)
    pub_b = pubs[body_topic].publish
    pub_a = pubs[axle_topic].publish
    pub_p = pubs[pos_topic].publish if not a.no_position else None
    import numpy as np
    rng = np.random.default_rng(0)
    noise = (topics.STANDARD_GRAVITY + 0.05 * rng.standard_normal((2, 4096))).tolist()
    period_ns = int(round(1e9 / a.rate))
    n_total = int(round(a.duration * a.rate))
    t0 = time.time_ns()
    k = 0
    n_pos = 0
    timeline = []
    next_mark = 0
    while k < n_total:
        now = time.time_ns()
        due = min(n_total, (now - t0) // period_ns + 1)
        while k < due:
            stamp = t0 + k * period_ns
            if a.noise:
                pub_b(body.pack(stamp, noise[0][k % 4096]))
                pub_a(axle.pack(stamp, noise[1][k % 4096]))
            else:
                pub_b(body.pack(stamp, 0.001 * (k % 100)))
                pub_a(axle.pack(stamp, -0.001 * (k % 100)))
            if pub_p is not None and k % topics.POSITION_DECIMATION == 0:
                pub_p(pos.pack(stamp, -10.0 + k * 1e-3))
                n_pos += 1
            k += 1
        if now >= next_mark:
            timeline.append([now, k])
            next_mark = now + 50_000_000
        time.sleep(0.002)
    t_end = time.time_ns()
    timeline.append([t_end, k])
    acked = all(p.wait_for_all_acked(Duration(seconds=10.0)) for p in pubs.values())
    counts = {body_topic: k, axle_topic: k}
    if pub_p is not None:
        counts[pos_topic] = n_pos
    if not a.no_modes:
        counts[topics.BRIDGE_MODES_TOPIC] = 1
    wall_s = (t_end - t0) / 1e9
    print(json.dumps({'published': counts, 't0_ns': t0, 'period_ns': period_ns,
                      'wall_s': wall_s, 'achieved_rate_hz': k / wall_s if wall_s else 0.0,
                      'acked': acked, 'timeline': timeline}), flush=True)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --- the benchmark ----------------------------------------------------------------------

def _cpu_ticks(pid: int) -> int:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime (fields 14, 15)


def run_once(rate: float, duration: float, workdir: str, name: str, params=(),
             pub_args=()) -> dict:
    """One recorder + publisher run; returns published, recorded, CPU share."""
    extra = [a for p in params for a in ('-p', p)]
    rec = subprocess.Popen(
        ['ros2', 'run', 'cp_estimator', 'recorder', '--ros-args', '-p', f'output_dir:={workdir}',
         '-p', f'bag_name:={name}', *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    pub = subprocess.Popen([sys.executable, os.path.abspath(__file__), 'publish', '--rate',
                            str(rate), '--duration', str(duration), *pub_args],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    hz = os.sysconf('SC_CLK_TCK')
    time.sleep(1.0)
    c0, w0 = _cpu_ticks(rec.pid), time.monotonic()
    pub_out, pub_err = pub.communicate(timeout=duration + 60)
    c1, w1 = _cpu_ticks(rec.pid), time.monotonic()
    time.sleep(1.0)
    rec.send_signal(signal.SIGINT)
    rec_out, rec_err = rec.communicate(timeout=30)
    try:
        pub_json = json.loads(pub_out.strip().splitlines()[-1])
        published = pub_json['published']
        recorded = json.loads(rec_out.strip().splitlines()[-1])['counts']
    except (IndexError, ValueError, KeyError):
        return {'rate_hz': rate, 'error': (pub_err + rec_err)[-500:]}
    lost = {t: n - recorded.get(t, 0) for t, n in published.items()}
    return {'rate_hz_per_imu_topic': rate,
            'achieved_rate_hz_per_imu_topic': round(pub_json['achieved_rate_hz'], 1),
            'msgs_per_s_total': round(pub_json['achieved_rate_hz'] * 2.1, 1),
            'published': published, 'recorded': recorded, 'lost': lost,
            'recorder_cpu_share': round((c1 - c0) / hz / (w1 - w0), 3),
            'exit_code': rec.returncode}


def _replay_s(bag: str, repeats: int = 3) -> float:
    """Best wall time of replay_bag over a bag (in-process: the reading + segmentation)."""
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.commands.replay import replay_bag
    config = build_configs({})
    best = float('inf')
    for _ in range(repeats):
        t = time.perf_counter()
        replay_bag(bag, config)
        best = min(best, time.perf_counter() - t)
    return best


def compression_compare(duration: float, workdir: str) -> dict:
    """The recorder at the contract's rates (2 x 2 kHz IMU + 200 Hz position, noisy z as a real
    sensor) with each chunk compression: bag size, recorder CPU, loss, replay time."""
    out = {}
    for comp in ('none', 'zstd', 'lz4'):
        r = run_once(2000.0, duration, workdir, f'comp_{comp}', params=[f'compression:={comp}'],
                     pub_args=['--noise'])
        bag = os.path.join(workdir, f'comp_{comp}')
        size = sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag))
        total = sum(r.get('recorded', {}).values())
        replay_s = _replay_s(bag)
        out[comp] = {'bag_bytes': size, 'bytes_per_msg': round(size / max(total, 1), 1),
                     'recorder_cpu_share': r.get('recorder_cpu_share'),
                     'lost': r.get('lost'), 'messages': total,
                     'replay_s': round(replay_s, 4),
                     'replay_msgs_per_s': round(total / replay_s)}
    for comp in ('zstd', 'lz4'):
        out[comp]['size_ratio_none_over_this'] = round(
            out['none']['bytes_per_msg'] / out[comp]['bytes_per_msg'], 2)
        out[comp]['replay_time_vs_none'] = round(out[comp]['replay_s'] / out['none']['replay_s'], 3)
    return out


def bench(argv) -> int:
    ap = argparse.ArgumentParser(prog='bench_recorder.py')
    ap.add_argument('--duration', type=float, default=15.0)
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--rates', default='2000,4000,6000,8000,10000',
                    help='per-IMU-topic rates for the max-rate search')
    ap.add_argument('--compression-only', action='store_true',
                    help='only the zstd / lz4 / none comparison')
    a = ap.parse_args(argv)
    duration = 5.0 if a.quick else a.duration
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        out['compression'] = compression_compare(3.0 if a.quick else min(duration, 8.0), tmp)
        if a.compression_only:
            print(json.dumps(out, indent=1))
            return 0
        out['nominal'] = run_once(2000.0, duration, tmp, 'nominal')
        ladder = []
        max_ok = None
        for i, rate in enumerate(float(r) for r in a.rates.split(',')):
            r = run_once(rate, min(duration, 8.0), tmp, f'rate{i}')
            ladder.append(r)
            if 'lost' in r and not any(r['lost'].values()):
                max_ok = rate
            else:
                break
        out['ladder'] = ladder
        out['max_rate_without_loss_hz_per_imu_topic'] = max_ok
        out['max_total_msgs_per_s_without_loss'] = None if max_ok is None else max_ok * 2.1
        out['note'] = ('rates are per IMU topic (2 IMU topics + position at 1/10 = 2.1x '
                       'messages/s in total); the paced Python publisher shares the 2 cores, '
                       'so the top of the ladder can be publisher-limited (see achieved_rate)')
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'publish':
        sys.exit(publish(sys.argv[2:]))
    sys.exit(bench(sys.argv[1:]))
