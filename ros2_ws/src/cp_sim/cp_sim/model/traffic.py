"""Other traffic on the bridge during a crossing: moving forces on the modal coordinates.

Each other vehicle o is one point force at x_o(t) (its axles lumped; the beam is 1-D, so its
lane does not enter the bridge, only the road it reads), driving at a constant speed v_o in
either direction and entering the span at ``entry_time_s`` (t = 0 is the instrumented
vehicle's first sample):

    x_o(t) = v_o (t − t_o)          (direction +1: enters at x = 0)
    x_o(t) = L − v_o (t − t_o)      (direction −1: enters at x = L),

and its tyre force P_o(t) = W_o + ΔP_o(t) loads mode i as −φ_i(x_o) P_o in

    q̈_i + 2ζ_iω_i q̇_i + ω_i² q_i = −Σ_j φ_i(x_cj) P_j − Σ_o φ_i(x_o(t)) P_o(t)   (vbi.py).

W_o = m_o g; ΔP_o (``dynamic=True``) is the tyre force of a quarter car on RIGID ground over
its own lane's road, ΔP_o = kT (h(x_o) − y_w) (point contact), integrated from rest 30 m
before its entry so its bounce transient has decayed. Simplifications, stated:

* moving FORCES, not masses: the other vehicles' inertia is not on the bridge (they do not
  lower the coupled frequency; only the instrumented vehicle is coupled, vbi.py), and their
  tyre force does not feel the deck's deflection (no interaction back);
* one point per vehicle (a truck's axle spread is lost; the modal load is smoother than it);
* the quarter car of a vehicle of mass m is Table 2's scaled by m / 10 t (body 89 %, axle
  11 %, kV, cV, kT scaled alike: the same 1.89 Hz bounce and 11.35 Hz hop, ζ unchanged);
* the lane's road: the scenario's road realised ``lane_offset_m`` beside the reference track
  (road.py's isotropic surface), read at the point under the vehicle's centre.

``random_traffic`` draws a seeded traffic of cars (~1.5 t) and trucks (10–40 t), both
directions, random speeds and entry times, never more than ``max_at_once`` on the span.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from cp_sim.model.road import RoadParams, generate_profile

#: Table 2's quarter car per 10 t of vehicle (body, axle, kV, cV, kT), scaled by m / 10 t
_TABLE2 = (8900.0, 1100.0, 2e6, 4e4, 3.5e6)
_LEAD_IN_M = 30.0


@dataclass(frozen=True)
class OtherVehicle:
    """Another vehicle on the bridge (module docstring): mass, speed, direction (+1 from
    x = 0, −1 from x = L), the time it enters the span, its lane's offset (road) and whether
    its tyre force has the dynamic part from the road."""

    mass_kg: float
    speed_mps: float
    entry_time_s: float
    direction: int = 1
    lane_offset_m: float = 3.5
    dynamic: bool = True

    def __post_init__(self):
        if not (np.isfinite(self.mass_kg) and 0 < self.mass_kg <= 100e3):
            raise ValueError(f"mass_kg={self.mass_kg!r}: must be in (0, 100000] kg")
        if not (np.isfinite(self.speed_mps) and 0.01 <= self.speed_mps <= 100):
            raise ValueError(f"speed_mps={self.speed_mps!r}: must be in [0.01, 100] m/s")
        if not np.isfinite(self.entry_time_s):
            raise ValueError(f"entry_time_s={self.entry_time_s!r}: must be finite")
        if self.direction not in (1, -1):
            raise ValueError(f"direction={self.direction!r}: must be +1 or -1")
        if not (np.isfinite(self.lane_offset_m) and abs(self.lane_offset_m) <= 10):
            raise ValueError(f"lane_offset_m={self.lane_offset_m!r}: must be in [-10, 10] m")

    def position_m(self, t_s, length_m: float) -> np.ndarray:
        s = self.speed_mps * (np.asarray(t_s, dtype=float) - self.entry_time_s)
        return s if self.direction == 1 else length_m - s

    def on_bridge_interval_s(self, length_m: float) -> Tuple[float, float]:
        return self.entry_time_s, self.entry_time_s + length_m / self.speed_mps


def quarter_car_force(v: OtherVehicle, t_s: np.ndarray, length_m: float, road: Optional[RoadParams],
                      gravity_mps2: float) -> np.ndarray:
    """P_o(t) on ``t_s`` (N, compression > 0): W_o, plus the rigid-ground quarter car's
    kT (h − y_w) when ``dynamic`` and the road is rough (module docstring)."""
    t = np.asarray(t_s, dtype=float)
    W = v.mass_kg * gravity_mps2
    if not v.dynamic or road is None or road.is_smooth or t.size < 2:
        return np.full(t.size, W)
    from scipy import signal
    s = v.mass_kg / 10e3
    mb, mw, kv, cv, kt = (s * c for c in _TABLE2)
    dt = float(t[1] - t[0])
    lead = int(np.ceil(_LEAD_IN_M / (v.speed_mps * dt)))
    tt = np.concatenate([t[0] - dt * np.arange(lead, 0, -1), t])
    x = v.position_m(tt, length_m)
    prof = generate_profile(road, float(x.min()) - 1.0, float(x.max()) + 1.0, lateral_offset_m=v.lane_offset_m)
    h = prof.r(x, 0)
    # states (yb, yw, ẏb, ẏw); input h through the tyre spring
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-kv / mb, kv / mb, -cv / mb, cv / mb],
                  [kv / mw, -(kv + kt) / mw, cv / mw, -cv / mw]])
    B = np.array([[0.0], [0.0], [0.0], [kt / mw]])
    C = np.array([[0.0, -kt, 0.0, 0.0]])
    D = np.array([[kt]])
    # start at rest on the road's level there (a rigid translation: springs unstretched)
    x0 = np.array([h[0], h[0], 0.0, 0.0])
    _, y, _ = signal.lsim((A, B, C, D), h, tt - tt[0], X0=x0)
    return W + np.asarray(y).reshape(-1)[lead:]


def random_traffic(seed, length_m: float, duration_s: float, max_at_once: int,
                   truck_share: float = 0.4, speed_range_mps=(5.0, 20.0)) -> Tuple[OtherVehicle, ...]:
    """A seeded traffic for one crossing of ``duration_s``: up to 2 × max_at_once candidates
    (cars 1.2–2 t or, with probability ``truck_share``, trucks 10–40 t; direction ±1; speed
    uniform in ``speed_range_mps``; entry uniform so that each is on the span at some time in
    [0, duration]), each kept only if the span then never holds more than ``max_at_once``."""
    if max_at_once not in (0, 1, 2):
        raise ValueError(f"max_at_once={max_at_once!r}: must be 0, 1 or 2")
    rng = np.random.default_rng(seed)
    kept = []
    for _ in range(int(rng.integers(0, 2 * max_at_once + 1))):
        truck = rng.random() < truck_share
        mass = rng.uniform(10e3, 40e3) if truck else rng.uniform(1.2e3, 2.0e3)
        speed = rng.uniform(*speed_range_mps)
        direction = 1 if rng.random() < 0.5 else -1
        entry = rng.uniform(-length_m / speed, duration_s)
        cand = OtherVehicle(float(mass), float(speed), float(entry), direction,
                            lane_offset_m=3.5 * direction)
        if _max_overlap(kept + [cand], length_m) <= max_at_once:
            kept.append(cand)
    return tuple(sorted(kept, key=lambda o: o.entry_time_s))


def _max_overlap(vehicles, length_m: float) -> int:
    events = []
    for o in vehicles:
        a, b = o.on_bridge_interval_s(length_m)
        events += [(a, 1), (b, -1)]
    n = best = 0
    for _, d in sorted(events, key=lambda e: (e[0], e[1])):
        n += d
        best = max(best, n)
    return best


def modal_forces(traffic, t_s: np.ndarray, length_m: float, n_elements: int, shapes_full: np.ndarray,
                 road: Optional[RoadParams], gravity_mps2: float) -> np.ndarray:
    """F[k, i] = −Σ_o φ_i(x_o(t_k)) P_o(t_k), (n, nb): the traffic's load on the modal
    coordinates (0 while no other vehicle is on the span)."""
    from cp_sim.model.vbi import _contact_modal_rows
    t = np.asarray(t_s, dtype=float)
    nb = shapes_full.shape[1]
    F = np.zeros((t.size, nb))
    for o in traffic:
        x = o.position_m(t, length_m)[None, :]
        onb = (x >= 0.0) & (x <= length_m)
        if not onb.any():
            continue
        rows = np.empty((1, t.size, nb))
        _contact_modal_rows(x, onb, float(length_m), int(n_elements), np.ascontiguousarray(shapes_full), rows)
        F -= quarter_car_force(o, t, length_m, road, gravity_mps2)[:, None] * rows[0]
    return F
