"""A third-party controller (tools/timer_controller.py: timers, fixed ramps, fixed shift
speeds, no model) drives DctPlant through the interface names only: from a standstill in
neutral it engages 1st and 2nd, launches on K1 and upshifts 1->2 and 2->3 clutch to
clutch. The plant needs nothing from the project's own controller."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import shift_metrics as sm  # noqa: E402
from timer_controller import SENSORS, TimerController, run_timer_drive  # noqa: E402

RATIO = {1: 3.462 * 4.058, 2: 2.050 * 4.058, 3: 1.300 * 4.058}
RPM = np.pi / 30
# interface.md: controller outputs = plant inputs, controller inputs = plant outputs
INTERFACE_INPUTS = {"eng_throttle_cmd", "eng_spark_adv", "hyd_i_N215", "hyd_i_N216",
                    "hyd_i_N217", "hyd_i_N218", "hyd_u_N88", "hyd_u_N89", "hyd_u_N90",
                    "hyd_u_N91", "hyd_u_N92"}
INTERFACE_OUTPUTS = {"eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "hyd_p_c1",
                     "hyd_p_c2", "hyd_p_line", "act_x_SF13", "act_x_SF24", "act_x_SF5N",
                     "act_x_SF6R", "oil_T", "eng_p_man"}
RECORD = ("eng_speed", "dct_w_diff", "dct_w_in1", "dct_w_in2", "clu1_stuck", "clu2_stuck",
          "clu1_T", "clu2_T", "veh_a", "veh_v", "dct_T_halfshaft", "dct_gear_1", "dct_gear_2",
          "dct_tieup_fault", "eng_running")


def test_the_controller_uses_interface_names_only():
    assert set(SENSORS) <= INTERFACE_OUTPUTS
    ctl = TimerController()
    sensors = dict.fromkeys(SENSORS, 0.0)
    names = set()
    for t in np.arange(0.0, 1.0, 1e-3):  # through the standstill and the start of the launch
        sensors["act_x_SF13"] = sensors["act_x_SF24"] = 0.008 if t > 0.1 else 0.0
        names |= set(ctl.step(float(t), sensors))
    assert names <= INTERFACE_INPUTS


@pytest.fixture(scope="module")
def timer_drive():
    return run_timer_drive(7.0, record=RECORD)


def test_launch_and_two_upshifts(timer_drive):
    r, ctl = timer_drive
    t = r["time"]
    events = [e for _, e in ctl.log]
    assert events[0] == "launch" and "in 2" in events and "in 3" in events
    assert "3rd preselected" in events
    # the engine never stalls and stays above 650 rpm (E15's stall criterion)
    assert r["eng_running"].all()
    assert r["eng_speed"].min() > 650 * RPM
    # ground truth: 1st and 2nd engaged at standstill, 3rd and 2nd at the end
    assert r["dct_gear_1"][np.searchsorted(t, 0.3)] == 1
    assert r["dct_gear_2"][np.searchsorted(t, 0.3)] == 2
    assert r["dct_gear_1"][-1] == 3 and r["dct_gear_2"][-1] == 2
    # the locked ratios: K1 in 1st after the launch, K2 in 2nd, K1 in 3rd at the end
    s1, s2 = r["clu1_stuck"] > 0.5, r["clu2_stuck"] > 0.5
    assert not np.any(s1 & s2), "both clutches stuck at once"
    t_launch = dict((e, tt) for tt, e in ctl.log)["launch"]
    first_lock = t[np.argmax(s1)]
    assert first_lock - t_launch < 2.0
    for gear, (a, b), stuck in ((1, (first_lock, 2.6), s1), (2, (3.3, 5.3), s2),
                                (3, (6.3, 7.0), s1)):
        w = (t > a) & (t < b)
        assert stuck[w].all(), f"gear {gear}: its clutch slipped in [{a}, {b}] s"
        assert np.allclose(r["eng_speed"][w], RATIO[gear] * r["dct_w_diff"][w], atol=0.1)
    assert r["veh_v"][-1] > 8.0  # m/s: moving at about 30 km/h
    assert np.all(np.diff(r["veh_v"][t > t_launch + 0.5]) > -0.02), "rolled back"


def test_no_tieup_and_the_shifts_are_detected(timer_drive):
    r, _ = timer_drive
    assert not np.any(r["dct_tieup_fault"] > 0.5)
    assert sm.detect_faults(r) == []
    shifts = sm.detect_shifts(r)
    assert [(s.gear_from, s.gear_to, s.kind, s.power_on) for s in shifts] == [
        (1, 2, "up", True), (2, 3, "up", True)]
    for s in shifts:
        assert 0.1 < s.t_shift < 0.6 and not s.tieup
