"""``ros2 run cp_sim study`` in-process: a tiny grid, the output contract, bad flags.

The tiny grid (2 speeds x intact + 40 % midspan crack x 1 seed, one job) runs the whole
path: survey pass, simulation, the product's pipeline, the road-reference method, pooling,
all figures. Measured when written: ~10 s on the 2-core machine (figures included).
"""
import json
import os

import pytest

pytest.importorskip("matplotlib")
from cp_sim.study import run as study  # noqa: E402

REQUIRED = {"speed_mps", "damage_location", "damage_depth", "seed", "f1_true_hz", "f_cp_hz",
            "f_axle_hz", "f_body_hz", "cp_valid", "axle_valid", "f_method_hz", "method_valid"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    rc = study.main(["--out", str(out), "--speeds", "2,8", "--depths", "0,0.4", "--locations", "0.5",
                     "--seeds", "0", "--jobs", "1", "--quiet"])
    return rc, out


def test_tiny_grid_writes_results_and_figures(tiny):
    rc, out = tiny
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    recs = doc["records"]
    assert len(recs) == 4 and doc["n_crossings"] == 4
    for r in recs:
        assert REQUIRED <= set(r)
        for k, v in r.items():
            assert not (isinstance(v, float) and v != v), f"{k} is NaN: must be null"
        if not r["cp_valid"]:
            assert r["f_cp_hz"] is None
    intact = [r for r in recs if r["damage_depth"] == 0.0]
    cracked = [r for r in recs if r["damage_depth"] == 0.4]
    assert all(r["damage_location"] is None for r in intact)
    assert all(r["damage_location"] == 0.5 for r in cracked)
    assert intact[0]["f1_true_hz"] == pytest.approx(5.659, abs=0.002)
    # FE: 40 % midspan crack lowers f1 by 11.6 % with the 1.5 x depth zone (paper: < 10 %)
    assert cracked[0]["f1_true_hz"] / intact[0]["f1_true_hz"] == pytest.approx(0.884, abs=0.003)
    s = doc["summary"]
    assert [p["speed_mps"] for p in s["per_speed"]] == [2.0, 8.0]
    for p in s["per_speed"]:
        for k in ("axle", "cp", "method"):
            assert set(p[k]) >= {"success_rate", "mean_abs_error_pct", "n_valid"}
    assert len(s["per_damage_case"]) == 2
    assert "method_pooled" in s and "cp_pooled_control" in s
    assert doc["wall_time_s"] > 0
    names = set(doc["figures"])
    for must in ("fig04_smooth_road_2mps.png", "fig07_cp_minus_profile_1mps.png", "fig10_discontinuities.png",
                 "fig13_eq5_vs_eq6_2mps.png", "fig14_f1_vs_damage_1_7mps.png", "fig15_midspan_avg_speeds.png",
                 "fig17_success_by_speed.png"):
        assert must in names
    for n in names:
        data = (out / n).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_tiny_grid_numbers(tiny):
    """The paper's CP processing finds no valid f1 on class A; the method does at 2 m/s."""
    _, out = tiny
    doc = json.loads((out / "results.json").read_text())
    by = {(r["speed_mps"], r["damage_depth"]): r for r in doc["records"]}
    assert not any(r["cp_valid"] for r in doc["records"])
    for d in (0.0, 0.4):
        r = by[(2.0, d)]
        # residual after subtraction: a few % of the CP (measured 3.5 / 7.0 %)
        assert r["rms_residual_mps2"] < 0.15 * r["rms_cp_mps2"]
        assert r["rms_profile_acc_mps2"] > 10 * r["rms_bridge_acc_mps2"]
    r = by[(2.0, 0.4)]
    assert r["method_valid"] and abs(r["f_method_hz"] - r["f1_true_hz"]) / r["f1_true_hz"] < 0.02


@pytest.mark.parametrize("argv, needle", [
    (["--speeds", "0"], "--speeds 0: each value must be in [0.1, 40] m/s"),
    (["--speeds", "1,a"], "--speeds '1,a': must be a comma-separated list of numbers"),
    (["--depths", "1.5"], "--depths 1.5: each value must be in [0, 0.9]"),
    (["--locations", "1"], "--locations 1: each value must be in [0.05, 0.95]"),
    (["--jobs", "-2"], "--jobs -2: must be an integer in [0, 256]"),
    (["--wheel", "square"], "--wheel square: must be one of point, patch, disk"),
    (["--seeds", "1,1"], "--seeds 1,1: values must be distinct"),
    (["--reference-speed", "3"], "--reference-speed 3: must be in [0.05, 0.8] m/s"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_flags_exit_2_with_one_line(argv, needle, tmp_path, capsys):
    assert study.main(["--out", str(tmp_path)] + argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not os.path.exists(tmp_path / "results.json")


def test_bad_config_files(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("study:\n  speedz: [1, 2]\n")
    assert study.main(["--out", str(tmp_path), "--config", str(bad)]) == 2
    assert "unknown key 'speedz'" in capsys.readouterr().err
    bad.write_text("study:\n  speeds_mps: [1, 50]\n")
    assert study.main(["--out", str(tmp_path), "--config", str(bad)]) == 2
    assert "--speeds 50" in capsys.readouterr().err
    assert study.main(["--out", str(tmp_path), "--config", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_shipped_config_is_the_default_grid():
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "..", "ros2_ws", "src", "cp_sim", "config", "study.yaml")
    cfg = study.StudyConfig(**study._load_yaml(path))
    assert cfg == study.StudyConfig()
    assert len(cfg.damage_cases()) == 17 and len(cfg.speeds_mps) == 10 and len(cfg.seeds) >= 3


def test_help_exits_0(capsys):
    assert study.main(["--help"]) == 0
    assert "results.json" in capsys.readouterr().out


def test_worker_pool_gives_the_serial_results(tiny, tmp_path):
    """--jobs 2 (survey passes as tasks, batches queued by the pool's result thread, the
    paper figures drawn by the main process meanwhile) writes what --jobs 1 writes."""
    _, out1 = tiny
    rc = study.main(["--out", str(tmp_path), "--speeds", "2,8", "--depths", "0,0.4", "--locations", "0.5",
                     "--seeds", "0", "--jobs", "2", "--quiet"])
    assert rc == 0
    a = json.loads((out1 / "results.json").read_text())
    b = json.loads((tmp_path / "results.json").read_text())
    assert a["records"] == b["records"]
    assert a["summary"] == b["summary"]
    assert a["figures"] == b["figures"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(a["figures"])
