"""Plain dense reference for the VBI solver: full FE DOFs, no modal truncation, no tricks.

Each Newmark (γ = ½, β = ¼) step assembles the coupled mass, damping and stiffness of
bridge (reduced FE matrices, Rayleigh C) + vehicle + tyre coupling at the current contact
point(s) — one term kT_j g_j g_jᵀ per axle — and solves it with ``np.linalg.solve``. Slow by
design; it exists so the fast modal Sherman–Morrison / Woodbury solver in vbi.py has
something independent to agree with.
"""
from __future__ import annotations

import numpy as np

from cp_sim.model import bridge_fe
from cp_sim.model.vbi import (Crossing, Scenario, axles, build_crossing, contact_rows, initial_state,
                        kinematics, _modal)


def simulate_dense(sc: Scenario) -> Crossing:
    """Integrate the coupled FE + vehicle equations on all free bridge DOFs."""
    if sc.traffic:
        raise NotImplementedError("simulate_dense: other traffic (Scenario.traffic) is the modal solver's only")
    Mb, Kb, free = bridge_fe.reduced_matrices(sc.bridge, sc.crack)
    Cb = bridge_fe.rayleigh_damping_matrix(sc.bridge, Mb, Kb)
    nb = free.size
    veh = sc.vehicle
    nv = veh.n_dof
    ax = axles(veh, sc.gravity_mps2)
    m = nb + nv
    M = np.zeros((m, m)); C0 = np.zeros((m, m)); K0 = np.zeros((m, m))
    M[:nb, :nb], C0[:nb, :nb], K0[:nb, :nb] = Mb, Cb, Kb
    M[nb:, nb:] = veh.mass_matrix()
    C0[nb:, nb:] = veh.damping_matrix_without_tyre()
    K0[nb:, nb:] = veh.stiffness_matrix_without_tyre()

    kin = kinematics(sc)
    gb = np.stack([bridge_fe.shape_matrix(sc.bridge, xc)[:, free] for xc in kin.contact_x_m])
    gb[~kin.contact_on_bridge] = 0.0                 # (c, n, nb)
    mid = bridge_fe.shape_matrix(sc.bridge, [0.5 * sc.bridge.length_m])[0, free]
    G = contact_rows(ax, gb, nv)                     # (c, n, m); gᵀz = w(x_cj) − yW_j

    n = kin.t_s.size
    Z = np.zeros((n, m)); V = np.zeros((n, m)); A = np.zeros((n, m))
    B0 = np.concatenate([ax.W @ gb[:, 0], np.zeros(nv)])
    Z[0], V[0], A[0] = initial_state(M, K0, C0, G[:, 0], B0, ax, kin.h_m[:, 0], kin.hdot_mps[:, 0],
                                     nb, nv)
    dt = sc.dt_s
    c0, c1, c2 = 4 / dt**2, 4 / dt, 2 / dt
    for k in range(n - 1):
        K = K0.copy()
        C = C0.copy()
        F = np.zeros(m)
        for j in range(ax.n):
            g = G[j, k + 1]
            K += ax.kT[j] * np.outer(g, g)
            C += ax.cT[j] * np.outer(g, g)
            F[:nb] -= ax.W[j] * gb[j, k + 1]
            F -= g * (ax.kT[j] * kin.h_m[j, k + 1] + ax.cT[j] * kin.hdot_mps[j, k + 1])
        Khat = K + c2 * C + c0 * M
        rhs = F + M @ (c0 * Z[k] + c1 * V[k] + A[k]) + C @ (c2 * Z[k] + V[k])
        Z[k + 1] = np.linalg.solve(Khat, rhs)
        dz = Z[k + 1] - Z[k]
        A[k + 1] = c0 * dz - c1 * V[k] - A[k]
        V[k + 1] = c2 * dz - V[k]
    freqs = _modal(sc.bridge, sc.crack, sc.n_modes).frequencies_hz
    return build_crossing(sc, kin, gb, mid, Z, V, A, nb, freqs)
