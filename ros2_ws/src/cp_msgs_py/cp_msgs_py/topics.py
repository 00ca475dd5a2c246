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

# --- topics --------------------------------------------------------------------------

BODY_IMU_TOPIC = '/vehicle/body/imu'
AXLE_IMU_TOPIC = '/vehicle/axle/imu'
POSITION_TOPIC = '/vehicle/position'
BRIDGE_FREQUENCY_TOPIC = '/cp/bridge_frequency'
CROSSING_REPORT_TOPIC = '/cp/crossing_report'
BRIDGE_MODES_TOPIC = '/sim/bridge_modes'

IMU_TYPE = 'sensor_msgs/msg/Imu'
POSITION_TYPE = 'geometry_msgs/msg/PointStamped'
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
                         'true natural frequencies of the simulated bridge, Hz (latched)')

#: every contract topic, in the order of the DESIGN.md table.
CONTRACT = (BODY_IMU, AXLE_IMU, POSITION, BRIDGE_FREQUENCY, CROSSING_REPORT, BRIDGE_MODES)
#: the topics the simulator publishes.
SIM_TOPICS = (BODY_IMU, AXLE_IMU, POSITION, BRIDGE_MODES)
#: the topics the estimator publishes.
ESTIMATOR_TOPICS = (BRIDGE_FREQUENCY, CROSSING_REPORT)

TOPIC_TYPES = {spec.name: spec.type_name for spec in CONTRACT}
BY_NAME = {spec.name: spec for spec in CONTRACT}


def message_class(type_name: str):
    """The rclpy message class of 'pkg/msg/Name' (imported on first use)."""
    pkg, _, name = type_name.split('/')
    return getattr(__import__(f'{pkg}.msg', fromlist=[name]), name)
