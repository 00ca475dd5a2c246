"""Per-crossing results: /cp/crossing_report (DiagnosticArray) and /cp/bridge_frequency.

Report schema (one ``DiagnosticStatus`` per crossing in ``status``):

* ``name`` = bridge id; ``hardware_id`` = producer (e.g. ``cp_estimator``);
  ``level`` = OK (valid peak), WARN (no valid peak, incomplete data) or ERROR;
  ``message`` = a one-line human summary.
* ``values`` (KeyValue, all strings) in this order, then any extra keys:

  ==================  =====  ====================================================
  key                 type   meaning
  ==================  =====  ====================================================
  crossing_index      int    0-based index of the crossing in the run
  speed_mps           float  vehicle speed over the bridge, m/s
  f_cp_hz             float  bridge frequency identified from the CP response, Hz
  f_axle_hz           float  peak frequency of the axle response, Hz
  f_body_hz           float  peak frequency of the body response, Hz
  n_samples           int    IMU sample pairs used for the crossing
  t_enter             float  time the axle passed the entry joint, s (stamp clock)
  t_exit              float  time the axle passed the exit joint, s (stamp clock)
  valid               bool   ``true`` / ``false``
  reason              str    why not valid ('' when valid)
  ==================  =====  ====================================================

Contract v2: every status also carries ``vehicle_id`` (the vehicle's namespace without the
leading '/', '' for none) right after these keys; two-axle crossings add ``f_residual_hz``,
``residual_valid`` and ``tau_s`` among the extra keys. Reports of v1 bags (no vehicle_id) parse
with vehicle_id ''. Contract v3: ``temperature_c`` (deg C, ``nan`` when none) and
``temperature_source`` (``vehicle`` | ``file`` | ``none``) among the extra keys.

/cp/bridge_state (:class:`BridgeState`, :func:`build_bridge_state`): one DiagnosticStatus per
bridge, name = bridge id, with the keys of ``BRIDGE_STATE_KEYS`` (the fused estimate over all
crossings of all vehicles) then any extra keys; among them ``alarm_state`` (normal | raised |
acknowledged | cleared), ``alarm_test`` (the fusion's instantaneous change test; ``alarm`` is
the latched alarm: raised or acknowledged), ``alarm_event_from`` / ``alarm_event_to`` /
``alarm_event_cause`` in the status of a bridge whose alarm changed at that message, and the
latest ``temperature_c`` / ``temperature_source`` (``none``: the bridge has no temperature);
with the bridge's learned f1(T) (cp_estimator fusion/thermal_baseline.py) ``f1_expected_hz`` (at
the mean temperature of the crossings the fused f1 pools, ``temperature_window_c``),
``change_normalised_pct`` (f1 against it, %), ``baseline_covers_temperature`` and
``alarm_basis`` (``temperature-normalised`` | ``raw``: which change ``alarm_test`` tests).

Floats are written with ``repr`` (exact round trip; missing = ``nan``), bools as
``true``/``false``. Parsers accept rclpy messages, rosbags messages and raw CDR bytes
and return typed :class:`CrossingReport` objects.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from cp_msgs_py import _cdr, stamps, topics

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

REPORT_KEYS = ('crossing_index', 'speed_mps', 'f_cp_hz', 'f_axle_hz', 'f_body_hz',
               'n_samples', 't_enter', 't_exit', 'valid', 'reason')
_INT_KEYS = {'crossing_index', 'n_samples'}
_FLOAT_KEYS = {'speed_mps', 'f_cp_hz', 'f_axle_hz', 'f_body_hz', 't_enter', 't_exit'}


@dataclass
class CrossingReport:
    """One crossing's result; the typed side of the DiagnosticStatus schema above."""

    crossing_index: int
    speed_mps: float
    f_cp_hz: float = math.nan
    f_axle_hz: float = math.nan
    f_body_hz: float = math.nan
    n_samples: int = 0
    t_enter: float = math.nan
    t_exit: float = math.nan
    valid: bool = False
    reason: str = ''
    bridge_id: str = topics.DEFAULT_BRIDGE_ID
    vehicle_id: str = ''
    level: int = OK
    message: str = ''
    hardware_id: str = ''
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict) -> 'CrossingReport':
        """From a flat dict; unknown keys go to ``extra``; values are coerced."""
        return _from_flat(cls, d, _coerce)

    def to_dict(self) -> dict:
        """Flat dict (extra keys merged in), JSON-friendly except NaN floats."""
        d = dataclasses.asdict(self)
        extra = d.pop('extra')
        d.update(extra)
        return d


def _fmt(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if hasattr(value, 'item'):  # numpy scalar
        return _fmt(value.item())
    return str(value)


def _parse_bool(text) -> bool:
    if isinstance(text, bool):
        return text
    t = str(text).strip().lower()
    if t in ('true', '1', 'yes'):
        return True
    if t in ('false', '0', 'no', ''):
        return False
    raise ValueError(f'not a bool: {text!r}')


def _from_flat(cls, d: dict, coerce, skip=('extra',)):
    """cls from a flat dict: its fields coerced, ``level`` to an int, any other key (but those
    in ``skip``) into ``extra``."""
    names = {f.name for f in dataclasses.fields(cls)} - {'extra'}
    known = {k: coerce(k, v) for k, v in d.items() if k in names}
    extra = dict(d.get('extra', {}))
    extra.update({k: v for k, v in d.items() if k not in names and k not in skip})
    if 'level' in known:
        known['level'] = _level_int(known['level'])
    return cls(**known, extra=extra)


def _coerce(key: str, value):
    if key in _INT_KEYS:
        return int(float(value)) if isinstance(value, str) else int(value)
    if key in _FLOAT_KEYS:
        return float(value)
    if key == 'valid':
        return _parse_bool(value)
    return value


def _level_int(level) -> int:
    if isinstance(level, (bytes, bytearray)):  # rclpy: 'byte' fields are bytes
        return level[0]
    if isinstance(level, str):
        upper = level.upper()
        for k, name in LEVEL_NAMES.items():
            if name == upper:
                return k
        return int(level)
    return int(level)


def build_status(report):
    """A DiagnosticStatus from a :class:`CrossingReport` or a dict."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    if not isinstance(report, CrossingReport):
        report = CrossingReport.from_dict(report)
    status = DiagnosticStatus()
    status.level = bytes([report.level])
    status.name = report.bridge_id
    status.message = report.message or _summary(report)
    status.hardware_id = report.hardware_id
    values = [KeyValue(key=k, value=_fmt(getattr(report, k))) for k in REPORT_KEYS]
    values.append(KeyValue(key='vehicle_id', value=report.vehicle_id))
    values += [KeyValue(key=str(k), value=_fmt(v)) for k, v in report.extra.items()]
    status.values = values
    return status


def _summary(r: CrossingReport) -> str:
    if r.valid:
        return f'crossing {r.crossing_index}: f_cp = {r.f_cp_hz:.3f} Hz at {r.speed_mps:g} m/s'
    return f'crossing {r.crossing_index}: no valid frequency ({r.reason or "unknown"})'


def build_crossing_report(reports, stamp_ns: int = 0):
    """DiagnosticArray with one status per report (a report, dict or a list of them).

    ``stamp_ns`` should be the stamp-clock time of the crossing's exit (t_exit).
    """
    return _diagnostic_array(reports, CrossingReport, build_status, stamp_ns)


def _diagnostic_array(items, item_class, build, stamp_ns: int):
    """DiagnosticArray of build(item) for an item (item_class or dict) or a list of them."""
    from diagnostic_msgs.msg import DiagnosticArray
    if isinstance(items, (item_class, dict)):
        items = [items]
    msg = DiagnosticArray()
    stamps.set_stamp(msg.header, stamp_ns)
    msg.status = [build(i) for i in items]
    return msg


def _required_values(status, keys, what: str) -> tuple[dict, dict]:
    """(the schema's keys, the other key-values) of a DiagnosticStatus, as strings;
    ValueError naming the missing keys."""
    values = {str(kv.key): str(kv.value) for kv in status.values}
    missing = [k for k in keys if k not in values]
    if missing:
        raise ValueError(f'{what} {status.name!r} lacks keys {missing}')
    return {k: values.pop(k) for k in keys}, values


def parse_status(status) -> CrossingReport:
    """Typed report from one DiagnosticStatus (rclpy or rosbags)."""
    d, values = _required_values(status, REPORT_KEYS, 'crossing report')
    d.update(vehicle_id=values.pop('vehicle_id', ''), bridge_id=str(status.name), level=_level_int(status.level),
             message=str(status.message), hardware_id=str(status.hardware_id),
             extra=values)
    return CrossingReport.from_dict(d)


def parse_crossing_report(msg) -> list[CrossingReport]:
    """All crossings in a DiagnosticArray (rclpy, rosbags or raw CDR bytes)."""
    if _cdr.is_raw(msg):
        msg = _cdr.deserialize(msg, topics.CROSSING_REPORT_TYPE)
    return [parse_status(s) for s in msg.status]


def build_bridge_frequency(f_hz: float):
    """std_msgs/Float64 with the identified first bridge frequency (Hz, NaN if none)."""
    from std_msgs.msg import Float64
    return Float64(data=float(f_hz))


def parse_bridge_frequency(msg) -> float:
    """Hz from an rclpy / rosbags Float64 or raw CDR bytes."""
    if _cdr.is_raw(msg):
        import struct
        order, _ = _cdr.encapsulation(msg)
        return struct.unpack_from(order + 'd', msg, 4)[0]
    return float(msg.data)


# --- /cp/bridge_state: the fused per-bridge estimate (contract v2) ----------------------

BRIDGE_STATE_KEYS = ('bridge_id', 'n_crossings', 'n_used', 'f1_hz', 'f1_ci_low_hz',
                     'f1_ci_high_hz', 'baseline_f1_hz', 'change_pct', 'alarm', 'valid',
                     'reason', 'method')
_STATE_INT_KEYS = {'n_crossings', 'n_used'}
_STATE_FLOAT_KEYS = {'f1_hz', 'f1_ci_low_hz', 'f1_ci_high_hz', 'baseline_f1_hz', 'change_pct'}
_STATE_BOOL_KEYS = {'alarm', 'valid'}


@dataclass
class BridgeState:
    """The fused estimate of one bridge over all crossings seen so far (all vehicles).

    ``n_crossings`` counts every crossing reported for the bridge, valid or not; ``n_used``
    those that entered the estimate. ``f1_ci_*`` is the 95 % interval. ``baseline_f1_hz`` is the
    bridge's reference state, ``change_pct`` = 100 (f1 - baseline) / baseline, ``alarm`` true
    while the damage alarm is latched (raised or acknowledged: see the module docstring).
    ``method`` names how f1 was obtained.
    """

    bridge_id: str
    n_crossings: int = 0
    n_used: int = 0
    f1_hz: float = math.nan
    f1_ci_low_hz: float = math.nan
    f1_ci_high_hz: float = math.nan
    baseline_f1_hz: float = math.nan
    change_pct: float = math.nan
    alarm: bool = False
    valid: bool = False
    reason: str = ''
    method: str = ''
    level: int = OK
    message: str = ''
    hardware_id: str = ''
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict) -> 'BridgeState':
        """From a flat dict (a JSON line: its "kind" is dropped); unknown keys go to ``extra``."""
        return _from_flat(cls, d, _coerce_state, skip=('extra', 'kind'))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(d.pop('extra'))
        return d


def _coerce_state(key, value):
    if key in _STATE_INT_KEYS:
        return int(float(value)) if isinstance(value, str) else int(value)
    if key in _STATE_FLOAT_KEYS:
        return float(value) if value is not None else math.nan
    if key in _STATE_BOOL_KEYS:
        return _parse_bool(value)
    return value


def _state_summary(s: BridgeState) -> str:
    # a latched alarm stands through a message without an estimate: said on both
    alarm = f" ALARM ({s.extra['alarm_state']})" if s.alarm and s.extra.get('alarm_state') else (
        ' ALARM' if s.alarm else '')
    if not s.valid:
        return f'{s.bridge_id}: no fused estimate yet ({s.reason or "unknown"}){alarm}'
    return (f'{s.bridge_id}: f1 = {s.f1_hz:.3f} Hz [{s.f1_ci_low_hz:.3f}, {s.f1_ci_high_hz:.3f}] '
            f'from {s.n_used}/{s.n_crossings} crossings, change {s.change_pct:+.2f} %{alarm}')


def build_state_status(state):
    """A DiagnosticStatus from a :class:`BridgeState` or a dict."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    if not isinstance(state, BridgeState):
        state = BridgeState.from_dict(state)
    status = DiagnosticStatus()
    status.level = bytes([state.level])
    status.name = state.bridge_id
    status.message = state.message or _state_summary(state)
    status.hardware_id = state.hardware_id
    status.values = ([KeyValue(key=k, value=_fmt(getattr(state, k))) for k in BRIDGE_STATE_KEYS]
                     + [KeyValue(key=str(k), value=_fmt(v)) for k, v in state.extra.items()])
    return status


def build_bridge_state(states, stamp_ns: int = 0):
    """DiagnosticArray with one status per bridge (a BridgeState, a dict or a list of them)."""
    return _diagnostic_array(states, BridgeState, build_state_status, stamp_ns)


def parse_state_status(status) -> BridgeState:
    d, values = _required_values(status, BRIDGE_STATE_KEYS, 'bridge state')
    d.update(level=_level_int(status.level), message=str(status.message),
             hardware_id=str(status.hardware_id), extra=values)
    return BridgeState.from_dict(d)


def parse_bridge_state(msg) -> list[BridgeState]:
    """All bridges' states in a /cp/bridge_state DiagnosticArray (rclpy, rosbags or raw CDR)."""
    if _cdr.is_raw(msg):
        msg = _cdr.deserialize(msg, topics.BRIDGE_STATE_TYPE)
    return [parse_state_status(s) for s in msg.status]
