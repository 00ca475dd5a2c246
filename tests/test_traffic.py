"""Other traffic as moving forces on the modal bridge (cp_sim/model/traffic.py, vbi.py):
closed forms on the bare beam (static limit, Frýba), the no-traffic path, the generator."""
import dataclasses

import numpy as np
import pytest

from cp_sim.model.bridge_fe import BridgeParams
from cp_sim.model.road import RoadParams
from cp_sim.model.traffic import OtherVehicle, _max_overlap, quarter_car_force, random_traffic
from cp_sim.model.vbi import GRAVITY_MPS2, Scenario, simulate
from cp_sim.model.vehicle import HalfCar, MovingForce

B0 = BridgeParams(damping_ratio=0.0)
P = 100e3
L = B0.length_m
EI = B0.flexural_rigidity_n_m2


def _bare(speed, other, **kw):
    """The bare beam (the instrumented 'vehicle' a zero moving force) under one other vehicle."""
    kw = dict(dict(bridge=B0, vehicle=MovingForce(force_n=0.0), road=None, approach_m=0.0, runout_m=0.0,
                   fs_hz=1000.0), **kw)
    return simulate(Scenario(speed_mps=speed, traffic=(other,), **kw))


def _fryba_midspan(t, v, n_terms=40):
    """Frýba (1972): undamped simply supported beam, constant force P at speed v entering at t = 0,
    w(L/2, t) = Σ_n 2PL³/(π⁴EI n⁴ (1 − α²/n²)) [sin(nωt) − (α/n) sin(n²ω1 t)] sin(nπ/2), downward."""
    w = np.pi * v / L
    w1 = (np.pi / L) ** 2 * np.sqrt(EI / B0.mass_per_length_kg_per_m)
    a = w / w1
    out = np.zeros_like(t)
    for n in range(1, n_terms):
        out += (2 * P * L ** 3 / (np.pi ** 4 * EI) / (n ** 4 * (1 - (a / n) ** 2))
                * (np.sin(n * w * t) - (a / n) * np.sin(n * n * w1 * t)) * np.sin(n * np.pi / 2))
    return out


def test_slow_force_at_midspan_is_the_static_deflection():
    c = _bare(0.2, OtherVehicle(P / GRAVITY_MPS2, 0.2, 0.0, 1, dynamic=False))
    k = np.argmin(abs(0.2 * c.t_s - L / 2))
    assert -c.bridge_midspan_disp_m[k] == pytest.approx(P * L ** 3 / (48 * EI), rel=3e-3)


@pytest.mark.parametrize("v", [10.0, 30.0])
def test_moving_force_against_fryba(v):
    c = _bare(v, OtherVehicle(P / GRAVITY_MPS2, v, 0.0, 1, dynamic=False))
    on = v * c.t_s <= L
    ref = -_fryba_midspan(c.t_s, v)
    err = np.max(np.abs(c.bridge_midspan_disp_m[on] - ref[on])) / np.max(np.abs(ref[on]))
    assert err < 3e-3   # FE modes (20 elements, 10 kept) against the analytic series


def test_the_other_direction_mirrors_on_the_midspan():
    fwd = _bare(10.0, OtherVehicle(P / GRAVITY_MPS2, 10.0, 0.0, 1, dynamic=False))
    back = _bare(10.0, OtherVehicle(P / GRAVITY_MPS2, 10.0, 0.0, -1, dynamic=False))
    np.testing.assert_allclose(back.bridge_midspan_disp_m, fwd.bridge_midspan_disp_m, atol=1e-3 * P * L ** 3 / (48 * EI))


def test_a_vehicle_already_on_the_span_starts_from_its_static_deflection():
    # slow, at midspan at t = 0: no step-load transient (the deck starts deflected)
    o = OtherVehicle(P / GRAVITY_MPS2, 0.01, -0.5 * L / 0.01, 1, dynamic=False)
    c = _bare(1.0, o, approach_m=0.0, runout_m=0.0)
    static = P * L ** 3 / (48 * EI)
    assert -c.bridge_midspan_disp_m[0] == pytest.approx(static, rel=3e-3)
    assert np.ptp(c.bridge_midspan_disp_m) < 0.01 * static


def test_without_traffic_the_crossing_is_unchanged():
    # a vehicle that never reaches the span takes the kernel's traffic path with a zero load:
    # bit for bit the crossing without traffic (and the no-traffic path is the former kernel's)
    for sc in (Scenario(), Scenario(vehicle=HalfCar(), speed_mps=7.0, noise_ratio=0.02, noise_seed=3)):
        far = dataclasses.replace(sc, traffic=(OtherVehicle(20e3, 10.0, 1e4, 1),))
        a, b = simulate(sc), simulate(far)
        for name in ("cp_acc_mps2", "body_acc_meas_mps2", "axle_acc_mps2", "tyre_force_n",
                     "bridge_midspan_disp_m", "bridge_acc_at_contact_mps2"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_traffic_loads_the_instrumented_crossing():
    sc = Scenario(vehicle=HalfCar(), speed_mps=5.0)
    truck = OtherVehicle(30e3, 12.0, 2.5, -1)
    a, b = simulate(sc), simulate(dataclasses.replace(sc, traffic=(truck,)))
    extra = b.bridge_midspan_disp_m - a.bridge_midspan_disp_m
    # about the static deflection of the truck's weight (dynamic amplification ~ 1)
    assert -extra.min() == pytest.approx(30e3 * GRAVITY_MPS2 * 15.0 ** 3 / (48 * BridgeParams().flexural_rigidity_n_m2),
                                         rel=0.15)


def test_dynamic_tyre_force_from_the_road():
    t = np.arange(0, 4.0, 1 / 1000)
    o = OtherVehicle(20e3, 15.0, 1.0, 1)
    W = 20e3 * GRAVITY_MPS2
    smooth = quarter_car_force(o, t, L, None, GRAVITY_MPS2)
    assert np.all(smooth == W)
    rough = quarter_car_force(o, t, L, RoadParams(seed=3), GRAVITY_MPS2)
    assert abs(rough.mean() - W) < 0.02 * W
    assert 0.002 * W < rough.std() < 0.3 * W
    assert np.array_equal(quarter_car_force(dataclasses.replace(o, dynamic=False), t, L, RoadParams(), GRAVITY_MPS2),
                          smooth)


def test_random_traffic_is_seeded_and_bounded():
    assert random_traffic(4, 15.0, 8.0, 0) == ()
    assert random_traffic(4, 15.0, 8.0, 2) == random_traffic(4, 15.0, 8.0, 2)
    alls = [o for s in range(40) for o in random_traffic(s, 15.0, 8.0, 2)]
    for s in range(40):
        assert _max_overlap(list(random_traffic(s, 15.0, 8.0, 2)), 15.0) <= 2
        assert _max_overlap(list(random_traffic(s, 15.0, 8.0, 1)), 15.0) <= 1
    masses = np.array([o.mass_kg for o in alls])
    assert np.all(((masses >= 1.2e3) & (masses <= 2e3)) | ((masses >= 10e3) & (masses <= 40e3)))
    assert (masses > 5e3).any() and (masses < 5e3).any()
    assert {o.direction for o in alls} == {1, -1}
    for o in alls:   # each is on the span at some time in the crossing
        a, b = o.on_bridge_interval_s(15.0)
        assert b >= 0.0 and a <= 8.0
    with pytest.raises(ValueError):
        random_traffic(0, 15.0, 8.0, 3)
    with pytest.raises(ValueError):
        Scenario(traffic=[OtherVehicle(1e3, 10.0, 0.0)])
