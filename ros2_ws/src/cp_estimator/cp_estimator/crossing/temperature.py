"""The air temperature of a crossing (contract v3; no ROS): f1 follows temperature by several
per cent over a year, so every crossing report says at what temperature it was measured.

Two sources, in this order:

* ``vehicle``: the vehicle's own vehicle/temperature readings (`ReadingsBuffer`, one per
  vehicle, fed in arrival order): the median of those stamped within the crossing
  [t_enter, t_exit]; a slow thermometer with none inside gives its reading nearest to the
  crossing, if within ``max_age_s`` of it;
* ``file``: a weather series (`load_series`, the parameter ``temperature.file``): a CSV with
  a header row and the columns ``time`` (ISO-8601, e.g. 2026-07-01T12:00:00Z, a time without
  a zone is UTC; or unix seconds), ``temperature_c`` and optionally ``bridge_id`` (rows
  with an empty or no bridge_id hold for every bridge; a bridge with rows of its own uses
  those); the value linearly interpolated at the crossing's mid time, or the nearest row's
  within ``max_age_s`` outside the series.

``none`` when neither has a value. Times are on the stamp clock of the crossing (a file's
unix times match a vehicle whose stamps are wall time: the simulator's ``stamp_origin:=wall``).
"""
from __future__ import annotations

import bisect
import csv
import math
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timezone
from statistics import median
from typing import Dict, List, Optional, Tuple

VEHICLE, FILE, NONE = "vehicle", "file", "none"
#: a reading outside this is a unit or sensor error (Kelvin, Fahrenheit, a stuck ADC)
PLAUSIBLE_C = (-80.0, 80.0)
#: readings a vehicle's buffer keeps (~1 h at 1 Hz); older ones are dropped first
BUFFER_READINGS = 4096


@dataclass(frozen=True)
class TemperatureConfig:
    """file: the weather series CSV ('' = none). max_age_s: how far from a crossing a reading
    (or the end of the series) may be and still stand for it."""

    file: str = ""
    max_age_s: float = 600.0

    def __post_init__(self):
        if not self.max_age_s >= 0.0:
            raise ValueError(f"max_age_s={self.max_age_s!r}: must be >= 0 s")


class ReadingsBuffer:
    """One vehicle's temperature readings, (t_s, deg C) in arrival order, the newest kept."""

    def __init__(self, maxlen: int = BUFFER_READINGS):
        self.readings: deque = deque(maxlen=maxlen)

    def add(self, t_s: float, temperature_c: float) -> None:
        # an implausible reading is a unit or sensor fault, not weather: never a crossing's value
        if math.isfinite(t_s) and PLAUSIBLE_C[0] <= temperature_c <= PLAUSIBLE_C[1]:
            self.readings.append((float(t_s), float(temperature_c)))

    def over(self, t_enter_s: float, t_exit_s: float, max_age_s: float) -> Optional[float]:
        """Median of the readings within the crossing, else the nearest within max_age_s."""
        inside = [c for t, c in self.readings if t_enter_s <= t <= t_exit_s]
        if inside:
            return float(median(inside))
        best = None
        for t, c in self.readings:
            gap = t_enter_s - t if t < t_enter_s else t - t_exit_s
            if gap <= max_age_s and (best is None or gap < best[0]):
                best = (gap, c)
        return None if best is None else best[1]


def _time_s(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        pass
    when = datetime.fromisoformat(text.strip())
    if when.tzinfo is None:
        when = when.replace(tzinfo=timezone.utc)
    return when.timestamp()


@dataclass
class TemperatureSeries:
    """Per bridge id ('' = every bridge) the rows (t_s, deg C), in time order."""

    path: str
    rows: Dict[str, Tuple[List[float], List[float]]] = field(default_factory=dict)

    def value_at(self, t_s: float, bridge_id: str, max_age_s: float) -> Optional[float]:
        series = self.rows.get(bridge_id) or self.rows.get("")
        if not series or not math.isfinite(t_s):
            return None
        times, values = series
        i = bisect.bisect_left(times, t_s)
        if i < len(times) and times[i] == t_s:
            return values[i]
        if i == 0:
            return values[0] if times[0] - t_s <= max_age_s else None
        if i == len(times):
            return values[-1] if t_s - times[-1] <= max_age_s else None
        w = (t_s - times[i - 1]) / (times[i] - times[i - 1])
        return values[i - 1] + w * (values[i] - values[i - 1])


def load_series(path: str) -> TemperatureSeries:
    """The weather series of a CSV file (see the module docstring); ValueError in one line
    naming the file (and the line) for anything it cannot use."""
    what = f"temperature.file={path!r}"
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{what}: cannot read it ({exc})") from None
    if not lines:
        raise ValueError(f"{what}: empty (expected a header row: time,temperature_c[,bridge_id])")
    header = [h.strip() for h in lines[0]]
    if "time" not in header or "temperature_c" not in header:
        raise ValueError(f"{what}: needs the columns time and temperature_c "
                         f"(header found: {','.join(header)})")
    it, ic = header.index("time"), header.index("temperature_c")
    ib = header.index("bridge_id") if "bridge_id" in header else None
    by_bridge: Dict[str, list] = {}
    for n, row in enumerate(lines[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) < len(header):
            raise ValueError(f"{what} line {n}: {len(row)} columns, the header has {len(header)}")
        try:
            t = _time_s(row[it])
        except ValueError:
            raise ValueError(f"{what} line {n}: time {row[it]!r} is neither ISO-8601 "
                             f"(2026-07-01T12:00:00Z) nor unix seconds") from None
        try:
            c = float(row[ic])
        except ValueError:
            raise ValueError(f"{what} line {n}: temperature_c {row[ic]!r} is not a number") from None
        if not (math.isfinite(t) and PLAUSIBLE_C[0] <= c <= PLAUSIBLE_C[1]):
            raise ValueError(f"{what} line {n}: temperature_c {c:g} outside {PLAUSIBLE_C[0]:g}.."
                             f"{PLAUSIBLE_C[1]:g} deg C (not Celsius?)")
        by_bridge.setdefault(row[ib].strip() if ib is not None else "", []).append((t, c))
    if not by_bridge:
        raise ValueError(f"{what}: no rows below the header")
    rows = {}
    for bridge_id, pts in by_bridge.items():
        pts.sort()
        rows[bridge_id] = ([t for t, _ in pts], [c for _, c in pts])
    return TemperatureSeries(path, rows)


class CrossingTemperature:
    """Every vehicle's readings and the weather series: the temperature of a crossing."""

    def __init__(self, config: TemperatureConfig = TemperatureConfig(),
                 series: Optional[TemperatureSeries] = None):
        self.config, self.series = config, series
        self.buffers: Dict[str, ReadingsBuffer] = {}

    def add_reading(self, vehicle_id: str, t_s: float, temperature_c: float) -> None:
        self.buffers.setdefault(vehicle_id, ReadingsBuffer()).add(t_s, temperature_c)

    def of_crossing(self, vehicle_id: str, bridge_id: str, t_enter_s: float,
                    t_exit_s: float) -> Tuple[float, str]:
        """(deg C or NaN, 'vehicle' | 'file' | 'none')."""
        buffer = self.buffers.get(vehicle_id)
        value = buffer.over(t_enter_s, t_exit_s, self.config.max_age_s) if buffer else None
        if value is not None:
            return value, VEHICLE
        if self.series is not None:
            value = self.series.value_at(0.5 * (t_enter_s + t_exit_s), bridge_id, self.config.max_age_s)
            if value is not None:
                return float(value), FILE
        return math.nan, NONE
