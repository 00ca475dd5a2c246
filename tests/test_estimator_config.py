"""One parameter table for the live node and replay; the shipped YAML is that table."""
import os

import pytest

from cp_estimator import estimator_config as ec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YAML = os.path.join(ROOT, "ros2_ws", "src", "cp_estimator", "config", "estimator.yaml")


def test_shipped_yaml_is_the_default_table():
    with open(YAML, encoding="utf-8") as fh:
        assert fh.read() == ec.default_params_yaml(), \
            "config/estimator.yaml is stale: python -m cp_estimator.estimator_config > config/estimator.yaml"


def test_yaml_builds_the_default_configs():
    values = {k: v for k, v in ec.load_params_file(YAML).items() if k not in ec.NODE_PARAMS}
    assert ec.build_configs(values) == ec.build_configs({})


def test_values_reach_the_dataclasses():
    cfg = ec.build_configs({"vehicle.axle_mass_kg": 1200.0, "derivative.cutoff_hz": 25,
                            "bridges.ids": ["a", "b"], "bridges.lengths_m": [15.0, 30.0]})
    assert cfg.pipeline.vehicle.axle_mass_kg == 1200.0
    assert cfg.pipeline.derivative.cutoff_hz == 25.0
    assert cfg.segmenter.bridge_lengths_m == {"a": 15.0, "b": 30.0}


@pytest.mark.parametrize("values, message", [
    ({"vehicle.axle_mas_kg": 1.0}, "unknown parameter 'vehicle.axle_mas_kg'"),
    ({"vehicle.axle_mass_kg": "heavy"}, "vehicle.axle_mass_kg='heavy': must be of type float"),
    ({"bridges.lengths_m": [-1.0]}, "length of bridge 'sim_bridge'=-1.0"),
    ({"bridges.ids": ["a", "b"]}, "bridges.ids has 2 entries but bridges.lengths_m has 1"),
    ({"baseline_crossings": 0}, "baseline_crossings=0"),
])
def test_bad_values_name_the_parameter(values, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace("[", r"\[")):
        ec.build_configs(values)


def test_bridges_file(tmp_path):
    good = tmp_path / "bridges.yaml"
    good.write_text("river_bridge: 32.5\nsim_bridge: 15\n")
    assert ec.build_configs({"bridges.file": str(good)}).segmenter.bridge_lengths_m == \
        {"river_bridge": 32.5, "sim_bridge": 15.0}
    bad = tmp_path / "bad.yaml"
    bad.write_text("river_bridge: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        ec.build_configs({"bridges.file": str(bad)})
    with pytest.raises(ValueError, match="no such file"):
        ec.build_configs({"bridges.file": str(tmp_path / "missing.yaml")})


def test_params_file_errors(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("other_node:\n  ros__parameters: {}\n")
    with pytest.raises(ValueError, match="no 'estimator: ros__parameters:' section"):
        ec.load_params_file(str(p))
