"""pass_listener: count what arrives on the contract topics while bridge_pass runs.

``ros2 run cp_sim pass_listener [--expect N] [--idle S] [--timeout S] [--json-only]``

Subscribes to the simulator's topics (and the estimator's results) with the contract QoS,
counts messages per topic, checks that IMU stamps advance by exactly one sample period
(gaps = lost samples), prints the true bridge frequencies from ``/sim/bridge_modes`` (per
bridge id on a route), keeps the sequence of position frame ids (the bridges passed), then a
table and, as the last stdout line, JSON. It exits when the publisher is done: ``--idle``
seconds without a message after some have arrived, or ``--expect`` IMU messages on each
IMU topic, or when the publisher's IMU writers have left the graph and nothing came for
0.5 s, or at ``--timeout`` (exit 1 if nothing arrived by then).

Subscriptions are ``raw=True`` and spun by rclpy's EventsExecutor (cp_msgs_py.rx):
measured on the dev machine it receives a 1 m/s crossing losslessly up to 8x real time,
at ~14 % of a core at 1x, where the textbook subscriber (SingleThreadedExecutor,
deserialised messages) needs ~50 % and loses a third of the samples at 2x.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from cp_msgs_py import imu, modes, position, qos, report, rx, topics

LISTENED = (topics.BODY_IMU, topics.AXLE_IMU, topics.POSITION, topics.BRIDGE_MODES,
            topics.BRIDGE_FREQUENCY, topics.CROSSING_REPORT)


class TopicStats:
    """Count, stamps and sequence gaps of one topic."""

    def __init__(self, step_ns: int | None):
        self.count = 0
        self.first_ns = None
        self.last_ns = None
        self.gaps = 0          # missing messages inferred from stamp steps
        self.out_of_order = 0
        self.step_ns = step_ns

    def add(self, stamp_ns: int) -> None:
        self.count += 1
        if self.first_ns is None:
            self.first_ns = stamp_ns
        elif self.step_ns:
            d = stamp_ns - self.last_ns
            if d <= 0:
                self.out_of_order += 1
            elif d > self.step_ns:
                # a gap of more than 0.5 s is a pause between passes, not a loss
                missing = d // self.step_ns - 1
                if d < 500_000_000:
                    self.gaps += missing
        self.last_ns = stamp_ns

    def as_dict(self) -> dict:
        d = {'count': self.count}
        if self.step_ns:
            d.update(gaps=self.gaps, out_of_order=self.out_of_order)
        if self.first_ns is not None:
            d.update(first_stamp_s=self.first_ns / 1e9, last_stamp_s=self.last_ns / 1e9)
        return d


class PassListener:
    def __init__(self, node):
        self.node = node
        self.stats = {}
        self.bridge_modes_hz = None
        self.bridge_modes_by_id = {}
        self.position_frame_ids = []   # the position frame_id each time it changes
        self.frequencies_hz = []
        self.reports = []
        self.last_rx = None
        self.first_rx = None
        pos_step = topics.SAMPLE_PERIOD_NS * topics.POSITION_DECIMATION
        for spec in LISTENED:
            step = {topics.IMU_TYPE: topics.SAMPLE_PERIOD_NS,
                    topics.POSITION_TYPE: pos_step}.get(spec.type_name)
            self.stats[spec.name] = TopicStats(step)
            node.create_subscription(topics.message_class(spec.type_name), spec.name,
                                     self._callback(spec), qos.profile_for(spec), raw=True)

    def _callback(self, spec):
        stats = self.stats[spec.name]
        if spec.type_name == topics.IMU_TYPE:
            def cb(raw):
                stats.add(imu.imu_stamp_z_cdr(raw)[0])
                self._touch()
        elif spec.type_name == topics.POSITION_TYPE:
            def cb(raw):
                p = position.parse_position_cdr(raw)
                stats.add(p.stamp_ns)
                if not self.position_frame_ids or self.position_frame_ids[-1] != p.bridge_id:
                    self.position_frame_ids.append(p.bridge_id)
                self._touch()
        elif spec.name == topics.BRIDGE_MODES_TOPIC:
            def cb(raw):
                stats.count += 1
                bridge_id, self.bridge_modes_hz = modes.parse_bridge_modes_by_id(raw)
                self.bridge_modes_by_id[bridge_id] = self.bridge_modes_hz
                print(f'bridge modes {bridge_id} (FE, Hz): ' + ', '.join(
                    f'{f:.3f}' for f in self.bridge_modes_hz), flush=True)
        elif spec.name == topics.BRIDGE_FREQUENCY_TOPIC:
            def cb(raw):
                stats.count += 1
                self.frequencies_hz.append(report.parse_bridge_frequency(raw))
                self._touch()
        else:
            def cb(raw):
                stats.count += 1
                self.reports += [r.to_dict() for r in report.parse_crossing_report(raw)]
                self._touch()
        return cb

    def _touch(self):
        self.last_rx = time.monotonic()
        if self.first_rx is None:
            self.first_rx = self.last_rx

    def imu_counts(self):
        return [self.stats[t].count for t in (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)]

    def result(self) -> dict:
        return {
            'node': 'pass_listener',
            'received': {t: s.count for t, s in self.stats.items()},
            'topics': {t: s.as_dict() for t, s in self.stats.items()},
            'bridge_modes_hz': self.bridge_modes_hz,
            'bridge_modes_by_id': self.bridge_modes_by_id,
            'position_frame_ids': self.position_frame_ids,
            'bridge_frequency_hz': self.frequencies_hz,
            'crossing_reports': self.reports,
            'rx_span_s': (round(self.last_rx - self.first_rx, 3)
                          if self.first_rx is not None else 0.0),
        }


def table(result: dict) -> str:
    rows = [f'{"topic":<24} {"count":>8} {"gaps":>6}']
    for t, d in result['topics'].items():
        rows.append(f'{t:<24} {d["count"]:>8} {d.get("gaps", ""):>6}')
    return '\n'.join(rows)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='ros2 run cp_sim pass_listener',
                                 description='Count the contract topics while bridge_pass runs.')
    ap.add_argument('--expect', type=int, default=0, metavar='N',
                    help='exit once N messages arrived on each IMU topic (0: off)')
    ap.add_argument('--idle', type=float, default=10.0, metavar='S',
                    help='exit S s after the last message, once some arrived (default 10)')
    ap.add_argument('--timeout', type=float, default=120.0, metavar='S',
                    help='give up after S s in all (default 120); exit 1 if nothing arrived')
    ap.add_argument('--json-only', action='store_true', help='print only the JSON line')
    args = ap.parse_args(argv)
    for name in ('idle', 'timeout'):
        if getattr(args, name) <= 0:
            ap.error(f'--{name} {getattr(args, name)}: must be > 0 (seconds)')
    if args.expect < 0:
        ap.error(f'--expect {args.expect}: must be >= 0')
    return args


def main(args=None) -> int:
    from rclpy.utilities import remove_ros_args
    argv = remove_ros_args(sys.argv if args is None else args)[1:]
    opts = parse_args(argv)
    rclpy.init(args=args)
    node = rclpy.create_node('pass_listener')
    listener = PassListener(node)
    executor = rx.make_executor()
    executor.add_node(node)
    start = time.monotonic()
    code = 0
    seen_publisher = False
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if opts.expect and min(listener.imu_counts()) >= opts.expect:
                break
            if listener.last_rx is not None and now - listener.last_rx > opts.idle:
                break
            # the publisher is done when its IMU writers leave the graph (it waits for
            # all samples to be acknowledged first): drain what is queued, then stop
            n_pub = node.count_publishers(topics.AXLE_IMU_TOPIC)
            seen_publisher |= n_pub > 0
            if seen_publisher and n_pub == 0 and listener.last_rx is not None \
                    and now - listener.last_rx > 0.5:
                break
            if now - start > opts.timeout:
                if listener.last_rx is None:
                    code = 1
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    result = listener.result()
    if code == 1:
        print(f'pass_listener: nothing received within {opts.timeout:g} s', file=sys.stderr)
    if not opts.json_only:
        print(table(result))
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
