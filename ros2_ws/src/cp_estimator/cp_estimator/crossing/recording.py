"""A recording at hand all at once -> its crossings, cut by the live node's `CrossingSegmenter`.

    {stream: (stamps, values)} + positions ─ cut_recording ─> [CrossingSegment]

For one vehicle's streams over a stretch of time that is there in full (a simulated pass, a
log read whole): a fresh segmenter takes every IMU stream in one `add_imu_batch`, then the
positions through `add_positions`, then `flush` (the recording's end is the data's end). The
entry and exit, the gravity window, the analysis grid, gaps and anti-aliasing are the
segmenter's (segmentation.py / ingest.py): what the live node and replay cut from the same
messages, fed one by one in time order (tests/test_recording.py checks it sample for sample).

Why the order does not matter here: `hold` keeps every IMU sample until the entry is known,
and `add_positions` does not take IMU stamps ahead of the positions for a stopped position
stream. Disorder cannot be counted when everything is added before the entry (off the bridge
the segmenter resets its counters), so stamps must increase: they are checked instead.
"""
from __future__ import annotations

from typing import List, Mapping, Tuple

import numpy as np

from cp_estimator.crossing.segmentation import CrossingSegment, CrossingSegmenter, SegmenterConfig


def cut_recording(config: SegmenterConfig, imu: Mapping[str, Tuple[np.ndarray, np.ndarray]],
                  position_stamps_ns: np.ndarray, bridge_id: str, x_m: np.ndarray,
                  vehicle_id: str = "", first_index: int = 0) -> List[CrossingSegment]:
    """The crossings of one recording, oldest first.

    ``imu``: stream name ('body', 'axle', 'rear_body', 'rear_axle') -> (stamps int ns,
    values: (n, 3) linear_acceleration as sent, or (n,) z of a level mount, gravity included);
    positions: stamps (int ns), the bridge id and the front axle's x past the entry joint.
    ``first_index``: the crossing index of the first crossing on ``bridge_id`` (the count of
    earlier crossings there, which a segmenter running all along would have)."""
    stamps_by_stream = {name: np.asarray(stamps, dtype=np.int64) for name, (stamps, _) in imu.items()}
    position_stamps = np.asarray(position_stamps_ns, dtype=np.int64)
    for name, stamps in (*stamps_by_stream.items(), ("position", position_stamps)):
        if stamps.size > 1 and not (np.diff(stamps) > 0).all():
            raise ValueError(f"cut_recording: {name} stamps must increase")
    segmenter = CrossingSegmenter(config, vehicle_id)
    segmenter.counters[bridge_id] = int(first_index)
    starts = [int(s[0]) for s in stamps_by_stream.values() if s.size]
    if starts:
        segmenter.hold(min(starts))
    for name, (_, values) in imu.items():
        segmenter.add_imu_batch(name, stamps_by_stream[name], values)
    xs = np.asarray(x_m, dtype=np.float64)
    out = segmenter.add_positions(zip(position_stamps.tolist(), [bridge_id] * xs.size, xs.tolist()))
    return out + segmenter.flush()
