"""QoS profiles of the contract topics. Use the same profile on both ends.

Why these choices (measured on the 2-core dev machine, rclpy + Fast DDS, Jazzy):

* IMU streams (2 x 2 kHz): RELIABLE + KEEP_LAST with a deep history
  (``IMU_HISTORY_S`` seconds of samples). A Python subscriber takes ~5-7k Imu msg/s,
  so a short burst from the publisher (GC pause, scheduler, a batch published at
  once) is absorbed by the writer/reader histories and re-sent by the reliability
  protocol instead of being overwritten. KEEP_ALL was measured to collapse to ~1.3k
  msg/s (the writer blocks on every full resource limit) and is not used. KEEP_LAST
  can still lose silently if a reader falls more than the history behind: the
  simulator therefore paces its output (real-time factor) and reports how many it
  published so tests can assert that nothing was dropped.
* VOLATILE durability for the streams: a late joiner does not want seconds of stale
  samples; the simulator waits for its subscribers before the first pass instead.
* ``/vehicle/position``, ``vehicle/fix`` and ``vehicle/temperature``: same policy, but a history of
  ``LOW_RATE_HISTORY_S`` seconds. A sample lost on the way (a full receive queue under load) is
  re-sent only after the writer's next heartbeat, and Fast DDS piggybacks heartbeats on the
  bytes written, so a topic of small, infrequent messages sees few of them (the periodic one is
  every 3 s). With 4 s of history at real-time factor 2 the writer overwrote such samples first:
  the recorder and the estimator each lost a few position messages (1-in-6 runs of
  tests/test_fleet_live.py with one busy core; none of the 20x busier IMU streams). 30 s holds
  them past the periodic heartbeat up to real-time factor 10, for a few hundred kB.
* results (``/cp/bridge_frequency``, ``/cp/crossing_report``; ``/cp/alarm_command``): RELIABLE,
  KEEP_LAST 100, VOLATILE (a result or a command is an event; a recorder or an estimator started
  later must not get old ones).
* ``/sim/bridge_modes``: latched = RELIABLE + TRANSIENT_LOCAL + KEEP_LAST
  ``BRIDGE_MODES_DEPTH``, so a subscriber that starts after the simulator still gets the
  true frequencies - of every bridge of a route (one message per bridge id, cp_msgs_py.modes;
  a single bridge is one message). A subscriber must also ask for TRANSIENT_LOCAL to receive
  the latched samples.
"""
from __future__ import annotations

from cp_msgs_py import topics

#: seconds of samples a reader may fall behind before KEEP_LAST overwrites.
IMU_HISTORY_S = 4.0
IMU_DEPTH = int(IMU_HISTORY_S * topics.SAMPLE_RATE_HZ)          # 8000
#: seconds of history of the low-rate streams (position, GNSS fix): see the module docstring.
LOW_RATE_HISTORY_S = 30.0
POSITION_DEPTH = int(LOW_RATE_HISTORY_S * topics.POSITION_RATE_HZ)   # 6000
RESULTS_DEPTH = 100
#: GNSS fixes: at the highest contract rate (20 Hz).
FIX_DEPTH = int(LOW_RATE_HISTORY_S * 20)
#: latched /sim/bridge_modes: one message per bridge of a route, so at most this many bridges
BRIDGE_MODES_DEPTH = 100

#: the profiles as plain data (usable without rclpy, e.g. for bag metadata).
PROFILE_SPECS = {
    'imu': dict(history='keep_last', depth=IMU_DEPTH, reliability='reliable',
                durability='volatile'),
    'position': dict(history='keep_last', depth=POSITION_DEPTH, reliability='reliable',
                     durability='volatile'),
    'results': dict(history='keep_last', depth=RESULTS_DEPTH, reliability='reliable',
                    durability='volatile'),
    'latched': dict(history='keep_last', depth=BRIDGE_MODES_DEPTH, reliability='reliable',
                    durability='transient_local'),
    'fix': dict(history='keep_last', depth=FIX_DEPTH, reliability='reliable',
                durability='volatile'),
    # /cp/bridge_state: every message holds the state of every bridge, so the last one is
    # the whole picture; a late subscriber (a dashboard) gets it at once.
    'state': dict(history='keep_last', depth=1, reliability='reliable',
                  durability='transient_local'),
}


def _profile(kind: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    p = PROFILE_SPECS[kind]
    return QoSProfile(history=HistoryPolicy[p['history'].upper()], depth=p['depth'],
                      reliability=ReliabilityPolicy[p['reliability'].upper()],
                      durability=DurabilityPolicy[p['durability'].upper()])


def imu_qos():
    """RELIABLE, KEEP_LAST ``IMU_DEPTH``, VOLATILE: the 2 kHz IMU streams."""
    return _profile('imu')


def position_qos():
    """RELIABLE, KEEP_LAST ``POSITION_DEPTH``, VOLATILE: /vehicle/position."""
    return _profile('position')


def results_qos():
    """RELIABLE, KEEP_LAST 100, VOLATILE: per-crossing results."""
    return _profile('results')


def latched_qos():
    """RELIABLE, KEEP_LAST ``BRIDGE_MODES_DEPTH``, TRANSIENT_LOCAL: /sim/bridge_modes."""
    return _profile('latched')


def fix_qos():
    """RELIABLE, KEEP_LAST ``FIX_DEPTH``, VOLATILE: vehicle/fix."""
    return _profile('fix')


def state_qos():
    """RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL: /cp/bridge_state (the latest fused states)."""
    return _profile('state')


def _spec(topic):
    if isinstance(topic, topics.TopicSpec):
        return topic
    if topic in topics.BY_NAME:
        return topics.BY_NAME[topic]
    parsed = topics.parse_vehicle_topic(topic)   # a namespaced vehicle's topic
    if parsed is None:
        raise KeyError(topic)
    return topics.vehicle_spec(parsed[1], parsed[0])


def profile_for(topic):
    """rclpy QoSProfile of a contract topic, given its TopicSpec or name."""
    return _profile(_spec(topic).qos)


def spec_for(topic) -> dict:
    """Plain-data profile (history, depth, reliability, durability) of a contract topic."""
    return dict(PROFILE_SPECS[_spec(topic).qos])


def describe(profile) -> dict:
    """Plain dict of a profile (for logs, bag metadata and tests)."""
    return {'history': profile.history.name.lower(), 'depth': profile.depth,
            'reliability': profile.reliability.name.lower(),
            'durability': profile.durability.name.lower()}
