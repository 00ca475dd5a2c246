#!/usr/bin/env python3
"""Replay speed: `replay_bag` over a recorded bag of one 1 m/s crossing, in x real time.

    python bench/bench_replay.py                # synthesise the bag, time replay, one JSON line
    python bench/bench_replay.py --bag DIR      # time replay of an existing bag instead
    python bench/bench_replay.py --keep DIR     # also keep the synthesised bag in DIR
    python bench/bench_replay.py --per-message  # also time the old per-message loop

The bag is what the recorder writes (``bag_io.crc_writer_class()``, CRC'd chunks), built
without a ROS graph: a quarter car (paper Eq. 2, scipy lsim) crossing the default 15 m
bridge at 1 m/s with a 5.66 Hz bridge response plus broadband road content, +g and 2 %
noise, body and axle IMU at 2 kHz (``ImuCdrWriter``) and the position every 10th sample
(``PositionCdrWriter``), from 0.5 s before the entry to 0.5 s after the exit. Log times
are receive times: stamp + a jittered transport latency, written in receive order.

Reported: messages, seconds of data ("crossing_s", stamp span), wall seconds of
``replay_bag`` (best and median of REPEATS, after one warm-up run that primes filter
design caches and imports), x real time = crossing_s / wall_s, the process CPU seconds
(less sensitive to other load on the host) and the host's load average.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
for pkg in ("cp_msgs_py", "cp_estimator"):
    sys.path.insert(0, os.path.join(ROOT, "ros2_ws", "src", pkg))
sys.path.insert(0, os.path.join(ROOT, "tests"))

from cp_estimator.bags.reader import crc_writer_class  # noqa: E402
from cp_estimator.estimator_config import build_configs  # noqa: E402
from cp_estimator.commands.replay import replay_bag  # noqa: E402
from cp_msgs_py import bag as cp_bag  # noqa: E402
from cp_msgs_py import imu, position, topics  # noqa: E402

SPEED_MPS = 1.0
BRIDGE_M = 15.0
MARGIN_S = 0.5
T0_NS = 1_765_000_000 * 1_000_000_000
REPEATS = 5


def synthesise_bag(path: str, speed_mps: float = SPEED_MPS, seed: int = 0) -> dict:
    """Write a recorder-style bag of one crossing to PATH; returns what was written."""
    from qc_ode import quarter_car_response, sines

    fs = topics.SAMPLE_RATE_HZ
    duration = (BRIDGE_M + 2 * MARGIN_S * speed_mps) / speed_mps
    n = int(round(duration * fs))
    t = np.arange(n) / fs
    ub, _ = sines(t, [5.659], 0.05, seed=1)
    ur, _ = sines(t, np.linspace(1.2, 18, 30), 0.004, seed=2)
    body, axle = quarter_car_response(t, ub + ur, x0=np.array([2e-3, 1e-4, 0.0, 0.0]))
    rng = np.random.default_rng(seed)
    body = body + 0.02 * body.std() * rng.standard_normal(n)
    axle = axle + 0.02 * axle.std() * rng.standard_normal(n)
    stamps = T0_NS + np.arange(n, dtype=np.int64) * topics.SAMPLE_PERIOD_NS
    x = -MARGIN_S * speed_mps + speed_mps * t
    # receive times: 60-300 us latency, independent per topic
    lat = rng.integers(60_000, 300_000, size=(3, n))
    bw = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID)
    aw = imu.ImuCdrWriter(topics.AXLE_IMU_FRAME_ID)
    pw = position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID)
    records = []
    for k in range(n):
        s = int(stamps[k])
        records.append((s + int(lat[0, k]), 0, bw.pack(s, float(body[k]))))
        records.append((s + int(lat[1, k]), 1, aw.pack(s, float(axle[k]))))
        if k % topics.POSITION_DECIMATION == 0:
            records.append((s + int(lat[2, k]), 2, pw.pack(s, float(x[k]))))
    records.sort(key=lambda r: r[0])
    names = [(topics.BODY_IMU_TOPIC, topics.IMU_TYPE), (topics.AXLE_IMU_TOPIC, topics.IMU_TYPE),
             (topics.POSITION_TOPIC, topics.POSITION_TYPE)]
    from rosbags.rosbag2 import StoragePlugin
    writer = crc_writer_class()
    with writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(topic, typ, typestore=cp_bag.typestore(),
                                  offered_qos_profiles=cp_bag.offered_qos(topic))
                 for topic, typ in names]
        for log_time, i, data in records:
            w.write(conns[i], log_time, data)
    return {"messages": len(records), "crossing_s": (int(stamps[-1]) - int(stamps[0])) * 1e-9
            + 1.0 / fs}


def per_message_replay(path, config):
    """The per-message loop replay_bag ran before the columnar path (Bag.messages, one
    imu_stamp_z and one add_imu per IMU message), for comparison."""
    from cp_estimator.bags.reader import open_bag
    from cp_estimator.crossing.analysis import BaselineTracker, analyse_segment
    from cp_estimator.crossing.segmentation import CrossingSegmenter
    from cp_msgs_py.imu import imu_stamp_z
    from cp_msgs_py.position import parse_position
    segmenter = CrossingSegmenter(config.segmenter)
    baseline = BaselineTracker(config.baseline_crossings)
    results, counts = [], {"body": 0, "axle": 0, "position": 0}
    stream_of = {topics.BODY_IMU_TOPIC: "body", topics.AXLE_IMU_TOPIC: "axle"}

    def handle(segments):
        for segment in segments:
            report, estimate = analyse_segment(segment, config.pipeline)
            baseline.update(report)
            results.append((report, estimate))
    with open_bag(path) as bag:
        wanted = [t for t in (*stream_of, topics.POSITION_TOPIC) if t in bag.topics]
        for msg in bag.messages(wanted, raw=True):
            stream = stream_of.get(msg.topic)
            if stream is not None:
                segmenter.add_imu(stream, *imu_stamp_z(msg.data))
                counts[stream] += 1
            else:
                p = parse_position(msg.data)
                counts["position"] += 1
                handle(segmenter.add_position(p.stamp_ns, p.bridge_id, p.x_m))
        handle(segmenter.flush())
    return results, {"counts": counts}


def time_replay(path: str, repeats: int = REPEATS, replay=None) -> dict:
    replay = replay or replay_bag
    config = build_configs({})
    results, info = replay(path, config)          # warm-up (imports, filter caches)
    walls, cpus = [], []
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        results, info = replay(path, config)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    report = results[0][0] if results else None
    return {
        "wall_s_best": round(min(walls), 4),
        "wall_s_median": round(statistics.median(walls), 4),
        "cpu_s_best": round(min(cpus), 4),
        "crossings": len(results),
        "valid": bool(report.valid) if report else False,
        "f_cp_hz": round(float(report.f_cp_hz), 4) if report else None,
        "counts": info["counts"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", help="time this bag instead of a synthesised one")
    ap.add_argument("--keep", metavar="DIR", help="write the synthesised bag to DIR (must not exist)")
    ap.add_argument("--repeats", type=int, default=REPEATS)
    ap.add_argument("--speed", type=float, default=SPEED_MPS,
                    help="vehicle speed of the synthesised crossing, m/s (default 1)")
    ap.add_argument("--per-message", action="store_true",
                    help="also time the per-message loop (replay_bag before the columnar path)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if a.bag:
            path = a.bag
            written = None
        else:
            path = a.keep or os.path.join(tmp, "crossing_bag")
            written = synthesise_bag(path, a.speed)
        timing = time_replay(path, a.repeats)
        reference = time_replay(path, a.repeats, per_message_replay) if a.per_message else None
    c = timing["counts"]
    messages = c["body"] + c["axle"] + c["position"]
    crossing_s = written["crossing_s"] if written else (c["body"] / topics.SAMPLE_RATE_HZ)
    out = {
        "bag": "synthesised" if written else path,
        "speed_mps": a.speed if written else None,
        "messages": messages,
        "imu_messages": c["body"] + c["axle"],
        "position_messages": c["position"],
        "crossing_s": round(crossing_s, 4),
        "wall_s": timing["wall_s_best"],
        "wall_s_median": timing["wall_s_median"],
        "x_real_time": round(crossing_s / timing["wall_s_best"], 1),
        "x_real_time_median": round(crossing_s / timing["wall_s_median"], 1),
        "cpu_s": timing["cpu_s_best"],
        "host_load_1min": round(os.getloadavg()[0], 2),
        "host_cpus": os.cpu_count(),
        "crossings": timing["crossings"],
        "valid": timing["valid"],
        "f_cp_hz": timing["f_cp_hz"],
    }
    if reference:
        out["per_message"] = {"wall_s": reference["wall_s_best"], "cpu_s": reference["cpu_s_best"],
                              "x_real_time": round(crossing_s / reference["wall_s_best"], 1),
                              "same_reports": reference["f_cp_hz"] == timing["f_cp_hz"]
                              and reference["crossings"] == timing["crossings"]}
        out["speed_up"] = round(reference["wall_s_best"] / timing["wall_s_best"], 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
