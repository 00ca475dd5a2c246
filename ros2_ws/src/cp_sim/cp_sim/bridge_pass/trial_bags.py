"""A fleet trial as a bag: the messages bridge_pass would publish for each pass
(``study.fleet_trials.pass_messages``), in a rosbag2 MCAP bag as the recorder writes it, and the registry files that say what the trial's estimator
knows, so that the trial can be replayed (``replay``, ``fleet``) with the files alone.

    with TrialBag(path, vehicle_id) as bag:       # run_trial(..., bag_dir=...) does this
        bag.add_pass(crossing, pos_err_m, index, start_ns, bridge_pass_cfg)
    values = registry_values(cfg, length_m, out_dir)   # bridges.file (+ vehicles.file)

Messages: the vehicle's namespace (``topics.vehicle_topic``), IMUs as specific force with g
(``sim.sent_columns`` through ``imu.ImuCdrWriter``), positions through ``PositionCdrWriter``;
log time = stamp (a recorder that keeps up); zstd chunks of 0.5 s of log time (the recorder's
flush period).
"""
from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np

from cp_msgs_py import topics

#: the recorder's flush period: one chunk per this much log time
CHUNK_NS = 500_000_000

_FRAMES = {"body": topics.BODY_IMU_FRAME_ID, "axle": topics.AXLE_IMU_FRAME_ID,
           "rear_body": topics.REAR_BODY_IMU_FRAME_ID, "rear_axle": topics.REAR_AXLE_IMU_FRAME_ID}


class TrialBag:
    """A bag of one vehicle's passes, written pass by pass (``add_pass``)."""

    def __init__(self, path, vehicle_id: str, compression: str = "zstd"):
        from rosbags.rosbag2 import StoragePlugin
        from cp_estimator.bags.writer import writer_class
        self.path = Path(path)
        self.vehicle_id = vehicle_id
        self._writer = writer_class(compression)(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._conns: dict = {}
        self._chunk_end = None
        self.n_messages = 0

    def __enter__(self) -> "TrialBag":
        self._writer.open()
        return self

    def __exit__(self, *exc) -> None:
        self._writer.close()

    def _connection(self, topic: str, type_name: str):
        from cp_msgs_py import bag as cp_bag
        if topic not in self._conns:
            self._conns[topic] = self._writer.add_connection(
                topic, type_name, msgdef=cp_bag.msgdef(type_name), rihs01=cp_bag.type_hash(type_name),
                offered_qos_profiles=cp_bag.offered_qos(topic))
        return self._conns[topic]

    def add_pass(self, c, pos_err_m: float, index: int, start_ns: int, bridge_pass_cfg: dict,
                 bridge_id: str = topics.DEFAULT_BRIDGE_ID) -> None:
        """Pass ``index`` of crossing ``c`` (first sample at ``start_ns``), the position error
        ``pos_err_m`` added to the positions, as ``fleet_trials.pass_messages`` gives them."""
        from cp_msgs_py import imu, position
        from cp_sim.study.fleet_trials import pass_messages
        streams, position_ns, x_m = pass_messages(c, pos_err_m, index, start_ns, bridge_pass_cfg)
        runs = []
        for key, (stamps, values) in streams.items():
            w = imu.ImuCdrWriter(_FRAMES[key], gravity_mps2=0.0)   # the values carry g already
            values = np.asarray(values, dtype=float)
            pack = w.pack if values.ndim == 1 else (lambda s, v, w=w: w.pack_vector(s, *v))   # tilted: as sent
            runs.append(_messages(self._connection(topics.vehicle_topic(key, self.vehicle_id), topics.IMU_TYPE),
                                  pack, stamps, values))
        runs.append(_messages(self._connection(topics.vehicle_topic("position", self.vehicle_id), topics.POSITION_TYPE),
                              position.PositionCdrWriter(bridge_id).pack, position_ns, np.asarray(x_m, dtype=float)))
        write, close_chunk = self._writer.write, self._writer.storage.close_chunk
        for stamp, conn, data in heapq.merge(*runs, key=lambda m: m[0]):
            if self._chunk_end is None:
                self._chunk_end = stamp + CHUNK_NS
            elif stamp >= self._chunk_end:
                close_chunk()
                self._chunk_end = stamp + CHUNK_NS
            write(conn, stamp, data)
            self.n_messages += 1


def _messages(conn, pack, stamps, values):
    """(log time, connection, CDR bytes) of one stream, in stamp order."""
    for s, v in zip(stamps, values.tolist()):
        s = int(s)
        yield s, conn, pack(s, v)


def registry_values(cfg, length_m: float, out_dir) -> dict:
    """The estimator parameters of a replay that knows what the trial's estimator knew, as
    files: ``bridges.file`` (the bridge 'b1': span only, span and deck depth, or the Table-1
    entry's band) and, when the trial's vehicle has an entry, ``vehicles.file``; the
    self-calibration on or off as in the trial."""
    import yaml
    from cp_estimator.estimator_config import DEFAULT_REGISTRY
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entry = {"span_m": float(length_m)}
    if cfg.known == "table1":
        entry["f1_band_hz"] = [float(x) for x in DEFAULT_REGISTRY["sim_bridge"].f1_band_hz]
    elif cfg.known == "depth":
        entry["deck_depth_m"] = float(cfg.deck_depth_m or 0.75)
    (out / "bridges.yaml").write_text(yaml.safe_dump({"b1": entry}))
    values = {"bridges.file": str(out / "bridges.yaml"), "calibration.enabled": bool(cfg.calibration)}
    if cfg.margin_s > 0:
        values["segmentation.margin_s"] = float(cfg.margin_s)
    if cfg.registry is not None:
        (out / "vehicles.yaml").write_text(yaml.safe_dump({"half_car": cfg.registry}))
        values["vehicles.file"] = str(out / "vehicles.yaml")
    return values


#: the fused-state fields a replay of the trial's bag must reproduce; the numbers to REL_TOL
#: (the bag's stamps run on one clock over all passes, and the analysis grid of a late pass
#: sits thousands of seconds from its origin: the last digits of its times differ)
COMPARED = ("f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "valid", "n_used", "baseline_f1_hz")
REL_TOL = 1e-6


def same_state(a: dict, b: dict) -> bool:
    """a and b agree on COMPARED (numbers to REL_TOL, None = None)."""
    for k in COMPARED:
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=REL_TOL):
                return False
        elif x != y:
            return False
    return True


def replay_trial(record: dict) -> dict:
    """Replay the bag of a ``run_trial(..., bag_dir=...)`` record as ``replay`` does (only the
    registry files given), against the trial's in-process states: {'states': the replay's
    bridge states, 'same': every state's COMPARED fields equal, 'n_crossings', 'first_differing'}."""
    from cp_estimator.commands.replay import replay_bag
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.fusion.monitor import state_json
    _, info = replay_bag(record["replay"]["bag"], build_configs(record["replay"]["values"]))
    states = [state_json(s) for s in info["states"]]
    ours = record["states"]
    differing = [i for i, (a, b) in enumerate(zip(ours, states)) if not same_state(a, b)]
    return dict(states=states, same=len(states) == len(ours) and not differing, n_crossings=len(states),
                first_differing=differing[0] if differing else None)


def replay_summary(record: dict, n_intact: int, tol_pct: float) -> dict:
    """The trials' bag check in a few fields: the replay's states equal the trial's
    (``replay_same``, ``replay_first_differing``), its fused f1 after the intact crossings and
    whether it is within ``tol_pct`` of the FE truth, and the crossings from the crack to the
    product's alarm (``replay_crack_alarm_after``: the monitor's latched alarm a user sees; the
    in-process trial's ``crack_alarm_after`` is the fusion's own test, one step before the
    alarm book)."""
    rep = replay_trial(record)
    s, f = rep["states"][n_intact - 1], record["f_intact_hz"]
    return dict(replay_same=rep["same"], replay_first_differing=rep["first_differing"],
                replay_f1_hz=s["f1_hz"], replay_valid=s["valid"],
                replay_within=bool(s["valid"] and abs(s["f1_hz"] - f) < tol_pct / 100 * f),
                replay_crack_alarm_after=next((j + 1 for j, st in enumerate(rep["states"][n_intact:])
                                               if st["alarm"]), None))
