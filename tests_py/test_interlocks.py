"""E13 interlocks in closed loop (estimation-and-control §4.9, §6.3 E13) through the packed
FMUs and tools/closed_loop.py (1 ms step = one control period). E13 (b) and (d) are in
test_closed_loop.py; here (a): high setpoints injected for both clutches outside the torque
phase through the controller's test hook `ctl_test_p_inject` → I1.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from closed_loop import LAUNCH_30, run_closed_loop  # noqa: E402

BAR = 1e5
RPM = np.pi / 30.0
TIEUP_CMD = 1  # ctl_fault bit of I1
P_KP_K2 = 0.95 * BAR  # ctl_P_kp_K2 default
T_INJ = 5.5  # s: cruising in 3rd on K1 with 4th preselected on shaft 2 (LAUNCH_30)


@pytest.fixture(scope="module")
def injected(plant_fmu_path, controller_fmu_path):
    sc = {**LAUNCH_30, "duration": 6.5,
          "set_at": [(T_INJ, "controller", "ctl_test_p_inject", 8.0 * BAR)]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    return log


def test_e13a_precondition_both_shafts_engaged_no_torque_phase(injected):
    """At the injection 3rd (shaft 1, K1 locked) and 4th (shaft 2) are engaged, the
    sequencer is outside the torque phase and no fault is latched yet."""
    k = int(np.searchsorted(injected["time"], T_INJ))
    assert injected["dct_gear_1"][k] == 3 and injected["dct_gear_2"][k] == 4
    assert injected["clu1_stuck"][k] > 0.5
    assert int(injected["ctl_phase"][k]) % 10 != 2
    assert int(injected["ctl_fault"][k]) == 0


def test_e13a_i1_acts_within_one_control_period(injected):
    """The first step run with the hook already reports TIEUP_CMD and commands K2 (the
    clutch of the non-scheduled shaft) at or below its kiss point, and keeps it there;
    the scheduled K1 takes the injected 8 bar (within L1/L2)."""
    t = injected["time"]
    after = t > T_INJ + 1e-9  # rows computed by steps that started at or after T_INJ
    k1 = int(np.argmax(after))
    assert int(injected["ctl_fault"][k1]) & TIEUP_CMD, injected["ctl_fault"][k1]
    assert np.all(injected["ctl_p_cmd_K2"][after] <= P_KP_K2 + 1.0)
    before = (t > T_INJ - 0.2) & ~after
    assert injected["ctl_p_cmd_K2"][before].max() < P_KP_K2  # open before the injection
    end = t > T_INJ + 0.2
    assert np.all(np.abs(injected["ctl_p_cmd_K1"][end] - 8.0 * BAR) < 0.01 * BAR)


def test_e13a_no_physically_impossible_plant_state(injected):
    """The plant never sees a tie-up: K2 carries no more than open-clutch drag, no two
    gears on a shaft, K1 stays locked in 3rd, the engine keeps running."""
    t = injected["time"]
    after = t > T_INJ
    assert np.abs(injected["clu2_T"][after]).max() < 10.0
    assert not np.any(injected["dct_tieup_fault"] > 0.5)
    assert np.all(injected["clu1_stuck"][after] > 0.5)
    assert injected["eng_speed"][after].min() > 1000.0 * RPM
