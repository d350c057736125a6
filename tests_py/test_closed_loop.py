"""Closed loop DctController + DctPlant through the packed FMUs (tools/closed_loop.py: fmpy
FMU2Slave for both, 1 ms step, same-name wiring, the master sets veh_brake_torque_cmd from
drv_brake), both FMUs with their default parameters. Launch at 30 % pedal from rest (E15)
with the 1→2 and 2→3 power-on upshifts that follow on the schedule (E1, E10), and the hill
start, on both hydraulic levels of the plant (the physical default and the reduced one: one
controller calibration for both, estimation-and-control §4.11); thresholds of
estimation-and-control §6.3/§6.4.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from closed_loop import (  # noqa: E402
    DRIVE_CYCLE, LAUNCH_30, LEVEL_NAMES, LEVELS, run_closed_loop, shift_metrics, time_to_speed,
)
from shift_metrics import jerk as _jerk  # noqa: E402

RPM = np.pi / 30.0
PEDAL_STEP = 1.0  # s, LAUNCH_30: brake released at 0.9-1.0 s, pedal 0.3 from 1.0 s


# the plant's hydraulic levels every launch test runs on: 1 (physical, the plant's default)
# and 0 (reduced), with the same controller defaults
@pytest.fixture(scope="module", params=sorted(LEVELS, reverse=True), ids=LEVEL_NAMES.get)
def launch(request, plant_fmu_path, controller_fmu_path):
    log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**LAUNCH_30, "duration": 6.0, "plant_start": LEVELS[request.param]})
    assert log["_error"] is None, (log["_error"], log["_logs"]["plant"][-3:])
    log["_level"] = request.param
    return log


def test_launch_reaches_20_kmh_within_4_s_without_stall(launch):
    """E15: 20 km/h within 4 s of the pedal step, engine above 650 rpm and running."""
    t20 = time_to_speed(launch, 20.0, PEDAL_STEP)
    assert t20 is not None and t20 < 4.0, t20
    assert launch["eng_running"].min() > 0.5
    assert launch["eng_speed"].min() > 650.0 * RPM, launch["eng_speed"].min() / RPM


def test_cold_oil_launch_reaches_20_kmh_without_fault(plant_fmu_path, controller_fmu_path):
    """LAUNCH_30 with the oil at 20 degC (plant init_T_oil), both FMUs otherwise on their
    defaults: 20 km/h within 5 s of the pedal step, no controller fault. Before cooling on
    demand (ctl_T_cool_on) and the flow-dependent wetting of an open pack (clu*_phi_0,
    clu*_Q_flood) the car did not move: the open K1's flooded cold drag (12 N.m at idle slip,
    42 N.m at the 1st-gear idler against an index torque of 13.6 N.m at the actuator's full
    force) spun shaft 1 up between the ring and the dogs (6-14 rad/s at s3 against dw_dog 3),
    FORK_TIMEOUT; now N218 is closed while no clutch slips in cold oil, and the unfed pack's
    residual film drags a quarter of that."""
    log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**LAUNCH_30, "duration": 6.0, "plant_start": {"init_T_oil": 293.15}})
    assert log["_error"] is None, log["_error"]
    t20 = time_to_speed(log, 20.0, PEDAL_STEP)
    assert t20 is not None and t20 < 5.0, (t20, log["veh_v"].max() * 3.6)
    assert int(log["ctl_fault"].max()) == 0, int(log["ctl_fault"].max())


def test_cold_oil_launch_fails_with_the_cooling_flow_on(plant_fmu_path, controller_fmu_path):
    """The converse of the test above, the reason for cooling on demand: with N218 cooling at
    its base current in 20 degC oil (ctl_T_cool_on below the oil temperature) the open packs
    run flooded, the shaft of 1st spins up between the ring and the dogs, and the fork times
    out (ctl_fault FORK_TIMEOUT, 128) with the car at rest."""
    log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**LAUNCH_30, "duration": 3.0, "plant_start": {"init_T_oil": 293.15},
                           "controller_start": {"ctl_T_cool_on": 250.0}})
    assert log["_error"] is None, log["_error"]
    assert int(log["ctl_fault"].max()) & 128, int(log["ctl_fault"].max())
    assert log["veh_v"].max() < 0.1, log["veh_v"].max()


def test_launch_takes_up_the_drive_without_a_jerk_spike(launch):
    """The launch's take-up (from the pedal step to 0.5 s after K1 sticks in 1st): the 20 Hz
    jerk (§6.1) within ±60 m/s³ and the vehicle's acceleration under 5.2 m/s² at 30 % pedal;
    the engine at most 20 % over n_launch (1600 rpm) until K1 sticks. Before the launch rework (the reference's
    clock and the spark taking what the clutch's S-curve rate limit holds back, the close from
    the slip's own rate) this launch had +132/-45 (physical) and +78/-52 m/s³ (reduced) with
    5.5 m/s²; now about +55/-12 and +43/-6. A comfortable take-up is nearer 10-20 m/s³: what
    is left is the landing of the film on the physical level and the tyre's start from rest
    (not analysed)."""
    t = launch["time"]
    a_f, j = _jerk(t, launch["veh_a"])
    k = np.nonzero((t > PEDAL_STEP) & (launch["clu1_stuck"] > 0.5)
                   & (launch["dct_gear_1"] == 1))[0]
    assert k.size, "K1 never locked in 1st"
    w = (t >= PEDAL_STEP) & (t <= t[k[0]] + 0.5)
    assert j[w].max() < 60.0 and j[w].min() > -60.0, (j[w].max(), j[w].min())
    assert a_f[w].max() < 5.2, a_f[w].max()
    slipping = (t >= PEDAL_STEP) & (t <= t[k[0]])
    n_max = launch["eng_speed"][slipping].max()
    assert n_max < 1.2 * 1600.0 * RPM, n_max / RPM


def test_launch_locks_k1_in_first(launch):
    """The launch clutch K1 locks in 1st (plant Karnopp flag), at a lock-up slip rate below
    100 rad/s² (E15) over the last 20 ms before the lock."""
    t = launch["time"]
    stuck = launch["clu1_stuck"] > 0.5
    k = np.nonzero((t > PEDAL_STEP) & stuck & (launch["dct_gear_1"] == 1))[0]
    assert k.size, "K1 never locked in 1st"
    k0 = k[0]
    slip = launch["eng_speed"] - launch["dct_w_in1"]
    n20 = 20
    rate = abs(slip[k0] - slip[k0 - n20]) / (t[k0] - t[k0 - n20])
    assert rate <= 100.0, rate


def test_upshifts_1_2_3_complete(launch):
    """The schedule upshifts 1→2 and 2→3 on the way (30 % pedal: 19.1 and 32.3 km/h); each
    completes with the on-coming clutch locked on its gear (plant truth), no tie-up."""
    m = shift_metrics(launch)
    assert [(s["from"], s["to"]) for s in m[:2]] == [(1, 2), (2, 3)], m
    for s in m[:2]:
        assert s["t_lock"] is not None, s
        k = int(np.searchsorted(launch["time"], s["t_lock"]))
        shaft, clutch = (2, 2) if s["to"] == 2 else (1, 1)
        assert launch[f"dct_gear_{shaft}"][k] == s["to"]
        assert launch[f"clu{clutch}_stuck"][k] > 0.5
        assert not s["tieup_fault"]
    # vehicle speed at the 1→2 command is on the schedule line (±1 km/h, 100 ms debounce)
    k12 = int(np.searchsorted(launch["time"], m[0]["t_cmd"]))
    assert abs(launch["veh_v"][k12] * 3.6 - 19.1) < 1.5, launch["veh_v"][k12] * 3.6
    assert int(launch["ctl_fault"][-1]) == 0
    assert not np.any(launch["dct_tieup_fault"] > 0.5)


def test_target_gear_is_never_neutral_while_driving(launch):
    """ctl_gear_tgt (diagnostic, used by the §6.1 command detection) stays on a gear from
    the launch engagement on: no glitch to 0 when a shift locks."""
    t = launch["time"]
    k = t > 2.5  # K1 engaged in 1st after the launch
    assert np.all(launch["ctl_gear_tgt"][k] >= 1), np.unique(launch["ctl_gear_tgt"][k])


def test_nominal_upshift_band(launch):
    """§6.4 nominal band for the power-on upshifts: command to lock ≤ 0.8 s, flare ≤ 30 rpm,
    torque phase 0.10–0.25 s, inertia phase 0.25–0.50 s, no interlock fault."""
    for s in shift_metrics(launch)[:2]:
        assert s["t_shift"] <= 0.8, s
        assert s["flare_rpm"] <= 30.0, s
        assert 0.10 <= s["t_tp"] <= 0.25, s
        assert 0.25 <= s["t_ip"] <= 0.50, s
        assert s["ctl_fault"] == 0, s


def _band(s):
    """§6.4 nominal-band metrics other than the phase times, t_shift and F, with their limits
    (j_peak is the full-window value: the 50 ms after t_lock are not excluded)."""
    return {"j_peak": (s["j_peak"], 10.0), "D_excess": (s["D_excess"], 0.10),
            "O": (s["O"], 0.15), "e_rms_rel": (s["e_rms_rel"], 0.05),
            "post_lock_p2p_rel": (s["post_lock_p2p_rel"], 0.2),
            "slip_rate_lock": (s["slip_rate_lock"], 100.0)}


def test_nominal_upshift_quality_e1(launch):
    """E1 (1-2) and E10's 2-3 at 30 % pedal, §6.4 nominal band: jerk peak <= 10 m/s³ over the
    whole window [t_cmd, t_lock + 0.5 s], torque dip beyond the ratio change D_excess <= 0.10,
    overshoot O <= 0.15, slip tracking e_rms <= 0.05 Δω_0, post-lock T_ax peak-to-peak
    <= 0.2 T_ax,post, lock-up slip rate <= 100 rad/s²."""
    m = shift_metrics(launch)[:2]
    for s in m:
        bad = {k: v for k, v in _band(s).items() if not v[0] <= v[1]}
        assert not bad, (s["from"], s["to"], bad)


@pytest.fixture(scope="module")
def cycle(plant_fmu_path, controller_fmu_path):
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, DRIVE_CYCLE)
    assert log["_error"] is None, (log["_error"], log["_logs"]["plant"][-3:])
    return log


def test_drive_cycle_uses_every_gear_without_fault(cycle):
    """E12-like cycle: up to 6th, a kickdown, coast and braking downshifts to a stop in D.
    Every shift completes on the plant (on-coming clutch locked), no interlock fault, no
    tie-up, no synchronizer clash on a loaded shaft, the engine never stalls."""
    m = shift_metrics(cycle)
    gears = {s["to"] for s in m}
    assert {2, 3, 4, 5, 6} <= gears, m
    assert any(s["to"] < s["from"] for s in m), "no downshift"
    for s in m:
        assert s["t_lock"] is not None, s
        assert not s["tieup_fault"], s
    assert int(cycle["ctl_fault"][-1]) == 0
    assert not np.any(cycle["dct_tieup_fault"] > 0.5)
    assert cycle["eng_running"].min() > 0.5
    assert cycle["eng_speed"].min() > 600.0 * RPM
    # kickdown at full pedal: the first shift after 9 s is a downshift
    after = [s for s in m if s["t_cmd"] > 9.0]
    assert after and after[0]["to"] < after[0]["from"], after[:2]


def test_drive_cycle_shifts_without_clutch_tieup(cycle):
    """§6.4 no tie-up: no shift of the drive cycle has opposed clutch torques (§6.1: the
    smaller above 30 % of the larger for 20 ms) — among them the kickdown (the on-coming
    clutch fills as the engine nears its new speed), the tip-out during a power-on
    upshift's fill (it becomes a coast upshift) and the coast upshifts after it (no squeeze
    against the locked off-going clutch, which drains once released)."""
    bad = [(s["from"], s["to"], s["faults"]) for s in shift_metrics(cycle) if s["tieup"]]
    assert not bad, bad


def test_drive_cycle_ends_at_rest_in_first_with_both_clutches_open(cycle):
    """Stopped with the brake held: 1st on shaft 1, 2nd preselected, K1 at the kiss point
    (no torque), K2 open; the engine idles at 750 ± 60 rpm."""
    t = cycle["time"]
    end = t > t[-1] - 2.0
    assert np.all(np.abs(cycle["veh_v"][end]) < 0.05)
    assert np.all(cycle["dct_gear_1"][end] == 1) and np.all(cycle["dct_gear_2"][end] == 2)
    assert np.all(np.abs(cycle["clu1_T"][end]) < 10.0)
    assert np.all(np.abs(cycle["clu2_T"][end]) < 10.0)
    n = cycle["eng_speed"][end] / RPM
    assert abs(n.mean() - 750.0) < 60.0 and n.min() > 650.0, (n.min(), n.mean(), n.max())


@pytest.mark.parametrize("level", sorted(LEVELS, reverse=True), ids=LEVEL_NAMES.get)
def test_hill_start_rolls_back_less_than_10_cm(plant_fmu_path, controller_fmu_path, level):
    """E15 hill start on a 10 % grade, on both hydraulic levels: brake released as the pedal
    is pressed; roll-back < 0.1 m, 20 km/h reached, no stall, no fault."""
    sc = {"duration": 6.0, "drv_selector": [(0.0, 1)], "brake_torque_max": 3000.0,
          "drv_brake": [(0.0, 1.0), (1.4, 1.0), (1.5, 0.0)],
          "drv_pedal": [(0.0, 0.0), (1.5, 0.0), (1.501, 0.3)],
          "veh_grade": [(0.0, float(np.arctan(0.10)))], "plant_start": LEVELS[level]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    t, x = log["time"], log["veh_x"]
    k = t >= 1.4
    assert x[k][0] - x[k].min() < 0.1
    assert time_to_speed(log, 20.0, 1.5) is not None
    assert log["eng_speed"].min() > 650.0 * RPM
    assert int(log["ctl_fault"][-1]) == 0


def test_reverse_launch_moves_backwards(plant_fmu_path, controller_fmu_path):
    """Selector R: reverse on shaft 1 (SF6R −), K1 slip launch, the vehicle moves backwards."""
    sc = {"duration": 4.0, "drv_selector": [(0.0, -1)], "brake_torque_max": 3000.0,
          "drv_brake": [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)],
          "drv_pedal": [(0.0, 0.0), (1.0, 0.0), (1.001, 0.2)]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    assert log["dct_gear_1"][-1] == -1
    assert log["veh_v"][-1] < -2.0
    assert log["eng_speed"].min() > 650.0 * RPM
    assert int(log["ctl_fault"][-1]) == 0


def test_neutral_transmits_no_torque(plant_fmu_path, controller_fmu_path):
    """Selector N with the pedal pressed: both clutches stay open (|T| < 5 N·m, the drag of
    open wet clutches), the engine is speed-limited, then D engages without a fault."""
    sc = {"duration": 4.0, "drv_selector": [(0.0, 0), (2.0, 1)], "brake_torque_max": 3000.0,
          "drv_brake": [(0.0, 1.0)], "drv_pedal": [(0.0, 0.5), (1.5, 0.5), (1.6, 0.0)]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    n = log["time"] < 2.0
    assert np.all(log["ctl_phase"][n] % 10 == 8)
    assert np.abs(log["clu1_T"][n]).max() < 5.0 and np.abs(log["clu2_T"][n]).max() < 5.0
    assert log["eng_speed"].max() < 5000.0 * RPM
    assert log["ctl_phase"][-1] % 10 == 7
    assert int(log["ctl_fault"][-1]) == 0


def test_rolling_engagement_from_neutral(plant_fmu_path, controller_fmu_path):
    """Plant started rolling at 15 km/h with 1st and 2nd engaged and both clutches open
    (init_mode 1), controller in D with 30 % pedal: it engages the schedule's gear (1st)
    by slip control within 0.5 s, then upshifts normally; no fault, no stall."""
    sc = {"duration": 3.0, "drv_selector": [(0.0, 1)], "drv_brake": [(0.0, 0.0)],
          "drv_pedal": [(0.0, 0.3)],
          "plant_start": {"init_mode": 1, "init_gear": 1, "init_preselect": 2,
                          "init_speed": 15.0 / 3.6}}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    m = shift_metrics(log)
    assert (m[0]["from"], m[0]["to"]) == (0, 1), m[0]
    assert m[0]["t_shift"] is not None and m[0]["t_shift"] < 0.5, m[0]
    assert (m[1]["from"], m[1]["to"]) == (1, 2) and m[1]["t_lock"] is not None, m[1]
    assert log["eng_speed"].min() > 650.0 * RPM
    assert int(log["ctl_fault"][-1]) == 0


def test_kickdown_3_2_power_on_e11(plant_fmu_path, controller_fmu_path):
    """E11, the power-on kickdown: in 3rd at 30 % pedal, a pedal step to 100 % gives the
    3-2 power-on downshift, complete within 1.0 s with a flare of at most 100 rpm, no
    clutch tie-up (§6.1: the on-coming clutch fills only as the engine nears its new
    speed; filled early, it dragged at its kiss point against the engine) and no interlock
    fault until the end of the run. The step comes at 6.5 s, midway between the 2-3 lock
    (4.7 s) and the 3-4 line (51 km/h, reached at 7.0 s)."""
    sc = {"duration": 8.5, "drv_selector": [(0.0, 1)],
          "drv_brake": [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)],
          "drv_pedal": [(0.0, 0.0), (1.0, 0.0), (1.001, 0.3), (6.5, 0.3), (6.55, 1.0)]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    kd = [s for s in shift_metrics(log) if (s["from"], s["to"]) == (3, 2)]
    assert len(kd) == 1, shift_metrics(log)
    s = kd[0]
    assert s["t_cmd"] > 6.5 and s["t_shift"] <= 1.0 and s["flare_rpm"] <= 100.0, s
    assert not s["tieup"], s["faults"]
    assert s["ctl_fault"] == 0 and log["ctl_fault"][-1] == 0, s


def test_pressure_sensor_bias_trips_i6_e13b(plant_fmu_path, controller_fmu_path):
    """E13 (b): a +3.5 bar bias on the K1 pressure sensor (added by the master from t = 3 s,
    during the 1-2 upshift) breaks the pressure tracking |p_meas - P_cmd| > 3 bar; I6 trips
    after its 100 + 200 ms persistence and the controller goes SAFE in the same control
    period: PRESSURE fault latched, both clutch currents 0 A."""
    log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**LAUNCH_30, "duration": 4.0,
                           "sensor_bias": {"hyd_p_c1": (3.0, 3.5e5)}})
    assert log["_error"] is None, log["_error"]
    t, fault = log["time"], log["ctl_fault"].astype(int)
    assert np.all(fault[t < 3.0] == 0)
    k = int(np.argmax((fault & 32) != 0))
    assert fault[k] & 32, "I6 never tripped"
    assert 0.25 <= t[k] - 3.0 <= 0.302, t[k]
    assert log["hyd_i_N215"][k] == 0.0 and log["hyd_i_N216"][k] == 0.0
    assert np.all(log["hyd_i_N215"][k:] == 0.0) and np.all(log["hyd_i_N216"][k:] == 0.0)


def test_blocked_fork_confirmation_retries_then_inhibits_e13d(plant_fmu_path,
                                                               controller_fmu_path):
    """E13 (d): the SF24 position sensor stuck at neutral (held by the master): the 2nd-gear
    preselection is never confirmed, the fork manager retries once, then gives up with
    FORK_TIMEOUT, switches its valves off and inhibits 2nd: the controller stays in 1st
    (no shift into an unconfirmed gear), no tie-up, no other fault."""
    log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**LAUNCH_30, "duration": 4.0,
                           "sensor_hold": {"act_x_SF24": (0.0, 0.0)}})
    assert log["_error"] is None, log["_error"]
    t, fault = log["time"], log["ctl_fault"].astype(int)
    k = int(np.argmax(fault != 0))
    assert fault[k] == 128 and fault[-1] == 128, (t[k], fault[k], fault[-1])
    assert log["hyd_u_N90"][k:].max() == 0 and log["hyd_u_N91"][k:].max() == 0
    assert np.all(log["ctl_gear_cur"][t > 1.0] == 1)
    assert not log["dct_tieup_fault"].any()
    assert log["veh_v"][-1] > 20 / 3.6


@pytest.mark.parametrize("level", [
    pytest.param(1, id="physical"),
    pytest.param(0, id="reduced")])
def test_upshifts_1_to_6_at_30_percent_pedal_e10(plant_fmu_path, controller_fmu_path, level):
    """E10 at 30 % pedal (and E12's upshift thresholds), on both hydraulic levels: from rest,
    every upshift 1-2 ... 5-6 is commanded at the schedule's speed and
    stays in the §6.4 nominal band: command-to-lock <= 0.8 s, torque phase 0.10-0.25 s,
    inertia phase 0.25-0.50 s, flare <= 30 rpm, jerk peak <= 10 m/s³, D_excess <= 0.10,
    O <= 0.15, e_rms <= 0.05 Δω_0, post-lock T_ax peak-to-peak <= 0.2 T_ax,post, lock-up
    slip rate <= 100 rad/s², without a fault. (60 % pedal: test_schedule_run.py.)"""
    sc = {"duration": 30.0, "drv_selector": [(0.0, 1)],
          "drv_brake": [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)],
          "drv_pedal": [(0.0, 0.0), (1.0, 0.0), (1.001, 0.3)], "plant_start": LEVELS[level]}
    log = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    assert log["_error"] is None, log["_error"]
    shifts = shift_metrics(log)
    assert [(s["from"], s["to"]) for s in shifts] == [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6)]
    for s in shifts:
        assert s["t_shift"] <= 0.8 and s["flare_rpm"] <= 30.0 and s["ctl_fault"] == 0, s
        assert 0.10 <= s["t_tp"] <= 0.25 and 0.25 <= s["t_ip"] <= 0.50, s
        bad = {k: v for k, v in _band(s).items() if not v[0] <= v[1]}
        assert not bad, (s["from"], s["to"], bad)
    assert log["ctl_fault"].max() == 0
    # E12's threshold check for these upshifts: commanded at the §4.8 table's speeds for
    # 30 % pedal within +-1 km/h (100 ms persistence and the 0.2 s pedal filter included)
    v_up_30 = [19.1, 32.3, 51.0, 73.4, 93.8]
    for s, v_ref in zip(shifts, v_up_30):
        v_cmd = np.interp(s["t_cmd"], log["time"], log["veh_v"]) * 3.6
        assert abs(v_cmd - v_ref) <= 1.0, (s["from"], s["to"], v_cmd, v_ref)
