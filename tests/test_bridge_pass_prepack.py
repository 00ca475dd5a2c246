"""bridge_pass's pre-packed CDR bytes (numpy, a chunk at a time) equal the cp_msgs_py
writers' bytes message by message, for every stream kind, across chunk boundaries."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
from cp_msgs_py import imu, navsat, position, topics  # noqa: E402
from cp_sim.bridge_pass import node  # noqa: E402


def _kinds(n, rng):
    s = (10**9 * 1_700_000_000 + np.arange(n) * 500_000 + rng.integers(0, 1000, n)).tolist()
    z = rng.normal(size=n).tolist()
    fx, fy, fz = (rng.normal(size=n).tolist() for _ in range(3))
    w = imu.ImuCdrWriter(topics.BODY_IMU_FRAME_ID, 1e-4)
    p = position.PositionCdrWriter("bridge_a")
    f = navsat.FixCdrWriter(topics.FIX_FRAME_ID, 2.0)
    lat, lon = (48 + 1e-3 * rng.random(n)).tolist(), (11 + 1e-3 * rng.random(n)).tolist()
    return {
        "z": (lambda j: w.pack(s[j], z[j]), s, [np.asarray(z) + topics.STANDARD_GRAVITY]),
        "xyz": (lambda j: w.pack_vector(s[j], fx[j], fy[j], fz[j]), s, [fx, fy, fz]),
        "position": (lambda j: p.pack(s[j], z[j]), s, [z]),
        "fix": (lambda j: f.pack(s[j], lat[j], lon[j]), s, [lat, lon]),
    }


@pytest.mark.parametrize("kind", ["z", "xyz", "position", "fix"])
def test_prepacked_bytes_equal_the_writers(kind):
    n = 2 * node.PACK_CHUNK + 17
    packer, s, cols = _kinds(n, np.random.default_rng(3))[kind]
    pp = node.PrePacked(kind, packer, s, cols)
    j = 0
    while j < n:
        base, chunk = pp.chunk_at(j)
        for q, b in enumerate(chunk):
            assert b == packer(base + q), (kind, base + q)
        j = base + len(chunk)
    assert pp.cols is not None, "fell back to per-message packing: layout offsets are stale"


def test_prepacked_falls_back_to_the_writer_on_a_layout_it_does_not_know():
    n = 50
    packer, s, cols = _kinds(n, np.random.default_rng(4))["z"]
    pp = node.PrePacked("z", packer, s, [np.zeros(n)])   # wrong values: checks catch it
    base, chunk = pp.chunk_at(0)
    assert pp.cols is None and chunk == [packer(j) for j in range(n)]
