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
a few small matvecs (``simulate_batch`` runs many crossings in one vectorised loop).

Several axles (vehicle.HalfCar: two contacts, the rear axle at x − wheelbase in the front
wheel's track) add one such term per contact j: K̂_k = K̂0 + G_k A G_kᵀ with
G_k = [g_1 … g_c] (m × c), A = diag(α_j), load −Σ_j W_j [φ(x_cj); 0] − Σ_j g_j kT_j h_j.
Woodbury replaces Sherman–Morrison: with U = K̂0⁻¹ G,

    K̂_k⁻¹ r = K̂0⁻¹ r − U S (Gᵀ K̂0⁻¹ r),   S = (I + A GᵀU)⁻¹ A   (c × c "capacitance"),

which for c = 1 is the scalar s = α / (1 + α gᵀu) of the single-axle solver.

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

import numpy as np

from cp_sim import bridge_fe
from cp_sim.bridge_fe import BridgeParams
from cp_sim.damage import Crack
from cp_sim.noise import add_noise
from cp_sim.road import RoadParams, generate_profile
from cp_sim.vehicle import HalfCar, MovingForce, QuarterCar, SprungMass
from cp_sim.wheel import Wheel, contact

Vehicle = Union[QuarterCar, SprungMass, MovingForce, HalfCar]
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class Scenario:
    """One crossing at constant speed. ``road=None`` is a perfectly smooth road.

    Defaults: the paper's 2 m/s passage of the Table 2 quarter car over the Table 1 bridge
    on a class-A road (Gd(n0) = 32e-6 m³, seed 0) with the 0.8 m rigid disk, fs = 2 kHz,
    10 m approach and 5 m run-out on rigid ground, 10 bridge modes, no noise.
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
                       float(sc.road_lateral_offset_m))


@functools.lru_cache(maxsize=16)
def _kinematics(road, wheel, speed_mps, fs_hz, approach_m, runout_m, length_m, n,
                offsets=(0.0,), lateral_m=0.0) -> Kinematics:
    t = np.arange(n) * (1.0 / fs_hz)
    x = -approach_m + speed_mps * t
    reach = wheel.reach_m
    prof = generate_profile(road, x[0] + min(offsets) - reach - 0.05, x[-1] + reach + 0.05,
                            lateral_offset_m=lateral_m)
    # Every axle reads the same road profile at its own position (the rear wheel runs in
    # the front wheel's track).
    xa = np.stack([x + o for o in offsets])
    cs = [contact(wheel, prof, xj) for xj in xa]
    xc = np.stack([c.contact_x_m for c in cs])
    onb = (xc >= 0.0) & (xc <= length_m)
    kin = Kinematics(t, x, xa, xc, onb, np.stack([c.h_m for c in cs]),
                     np.stack([speed_mps * c.dh_dx for c in cs]))
    for f in dataclasses.fields(kin):
        getattr(kin, f.name).flags.writeable = False
    return kin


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
        w_c = np.einsum("ki,ki->k", gb[j], Z[:, :nb])
        acc_c = np.einsum("ki,ki->k", gb[j], A[:, :nb])
        cp_disp = w_c + kin.h_m[j]
        td, bd = ax.tyre_dofs[j], ax.body_dofs[j]
        if td >= 0:
            yW = Z[:, nb + td]
            P = ax.W[j] + ax.kT[j] * (cp_disp - yW)
            if ax.cT[j] != 0.0 and V is not None:
                P = P + ax.cT[j] * (np.einsum("ki,ki->k", gb[j], V[:, :nb]) + kin.hdot_mps[j]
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
        scenario=sc, **rear)


def initial_state(M, K0, C0, G0, B0, ax: Axles, h0, hdot0, nb, nv):
    """Vehicle at rest in static equilibrium on rigid ground at road levels h0 (per contact);
    consistent acceleration. ``G0`` (c, m) contact rows, ``B0`` (m,) the static load vector
    Σ_j W_j [φ(x_cj); 0]."""
    m = nb + nv
    z0 = np.zeros(m)
    h0 = np.asarray(h0, dtype=float)
    if np.all(h0 == h0[0]):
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
    v0 = np.zeros(m)
    F0 = -B0 - G0.T @ (ax.kT * h0 + ax.cT * np.asarray(hdot0))
    r = F0 - K0 @ z0 - G0.T @ (ax.kT * (G0 @ z0)) - C0 @ v0 - G0.T @ (ax.cT * (G0 @ v0))
    a0 = np.linalg.solve(M, r)
    return z0, v0, a0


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
        self.kT, self.cT = float(ax.kT[0]), float(ax.cT[0])
        self.alpha = ax.kT + self.c2 * ax.cT                 # (c,)
        self.W = float(ax.W[0])
        kin = kinematics(sc)
        self.kin = kin
        gb = np.stack([bridge_fe.modal_rows(sc.bridge, mm.shapes_full, xc) for xc in kin.contact_x_m])
        gb[~kin.contact_on_bridge] = 0.0
        self.gb = gb                                         # (c, n, nb)
        self.mid_row = bridge_fe.modal_rows(sc.bridge, mm.shapes_full, [0.5 * sc.bridge.length_m])[0]
        self.n = kin.t_s.size
        self.M, self.K0, self.C0 = M, K0, C0
        G0 = contact_rows(ax, gb[:, :1], nv)[:, 0]
        B0 = np.concatenate([ax.W @ gb[:, 0], np.zeros(nv)])
        self.z0, self.v0, self.a0 = initial_state(M, K0, C0, G0, B0, ax, kin.h_m[:, 0],
                                                  kin.hdot_mps[:, 0], nb, nv)

    def g_rows(self, k0, k1):
        """Rows g_k of the single (first) contact for steps k0..k1-1."""
        return contact_rows(self.ax, self.gb[:1, k0:k1], self.nv)[0]

    def chunk(self, k0, k1):
        """Per-step vectors of the folded update for steps k0..k1-1 (zero-padded past the end),
        single contact (used by the tyre-dashpot path).

        With y = P x + f_k (x = [z; v; a]), Sherman–Morrison z⁺ = y − s_k u_k (g_kᵀ y) and the
        Newmark updates x⁺ = E z⁺ + D x, E = [I; 2/Δt I; 4/Δt² I], the whole step is

            x⁺ = Q x + e_k − w_k (p_kᵀ x),   Q = E P + D,  p_k = Pᵀ g_k,  w_k = s_k E u_k,
            e_k = E f_k − w_k (g_kᵀ f_k)

        (cT = 0; with c contacts w_k, p_k become 3m × c and s_k the c × c matrix S_k, see
        ``_GroupConstants.chunk``). Returns (g, u, s, f, p, w, e) with leading axis = step.
        """
        k1c = min(k1, self.n)
        nk = k1 - k0
        g = np.zeros((nk, self.m))
        F = np.zeros((nk, self.m))
        if k1c > k0:
            gg = self.g_rows(k0, k1c)
            g[:k1c - k0] = gg
            kin = self.kin
            F[:k1c - k0, :self.nb] = -self.W * self.gb[0, k0:k1c]
            F[:k1c - k0] -= gg * (self.kT * kin.h_m[0, k0:k1c] + self.cT * kin.hdot_mps[0, k0:k1c])[:, None]
        u = g @ self.Ainv.T
        s = self.alpha[0] / (1.0 + self.alpha[0] * np.einsum("ki,ki->k", g, u))
        f = F @ self.Ainv.T
        p = g @ self.P                                   # rows = (Pᵀ g_k)ᵀ
        w = s[:, None] * self._E(u)
        e = self._E(f) - w * np.einsum("ki,ki->k", g, f)[:, None]
        return g, u, s, f, p, w, e

    def _E(self, z):
        return np.concatenate([z, self.c2 * z, self.c0 * z], axis=1)

    @property
    def Q(self):
        m = self.m
        I = np.eye(m)
        E = np.vstack([I, self.c2 * I, self.c0 * I])
        D = np.zeros((3 * m, 3 * m))
        D[m:2 * m, :m] = -self.c2 * I
        D[m:2 * m, m:2 * m] = -I
        D[2 * m:, :m] = -self.c0 * I
        D[2 * m:, m:2 * m] = -self.c1 * I
        D[2 * m:, 2 * m:] = -I
        return E @ self.P + D


def simulate(scenario: Scenario) -> Crossing:
    """Simulate one crossing (fast modal solver)."""
    return simulate_batch([scenario])[0]


def simulate_batch(scenarios: Sequence[Scenario], chunk_steps: int = 4096) -> List[Crossing]:
    """Simulate many crossings together, one vectorised Newmark loop per group of equal
    state size and contact layout. Crossings of different length share the loop: they are
    sorted by step count and the loop advances only the still-running prefix."""
    scenarios = list(scenarios)
    out: List[Optional[Crossing]] = [None] * len(scenarios)
    preps = [_Prepared(sc) for sc in scenarios]
    groups: dict = {}
    for i, p in enumerate(preps):
        groups.setdefault((p.nb, p.nv, p.ax.tyre_dofs), []).append(i)
    for idx in groups.values():
        idx = sorted(idx, key=lambda i: -preps[i].n)
        res = _run_group([preps[i] for i in idx], chunk_steps)
        for i, r in zip(idx, res):
            out[i] = r
    return out


class _GroupConstants:
    """Per-crossing constants stacked over a group (same bridge-mode count, vehicle DOFs and
    tyre DOFs), so the per-step vectors of the folded update are built for all at once."""

    def __init__(self, preps: List[_Prepared]):
        nb, nv, m, nc = preps[0].nb, preps[0].nv, preps[0].m, preps[0].nc
        self.nb, self.nv, self.m, self.nc = nb, nv, m, nc
        self.tyre_dofs = preps[0].ax.tyre_dofs
        B = len(preps)
        P = np.stack([p.P for p in preps])                    # (B, m, 3m)
        Ainv = np.stack([p.Ainv for p in preps])              # (B, m, m)
        self.Pg = np.ascontiguousarray(P[:, :nb, :])          # p_j = gb_jᵀ P_b − P_tyre_j
        self.AbT = np.ascontiguousarray(Ainv[:, :, :nb].transpose(0, 2, 1))
        self.pc = np.zeros((B, nc, 3 * m))
        self.uc = np.zeros((B, nc, m))
        for j, td in enumerate(self.tyre_dofs):
            if td >= 0:
                self.pc[:, j] = -P[:, nb + td, :]
                self.uc[:, j] = -Ainv[:, :, nb + td]
        self.alpha = np.stack([p.alpha for p in preps])      # (B, c)
        self.W = np.stack([p.ax.W for p in preps])            # (B, c)
        self.kT = np.stack([p.ax.kT for p in preps])          # (B, c)
        self.c0 = np.array([p.c0 for p in preps])
        self.c2 = np.array([p.c2 for p in preps])
        self.Q = np.stack([p.Q for p in preps])               # (B, 3m, 3m)

    def chunk(self, preps, k0, k1):
        """(p, w, e): p, w (k1−k0, na, c, 3m), e (k1−k0, na, 3m), for the first na crossings;
        steps past a crossing's end keep the vehicle on flat ground (results discarded).

        Rank-c fold (Woodbury): U = K̂0⁻¹ G, S = (I + A GᵀU)⁻¹ A, f = K̂0⁻¹ F,
            x⁺ = Q x + e − W (pᵀ x),  p = Pᵀ G,  W = E U S,  e = E f − W (Gᵀ f).
        """
        na, nk, nb, nv, m, nc = len(preps), k1 - k0, self.nb, self.nv, self.m, self.nc
        GB = np.zeros((na, nc, nk, nb))
        H = np.zeros((na, nc, nk))
        for i, pr in enumerate(preps):
            e = min(k1, pr.n)
            GB[i, :, :e - k0] = pr.gb[:, k0:e]
            H[i, :, :e - k0] = pr.kin.h_m[:, k0:e]
        H *= self.kT[:na, :, None]
        ub = np.matmul(GB, self.AbT[:na, None])               # K̂0⁻¹ [gb_j; 0]  (na, c, nk, m)
        u = ub + self.uc[:na, :, None, :]                     # K̂0⁻¹ g_j
        f = -np.einsum("bc,bckm->bkm", self.W[:na], ub) - np.einsum("bckm,bck->bkm", u, H)

        def gdot(j, v):  # g_jᵀ v with g_j = [gb_j; −e_tyre_j], v (..., nk, m)
            r = np.einsum("bki,b...ki->b...k", GB[:, j], v[..., :nb])
            td = self.tyre_dofs[j]
            return r - v[..., nb + td] if td >= 0 else r

        a = self.alpha[:na]                                   # (na, c)
        gf = np.stack([gdot(j, f) for j in range(nc)], axis=-1)            # (na, nk, c)
        c2 = self.c2[:na, None, None, None]
        c0 = self.c0[:na, None, None, None]
        Eu = np.concatenate([u, c2 * u, c0 * u], axis=3)      # (na, c, nk, 3m)
        if nc == 1:
            s = a[:, :, None] / (1.0 + a[:, :, None] * gdot(0, u))        # (na, 1, nk)
            w = Eu * s[:, :, :, None]                         # (na, 1, nk, 3m)
        else:
            Gu = np.stack([gdot(i, u) for i in range(nc)], axis=1)        # (na, i, j, nk) = g_iᵀu_j
            Gu = Gu.transpose(0, 3, 1, 2)                     # (na, nk, i, j)
            Cap = np.eye(nc) + a[:, None, :, None] * Gu       # I + A GᵀU
            S = np.linalg.solve(Cap, np.broadcast_to(a[:, None, :, None] * np.eye(nc), Cap.shape))
            w = np.einsum("bikx,bkij->bjkx", Eu, S)           # W_j = Σ_i E u_i S_ij
        f3 = np.concatenate([f, self.c2[:na, None, None] * f, self.c0[:na, None, None] * f], axis=2)
        e = f3 - np.einsum("bjkx,bkj->bkx", w, gf)
        p = np.matmul(GB, self.Pg[:na, None]) + self.pc[:na, :, None, :]  # (na, c, nk, 3m)
        return (np.ascontiguousarray(p.transpose(2, 0, 1, 3)), np.ascontiguousarray(w.transpose(2, 0, 1, 3)),
                np.ascontiguousarray(e.transpose(1, 0, 2)))


def _run_group(preps: List[_Prepared], chunk_steps: int) -> List[Crossing]:
    m = preps[0].m
    lengths = np.array([p.n for p in preps])
    any_ct = any(np.any(p.ax.cT != 0) for p in preps)
    if any_ct and preps[0].nc != 1:
        raise ValueError("tyre damping: supported for single-axle vehicles only")
    X = np.stack([np.concatenate([p.z0, p.v0, p.a0]) for p in preps])  # (B, 3m)
    hist = [np.empty((p.n, 3 * m)) for p in preps]
    for i, p in enumerate(preps):
        hist[i][0] = X[i]
    if any_ct:
        P = np.stack([p.P for p in preps])
        consts = [np.array([getattr(p, c) for p in preps])[:, None] for c in ("c0", "c1", "c2", "cT")]
    else:
        gc = _GroupConstants(preps)
        chunk_steps = min(chunk_steps, max(64, 32768 // len(preps)))  # keep chunks cache-sized
    n_max = int(lengths.max())
    k0 = 1
    while k0 < n_max:
        k1 = min(k0 + chunk_steps, n_max)
        na = int(np.sum(lengths > k0))
        buf = np.empty((k1 - k0, na, 3 * m))
        if any_ct:
            parts = [preps[i].chunk(k0, k1) for i in range(na)]

            def stacked(j):
                return np.ascontiguousarray(np.stack([q[j] for q in parts], axis=1))

            _loop_damped_tyre(P[:na], *(c[:na] for c in consts), stacked(0), stacked(1),
                              stacked(2), stacked(3), X[:na], buf, m)
        else:
            p, w, e = gc.chunk(preps[:na], k0, k1)
            if na == 1:
                _loop_single(gc.Q[0], p[:, 0], w[:, 0], e[:, 0], X[0], buf[:, 0])
            else:
                _loop_batch(gc.Q[:na], p, w, e, X[:na], buf)
        X[:na] = buf[-1]
        for i in range(na):
            e_ = min(k1, preps[i].n)
            hist[i][k0:e_] = buf[:e_ - k0, i]
        k0 = k1
    res = []
    for p, H in zip(preps, hist):
        Z, V, A = H[:, :m], H[:, m:2 * m], H[:, 2 * m:]
        res.append(build_crossing(p.sc, p.kin, p.gb, p.mid_row, Z, V, A, p.nb,
                                  p.modal.frequencies_hz))
    return res


def _loop_single(Q, p, w, e, x, buf):
    """One crossing: x⁺ = Q x + e_k − W_k (p_kᵀ x) (p_k, W_k: c × 3m); numpy calls per step."""
    for j in range(p.shape[0]):
        x = Q @ x + e[j] - (p[j] @ x) @ w[j]
        buf[j] = x


def _loop_batch(Q, p, w, e, X, buf):
    """Many crossings (B, ·): batched matvec per step, same folded update."""
    x = X[:, :, None].copy()
    for j in range(p.shape[0]):
        px = np.matmul(p[j], x)                             # (B, c, 1)
        x = np.matmul(Q, x) + e[j][:, :, None] - np.matmul(w[j].transpose(0, 2, 1), px)
        buf[j] = x[:, :, 0]


def _loop_damped_tyre(P, c0, c1, c2, cT, G, U, S, Fh, X, buf, m):
    """Tyre dashpot (cT ≠ 0, sprung mass only): unfolded update, as in the module docstring."""
    x = X.copy()
    for j in range(G.shape[0]):
        y = np.matmul(P, x[:, :, None])[:, :, 0] + Fh[j]
        # RHS part of the time-varying tyre dashpot: cT g gᵀ (2z/Δt + v), through K̂0⁻¹.
        y += cT * U[j] * np.einsum("bi,bi->b", G[j], c2 * x[:, :m] + x[:, m:2 * m])[:, None]
        y -= (S[j] * np.einsum("bi,bi->b", G[j], y))[:, None] * U[j]   # Sherman–Morrison
        dz = y - x[:, :m]
        xn = buf[j]
        xn[:, :m] = y
        xn[:, m:2 * m] = c2 * dz - x[:, m:2 * m]             # v = 2Δz/Δt − v
        xn[:, 2 * m:] = c0 * dz - c1 * x[:, m:2 * m] - x[:, 2 * m:]   # a = 4Δz/Δt² − 4v/Δt − a
        x = xn
