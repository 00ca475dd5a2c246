"""registry/bridges.py (the bridge registry and the prior f1) and fusion/bridge_settings.py (every
fused setting derived per bridge): one-line errors, old forms with a warning, priors from the
span, settings that contain the FE f1 of 10 m and 25 m bridges, overrides that win, and one
short trial of a 25 m bridge known only by its span (docs/bridge_network.md)."""
import warnings

import numpy as np
import pytest

from cp_estimator import estimator_config as ec
from cp_estimator.crossing.gnss import parse_registry
from cp_estimator.crossing.pipeline import PipelineConfig
from cp_estimator.fusion.bridge_settings import settings_for
from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.fusion.monitor import BridgeMonitor
from cp_estimator.registry.bridges import Bridge, RegistryWarning, parse_bridges, prior_f1
from cp_sim.model.bridge_fe import BridgeParams, natural_frequencies_hz

SITE = {"entry": [48.137, 11.575], "exit": [48.137, 11.5752]}


@pytest.mark.parametrize("entry, message", [
    ({"entry": [48.1, 11.5], "exit": [48.1, 11.6]}, "span_m missing"),
    ({"span_m": 0}, "span_m=0: must be a number in (0, 500] m"),
    ({"span_m": 700.0}, "span_m=700.0: must be a number in (0, 500] m"),
    ({"span_m": "long"}, "span_m='long'"),
    ({"span_m": 15, "entry": [48.1, 11.5], "exit": [48.1, 11.5]}, "entry and exit coincide"),
    ({"span_m": 15, "entry": [48.1, 11.5]}, "needs entry: [lat, lon] and exit: [lat, lon] together"),
    ({"span_m": 15, "entry": [95.0, 11.5], "exit": [48.1, 11.6]}, "lat must be in [-90, 90]"),
    ({"span_m": 15, "lenght": 3}, "unknown key 'lenght' (allowed: span_m, entry, exit, design_f1_hz, "
                                  "f1_band_hz, deck_depth_m)"),
    ({"span_m": 15, "f1_band_hz": [8.0, 4.0]}, "must be increasing (low < high)"),
    ({"span_m": 15, "f1_band_hz": 5.0}, "f1_band_hz=5.0: must be [low, high] in Hz"),
    ({"span_m": 15, "design_f1_hz": -3}, "design_f1_hz=-3"),
    ({"span_m": 15, "design_f1_hz": 9.0, "f1_band_hz": [4, 8]}, "design_f1_hz=9 is outside f1_band_hz"),
    ({"span_m": 15, "deck_depth_m": 30.0}, "deck_depth_m=30.0"),
    ([15, 3], "must be a mapping with span_m"),
])
def test_each_bad_entry_is_one_line_naming_the_bridge(entry, message):
    with pytest.raises(ValueError) as exc:
        parse_bridges({"b7": entry})
    text = str(exc.value)
    assert message in text and "'b7'" in text and "\n" not in text, text


def test_new_form_and_old_forms():
    reg = parse_bridges({"bridges": {"a": {"span_m": 32.5, **SITE, "design_f1_hz": 3.1, "f1_band_hz": [2, 4.5],
                                           "deck_depth_m": 1.6}, "b": {"span_m": 10}}})
    assert reg["a"] == Bridge("a", 32.5, (48.137, 11.575), (48.137, 11.5752), 3.1, (2.0, 4.5), 1.6)
    assert reg["b"].span_m == 10.0 and not reg["b"].has_site
    with pytest.warns(RegistryWarning, match="old id -> length form"):
        assert parse_bridges({"a": 15, "b": {"span_m": 20}})["a"].span_m == 15.0
    # the former gnss registry is the new form without priors: no warning, and gnss uses it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sites = parse_registry({"a": {**SITE, "span_m": 15.0}, "b": {"span_m": 20.0}})
    assert list(sites) == ["a"] and sites["a"].entry == (48.137, 11.575)


def test_prior_from_what_is_known():
    span_only = prior_f1(Bridge("x", 15.0))
    assert span_only.f1_hz == pytest.approx(95.4 * 15 ** -0.933)
    # the FE f1 of slabs 10 m wide and L/20 deep, and of the Table-1 section on 10 and 25 m
    for L, depth in [(8, 0.4), (10, 0.5), (15, 0.75), (20, 1.0), (25, 1.25), (30, 1.5), (40, 2.0),
                     (10, 0.75), (25, 0.75)]:
        fe = natural_frequencies_hz(BridgeParams(length_m=L, area_m2=10 * depth, inertia_m4=10 * depth ** 3 / 12,
                                                 section_depth_m=depth), n_modes=1)[0]
        p = prior_f1(Bridge("x", float(L)))
        assert p.low_hz < fe < p.high_hz, (L, depth, fe, p)
        d = prior_f1(Bridge("x", float(L), deck_depth_m=depth))
        assert d.low_hz < fe < d.high_hz and d.high_hz / d.low_hz < p.high_hz / p.low_hz
    design = prior_f1(Bridge("x", 15.0, design_f1_hz=5.0, f1_band_hz=(4.5, 8.0)))
    assert (design.f1_hz, design.low_hz, design.high_hz) == (5.0, 4.5, pytest.approx(6.0))
    band = prior_f1(Bridge("x", 15.0, f1_band_hz=(4.0, 8.0)))
    assert (band.low_hz, band.high_hz) == (4.0, 8.0)


def test_table1_entry_gives_the_former_defaults():
    pipeline, fusion = settings_for(ec.DEFAULT_REGISTRY["sim_bridge"])
    assert fusion == FusionConfig() and pipeline == PipelineConfig()
    cfg = ec.build_configs({})
    assert cfg.per_bridge["sim_bridge"] == (PipelineConfig(), FusionConfig())


@pytest.mark.parametrize("span_m, fe_f1_hz", [(10.0, 12.73), (10.0, 8.48), (25.0, 2.04), (25.0, 3.39)])
def test_settings_for_other_spans_contain_their_f1(span_m, fe_f1_hz):
    pipeline, fusion = settings_for(Bridge("x", span_m))
    lo, hi = fusion.prior_band_hz
    assert lo < fe_f1_hz < hi and fusion.band_hz[0] < lo and hi < fusion.band_hz[1]
    assert fusion.modal.band_hz == fusion.band_hz
    assert fusion.two_axle.spectrum.band_low_hz == fusion.band_hz[0]
    assert pipeline.spectrum.band_low_hz <= fusion.band_hz[0] and pipeline.spectrum.band_high_hz >= fusion.band_hz[1]
    # the candidate step is relative: 0.5 % of the lowest candidate
    assert fusion.modal_grid_step_hz == pytest.approx(0.005 * lo)
    assert fusion.two_axle.min_residual_s == pytest.approx(2.0 / lo)


def test_registry_file_overrides_and_deprecated_gnss_file(tmp_path):
    reg = tmp_path / "bridges.yaml"
    reg.write_text("long_bridge: {span_m: 25.0}\nshort_bridge: {span_m: 10.0, entry: [48.1, 11.5], "
                   "exit: [48.1, 11.5001]}\n")
    cfg = ec.build_configs({"bridges.file": str(reg)})
    assert cfg.segmenter.bridge_lengths_m == {"long_bridge": 25.0, "short_bridge": 10.0}
    assert list(cfg.registry) == ["short_bridge"]
    assert cfg.per_bridge["long_bridge"][1].prior_band_hz[0] < 2.04
    # a user band wins over the derived one, also where f1 is outside 4-8 Hz
    cfg = ec.build_configs({"bridges.file": str(reg), "fusion.band_low_hz": 1.0, "fusion.band_high_hz": 4.0})
    assert cfg.per_bridge["long_bridge"][1].prior_band_hz == (1.0, 4.0)
    assert cfg.per_bridge["short_bridge"][1].band_hz == (1.0, 4.0)
    with pytest.raises(ValueError, match="fusion.band_low_hz=5.0, fusion.band_high_hz=4.0"):
        ec.build_configs({"bridges.file": str(reg), "fusion.band_low_hz": 5.0, "fusion.band_high_hz": 4.0})
    with pytest.warns(RegistryWarning, match="gnss.registry_file is deprecated"):
        cfg = ec.build_configs({"gnss.registry_file": str(reg)})
    assert list(cfg.registry) == ["short_bridge"] and "long_bridge" in cfg.per_bridge


def test_unknown_bridge_id_is_a_warning_not_a_crash():
    from cp_estimator.crossing.segmentation import CrossingSegment
    monitor = BridgeMonitor.from_config(ec.build_configs({}))
    # what the segmenter cuts for an id it does not know (segmentation._empty_segment)
    seg = CrossingSegment("elsewhere", 0, 1.0, 1.0, float("nan"), np.zeros(0), np.zeros(0), np.zeros(0),
                          ("unknown bridge id 'elsewhere' (known: sim_bridge)",), {})
    with pytest.warns(RegistryWarning, match="'elsewhere' is not in the bridge registry"):
        outcome, state = monitor.process(seg)
    assert not outcome.evidence.valid and not state.valid


def test_a_25m_bridge_known_only_by_its_span():
    """Short trial (10 crossings, half car, class A, 2 % noise): fused f1 within 2 % of the FE f1
    (docs/bridge_network.md has 24 crossings on 3 roads per span)."""
    from cp_sim.study.fleet_trials import FleetTrialConfig, run_trial
    cfg = FleetTrialConfig(vehicle="half_car", n_baseline=10, n_after=0, span_m=25.0, deck_depth_m=1.25,
                           known="span")
    tr = run_trial(cfg, road_seed=1, keep_states=False)
    s, f = tr["states"][-1], tr["f_intact_hz"]
    assert f == pytest.approx(3.39, abs=0.01)
    assert s["valid"], s["reason"]
    assert abs(s["f1_hz"] - f) / f < 0.02


def test_state_of_another_grid_is_refused(tmp_path):
    from cp_estimator.fusion.fleet_fusion import BridgeFusion
    state = BridgeFusion("b", FusionConfig(), 15.0).to_dict()
    assert BridgeFusion.from_dict(state, FusionConfig()).f_grid.size == 201
    with pytest.raises(ValueError, match="the state's candidate grid"):
        BridgeFusion.from_dict(state, settings_for(Bridge("b", 25.0))[1])
