"""A year through the product's code path (cp_sim.study.year): bridge_pass's messages, the
product's cut, BridgeMonitor with the vehicle's thermometer, under the issue's climate
(seasonal ±12 °C around 10 °C, daily ±5 °C, cold spells). The temperature-normalised alarm
stays silent on the intact months and catches a 20 % crack; the same states through the raw
alarm (no compensation) show the problem: the summer is called damage."""
from dataclasses import replace

import pytest

from cp_sim.study import year
from cp_sim.study.fleet_trials import run_trial
from cp_estimator.fusion.thermal_baseline import COMPENSATED, NORMALISED

CRACK_AT = 230     # one crossing a day from 1 January: the crack on 19 August


@pytest.fixture(scope="module")
def crack_year():
    plan = year.YearPlan(1, 0.0, {"crack20": CRACK_AT})
    cfg = replace(year.trial_config("crack20", plan), crossings_per_day=1, n_baseline=CRACK_AT, n_after=365 - CRACK_AT)
    trial = run_trial(cfg, 1)
    trial.update(case="crack20", year=1)
    return trial


def test_the_normalised_alarm_is_silent_before_the_crack_and_raised_within_24_after(crack_year):
    m = year.measure(crack_year)
    assert m["replay_matches_monitor"]          # the replay is the monitor's own alarm
    norm, raw = m["normalised"], m["raw"]
    assert norm["false_alarms"] == 0 and norm["alarm_crossings_before"] == 0
    assert not norm["latched_at_crack"] and norm["crossings_to_alarm"] <= 24
    # without compensation the intact summer is in alarm for weeks: the problem the issue names
    assert raw["alarm_crossings_before"] > 30


def test_the_year_states_report_the_compensation(crack_year):
    last = crack_year["states"][CRACK_AT - 1]
    assert last["alarm_basis"] == NORMALISED and last["temperature_compensation"] == COMPENSATED
    assert last["f1_expected_hz"] == pytest.approx(last["f1_hz"], rel=0.01)
    assert crack_year["states"][-1]["alarm_latched"]


def test_year_cli_refuses_bad_cases(capsys):
    with pytest.raises(SystemExit) as e:
        year.main(["--out", "/nonexistent/x", "--cases", "intact,flood"])
    assert e.value.code == 2 and "flood" in capsys.readouterr().err
