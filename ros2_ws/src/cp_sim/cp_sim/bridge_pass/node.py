"""bridge_pass: simulate vehicle crossings and publish them as the vehicle's sensors would.

``ros2 run cp_sim bridge_pass --ros-args --params-file config/bridge_pass.yaml -p speed_mps:=1.0``

For each pass (one per ``speeds_mps`` entry, else ``n_passes`` at ``speed_mps`` or at speeds
drawn from ``speed_range_mps``) the node runs the VBI model (``cp_sim.model.vbi``) and publishes,
paced by ``real_time_factor``, on topics RELATIVE to its namespace (contract v2:
``-r __ns:=/truck1`` gives ``/truck1/vehicle/...``; no namespace = the v1 names):

* ``vehicle/body/imu`` and ``vehicle/axle/imu`` at 2 kHz (REP-145: z incl. +g), the
  measured (noisy) accelerations, body and axle of one instant with the same stamp;
  ``vehicle_model:=half_car`` adds ``vehicle/rear_body/imu`` and ``vehicle/rear_axle/imu``
  (body/axle are then the front axle);
* ``vehicle/position`` at 200 Hz (frame_id = bridge id, point.x = front axle past the entry;
  ``publish_position:=false`` turns it off);
* ``vehicle/fix`` (NavSatFix) at ``fix_rate_hz`` when > 0: the front axle mapped to WGS84
  around ``geo_anchor`` along ``bridge_heading_deg``, with ``fix_noise_m`` of error;
* ``/sim/bridge_modes`` (absolute), latched: the simulated bridge's natural frequencies
  (Hz), published again when a pass's bridge differs (``crack_depths``).

``route_file`` (docs/route.md; cp_sim.bridge_pass.route, route_sim) makes a pass the drive
over a route's bridges in order: the IMU streams continuous over the whole route,
``vehicle/position`` with the current bridge's id as frame_id and x from its entry,
``vehicle/fix`` along the route from its geo anchor, and one latched ``/sim/bridge_modes``
message per bridge (labelled with its id, cp_msgs_py.modes; all again when a crack changes).
``registry_out`` writes the route's bridge registry at start.

Sensor imperfections (off by default; cp_sim.model.sensor_model): per IMU a rate other than
2 kHz (anti-aliased resampling), a clock offset, stamp jitter, dropped messages and a
pitched mount (whole specific-force vector in the sensor's axes); per pass a lateral
track offset (``wheel_path_wander_m``) and a position bias (``position_error_m``).

Stamps follow the clock convention of :mod:`cp_msgs_py.topics`: sim time since the start
of the run (pass k continues after pass k-1 plus ``pass_gap_s``), plus 0 or the wall time
at the start (``stamp_origin``), plus max(0, -min(imu_clock_offset_s)) so that no clock
offset makes a stamp negative. The same road profile (``road_seed``) is used on every
pass - it is the same pavement; the noise differs per pass (``noise_seed + pass index``).

Pacing: every ``batch_period_s`` the node publishes all messages that are due, so timing
is batch-accurate (5 ms), not per-sample. The messages are CDR bytes pre-packed 4096 at a
time (numpy, checked against the cp_msgs_py writers) and published raw in batches, so the
hot loop is the publish call itself (bench/bench_publish.py). ``real_time_factor`` 1 = real time, > 1
faster; 0 = "as fast as subscribers take without loss". A publisher cannot see that
from DDS (a reliable reader acknowledges what reached its history, not what the
application took), so 0 runs at ``lossless_rate_factor`` x real time: default 4, half of
the highest lossless factor bench/bench_transport.py measured for the recommended
subscriber pattern (cp_msgs_py.rx: raw CDR + EventsExecutor, lossless up to 8x). A
textbook rclpy subscriber (SingleThreadedExecutor, deserialised Imu) is only lossless
at 1x: run such subscribers at real_time_factor 1. After every pass the node waits until
all samples are acknowledged.

It waits up to ``wait_for_subscribers_s`` for ``min_subscribers`` on each stream (else
exits 1 unless ``publish_without_subscribers``), exits 0 when done, 2 on a bad parameter
(one line on stderr naming it, its value and the allowed range). Logs go to stderr; the
last line on stdout is a JSON summary with the number of messages published per topic.
The parameters are one table (cp_sim.bridge_pass.config), the physics and the message
plans plain functions (cp_sim.bridge_pass.sim); this module declares, paces and publishes.
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from cp_msgs_py import imu, modes, navsat, position, qos, stamps, temperature, topics
from cp_msgs_py.cli import check_ros_args
from cp_sim.bridge_pass import route as rt
from cp_sim.bridge_pass import route_sim, sim
from cp_sim.bridge_pass.config import (NODE_NAME, PARAMS, ConfigError,  # noqa: F401
                                       coerce, descriptor, usage, validate)

EXIT_OK, EXIT_NO_SUBSCRIBERS, EXIT_BAD_PARAMETER, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_FAILED = 1

#: vehicle stream -> (relative topic, contract spec, IMU frame id)
_STREAM_TOPICS = {
    'body': (topics.BODY_IMU_REL, topics.BODY_IMU, topics.BODY_IMU_FRAME_ID),
    'axle': (topics.AXLE_IMU_REL, topics.AXLE_IMU, topics.AXLE_IMU_FRAME_ID),
    'rear_body': (topics.REAR_BODY_IMU_REL, topics.REAR_BODY_IMU,
                  topics.REAR_BODY_IMU_FRAME_ID),
    'rear_axle': (topics.REAR_AXLE_IMU_REL, topics.REAR_AXLE_IMU,
                  topics.REAR_AXLE_IMU_FRAME_ID),
    'position': (topics.POSITION_REL, topics.POSITION, None),
    'fix': (topics.FIX_REL, topics.FIX, topics.FIX_FRAME_ID),
    'temperature': (topics.TEMPERATURE_REL, topics.TEMPERATURE, topics.TEMPERATURE_FRAME_ID),
}


#: messages pre-packed at a time per stream (bounded memory: ~1.4 MB of Imu CDR)
PACK_CHUNK = 4096

#: bytes from the END of each kind's CDR message to its float64 fields (fixed layouts of
#: cp_msgs_py's writers: Imu z / x,y,z before the 9 acceleration covariances; PointStamped
#: x before y, z; NavSatFix lat, lon before alt, 9 covariances and the covariance type)
_FIELDS_FROM_END = {'z': (80,), 'xyz': (96, 88, 80), 'position': (24,), 'fix': (97, 89)}


class PrePacked:
    """The CDR bytes of one stream's messages, made ``PACK_CHUNK`` at a time with numpy:
    message 0 from the writer as the template, the stamp (sec, nanosec) and the values
    written into their fixed offsets, then cut into one bytes object per message. The hot
    loop then only publishes. Each chunk's first and last message are compared with the
    writer's own bytes (``packer(j)``); a difference (another layout) falls back to packing
    one message at a time, so the bytes on the wire are the writer's either way."""

    def __init__(self, kind: str, packer, stamps_ns, columns):
        self.packer, self.n = packer, len(stamps_ns)
        self.base, self.chunk = -1, []
        self.cols = None
        if self.n == 0 or kind not in _FIELDS_FROM_END:
            return
        first = packer(0)
        size = len(first)
        names = [f'v{i}' for i in range(len(columns))]
        self.dtype = np.dtype({'names': ['sec', 'nsec'] + names,
                               'formats': ['<i4', '<u4'] + ['<f8'] * len(columns),
                               'offsets': [4, 8] + [size - o for o in _FIELDS_FROM_END[kind]],
                               'itemsize': size})
        self.template = np.frombuffer(first, dtype=np.uint8)
        self.stamps = np.asarray(stamps_ns, dtype=np.int64)
        self.cols = [np.asarray(c, dtype=np.float64) for c in columns]
        self.names = names

    def chunk_at(self, i: int):
        """(index of the chunk's first message, list of CDR bytes) of the chunk holding i."""
        b = (i // PACK_CHUNK) * PACK_CHUNK
        if b != self.base:
            self.base, self.chunk = b, self._make(b, min(self.n, b + PACK_CHUNK))
        return b, self.chunk

    def _make(self, lo: int, hi: int) -> list:
        if self.cols is not None:
            # raw bytes tiled (a structured copy would not keep the bytes between the
            # fields), the fields written through a structured view of them
            buf = np.tile(self.template, hi - lo)
            rec = buf.view(self.dtype)
            rec['sec'], rec['nsec'] = np.divmod(self.stamps[lo:hi], stamps.NS_PER_S)
            for name, col in zip(self.names, self.cols):
                rec[name] = col[lo:hi]
            raw, size = buf.tobytes(), self.dtype.itemsize
            out = [raw[q:q + size] for q in range(0, len(raw), size)]
            if out[0] == self.packer(lo) and out[-1] == self.packer(hi - 1):
                return out
            self.cols = None
        return [self.packer(j) for j in range(lo, hi)]


def _raw_publisher(pub):
    """fn(list of bytes) publishing each as raw CDR. rclpy's ``Publisher.publish`` enters
    the handle's context and type-checks once per message (half its ~3 us); here that is
    done once per batch through the C publisher's ``publish_raw`` (rclpy Jazzy's private
    attribute; without it, plain ``publish``)."""
    c_pub = getattr(pub, '_Publisher__publisher', None)
    raw = getattr(c_pub, 'publish_raw', None)
    if raw is None:
        def publish_all(msgs):
            for b in msgs:
                pub.publish(b)
        return publish_all

    def publish_all(msgs):
        with pub.handle:
            for b in msgs:
                raw(b)
    return publish_all


class BridgePass(Node):
    """Declares the table's parameters, then publishes passes from :meth:`run`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.cfg = cfg = self._declare_parameters()
        self.route, self.scenarios = None, None
        try:
            if cfg['route_file']:
                self.route = rt.load_route(cfg['route_file'], cfg)
                route_sim.check(cfg, self.route)
            else:
                self.scenarios = sim.build_scenarios(cfg)
            self.vehicle = sim.build_vehicle(cfg)
        except ValueError as e:   # the route file; cross-parameter checks of the physics
            raise ConfigError(str(e)) from None
        if self.route is not None and cfg['registry_out']:
            try:
                rt.write_registry(self.route, cfg['registry_out'])
            except OSError as e:
                raise ConfigError(f'registry_out={cfg["registry_out"]!r}: cannot write it '
                                  f'({e.strerror})') from None
        self.n_passes = len(cfg['speeds'])
        self.fs = topics.SAMPLE_RATE_HZ
        self.rate_factor = cfg['real_time_factor'] or cfg['lossless_rate_factor']
        self.offsets_m = sim.lateral_offsets_m(cfg)
        self.biases_m = sim.position_biases_m(cfg)
        self.pub_modes = self.create_publisher(
            topics.message_class(topics.BRIDGE_MODES.type_name), topics.BRIDGE_MODES_TOPIC,
            qos.profile_for(topics.BRIDGE_MODES))
        keys = [s for s in ('body', 'axle', 'rear_body', 'rear_axle')
                if s in self._imu_streams()]
        keys += ['position'] if cfg['publish_position'] else []
        keys += ['fix'] if cfg['fix_rate_hz'] > 0 else []
        keys += ['temperature'] if cfg['weather_enable'] else []
        self.weather = sim.pass_weather(cfg)
        self.thermometer = temperature.TemperatureCdrWriter(topics.TEMPERATURE_FRAME_ID)
        self.pubs = {}
        for key in keys:
            rel, spec, _ = _STREAM_TOPICS[key]
            self.pubs[key] = self.create_publisher(topics.message_class(spec.type_name), rel,
                                                   qos.profile_for(spec))
        self.topic_of = {key: pub.topic_name for key, pub in self.pubs.items()}
        self.published = {self.topic_of[k]: 0 for k in keys}
        self.published[topics.BRIDGE_MODES_TOPIC] = 0
        self.dropped = {self.topic_of[k]: 0 for k in keys if k not in ('position', 'fix', 'temperature')}
        self.pos_writers = {}   # frame_id (bridge id) -> PositionCdrWriter
        self.fix_writer = navsat.FixCdrWriter(topics.FIX_FRAME_ID, cfg['fix_noise_m'] or None)
        self.passes = []
        self.all_acked = True
        self.late_s_max = 0.0

    def _imu_streams(self):
        v = self.vehicle
        model = self.cfg['vehicle_model']
        if model == 'sprung_mass':
            return ('axle',)
        if model == 'half_car' or getattr(v, 'n_axles', 1) == 2:
            return ('body', 'axle', 'rear_body', 'rear_axle')
        return ('body', 'axle')

    def _declare_parameters(self) -> dict:
        overrides = self._parameter_overrides
        raw = {name: o.value for name, o in overrides.items()}
        cfg = validate(raw)
        for p in PARAMS:
            self.declare_parameter(p.name, cfg[p.name], descriptor(p), ignore_override=True)
        return cfg

    # -- run ------------------------------------------------------------------------

    def _publish_modes(self, freqs, bridge_id: str = '') -> None:
        self.pub_modes.publish(modes.build_bridge_modes(freqs, bridge_id))
        self.published[topics.BRIDGE_MODES_TOPIC] += 1

    def _publish_route_modes(self, k: int) -> dict:
        """One latched message per bridge (all of them: the history then holds the set)."""
        by_id = route_sim.bridge_frequencies_hz(self.cfg, self.route, k)
        for bridge_id, freqs in by_id.items():
            self._publish_modes(freqs, bridge_id)
        return by_id

    def _log_route(self, by_id: dict) -> None:
        log = self.get_logger()
        for b, p in zip(self.route.bridges, rt.places(self.route)):
            log.info(f'route bridge {b.id!r}: L = {b.span_m:g} m at {p.s_entry_m:g} m, entry '
                     f'{p.entry[0]:.6f}, {p.entry[1]:.6f}, f1 = {by_id[b.id][0]:.3f} Hz')

    def run(self) -> int:
        cfg, log = self.cfg, self.get_logger()
        t_wall0, cpu0 = time.monotonic(), time.process_time()
        modes_by_id = None
        if self.route is not None:
            modes_by_id = self._publish_route_modes(0)
            freqs = modes_by_id[self.route.bridges[0].id]
            self._log_route(modes_by_id)
        else:
            freqs = sim.bridge_frequencies_hz(self.scenarios[0])
            self._publish_modes(freqs)
            log.info(f'bridge {cfg["bridge_id"]!r}: L = {cfg["bridge_length_m"]:g} m, crack '
                     f'depth {cfg["crack_depth_per_pass"][0]:g} at {cfg["crack_location"]:g} L, '
                     'f1..f3 = ' + ', '.join(f'{f:.3f}' for f in freqs[:3]) + ' Hz')
        ns = self.get_namespace()
        r = self.route   # a route's speeds are its own where it gives them, else these
        own = r is not None and bool(r.speed_mps or r.speed_range_mps or all(
            b.speed_mps or b.speed_range_mps for b in r.bridges))
        speeds = ("the route's speeds" if own
                  else ', '.join(f'{v:g}' for v in cfg['speeds']) + ' m/s')
        log.info(f'{self.n_passes} pass(es) at {speeds}, pacing '
                 + (f'x{cfg["real_time_factor"]:g} real time' if cfg['real_time_factor']
                    else f'as fast as lossless (x{self.rate_factor:g} real time)')
                 + f', vehicle {cfg["vehicle_model"]} in namespace {ns!r}')
        origin_ns = time.time_ns() if cfg['stamp_origin'] == 'wall' else 0
        origin_ns += int(round(sim.stamp_floor_s(cfg) * 1e9))
        next_start_ns = 0  # sim-time ns of the next pass's first sample
        for k in range(self.n_passes):
            t = time.monotonic()
            if self.route is not None:
                rp = route_sim.simulate_route_pass(cfg, self.route, k, self.offsets_m[k])
                data, what = rp.data, 'route, v = ' + ', '.join(
                    f'{seg.speed_mps:.3g}' for seg in rp.segments)
            else:
                sc = self.scenarios[k]
                data, what = sim.simulate_pass(sc), f'v = {sc.speed_mps:g}'
            log.info(f'pass {k + 1}/{self.n_passes}: {what} m/s, '
                     f'{len(data.t_s)} samples ({len(data.t_s) / self.fs:.2f} s), '
                     f'simulated in {time.monotonic() - t:.2f} s')
            if k == 0 and not self._wait_for_subscribers():
                return EXIT_NO_SUBSCRIBERS
            if k > 0 and cfg['real_time_factor'] > 0:
                time.sleep(cfg['pass_gap_s'] / cfg['real_time_factor'])
            if not rclpy.ok():
                return EXIT_INTERRUPTED
            start_ns = origin_ns + (sim.weather_start_ns(cfg, k) if cfg['stamp_origin'] == 'weather'
                                    else next_start_ns)
            if self.route is not None:
                if k > 0 and (route_sim.crack_depths(self.route, k)
                              != route_sim.crack_depths(self.route, k - 1)):
                    modes_by_id = self._publish_route_modes(k)
                    log.info(f'pass {k + 1}: a bridge changed (crack depths '
                             f'{route_sim.crack_depths(self.route, k)})')
                plan = route_sim.plan_route_streams(cfg, self.route, rp, k, start_ns,
                                                    self.biases_m[k], self.offsets_m[k])
                entry = {'index': k, 'n_samples': len(data.t_s),
                         'bridges': route_sim.segment_summary(rp, start_ns)}
            else:
                depths = cfg['crack_depth_per_pass']
                if k > 0 and self.weather:   # every pass its own bridge: the air temperature's
                    self._publish_modes(sim.bridge_frequencies_hz(sc))
                    log.info(f'pass {k + 1}: day {self.weather[k][0]:.2f}, air '
                             f'{self.weather[k][1]:.1f} C, crack depth {depths[k]:g}')
                elif k > 0 and depths[k] != depths[k - 1]:   # latched: the last one is in effect
                    modes_now = sim.bridge_frequencies_hz(sc)
                    self._publish_modes(modes_now)
                    log.info(f'pass {k + 1}: bridge changed (crack depth '
                             f'{cfg["crack_depth_per_pass"][k]:g}), f1 = {modes_now[0]:.3f} Hz')
                plan = sim.plan_streams(cfg, data, k, start_ns, self.biases_m[k],
                                        self.offsets_m[k])
                entry = self._pass_entry(k, sc, data, start_ns)
            entry.update(lateral_offset_m=self.offsets_m[k], position_bias_m=self.biases_m[k],
                         t_start=stamps.ns_to_s(start_ns))
            self._publish_pass(k, data, plan, entry)
            next_start_ns = sim.next_pass_start_ns(cfg, next_start_ns, len(data.t_s))
        summary = {
            'node': NODE_NAME, 'done': True, 'namespace': ns,
            'vehicle': {'model': cfg['vehicle_model'],
                        'wheelbase_m': (cfg['wheelbase_m'] if len(self._imu_streams()) == 4
                                        else None),
                        'imu_streams': list(self._imu_streams())},
            'published': self.published,
            'dropped': self.dropped, 'passes': self.passes, 'all_acked': self.all_acked,
            'real_time_factor': cfg['real_time_factor'], 'rate_factor': self.rate_factor,
            'max_lag_s': round(self.late_s_max, 4),
            'wall_s': round(time.monotonic() - t_wall0, 3),
            'cpu_s': round(time.process_time() - cpu0, 3),
            'bridge_modes_hz': freqs,
        }
        if modes_by_id is not None:
            summary['bridge_modes_by_id'] = modes_by_id
        log.info('done: published ' + ', '.join(f'{n} on {t}' for t, n in self.published.items()))
        print(json.dumps(summary), flush=True)
        return EXIT_OK

    def _wait_for_subscribers(self) -> bool:
        cfg, log = self.cfg, self.get_logger()
        need, timeout = cfg['min_subscribers'], cfg['wait_for_subscribers_s']
        deadline, announced = time.monotonic() + timeout, False

        def missing():
            return {p.topic_name: p.get_subscription_count() for p in self.pubs.values()
                    if p.get_subscription_count() < need}
        while missing() and time.monotonic() < deadline and rclpy.ok():
            if not announced:
                log.info(f'waiting up to {timeout:g} s for {need} subscriber(s) on '
                         + ', '.join(missing()))
                announced = True
            time.sleep(0.02)
        lacking = missing()
        if lacking:
            detail = ', '.join(f'{t} has {n}' for t, n in lacking.items())
            if not cfg['publish_without_subscribers']:
                log.error(f'no subscribers after {timeout:g} s ({detail}); exiting '
                          '(set publish_without_subscribers:=true to publish anyway)')
                return False
            log.warn(f'publishing without subscribers ({detail})')
        else:
            time.sleep(cfg['settle_s'])  # reader side of discovery may lag the writer side
        return True

    def _packer(self, st: sim.Stream):
        """fn(j) -> CDR bytes of message j of a stream (the writers of cp_msgs_py)."""
        if st.kind in ('z', 'xyz'):
            w = imu.ImuCdrWriter(_STREAM_TOPICS[st.key][2], st.noise_var)
            s = st.stamps_ns
            if st.kind == 'z':
                pack, (z,) = w.pack, st.values
                return lambda j: pack(s[j], z[j])
            pack, (fx, fy, fz) = w.pack_vector, st.values
            return lambda j: pack(s[j], fx[j], fy[j], fz[j])
        if st.kind == 'position':
            frame_id = st.info.get('frame_id', self.cfg['bridge_id'])
            if frame_id not in self.pos_writers:
                self.pos_writers[frame_id] = position.PositionCdrWriter(frame_id)
            pack, s, (x,) = self.pos_writers[frame_id].pack, st.stamps_ns, st.values
            return lambda j: pack(s[j], x[j])
        if st.kind == 'temperature':
            pack, s, (c,) = self.thermometer.pack, st.stamps_ns, st.values
            return lambda j: pack(s[j], c[j])
        pack, s, (lat, lon) = self.fix_writer.pack, st.stamps_ns, st.values
        return lambda j: pack(s[j], lat[j], lon[j])

    def _prepacked(self, st: sim.Stream) -> PrePacked:
        # the writer sends z + g (REP-145 specific force): the columns as sent
        return PrePacked(st.kind, self._packer(st), st.stamps_ns, sim.sent_columns(st))

    def _pass_entry(self, k: int, sc, data: sim.PassData, start_ns: int) -> dict:
        """The summary's facts of a single-bridge pass: speed, crack, entry and exit stamps."""
        x, L = np.asarray(data.x_m), sc.bridge.length_m
        enter = int(np.argmax(x >= 0.0)) if (x >= 0.0).any() else None
        exit_ = int(np.argmax(x > L)) if (x > L).any() else None

        def grid_s(i):
            return stamps.ns_to_s(start_ns + i * topics.SAMPLE_PERIOD_NS)
        return {'index': k, 'speed_mps': sc.speed_mps, 'n_samples': len(data.t_s),
                'crack_depth': self.cfg['crack_depth_per_pass'][k],
                **(dict(zip(('day_of_year', 'temperature_c'), self.weather[k])) if self.weather else {}),
                't_enter': grid_s(enter) if enter is not None else None,
                't_exit': grid_s(exit_) if exit_ is not None else None}

    def _publish_pass(self, k: int, data: sim.PassData, plan: list, entry: dict) -> None:
        cfg, log = self.cfg, self.get_logger()
        n = len(data.t_s)
        # (publish fn, pre-packed CDR bytes, instants, count); the hot loop only publishes
        work = [(_raw_publisher(self.pubs[st.key]), self._prepacked(st), st.t_s, len(st.t_s))
                for st in plan]
        cursor = [0] * len(work)
        factor = self.rate_factor
        max_batch = max(1, qos.IMU_DEPTH // 4)  # never more than a quarter of the history
        period = cfg['batch_period_s']
        t_end = float(data.t_s[-1]) if n else 0.0
        t0, cpu0 = time.monotonic(), time.process_time()
        next_log = t0 + 5.0
        while True:
            now = time.monotonic()
            sim_due = (now - t0) * factor
            pending = False
            for w, (publish_all, packed, t_s, m) in enumerate(work):
                i = cursor[w]
                if i >= m:
                    continue
                lag = (now - t0) - t_s[i] / factor
                if lag > self.late_s_max:
                    self.late_s_max = lag
                due = min(m, int(np.searchsorted(t_s, sim_due, side='right')), i + max_batch)
                j = i
                while j < due:
                    base, chunk = packed.chunk_at(j)
                    stop = min(due, base + len(chunk))
                    publish_all(chunk[j - base:stop - base])
                    j = stop
                cursor[w] = due
                pending |= due < m
            if now >= next_log:
                log.info(f'pass {k + 1}: {100 * min(sim_due, t_end) / max(t_end, 1e-9):.0f} % '
                         f'(x = {float(np.interp(sim_due, data.t_s, data.x_m)):.2f} m)')
                next_log = now + 5.0
            if not pending or not rclpy.ok():
                break
            next_t = min(t_s[cursor[w]] for w, (_, _, t_s, m) in enumerate(work)
                         if cursor[w] < m)
            time.sleep(max(0.0, min(period, t0 + next_t / factor - time.monotonic() + period)))
        wall, cpu = time.monotonic() - t0, time.process_time() - cpu0
        counts, dropped = {}, {}
        for st, c in zip(plan, cursor):
            topic = self.topic_of[st.key]
            counts[topic] = counts.get(topic, 0) + c   # a route: one position stream per bridge
            self.published[topic] += c
            if topic in self.dropped:
                self.dropped[topic] += st.n_dropped
                dropped[topic] = st.n_dropped
        acked = self._wait_acked()
        self.passes.append(dict(entry, wall_s=round(wall, 3), cpu_s=round(cpu, 3), acked=acked,
                                published=counts, dropped=dropped))
        log.info(f'pass {k + 1} published in {wall:.2f} s (x{n / self.fs / max(wall, 1e-9):.2f} '
                 'real time): ' + ', '.join(f'{c} on {t}' for t, c in counts.items())
                 + ('' if acked else '; NOT all acknowledged'))

    def _wait_acked(self) -> bool:
        timeout = Duration(seconds=self.cfg['ack_timeout_s'])
        ok = True
        for pub in self.pubs.values():
            if pub.get_subscription_count() and not pub.wait_for_all_acked(timeout):
                self.get_logger().warn(f'{pub.topic_name}: not all messages acknowledged '
                                       f'within {self.cfg["ack_timeout_s"]:g} s')
                ok = False
        self.all_acked &= ok
        return ok


def main(args=None) -> int:
    code = check_ros_args(args, NODE_NAME, usage())
    if code is not None:
        return code
    try:
        rclpy.init(args=args)
    except Exception as e:  # e.g. a malformed --ros-args / params file
        print(f'{NODE_NAME}: error: {e}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    node = None
    code = EXIT_OK
    try:
        node = BridgePass()
        code = node.run()
    except ConfigError as e:
        print(f'{NODE_NAME}: error: {e}', file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_INTERRUPTED
    except Exception as e:  # one actionable line; CP_TRACEBACK=1 shows the traceback
        if not rclpy.ok():
            # Ctrl-C: rclpy's handler shuts the context down, and a publish under way then
            # fails ("publisher's context is invalid") before the KeyboardInterrupt arrives
            code = EXIT_INTERRUPTED
        else:
            if os.environ.get('CP_TRACEBACK'):
                raise
            print(f'{NODE_NAME}: error: {type(e).__name__}: {e} (CP_TRACEBACK=1 for details)',
                  file=sys.stderr, flush=True)
            code = EXIT_FAILED
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
