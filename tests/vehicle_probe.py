"""A subscriber for the bridge_pass tests: ``python tests/vehicle_probe.py VEHICLE_ID [--idle S]``.

Subscribes (raw CDR, contract QoS, EventsExecutor) to every vehicle topic of one vehicle
(namespace VEHICLE_ID, '-' for none) and prints, as its last stdout line, JSON per topic:
count, stamps (ns), IMU x and z as sent, fix lat/lon, position x. Exits ``--idle`` seconds
after the last message (with ``--done-file PATH``, once that file exists too: the publisher
is done, a pause between its passes is not the end), or at ``--timeout``. Run it on the session's isolated domain
(ros_helpers.ProcGroup.ros2_run_plain).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('vehicle_id')
    ap.add_argument('--idle', type=float, default=3.0)
    ap.add_argument('--timeout', type=float, default=60.0)
    ap.add_argument('--done-file', default=None)
    opts = ap.parse_args(argv)
    vid = '' if opts.vehicle_id == '-' else opts.vehicle_id

    import rclpy
    from cp_msgs_py import imu, navsat, position, qos, rx, topics

    rclpy.init()
    node = rclpy.create_node('vehicle_probe')
    data = {}
    last = [None]

    def subscribe(stream):
        spec = topics.vehicle_spec(stream, vid)
        if spec.type_name not in (topics.IMU_TYPE, topics.POSITION_TYPE, topics.FIX_TYPE):
            return      # vehicle/temperature: not a stream the probe measures
        d = data[spec.name] = {'count': 0, 'stamps_ns': [], 'x': [], 'z': [], 'frame_id': None}
        if spec.type_name == topics.IMU_TYPE:
            def cb(raw):
                if d['frame_id'] is None:
                    d['frame_id'] = imu.parse_imu_cdr(raw).frame_id
                s, x, _, z = imu.imu_stamp_xyz_cdr(raw)
                d['stamps_ns'].append(s)
                d['x'].append(x)
                d['z'].append(z)
                d['count'] += 1
                last[0] = time.monotonic()
        elif spec.type_name == topics.POSITION_TYPE:
            def cb(raw):
                p = position.parse_position_cdr(raw)
                d['stamps_ns'].append(p.stamp_ns)
                d['x'].append(p.x_m)
                d['count'] += 1
                last[0] = time.monotonic()
        elif spec.type_name == topics.FIX_TYPE:
            def cb(raw):
                f = navsat.parse_fix_cdr(raw)
                d['stamps_ns'].append(f.stamp_ns)
                d['x'].append(f.latitude_deg)
                d['z'].append(f.longitude_deg)
                d['count'] += 1
                last[0] = time.monotonic()
        node.create_subscription(topics.message_class(spec.type_name), spec.name, cb,
                                 qos.profile_for(spec), raw=True)

    for stream in topics.VEHICLE_STREAMS:
        subscribe(stream)
    executor = rx.make_executor()
    executor.add_node(node)
    start = time.monotonic()
    print('probe ready', file=sys.stderr, flush=True)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if last[0] is not None and now - last[0] > opts.idle and (
                    opts.done_file is None or os.path.exists(opts.done_file)):
                break
            if now - start > opts.timeout:
                break
    except KeyboardInterrupt:
        pass
    print(json.dumps(data), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
