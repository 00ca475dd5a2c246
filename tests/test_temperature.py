"""Temperature on every crossing: the vehicle/temperature parser (cp_msgs_py.temperature), the
weather series CSV (its one-line errors), the association with a crossing
(cp_estimator.crossing.temperature) and a replay of a bag that carries the topic."""
import math
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fault_helpers as fh  # noqa: E402

from cp_estimator.crossing.temperature import (CrossingTemperature, ReadingsBuffer,  # noqa: E402
                                               TemperatureConfig, load_series)
from cp_msgs_py import temperature, topics  # noqa: E402


def test_temperature_parser_three_kinds_and_the_writer():
    pytest.importorskip("rclpy")
    from rclpy.serialization import serialize_message
    from cp_msgs_py import bag
    for frame in ("", "t", "vehicle_thermometer", "abcdefgh"):
        msg = temperature.build_temperature(1_234_567_890_123, -3.25, frame, variance_c2=0.04)
        raw = serialize_message(msg)
        expected = temperature.TemperatureSample(1_234_567_890_123, -3.25, 0.04, frame)
        # rclpy leaves its padding bytes as they were: same length, same values
        ours = temperature.TemperatureCdrWriter(frame).pack(1_234_567_890_123, -3.25, 0.04)
        assert len(ours) == len(raw)
        for kind in (msg, raw, ours, bag.deserialize(raw, topics.TEMPERATURE_TYPE),
                     bag.deserialize(ours, topics.TEMPERATURE_TYPE)):
            assert temperature.parse_temperature(kind) == expected
    with pytest.raises(ValueError, match="too short"):
        temperature.parse_temperature(raw[:-4])
    assert topics.parse_vehicle_topic("/truck1/vehicle/temperature") == ("truck1", "temperature")
    assert topics.vehicle_spec("temperature", "truck1").type_name == "sensor_msgs/msg/Temperature"


def _csv(tmp_path, text, name="weather.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_series_interpolates_per_bridge_and_in_iso_or_unix_time(tmp_path):
    path = _csv(tmp_path, "time,temperature_c,bridge_id\n"
                          "2026-07-01T12:00:00Z,10.0,\n"
                          "2026-07-01T13:00:00Z,14.0,\n"
                          "1782910800,2.0,north\n"       # 2026-07-01T13:00:00Z in unix s
                          "2026-07-01T12:00:00,0.0,north\n")    # no zone: UTC
    series = load_series(path)
    t12 = 1782907200.0
    assert series.value_at(t12 + 900, "sim_bridge", 600) == pytest.approx(11.0)   # every bridge's rows
    assert series.value_at(t12 + 1800, "north", 600) == pytest.approx(1.0)       # its own rows
    assert series.value_at(t12 + 3600 + 300, "sim_bridge", 600) == 14.0          # the end, within max age
    assert series.value_at(t12 + 3600 + 900, "sim_bridge", 600) is None          # too far past it


@pytest.mark.parametrize("text, needle", [
    ("", "empty"),
    ("when,temp\n1,2\n", "needs the columns time and temperature_c (header found: when,temp)"),
    ("time,temperature_c\n", "no rows below the header"),
    ("time,temperature_c\nyesterday,3\n", "line 2: time 'yesterday' is neither ISO-8601"),
    ("time,temperature_c\n1,warm\n", "line 2: temperature_c 'warm' is not a number"),
    ("time,temperature_c\n1,3\n2,285.1\n", "line 3: temperature_c 285.1 outside -80..80 deg C"),
    ("time,temperature_c,bridge_id\n1,3\n", "line 2: 2 columns, the header has 3"),
])
def test_series_errors_are_one_line(tmp_path, text, needle):
    path = _csv(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        load_series(path)
    assert needle in str(exc.value) and "\n" not in str(exc.value)
    assert str(exc.value).startswith(f"temperature.file={path!r}")


def test_missing_series_file_fails_the_configuration_in_one_line(tmp_path):
    from cp_estimator.estimator_config import build_configs
    with pytest.raises(ValueError, match=r"^temperature.file='.*nope.csv': cannot read it"):
        build_configs({"temperature.file": str(tmp_path / "nope.csv")})


def test_vehicle_readings_median_over_the_crossing_then_the_nearest():
    buf = ReadingsBuffer()
    for t, c in ((90.0, 5.0), (100.5, 7.0), (101.0, 9.0), (101.5, 8.0), (400.0, 79.0), (500.0, -1.0)):
        buf.add(t, c)
    assert buf.over(100.0, 102.0, 600) == 8.0               # median of the three inside
    assert buf.over(380.0, 381.0, 600) == 79.0              # none inside: the nearest (400 s)
    assert buf.over(380.0, 381.0, 10) is None               # ... unless too far from it
    source = CrossingTemperature(TemperatureConfig(max_age_s=60))
    source.add_reading("truck1", 100.5, 7.0)
    source.add_reading("truck1", 101.0, 300.0)             # Kelvin by mistake: never a value
    assert source.of_crossing("truck1", "b", 100.0, 102.0) == (7.0, "vehicle")
    value, where = source.of_crossing("truck2", "b", 100.0, 102.0)
    assert math.isnan(value) and where == "none"


def test_vehicle_first_then_file(tmp_path):
    series = load_series(_csv(tmp_path, "time,temperature_c\n0,10\n1000,20\n"))
    source = CrossingTemperature(TemperatureConfig(max_age_s=60), series)
    assert source.of_crossing("", "b", 499.0, 501.0) == (pytest.approx(15.0), "file")
    source.add_reading("", 500.0, 12.5)
    assert source.of_crossing("", "b", 499.0, 501.0) == (12.5, "vehicle")


def test_replay_of_a_bag_with_the_topic(tmp_path):
    """Two crossings; the thermometer reads 11-13 deg C over the first and 21 deg C over the
    second (2 Hz): each report carries its crossing's median; the bridge state the latest."""
    pytest.importorskip("rosbags")
    from cp_estimator.commands.replay import replay_bag
    from cp_estimator.estimator_config import build_configs
    events, windows = fh.drive([(fh.GOOD_SPEED, None)] * 2)
    for k, (t0, t1) in enumerate(windows):
        t = t0
        while t <= t1:
            value = 11.0 + 2.0 * (t - t0) / (t1 - t0) if k == 0 else 21.0
            stamp = int(round(t * 1e9))
            events.append((stamp + 4000, topics.TEMPERATURE_TOPIC, stamp, value, None))
            t += 0.5
    bag = fh.write_bag(str(tmp_path / "bag"), events)
    results, info = replay_bag(bag, build_configs({}))
    assert info["counts"]["temperature"] > 4
    reports = [r for r, _ in results]
    assert len(reports) == 2
    assert [r.extra["temperature_source"] for r in reports] == ["vehicle", "vehicle"]
    assert 11.0 < reports[0].extra["temperature_c"] < 13.0
    assert reports[1].extra["temperature_c"] == 21.0
    assert info["states"][-1].extra["temperature_c"] == 21.0
    # without the topic, the weather file stands in (unix seconds = the bag's stamp clock)
    plain = fh.write_bag(str(tmp_path / "plain"), [e for e in events if e[1] != topics.TEMPERATURE_TOPIC])
    weather = _csv(tmp_path, "time,temperature_c\n0,4.0\n1000,4.0\n")
    results, info = replay_bag(plain, build_configs({"temperature.file": weather}))
    assert [(r.extra["temperature_c"], r.extra["temperature_source"]) for r, _ in results] == [(4.0, "file")] * 2
    results, info = replay_bag(plain, build_configs({}))
    assert [r.extra["temperature_source"] for r, _ in results] == ["none", "none"]
    assert info["states"][-1].extra["temperature_source"] == "none"
