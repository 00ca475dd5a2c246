"""Every fused setting of one bridge, derived from what the registry says about it.

    settings_for(bridge, pipeline, fusion, overrides) -> (PipelineConfig, FusionConfig)

The prior f1 interval [f_lo, f_hi] (registry.bridges.prior_f1: design f1, band, deck depth or
the span alone) becomes the candidate band of the mode-1 fit (``prior_band_hz``), cut to
[``MIN_F1_HZ``, ``TOP_FRAC`` × the CP's band limit]. Everything else follows from it, relative
to f1 rather than in fixed Hz:

* search / spectrum band ``band_hz`` = [0.75 f_lo, 1.5 f_hi] (below the band limit): the
  spectrum method's search band, the two-axle residual's peak band and the modal fit's
  zero-phase band-pass (a margin around the candidates, so the band-pass does not shape the
  peak of an edge candidate);
* candidate step ``modal_grid_step_hz`` = 0.5 % of f_lo (no step coarser than 0.5 % of f;
  parabolic refinement after), spectrum grid step ``grid_step_hz`` = band low / 300;
* the two-axle residual must last ``MIN_RESIDUAL_CYCLES`` cycles of f_lo;
* the pipeline's single-crossing spectrum band is widened to contain ``band_hz`` (never
  narrowed: the per-crossing f_cp keeps its 1–20 Hz view of the vehicle's own peaks).

For the Table-1 bridge (f1_band_hz [4, 8], the simulator's default registry entry) this gives
exactly the former fixed defaults: candidates 4–8 Hz step 0.02, band 3–12 Hz, grid 0.01 Hz,
residual ≥ 0.5 s (tests/test_bridge_registry.py).

User overrides (``fusion.band_low_hz`` / ``band_high_hz``, ``grid_step_hz``,
``modal_grid_step_hz``, nonzero) win: a user band is both the candidate and the search band
(f1 is searched there), whatever the bridge's prior.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Optional, Tuple

from cp_estimator.crossing.pipeline import PipelineConfig
from cp_estimator.fusion.fleet_fusion import FusionConfig
from cp_estimator.registry.bridges import Bridge, prior_f1

MARGIN = (0.75, 1.5)
STEP_FRAC = 0.005
SPECTRUM_STEPS_PER_LOW = 300.0
MIN_RESIDUAL_CYCLES = 2.0
MIN_F1_HZ = 0.5
TOP_FRAC = 0.8
OVERRIDES = ("band_low_hz", "band_high_hz", "grid_step_hz", "modal_grid_step_hz")


def candidate_band(bridge: Bridge, pipeline: PipelineConfig = PipelineConfig()) -> Tuple[float, float]:
    """The prior interval of f1, cut to what the CP resolves (its band limit)."""
    p = prior_f1(bridge)
    top = TOP_FRAC * pipeline.derivative.cutoff_hz
    lo, hi = max(p.low_hz, MIN_F1_HZ), min(p.high_hz, top)
    if not lo < hi:
        raise ValueError(f"bridge '{bridge.bridge_id}': prior f1 {p.low_hz:.2f}-{p.high_hz:.2f} Hz is "
                         f"outside {MIN_F1_HZ:g}-{top:g} Hz (the CP's band limit)")
    return lo, hi


def derive(candidates: Tuple[float, float], pipeline: PipelineConfig, fusion: FusionConfig,
           overrides: Optional[Mapping[str, float]] = None) -> Tuple[PipelineConfig, FusionConfig]:
    """(PipelineConfig, FusionConfig) for this candidate band (module docstring), overrides last."""
    ov = {k: float(v) for k, v in (overrides or {}).items() if v}
    unknown = sorted(set(ov) - set(OVERRIDES))
    if unknown:
        raise ValueError(f"override {unknown[0]!r}: allowed {', '.join(OVERRIDES)}")
    cutoff = pipeline.derivative.cutoff_hz
    if "band_low_hz" in ov or "band_high_hz" in ov:
        lo, hi = ov.get("band_low_hz", candidates[0]), ov.get("band_high_hz", candidates[1])
        if not 0 < lo < hi:
            raise ValueError(f"fusion.band_low_hz={lo!r}, fusion.band_high_hz={hi!r}: need 0 < low < high Hz")
        candidates, band = (lo, hi), (lo, hi)
    else:
        band = (MARGIN[0] * candidates[0], min(MARGIN[1] * candidates[1], cutoff))
    modal_step = ov.get("modal_grid_step_hz", STEP_FRAC * candidates[0])
    grid_step = ov.get("grid_step_hz", band[0] / SPECTRUM_STEPS_PER_LOW)
    two = fusion.two_axle
    two = replace(two, spectrum=replace(two.spectrum, band_low_hz=band[0], band_high_hz=band[1]),
                  min_residual_s=MIN_RESIDUAL_CYCLES / candidates[0])
    fused = replace(fusion, band_hz=band, prior_band_hz=tuple(candidates), modal_grid_step_hz=modal_step,
                    grid_step_hz=grid_step, modal=replace(fusion.modal, band_hz=band), two_axle=two)
    sp = pipeline.spectrum
    spectrum = replace(sp, band_low_hz=min(sp.band_low_hz, band[0]), band_high_hz=max(sp.band_high_hz, band[1]))
    return (pipeline if spectrum == sp else replace(pipeline, spectrum=spectrum)), fused


def settings_for(bridge: Bridge, pipeline: PipelineConfig = PipelineConfig(),
                 fusion: FusionConfig = FusionConfig(),
                 overrides: Optional[Mapping[str, float]] = None) -> Tuple[PipelineConfig, FusionConfig]:
    """The bridge's own (PipelineConfig, FusionConfig): base configs with every setting that
    depends on f1 derived from the registry entry, then the user's overrides."""
    return derive(candidate_band(bridge, pipeline), pipeline, fusion, overrides)


def with_overrides(pipeline: PipelineConfig, fusion: FusionConfig,
                   overrides: Optional[Mapping[str, float]] = None) -> Tuple[PipelineConfig, FusionConfig]:
    """The configs for a bridge the registry does not know: the base, with the overrides."""
    if not any((overrides or {}).values()):
        return pipeline, fusion
    return derive(fusion.prior_band_hz, pipeline, fusion, overrides)
