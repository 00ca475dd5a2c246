"""`ros2 run cp_sim modes`: JSON out, one-line errors with exit code 2."""
import json

import pytest

from cp_sim.modes_cli import main


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_default_intact(capsys):
    rc, out, err = run(capsys)
    assert rc == 0 and err == ""
    d = json.loads(out)
    assert len(d["frequencies_hz"]) == 5
    assert d["frequencies_hz"][:3] == pytest.approx([5.659, 22.64, 50.93], abs=0.006)
    assert d["analytic_intact_hz"][0] == pytest.approx(5.659, abs=1e-3)
    assert d["crack"] is None and d["bridge"]["length_m"] == 15.0


def test_cracked_and_overrides(capsys):
    rc, out, _ = run(capsys, "--crack-depth", "0.4", "--n-modes", "2")
    d = json.loads(out)
    assert rc == 0 and len(d["frequencies_hz"]) == 2
    assert d["crack"] == {"location_frac": 0.5, "depth_frac": 0.4, "zone_half_width_m": 1.125}
    assert 0.10 < 1 - d["frequencies_hz"][0] / 5.659 < 0.125
    rc, out, _ = run(capsys, "--length", "30", "--n-modes", "1")
    assert json.loads(out)["frequencies_hz"][0] == pytest.approx(5.659 / 4, rel=1e-4)


@pytest.mark.parametrize("argv,needle", [
    (["--crack-depth", "1.5"], "--crack-depth 1.5: must be in [0, 1)"),
    (["--crack-location", "0"], "--crack-location 0.0: must be in (0, 1)"),
    (["--length", "-2"], "--length -2.0"),
    (["--n-modes", "99"], "--n-modes 99: must be in [1, 40]"),
    (["--n-elements", "x"], "--n-elements"),
    (["--bogus"], "unrecognized arguments"),
])
def test_bad_input_one_line_exit_2(capsys, argv, needle):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "crack" in capsys.readouterr().out
