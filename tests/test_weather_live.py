"""The live estimator with a thermometer and an operator: vehicle/temperature readings played
to it give each crossing report its temperature_c; /cp/alarm_command acknowledges a bridge's
raised alarm (restored from the state file), the event reaches report_jsonl, the log and
/cp/bridge_state, and a bad command is one log line that changes nothing."""
import json
import os
import signal
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fault_helpers as fh  # noqa: E402
from ros_helpers import Proc, ProcGroup, isolated_env, session_domain_id, wait_for_line  # noqa: E402

pytest.importorskip("rclpy")


def _raised_state_file(path):
    """A state file whose bridge 'north' has a fused state with the test fired: alarm raised."""
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.fusion.fleet_fusion import BridgeFusion, BridgeState as Fused
    from cp_estimator.fusion.monitor import BridgeMonitor
    config = build_configs({})
    monitor = BridgeMonitor.from_config(config, path)
    north = BridgeFusion("north", config.fusion, 20.0)
    north.state = Fused(bridge_id="north", n_crossings=30, n_used=25, f1_hz=5.5, f1_ci_low_hz=5.45,
                        f1_ci_high_hz=5.55, baseline_f1_hz=5.7, change_pct=-3.5, alarm=True, valid=True,
                        reason="", method="m", z_change=3.1, last_crossing_index=29)
    monitor.fusion.bridges["north"] = north
    assert monitor.alarms.observe("north", north.state.to_dict(), 1000.0)[0]["to"] == "raised"
    monitor._save(path)


def _lines(path):
    if not os.path.exists(path):
        return []
    with open(path) as fh_:
        return [json.loads(line) for line in fh_ if line.strip()]


def test_live_temperature_and_alarm_command(tmp_path):
    os.environ["ROS_DOMAIN_ID"] = str(session_domain_id())   # this process's node too
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    events, windows = fh.drive([(fh.GOOD_SPEED, None)] * 2)
    for t0, t1 in windows:
        for k in range(int((t1 - t0) / 0.5) + 1):
            stamp = int(round((t0 + 0.5 * k) * 1e9))
            events.append((stamp + 4000, fh.topics.TEMPERATURE_TOPIC, stamp, 7.5, None))
    bag = fh.write_bag(str(tmp_path / "bag"), events)
    state = str(tmp_path / "state.json")
    _raised_state_file(state)
    jsonl = str(tmp_path / "reports.jsonl")
    import rclpy
    from cp_msgs_py import qos, topics
    from cp_msgs_py.alarm import build_alarm_command
    from cp_msgs_py.report import parse_bridge_state
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    with ProcGroup(tmp_path) as group:
        est = group.ros2_run("cp_estimator", "estimator", "--ros-args", "-p", f"report_jsonl:={jsonl}",
                             "-p", f"state_file:={state}")
        assert wait_for_line(est, "continuing from", 60), group.report()
        rclpy.init()
        try:
            node = rclpy.create_node("operator_console")
            seen = []
            node.create_subscription(DiagnosticArray, topics.BRIDGE_STATE_TOPIC,
                                     lambda m: seen.extend(parse_bridge_state(m)), qos.state_qos())
            pub = node.create_publisher(String, topics.ALARM_COMMAND_TOPIC, qos.profile_for(topics.ALARM_COMMAND))
            deadline = time.monotonic() + 30
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
            time.sleep(0.5)   # the reader side of discovery may lag the writer side
            pub.publish(String(data="acknowledge north"))
            assert wait_for_line(est, "nothing changed", 20), group.report()
            pub.publish(build_alarm_command("north", "acknowledge"))
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and not any(
                    s.extra.get("alarm_event_to") == "acknowledged" for s in seen):
                rclpy.spin_once(node, timeout_sec=0.1)
            node.destroy_node()
        finally:
            rclpy.try_shutdown()
        acked = [s for s in seen if s.extra.get("alarm_event_to") == "acknowledged"]
        assert acked and acked[0].bridge_id == "north" and acked[0].alarm is True, group.report()
        assert acked[0].extra["alarm_event_cause"] == "operator: acknowledge"
        player = Proc([sys.executable, os.path.join(fh.HERE, "fault_helpers.py"), "play", bag,
                       "--rate-factor", "2"], isolated_env(), group.workdir, "player")
        group.procs.append(player)
        assert player.wait(timeout=120) == 0, group.report()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and sum(r["kind"] == "crossing" for r in _lines(jsonl)) < 2:
            time.sleep(0.1)
        est.p.send_signal(signal.SIGINT)
        assert est.wait(timeout=20) == 0, group.report()
        report = group.report()
        log = est.stderr()
    bad = [line for line in log.splitlines() if "nothing changed" in line]
    assert len(bad) == 1 and "not JSON" in bad[0], report
    lines = _lines(jsonl)
    (event,) = [r for r in lines if r["kind"] == "alarm_event"]
    assert (event["bridge_id"], event["from"], event["to"]) == ("north", "raised", "acknowledged")
    assert event["evidence"]["change_pct"] == -3.5
    crossings = [r for r in lines if r["kind"] == "crossing"]
    assert len(crossings) == 2, report
    assert [(r["temperature_c"], r["temperature_source"]) for r in crossings] == [(7.5, "vehicle")] * 2
    with open(state) as f:
        assert json.load(f)["alarms"]["north"]["state"] == "acknowledged"
    assert "Traceback" not in report
