"""The compiled fast paths give the numpy paths' numbers bit for bit (same operations in the
same order): the disk envelope's interpolation, and the kernel's sparse walk of P."""
import dataclasses

import numpy as np

from cp_sim.model import vbi

from cp_sim.model import wheel
from cp_sim.model.road import RoadParams, generate_profile


def test_envelope_contact_compiled_equals_numpy():
    w = wheel.Wheel()
    prof = generate_profile(RoadParams(seed=3), -11.0, 26.0)
    env = wheel.disk_envelope(w, prof, -10.0, 25.0)
    x = np.random.default_rng(3).uniform(-10.0, 25.0, 5000)
    x[:2] = (-10.0, 25.0)                             # both ends of the table
    fast = env.contact(x)                              # >= 256 samples: compiled
    parts = [env.contact(x[i:i + 100]) for i in range(0, x.size, 100)]   # numpy
    for f in dataclasses.fields(fast):
        ref = np.concatenate([getattr(p, f.name) for p in parts])
        assert np.array_equal(getattr(fast, f.name), ref), f.name


def test_csr_walk_keeps_the_dense_row_sums():
    p = vbi._Prepared(vbi.Scenario(road=None))
    ptr, idx, val = vbi._csr(p.P)
    x = np.random.default_rng(0).normal(size=p.P.shape[1])
    for i in range(p.P.shape[0]):
        dense = 0.0
        for l in range(p.P.shape[1]):
            dense += p.P[i, l] * x[l]
        sparse = 0.0
        for q in range(ptr[i], ptr[i + 1]):
            sparse += val[q] * x[idx[q]]
        assert sparse == dense
    assert ptr[-1] < p.P.size / 4                     # block diagonal: mostly zeros skipped
