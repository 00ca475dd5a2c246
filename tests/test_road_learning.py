"""Road learned from the crossings themselves (cp_estimator.fusion.road_learning), synthetic."""
import numpy as np
import pytest

from cp_estimator.signal.derivatives import low_pass
from cp_estimator.fusion.road_learning import RoadLearner, RoadLearningConfig

FS = 2000.0
L = 15.0
F1 = 5.66


def make_road(seed=0, ncomp=80):
    rng = np.random.default_rng(seed)
    n = rng.uniform(0.2, 2.8, ncomp)
    ph = rng.uniform(0, 2 * np.pi, ncomp)
    a = 0.02 / np.sqrt(ncomp)   # h'' RMS ~ 0.014 1/m: v² h'' ~ 0.06-1.4 m/s² at 2-10 m/s

    def h2(x):
        return a * np.sum(np.cos(2 * np.pi * n[:, None] * np.asarray(x)[None, :] + ph[:, None]), axis=0)
    return h2


def crossing(h2, v, pos_err, seed, bridge_amp=0.02):
    """What the estimator sees: band-limited CP on the window cut from the erroneous positions."""
    rng = np.random.default_rng(seed)
    x_true = np.arange(-pos_err - 0.5, L - pos_err + 0.5, v / FS)
    t = (x_true - x_true[0]) / v
    b = bridge_amp * np.sin(np.pi * np.clip(x_true, 0, L) / L) * np.sin(2 * np.pi * F1 * t + rng.uniform(0, 6))
    cp = low_pass(v * v * h2(x_true) + b, FS)
    x_seen = x_true + pos_err
    m = (x_seen >= 0) & (x_seen <= L)
    return x_seen[m], cp[m], b[m], low_pass(v * v * h2(x_true), FS)[m]


def test_shifts_found_and_residual_leaves_the_bridge():
    h2 = make_road(1)
    rng = np.random.default_rng(5)
    lr = RoadLearner(L)
    runs = []
    for i in range(10):
        v = rng.uniform(2, 10)
        err = rng.normal(0, 2.0)
        x, cp, b, road = crossing(h2, v, err, i)
        shift, corr, ok = lr.add(i, x, cp, v)
        runs.append((x, cp, b, road, v, err, shift))
        assert ok and corr > 0.6
    e0 = runs[0][5]
    for x, cp, b, road, v, err, shift in runs:
        print(f"v={v:.2f} shift={shift:.4f} expected={e0 - err:.4f}")
        assert abs(shift - (e0 - err)) < 0.005      # relative position error found to 5 mm
    ratios = []
    for i, (x, cp, b, road, v, err, shift) in enumerate(runs):
        r = lr.residual(i, x, cp, v, FS)
        left = r - b                                # what is left of the road
        q = x.size // 10
        ratios.append(np.std(road[q:-q]) / np.std(left[q:-q]))
    # the road share is reduced by ≥ 10× in the interior (LOO, 9 other crossings)
    print("road share reduced", np.round(ratios, 1))
    assert np.median(ratios) > 10, ratios


def test_leave_one_out_does_not_subtract_the_crossing_itself():
    h2 = make_road(2)
    lr = RoadLearner(L, RoadLearningConfig(min_crossings=1))
    x, cp, b, road = crossing(h2, 6.0, 0.0, 0, bridge_amp=0.0)
    lr.add("a", x, cp, 6.0)
    # with only itself learned, the leave-one-out estimate is empty: the residual is the CP
    r = lr.residual("a", x, cp, 6.0, FS)
    assert np.allclose(r, cp)


def test_round_trip():
    h2 = make_road(3)
    lr = RoadLearner(L)
    for i, v in enumerate((3.0, 7.0, 9.0)):
        x, cp, b, road = crossing(h2, v, 0.3 * i, i)
        lr.add(i, x, cp, v)
    lr2 = RoadLearner.from_dict(lr.to_dict())
    assert np.allclose(lr.estimate(exclude=1), lr2.estimate(exclude=1))


def test_config_validation():
    with pytest.raises(ValueError, match="max_shift_m"):
        RoadLearningConfig(max_shift_m=20.0, margin_m=8.0)
