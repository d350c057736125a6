"""E13 interlocks in closed loop (estimation-and-control §4.9, §6.3 E13) through the packed
FMUs and tools/closed_loop.py (1 ms step = one control period). E13 (b) and (d) are in
test_closed_loop.py; here (a): high setpoints injected for both clutches outside the torque
phase through the controller's test hook `ctl_test_p_inject` → I1; (c): the online
estimator hands NaN sets to its publication (test hook `ctl_test_est_nan`) → I8.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from closed_loop import LAUNCH_30, run_closed_loop  # noqa: E402
from estimation_experiments import K_T, T_REF  # noqa: E402

BAR = 1e5
RPM = np.pi / 30.0
TIEUP_CMD = 1  # ctl_fault bit of I1
ESTIMATOR = 512  # ctl_fault bit of I8
T_NAN = 2.5  # s: after the launch (K1's first window published), before the 1-2
P_KP_K2 = 0.95 * BAR  # ctl_P_kp_K2 default
T_INJ = 5.8  # s: cruising in 3rd on K1 with 4th preselected on shaft 2 (LAUNCH_30; its
# preselection, pushed home to the end stop, ends at 5.6 s)


@pytest.fixture(scope="module")
def injected(plant_fmu_path, controller_fmu_path):
    sc = {**LAUNCH_30, "duration": T_INJ + 1.0,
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


@pytest.fixture(scope="module")
def est_runs(plant_fmu_path, controller_fmu_path):
    runs = {}
    for name, extra in (("ref", []), ("nan", [(T_NAN, "controller", "ctl_test_est_nan", True)])):
        log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                              {**LAUNCH_30, "duration": 9.0, "set_at": extra})
        assert log["_error"] is None, log["_error"]
        runs[name] = log
    return runs


def window_ends(log, c, t_from):
    w = log[f"est_windows_K{c}"]
    k = np.nonzero(np.diff(w) > 0)[0] + 1
    return k[log["time"][k] > t_from]


def test_e13c_i8_rejects_nan_estimates_within_one_period_and_keeps_the_last_set(est_runs):
    """Every accepted window that ends after the hook (K2 at the 1-2 and 3-4, K1 at the 2-3)
    hands NaN to the publication: in the very row of the window end ctl_fault carries the
    I8 bit, the published set does not move (the run without the hook publishes a new one
    there), no output is NaN; K1 keeps the set it learned in the launch, K2 stays on θ_nom."""
    ref, nan = est_runs["ref"], est_runs["nan"]
    t = nan["time"]
    assert int(nan["ctl_fault"][t <= T_NAN + 1e-9].max()) == 0
    for c in (1, 2):
        ks = window_ends(nan, c, T_NAN)
        kr = window_ends(ref, c, T_NAN)
        assert len(ks) >= 1 and len(ks) == len(kr), (c, ks, kr)
        for k in ks:
            assert nan[f"est_valid_K{c}"][k] > 0.5  # accepted by §3.9: I8's case
            assert int(nan["ctl_fault"][k]) & ESTIMATOR, (c, t[k])
            mu = nan[f"est_mu_k_K{c}"]
            assert abs(mu[k] - mu[k - 1]) <= 1e-4 * mu[k - 1], (c, t[k], mu[k - 1], mu[k])
    # the first rejection: the bit is set in the row of the window end, not before
    k0 = min(window_ends(nan, c, T_NAN)[0] for c in (1, 2))
    assert int(nan["ctl_fault"][k0 - 1]) == 0 and int(nan["ctl_fault"][k0]) == ESTIMATOR
    # the reference run publishes new sets at these window ends: a step of the set at the
    # reference temperature (the published values without the estimator's temperature factor,
    # which moves them between window ends), against rounding-level changes the row before;
    # at least one such publication is what the hook suppresses (K2's at the 1-2: +1.7 %;
    # K1's at the 2-3 re-estimates the launch's set, 4e-10 at T_ref since the comfort
    # synchronisation moved the drive's timing, 8e-5 before: no contrast there)
    published = []
    for c in (1, 2):
        mu_ref = ref[f"est_mu_k_K{c}"] / (1.0 + K_T * (ref[f"est_T_surf_K{c}"] - T_REF))
        for k in window_ends(ref, c, T_NAN):
            assert abs(mu_ref[k - 1] - mu_ref[k - 2]) < 1e-9 * mu_ref[k]
            if abs(mu_ref[k] - mu_ref[k - 1]) > 1e-5 * mu_ref[k]:
                published.append((c, float(t[k])))
    assert (2, pytest.approx(3.5, abs=0.05)) in published, published
    for n in ("est_mu_s_K1", "est_mu_k_K1", "est_mu_v_K1", "est_mu_s_K2", "est_mu_k_K2",
              "est_mu_v_K2"):
        assert np.all(np.isfinite(nan[n])), n
    after = t > T_NAN
    assert np.all(nan["ctl_adapt_active_K1"][after] > 0.5)  # the launch's set is kept
    assert np.all(nan["ctl_adapt_active_K2"] < 0.5)  # never published: θ_nom
    assert ref["ctl_adapt_active_K2"][-1] > 0.5


def test_e13c_i8_leaves_the_drive_unharmed(est_runs):
    """The rejected estimates change nothing but the friction set: the same shifts complete
    and ctl_fault holds only the I8 bit."""
    nan = est_runs["nan"]
    assert int(nan["ctl_fault"][-1]) == ESTIMATOR
    assert not np.any(nan["dct_tieup_fault"] > 0.5)
    assert nan["ctl_gear_cur"][-1] == est_runs["ref"]["ctl_gear_cur"][-1] == 4
