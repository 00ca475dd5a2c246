"""`ros2 run cp_estimator estimator` — the live node.

Vehicles are namespaces (contract v2): per vehicle it subscribes to the body and axle IMU
streams (rear_body / rear_axle of a two-axle vehicle), vehicle/position and vehicle/fix (used
with a bridge registry, gnss.registry_file), cuts crossings with one shared-code
`CrossingSegmenter` per vehicle (vehicles.Fleet, what replay uses), runs the shared
`monitor.BridgeMonitor` on each (what replay runs: the crossing's analysis, then the fusion of
all crossings of all vehicles per bridge), and publishes per crossing a Float64 on
/cp/bridge_frequency (valid crossings only), a DiagnosticArray on /cp/crossing_report (with
vehicle_id; a two-axle vehicle's f_residual_hz, residual_valid, tau_s) and then the fused state
of every bridge on /cp/bridge_state (transient local: a late subscriber gets the latest).
The crossing report goes out before the fusion runs, so its latency does not include it.
With `state_file` the fused state is written after every crossing and read back at start.

Alarms (fusion/alarm.py): the bridge state's `alarm` is latched (raised / acknowledged) over
the fusion's raw test (`alarm_test`); a change of it is logged, recorded in report_jsonl
("kind": "alarm_event") and carried by that bridge's status (`alarm_event_from/_to/_cause`).
An operator acknowledges or clears it on /cp/alarm_command (std_msgs/String, JSON
{"bridge_id", "action"}: cp_msgs_py.alarm); a command that is malformed or that the alarm does
not allow is logged in one line and changes nothing. vehicle/temperature readings (per
vehicle) give each crossing report its `temperature_c` (else `temperature.file`).

Which vehicles: `vehicles` (default [''], the vehicle without a namespace) are subscribed at
start; with `discover_vehicles` (default true) every other namespace whose topics match
cp_msgs_py.topics.parse_vehicle_topic is subscribed when it appears in the graph (checked once
a second). Two publishers on one IMU topic (two devices, or a replayed bag beside the live
vehicle) are reported - a warning in the log and the vehicle's next crossing invalid with the
reason - never silently mixed.

Throughput: the IMU topics carry 2 x 2000 msg/s. They are taken as raw CDR bytes and only the
stamp and the linear_acceleration vector are read (cp_msgs_py's fixed-offset extractor: one
unpack of three doubles), so a message costs one callback and a struct unpack, on the events
executor (cp_msgs_py.rx, measured ~4x less CPU per message than the default executor).
"""
import json
import sys
import time

import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import Imu, NavSatFix, Temperature
from geometry_msgs.msg import PointStamped

from cp_msgs_py import qos, topics
from cp_msgs_py.alarm import parse_alarm_command
from cp_msgs_py.imu import imu_stamp_xyz_cdr
from cp_msgs_py.navsat import parse_fix_cdr
from cp_msgs_py.position import parse_position_cdr
from cp_msgs_py.temperature import parse_temperature_cdr
from cp_msgs_py.report import build_bridge_frequency, build_bridge_state, build_crossing_report
from cp_msgs_py.cli import check_ros_args, usage_from_table
from cp_msgs_py.rx import make_executor
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64, String

from cp_estimator.crossing.analysis import event_text, report_line, state_report_line
from cp_estimator.estimator_config import NODE_NAME, NODE_PARAMS, build_configs, parameter_table
from cp_estimator.fusion.monitor import BridgeMonitor, event_json, jsonable, state_json, warm_up
from cp_estimator.nodes.resident_heap import keep_heap_resident
from cp_estimator.crossing.vehicles import Fleet, StreamClock

class ParameterError(Exception):
    pass


class Estimator(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        values = {}
        try:
            for spec in parameter_table():
                values[spec.name] = self.declare_parameter(
                    spec.name, spec.default, ParameterDescriptor(description=spec.description)).value
            for name, (default, description) in NODE_PARAMS.items():
                self.declare_parameter(name, default, ParameterDescriptor(description=description))
        except InvalidParameterTypeException as exc:
            # rclpy's text: "Trying to set parameter 'x' to 'v' of type 'STRING', expecting type 'DOUBLE': x"
            raise ParameterError(str(exc).rsplit(": ", 1)[0]) from None
        declared = set(values) | set(NODE_PARAMS) | {"use_sim_time",
                                                                            "start_type_description_service"}
        unknown = sorted(set(getattr(self, "_parameter_overrides", {})) - declared)
        if unknown:
            raise ParameterError(f"unknown parameter '{unknown[0]}' for the estimator "
                                 f"(see config/estimator.yaml for the known ones)")
        try:
            self.config = build_configs(values)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.idle_timeout_s = float(self.get_parameter("idle_timeout_s").value)
        if not self.idle_timeout_s > 0:
            raise ParameterError(f"idle_timeout_s={self.idle_timeout_s}: must be > 0 s")
        try:
            heap = keep_heap_resident(self.get_parameter("heap_reserve_mb").value)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.report_path = self.get_parameter("report_jsonl").value
        # per vehicle, stream -> time.monotonic() of its last message: the segmenters take a
        # stream for stopped only once it is also silent (late DDS repairs hold a topic back)
        self.stream_clock = StreamClock(time.monotonic)
        self.fleet = Fleet(self.config.segmenter, self.config.registry, silence=self.stream_clock.silence_of,
                           wheelbase_of=self.config.vehicles.wheelbase_of)
        state_path = self.get_parameter("state_file").value
        try:
            self.monitor = BridgeMonitor.from_config(self.config, state_path)
        except ValueError as exc:
            raise ParameterError(f"state_file: {exc}") from None
        # before subscribing: the first crossing's report should not pay for first calls
        warm_s, _ = warm_up(self.config.pipeline, self.config.fusion, self.config.segmenter.wheelbase_m,
                         self.config.segmenter.sample_rate_hz or topics.SAMPLE_RATE_HZ)
        self.counts = {"body": 0, "axle": 0, "rear_body": 0, "rear_axle": 0, "position": 0, "fix": 0,
                       "temperature": 0, "reports": 0}
        # the same per vehicle ({vehicle_id: {stream: n}}, printed as received["by_vehicle"])
        self.vehicle_counts = {}
        self.last_message = time.monotonic()
        self.processing_ms = []        # per crossing: cut / analysis (publish) / fusion, ms (see _publish)
        self._subscribed = {}          # topic -> (vehicle_id, stream)
        self._multi_publisher_warned = set()

        self.freq_pub = self.create_publisher(Float64, topics.BRIDGE_FREQUENCY_TOPIC, qos.results_qos())
        self.report_pub = self.create_publisher(DiagnosticArray, topics.CROSSING_REPORT_TOPIC, qos.results_qos())
        self.state_pub = self.create_publisher(DiagnosticArray, topics.BRIDGE_STATE_TOPIC, qos.state_qos())
        if self.monitor.restored:
            states = self.monitor.states()
            self.get_logger().info(f"continuing from {state_path}: " + "; ".join(
                state_report_line(s) for s in states))
            if states:
                self.state_pub.publish(build_bridge_state(states))
        self.create_subscription(String, topics.ALARM_COMMAND_TOPIC, self._on_alarm_command,
                                 qos.profile_for(topics.ALARM_COMMAND))
        vehicles = [str(v).strip("/") for v in self.get_parameter("vehicles").value]
        self.discover = bool(self.get_parameter("discover_vehicles").value)
        for vehicle_id in vehicles:
            for stream in topics.VEHICLE_STREAMS:
                self._subscribe(vehicle_id, stream)
        self.create_timer(0.1, self._on_timer)
        self.create_timer(1.0, self._on_graph)
        bridges = ", ".join(f"{k} ({v:g} m)" for k, v in self.config.segmenter.bridge_lengths_m.items())
        self.get_logger().info(f"estimating CP response for bridges: {bridges}; "
                               f"formula {self.config.pipeline.formula}, "
                               f"derivative cut-off {self.config.pipeline.derivative.cutoff_hz:g} Hz; "
                               f"{heap}; analysis warmed up in {warm_s * 1e3:.0f} ms")
        vehicles = self.config.vehicles
        if vehicles.entries:
            self.get_logger().info(f"vehicle registry {vehicles.path}: "
                                   f"{', '.join(repr(v) for v in vehicles.entries)}; any other vehicle: "
                                   "the vehicle.* defaults")

    def _subscribe(self, vehicle_id, stream):
        topic = topics.vehicle_topic(stream, vehicle_id)
        if topic in self._subscribed:
            return
        self._subscribed[topic] = (vehicle_id, stream)
        vehicle = self.fleet.vehicle(vehicle_id)
        if stream in topics.IMU_STREAMS:
            self.create_subscription(Imu, topic, self._imu_callback(vehicle, stream), qos.imu_qos(), raw=True)
        elif stream == "position":
            self.create_subscription(PointStamped, topic, self._position_callback(vehicle), qos.position_qos(),
                                     raw=True)
        elif stream == "fix":
            self.create_subscription(NavSatFix, topic, self._fix_callback(vehicle), qos.fix_qos(), raw=True)
        elif stream == "temperature":
            self.create_subscription(Temperature, topic, self._temperature_callback(vehicle),
                                     qos.profile_for(topic), raw=True)

    def _on_graph(self):
        """New vehicles from the graph; two publishers on one IMU topic reported."""
        names = self.get_topic_names_and_types()
        for name, _ in names:
            parsed = topics.parse_vehicle_topic(name)
            if parsed is None:
                continue
            if self.discover:
                self._subscribe(*parsed)
            if parsed[1] in topics.IMU_STREAMS and name in self._subscribed:
                n = self.count_publishers(name)
                if n > 1:
                    problem = (f"{n} publishers on {name}: samples of different devices would be "
                               f"mixed (crossing not analysed)")
                    self.fleet.vehicle(parsed[0]).segmenter.stream_problems[parsed[1]] = problem
                    if name not in self._multi_publisher_warned:
                        self._multi_publisher_warned.add(name)
                        self.get_logger().warning(problem)
                else:
                    self._multi_publisher_warned.discard(name)

    def _vehicle_counts(self, vehicle):
        return self.vehicle_counts.setdefault(vehicle.vehicle_id, {})

    def _imu_callback(self, vehicle, stream):
        add = vehicle.segmenter.add_imu
        counts = self.counts
        mine = self._vehicle_counts(vehicle)
        mine[stream] = 0
        heard = self.stream_clock.of(vehicle.vehicle_id)
        monotonic = time.monotonic

        def callback(raw):
            stamp_ns, x, y, z = imu_stamp_xyz_cdr(raw)
            # heard before it is added: adding it may decide whether a stream has stopped
            heard[stream] = now = monotonic()
            add(stream, stamp_ns, (x, y, z))
            counts[stream] += 1
            mine[stream] += 1
            # any stream counts as alive: under load the executor may run seconds behind,
            # and a backlog of IMU samples is not silence
            self.last_message = now
        return callback

    def _position_callback(self, vehicle):
        mine = self._vehicle_counts(vehicle)
        mine["position"] = 0
        heard = self.stream_clock.of(vehicle.vehicle_id)

        def callback(raw):
            t0 = time.perf_counter()
            sample = parse_position_cdr(raw)
            self.counts["position"] += 1
            mine["position"] += 1
            heard["position"] = self.last_message = time.monotonic()
            self._publish(vehicle.add_position(sample.stamp_ns, sample.bridge_id, sample.x_m), t0)
        return callback

    def _fix_callback(self, vehicle):
        mine = self._vehicle_counts(vehicle)
        mine["fix"] = 0
        heard = self.stream_clock.of(vehicle.vehicle_id)

        def callback(raw):
            fix = parse_fix_cdr(raw)
            self.counts["fix"] += 1
            mine["fix"] += 1
            # not 'position': the fit's positions come late by design (the segmenter holds the
            # IMU samples for them), and never between two fixes
            heard["fix"] = self.last_message = time.monotonic()
            self._publish(vehicle.add_fix(fix.stamp_ns, fix.latitude_deg, fix.longitude_deg, fix.status))
        return callback

    def _temperature_callback(self, vehicle):
        mine = self._vehicle_counts(vehicle)
        mine["temperature"] = 0

        def callback(raw):
            try:
                reading = parse_temperature_cdr(raw)
            except ValueError as exc:
                self.get_logger().warning(f"{topics.vehicle_topic('temperature', vehicle.vehicle_id)}: "
                                          f"unreadable message ignored ({exc})")
                return
            self.counts["temperature"] += 1
            mine["temperature"] += 1
            # not heard as a stream the segmenter waits for: a thermometer may be slow or absent
            self.monitor.temperature.add_reading(vehicle.vehicle_id, reading.stamp_ns * 1e-9,
                                                 reading.temperature_c)
        return callback

    def _on_alarm_command(self, msg):
        """An operator's acknowledge / clear: the event logged, recorded and published with
        the bridge states; a bad command is one line in the log and changes nothing."""
        try:
            bridge_id, action = parse_alarm_command(msg)
            self.monitor.command(bridge_id, action, time.time())
        except ValueError as exc:
            self.get_logger().warning(f"{topics.ALARM_COMMAND_TOPIC}: {exc}; nothing changed")
            return
        self._alarm_events()
        self.state_pub.publish(build_bridge_state(self.monitor.states()))

    def _alarm_events(self, alive=True):
        """The monitor's alarm events of its last step: report_jsonl and the log."""
        for event in self.monitor.events:
            self._record(event_json(event))
            if alive:
                self.get_logger().warning(event_text(event))
            else:
                print(f"[estimator] {event_text(event)}", flush=True)

    def _on_timer(self):
        idle = time.monotonic() - self.last_message > self.idle_timeout_s
        self._publish(self.fleet.poll(idle=idle))

    def _publish(self, segments, t_received=None):
        """Analyse, publish, then record and log; at shutdown (SIGINT) the rclpy context is
        gone, and the crossing cut short by it must still reach report_jsonl and the log.
        The crossing report goes out first, the fused bridge state (slower: a bootstrap) after.
        ``t_received``: perf_counter() when the position message that closed the crossing was
        taken; the node's share of the exit-to-report latency is kept per crossing
        (``processing_ms`` in the exit line: cut, analysis - of which publish: record, log and
        publish the report -, fusion)."""
        for segment in segments:
            t_analyse = time.perf_counter()
            outcome = self.monitor.analyse(segment)
            t_analysed = time.perf_counter()
            report = outcome.report
            self.counts["reports"] += 1
            line = {"kind": "crossing", **{k: jsonable(v) for k, v in report.to_dict().items()}}
            alive = rclpy.ok()
            for text in self.monitor.calibration_log:   # one line per vehicle whose calibration changed
                if alive:
                    self.get_logger().info(text)
                else:
                    print(f"[estimator] {text}", flush=True)
            stamp_ns = int(round(segment.t_exit_s * 1e9)) if segment.t_exit_s == segment.t_exit_s else 0
            if not alive:
                self._record(line)
                print(f"[estimator] {report_line(report)} (not published: shutting down)", flush=True)
            else:
                # the report first, then the file and the log line: they went first and the
                # live 'publish' share was 1-3 ms (json and file: 0.25 ms of it in-process)
                self.report_pub.publish(build_crossing_report([report], stamp_ns=stamp_ns))
                if report.valid:
                    self.freq_pub.publish(build_bridge_frequency(report.f_cp_hz))
                self._record(line)
                # two call sites: rclpy's logger refuses a second severity at one call site
                if report.valid:
                    self.get_logger().info(report_line(report))
                else:
                    self.get_logger().warning(report_line(report))
            t_published = time.perf_counter()
            state = self.monitor.fuse(outcome.evidence, report.extra["temperature_c"],
                                      report.extra["temperature_source"])
            timing = {"analysis": t_published - t_analyse, "publish": t_published - t_analysed,
                      "fusion": time.perf_counter() - t_published}
            if t_received is not None:
                timing["cut"] = t_analyse - t_received
                t_received = None   # a second segment of the same call waited for the first
            self.processing_ms.append({k: round(v * 1e3, 2) for k, v in timing.items()})
            self._record(state_json(state))
            if not alive:
                print(f"[estimator] {state_report_line(state)}", flush=True)
                self._alarm_events(alive=False)
                continue
            self._alarm_events()
            self.get_logger().info(state_report_line(state))
            self.state_pub.publish(build_bridge_state(self.monitor.states(), stamp_ns=stamp_ns))

    def _record(self, line: dict):
        if self.report_path:
            with open(self.report_path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(line) + "\n")

    def finish(self):
        """Close what is open (reported as cut short) and print the message counts as one JSON
        line on stdout, ``{"node": "estimator", "received": {...}, "processing_ms": [...]}``, for
        benches and tests: the totals per stream and "reports", "by_vehicle": {vehicle_id:
        {stream: n}}, and per crossing the node's time from the closing message to the report
        (cut, analysis) and the fusion after it."""
        try:
            self._publish(self.fleet.flush())
        finally:
            received = {**self.counts, "by_vehicle": self.vehicle_counts}
            print(json.dumps({"node": "estimator", "received": received,
                              "processing_ms": self.processing_ms}), flush=True)


def usage() -> str:
    rows = [(spec.name, spec.default, spec.description) for spec in parameter_table()]
    rows += [(name, default, description)
             for name, (default, description) in NODE_PARAMS.items()]
    return usage_from_table("ros2 run cp_estimator estimator", rows)


def main(args=None):
    code = check_ros_args(args, NODE_NAME, usage())
    if code is not None:
        return code
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rcl refuses the arguments
        print(f"estimator: error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    node = None
    try:
        # numpy's lazy submodules the analysis touches when first used (~25 ms): paid here,
        # not in the latency of the first crossing (scipy comes with the analysis modules)
        import numpy.fft, numpy.ma  # noqa: F401,E401
        node = Estimator()
        executor = make_executor()
        executor.add_node(node)
        # spin_once in a loop: EventsExecutor.spin() dispatched nothing to raw subscriptions here.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ParameterError as exc:
        print(f"estimator: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.finish()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
