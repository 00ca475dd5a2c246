"""The live graph on a vehicle that is not ideal, end to end through DDS: bridge_pass with the
real-vehicle imperfections (its own IMU rates, clock offset, stamp jitter, lost messages, pitched
mounts), and a vehicle that knows its position from GNSS fixes only (10 Hz, 2 m noise, no
vehicle/position), into `ros2 run cp_estimator estimator`: valid reports near the FE f1. The two
runs are background jobs (ros_helpers.background_fixture), started when the tests are collected."""
import json
import math
import time

import pytest

from ros_helpers import ProcGroup, background_fixture, wait_for_line

pytestmark = pytest.mark.ros

FE_F1_HZ = 5.659


def _crossings(path):
    if not path.exists():
        return []
    return [r for r in map(json.loads, filter(str.strip, path.read_text().splitlines()))
            if r.get("kind") == "crossing"]


def _run(tmp_path, estimator_args, sim_args, n_expected=1, rtf=3.0):
    jsonl = tmp_path / "live.jsonl"
    with ProcGroup(tmp_path) as group:
        est = group.ros2_run("cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={jsonl}",
                             *estimator_args)
        assert wait_for_line(est, "estimating CP response", 30), group.report()
        sim = group.ros2_run("cp_sim", "bridge_pass", "--ros-args", "-p", "roughness_class:=smooth",
                             "-p", "noise_ratio:=0.01", "-p", f"real_time_factor:={rtf}",
                             "-p", "wait_for_subscribers_s:=30.0", *sim_args)
        assert sim.wait(timeout=150) == 0, group.report()
        for _ in range(100):
            if len(_crossings(jsonl)) >= n_expected:
                break
            time.sleep(0.1)
        est.stop(grace=20)
        reports = _crossings(jsonl)
        assert len(reports) == n_expected, group.report()
        return reports, sim.last_json()


def _imperfect_imus_run(tmp_path):
    return _run(tmp_path, [], [
        "-p", "speed_mps:=2.0", "-p", "approach_m:=6.0", "-p", "runout_m:=2.0",
        # body 1 kHz, axle 500 Hz; the axle clock 0.3 ms behind; 30 us stamp jitter;
        # 0.2 % of messages lost; both IMUs pitched 20 degrees
        "-p", "imu_rate_hz:=[1000.0, 500.0]", "-p", "imu_clock_offset_s:=[0.0, 0.0003]",
        "-p", "imu_jitter_s:=[0.00003]", "-p", "imu_drop_probability:=[0.002]",
        "-p", "imu_mount_pitch_deg:=[20.0]"])


imperfect_imus_run = background_fixture("imperfect_imus_run", _imperfect_imus_run)


def test_imperfect_imus_through_dds_give_valid_reports(imperfect_imus_run):
    reports, published = imperfect_imus_run
    (r,) = reports
    assert r["valid"], r
    assert abs(r["f_cp_hz"] - FE_F1_HZ) / FE_F1_HZ < 0.015, r
    assert r["sample_rate_hz"] == pytest.approx(500.0, rel=1e-3)    # the slower stream's rate
    assert r["n_filled"] >= 0 and r["largest_gap_s"] < 0.005, r
    assert sum(published["dropped"].values()) > 0, published


def _gnss_fixes_run(tmp_path):
    from cp_msgs_py import geo
    lat0, lon0 = 53.3083, -6.2236            # bridge_pass's default geo anchor (entry joint)
    # heading 90 deg = east: the exit joint is 15 m east of the entry
    lat1, lon1 = (float(v) for v in geo.from_local_m(15.0, 0.0, lat0, lon0))
    registry = tmp_path / "bridges.yaml"
    registry.write_text(f"sim_bridge:\n  entry: [{lat0!r}, {lon0!r}]\n  exit: [{lat1!r}, {lon1!r}]\n"
                        f"  span_m: 15.0\n")
    return _run(tmp_path, ["-p", f"gnss.registry_file:={registry}"], [
        "-p", "speed_mps:=4.0", "-p", "approach_m:=12.0", "-p", "runout_m:=35.0",
        "-p", "publish_position:=false", "-p", "fix_rate_hz:=10.0", "-p", "fix_noise_m:=2.0"],
        rtf=1.5)   # two 2 kHz IMUs: 6 k msg/s into the estimator, which runs beside other tests


gnss_fixes_run = background_fixture("gnss_fixes_run", _gnss_fixes_run)


def test_gnss_fixes_only_give_valid_reports(gnss_fixes_run):
    reports, published = gnss_fixes_run
    (r,) = reports
    assert not any("position" in t for t in published["published"]), published["published"]
    assert r["valid"], r
    assert abs(r["f_cp_hz"] - FE_F1_HZ) / FE_F1_HZ < 0.015, r
    assert math.isfinite(r["speed_mps"]) and abs(r["speed_mps"] - 4.0) < 0.2, r
