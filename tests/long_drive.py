"""A long drive as a recorder bag, fast: n crossings of the 15 m `sim_bridge`, road between.

Used by tests/test_zone_read.py (minutes) and bench/bench_long_drive.py (an hour). The vehicle
drives at ``speed_mps`` throughout; crossing k is centred in its own ``spacing_s`` segment,
whose vehicle/position x is measured from that crossing's entry (frame_id sim_bridge, as a
route of one bridge driven again and again). Body and axle IMUs at 2 kHz, position every 10th
sample. Around each crossing (``window_s`` before the entry and after the exit) the IMUs carry
the quarter car of tests/qc_ode.py driven by a 5.66 Hz bridge and weak road lines; elsewhere a
rigid road: gravity and white noise.

The bag is what the recorder writes (0.5 s zstd chunks with CRC and message index, log time
= stamp + a jittered latency), but the records of a chunk are built with numpy and the chunk
closed by this module (rosbags' per-message ``write`` and ``close_chunk`` would take minutes
for an hour at 4 kHz of messages): ``BulkChunks``.
"""
from __future__ import annotations

import struct
import zlib
from io import BytesIO

import numpy as np

from cp_estimator.bags.writer import chunk_compressor, writer_class
from cp_msgs_py import bag as cp_bag
from cp_msgs_py import imu, position, topics

T0_NS = 1_765_000_000 * 1_000_000_000
BRIDGE_M = 15.0


class BulkChunks:
    """Fixed-size CDR messages of several channels written chunk by chunk into a rosbags
    Writer's MCAP storage (time-ordered records, message index, chunk index, CRC)."""

    def __init__(self, writer, compression: str = "zstd"):
        self.writer = writer
        self.storage = writer.storage
        self.name, self.compress = chunk_compressor(compression)

    def write_chunk(self, groups):
        """groups: [(connection, log_times int64 (n,), payloads uint8 (n, size))]."""
        st = self.storage
        # records one channel after the other (readers order a chunk by log time): each
        # channel's records are one fixed-size matrix, no scatter
        logs = np.concatenate([g[1] for g in groups]).astype(np.int64)
        base = st.chunk.bio.tell()
        parts, starts, at = [], [], base
        for conn, log, pay in groups:
            n, size = pay.shape
            head = np.zeros((n, 31), np.uint8)
            head[:, 0] = 0x05
            head[:, 1:9] = np.full(n, 22 + size, '<u8').view(np.uint8).reshape(n, 8)
            head[:, 9:11] = np.full(n, conn.id, '<u2').view(np.uint8).reshape(n, 2)
            head[:, 15:23] = log.astype('<u8').view(np.uint8).reshape(n, 8)
            head[:, 23:31] = head[:, 15:23]
            parts.append(np.concatenate([head, pay], axis=1).tobytes())
            starts.append(at + np.arange(n, dtype=np.int64) * (31 + size))
            at += n * (31 + size)
        buf = b"".join(parts)
        st.chunk.bio.write(buf)
        lo, hi = int(logs.min()), int(logs.max())
        st.message_start_time = min(st.message_start_time, lo)
        st.message_end_time = max(st.message_end_time, hi)
        index = {}
        for (conn, log, pay), off in zip(groups, starts):
            n = log.size
            st.channel_stats[conn.id] = st.channel_stats.get(conn.id, 0) + n
            self.writer.counts[conn.id] += n
            index[conn.id] = (log.astype(np.int64), off)
        self._close(lo, hi, index)

    def _close(self, lo, hi, index):
        st = self.storage
        data = st.chunk.bio.getvalue()
        compressed = self.compress(data)
        comp = self.name.encode()
        body = (struct.pack("<QQQI", lo, hi, len(data), zlib.crc32(data))
                + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(compressed)))
        chunk_start = st.bio.tell()
        st.bio.write(b"\x06" + struct.pack("<Q", len(body) + len(compressed)) + body)
        st.bio.write(compressed)
        chunk_end = st.bio.tell()
        offsets = []
        for cid, (log, off) in index.items():
            offsets.append((cid, st.bio.tell()))
            pairs = np.empty((log.size, 2), "<u8")
            pairs[:, 0], pairs[:, 1] = log, off
            st.bio.write(b"\x07" + struct.pack("<QHI", 6 + pairs.nbytes, cid, pairs.nbytes)
                         + pairs.tobytes())
        rec = BytesIO()
        rec.write(struct.pack("<QQQQI", lo, hi, chunk_start, chunk_end - chunk_start, 10 * len(offsets)))
        for cid, off in offsets:
            rec.write(struct.pack("<HQ", cid, off))
        rec.write(struct.pack("<Q", st.bio.tell() - chunk_end))
        rec.write(struct.pack("<I", len(comp)) + comp)
        rec.write(struct.pack("<QQ", len(compressed), len(data)))
        st.chunks.append(rec)
        from collections import defaultdict
        from rosbags.rosbag2.storage_mcap import PendingChunk
        st.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _imu_payloads(frame_id, stamps_ns, z):
    w = imu.ImuCdrWriter(frame_id, gravity_mps2=0.0)
    template = np.frombuffer(w.pack(0, 0.0), np.uint8)
    z_at = len(template) - 72 - 8
    out = np.repeat(template[None, :], stamps_ns.size, axis=0)
    sec, nsec = np.divmod(stamps_ns, 1_000_000_000)
    out[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    out[:, z_at:z_at + 8] = z.astype("<f8").view(np.uint8).reshape(-1, 8)
    return out


def _position_payloads(stamps_ns, x):
    template = np.frombuffer(position.PositionCdrWriter(topics.DEFAULT_BRIDGE_ID).pack(0, 0.0), np.uint8)
    out = np.repeat(template[None, :], stamps_ns.size, axis=0)
    sec, nsec = np.divmod(stamps_ns, 1_000_000_000)
    out[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)
    x_at = len(template) - 24
    out[:, x_at:x_at + 8] = x.astype("<f8").view(np.uint8).reshape(-1, 8)
    return out


def drive_bag(path, n_crossings: int, spacing_s: float, speed_mps: float = 5.0,
              window_s: float = 10.0, seed: int = 0, chunk_s: float = 0.5) -> dict:
    """Write the drive to bag directory PATH; returns its duration, messages and entry times."""
    from qc_ode import measured_crossing
    from rosbags.rosbag2 import StoragePlugin

    fs = topics.SAMPLE_RATE_HZ
    period = topics.SAMPLE_PERIOD_NS
    duration_s = n_crossings * spacing_s
    n_total = int(round(duration_s * fs))
    entries_s = [(k + 0.5) * spacing_s - 0.5 * BRIDGE_M / speed_mps for k in range(n_crossings)]
    rng = np.random.default_rng(seed)
    names = [(topics.BODY_IMU_TOPIC, topics.IMU_TYPE), (topics.AXLE_IMU_TOPIC, topics.IMU_TYPE),
             (topics.POSITION_TOPIC, topics.POSITION_TYPE)]
    per_chunk = int(round(chunk_s * fs))
    messages = 0
    # each crossing's window, computed whole (the quarter car runs through it)
    windows = []
    for k, e in enumerate(entries_s):
        first = int(round((e - window_s) * fs))
        n = int(round((2 * window_s + BRIDGE_M / speed_mps) * fs))
        windows.append((first, *measured_crossing(np.arange(n) / fs, seed=k)))
    with writer_class("zstd")(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = [w.add_connection(topic, typ, typestore=cp_bag.typestore(),
                                  offered_qos_profiles=cp_bag.offered_qos(topic))
                 for topic, typ in names]
        bulk = BulkChunks(w)
        for a in range(0, n_total, per_chunk):
            k_idx = np.arange(a, min(a + per_chunk, n_total))
            t = k_idx / fs
            stamps = T0_NS + k_idx.astype(np.int64) * period
            seg = np.minimum((t // spacing_s).astype(np.int64), n_crossings - 1)
            entry = np.asarray(entries_s)[seg]
            body = 9.81 + 0.02 * rng.standard_normal(t.size)
            axle = 9.81 + 0.05 * rng.standard_normal(t.size)
            for first, wb, wa in windows:
                j = k_idx - first
                near = (j >= 0) & (j < wb.size)
                if near.any():
                    body[near], axle[near] = wb[j[near]], wa[j[near]]
            lat = rng.integers(60_000, 300_000, size=(3, t.size))
            pos = k_idx % topics.POSITION_DECIMATION == 0
            x_m = speed_mps * (t - entry)
            # the position first: where the recorder's time-ordered chunk has its first one
            # (within the first zstd block), for the zone read's sampling of the chunk head
            groups = [(conns[2], stamps[pos] + lat[2][pos], _position_payloads(stamps[pos], x_m[pos])),
                      (conns[0], stamps + lat[0], _imu_payloads(topics.BODY_IMU_FRAME_ID, stamps, body)),
                      (conns[1], stamps + lat[1], _imu_payloads(topics.AXLE_IMU_FRAME_ID, stamps, axle))]
            bulk.write_chunk(groups)
            messages += sum(g[1].size for g in groups)
    return {"duration_s": duration_s, "messages": messages, "entries_s": entries_s}
