"""Coupled vehicle–bridge interaction (VBI) solver (paper Fig. 1, Eqs 2–3).

Model (z up; vehicle displacements y about its static equilibrium on flat rigid ground;
bridge deflection w = Σ φ_i(x) q_i with mass-normalised modes φ_i):

* road input h(x) at the wheel centre x and contact location x_c(x) from wheel.py;
* contact-point displacement u_cp = w(x_c) + h (w = 0 off the bridge: rigid ground);
* tyre force (compression, incl. static)  P = W + kT (u_cp − yW) + cT (u̇_cp − ẏW);
* axle (Eq. 3):  Mw ÿW + cV(ẏW − ẏV) + kV(yW − yV) = P − W;  body as in Eq. 2;
* bridge:        q̈_i + 2ζ_iω_i q̇_i + ω_i² q_i = −φ_i(x_c) P   (load −P at x_c).

With z = [q; y] and g = [φ(x_c); −e_W] (so gᵀz = w(x_c) − yW) this is

    M z̈ + (C0 + cT g gᵀ) ż + (K0 + kT g gᵀ) z = −W [φ(x_c); 0] − g (kT h + cT ḣ),

K0 = diag(ω², Kv without tyre), C0 = diag(2ζω, Cv), M = diag(I, Mv). (The tyre dashpot
uses gᵀż, i.e. it neglects the convective v φ'(x_c) q part of u̇_cp; cT is 0 for the
paper's vehicles.) Newmark average acceleration (γ = ½, β = ¼) on this coupled system
gives an effective stiffness K̂_k = K̂0 + α g_k g_kᵀ, α = kT + 2cT/Δt, a rank-1 update
of a constant matrix. Because the speed is constant the contact kinematics g_k, h_k are
known before integrating, so Sherman–Morrison with K̂0⁻¹ precomputed turns each step into
a few small matvecs. The step loop is one numba-compiled kernel (``_integrate``, cached
on disk; ≈ 1.3 s to compile once): measured on the default 2 m/s crossing 2.6 M steps/s
against 0.27 M for the former numpy loop (bench/bench_sim.py). M, C0 and K0 are block
diagonal (diagonal modal block + vehicle block), so the kernel walks only the exact non-zeros
of P and K̂0⁻¹ (``_csr``; same sums bit for bit), and the contact mode rows φ(x_c) are one
compiled pass too (``_contact_modal_rows``).

Several axles (vehicle.HalfCar: two contacts, the rear axle at x − wheelbase in the front
wheel's track) add one such term per contact j: K̂_k = K̂0 + G_k A G_kᵀ with
G_k = [g_1 … g_c] (m × c), A = diag(α_j), load −Σ_j W_j [φ(x_cj); 0] − Σ_j g_j kT_j h_j.
Woodbury replaces Sherman–Morrison: with U = K̂0⁻¹ G,

    K̂_k⁻¹ r = K̂0⁻¹ r − U S (Gᵀ K̂0⁻¹ r),   S = (I + A GᵀU)⁻¹ A   (c × c "capacitance"),

which for c = 1 is the scalar s = α / (1 + α gᵀu) of the single-axle solver; the c × c
system is solved per step by Gaussian elimination (``_solve_small``). The tyre dashpot
(cT ≠ 0) enters the same kernel as its RHS part U cT Gᵀ(2z/Δt + v) and α_j = kT_j + 2cT_j/Δt.

Other traffic (``Scenario.traffic``, traffic.py): further vehicles as moving forces on the
modal coordinates, F_k = −Σ_o φ(x_o(t_k)) P_o(t_k) (their static weight plus, optionally, a
rigid-ground quarter car's dynamic part), precomputed per step and added as K̂0⁻¹[:, :nb] F_k
to the kernel's right-hand side; not coupled (no mass on the deck, no feedback). Without
traffic the kernel skips that term and gives the same bits as before (tests/test_traffic.py).

``dense_reference.py`` integrates the same equations on the full FE DOFs by assembling
and solving the coupled matrix every step; tests/test_vbi.py checks the two agree.

Defaults: the (front) axle starts ``approach_m`` = 10 m before the bridge on the same rough
road (rigid ground), at rest in its static equilibrium; ≥ 10 m lets the body-bounce
transient (ζ ≈ 0.15, τ ≈ 0.56 s) decay by e⁻⁹ at 2 m/s before the bridge. ``n_modes`` = 10
bridge modes (up to ≈ 570 Hz) — against all 40 FE modes (tests/test_vbi.py) the vehicle
and CP accelerations differ by ≈ 3e-5 of their peak, the bridge acceleration under the tyre
by ≈ 1 % (higher modes feed it). The tyre is a linear spring that may pull (no lift-off):
check ``tyre_force_n > 0`` for very rough roads. For a two-axle vehicle the front axle runs
from −approach to L + wheelbase + runout, so the rear axle crosses the whole bridge too.
``road_lateral_offset_m`` realises the road at a lateral offset from the reference track
(wheel-path wander; road.py, isotropic surface).

Two axles, one physical effect worth knowing: while one axle loads the bridge, the other
axle's contact crosses a support where the deck has an end rotation w'(0) or w'(L) ≠ 0, so
its CP velocity jumps by v·w' (a kink in u_cp; a one-sample spike of ≈ v w'/Δt in
``cp_acc_mps2``, ≈ 0.4 m/s² for the default half car at 2 m/s at the front exit). It is
real (rigid approach slab, no joint model) and lies exactly at the ends of that axle's
on-bridge window; Eq. 5 reproduces it from the vehicle accelerations (tests/test_half_car.py).

Derived signals: ``cp_acc_mps2`` and ``profile_acc_mps2`` are second central differences
of the sampled u_cp(t) and h(x(t)) — independent of the vehicle equations (so the Eq. 5
estimator is not tested against itself) and consistent for every wheel model, including
the disk's contact jumps; ``bridge_acc_at_contact_mps2`` = Σ φ_i(x_c) q̈_i from Newmark.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Union

import numba
import numpy as np

from cp_sim.model import bridge_fe
from cp_sim.model.bridge_fe import BridgeParams
from cp_sim.model.damage import Crack
from cp_sim.model.noise import add_noise
from cp_sim.model.road import RoadParams, generate_profile
from cp_sim.model.traffic import OtherVehicle, modal_forces
from cp_sim.model.vehicle import HalfCar, MovingForce, QuarterCar, SprungMass
from cp_sim.model.wheel import Wheel, contact, disk_envelope

Vehicle = Union[QuarterCar, SprungMass, MovingForce, HalfCar]
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class Scenario:
    """One crossing at constant speed. ``road=None`` is a perfectly smooth road.

    Defaults: the paper's 2 m/s passage of the Table 2 quarter car over the Table 1 bridge
    on a class-A road (Gd(n0) = 32e-6 m³, seed 0) with the 0.8 m rigid disk, fs = 2 kHz,
    10 m approach and 5 m run-out on rigid ground, 10 bridge modes, no noise.
    ``vehicle=HalfCar()`` gives two contacts (rear axle ``wheelbase_m`` behind, same wheel
    track); approach / run-out then refer to the front / rear axle, so both cross the whole
    bridge. ``road_lateral_offset_m`` (default 0 = the reference track) shifts the wheel
    path sideways on the isotropic road surface (road.py).
    """

    speed_mps: float = 2.0
    bridge: BridgeParams = field(default_factory=BridgeParams)
    crack: Optional[Crack] = None
    vehicle: Vehicle = field(default_factory=QuarterCar)
    road: Optional[RoadParams] = field(default_factory=RoadParams)
    wheel: Wheel = field(default_factory=Wheel)
    noise_ratio: float = 0.0
    noise_seed: int = 0
    fs_hz: float = 2000.0
    approach_m: float = 10.0
    runout_m: float = 5.0
    n_modes: int = 10
    gravity_mps2: float = GRAVITY_MPS2
    road_lateral_offset_m: float = 0.0
    # a route (bridge_pass.route_sim): the road at bridge-local x is the route's at
    # road_origin_m + x, and the vehicle may start moving ((y, ẏ) of its DOFs) instead of at rest
    road_origin_m: float = 0.0
    initial_vehicle_state: Optional[tuple] = None
    traffic: tuple = ()   # other vehicles on the bridge (traffic.OtherVehicle): moving forces

    def __post_init__(self):
        if not np.isfinite(self.speed_mps) or not 0.01 <= self.speed_mps <= 100:
            raise ValueError(f"speed_mps={self.speed_mps!r}: must be in [0.01, 100] m/s")
        if not np.isfinite(self.fs_hz) or not 100 <= self.fs_hz <= 100_000:
            raise ValueError(f"fs_hz={self.fs_hz!r}: must be in [100, 100000] Hz")
        if not np.isfinite(self.noise_ratio) or not 0 <= self.noise_ratio <= 1:
            raise ValueError(f"noise_ratio={self.noise_ratio!r}: must be in [0, 1] (fraction of rms)")
        if not np.isfinite(self.approach_m) or not 0 <= self.approach_m <= 1000:
            raise ValueError(f"approach_m={self.approach_m!r}: must be in [0, 1000] m")
        if not np.isfinite(self.runout_m) or not 0 <= self.runout_m <= 1000:
            raise ValueError(f"runout_m={self.runout_m!r}: must be in [0, 1000] m")
        n_free = 2 * self.bridge.n_elements
        if not isinstance(self.n_modes, (int, np.integer)) or not 1 <= self.n_modes <= n_free:
            raise ValueError(f"n_modes={self.n_modes!r}: must be an integer in [1, {n_free}]")
        if not np.isfinite(self.gravity_mps2) or self.gravity_mps2 < 0:
            raise ValueError(f"gravity_mps2={self.gravity_mps2!r}: must be >= 0")
        if not isinstance(self.vehicle, (QuarterCar, SprungMass, MovingForce, HalfCar)):
            raise ValueError(f"vehicle={self.vehicle!r}: must be QuarterCar, SprungMass, MovingForce or HalfCar")
        y = self.road_lateral_offset_m
        if not np.isfinite(y) or abs(y) > 10.0:
            raise ValueError(f"road_lateral_offset_m={y!r}: must be in [-10, 10] m")
        if not np.isfinite(self.road_origin_m):
            raise ValueError(f"road_origin_m={self.road_origin_m!r}: must be a finite number (m)")
        s0 = self.initial_vehicle_state
        if s0 is not None and (len(s0) != 2 or any(len(v) != self.vehicle.n_dof for v in s0)):
            raise ValueError(f"initial_vehicle_state={s0!r}: must be (y, ydot), "
                             f"{self.vehicle.n_dof} value(s) each")
        if not (isinstance(self.traffic, tuple) and all(isinstance(o, OtherVehicle) for o in self.traffic)):
            raise ValueError(f"traffic={self.traffic!r}: must be a tuple of traffic.OtherVehicle")

    @property
    def dt_s(self) -> float:
        return 1.0 / self.fs_hz

    @property
    def wheelbase_m(self) -> float:
        """Front-to-last-axle distance (0 for single-axle vehicles)."""
        return -float(min(self.vehicle.axle_offsets_m))

    @property
    def n_steps(self) -> int:
        """Samples from x = −approach to x = L + wheelbase + runout inclusive (front axle)."""
        track = self.approach_m + self.bridge.length_m + self.wheelbase_m + self.runout_m
        return int(np.floor(track / (self.speed_mps * self.dt_s) + 1e-9)) + 1


@dataclass(frozen=True)
class Crossing:
    """One crossing, one sample per time step. Accelerations exclude gravity (the ROS node
    adds +g per REP-145); ``*_meas_*`` carry the measurement noise, the rest are true.

    The unprefixed fields are the FRONT axle (x_m = front axle position, body = body point
    above the front axle). ``rear_*`` are the same signals of the rear axle of a two-axle
    vehicle (None otherwise); noise is independent per measured signal (std = noise_ratio ×
    that signal's rms), drawn in the order body, axle, rear body, rear axle from noise_seed.
    """

    t_s: np.ndarray
    x_m: np.ndarray                      # axle position past the bridge entry (neg. before)
    contact_x_m: np.ndarray              # where the tyre touches the road
    on_bridge: np.ndarray                # 0 <= x_m <= L (axle position, as /vehicle/position)
    body_acc_mps2: Optional[np.ndarray]  # None for SprungMass / MovingForce
    axle_acc_mps2: Optional[np.ndarray]  # None for MovingForce
    body_acc_meas_mps2: Optional[np.ndarray]
    axle_acc_meas_mps2: Optional[np.ndarray]
    cp_disp_m: np.ndarray                # w(x_c) + h: contact-point displacement
    cp_acc_mps2: np.ndarray              # d²u_cp/dt² (second central difference of cp_disp_m)
    bridge_acc_at_contact_mps2: np.ndarray   # Σ φ_i(x_c) q̈_i (paper Fig. 7)
    bridge_disp_at_contact_m: np.ndarray     # Σ φ_i(x_c) q_i
    profile_m: np.ndarray                # h(x(t)), road input of the wheel model
    profile_acc_mps2: np.ndarray         # d²h/dt² (second central difference, any wheel model)
    tyre_force_n: np.ndarray             # P, total incl. static weight (compression > 0)
    bridge_midspan_disp_m: np.ndarray
    frequencies_hz: np.ndarray           # bridge (damaged) natural frequencies, n_modes kept
    fs_hz: float
    speed_mps: float
    scenario: Scenario
    wheelbase_m: Optional[float] = None          # two-axle vehicles only (else None)
    rear_x_m: Optional[np.ndarray] = None        # = x_m − wheelbase_m
    rear_contact_x_m: Optional[np.ndarray] = None
    rear_on_bridge: Optional[np.ndarray] = None  # 0 <= rear_x_m <= L
    rear_body_acc_mps2: Optional[np.ndarray] = None   # body point above the rear axle
    rear_axle_acc_mps2: Optional[np.ndarray] = None
    rear_body_acc_meas_mps2: Optional[np.ndarray] = None
    rear_axle_acc_meas_mps2: Optional[np.ndarray] = None
    rear_cp_disp_m: Optional[np.ndarray] = None
    rear_cp_acc_mps2: Optional[np.ndarray] = None
    rear_bridge_acc_at_contact_mps2: Optional[np.ndarray] = None
    rear_profile_m: Optional[np.ndarray] = None
    rear_profile_acc_mps2: Optional[np.ndarray] = None
    rear_tyre_force_n: Optional[np.ndarray] = None
    vehicle_state_end: Optional[tuple] = None    # (y, ẏ) of the vehicle DOFs at the last step


# ---------------------------------------------------------------------------
# Building blocks shared with the dense reference
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=64)
def _modal(bridge: BridgeParams, crack: Optional[Crack], n_modes: int) -> bridge_fe.ModalModel:
    return bridge_fe.modal_model(bridge, crack, n_modes)


@dataclass(frozen=True)
class Axles:
    """What the solver needs per axle / contact j (front first), from any vehicle model.

    ``tyre_dofs[j]`` is the vehicle DOF index the tyre spring acts on (−1: none, the moving
    force), ``body_dofs[j]`` the body point above the axle (−1: none)."""

    offsets_m: tuple
    tyre_dofs: tuple
    body_dofs: tuple
    kT: np.ndarray
    cT: np.ndarray
    W: np.ndarray

    @property
    def n(self) -> int:
        return len(self.offsets_m)


def axles(v: Vehicle, gravity_mps2: float = GRAVITY_MPS2) -> Axles:
    def idx(t):
        return tuple(-1 if d is None else int(d) for d in t)
    return Axles(tuple(float(o) for o in v.axle_offsets_m), idx(v.tyre_dofs), idx(v.body_dofs),
                 np.array(v.tyre_stiffnesses_n_per_m, dtype=float),
                 np.array(v.tyre_dampings_n_s_per_m, dtype=float),
                 np.array(v.static_axle_loads_n(gravity_mps2), dtype=float))


@dataclass(frozen=True)
class Kinematics:
    """Contact kinematics known before integration (constant speed).

    ``t_s``, ``x_m`` (front axle) are (n,); the per-contact arrays are (c, n), row j = axle j
    at x_m + offset_j."""

    t_s: np.ndarray
    x_m: np.ndarray
    axle_x_m: np.ndarray
    contact_x_m: np.ndarray
    contact_on_bridge: np.ndarray
    h_m: np.ndarray
    hdot_mps: np.ndarray


def kinematics(sc: Scenario) -> Kinematics:
    """The contact paths of a scenario. They depend on the road, wheel, speed, track and axle
    offsets only, so crossings that differ in the bridge's damage share one (cached;
    arrays read-only)."""
    return _kinematics(sc.road, sc.wheel, sc.speed_mps, sc.fs_hz, sc.approach_m, sc.runout_m,
                       sc.bridge.length_m, sc.n_steps, tuple(float(o) for o in sc.vehicle.axle_offsets_m),
                       float(sc.road_lateral_offset_m), float(sc.road_origin_m))


@functools.lru_cache(maxsize=16)
def _kinematics(road, wheel, speed_mps, fs_hz, approach_m, runout_m, length_m, n,
                offsets=(0.0,), lateral_m=0.0, origin_m=0.0) -> Kinematics:
    t = np.arange(n) * (1.0 / fs_hz)
    x = -approach_m + speed_mps * t
    # Every axle reads the same road profile at its own position (the rear wheel runs in
    # the front wheel's track); the road is read at origin_m + x (a route's distance)
    xa = np.stack([x + o for o in offsets]) + origin_m
    lo, hi = float(xa.min()), float(xa.max())
    if wheel.model == "disk" and wheel.envelope_spacing_m is not None and not (road is None or road.is_smooth):
        # the disk envelope does not depend on speed: tabulate once per road/wheel/offset
        # (window snapped to 5 m so scenarios of different speed share it), interpolate here
        env = _envelope(road, wheel, lateral_m, 5.0 * np.floor(lo / 5.0 - 1e-3), 5.0 * np.ceil(hi / 5.0 + 1e-3))
        cs = [env.contact(xj) for xj in xa]
    else:
        reach = wheel.reach_m
        prof = generate_profile(road, lo - reach - 0.05, hi + reach + 0.05, lateral_offset_m=lateral_m)
        cs = [contact(wheel, prof, xj) for xj in xa]
    xa = xa - origin_m
    xc = np.stack([c.contact_x_m for c in cs]) - origin_m
    onb = (xc >= 0.0) & (xc <= length_m)
    kin = Kinematics(t, x, xa, xc, onb, np.stack([c.h_m for c in cs]),
                     np.stack([speed_mps * c.dh_dx for c in cs]))
    for f in dataclasses.fields(kin):
        getattr(kin, f.name).flags.writeable = False
    return kin


@functools.lru_cache(maxsize=32)  # ≈ 0.4 MB each (3 arrays on a 40 m track)
def _envelope(road, wheel, lateral_m, lo, hi):
    prof = generate_profile(road, lo - wheel.reach_m - 0.05, hi + wheel.reach_m + 0.05,
                            lateral_offset_m=lateral_m)
    return disk_envelope(wheel, prof, lo, hi)


def vehicle_blocks(v: Vehicle):
    """(Mv, Cv, Kv without tyres, kT, cT) of the vehicle DOFs (kT, cT of the front axle)."""
    return (v.mass_matrix(), v.damping_matrix_without_tyre(), v.stiffness_matrix_without_tyre(),
            float(v.tyre_stiffnesses_n_per_m[0]), float(v.tyre_dampings_n_s_per_m[0]))


def contact_rows(ax: Axles, gb: np.ndarray, nv: int) -> np.ndarray:
    """G rows g_j = [φ(x_cj); −e_tyre_j] for every step: (c, n, nb + nv)."""
    c, n, nb = gb.shape
    g = np.zeros((c, n, nb + nv))
    g[:, :, :nb] = gb
    for j, td in enumerate(ax.tyre_dofs):
        if td >= 0:
            g[j, :, nb + td] = -1.0
    return g


def _second_difference(y: np.ndarray, fs: float) -> np.ndarray:
    """Central second difference × fs²; end samples copy their neighbours."""
    out = np.empty_like(y)
    if y.size < 3:
        out[:] = 0.0
        return out
    out[1:-1] = (y[2:] - 2 * y[1:-1] + y[:-2]) * fs * fs
    out[0], out[-1] = out[1], out[-2]
    return out


def build_crossing(sc: Scenario, kin: Kinematics, gb: np.ndarray, mid_row: np.ndarray,
                   Z: np.ndarray, V: Optional[np.ndarray], A: np.ndarray, nb: int,
                   freqs_hz: np.ndarray) -> Crossing:
    """Derive the reported signals from state histories Z, V, A (n, nb + nv).

    ``gb`` (c, n, nb) maps bridge coordinates to the deflection at contact j (zero rows off
    the bridge), ``mid_row`` (nb,) to the midspan deflection.
    """
    veh = sc.vehicle
    ax = axles(veh, sc.gravity_mps2)
    rng = np.random.default_rng(sc.noise_seed)
    per = []
    for j in range(ax.n):
        w_c = _row_dots(gb[j], Z, nb)       # Σ_i gb[k, i] Z[k, i] (einsum "ki,ki->k", compiled)
        acc_c = _row_dots(gb[j], A, nb)
        cp_disp = w_c + kin.h_m[j]
        td, bd = ax.tyre_dofs[j], ax.body_dofs[j]
        if td >= 0:
            yW = Z[:, nb + td]
            P = ax.W[j] + ax.kT[j] * (cp_disp - yW)
            if ax.cT[j] != 0.0 and V is not None:
                P = P + ax.cT[j] * (_row_dots(gb[j], V, nb) + kin.hdot_mps[j]
                                    - V[:, nb + td])
            axle = A[:, nb + td].copy()
        else:
            P = np.full(kin.t_s.size, ax.W[j])
            axle = None
        body = A[:, nb + bd].copy() if bd >= 0 else None
        # independent noise per measured signal, drawn in a fixed order from one seed
        body_meas = add_noise(body, sc.noise_ratio, rng) if body is not None else None
        axle_meas = add_noise(axle, sc.noise_ratio, rng) if axle is not None else None
        per.append(dict(w_c=w_c, acc_c=acc_c, cp_disp=cp_disp, P=P, axle=axle, body=body,
                        body_meas=body_meas, axle_meas=axle_meas))
    L = sc.bridge.length_m
    f = per[0]
    rear = {}
    if ax.n > 1:
        r = per[-1]
        xr = kin.axle_x_m[-1]
        rear = dict(
            wheelbase_m=sc.wheelbase_m, rear_x_m=xr, rear_contact_x_m=kin.contact_x_m[-1],
            rear_on_bridge=(xr >= 0.0) & (xr <= L),
            rear_body_acc_mps2=r["body"], rear_axle_acc_mps2=r["axle"],
            rear_body_acc_meas_mps2=r["body_meas"], rear_axle_acc_meas_mps2=r["axle_meas"],
            rear_cp_disp_m=r["cp_disp"], rear_cp_acc_mps2=_second_difference(r["cp_disp"], sc.fs_hz),
            rear_bridge_acc_at_contact_mps2=r["acc_c"], rear_profile_m=kin.h_m[-1],
            rear_profile_acc_mps2=_second_difference(kin.h_m[-1], sc.fs_hz),
            rear_tyre_force_n=r["P"])
    return Crossing(
        t_s=kin.t_s, x_m=kin.x_m, contact_x_m=kin.contact_x_m[0],
        on_bridge=(kin.x_m >= 0.0) & (kin.x_m <= L),
        body_acc_mps2=f["body"], axle_acc_mps2=f["axle"],
        body_acc_meas_mps2=f["body_meas"], axle_acc_meas_mps2=f["axle_meas"],
        cp_disp_m=f["cp_disp"], cp_acc_mps2=_second_difference(f["cp_disp"], sc.fs_hz),
        bridge_acc_at_contact_mps2=f["acc_c"], bridge_disp_at_contact_m=f["w_c"],
        profile_m=kin.h_m[0], profile_acc_mps2=_second_difference(kin.h_m[0], sc.fs_hz),
        tyre_force_n=f["P"], bridge_midspan_disp_m=Z[:, :nb] @ mid_row,
        frequencies_hz=np.asarray(freqs_hz), fs_hz=float(sc.fs_hz), speed_mps=float(sc.speed_mps),
        scenario=sc, vehicle_state_end=(Z[-1, nb:].copy(), V[-1, nb:].copy()), **rear)


def _consistent_acceleration(M, K0, C0, G0, B0, ax: Axles, h0, hdot0, z0, v0):
    """M⁻¹ (F0 − K z0 − C v0) with the tyre coupling (F0 = −B0 − Gᵀ(kT h0 + cT ḣ0))."""
    F0 = -B0 - G0.T @ (ax.kT * h0 + ax.cT * np.asarray(hdot0))
    r = F0 - K0 @ z0 - G0.T @ (ax.kT * (G0 @ z0)) - C0 @ v0 - G0.T @ (ax.cT * (G0 @ v0))
    return np.linalg.solve(M, r)


def initial_state(M, K0, C0, G0, B0, ax: Axles, h0, hdot0, nb, nv, vehicle_state=None):
    """Vehicle at rest in static equilibrium on rigid ground at road levels h0 (per contact),
    or in ``vehicle_state`` (y, ẏ) with the bridge at rest; consistent acceleration. ``G0``
    (c, m) contact rows, ``B0`` (m,) the static load vector Σ_j W_j [φ(x_cj); 0]."""
    m = nb + nv
    z0 = np.zeros(m)
    v0 = np.zeros(m)
    h0 = np.asarray(h0, dtype=float)
    if vehicle_state is not None:
        z0[nb:], v0[nb:] = vehicle_state
    elif np.all(h0 == h0[0]):
        z0[nb:] = h0[0]  # a rigid translation: suspensions unstretched, tyres at static load
    else:
        # (Kv + Σ kT e eᵀ) y = Σ kT h e: the body pitches to meet both road levels
        Kv = K0[nb:, nb:].copy()
        rhs = np.zeros(nv)
        for j, td in enumerate(ax.tyre_dofs):
            if td >= 0:
                Kv[td, td] += ax.kT[j]
                rhs[td] += ax.kT[j] * h0[j]
        z0[nb:] = np.linalg.solve(Kv, rhs)
    return z0, v0, _consistent_acceleration(M, K0, C0, G0, B0, ax, h0, hdot0, z0, v0)


# ---------------------------------------------------------------------------
# Fast modal solver
# ---------------------------------------------------------------------------

class _Prepared:
    """Per-crossing constant matrices and precomputed contact rows (modal coordinates)."""

    def __init__(self, sc: Scenario):
        self.sc = sc
        mm = _modal(sc.bridge, sc.crack, sc.n_modes)
        self.modal = mm
        nb = sc.n_modes
        veh = sc.vehicle
        nv = veh.n_dof
        self.nb, self.nv, self.m = nb, nv, nb + nv
        ax = axles(veh, sc.gravity_mps2)
        self.ax = ax
        self.nc = ax.n
        Mv, Cv, Kv = veh.mass_matrix(), veh.damping_matrix_without_tyre(), veh.stiffness_matrix_without_tyre()
        m = self.m
        M = np.zeros((m, m)); C0 = np.zeros((m, m)); K0 = np.zeros((m, m))
        M[:nb, :nb] = np.eye(nb)
        C0[:nb, :nb] = np.diag(2 * mm.damping_ratios * mm.omega_rad_s)
        K0[:nb, :nb] = np.diag(mm.omega_rad_s ** 2)
        M[nb:, nb:], C0[nb:, nb:], K0[nb:, nb:] = Mv, Cv, Kv
        dt = sc.dt_s
        self.c0, self.c1, self.c2 = 4 / dt**2, 4 / dt, 2 / dt
        Khat0 = K0 + self.c2 * C0 + self.c0 * M
        Ainv = np.linalg.inv(Khat0)
        self.Ainv = Ainv
        self.P = np.hstack([Ainv @ (self.c0 * M + self.c2 * C0), Ainv @ (self.c1 * M + C0), Ainv @ M])
        kin = kinematics(sc)
        self.kin = kin
        # φ(x_c) per step: Hermite cubics of the contact's element × the mode shapes at its
        # four DOFs (bridge_fe.modal_rows, compiled: no (n, 4, nb) gather), 0 off the bridge
        gb = np.empty((kin.contact_x_m.shape[0], kin.t_s.size, nb))
        _contact_modal_rows(kin.contact_x_m, kin.contact_on_bridge, float(sc.bridge.length_m),
                            int(sc.bridge.n_elements), np.ascontiguousarray(mm.shapes_full), gb)
        self.gb = gb                                         # (c, n, nb)
        self.mid_row = bridge_fe.modal_rows(sc.bridge, mm.shapes_full, [0.5 * sc.bridge.length_m])[0]
        self.n = kin.t_s.size
        self.M, self.K0, self.C0 = M, K0, C0
        G0 = contact_rows(ax, gb[:, :1], nv)[:, 0]
        B0 = np.concatenate([ax.W @ gb[:, 0], np.zeros(nv)])
        # other traffic: its modal load per step (traffic.py); none: an empty array, and the
        # kernel's no-traffic path is the one it always was
        self.fext = np.zeros((0, nb))
        if sc.traffic:
            self.fext = modal_forces(sc.traffic, kin.t_s, float(sc.bridge.length_m), int(sc.bridge.n_elements),
                                     mm.shapes_full, sc.road, sc.gravity_mps2)
            B0 = B0 - np.concatenate([self.fext[0], np.zeros(nv)])
        self.z0, self.v0, self.a0 = initial_state(M, K0, C0, G0, B0, ax, kin.h_m[:, 0],
                                                  kin.hdot_mps[:, 0], nb, nv,
                                                  sc.initial_vehicle_state)
        if sc.traffic:
            # a vehicle already on the span at t = 0: the deck starts in its static deflection
            self.z0[:nb] += self.fext[0] / mm.omega_rad_s ** 2
            self.a0 = _consistent_acceleration(M, K0, C0, G0, B0, ax, kin.h_m[:, 0], kin.hdot_mps[:, 0],
                                               self.z0, self.v0)


def simulate(scenario: Scenario) -> Crossing:
    """Simulate one crossing (fast modal solver)."""
    return simulate_batch([scenario])[0]


def simulate_batch(scenarios: Sequence[Scenario]) -> List[Crossing]:
    """Simulate many crossings (each integrated by the compiled kernel ``_integrate``; the
    crossings are independent, and a compiled loop per crossing beats a numpy loop
    vectorised over crossings: bench/bench_sim.py)."""
    out: List[Crossing] = []
    for sc in scenarios:
        p = _Prepared(sc)
        m = p.m
        X = np.empty((p.n, 3 * m))
        _integrate(_csr(p.P), _csr(p.Ainv[:, :p.nb]), p.Ainv, p.gb, np.array(p.kin.h_m), np.array(p.kin.hdot_mps), p.ax.W, p.ax.kT,
                   p.ax.cT, np.array(p.ax.tyre_dofs, dtype=np.int64), p.c0, p.c1, p.c2,
                   np.concatenate([p.z0, p.v0, p.a0]), X, p.fext)
        Z, V, A = X[:, :m], X[:, m:2 * m], X[:, 2 * m:]
        out.append(build_crossing(sc, p.kin, p.gb, p.mid_row, Z, V, A, p.nb, p.modal.frequencies_hz))
    return out


def _csr(A: np.ndarray):
    """(indptr, indices, values) of the exact non-zeros of A, row by row in column order.
    M, C0, K0 are block diagonal (diagonal modal block, vehicle block), so K̂0⁻¹ and P are
    mostly zeros; the kernel walks only these entries, in the dense loop's order, so the sums
    are the same bit for bit (a skipped term is an exact 0·x)."""
    rows, cols = np.nonzero(A)
    ptr = np.zeros(A.shape[0] + 1, dtype=np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), np.ascontiguousarray(A[rows, cols])


@numba.njit(cache=True)
def _integrate(Pcsr, Abcsr, Ainv, gb, h, hdot, W, kT, cT, tyre, c0, c1, c2, x0, X, fext):  # pragma: no cover
    """Newmark (γ = ½, β = ¼) with the rank-c Woodbury solve, one crossing, in place in X.

    Per step k (x = [z; v; a] of the previous step, g_j, u_j = K̂0⁻¹ g_j of this step):
        y  = P x + K̂0⁻¹ F_k + Σ_j u_j cT_j g_jᵀ(2z/Δt + v)     (the tyre dashpot's RHS part)
        z⁺ = y − U s,   (I + A GᵀU) s = A Gᵀ y,   A = diag(kT_j + 2cT_j/Δt)   (Woodbury)
        v⁺ = 2Δz/Δt − v,   a⁺ = 4Δz/Δt² − 4v/Δt − a
    with K̂0⁻¹ F_k = −Σ_j (W_j K̂0⁻¹[gb_j; 0] + u_j (kT_j h_j + cT_j ḣ_j)). For c = 1 this is
    Sherman–Morrison, s = α gᵀy / (1 + α gᵀu). gb (c, n, nb), h, hdot (c, n), X (n, 3m);
    P and K̂0⁻¹[:, :nb] come as their non-zeros (``_csr``), K̂0⁻¹ dense for the tyre columns.
    ``fext`` (n, nb): other traffic's modal load (traffic.py), adding K̂0⁻¹[:, :nb] fext_k to
    y; (0, nb) for none (the branch is skipped and the sums are the no-traffic ones).
    """
    p_ptr, p_idx, p_val = Pcsr
    a_ptr, a_idx, a_val = Abcsr
    nc, n, nb = gb.shape
    m = Ainv.shape[0]
    m3 = 3 * m
    for i in range(m3):
        X[0, i] = x0[i]
    g = np.zeros((nc, m))
    ub = np.zeros((nc, m))
    u = np.zeros((nc, m))
    y = np.zeros(m)
    cap = np.zeros((nc, nc))
    r = np.zeros(nc)
    alpha = kT + c2 * cT
    has_ext = fext.shape[0] > 0
    for k in range(1, n):
        xo = X[k - 1]
        xn = X[k]
        # contact rows and u_j = K̂0⁻¹ g_j = K̂0⁻¹[gb_j; 0] − K̂0⁻¹ e_tyre_j
        for j in range(nc):
            for i in range(nb):
                g[j, i] = gb[j, k, i]
            td = tyre[j]
            if td >= 0:
                g[j, nb + td] = -1.0
            for i in range(m):
                acc = 0.0
                for q in range(a_ptr[i], a_ptr[i + 1]):
                    acc += a_val[q] * gb[j, k, a_idx[q]]
                ub[j, i] = acc
                u[j, i] = acc - Ainv[i, nb + td] if td >= 0 else acc
        # y = P x + K̂0⁻¹ F
        for i in range(m):
            acc = 0.0
            for q in range(p_ptr[i], p_ptr[i + 1]):
                acc += p_val[q] * xo[p_idx[q]]
            for j in range(nc):
                acc -= W[j] * ub[j, i] + u[j, i] * (kT[j] * h[j, k] + cT[j] * hdot[j, k])
            y[i] = acc
        if has_ext:
            # other traffic: + K̂0⁻¹[:, :nb] fext_k, a loop of its own so that the row loop
            # above is the no-traffic kernel's, unchanged
            for i in range(m):
                acc = 0.0
                for q in range(a_ptr[i], a_ptr[i + 1]):
                    acc += a_val[q] * fext[k, a_idx[q]]
                y[i] += acc
        for j in range(nc):
            if cT[j] != 0.0:
                acc = 0.0
                for l in range(m):
                    acc += g[j, l] * (c2 * xo[l] + xo[m + l])
                acc *= cT[j]
                for i in range(m):
                    y[i] += u[j, i] * acc
        # Woodbury: capacitance (I + A GᵀU) s = A Gᵀ y
        for a_ in range(nc):
            acc = 0.0
            for l in range(m):
                acc += g[a_, l] * y[l]
            r[a_] = alpha[a_] * acc
            for b_ in range(nc):
                acc = 0.0
                for l in range(m):
                    acc += g[a_, l] * u[b_, l]
                cap[a_, b_] = alpha[a_] * acc + (1.0 if a_ == b_ else 0.0)
        _solve_small(cap, r)
        for i in range(m):
            z = y[i]
            for j in range(nc):
                z -= u[j, i] * r[j]
            dz = z - xo[i]
            xn[i] = z
            xn[m + i] = c2 * dz - xo[m + i]
            xn[2 * m + i] = c0 * dz - c1 * xo[m + i] - xo[2 * m + i]


@numba.njit(cache=True)
def _solve_small(A, b):  # pragma: no cover
    """Solve A s = b in place (b ← s) for a small matrix: Gaussian elimination with partial
    pivoting (A is overwritten). For c = 1 it is the scalar division of Sherman–Morrison."""
    n = b.size
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        if piv != c:
            for j in range(n):
                A[c, j], A[piv, j] = A[piv, j], A[c, j]
            b[c], b[piv] = b[piv], b[c]
        for i in range(c + 1, n):
            f = A[i, c] / A[c, c]
            for j in range(c, n):
                A[i, j] -= f * A[c, j]
            b[i] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, n):
            acc -= A[c, j] * b[j]
        b[c] = acc / A[c, c]


@numba.njit(cache=True)
def _contact_modal_rows(xc, onb, length_m, n_el, shapes_full, out):  # pragma: no cover
    """out[j, k, :] = φ(xc[j, k]) (0 where not onb[j, k]): bridge_fe.element_shape +
    hermite_local + modal_rows, fused; xc, onb (c, n), shapes_full (n_dof, nb), out (c, n, nb)."""
    nc, n = xc.shape
    nb = out.shape[2]
    le = length_m / n_el
    for j in range(nc):
        for k in range(n):
            if not onb[j, k]:
                for i in range(nb):
                    out[j, k, i] = 0.0
                continue
            x = min(max(xc[j, k], 0.0), length_m)
            e = min(int(x // le), n_el - 1)
            s = (x - e * le) / le
            s2 = s * s
            s3 = s2 * s
            n0 = 1 - 3 * s2 + 2 * s3
            n1 = le * (s - 2 * s2 + s3)
            n2 = 3 * s2 - 2 * s3
            n3 = le * (-s2 + s3)
            d = 2 * e
            for i in range(nb):
                out[j, k, i] = (n0 * shapes_full[d, i] + n1 * shapes_full[d + 1, i]
                                + n2 * shapes_full[d + 2, i] + n3 * shapes_full[d + 3, i])


@numba.njit(cache=True)
def _row_dots(g, X, nb):  # pragma: no cover
    """out[k] = Σ_{i < nb} g[k, i] X[k, i] for g (n, nb), X (n, ≥ nb) (any strides)."""
    n = g.shape[0]
    out = np.empty(n)
    for k in range(n):
        acc = 0.0
        for i in range(nb):
            acc += g[k, i] * X[k, i]
        out[k] = acc
    return out
