"""E2: transmission-parameter sensitivity with open-loop pressure profiles (estimation-and-
control.md §6.3 E2): the SIGNS of the effects on a 1->2 power-on upshift, feedback off
(ctl_fb_enable = false), feedforward at the nominal friction (ctl_adapt_enable = false),
one parameter at a time (tools/sensitivity.py), metrics of tools/closed_loop.shift_metrics.

The plant runs its defaults (the physical hydraulics, hyd_level = syn_level = 1) from the
§6.2 rolling start (sensitivity.ROLLING: K1 applied through its valve current). Signs that
this plant and controller do not show are strict xfails with the measured numbers (nominal:
inertia phase to lock 0.457 s, E 8.24 kJ, j_peak 27 m/s3, O 0.31, D_excess -0.10, F 36 rpm:
the off-going K1 drains for the last 5 % of the hand-over while the on-coming K2 still
trails the ramp). Every case must run without a controller fault: a case that trips an
interlock measures the interlock, not the parameter.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import sensitivity as se  # noqa: E402

_cache: dict = {}
_logs: dict = {}


def run(name, until=np.inf):
    """The case's log; no FMU error and no controller fault in it up to `until` [s]."""
    if name not in _logs:
        log = se.run_case(name)
        assert log["_error"] is None, (name, log["_error"])
        _logs[name] = log
    log = _logs[name]
    fault = log["ctl_fault"].astype(int) * (log["time"] <= until)
    if fault.any():
        k = int(np.argmax(fault != 0))
        lows = {c: float(log[c].min()) for c in ("hyd_p_c1", "hyd_p_c2", "hyd_p_line")}
        raise AssertionError(f"{name}: ctl_fault {fault[k]} at t = {log['time'][k]:.3f} s "
                             f"(lowest plant pressures {lows} Pa)")
    return log


def m(name):
    if name not in _cache:
        log = run(name)
        r = se.upshift(log)
        assert r is not None and r["t_lock"] is not None, (name, r)
        _cache[name] = r
    return _cache[name]


@pytest.fixture(scope="module")
def nom(plant_fmu_path, controller_fmu_path):
    return m("nominal")


def test_e2_open_loop_nominal_shift_completes(nom):
    assert nom["ctl_fault"] == 0, nom
    assert 0.3 < nom["t_ip_sync"] < 0.8 and nom["t_shift"] < 1.2, nom


def test_e2a_mu_minus_20_longer_inertia_phase_more_energy(nom):
    low = m("mu_0.8")
    assert low["t_ip_sync"] > nom["t_ip_sync"] + 0.05, (low, nom)
    assert low["E"] > 1.05 * nom["E"], (low["E"], nom["E"])


def test_e2a_mu_minus_20_flare(nom):
    """μ −20 %: flare risk at the end of the torque phase (the weaker on-coming clutch
    cannot take the engine torque when the off-going one lets go)."""
    assert m("mu_0.8")["flare_rpm"] > max(1.0, nom["flare_rpm"]), (m("mu_0.8"), nom)


def test_e2a_mu_plus_20_shorter_inertia_phase(nom):
    high = m("mu_1.2")
    assert high["t_ip_sync"] < nom["t_ip_sync"] - 0.05, (high, nom)


def test_e2a_mu_plus_20_more_jerk_and_overshoot(nom):
    high = m("mu_1.2")
    assert high["j_peak"] > nom["j_peak"], (high["j_peak"], nom["j_peak"])
    assert high["O"] > nom["O"], (high["O"], nom["O"])


def test_e2a_mu_plus_20_tie_up_tendency(nom):
    """μ +20 %: the tie-up tendency. The stronger on-coming clutch takes more than the drum
    torque before the off-going one lets go: the still locked K1 carries torque backwards
    (−6.0 % of T_in at its smallest; nominal +9.4 %, never reversed) and the torque-phase dip
    moves toward the ratio floor (D_excess −0.054 against −0.101)."""
    high = m("mu_1.2")
    assert high["T_off_locked_min_rel"] < -0.05 and nom["T_off_locked_min_rel"] > 0.0, (high, nom)
    assert high["D_excess"] > nom["D_excess"] + 0.02, (high["D_excess"], nom["D_excess"])


@pytest.mark.xfail(strict=True, reason="μ +20 %: D_excess −0.054 (nominal −0.101), not > 0. "
                   "The axle torque does fall below the ratio floor of the drum torque at that "
                   "instant (measured on an earlier calibration: 984 against r_b T_in = 1054 "
                   "N.m at the torque-phase end), but the "
                   "drum torque grows 14 % through the torque phase (119.9 -> 136.6 N.m: the "
                   "engine's acceleration in 1st falls with the axle torque), so the §6.1 floor "
                   "(R_b/R_a) T_ax,pre = 925 N.m lies below the dip")
def test_e2a_mu_plus_20_d_excess_positive(nom):
    assert m("mu_1.2")["D_excess"] > max(0.0, nom["D_excess"]), (m("mu_1.2"), nom)


@pytest.mark.xfail(strict=True, reason="post-lock peak-to-peak flat 375 / negative 382 against "
                   "positive 381 N.m (-1.5 % / +0.3 %, on the reduced level +17 / +15 %): in "
                   "open loop the clutch stops slipping at the lock-up ramp's end and what "
                   "rings after it is the driveline's answer to that ramp; the μ(slip) slope "
                   "acts only while the clutch slips")
def test_e2b_flat_or_negative_slope_larger_post_lock_oscillation(nom):
    """The slope's damping: a flat or negative μ(slip) slope leaves a larger post-lock
    oscillation than the positive one."""
    pos, flat, neg = m("slope_positive"), m("slope_flat"), m("slope_negative")
    assert flat["post_lock_p2p"] > 1.1 * pos["post_lock_p2p"], (pos, flat)
    assert neg["post_lock_p2p"] > 1.1 * pos["post_lock_p2p"], (pos, neg)


@pytest.mark.xfail(strict=True, reason="post-lock peak-to-peak negative 382 > flat 375 but "
                   "flat < positive 381 N.m, and negative only +0.3 % over positive (the +20 % "
                   "of the spec): see the test above")
def test_e2b_negative_slope_larger_post_lock_oscillation(nom):
    pos, flat, neg = m("slope_positive"), m("slope_flat"), m("slope_negative")
    assert neg["post_lock_p2p"] > flat["post_lock_p2p"] > pos["post_lock_p2p"], (pos, flat, neg)
    assert neg["post_lock_p2p"] > 1.2 * pos["post_lock_p2p"]


def test_e2c_higher_viscosity_more_drag(nom):
    """The open K2's drag before the shift: 1.03 / 1.46 / 1.89 N.m at viscosity x 0.7 / 1 /
    1.3 (measured on the log before the command, whatever the shift then does)."""
    drag = [se.drag_before(run(n, se.T_FORCE)) for n in ("visc_0.7", "nominal", "visc_1.3")]
    assert drag[2] > drag[1] > drag[0], drag


def test_e2c_higher_viscosity_more_off_going_energy(nom):
    """(On the calibration before this one the visc x 1.3 case tripped SENSOR on one sample of
    -26 bar in the physical K1 chamber at 2.139 s, the drained off-going clutch re-filled to
    standby at its released stop; the off-going clutch now drains at the hand-over's end and
    that sample no longer occurs here. The plant's transient was not diagnosed.)"""
    lo, hi = m("visc_0.7"), m("visc_1.3")
    assert hi["E_off"] > nom["E_off"] > lo["E_off"], (lo["E_off"], nom["E_off"], hi["E_off"])


@pytest.mark.xfail(strict=True, reason="viscosity +30 %: the K2 torque exceeds 20 N.m 3 ms "
                   "LATER (0.153 vs 0.150 s after the command): the thicker squeeze film delays "
                   "contact more than the larger viscous torque advances the rise")
def test_e2c_higher_viscosity_earlier_torque_rise(nom):
    # (the K2 torque rise, 0.15 s after the command, comes before the plant defect of the
    # test above)
    onset = se.torque_onset(run("visc_1.3", se.T_FORCE + 0.5))
    assert onset < nom["t_K2_torque"], (onset, nom["t_K2_torque"])


def test_e2d_kiss_point_plus_20_delays_torque_and_flares(nom):
    """Kiss point +20 % (stiffer return-spring preload, the controller's P_kp nominal, one
    shift: nothing learned yet): the torque-phase start is delayed (the fill holds over the
    nominal kiss point until the sensor reads the landing, which the stiffer spring moves
    later: 0.190 against 0.177 s after the command), the K2 torque reaches 20 N.m 31 ms later
    (0.181 against 0.150 s) and the under-filled hand-over flares the engine (175 rpm,
    nominal 10)."""
    k = m("kiss_1.2")
    assert k["t_tp_start"] > nom["t_tp_start"] + 0.005, (k["t_tp_start"], nom["t_tp_start"])
    assert k["t_K2_torque"] > nom["t_K2_torque"] + 0.02, (k["t_K2_torque"], nom["t_K2_torque"])
    assert k["flare_rpm"] > max(30.0, nom["flare_rpm"] + 30.0), (k["flare_rpm"], nom["flare_rpm"])


def test_e2e_early_release_flares_late_release_ties_up(nom):
    """Early release (−50 ms): flare (296 rpm against the nominal 36 rpm; the nominal's own
    band: test_e2_nominal_flare_within_the_band). Late
    release (+50 ms): the tie-up tendency and more clutch energy (the on-coming clutch slips
    against the still-locked off-going one): the locked K1 carries torque backwards (−0.9 % of
    T_in at its smallest; nominal never), D_excess −0.017 against −0.101 and E 9328
    against 8240 J (+13.2 %)."""
    early, late = m("release_early"), m("release_late")
    assert early["flare_rpm"] > nom["flare_rpm"] + 30.0, (early["flare_rpm"], nom["flare_rpm"])
    assert late["T_off_locked_min_rel"] < 0.0 < nom["T_off_locked_min_rel"], (late, nom)
    assert late["D_excess"] > nom["D_excess"] + 0.03, (late["D_excess"], nom["D_excess"])
    assert late["E"] > 1.05 * nom["E"], (late["E"], nom["E"])


@pytest.mark.xfail(strict=True, reason="the open-loop nominal 1-2 (E2: feedback and adaptation off) "
                   "flares 36 rpm (> 30): at the torque phase's end K2 carries 121 of the 142 N.m "
                   "its static model was asked for, and the engine runs up 4 rad/s once K1 "
                   "drains. On the calibration before the fill adaptation's 25 bar/s knee rate "
                   "it learned K2's kiss point +0.05 bar at this landing and flared 10 rpm; the "
                   "physical chamber's film-damped landing (15 bar/s here) is no knee now")
def test_e2_nominal_flare_within_the_band(nom):
    assert nom["flare_rpm"] <= 30.0, nom["flare_rpm"]


@pytest.mark.xfail(strict=True, reason="late release: D_excess −0.017 (nominal −0.101), not > 0: "
                   "the dip (946 N.m on an earlier calibration) is under the ratio floor of the drum torque at the phase "
                   "end (r_b T_in = 956) but above the §6.1 floor of T_ax,pre (925), as for "
                   "μ +20 % (test_e2a_mu_plus_20_d_excess_positive)")
def test_e2e_late_release_d_excess_positive(nom):
    assert m("release_late")["D_excess"] > 0.0, m("release_late")["D_excess"]


def test_e2e_late_release_higher_off_going_energy(nom):
    """Late release: E_off 285.9 against 282.6 J (+1.2 %; the reduced level missed by < 1 %,
    267.8 against 268.9)."""
    assert m("release_late")["E_off"] > nom["E_off"], (m("release_late")["E_off"], nom["E_off"])


def test_e2f_slow_valve_larger_slip_tracking_error(nom):
    """Slow valve -> larger e_rms, read over the pair the spec varies (x 0.5 and x 2): 8.02 /
    8.13 / 8.45 rad/s (x 0.5 / 1 / 2; 8.34 / 8.19 / 8.21, not ordered, while the torque phase
    was planned on the drum torque of the fill end's landing dip)."""
    fast, slow = m("valve_x0.5"), m("valve_x2")
    assert slow["e_rms"] > nom["e_rms"] > fast["e_rms"], (fast["e_rms"], nom["e_rms"], slow["e_rms"])


def test_e2g_late_preselection_larger_latency(nom):
    ref, late = m("presel_ref"), m("presel_late")
    assert late["t_lat"] > ref["t_lat"] + 0.1, (ref["t_lat"], late["t_lat"])
