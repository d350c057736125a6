"""Driver scenario files (tools/scenario_file.py): interpolation, defaults, the errors that
name the column and the line, and the shipped scenarios under scenarios/."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from scenario_file import (  # noqa: E402
    DEFAULTS, SCENARIO_DIR, ScenarioError, brake_torque, load_scenario, parse_scenario)

KMH = 1 / 3.6

GOOD = """# a comment
time,drv_pedal,drv_selector,veh_grade

0.0, 0.0, 1, 0.0
1.0, 0.5, 0, 0.1
3.0, 0.5, -1, -0.1
"""


def test_linear_interpolation_and_held_selector():
    s = parse_scenario(GOOD)
    assert s.value("drv_pedal", 0.25) == pytest.approx(0.125, abs=1e-12)
    assert s.value("veh_grade", 2.0) == pytest.approx(0.0, abs=1e-12)
    assert s.value("veh_grade", 1.5) == pytest.approx(0.05, abs=1e-12)
    # selector: the last breakpoint at or before t, not an interpolation
    assert s.at(0.99)["drv_selector"] == 1
    assert s.at(1.0)["drv_selector"] == 0
    assert s.at(2.99)["drv_selector"] == 0
    assert isinstance(s.at(2.0)["drv_selector"], int)
    # held beyond both ends
    assert s.value("drv_pedal", -1.0) == 0.0 and s.value("drv_pedal", 10.0) == 0.5
    assert s.at(10.0)["drv_selector"] == -1
    assert s.duration == 3.0


def test_missing_columns_take_the_defaults():
    s = parse_scenario(GOOD)
    assert np.all(s.columns["drv_brake"] == DEFAULTS["drv_brake"])
    assert s.at(1.7)["drv_brake"] == DEFAULTS["drv_brake"]


def test_equal_times_make_a_jump():
    s = parse_scenario("time,drv_pedal\n0,0\n1,0\n1,1\n2,1\n")
    assert s.value("drv_pedal", 0.999) == pytest.approx(0.0)
    assert s.value("drv_pedal", 1.0) == 1.0
    assert s.value("drv_pedal", 1.5) == 1.0


def test_sample_matches_value():
    s = parse_scenario(GOOD)
    out = s.sample(np.array([0.0, 0.5, 2.0]))
    assert list(out["time"]) == [0.0, 0.5, 2.0]
    assert out["drv_pedal"] == pytest.approx([0.0, 0.25, 0.5])
    assert set(out) == {"time", "drv_pedal", "drv_brake", "drv_selector", "veh_grade"}


def test_brake_torque_mapping():
    assert brake_torque(0.0) == 0.0
    assert brake_torque(0.25) == pytest.approx(1000.0)
    assert brake_torque(1.0) == pytest.approx(4000.0)


@pytest.mark.parametrize("text,column,line,fragment", [
    ("time,drv_pedal,drv_throttle\n0,0,0\n", "drv_throttle", 1, "unknown column"),
    ("t,drv_pedal\n0,0\n", "t", 1, "first column"),
    ("time,drv_pedal,drv_pedal\n0,0,0\n", "drv_pedal", 1, "twice"),
    ("time,drv_pedal\n0,0\n2,0.1\n1,0.2\n", "time", 4, "time goes back"),
    ("time,drv_pedal\n0,0\n1,1\n1,0\n1,0.5\n", "time", 5, "three rows"),
    ("time,drv_pedal\n-1,0\n", "time", 2, "negative"),
    ("time,drv_pedal\n0,0\n1,nan\n", "drv_pedal", 3, "not a finite"),
    ("time,drv_brake\n0,0\n1,inf\n", "drv_brake", 3, "not a finite"),
    ("time,drv_pedal\nnan,0\n", "time", 2, "not a finite"),
    ("time,drv_pedal\n0,1.2\n", "drv_pedal", 2, "out of range"),
    ("time,drv_brake\n0,-0.1\n", "drv_brake", 2, "out of range"),
    ("# c\ntime,veh_grade\n0,0\n5,0.31\n", "veh_grade", 4, "out of range"),
    ("time,drv_selector\n0,2\n", "drv_selector", 2, "out of range"),
    ("time,drv_selector\n0,0.5\n", "drv_selector", 2, "not one of"),
    ("time,drv_pedal\n0,abc\n", "drv_pedal", 2, "not a number"),
    ("time,drv_pedal\n0,\n", "drv_pedal", 2, "empty cell"),
])
def test_bad_input_names_the_column_and_line(text, column, line, fragment):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(text, source="bad.csv")
    assert e.value.column == column
    assert e.value.line == line
    msg = str(e.value)
    assert fragment in msg and repr(column) in msg and f"line {line}" in msg
    assert msg.startswith("bad.csv")


def test_wrong_cell_count_names_the_line():
    with pytest.raises(ScenarioError, match="line 3") as e:
        parse_scenario("time,drv_pedal\n0,0\n1,0,0\n")
    assert e.value.line == 3


@pytest.mark.parametrize("text", ["", "# only a comment\n", "time,drv_pedal\n"])
def test_empty_files_are_refused(text):
    with pytest.raises(ScenarioError):
        parse_scenario(text)


def test_reference_drive_file():
    """The shipped reference drive: flat, D throughout, launch from rest at 30 % pedal after
    the brake is released, a kickdown step to 100 % at rate >= 2 /s (§4.8), a tip-out, and
    braking to the end; under 90 s."""
    s = load_scenario(SCENARIO_DIR / "reference_drive.csv")
    assert s.duration <= 90.0
    t = np.arange(0.0, s.duration, 0.01)
    x = s.sample(t)
    assert np.all(x["veh_grade"] == 0.0)
    assert np.all(x["drv_selector"] == 1)
    assert x["drv_brake"][0] == 1.0 and x["drv_pedal"][0] == 0.0
    launch = np.argmax(x["drv_pedal"] >= 0.3 - 1e-12)
    assert x["drv_brake"][launch] == 0.0, "brake released before the launch pedal"
    assert x["drv_pedal"][launch:launch + 2000] == pytest.approx(0.3)  # 20 s at 30 %
    kick = np.argmax(x["drv_pedal"] >= 0.95)
    assert t[kick] > t[launch] + 20.0
    rate = np.max(np.diff(x["drv_pedal"]) / np.diff(t))
    assert rate >= 2.0
    tip = kick + np.argmax(x["drv_pedal"][kick:] == 0.0)
    assert t[tip] > t[kick] + 2.0
    assert np.all(x["drv_brake"][-100:] > 0.0) and np.all(x["drv_pedal"][-100:] == 0.0)
    # pedal and brake never together
    assert not np.any((x["drv_pedal"] > 0) & (x["drv_brake"] > 0))


def test_hill_start_file():
    s = load_scenario(SCENARIO_DIR / "hill_start.csv")
    x = s.sample(np.arange(0.0, s.duration, 0.01))
    assert x["veh_grade"] == pytest.approx(math.atan(0.10), abs=1e-4)
    assert x["drv_brake"][0] == 1.0 and x["drv_pedal"][0] == 0.0
    assert x["drv_pedal"][-1] == pytest.approx(0.3) and x["drv_brake"][-1] == 0.0
    assert np.all(x["drv_selector"] == 1)
