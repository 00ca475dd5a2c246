"""The alarm's life cycle (cp_estimator.fusion.alarm), the operator's command (cp_msgs_py.alarm),
its place in BridgeMonitor (latched `alarm`, raw `alarm_test`, events, restart) and the
/cp/bridge_state round trip of the new keys."""
import json
import math

import pytest

from cp_estimator.fusion.alarm import AlarmBook, AlarmConfig
from cp_msgs_py.alarm import build_alarm_command, parse_alarm_command

NAN = float("nan")


def fused(n_used, change_pct, z, test, valid=True, index=None):
    """A fused state's keys (fleet_fusion.BridgeState.to_dict) for a 5.70 Hz baseline."""
    f1 = 5.70 * (1 + change_pct / 100) if valid else None
    return {"bridge_id": "b", "n_used": n_used, "valid": valid, "alarm": test,
            "f1_hz": f1, "f1_ci_low_hz": f1 and f1 - 0.05, "f1_ci_high_hz": f1 and f1 + 0.05,
            "baseline_f1_hz": 5.70, "change_pct": change_pct if valid else None,
            "z_change": z if valid else None, "last_crossing_index": n_used if index is None else index}


def run(book, steps, t0=100.0):
    """Feed the fused states; returns the events with the step they came at."""
    out = []
    for k, state in enumerate(steps):
        for e in book.observe("b", state, t0 + k):
            out.append((k, e))
    return out


def test_life_cycle_raise_latch_acknowledge_recover_reraise():
    book = AlarmBook(AlarmConfig(recovery_crossings=3, recovery_fraction=0.5, recovery_z=1.0),
                     min_change_pct=2.0)
    steps = [fused(5, -0.3, 0.4, False),     # 0 normal
             fused(6, -3.0, 2.6, True),      # 1 the test fires: raised
             fused(6, NAN, NAN, False, valid=False),   # 2 no estimate (uncertain): still raised
             fused(6, NAN, NAN, False, valid=False),   # 3 again
             fused(7, -2.8, 2.4, True)]      # 4 fires again: no new event
    events = run(book, steps)
    assert [(k, e["from"], e["to"], e["cause"]) for k, e in events] == [(1, "normal", "raised", "test fired")]
    assert book.alarm("b").latched
    ack = book.command("b", "acknowledge", 5000.0)
    assert (ack["from"], ack["to"], ack["cause"]) == ("raised", "acknowledged", "operator: acknowledge")
    assert ack["evidence"]["t"] == 5000.0 and ack["evidence"]["n_used"] == 7
    # recovery needs 3 consecutive used crossings inside the band (drop < 1 %, z < 1)
    steps = [fused(8, -0.5, 0.6, False),     # inside: 1
             fused(8, -0.4, 0.5, False),     # not used (n_used did not grow): does not count
             fused(9, -1.5, 1.4, False),     # between band and test: count restarts
             fused(10, -0.2, 0.3, False),    # 1
             fused(10, NAN, NAN, False, valid=False),  # no estimate: neither counts nor restarts
             fused(11, -0.6, 0.8, False),    # 2
             fused(12, +0.4, 0.5, False)]    # 3: recovered
    events = run(book, steps, t0=200.0)
    assert [(k, e["from"], e["to"], e["cause"]) for k, e in events] == [
        (6, "acknowledged", "normal", "recovered for 3 crossings")]
    assert events[0][1]["evidence"]["t"] == 206.0
    # a new drop raises it again
    events = run(book, [fused(13, -4.0, 3.5, True)], t0=300.0)
    assert [(e["from"], e["to"]) for _, e in events] == [("normal", "raised")]


def test_an_operator_clear_is_not_a_silence():
    book = AlarmBook(AlarmConfig(recovery_crossings=2), min_change_pct=2.0)
    run(book, [fused(4, -3.0, 2.5, True)])
    clear = book.command("b", "clear", 1.0)
    assert (clear["from"], clear["to"], clear["cause"]) == ("raised", "cleared", "operator: clear")
    assert not book.alarm("b").latched
    # cleared: the test firing afresh raises it again; a recovery makes it normal
    assert [(e["from"], e["to"]) for _, e in run(book, [fused(5, -3.1, 2.6, True)])] == [("cleared", "raised")]
    book.command("b", "clear", 2.0)
    events = run(book, [fused(6, -0.1, 0.1, False), fused(7, -0.1, 0.1, False)])
    assert [(e["from"], e["to"], e["cause"]) for _, e in events] == [("cleared", "normal", "recovered for 2 crossings")]


def test_event_carries_the_evidence():
    book = AlarmBook(min_change_pct=2.0)
    ((_, e),) = run(book, [fused(9, -3.0, 2.6, True, index=17)], t0=1234.5)
    assert e["kind"] == "alarm_event" and e["bridge_id"] == "b"
    ev = e["evidence"]
    assert set(ev) == {"f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "baseline_f1_hz", "change_pct", "z",
                       "n_used", "crossing_index", "t"}
    assert ev["f1_hz"] == pytest.approx(5.529) and ev["f1_ci_low_hz"] == pytest.approx(5.479)
    assert (ev["baseline_f1_hz"], ev["change_pct"], ev["z"]) == (5.70, -3.0, 2.6)
    assert (ev["n_used"], ev["crossing_index"], ev["t"]) == (9, 17, 1234.5)


@pytest.mark.parametrize("bridge, action, needle", [
    ("b", "acknowledge", "has no alarm to acknowledge (its alarm is normal)"),
    ("b", "clear", "has no alarm to clear"),
    ("x", "clear", "unknown bridge 'x' (known: b)"),
    ("b", "reboot", "unknown action 'reboot'"),
])
def test_a_command_the_alarm_does_not_allow_changes_nothing(bridge, action, needle):
    book = AlarmBook()
    run(book, [fused(4, -0.1, 0.1, False)])
    with pytest.raises(ValueError, match=None) as exc:
        book.command(bridge, action, 0.0)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    assert book.alarm("b").state == "normal"


def test_bad_alarm_parameters_are_named():
    for kwargs, needle in (({"recovery_crossings": 0}, "recovery_crossings=0"),
                           ({"recovery_fraction": 1.0}, "recovery_fraction=1.0"),
                           ({"recovery_z": 0.0}, "recovery_z=0.0")):
        with pytest.raises(ValueError, match=needle):
            AlarmConfig(**kwargs)
    from cp_estimator.estimator_config import build_configs
    with pytest.raises(ValueError, match=r"^alarm.recovery_crossings=0"):
        build_configs({"alarm.recovery_crossings": 0})


def test_alarm_command_parser():
    msg = build_alarm_command("sim_bridge", "acknowledge")
    assert parse_alarm_command(msg) == ("sim_bridge", "acknowledge")
    assert parse_alarm_command('{"bridge_id": "b2", "action": "clear"}') == ("b2", "clear")
    from rclpy.serialization import serialize_message
    assert parse_alarm_command(serialize_message(msg)) == ("sim_bridge", "acknowledge")
    for text, needle in (("ack b", "not JSON"), ("[1]", "expected a JSON object"),
                         ('{"action": "clear"}', '"bridge_id" must be a non-empty string'),
                         ('{"bridge_id": "b", "action": "silence"}', '"action" must be one of acknowledge, clear')):
        with pytest.raises(ValueError) as exc:
            parse_alarm_command(text)
        assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_bridge_state_round_trip_with_the_alarm_keys():
    from rclpy.serialization import serialize_message
    from cp_estimator.fusion.fleet_fusion import BridgeState as Fused
    from cp_estimator.fusion.monitor import bridge_state_of
    from cp_msgs_py.report import build_bridge_state, parse_bridge_state
    fused_state = Fused(bridge_id="b", n_crossings=20, n_used=12, f1_hz=5.5, f1_ci_low_hz=5.45,
                        f1_ci_high_hz=5.56, baseline_f1_hz=5.7, change_pct=-3.5, alarm=False,
                        valid=True, reason="", method="m", z_change=0.9)
    event = {"from": "raised", "to": "acknowledged", "cause": "operator: acknowledge"}
    state = bridge_state_of(fused_state, "acknowledged", event, (12.5, "vehicle"))
    assert state.alarm and state.level == 2     # latched while acknowledged, the raw test is off
    (back,) = parse_bridge_state(serialize_message(build_bridge_state(state)))
    assert back.alarm is True and back.extra["alarm_state"] == "acknowledged"
    assert back.extra["alarm_test"] == "false"
    assert (back.extra["alarm_event_from"], back.extra["alarm_event_to"], back.extra["alarm_event_cause"]) == \
        ("raised", "acknowledged", "operator: acknowledge")
    assert float(back.extra["temperature_c"]) == 12.5 and back.extra["temperature_source"] == "vehicle"
    quiet = bridge_state_of(fused_state, "normal")
    assert not quiet.alarm and "alarm_event_to" not in quiet.extra
    assert math.isnan(quiet.extra["temperature_c"]) and quiet.extra["temperature_source"] == "none"


class _Evidence:
    def __init__(self, k):
        self.bridge_id, self.t_exit_s, self.crossing_index = "b", 10.0 * k, k


class _ScriptedFusion:
    """Stands in for FleetFusion: returns the scripted fused states one per add."""

    def __init__(self, states):
        from cp_estimator.fusion.fleet_fusion import BridgeState as Fused
        self.script = [Fused(**{"reason": "", "method": "m", "n_crossings": s["n_used"],
                                **{k: (NAN if v is None else v) for k, v in s.items()
                                   if k not in ("z_change", "last_crossing_index")},
                                "z_change": NAN if s["z_change"] is None else s["z_change"],
                                "last_crossing_index": s["last_crossing_index"]}) for s in states]
        self.last = None

    def add(self, ev):
        self.last = self.script.pop(0)
        return self.last

    def states(self):
        return {"b": self.last}

    def to_dict(self):
        return {"version": 1, "lengths_m": {}, "bridges": {}}


def test_monitor_latches_emits_events_and_restores_the_alarm(tmp_path):
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.fusion.monitor import BridgeMonitor, event_json
    config = build_configs({})
    path = str(tmp_path / "state.json")
    monitor = BridgeMonitor.from_config(config, path)
    monitor.fusion = _ScriptedFusion([fused(5, -3.0, 2.6, True), fused(5, NAN, NAN, False, valid=False)])
    s1 = monitor.fuse(_Evidence(1), 11.0, "file")
    assert s1.alarm and s1.extra["alarm_state"] == "raised" and s1.extra["alarm_test"] is True
    assert s1.extra["alarm_event_to"] == "raised" and s1.extra["temperature_c"] == 11.0
    (event,) = monitor.events
    line = json.loads(json.dumps(event_json(event)))
    assert line["kind"] == "alarm_event" and line["evidence"]["t"] == 10.0
    s2 = monitor.fuse(_Evidence(2))
    assert s2.alarm and s2.extra["alarm_test"] is False and monitor.events == []
    assert "alarm_event_to" not in s2.extra and s2.extra["temperature_c"] == 11.0   # the latest one
    monitor.command("b", "acknowledge", 99.0)
    assert monitor.states()[0].extra["alarm_event_to"] == "acknowledged"
    # restart: the alarm (and the latest temperature) come back from the state file
    with open(path) as fh:
        saved = json.load(fh)
    assert saved["alarms"]["b"]["state"] == "acknowledged"
    again = BridgeMonitor.from_config(config, path)
    assert again.alarms.alarm("b").state == "acknowledged"
    assert again.temperatures["b"] == [11.0, "file"]


def _scripted_monitor(monkeypatch, states):
    """BridgeMonitor.from_config builds its FleetFusion: here one that returns these states."""
    import cp_estimator.fusion.monitor as monitor_module
    monkeypatch.setattr(monitor_module, "FleetFusion", lambda *a, **k: _ScriptedFusion(states))


def test_fleet_fuse_gives_the_events_of_each_crossing(monkeypatch):
    from cp_estimator.commands import fleet
    from cp_estimator.estimator_config import build_configs
    _scripted_monitor(monkeypatch, [fused(5, -0.2, 0.2, False), fused(6, -3.2, 2.7, True),
                                    fused(6, NAN, NAN, False, valid=False)])
    records = [{"bag": "a", "t_exit": 10.0 * k, "crossing_index": k, "vehicle_id": "truck1",
                "temperature_c": 9.5 if k < 2 else None, "temperature_source": "vehicle" if k < 2 else "none"}
               for k in range(3)]
    events = []
    states, last = fleet.fuse(records, [_Evidence(k) for k in range(3)], build_configs({}), events)
    assert [len(e) for e in events] == [0, 1, 0]
    (event,) = events[1]
    assert (event["kind"], event["from"], event["to"], event["bag"]) == ("alarm_event", "normal", "raised", "a")
    assert json.loads(json.dumps(event))["evidence"]["z"] == 2.7
    assert [s["alarm"] for s in states] == [False, True, True]          # latched through no estimate
    assert [s["alarm_test"] for s in states] == [False, True, False]
    assert last["b"]["temperature_c"] == 9.5 and last["b"]["temperature_source"] == "vehicle"


def test_replay_json_prints_the_event_after_the_bridge_state(monkeypatch, tmp_path, capsys):
    import os
    import sys
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import fault_helpers as fh
    from cp_estimator.commands import replay
    events, _ = fh.drive([(fh.GOOD_SPEED, None)] * 2)
    bag = fh.write_bag(str(tmp_path / "bag"), events)
    _scripted_monitor(monkeypatch, [fused(1, -3.2, 2.7, True), fused(1, NAN, NAN, False, valid=False)])
    assert replay.main([bag, "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert [ln["kind"] for ln in lines] == ["crossing", "bridge_state", "alarm_event", "crossing", "bridge_state"]
    assert lines[2]["to"] == "raised" and lines[1]["alarm_event_to"] == "raised"
    assert lines[4]["alarm"] is True and "alarm_event_to" not in lines[4]
    # the human lines say it too
    _scripted_monitor(monkeypatch, [fused(1, -3.2, 2.7, True), fused(1, NAN, NAN, False, valid=False)])
    assert replay.main([bag]) == 0
    out = capsys.readouterr().out
    assert "ALARM b: normal -> raised (test fired; f1 5.518 Hz, change -3.20 %, 1 crossings used)" in out
    assert out.count("ALARM (raised)") == 2
