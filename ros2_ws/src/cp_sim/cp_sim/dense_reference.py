"""Plain dense reference for the VBI solver: full FE DOFs, no modal truncation, no tricks.

Each Newmark (γ = ½, β = ¼) step assembles the coupled mass, damping and stiffness of
bridge (reduced FE matrices, Rayleigh C) + vehicle + tyre coupling at the current contact
point and solves it with ``np.linalg.solve``. Slow by design; it exists so the fast modal
Sherman–Morrison solver in vbi.py has something independent to agree with.
"""
from __future__ import annotations

import numpy as np

from cp_sim import bridge_fe
from cp_sim.vbi import (Crossing, Scenario, build_crossing, initial_state, kinematics,
                        vehicle_blocks, _modal)


def simulate_dense(sc: Scenario) -> Crossing:
    """Integrate the coupled FE + vehicle equations on all free bridge DOFs."""
    Mb, Kb, free = bridge_fe.reduced_matrices(sc.bridge, sc.crack)
    Cb = bridge_fe.rayleigh_damping_matrix(sc.bridge, Mb, Kb)
    nb = free.size
    veh = sc.vehicle
    nv = veh.n_dof
    Mv, Cv, Kv, kT, cT = vehicle_blocks(veh)
    m = nb + nv
    M = np.zeros((m, m)); C0 = np.zeros((m, m)); K0 = np.zeros((m, m))
    M[:nb, :nb], C0[:nb, :nb], K0[:nb, :nb] = Mb, Cb, Kb
    M[nb:, nb:], C0[nb:, nb:], K0[nb:, nb:] = Mv, Cv, Kv
    W = veh.gross_weight_n(sc.gravity_mps2)

    kin = kinematics(sc)
    gb = bridge_fe.shape_matrix(sc.bridge, kin.contact_x_m)[:, free]
    gb[~kin.contact_on_bridge] = 0.0
    mid = bridge_fe.shape_matrix(sc.bridge, [0.5 * sc.bridge.length_m])[0, free]

    def g_of(k):
        g = np.zeros(m)
        g[:nb] = gb[k]
        if nv:
            g[-1] = -1.0  # gᵀz = w(x_c) − yW
        return g

    n = kin.t_s.size
    Z = np.zeros((n, m)); V = np.zeros((n, m)); A = np.zeros((n, m))
    b0 = np.concatenate([gb[0], np.zeros(nv)])
    Z[0], V[0], A[0] = initial_state(M, K0, C0, g_of(0), b0, W, kT, cT,
                                     kin.h_m[0], kin.hdot_mps[0], nb, nv)
    dt = sc.dt_s
    c0, c1, c2 = 4 / dt**2, 4 / dt, 2 / dt
    for k in range(n - 1):
        g = g_of(k + 1)
        K = K0 + kT * np.outer(g, g)
        C = C0 + cT * np.outer(g, g)
        F = np.zeros(m)
        F[:nb] = -W * gb[k + 1]
        F -= g * (kT * kin.h_m[k + 1] + cT * kin.hdot_mps[k + 1])
        Khat = K + c2 * C + c0 * M
        rhs = F + M @ (c0 * Z[k] + c1 * V[k] + A[k]) + C @ (c2 * Z[k] + V[k])
        Z[k + 1] = np.linalg.solve(Khat, rhs)
        dz = Z[k + 1] - Z[k]
        A[k + 1] = c0 * dz - c1 * V[k] - A[k]
        V[k + 1] = c2 * dz - V[k]
    freqs = _modal(sc.bridge, sc.crack, sc.n_modes).frequencies_hz
    return build_crossing(sc, kin, gb, mid, Z, V, A, nb, freqs)
