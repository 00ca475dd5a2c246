"""The crossings the study simulates, below both the study (study.py) and its figures
(study_figures.py), so neither imports the other.

* :func:`scenario` — one grid crossing (speed, crack, road seed) with the study's settings;
* :func:`noise_seed_for` — the noise seed of a grid crossing (reproducible per case);
* :func:`figure_scenarios` / :func:`simulate_figure_crossings` — the dedicated crossings of
  the paper's Figs 4–13 and 19.
"""
from __future__ import annotations

from typing import Dict, Optional

import numpy as np

from cp_sim.study.config import StudyConfig

#: only the on-bridge samples are analysed; the disk reads 0.4 m ahead
RUNOUT_M = 1.0


def scenario(cfg: StudyConfig, speed: float, location: Optional[float], depth: float, seed: int,
             noise_seed: int, runout_m: float = RUNOUT_M, **over):
    from cp_sim.model.bridge_fe import BridgeParams
    from cp_sim.model.damage import Crack
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario
    from cp_sim.model.wheel import Wheel
    crack = Crack(location_frac=location, depth_frac=depth) if (location is not None and depth > 0) else None
    road = RoadParams(gd_n0_m3=cfg.gd_n0_m3, seed=seed) if cfg.gd_n0_m3 > 0 else None
    kw = dict(speed_mps=speed, bridge=BridgeParams(damping_ratio=cfg.damping_ratio), crack=crack,
              road=road, wheel=Wheel(model=cfg.wheel_model, diameter_m=cfg.wheel_diameter_m),
              noise_ratio=cfg.noise_ratio, noise_seed=int(noise_seed), runout_m=runout_m)
    kw.update(over)
    return Scenario(**kw)


def noise_seed_for(seed: int, speed: float, case_index: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(round(speed * 1000)), int(case_index), 7]).generate_state(1)[0])


def figure_scenarios(cfg) -> Dict[str, object]:
    """The dedicated crossings of Figs 4–13 (noise free, seed 0 road)."""
    from cp_sim.model.bridge_fe import BridgeParams
    from cp_sim.model.road import RoadParams
    from cp_sim.model.vbi import Scenario
    from cp_sim.model.wheel import Wheel
    a = RoadParams(gd_n0_m3=32e-6, seed=0)
    e = RoadParams(roughness_class="E", seed=0)
    br = BridgeParams(damping_ratio=cfg.damping_ratio)
    disk = Wheel(model="disk", diameter_m=0.8)
    return {
        "fig4": Scenario(speed_mps=2.0, road=None, bridge=BridgeParams(damping_ratio=0.0), runout_m=1.0),
        "fig6": Scenario(speed_mps=1.0, road=a, bridge=br, wheel=Wheel(model="point"), runout_m=1.0),
        "fig10a": Scenario(speed_mps=1.0, road=a, bridge=br, wheel=disk, runout_m=1.0),
        "fig10e": Scenario(speed_mps=1.0, road=e, bridge=br, wheel=disk, runout_m=1.0),
        "fig13s": Scenario(speed_mps=2.0, road=None, bridge=br, runout_m=1.0),
        "fig13a": Scenario(speed_mps=2.0, road=a, bridge=br, wheel=disk, runout_m=1.0),
    }


def simulate_figure_crossings(cfg) -> Dict[str, object]:
    from cp_sim.model.vbi import simulate_batch
    scs = figure_scenarios(cfg)
    seed = cfg.seeds[0]
    scs["fig19"] = scenario(cfg, 7.0, None, 0.0, seed, noise_seed_for(seed, 7.0, 0))
    return dict(zip(scs, simulate_batch(list(scs.values()))))
