"""Bags as a real vehicle's recorder would write them, from an independent writer and model.

The model: cp_sim.model.vbi.simulate of the paper's quarter car at 2 m/s on a smooth road (no noise in
the simulation); the IMU signals are then taken as continuous (cubic spline through the 2 kHz
simulation) and sampled as two separate devices would: their own rate, stamp jitter, a clock
offset, lost messages, a gap, a tilted mount (the specific-force vector rotated into the sensor
axes), 1 % white noise per axis. Positions come as vehicle/position (100 Hz, exact) and/or as
vehicle/fix (NavSatFix, metres of noise) on a bridge laid out east from an anchor.

The writer is rosbags' own (`rosbags.rosbag2.Writer`, version 9, MCAP, messages serialised by
the rosbags typestore): nothing of ours (no recorder, no CDR writer of cp_msgs_py).
"""
from __future__ import annotations

import functools
import math

import numpy as np

G = 9.80665
SPEED = 2.0
L = 15.0
T_ORIGIN_NS = 1_700_000_000 * 10**9      # a wall-clock-like origin
ANCHOR = (48.137, 11.575)                 # the entry joint; the bridge runs east


@functools.lru_cache(maxsize=2)
def truth(speed=SPEED, rear_delay_s=None):
    """The simulated crossing and splines of its true body/axle accelerations (no gravity)."""
    from scipy.interpolate import CubicSpline
    from cp_sim.model.vbi import Scenario, simulate
    sc = Scenario(speed_mps=speed, road=None, noise_ratio=0.0, fs_hz=2000.0, approach_m=12.0,
                  runout_m=12.0)
    c = simulate(sc)
    body = CubicSpline(c.t_s, c.body_acc_mps2)
    axle = CubicSpline(c.t_s, c.axle_acc_mps2)
    return c, body, axle


def bridge_exit_latlon(span_m=L):
    from cp_msgs_py.geo import from_local_m
    lat, lon = from_local_m(span_m, 0.0, *ANCHOR)
    return float(lat), float(lon)


def registry_yaml(path, bridge_id="sim_bridge", span_m=L):
    lat, lon = bridge_exit_latlon(span_m)
    with open(path, "w") as fh:
        fh.write(f"{bridge_id}:\n  entry: [{ANCHOR[0]!r}, {ANCHOR[1]!r}]\n  exit: [{lat!r}, {lon!r}]\n"
                 f"  span_m: {span_m!r}\n")
    return path


def _sample_times(t_end, rate_hz, jitter_s, offset_s, drop_fraction, gap, rng):
    """True sample instants (s), and the stamps the device writes for them (ns)."""
    n = int(t_end * rate_hz)
    t_true = np.arange(n) / rate_hz + rng.uniform(0, 1 / rate_hz)
    keep = np.ones(n, bool)
    if drop_fraction:
        keep &= rng.random(n) >= drop_fraction
    if gap is not None:
        keep &= ~((t_true >= gap[0]) & (t_true < gap[0] + gap[1]))
    t_true = t_true[keep]
    jitter = rng.uniform(-jitter_s, jitter_s, t_true.size) if jitter_s else 0.0
    # the device's clock runs offset_s behind the true (position) clock
    stamps = T_ORIGIN_NS + np.rint((t_true - offset_s + jitter) * 1e9).astype(np.int64)
    return t_true, stamps


def _rotate_y(f_z, tilt_deg):
    """The specific force (0, 0, f_z) in the axes of a sensor pitched tilt_deg about y."""
    a = math.radians(tilt_deg)
    return np.stack((-math.sin(a) * f_z, np.zeros_like(f_z), math.cos(a) * f_z), axis=1)


def write_bag(path, *, body_rate=2000.0, axle_rate=2000.0, jitter_s=0.0, axle_offset_s=0.0,
              drop_fraction=0.0, gap=None, tilt_deg=0.0, position=True, fix_rate=0.0,
              fix_noise_m=0.0, fix_outage=None, noise=0.01, seed=0, vehicle_id="", z_only=False,
              rear_delay_s=None, fix_margins_s=(20.0, 20.0)):
    """Write one crossing's bag; returns the truth crossing.

    gap: (t_s, duration_s) lost on both streams (in the simulation's time, 0 = x at -approach).
    z_only: the IMU fills only z (x, y NaN): no usable vector.
    rear_delay_s: also rear_body / rear_axle IMUs (a two-axle vehicle), the front's signals
    this much later (the rear axle on the same track: wheelbase / speed)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from cp_msgs_py import topics

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    rng = np.random.default_rng(seed)
    c, body_f, axle_f = truth()
    t_end = float(c.t_s[-1])
    events = []      # (log_ns, topic, msg)

    def header(stamp_ns, frame):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9)), frame_id=frame)

    cov = np.zeros(9)
    unk = np.array([-1.0] + [0.0] * 8)
    streams = [("body", body_rate, 0.0, body_f), ("axle", axle_rate, axle_offset_s, axle_f)]
    if rear_delay_s is not None:
        def later(fn):
            return lambda t: fn(np.clip(t - rear_delay_s, 0.0, t_end))
        streams += [("rear_body", body_rate, 0.0, later(body_f)), ("rear_axle", axle_rate, 0.0, later(axle_f))]
    for stream, rate, offset, fn in streams:
        t_true, stamps = _sample_times(t_end, rate, jitter_s, offset, drop_fraction, gap, rng)
        f = fn(t_true) + G
        noise_sd = noise * float(np.std(fn(c.t_s)))
        vec = _rotate_y(f, tilt_deg) + rng.standard_normal((t_true.size, 3)) * noise_sd
        if z_only:
            vec[:, :2] = np.nan
        topic = topics.vehicle_topic(stream, vehicle_id)
        frame = f"{stream}_imu"
        for s, v in zip(stamps.tolist(), vec.tolist()):
            msg = T["sensor_msgs/msg/Imu"](
                header=header(s, frame), orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1),
                orientation_covariance=unk, angular_velocity=T["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
                angular_velocity_covariance=unk,
                linear_acceleration=T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2]),
                linear_acceleration_covariance=cov)
            events.append((s + 2_000_000, topic, msg))   # 2 ms transport latency
    x_of = lambda t: -12.0 + SPEED * t   # noqa: E731 - the simulation's axle position
    if position:
        topic = topics.vehicle_topic("position", vehicle_id)
        for t in np.arange(0.0, t_end, 0.01):
            s = T_ORIGIN_NS + int(round(t * 1e9))
            msg = T["geometry_msgs/msg/PointStamped"](header=header(s, "sim_bridge"),
                                                      point=T["geometry_msgs/msg/Point"](x=x_of(t), y=0.0, z=0.0))
            events.append((s + 1_000_000, topic, msg))
    if fix_rate:
        from cp_msgs_py.geo import from_local_m
        topic = topics.vehicle_topic("fix", vehicle_id)
        # fixes from well before to well after the bridge (the recording runs on)
        for t in np.arange(-fix_margins_s[0], t_end + fix_margins_s[1], 1.0 / fix_rate):
            if fix_outage is not None and fix_outage[0] <= t < fix_outage[0] + fix_outage[1]:
                continue
            east = x_of(t) + rng.normal(0, fix_noise_m)
            north = 1.5 + rng.normal(0, fix_noise_m)       # the lane is 1.5 m off the axis
            lat, lon = from_local_m(east, north, *ANCHOR)
            s = T_ORIGIN_NS + int(round(t * 1e9))
            msg = T["sensor_msgs/msg/NavSatFix"](
                header=header(s, "gnss"), status=T["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
                latitude=float(lat), longitude=float(lon), altitude=500.0,
                position_covariance=np.diag([fix_noise_m ** 2] * 3).reshape(-1) if fix_noise_m else np.zeros(9),
                position_covariance_type=2)
            events.append((s + 50_000_000, topic, msg))
    events.sort(key=lambda e: e[0])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for log_ns, topic, msg in events:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=store)
            w.write(conns[topic], log_ns, store.serialize_cdr(msg, msg.__msgtype__))
    return c


def true_cp_rms(crossing, estimate, config):
    """RMS of the true CP acceleration over the estimate's window, band-limited the way the
    pipeline band-limits (offset removal + the derivative low-pass)."""
    from cp_estimator.signal.derivatives import low_pass, remove_offset
    fs = estimate.fs_hz
    t_est = estimate.t_s            # s from the entry
    t_entry = 12.0 / SPEED
    t = t_entry + t_est
    cp = np.interp(t, crossing.t_s, crossing.cp_acc_mps2)
    dcfg = config.pipeline.derivative
    cp_f = low_pass(remove_offset(cp, dcfg.detrend), fs, dcfg)
    return float(np.sqrt(np.mean(cp_f ** 2))), float(np.sqrt(np.mean(estimate.cp_acc_mps2 ** 2)))


def play(argv) -> int:
    """`python real_vehicle_bags.py play BAG [--rate-factor F] [--second-axle-publisher]`:
    publish every vehicle topic of the bag (any namespace) in log-time order, F x real time,
    once the estimator has subscribed to all of them (it discovers them from the graph)."""
    import argparse
    import json
    import sys
    import time
    ap = argparse.ArgumentParser(prog="real_vehicle_bags.py play")
    ap.add_argument("bag")
    ap.add_argument("--rate-factor", type=float, default=3.0)
    ap.add_argument("--wait-timeout", type=float, default=30.0)
    ap.add_argument("--second-axle-publisher", action="store_true")
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.duration import Duration
    from cp_estimator.bags import reader as bag_io
    from cp_msgs_py import qos, topics
    with bag_io.open_bag(a.bag, required=()) as bag:
        names = [t for t in bag.topics if topics.parse_vehicle_topic(t)]
        msgs = [(m.topic, m.log_time_ns, m.data) for m in bag.messages(names)]
    rclpy.init()
    node = rclpy.create_node("real_vehicle_player")
    pubs = {}
    for name in names:
        vehicle_id, stream = topics.parse_vehicle_topic(name)
        spec = topics.vehicle_spec(stream, vehicle_id)
        pubs[name] = node.create_publisher(topics.message_class(spec.type_name), name, qos.profile_for(
            topics.BY_NAME[topics.vehicle_topic(stream)]))
    extra = []
    if a.second_axle_publisher:
        for name in names:
            if topics.parse_vehicle_topic(name)[1] == "axle":
                extra.append(node.create_publisher(topics.message_class(topics.IMU_TYPE), name,
                                                   qos.imu_qos()))
    deadline = time.monotonic() + a.wait_timeout
    while any(p.get_subscription_count() < 1 for p in pubs.values()):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber"}), flush=True)
            return 1
        time.sleep(0.05)
    time.sleep(1.5)   # the estimator's graph check runs once a second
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
    print(json.dumps({"published": counts, "acked": acked, "wall_s": round(time.monotonic() - t0, 3)}),
          flush=True)
    time.sleep(0.3)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    import os
    import sys
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    import conftest  # noqa: F401 - the workspace sources on sys.path
    if len(sys.argv) > 1 and sys.argv[1] == "play":
        sys.exit(play(sys.argv[2:]))
    sys.exit(f"usage: {sys.argv[0]} play BAG [--rate-factor F] [--second-axle-publisher]")
