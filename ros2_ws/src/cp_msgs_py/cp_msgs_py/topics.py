"""The interface contract of DESIGN.md as code: topic names, types, frames, rates.

This module is the ONLY place that spells the topic names; every node, test, recorder
and replay imports them from here.

Clock convention (binding for every publisher of the contract topics)
---------------------------------------------------------------------
Header stamps are the **sample times on the simulation clock**, not the wall time at
which a message happened to be sent:

* ``stamp = stamp_origin + t_run``, where ``t_run`` is the simulated time in seconds
  since the start of the *run* (the first sample of the first pass has ``t_run = 0``).
  Consecutive passes of one run continue the same clock (pass k starts a gap after
  pass k-1 ends), so stamps increase monotonically over a whole run and crossings are
  told apart by ``/vehicle/position`` (``point.x`` from < 0 to > bridge length), never
  by a stamp reset.
* ``stamp_origin`` is 0 by default (stamps then read as "seconds of sim time"; a run is
  bit-for-bit reproducible whatever the real-time factor). The simulator's parameter
  ``stamp_origin:=wall`` sets it to the wall time at the start of the run instead; at
  real-time factor 1 the stamps then track wall time, at any other factor they keep
  the exact 2 kHz spacing and drift from the wall clock by design.
* Body and axle samples of the same instant carry the SAME stamp, in integer
  nanoseconds (``k * SAMPLE_PERIOD_NS`` for sample k), so they can be paired exactly.
  Position messages are stamped on the same grid (every
  ``POSITION_DECIMATION``-th IMU sample).
* Report times (``t_enter``, ``t_exit``) are seconds on the same clock as the stamps.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

# --- physical constants and rates ------------------------------------------------------

#: m/s^2, the ISO 80000 standard acceleration of gravity (REP-145 specific force at rest).
STANDARD_GRAVITY = 9.80665

#: Hz, IMU sample rate of both accelerometers (the paper's 2000 Hz).
SAMPLE_RATE_HZ = 2000.0
#: ns between two IMU samples; stamps are integer multiples of this (plus the origin).
SAMPLE_PERIOD_NS = 500_000
#: one position message every this many IMU samples (2000 / 10 = 200 Hz >= 100 Hz).
POSITION_DECIMATION = 10
#: Hz, /vehicle/position rate.
POSITION_RATE_HZ = SAMPLE_RATE_HZ / POSITION_DECIMATION

# --- identifiers ---------------------------------------------------------------------

#: default bridge id: header.frame_id of /vehicle/position and name of report statuses.
DEFAULT_BRIDGE_ID = 'sim_bridge'
#: header.frame_id of /vehicle/body/imu.
BODY_IMU_FRAME_ID = 'vehicle_body_imu'
#: header.frame_id of /vehicle/axle/imu.
AXLE_IMU_FRAME_ID = 'vehicle_axle_imu'
#: header.frame_id of the two-axle vehicle's rear body and rear axle IMUs (contract v2).
REAR_BODY_IMU_FRAME_ID = 'vehicle_rear_body_imu'
REAR_AXLE_IMU_FRAME_ID = 'vehicle_rear_axle_imu'
#: header.frame_id of /vehicle/fix (the GNSS antenna).
FIX_FRAME_ID = 'vehicle_gnss'
#: header.frame_id of vehicle/temperature (the ambient air thermometer).
TEMPERATURE_FRAME_ID = 'vehicle_thermometer'

# --- topics --------------------------------------------------------------------------

# Vehicle topics are RELATIVE (contract v2): a vehicle is a ROS namespace, so
# `bridge_pass --ros-args -r __ns:=/truck1` publishes /truck1/vehicle/body/imu. The *_TOPIC
# constants below are the absolute names of the vehicle without a namespace (what bags of
# contract v1 hold); `vehicle_topic(stream, vehicle_id)` gives any vehicle's absolute name.
BODY_IMU_REL = 'vehicle/body/imu'
AXLE_IMU_REL = 'vehicle/axle/imu'
REAR_BODY_IMU_REL = 'vehicle/rear_body/imu'
REAR_AXLE_IMU_REL = 'vehicle/rear_axle/imu'
POSITION_REL = 'vehicle/position'
FIX_REL = 'vehicle/fix'
TEMPERATURE_REL = 'vehicle/temperature'

BODY_IMU_TOPIC = '/' + BODY_IMU_REL
AXLE_IMU_TOPIC = '/' + AXLE_IMU_REL
REAR_BODY_IMU_TOPIC = '/' + REAR_BODY_IMU_REL
REAR_AXLE_IMU_TOPIC = '/' + REAR_AXLE_IMU_REL
POSITION_TOPIC = '/' + POSITION_REL
FIX_TOPIC = '/' + FIX_REL
TEMPERATURE_TOPIC = '/' + TEMPERATURE_REL
BRIDGE_FREQUENCY_TOPIC = '/cp/bridge_frequency'
CROSSING_REPORT_TOPIC = '/cp/crossing_report'
BRIDGE_STATE_TOPIC = '/cp/bridge_state'
BRIDGE_MODES_TOPIC = '/sim/bridge_modes'
ALARM_COMMAND_TOPIC = '/cp/alarm_command'

IMU_TYPE = 'sensor_msgs/msg/Imu'
POSITION_TYPE = 'geometry_msgs/msg/PointStamped'
FIX_TYPE = 'sensor_msgs/msg/NavSatFix'
TEMPERATURE_TYPE = 'sensor_msgs/msg/Temperature'
ALARM_COMMAND_TYPE = 'std_msgs/msg/String'
BRIDGE_STATE_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
BRIDGE_FREQUENCY_TYPE = 'std_msgs/msg/Float64'
CROSSING_REPORT_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
BRIDGE_MODES_TYPE = 'std_msgs/msg/Float64MultiArray'


@dataclass(frozen=True)
class TopicSpec:
    """One row of the contract table.

    ``qos`` names the profile in :mod:`cp_msgs_py.qos` (``qos.profile_for(spec)``).
    ``rate_hz`` is the nominal rate, 0 for per-crossing or latched topics.
    """

    name: str
    type_name: str
    qos: str
    rate_hz: float
    description: str


BODY_IMU = TopicSpec(BODY_IMU_TOPIC, IMU_TYPE, 'imu', SAMPLE_RATE_HZ,
                     'body accelerometer, REP-145 specific force incl. gravity')
AXLE_IMU = TopicSpec(AXLE_IMU_TOPIC, IMU_TYPE, 'imu', SAMPLE_RATE_HZ,
                     'axle accelerometer, same conventions')
POSITION = TopicSpec(POSITION_TOPIC, POSITION_TYPE, 'position', POSITION_RATE_HZ,
                     'frame_id = bridge id; point.x = axle distance past the entry joint, m')
BRIDGE_FREQUENCY = TopicSpec(BRIDGE_FREQUENCY_TOPIC, BRIDGE_FREQUENCY_TYPE, 'results', 0.0,
                             'identified first bridge frequency per crossing, Hz')
CROSSING_REPORT = TopicSpec(CROSSING_REPORT_TOPIC, CROSSING_REPORT_TYPE, 'results', 0.0,
                            'one DiagnosticStatus per crossing (see cp_msgs_py.report)')
BRIDGE_MODES = TopicSpec(BRIDGE_MODES_TOPIC, BRIDGE_MODES_TYPE, 'latched', 0.0,
                         'true natural frequencies of the simulated bridge, Hz (latched; a '
                         'route: one message per bridge, its id in the label, cp_msgs_py.modes)')
# contract v2
REAR_BODY_IMU = TopicSpec(REAR_BODY_IMU_TOPIC, IMU_TYPE, 'imu', SAMPLE_RATE_HZ,
                          'two-axle vehicle: body accelerometer above the rear axle')
REAR_AXLE_IMU = TopicSpec(REAR_AXLE_IMU_TOPIC, IMU_TYPE, 'imu', SAMPLE_RATE_HZ,
                          'two-axle vehicle: rear axle accelerometer')
FIX = TopicSpec(FIX_TOPIC, FIX_TYPE, 'fix', 10.0,
                'GNSS fix of the vehicle (1-20 Hz, metres of error); a bridge registry maps it '
                'to the along-bridge distance')
BRIDGE_STATE = TopicSpec(BRIDGE_STATE_TOPIC, BRIDGE_STATE_TYPE, 'state', 0.0,
                         'fused per-bridge estimate over crossings (see cp_msgs_py.report)')
# contract v3
TEMPERATURE = TopicSpec(TEMPERATURE_TOPIC, TEMPERATURE_TYPE, 'fix', 1.0,
                        'ambient air temperature at the vehicle, deg C (sensor_msgs/Temperature; '
                        'any rate, read per crossing: cp_msgs_py.temperature)')
ALARM_COMMAND = TopicSpec(ALARM_COMMAND_TOPIC, ALARM_COMMAND_TYPE, 'results', 0.0,
                          'operator command on a bridge alarm: JSON {"bridge_id": ..., "action": '
                          '"acknowledge" | "clear"} (see cp_msgs_py.alarm)')

#: every contract topic, in the order of the DESIGN.md table (v1), then the v2 and v3 additions.
CONTRACT = (BODY_IMU, AXLE_IMU, POSITION, BRIDGE_FREQUENCY, CROSSING_REPORT, BRIDGE_MODES,
            REAR_BODY_IMU, REAR_AXLE_IMU, FIX, BRIDGE_STATE, TEMPERATURE, ALARM_COMMAND)
#: the topics the simulator publishes (a quarter car publishes no rear_* topics; fix is optional).
SIM_TOPICS = (BODY_IMU, AXLE_IMU, POSITION, BRIDGE_MODES, REAR_BODY_IMU, REAR_AXLE_IMU, FIX)
#: the topics the estimator publishes.
ESTIMATOR_TOPICS = (BRIDGE_FREQUENCY, CROSSING_REPORT, BRIDGE_STATE)

TOPIC_TYPES = {spec.name: spec.type_name for spec in CONTRACT}
BY_NAME = {spec.name: spec for spec in CONTRACT}

# --- vehicles as namespaces (contract v2) ----------------------------------------------

#: IMU stream name -> relative topic. 'body'/'axle' are the front axle of a two-axle vehicle.
IMU_STREAMS = {'body': BODY_IMU_REL, 'axle': AXLE_IMU_REL,
               'rear_body': REAR_BODY_IMU_REL, 'rear_axle': REAR_AXLE_IMU_REL}
#: every relative vehicle topic by its stream name ('position', 'fix' included).
VEHICLE_STREAMS = dict(IMU_STREAMS, position=POSITION_REL, fix=FIX_REL, temperature=TEMPERATURE_REL)
_VEHICLE_SPEC = {'body': BODY_IMU, 'axle': AXLE_IMU, 'rear_body': REAR_BODY_IMU,
                 'rear_axle': REAR_AXLE_IMU, 'position': POSITION, 'fix': FIX,
                 'temperature': TEMPERATURE}
_VEHICLE_TOPIC_RE = re.compile(
    r'^(?:/(?P<ns>[A-Za-z0-9_/]*?))?/(?P<rel>vehicle/(?:body/imu|axle/imu|rear_body/imu|'
    r'rear_axle/imu|position|fix|temperature))$')
_STREAM_OF_REL = {rel: stream for stream, rel in VEHICLE_STREAMS.items()}


def vehicle_topic(stream: str, vehicle_id: str = '') -> str:
    """Absolute topic of a vehicle's stream: ('body', 'truck1') -> '/truck1/vehicle/body/imu'.

    ``vehicle_id`` is the namespace without its leading '/' ('' = no namespace)."""
    rel = VEHICLE_STREAMS[stream]
    ns = vehicle_id.strip('/')
    return f'/{ns}/{rel}' if ns else f'/{rel}'


def parse_vehicle_topic(name: str):
    """(vehicle_id, stream) of an absolute vehicle topic, None for any other topic.

    '/truck1/vehicle/axle/imu' -> ('truck1', 'axle'); '/vehicle/position' -> ('', 'position')."""
    m = _VEHICLE_TOPIC_RE.match(name)
    if not m:
        return None
    return (m.group('ns') or '').strip('/'), _STREAM_OF_REL[m.group('rel')]


def vehicle_spec(stream: str, vehicle_id: str = '') -> TopicSpec:
    """The TopicSpec of a vehicle's stream under its namespace (same type, QoS and rate)."""
    base = _VEHICLE_SPEC[stream]
    return TopicSpec(vehicle_topic(stream, vehicle_id), base.type_name, base.qos, base.rate_hz,
                     base.description)


def message_class(type_name: str):
    """The rclpy message class of 'pkg/msg/Name' (imported on first use)."""
    pkg, _, name = type_name.split('/')
    return getattr(__import__(f'{pkg}.msg', fromlist=[name]), name)
