"""Driver scenario files: a small CSV format for the driver and road inputs of a drive.

Format (one header line, then one row per breakpoint; ``#`` starts a comment line, blank
lines are ignored)::

    time,drv_pedal,drv_brake,drv_selector,veh_grade
    0.0, 0.0, 1.0, 1, 0.0
    1.0, 0.3, 0.0, 1, 0.0

- The first column is ``time`` [s]: finite, >= 0, non-decreasing. Two rows may share a time
  (a jump: the second row holds from that instant on); three may not.
- The other columns are any of (interface.md, plant-model §9.1):

  ========================  ==========  ==========================================
  column                    range       between breakpoints
  ========================  ==========  ==========================================
  ``drv_pedal`` [1]         0 … 1       linear
  ``drv_brake`` [1]         0 … 1       linear
  ``drv_selector`` [-]      −1, 0, 1    held (the last breakpoint at or before t)
  ``veh_grade`` [rad]       −0.3 … 0.3  linear
  ========================  ==========  ==========================================

  A column left out takes its value from ``DEFAULTS``. Before the first breakpoint the first
  row holds, after the last the last row holds.
- Anything else (an unknown or repeated column, an empty cell, a number that does not parse,
  NaN/inf, a value out of range, a time going back) raises ``ScenarioError`` naming the
  column and the file line.

The master maps the brake pedal to the plant's brake torque with ``brake_torque`` (linear up
to the plant's ``T_b,max`` = 4000 N·m, plant-model §5.4) and sets the ``drv_*`` values on
the controller, ``veh_grade`` on the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TIME = "time"
# column -> (lower bound, upper bound)
RANGES: dict[str, tuple[float, float]] = {
    "drv_pedal": (0.0, 1.0),
    "drv_brake": (0.0, 1.0),
    "drv_selector": (-1.0, 1.0),
    "veh_grade": (-0.3, 0.3),
}
HELD = frozenset({"drv_selector"})  # zero-order hold; the others interpolate linearly
INTEGER = frozenset({"drv_selector"})
DEFAULTS: dict[str, float] = {"drv_pedal": 0.0, "drv_brake": 0.0, "drv_selector": 1.0,
                              "veh_grade": 0.0}
BRAKE_TORQUE_MAX = 4000.0  # N.m, plant-model §5.4 T_b,max (= max of veh_brake_torque_cmd)


class ScenarioError(ValueError):
    """A scenario file that cannot be used. ``column`` and ``line`` (1-based file line) say
    where, when the problem has a place; the message always names them."""

    def __init__(self, message: str, column: str | None = None, line: int | None = None,
                 source: str = "<string>"):
        where = source
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column!r}"
        super().__init__(f"{where}: {message}")
        self.column = column
        self.line = line
        self.source = source


@dataclass(frozen=True)
class Scenario:
    """Breakpoints of a parsed scenario: ``time`` and one array per column (all columns of
    RANGES are present; those absent from the file are constant at their default)."""

    time: np.ndarray
    columns: dict[str, np.ndarray]
    source: str = "<string>"

    @property
    def duration(self) -> float:
        """Time of the last breakpoint [s]."""
        return float(self.time[-1])

    def value(self, name: str, t: float) -> float:
        """Value of column ``name`` at time ``t`` (linear or held, see the module doc)."""
        if name not in self.columns:
            raise KeyError(f"{name!r} is not a scenario column (known: {sorted(RANGES)})")
        x, tt = self.columns[name], self.time
        # index of the last breakpoint at or before t (the later of two equal times)
        k = int(np.searchsorted(tt, t, side="right")) - 1
        if k < 0:
            return float(x[0])
        if k >= len(tt) - 1 or name in HELD:
            return float(x[k])
        t0, t1 = tt[k], tt[k + 1]
        a = (t - t0) / (t1 - t0)  # t1 > t0: equal times are never a (k, k+1) pair here
        return float(x[k] * (1.0 - a) + x[k + 1] * a)

    def at(self, t: float) -> dict[str, float]:
        """All columns at time ``t``; ``drv_selector`` as an int."""
        out: dict[str, float] = {}
        for name in RANGES:
            v = self.value(name, t)
            out[name] = int(round(v)) if name in INTEGER else v
        return out

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Every column at each of ``times`` (plus ``time``), e.g. for a plot or a log."""
        times = np.asarray(times, dtype=float)
        out = {TIME: times}
        for name in RANGES:
            out[name] = np.array([self.value(name, t) for t in times])
        return out


def brake_torque(drv_brake: float) -> float:
    """The plant's ``veh_brake_torque_cmd`` [N.m] for a brake pedal position 0…1."""
    return BRAKE_TORQUE_MAX * min(1.0, max(0.0, drv_brake))


def _number(cell: str, column: str, line: int, source: str) -> float:
    if cell == "":
        raise ScenarioError("empty cell", column, line, source)
    try:
        x = float(cell)
    except ValueError:
        raise ScenarioError(f"{cell!r} is not a number", column, line, source) from None
    if not math.isfinite(x):
        raise ScenarioError(f"{cell!r} is not a finite number", column, line, source)
    return x


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parses the text of a scenario file (see the module doc); raises ScenarioError."""
    rows: list[tuple[int, list[str]]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        rows.append((number, [c.strip() for c in s.split(",")]))
    if not rows:
        raise ScenarioError("no header line", source=source)
    header_line, header = rows[0]
    if header[0] != TIME:
        raise ScenarioError(f"the first column must be {TIME!r}, not {header[0]!r}",
                            header[0], header_line, source)
    seen: set[str] = set()
    for name in header[1:]:
        if name not in RANGES:
            raise ScenarioError(f"unknown column (allowed: {', '.join(RANGES)})", name,
                                header_line, source)
        if name in seen:
            raise ScenarioError("column given twice", name, header_line, source)
        seen.add(name)
    if len(rows) < 2:
        raise ScenarioError("no data rows", source=source, line=header_line)

    times: list[float] = []
    values: dict[str, list[float]] = {name: [] for name in header[1:]}
    for line, cells in rows[1:]:
        if len(cells) != len(header):
            raise ScenarioError(f"{len(cells)} cells, the header has {len(header)}",
                                None, line, source)
        t = _number(cells[0], TIME, line, source)
        if t < 0.0:
            raise ScenarioError(f"negative time {t}", TIME, line, source)
        if times and t < times[-1]:
            raise ScenarioError(f"time goes back ({t} after {times[-1]}): times must be "
                                f"non-decreasing", TIME, line, source)
        if len(times) >= 2 and t == times[-1] == times[-2]:
            raise ScenarioError(f"three rows at time {t} (at most two: a jump)", TIME, line,
                                source)
        times.append(t)
        for name, cell in zip(header[1:], cells[1:]):
            x = _number(cell, name, line, source)
            lo, hi = RANGES[name]
            if not lo <= x <= hi:
                raise ScenarioError(f"value {x} out of range [{lo}, {hi}]", name, line, source)
            if name in INTEGER and x != round(x):
                raise ScenarioError(f"value {x} is not one of -1, 0, 1", name, line, source)
            values[name].append(x)

    time = np.array(times)
    columns = {name: (np.array(values[name]) if name in values
                      else np.full(len(time), DEFAULTS[name])) for name in RANGES}
    return Scenario(time=time, columns=columns, source=source)


def load_scenario(path: str | Path) -> Scenario:
    """Reads and parses a scenario file; raises ScenarioError (or OSError)."""
    p = Path(path)
    return parse_scenario(p.read_text(encoding="utf-8"), source=str(p))


SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
