"""Transport benchmark: is every bridge_pass message delivered, and up to what speed-up?

    python bench/bench_transport.py [--quick] [--subscriber listener|plain|both]

Runs ``ros2 run cp_sim bridge_pass`` (python -m fallback without ros2) and a subscriber in
another process on an isolated DDS domain, for one 1 m/s crossing of the paper's 15 m
bridge (10 m approach + 5 m run-out = 30 s, 60001 samples per IMU topic):

1. at real-time factor 1: messages published vs received per topic, loss, CPU;
2. real-time factors 1, 2, 3, 5, 8, 13, ... until something is lost or the publisher
   cannot keep the pace: the highest lossless factor.

Subscribers: ``listener`` = cp_sim.bridge_pass.listener (raw CDR + EventsExecutor, the pattern
the contract recommends); ``plain`` = the textbook rclpy subscriber (SingleThreadedExecutor,
deserialised Imu messages), i.e. what a straightforward node takes. Prints one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, 'tests'))
sys.path.insert(0, os.path.join(ROOT, 'ros2_ws', 'src', 'cp_msgs_py'))

from ros_helpers import Proc, isolated_env, ros2_run_cmd, work_folder  # noqa: E402

PLAIN_SUBSCRIBER = r'''
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from cp_msgs_py import imu, position, qos, topics
rclpy.init()
node = rclpy.create_node('plain_subscriber')
counts = {}
last = [None]
def sub(spec, parse):
    counts[spec.name] = 0
    def cb(msg):
        parse(msg)
        counts[spec.name] += 1
        last[0] = time.monotonic()
    node.create_subscription(topics.message_class(spec.type_name), spec.name, cb,
                             qos.profile_for(spec))
sub(topics.BODY_IMU, imu.imu_stamp_z)
sub(topics.AXLE_IMU, imu.imu_stamp_z)
sub(topics.POSITION, position.parse_position)
ex = SingleThreadedExecutor()
ex.add_node(node)
t0 = time.monotonic()
while time.monotonic() - t0 < float(sys.argv[1]):
    ex.spin_once(timeout_sec=0.1)
    if last[0] is not None and time.monotonic() - last[0] > 3.0:
        break
print(json.dumps({'received': counts}), flush=True)
'''

STREAMS = ('/vehicle/body/imu', '/vehicle/axle/imu', '/vehicle/position')


def wait_rusage(proc: Proc, timeout: float):
    """Wait for proc; return (rc, cpu seconds of it and its waited-for children)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, ru = os.wait4(proc.p.pid, os.WNOHANG)
        if pid:
            proc.p.returncode = os.waitstatus_to_exitcode(status)
            return proc.p.returncode, ru.ru_utime + ru.ru_stime
        time.sleep(0.05)
    proc.stop()
    return None, None


def one_run(workdir, rtf: float, subscriber: str, speed: float) -> dict:
    env_sub = isolated_env(PYTHONPATH=os.pathsep.join(
        [os.path.join(ROOT, 'ros2_ws', 'src', p) for p in ('cp_msgs_py', 'cp_sim')]
        + [os.environ.get('PYTHONPATH', '')]))
    track_s = 30.0 / speed
    budget = track_s / (rtf or 4.0) + 60.0
    if subscriber == 'listener':
        argv, add = ros2_run_cmd('cp_sim', 'pass_listener', '--json-only', '--idle', '3',
                                 '--timeout', str(budget))
        sub = Proc(argv, isolated_env(**add), workdir, f'listener_{rtf:g}')
    else:
        sub = Proc([sys.executable, '-c', PLAIN_SUBSCRIBER, str(budget)], env_sub, workdir,
                   f'plain_{rtf:g}')
    argv, add = ros2_run_cmd('cp_sim', 'bridge_pass', '--ros-args', '-p',
                             f'speed_mps:={speed}', '-p', f'real_time_factor:={float(rtf)}',
                             '-p', 'wait_for_subscribers_s:=30.0')
    sim = Proc(argv, isolated_env(**add), workdir, f'bridge_pass_{rtf:g}')
    try:
        rc_sim, cpu_sim = wait_rusage(sim, budget)
        rc_sub, cpu_sub = wait_rusage(sub, 60.0)
        if rc_sim != 0 or rc_sub is None:
            return {'real_time_factor': rtf, 'error': f'bridge_pass rc={rc_sim}, '
                    f'subscriber rc={rc_sub}', 'stderr': sim.stderr()[-500:]}
        sent, got = sim.last_json(), sub.last_json()
    finally:
        sim.stop()
        sub.stop()
    published = {t: sent['published'][t] for t in STREAMS}
    received = {t: got['received'].get(t, 0) for t in STREAMS}
    lost = {t: published[t] - received[t] for t in STREAMS}
    sim_s = sum(p['n_samples'] for p in sent['passes']) / 2000.0
    pub_wall = sum(p['wall_s'] for p in sent['passes'])
    pub_cpu = sum(p['cpu_s'] for p in sent['passes'])
    return {
        'real_time_factor': rtf, 'published': published, 'received': received, 'lost': lost,
        'lossless': all(v == 0 for v in lost.values()) and sent['all_acked'],
        'achieved_factor': round(sim_s / pub_wall, 3) if pub_wall else None,
        'publish_wall_s': round(pub_wall, 3),
        'msgs_per_s': round(sum(published.values()) / pub_wall) if pub_wall else None,
        'cpu_s': {'bridge_pass': round(cpu_sim, 2), 'subscriber': round(cpu_sub, 2)},
        # cores used while publishing: bridge_pass's publish loop only; the subscriber's
        # whole-process CPU (incl. ~0.5 s start-up) over the same window
        'cpu_share_while_publishing': {
            'bridge_pass': round(pub_cpu / pub_wall, 2),
            'subscriber': round(cpu_sub / pub_wall, 2)},
    }


def sweep(workdir, subscriber, speed, factors):
    runs, best = [], None
    for rtf in factors:
        r = one_run(workdir, rtf, subscriber, speed)
        runs.append(r)
        print(json.dumps({'progress': subscriber, **{k: r.get(k) for k in (
            'real_time_factor', 'lost', 'achieved_factor', 'error')}}), file=sys.stderr,
            flush=True)
        if r.get('lossless'):
            best = rtf
        if not r.get('lossless') or (r.get('achieved_factor') or 0) < 0.9 * rtf:
            break  # first loss, or the publisher itself cannot keep the pace
    return runs, best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--subscriber', choices=('listener', 'plain', 'both'), default='both')
    ap.add_argument('--speed', type=float, default=1.0, help='m/s (default 1)')
    ap.add_argument('--quick', action='store_true', help='sweep at 5 m/s instead (shorter)')
    ap.add_argument('--workdir', default=None,
                    help='keep the nodes\' logs here (default: a temporary folder, removed)')
    args = ap.parse_args(argv)
    with work_folder(args.workdir, 'bench_transport_') as workdir:
        return _measure(args, workdir)


def _measure(args, workdir) -> int:
    speed = 5.0 if args.quick else args.speed
    factors = [1, 2, 3, 5, 8, 13, 21, 34, 55]
    kinds = ('listener', 'plain') if args.subscriber == 'both' else (args.subscriber,)
    out = {'bench': 'transport', 'speed_mps': speed, 'samples_per_imu_topic': None,
           'domain_id': int(isolated_env()['ROS_DOMAIN_ID']), 'subscribers': {}}
    for kind in kinds:
        runs, best = sweep(workdir, kind, speed, factors)
        rt1 = runs[0]
        out['subscribers'][kind] = {
            'rtf_1': rt1, 'highest_lossless_rtf': best,
            'sweep': [{k: r.get(k) for k in ('real_time_factor', 'lost', 'achieved_factor',
                                             'msgs_per_s', 'cpu_share_while_publishing',
                                             'error')} for r in runs]}
        if out['samples_per_imu_topic'] is None and 'published' in rt1:
            out['samples_per_imu_topic'] = rt1['published']['/vehicle/body/imu']
    # real_time_factor 0 (the node's 'as fast as lossless' mode) with the listener
    if 'listener' in kinds:
        out['rtf_0_listener'] = one_run(workdir, 0, 'listener', speed)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
