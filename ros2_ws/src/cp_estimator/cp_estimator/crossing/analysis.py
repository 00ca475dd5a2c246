"""Segment in, report out: the step the live node and bag replay share unchanged.

    CrossingSegmenter -> CrossingSegment -> analyse_segment -> (CrossingReport, CrossingEstimate)
                                                            -> BaselineTracker (drift per bridge)

A segment with data problems never reaches the frequency identification: its report is invalid
with the segmenter's reason. Otherwise `pipeline.process_crossing` decides validity (dominant
peak or not). Reports carry, beyond the contract keys, the numbers a user needs to trust one:
prominence, frequency resolution 1/T, the samples replaced as discontinuities, missing samples,
and the change of f_cp against the bridge's baseline.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

from cp_msgs_py.report import ERROR, OK, WARN, CrossingReport

from cp_estimator.crossing.pipeline import CrossingEstimate, PipelineConfig, process_crossing
from cp_estimator.crossing.segmentation import CrossingSegment

PRODUCER = "cp_estimator"


def analyse_segment(segment: CrossingSegment, config: PipelineConfig, **cp_kw
                    ) -> Tuple[CrossingReport, Optional[CrossingEstimate]]:
    """Report (and estimate, when the data allowed one) for one crossing; ``cp_kw``: the
    calibrated CP's ``coefficients`` and ``other_body_acc`` (`pipeline.process_crossing`)."""
    base = dict(
        bridge_id=segment.bridge_id, crossing_index=segment.crossing_index,
        speed_mps=segment.speed_mps, n_samples=int(segment.t_s.size),
        t_enter=segment.t_enter_s, t_exit=segment.t_exit_s, hardware_id=PRODUCER,
        vehicle_id=segment.vehicle_id,
    )
    stats = segment.stats
    extra = {
        "n_missing": int(stats.get("n_missing", 0)),
        # lost IMU samples bridged by interpolation (grid points inside short gaps), and the
        # longest time without a sample of any stream over the crossing
        "n_filled": int(stats.get("n_filled", 0)),
        "largest_gap_s": float(stats.get("largest_gap_s", 0.0)),
        "sample_rate_hz": float(stats.get("grid_rate_hz", math.nan)),
        "notes": "; ".join(segment.notes),
    }
    if not segment.complete:
        return CrossingReport(valid=False, reason=segment.reason, level=WARN, extra=extra, **base), None
    try:
        est = process_crossing(segment.t_s, segment.body, segment.axle, segment.speed_mps, config, **cp_kw)
    except Exception as exc:  # a bug must not stop the node; it is reported as ERROR
        return CrossingReport(valid=False, reason=f"internal error: {exc.__class__.__name__}: {exc}",
                              level=ERROR, extra=extra, **base), None
    cp = est.cp
    extra.update({
        "cp_prominence": cp.prominence if cp else math.nan,
        "cp_peak_to_median": cp.peak_to_median if cp else math.nan,
        "resolution_hz": cp.resolution_hz if cp else math.nan,
        "axle_valid": bool(est.axle.valid) if est.axle else False,
        "body_valid": bool(est.body.valid) if est.body else False,
        "discontinuities_replaced": int(est.discontinuities_replaced),
        "formula": est.formula,
    })
    report = CrossingReport(
        f_cp_hz=est.f_cp_hz, f_axle_hz=est.f_axle_hz, f_body_hz=est.f_body_hz,
        valid=bool(est.valid), reason=est.reason, level=OK if est.valid else WARN,
        extra=extra, **base)
    return report, est


@dataclass
class BaselineTracker:
    """Per bridge: the mean f_cp of the first N valid crossings, then each one's change from it."""

    n_baseline: int = 3
    _values: Dict[str, List[float]] = field(default_factory=dict)

    def update(self, report: CrossingReport) -> CrossingReport:
        """Add baseline keys to the report (in place) and return it."""
        values = self._values.setdefault(report.bridge_id, [])
        if report.valid and math.isfinite(report.f_cp_hz) and len(values) < self.n_baseline:
            values.append(report.f_cp_hz)
        ready = len(values) >= self.n_baseline
        baseline = sum(values) / len(values) if ready else math.nan
        change = report.f_cp_hz - baseline if (ready and report.valid) else math.nan
        report.extra.update({
            "baseline_f_cp_hz": baseline,
            "baseline_crossings": len(values),
            "f_cp_change_hz": change,
            "f_cp_change_pct": 100.0 * change / baseline if math.isfinite(change) else math.nan,
        })
        return report


def report_line(report: CrossingReport) -> str:
    """One readable line per crossing (replay and the demo print these)."""
    def hz(v):
        return f"{v:7.3f}" if math.isfinite(v) else "    n/a"
    status = "valid" if report.valid else f"INVALID ({report.reason})"
    drift = report.extra.get("f_cp_change_pct", math.nan)
    drift_txt = f"  change {drift:+.2f} %" if isinstance(drift, float) and math.isfinite(drift) else ""
    return (f"{report.bridge_id} #{report.crossing_index:<3d} v={report.speed_mps:5.2f} m/s  "
            f"f_cp={hz(report.f_cp_hz)} Hz  f_axle={hz(report.f_axle_hz)} Hz  "
            f"f_body={hz(report.f_body_hz)} Hz  n={report.n_samples:<6d} {status}{drift_txt}{_temperature_text(report)}")


def _temperature_text(report: CrossingReport) -> str:
    value = report.extra.get("temperature_c", math.nan)
    if not (isinstance(value, float) and math.isfinite(value)):
        return ""
    return f"  {value:.1f} degC ({report.extra.get('temperature_source', '')})"


def state_report_line(state) -> str:
    """One readable line of a fused bridge state (cp_msgs_py.report.BridgeState)."""
    if not state.valid:
        return (f"{state.bridge_id} fused: no estimate yet ({state.n_used}/{state.n_crossings} crossings used; "
                f"{state.reason}){_alarm_text(state)}")
    base = (f", baseline {state.baseline_f1_hz:.3f} Hz, change {state.change_pct:+.2f} %"
            if math.isfinite(state.baseline_f1_hz) else ", baseline not ready")
    return (f"{state.bridge_id} fused: f1 = {state.f1_hz:.3f} Hz, 95 % CI [{state.f1_ci_low_hz:.3f}, "
            f"{state.f1_ci_high_hz:.3f}] from {state.n_used}/{state.n_crossings} crossings ({state.method})"
            f"{base}{_alarm_text(state)}")


def _alarm_text(state) -> str:
    # the latched alarm stands through crossings without an estimate: say so on those too
    if not state.alarm:
        return ""
    lifecycle = state.extra.get("alarm_state", "")
    return f"  ALARM ({lifecycle})" if lifecycle else "  ALARM"


def event_text(event: dict) -> str:
    """One readable line of an alarm event (fusion/alarm.py)."""
    ev = event["evidence"]
    f1 = f"f1 {ev['f1_hz']:.3f} Hz" if math.isfinite(ev["f1_hz"]) else "no f1"
    change = f", change {ev['change_pct']:+.2f} %" if math.isfinite(ev["change_pct"]) else ""
    return (f"ALARM {event['bridge_id']}: {event['from']} -> {event['to']} ({event['cause']}; "
            f"{f1}{change}, {ev['n_used']} crossings used)")
