"""Recorder node: the contract topics into a rosbag2 bag directory (metadata v9 + MCAP).

Every vehicle is recorded: besides the contract table's topics, each vehicle's namespaced
topics found in the graph (``/truck1/vehicle/body/imu`` ..., ``topics.parse_vehicle_topic``)
are subscribed with the contract's type and QoS as they appear (unless ``topics`` names an
explicit list). Chunks are compressed (``compression``: zstd default, lz4, none) the way
rosbag2's MCAP storage does it, see :mod:`cp_estimator.bags.writer`.

``ros2 run cp_estimator recorder [--ros-args -p output_dir:=bags -p bag_name:=NAME ...]``

How it keeps up with 2 x 2 kHz on a shared core
-----------------------------------------------
* ``raw=True`` subscriptions: the CDR bytes go into the bag untouched (no
  deserialise / serialise round trip). The log time is the rmw receive timestamp of
  each message (``MessageInfo['received_timestamp']``), so it stays exact even when
  messages are taken in batches.
* Each callback drains its subscription (``take_message`` until empty, up to
  ``max_batch``) and the main loop sleeps ``batch_wait_s`` between executor rounds,
  so one wake-up takes many messages; the per-message work is a deque append
  (measured: 0.07 core at 4.2k msg/s, against 0.21 without the sleep).
* A writer thread moves the queue into the rosbags MCAP writer every
  ``flush_period_s``, closes the MCAP chunk and flushes the file, so a SIGKILL loses
  at most about one flush period (rosbags' writer otherwise only closes a chunk per
  MiB and keeps it in memory). ``bag_repair`` rebuilds such a bag.

Geofenced recording (``geofence:=true``, ``bridges.file``, ``zone_margin_m``,
``geofence_buffer_s``): the IMU topics only inside the bridge zones, with a rolling buffer
of the seconds before each; the other topics always (:mod:`cp_estimator.nodes.geofence`).

Closing: SIGINT and SIGTERM drain what DDS has delivered, write the MCAP summary and
metadata.yaml (exact counts), log the per-topic counts and print one JSON line on
stdout: ``{"bag": PATH, "counts": {topic: n}, "total": n, "status": "ok"}``.
Errors (bag exists, directory not writable, disk full) give one ``recorder: error:``
line on stderr and a non-zero exit; what was already flushed stays on disk.
"""
from __future__ import annotations

import collections
import datetime
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from cp_msgs_py.cli import check_ros_args
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, HistoryPolicy

from cp_estimator.bags.writer import COMPRESSIONS, writer_class
from cp_estimator.crossing.zones import DEFAULT_ZONE_MARGIN_M
from cp_msgs_py import bag as cp_bag
from cp_msgs_py import qos as cp_qos
from cp_msgs_py import topics

EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2
#: depth of the reader history for topics outside the contract.
DEFAULT_OTHER_DEPTH = 1000


class RecorderError(Exception):
    """A condition that ends the recorder with a one-line message."""


def make_geofence(p: dict, sink_append):
    """The Geofence of ``geofence:=true`` (nodes/geofence.py), or RecorderError (one line)
    without a bridge registry that has entry/exit coordinates."""
    from cp_estimator.crossing.gnss import sites
    from cp_estimator.crossing.zones import ZoneGate
    from cp_estimator.nodes.geofence import Geofence
    from cp_estimator.registry.bridges import load_bridges
    if not p['bridges_file']:
        raise RecorderError('geofence:=true needs bridges.file: a bridge registry with entry/exit '
                            '[lat, lon] per bridge (route simulator: registry_out)')
    try:
        bridges = load_bridges(p['bridges_file'])
        located = sites(bridges)
        if not located:
            raise ValueError(f"bridges.file={p['bridges_file']!r}: no bridge has entry/exit "
                             '[lat, lon] coordinates, which geofence:=true needs')
        gate = ZoneGate({k: b.span_m for k, b in bridges.items()}, located, p['zone_margin_m'])
        return Geofence(gate, sink_append, p['geofence_buffer_s'])
    except (ValueError, OSError) as exc:
        raise RecorderError(str(exc).splitlines()[0]) from None


def default_bag_name() -> str:
    """cp_<UTC timestamp>, e.g. cp_20261213T094740Z."""
    return 'cp_' + datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


def check_output(output_dir: str, bag_name: str) -> Path:
    """The bag path, or RecorderError if it exists or cannot be created."""
    if not bag_name or '/' in bag_name or bag_name in ('.', '..'):
        raise RecorderError(f'bag_name {bag_name!r}: must be a plain directory name')
    out = Path(output_dir).expanduser()
    path = out / bag_name
    if path.exists() or path.is_symlink():
        raise RecorderError(f'{path}: exists already, not overwriting (choose another bag_name)')
    if out.exists() and not out.is_dir():
        raise RecorderError(f'output_dir {out}: not a directory')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecorderError(f'output_dir {out}: cannot create ({exc.strerror})') from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise RecorderError(f'output_dir {out}: not writable')
    return path


# --- QoS conversion ----------------------------------------------------------------------

def _qos_time(duration):
    from rosbags.interfaces import QosTime
    ns = int(duration.nanoseconds)
    if ns >= 2**63 - 1 or ns < 0:  # infinite: what rosbag2 writes for RMW_DURATION_INFINITE
        return QosTime(2147483647, 4294967295)
    sec, nsec = divmod(ns, 1_000_000_000)
    return QosTime(sec, nsec)


def rosbags_qos(profile):
    """rosbags Qos of an rclpy QoSProfile (as offered by a discovered publisher)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability)

    def enum(cls, value):
        try:
            return cls[value.name]
        except KeyError:
            return cls.UNKNOWN

    return Qos(history=enum(QosHistory, profile.history), depth=int(profile.depth),
               reliability=enum(QosReliability, profile.reliability),
               durability=enum(QosDurability, profile.durability),
               deadline=_qos_time(profile.deadline), lifespan=_qos_time(profile.lifespan),
               liveliness=enum(QosLiveliness, profile.liveliness),
               liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def adapted_qos(offered) -> QoSProfile:
    """Subscription QoS for a topic outside the contract, from its publishers (as rosbag2)."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_OTHER_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


# --- message definitions -----------------------------------------------------------------

def connection_definition(type_name: str) -> tuple[str, str]:
    """(msgdef text, RIHS01 hash) for the MCAP schema and metadata.

    The rosbags typestore (Jazzy) knows every common_interfaces type; other types are
    loaded from the .msg files of the installed packages (AMENT_PREFIX_PATH), so the
    schema always carries the full concatenated definition, as rosbag2 writes it.
    """
    store = cp_bag.typestore()
    if type_name not in store.fielddefs:
        _register_from_share(store, type_name)
    text, _ = store.generate_msgdef(type_name, ros_version=2)
    return text, store.hash_rihs01(type_name)


def _register_from_share(store, type_name: str, seen=None) -> None:
    from rosbags.typesys import get_types_from_msg
    seen = set() if seen is None else seen
    if type_name in seen or type_name in store.fielddefs:
        return
    seen.add(type_name)
    pkg, _, name = type_name.split('/')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        path = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.msg'
        if path.is_file():
            types = get_types_from_msg(path.read_text(), type_name)
            store.register(types)
            return
    raise RecorderError(f'{type_name}: no message definition found (not in the rosbags '
                        f'typestore, no share/{pkg}/msg/{name}.msg on AMENT_PREFIX_PATH)')


def message_class(type_name: str):
    """The rclpy message class of 'pkg/msg/Name'."""
    import importlib
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _is_contract(name: str) -> bool:
    """A contract topic: the table's, or any vehicle's (a namespace) stream."""
    return name in topics.BY_NAME or topics.parse_vehicle_topic(name) is not None


# --- the bag sink (writer thread) ---------------------------------------------------------

class BagSink:
    """rosbags Writer + a queue + a writer thread that flushes every period."""

    def __init__(self, path: Path, flush_period_s: float, fsync: bool, logger,
                 compression: str = 'zstd'):
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2.errors import WriterError
        Writer = writer_class(compression)
        self.path = path
        self.flush_period_s = flush_period_s
        self.fsync = fsync
        self.logger = logger
        self.queue = collections.deque()          # (topic index, log time ns, bytes)
        self.topics: list[dict] = []              # index -> {name, type, qos, conn}
        self.error: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._closed = False
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecorderError(f'{path}: cannot create bag ({exc})') from None
        self._thread = threading.Thread(target=self._run, name='bag_writer', daemon=True)
        self._thread.start()

    def add_topic(self, name: str, type_name: str) -> int:
        """Register a topic; its connection is added when its first message is written."""
        msgdef, rihs01 = connection_definition(type_name)
        self.topics.append(dict(name=name, type=type_name, msgdef=msgdef, rihs01=rihs01,
                                qos=None, conn=None))
        return len(self.topics) - 1

    def set_offered_qos(self, index: int, qos_list) -> None:
        if self.topics[index]['qos'] is None:
            self.topics[index]['qos'] = list(qos_list)

    def counts(self) -> dict:
        counts = {t['name']: 0 for t in self.topics}
        for t in self.topics:
            if t['conn'] is not None:
                counts[t['name']] = self._writer.counts[t['conn'].id]
        return counts

    def _connection(self, index: int):
        t = self.topics[index]
        if t['conn'] is None:
            qos = t['qos']
            if not qos:
                qos = cp_bag.offered_qos(t['name']) if _is_contract(t['name']) else []
            t['conn'] = self._writer.add_connection(
                t['name'], t['type'], msgdef=t['msgdef'], rihs01=t['rihs01'],
                offered_qos_profiles=qos)
        return t['conn']

    def _write_pending(self) -> int:
        """Queue -> writer -> closed chunk -> OS. Returns messages written."""
        q = self.queue
        n = len(q)
        if not n:
            return 0
        batch = [q.popleft() for _ in range(n)]
        batch.sort(key=lambda m: m[1])  # time order within a chunk
        write = self._writer.write
        with self._lock:
            # connections are added at a topic's first message, when the publisher's
            # offered QoS is known (it goes into the MCAP channel record)
            conns = {i: self._connection(i) for i in {m[0] for m in batch}}
            for index, stamp, data in batch:
                write(conns[index], stamp, data)
            storage = self._writer.storage
            # rosbags keeps the open chunk in memory until it reaches 1 MiB: close it
            # ourselves so what was received is on disk (page cache) within a period.
            if getattr(storage, 'chunk', None) is not None and storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
            if self.fsync:
                os.fsync(storage.bio.fileno())
        return n

    def _run(self) -> None:
        while not self._stop.wait(self.flush_period_s):
            try:
                self._write_pending()
            except OSError as exc:
                self.error = f'{self.path}: write failed ({exc.strerror or exc})'
                self._stop.set()
                return
            except Exception as exc:  # noqa: BLE001 - stop recording, report, keep the file
                self.error = f'{self.path}: writer failed ({type(exc).__name__}: {exc})'
                self._stop.set()
                return

    def close(self) -> None:
        """Write the rest, the MCAP summary and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        if self.error is not None:
            self._abort()
            raise RecorderError(self.error + '; recorded data up to the failure is on disk, '
                                f'run `ros2 run cp_estimator bag_repair {self.path}`')
        try:
            self._write_pending()
            with self._lock:
                for i in range(len(self.topics)):  # topics without messages too (as rosbag2)
                    self._connection(i)
                self._writer.close()
        except OSError as exc:
            self._abort()
            raise RecorderError(
                f'{self.path}: closing the bag failed ({exc.strerror or exc}); recorded data '
                f'is on disk, run `ros2 run cp_estimator bag_repair {self.path}`') from None

    def discard(self) -> None:
        """Remove the bag just created when the recorder fails before recording anything."""
        self._stop.set()
        self._thread.join()
        self._closed = True
        self._abort()
        if not self.queue and all(t['conn'] is None for t in self.topics):
            import shutil
            shutil.rmtree(self.path, ignore_errors=True)

    def _abort(self) -> None:
        try:
            self._writer.abort()
        except Exception:  # noqa: BLE001 - the storage is already broken
            pass


# --- the node ------------------------------------------------------------------------------

class Recorder(Node):
    """Subscribes raw to the chosen topics and hands the bytes to a :class:`BagSink`."""

    def __init__(self):
        super().__init__('recorder')
        self._declare()
        p = self._params
        self.bag_path = check_output(p['output_dir'], p['bag_name'] or default_bag_name())
        self.sink = BagSink(self.bag_path, p['flush_period_s'], p['fsync'], self.get_logger(),
                            compression=p['compression'])
        self._subs: dict[str, object] = {}
        self._index: dict[str, int] = {}
        self._push: dict[str, object] = {}
        self.geofence = None
        if p['geofence']:
            try:
                self.geofence = make_geofence(p, self.sink.queue.append)
            except RecorderError:
                self.sink.discard()
                raise
        self._wanted = list(p['topics']) or [spec.name for spec in topics.CONTRACT]
        # without an explicit topic list, every vehicle (namespace) found in the graph is
        # recorded too: /truck1/vehicle/body/imu ... with the contract's type and QoS
        self._all_vehicles = not p['topics']
        try:
            for name in self._wanted:
                if name in topics.BY_NAME:  # contract topic: type and QoS known: subscribe now
                    spec = topics.BY_NAME[name]
                    self._subscribe(name, spec.type_name, cp_qos.profile_for(spec))
            self._discover()
        except BaseException:
            self.sink.discard()
            raise
        self._timer = self.create_timer(p['discovery_period_s'], self._discover)
        self.get_logger().info(f'recording {len(self._wanted)} topics into {self.bag_path} '
                               f"(chunk compression {p['compression']})")

    def _declare(self):
        def desc(text, kind):
            return ParameterDescriptor(description=text, type=kind)
        S, D, B, A, I = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_DOUBLE,
                         ParameterType.PARAMETER_BOOL, ParameterType.PARAMETER_STRING_ARRAY,
                         ParameterType.PARAMETER_INTEGER)
        self.declare_parameter('output_dir', 'bags', desc('directory the bag is created in', S))
        self.declare_parameter('bag_name', '', desc("bag directory name; '' = cp_<UTC time>", S))
        self.declare_parameter('topics', Parameter.Type.STRING_ARRAY,
                               desc('topics to record; unset or [] = the contract topics', A))
        self.declare_parameter('flush_period_s', 0.5,
                               desc('s between chunk closes (a SIGKILL loses about this)', D))
        self.declare_parameter('fsync', False, desc('fsync after each flush (power loss)', B))
        self.declare_parameter('compression', 'zstd',
                               desc('MCAP chunk compression: zstd, lz4 or none', S))
        self.declare_parameter('discovery_period_s', 0.5,
                               desc('s between graph polls for topics outside the contract', D))
        self.declare_parameter('max_batch', 1000,
                               desc('messages taken per subscription per wake-up', I))
        self.declare_parameter('batch_wait_s', 0.005,
                               desc('s to sleep between executor rounds (batches messages)', D))
        self.declare_parameter('geofence', False,
                               desc('record the IMU topics only inside the bridge zones', B))
        self.declare_parameter('bridges.file', '',
                               desc('bridge registry YAML with entry/exit (for geofence)', S))
        self.declare_parameter('zone_margin_m', DEFAULT_ZONE_MARGIN_M,
                               desc('m before the entry and after the exit recorded', D))
        self.declare_parameter('geofence_buffer_s', 5.0,
                               desc('s of IMU kept before a zone starts (flushed into it)', D))
        declared = {'output_dir', 'bag_name', 'topics', 'flush_period_s', 'fsync', 'compression',
                    'discovery_period_s', 'geofence', 'bridges.file', 'zone_margin_m',
                    'geofence_buffer_s',
                    'max_batch', 'batch_wait_s', 'use_sim_time', 'start_type_description_service'}
        unknown = sorted(set(getattr(self, '_parameter_overrides', {})) - declared)
        if unknown:
            raise RecorderError(f"unknown parameter '{unknown[0]}' (known: "
                                f"{', '.join(sorted(declared - {'use_sim_time', 'start_type_description_service'}))})")
        try:
            topic_list = list(self.get_parameter('topics').value or [])
        except rclpy.exceptions.ParameterUninitializedException:
            topic_list = []
        topic_list = [t for t in topic_list if t]
        p = dict(output_dir=self.get_parameter('output_dir').value,
                 bag_name=self.get_parameter('bag_name').value,
                 topics=topic_list,
                 flush_period_s=float(self.get_parameter('flush_period_s').value),
                 fsync=bool(self.get_parameter('fsync').value),
                 compression=str(self.get_parameter('compression').value),
                 discovery_period_s=float(self.get_parameter('discovery_period_s').value),
                 max_batch=int(self.get_parameter('max_batch').value),
                 batch_wait_s=float(self.get_parameter('batch_wait_s').value),
                 geofence=bool(self.get_parameter('geofence').value),
                 bridges_file=str(self.get_parameter('bridges.file').value),
                 zone_margin_m=float(self.get_parameter('zone_margin_m').value),
                 geofence_buffer_s=float(self.get_parameter('geofence_buffer_s').value))
        if not 0.01 <= p['flush_period_s'] <= 1.0:
            raise RecorderError(f"flush_period_s {p['flush_period_s']}: must be in [0.01, 1] s")
        if not 0.05 <= p['discovery_period_s'] <= 10.0:
            raise RecorderError(
                f"discovery_period_s {p['discovery_period_s']}: must be in [0.05, 10] s")
        if not 0.0 <= p['batch_wait_s'] <= 0.1:
            raise RecorderError(f"batch_wait_s {p['batch_wait_s']}: must be in [0, 0.1] s")
        if p['compression'] not in COMPRESSIONS:
            raise RecorderError(f"compression {p['compression']!r}: must be one of "
                                f"{', '.join(COMPRESSIONS)} (MCAP chunk compression)")
        if p['max_batch'] < 1:
            raise RecorderError(f"max_batch {p['max_batch']}: must be >= 1")
        for t in topic_list:
            if not t.startswith('/'):
                raise RecorderError(f'topics: {t!r}: must be an absolute topic name')
        self._params = p
        self.batch_wait_s = p['batch_wait_s']

    def _subscribe(self, name: str, type_name: str, qos_profile) -> None:
        try:
            msg_type = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().error(f'{name}: type {type_name} not importable, not recorded')
            self._subs[name] = None
            return
        index = self.sink.add_topic(name, type_name)
        self._index[name] = index
        push = self.geofence.push_for(name) if self.geofence else self.sink.queue.append
        self._push[name] = push
        max_batch = self._params['max_batch']
        state = {'sub': None, 'qos_done': False}

        def on_message(data, info):
            push((index, info['received_timestamp'] or time.time_ns(), data))
            sub = state['sub']
            if not state['qos_done']:
                state['qos_done'] = True
                self._record_offered_qos(name, index)
            handle = sub.handle
            take = handle.take_message
            with handle:
                for _ in range(max_batch):  # drain: many messages per executor wake-up
                    got = take(msg_type, True)
                    if got is None:
                        break
                    push((index, got[1]['received_timestamp'] or time.time_ns(), got[0]))

        state['sub'] = self.create_subscription(msg_type, name, on_message, qos_profile,
                                                raw=True)
        self._subs[name] = state['sub']

    def _record_offered_qos(self, name: str, index: int) -> None:
        infos = self.get_publishers_info_by_topic(name)
        if infos:
            self.sink.set_offered_qos(index, [rosbags_qos(i.qos_profile) for i in infos])

    def _discover(self) -> None:
        missing = [t for t in self._wanted if t not in self._subs]
        graph = None
        if self._all_vehicles:
            graph = dict(self.get_topic_names_and_types())
            for name, types in graph.items():
                if name in self._subs or topics.parse_vehicle_topic(name) is None:
                    continue
                vehicle, stream = topics.parse_vehicle_topic(name)
                spec = topics.vehicle_spec(stream, vehicle)
                if spec.type_name not in types:
                    self.get_logger().warning(f'{name}: type {types} is not the contract\'s '
                                              f'{spec.type_name}, not recorded')
                    self._subs[name] = None
                    continue
                self._wanted.append(name)
                self._subscribe(name, spec.type_name, cp_qos.profile_for(spec))
                self.get_logger().info(f"recording vehicle '{vehicle}': {name}")
        if missing:
            graph = graph if graph is not None else dict(self.get_topic_names_and_types())
            for name in missing:
                if name in graph:
                    types = graph[name]
                    if len(types) > 1:
                        self.get_logger().warning(f'{name}: several types {types}, recording '
                                                  f'{types[0]}')
                    offered = [i.qos_profile for i in self.get_publishers_info_by_topic(name)]
                    if offered:
                        self._subscribe(name, types[0], adapted_qos(offered))
        # offered QoS of topics whose first message arrived before the publisher's
        # discovery data: retry until known
        for name, index in self._index.items():
            if self.sink.topics[index]['qos'] is None:
                self._record_offered_qos(name, index)

    def drain(self) -> None:
        """Take whatever DDS has already delivered (before closing)."""
        for name, sub in self._subs.items():
            if sub is None:
                continue
            index, push = self._index[name], self._push[name]
            with sub.handle:
                while True:
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    push((index, got[1]['received_timestamp'] or time.time_ns(), got[0]))


USAGE = '''usage: ros2 run cp_estimator recorder [--ros-args -p NAME:=VALUE ... | --params-file FILE]

Records the contract topics, and every vehicle's (namespaced: /truck1/vehicle/...) topics
found in the graph, into a rosbag2 bag directory (metadata.yaml v9 + MCAP).
Parameters: output_dir (bags), bag_name (cp_<UTC time>), topics ([] = contract topics),
flush_period_s (0.5), fsync (false), compression (zstd | lz4 | none: MCAP chunk
compression), discovery_period_s (0.5), max_batch (1000),
batch_wait_s (0.005); geofence (false: with bridges.file, a registry with entry/exit, the
IMU topics only inside the bridge zones), zone_margin_m (50), geofence_buffer_s (5).
Stop with SIGINT or SIGTERM; a killed recording is rebuilt by `ros2 run cp_estimator
bag_repair BAG`.'''


def main(args=None) -> int:
    from rclpy.signals import SignalHandlerOptions
    argv = sys.argv if args is None else args
    code = check_ros_args(argv, 'recorder', USAGE)
    if code is not None:
        return code
    stop = threading.Event()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl refuses the arguments
        print(f"recorder: error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return EXIT_USAGE

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    code = EXIT_OK
    try:
        node = Recorder()
        # SingleThreadedExecutor + draining callbacks + batch_wait_s.
        # rclpy's EventsExecutor (Jazzy wheel) failed with 'SystemError: null argument
        # to internal routine' on raw + MessageInfo callbacks, so it is not used.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        idle_s = node.batch_wait_s
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
            if idle_s:
                # let messages pile up in the reader history (depth = 4 s of samples) so
                # that the next wake-up takes a batch: fewer executor rounds per message
                time.sleep(idle_s)
            if node.sink.error is not None:
                code = EXIT_ERROR  # sink.close() below reports it
                break
        else:
            node.drain()
    except RecorderError as exc:
        print(f'recorder: error: {exc}', file=sys.stderr)
        code = EXIT_ERROR
    except Exception as exc:  # noqa: BLE001 - one line for the user, the bag still closed
        print(f'recorder: error: {type(exc).__name__}: {exc}', file=sys.stderr)
        code = EXIT_ERROR
    finally:
        if node is not None and hasattr(node, 'sink'):
            try:
                node.sink.close()
                counts = node.sink.counts()
                for name, n in counts.items():
                    node.get_logger().info(f'{name}: {n} messages')
                print(json.dumps({'bag': str(node.bag_path), 'counts': counts,
                                  'total': sum(counts.values()),
                                  'status': 'ok' if code == EXIT_OK else 'error'}),
                      flush=True)
            except RecorderError as exc:
                print(f'recorder: error: {exc}', file=sys.stderr)
                code = EXIT_ERROR
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
