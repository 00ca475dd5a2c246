"""The damage alarm an owner can trust: per bridge a latching state machine on top of the
fusion's instantaneous change test (``FleetFusion``'s ``alarm``, recomputed afresh at every
crossing, here called the raw *test*). Pure Python, no ROS.

    normal ──test fires──> raised ──operator: acknowledge──> acknowledged
                             │                                  │
                             ├──operator: clear──> cleared <────┤ (operator: clear)
                             │                       │          │
      normal <──recovered for N crossings────────────┴──────────┘
      cleared ──test fires──> raised

* *latched* = raised or acknowledged: the contract key ``alarm`` stays true while latched, so a
  crossing whose test does not fire (or which gives no estimate at all) does not lower it.
* The test fires (a fused estimate with the test true): normal / cleared -> raised. While
  latched it only restarts the recovery count.
* Recovery (hysteresis): a fused estimate whose change is back well inside the test - the drop
  below ``recovery_fraction`` x the alarm's min_change_pct and z < ``recovery_z`` - on
  ``recovery_crossings`` consecutive *used* crossings (the fusion's n_used grew) -> normal.
  A used crossing between the band and the test restarts the count.
* A crossing without an estimate (not used, or the fused state not valid) changes nothing:
  it neither raises, nor counts towards recovery, nor restarts the count.
* Operator commands: ``acknowledge`` (raised -> acknowledged), ``clear`` (raised or
  acknowledged -> cleared). Any other (an unknown bridge, nothing to acknowledge) raises a
  one-line ValueError and changes nothing. ``cleared`` records that a person ended the alarm;
  the test firing again raises it again (a clear does not silence evidence that stands: a
  change accepted as the bridge's new normal needs a new baseline, not a clear).

Every change of state is an event (a dict, JSON-able but for NaN):
``{"kind": "alarm_event", "bridge_id", "from", "to", "cause", "evidence": {f1_hz,
f1_ci_low_hz, f1_ci_high_hz, baseline_f1_hz, change_pct, z, n_used, crossing_index, t}}``;
``t`` is the crossing's exit time (stamp clock) for a crossing's event, the time the caller
gives (the live node: wall clock, unix s) for an operator's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional

NORMAL, RAISED, ACKNOWLEDGED, CLEARED = "normal", "raised", "acknowledged", "cleared"
STATES = (NORMAL, RAISED, ACKNOWLEDGED, CLEARED)
LATCHED = (RAISED, ACKNOWLEDGED)
ACTIONS = ("acknowledge", "clear")
_EVIDENCE_KEYS = ("f1_hz", "f1_ci_low_hz", "f1_ci_high_hz", "baseline_f1_hz", "change_pct")


@dataclass(frozen=True)
class AlarmConfig:
    """The alarm's life cycle (parameters ``alarm.*``).

    recovery_crossings: consecutive used crossings back inside the band that clear an alarm.
    recovery_fraction: the band's drop limit, a fraction of the test's min_change_pct.
    recovery_z: the band's limit on the change's z (|f - f_b| / its standard error).
    """

    recovery_crossings: int = 3
    recovery_fraction: float = 0.5
    recovery_z: float = 1.0

    def __post_init__(self):
        if not (isinstance(self.recovery_crossings, int) and self.recovery_crossings >= 1):
            raise ValueError(f"recovery_crossings={self.recovery_crossings!r}: must be an integer >= 1")
        if not 0.0 <= self.recovery_fraction < 1.0:
            raise ValueError(f"recovery_fraction={self.recovery_fraction!r}: must be in [0, 1) "
                             f"(a fraction of fusion.min_change_pct)")
        if not self.recovery_z > 0.0:
            raise ValueError(f"recovery_z={self.recovery_z!r}: must be > 0")


def _number(value) -> float:
    return math.nan if value is None else float(value)


def evidence_of(fused: Mapping, t: float) -> dict:
    """The event's evidence from a fused state's keys (fleet_fusion.BridgeState.to_dict)."""
    ev = {k: _number(fused.get(k)) for k in _EVIDENCE_KEYS}
    ev.update(z=_number(fused.get("z_change")), n_used=int(fused.get("n_used", 0)),
              crossing_index=int(fused.get("last_crossing_index", -1)), t=float(t))
    return ev


class BridgeAlarm:
    """One bridge's alarm state (see the module docstring)."""

    def __init__(self, bridge_id: str, state: str = NORMAL, recovered: int = 0, n_used: int = 0,
                 evidence: Optional[dict] = None):
        self.bridge_id, self.state, self.recovered, self.n_used = bridge_id, state, recovered, n_used
        self.evidence = evidence or {}

    @property
    def latched(self) -> bool:
        return self.state in LATCHED

    def _move(self, to: str, cause: str, evidence: dict) -> dict:
        event = {"kind": "alarm_event", "bridge_id": self.bridge_id, "from": self.state, "to": to,
                 "cause": cause, "evidence": dict(evidence)}
        self.state, self.recovered = to, 0
        return event

    def observe(self, fused: Mapping, t: float, config: AlarmConfig, min_change_pct: float,
                direction: str = "decrease") -> Optional[dict]:
        """The fused state after a crossing; the event if the state changed, else None."""
        used = int(fused.get("n_used", 0)) > self.n_used
        self.n_used = int(fused.get("n_used", 0))
        if not fused.get("valid"):
            return None     # no estimate: it says nothing about the bridge either way
        self.evidence = evidence_of(fused, t)
        if fused.get("alarm"):
            self.recovered = 0
            if not self.latched:
                return self._move(RAISED, "test fired", self.evidence)
            return None
        if self.state == NORMAL or not used:
            return None
        change, z = self.evidence["change_pct"], self.evidence["z"]
        drop = -change if direction == "decrease" else abs(change)
        inside = (math.isfinite(drop) and drop < config.recovery_fraction * min_change_pct
                  and math.isfinite(z) and z < config.recovery_z)
        self.recovered = self.recovered + 1 if inside else 0
        if self.recovered >= config.recovery_crossings:
            return self._move(NORMAL, f"recovered for {self.recovered} crossings", self.evidence)
        return None

    def command(self, action: str, t: float) -> dict:
        """An operator's action; the event, or ValueError (nothing changed)."""
        if action == "acknowledge" and self.state == RAISED:
            return self._move(ACKNOWLEDGED, "operator: acknowledge", {**self.evidence, "t": float(t)})
        if action == "clear" and self.latched:
            return self._move(CLEARED, "operator: clear", {**self.evidence, "t": float(t)})
        if action not in ACTIONS:
            raise ValueError(f"alarm command: unknown action {action!r} (use one of {', '.join(ACTIONS)})")
        raise ValueError(f"alarm command: bridge {self.bridge_id!r} has no alarm to {action} "
                         f"(its alarm is {self.state})")

    def to_dict(self) -> dict:
        return {"state": self.state, "recovered": self.recovered, "n_used": self.n_used,
                "evidence": {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                             for k, v in self.evidence.items()}}

    @classmethod
    def from_dict(cls, bridge_id: str, d: Mapping) -> "BridgeAlarm":
        if d.get("state") not in STATES:
            raise ValueError(f"alarm state of {bridge_id!r}: {d.get('state')!r} is none of {', '.join(STATES)}")
        evidence = {k: (math.nan if v is None else v) for k, v in dict(d.get("evidence") or {}).items()}
        return cls(bridge_id, d["state"], int(d.get("recovered", 0)), int(d.get("n_used", 0)), evidence)


class AlarmBook:
    """Every bridge's alarm. ``min_change_pct`` and ``direction`` are the fusion's test
    (FusionConfig.min_change_pct, alarm_direction): the recovery band is a fraction of it."""

    def __init__(self, config: AlarmConfig = AlarmConfig(), min_change_pct: float = 2.0,
                 direction: str = "decrease"):
        self.config, self.min_change_pct, self.direction = config, float(min_change_pct), direction
        self.bridges: Dict[str, BridgeAlarm] = {}

    def alarm(self, bridge_id: str) -> BridgeAlarm:
        return self.bridges.setdefault(bridge_id, BridgeAlarm(bridge_id))

    def observe(self, bridge_id: str, fused: Mapping, t: float) -> List[dict]:
        event = self.alarm(bridge_id).observe(fused, t, self.config, self.min_change_pct, self.direction)
        return [event] if event else []

    def command(self, bridge_id: str, action: str, t: float) -> dict:
        if bridge_id not in self.bridges:
            known = ", ".join(sorted(self.bridges)) or "none yet"
            raise ValueError(f"alarm command: unknown bridge {bridge_id!r} (known: {known})")
        return self.bridges[bridge_id].command(action, t)

    def to_dict(self) -> dict:
        return {k: a.to_dict() for k, a in self.bridges.items()}

    def load(self, d: Mapping) -> None:
        self.bridges = {k: BridgeAlarm.from_dict(k, v) for k, v in d.items()}
