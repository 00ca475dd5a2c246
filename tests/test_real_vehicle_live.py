"""The live estimator on real-vehicle data: a namespaced vehicle it finds in the graph, IMUs of
another rate with jitter and a clock offset, a tilted mount, GNSS fixes instead of
vehicle/position - and a second publisher on one IMU topic, reported instead of mixed.

The bag (tests/real_vehicle_bags.py, rosbags writer) is played by a small rclpy player. The two
runs are background jobs (ros_helpers.background_fixture), started when the tests are collected.
"""
import json
import os
import signal
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import real_vehicle_bags as rv  # noqa: E402
from ros_helpers import Proc, ProcGroup, background_fixture, isolated_env  # noqa: E402

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros


def _reports(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [r for r in map(json.loads, filter(str.strip, f)) if r.get('kind') != 'bridge_state']


def _run(tmp_path, second_publisher):
    bag = str(tmp_path / "bag")
    rv.write_bag(bag, vehicle_id="truck7", body_rate=1000.0, axle_rate=1000.0, jitter_s=40e-6,
                 axle_offset_s=250e-6, tilt_deg=20.0, position=False, fix_rate=10.0, fix_noise_m=2.0,
                 fix_margins_s=(5.0, 12.0), seed=11)
    registry = rv.registry_yaml(str(tmp_path / "bridges.yaml"))
    jsonl = str(tmp_path / "reports.jsonl")
    with ProcGroup(tmp_path) as group:
        est = group.ros2_run("cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={jsonl}",
                             "-p", f"gnss.registry_file:={registry}",
                             "-p", "clock.streams:=[axle]", "-p", "clock.offsets_s:=[0.00025]")
        argv = [sys.executable, os.path.join(rv.__file__), "play", bag, "--rate-factor", "3"]
        if second_publisher:
            argv.append("--second-axle-publisher")
        player = Proc(argv, isolated_env(), group.workdir, "player")
        group.procs.append(player)
        assert player.wait(timeout=120) == 0, group.report()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not _reports(jsonl):
            time.sleep(0.1)
        est.p.send_signal(signal.SIGINT)
        assert est.wait(timeout=20) == 0, group.report()
        report = group.report()
    return _reports(jsonl), report


live_gnss_run = background_fixture("live_gnss_run", _run, False)
two_publishers_run = background_fixture("two_publishers_run", _run, True)


def test_live_namespaced_vehicle_with_gnss(live_gnss_run):
    reports, log = live_gnss_run
    (r,) = reports
    assert r["vehicle_id"] == "truck7", r
    assert r["valid"], (r, log)
    assert abs(r["f_cp_hz"] / 5.659 - 1) < 0.015, r
    assert r["sample_rate_hz"] == pytest.approx(1000.0, rel=1e-3)
    assert "Traceback" not in log


def test_two_publishers_on_one_imu_topic_are_reported(two_publishers_run):
    reports, log = two_publishers_run
    (r,) = reports
    assert r["valid"] is False and "2 publishers on /truck7/vehicle/axle/imu" in r["reason"], r
    assert "2 publishers on /truck7/vehicle/axle/imu" in log
