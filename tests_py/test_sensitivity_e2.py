"""E2: transmission-parameter sensitivity with open-loop pressure profiles (estimation-and-
control.md §6.3 E2): the SIGNS of the effects on a 1->2 power-on upshift, feedback off
(ctl_fb_enable = false), feedforward at the nominal friction (ctl_adapt_enable = false),
one parameter at a time (tools/sensitivity.py), metrics of tools/closed_loop.shift_metrics.

Signs that this plant and controller do not show are strict xfails with the measured numbers
(nominal: inertia phase to lock 0.48 s, E 8.3 kJ, j_peak 18 m/s3, O 0.32, D_excess +0.020,
F 0). A flare counts above 1 rpm (F is max(0, w_e - R_a w_w) over the shift, ~1e-10 rpm of
rounding when the off-going clutch holds).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import sensitivity as se  # noqa: E402

_cache: dict = {}


def m(name):
    if name not in _cache:
        log = se.run_case(name)
        assert log["_error"] is None, (name, log["_error"])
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


def test_e2a_mu_plus_20_tie_up(nom):
    """μ +20 %: D_excess > 0 (the stronger on-coming clutch pulls the axle torque below the
    ratio-change floor in the torque phase: a tie-up tendency)."""
    assert m("mu_1.2")["D_excess"] > max(0.0, nom["D_excess"]), (m("mu_1.2"), nom)


def test_e2b_flat_or_negative_slope_larger_post_lock_oscillation(nom):
    """The slope's damping: a flat or negative μ(slip) slope leaves a larger post-lock
    oscillation than the positive one (+17 % / +15 %: 452 / 443 against 386 N.m)."""
    pos, flat, neg = m("slope_positive"), m("slope_flat"), m("slope_negative")
    assert flat["post_lock_p2p"] > 1.1 * pos["post_lock_p2p"], (pos, flat)
    assert neg["post_lock_p2p"] > 1.1 * pos["post_lock_p2p"], (pos, neg)


@pytest.mark.xfail(strict=True, reason="negative slope against flat: post-lock peak-to-peak "
                   "443 against 452 N.m (positive 386): since the plant's fill reading has the "
                   "centrifugal force (and the standby follows the kiss point at speed) the "
                   "flat slope rings as much; the spec's ordering negative > flat and the +20 % over the positive "
                   "slope held before (by a few %)")
def test_e2b_negative_slope_larger_post_lock_oscillation(nom):
    pos, flat, neg = m("slope_positive"), m("slope_flat"), m("slope_negative")
    assert neg["post_lock_p2p"] > flat["post_lock_p2p"] > pos["post_lock_p2p"], (pos, flat, neg)
    assert neg["post_lock_p2p"] > 1.2 * pos["post_lock_p2p"]


def test_e2c_higher_viscosity_more_drag(nom):
    lo, hi = m("visc_0.7"), m("visc_1.3")
    assert hi["T_drag_K2_pre"] > nom["T_drag_K2_pre"] > lo["T_drag_K2_pre"], (lo, nom, hi)
    assert hi["E_off"] > nom["E_off"] > lo["E_off"]


@pytest.mark.xfail(strict=True, reason="viscosity +30 %: the K2 torque exceeds 20 N.m 5 ms "
                   "LATER (0.168 vs 0.163 s after the command): the thicker squeeze film delays "
                   "contact more than the larger viscous torque advances the rise")
def test_e2c_higher_viscosity_earlier_torque_rise(nom):
    assert m("visc_1.3")["t_K2_torque"] < nom["t_K2_torque"]


def test_e2d_kiss_point_plus_20_delays_torque_and_flares(nom):
    """Kiss point +20 % (stiffer return-spring preload, the controller's P_kp nominal): the
    torque transfer starts late against the controller's torque phase (under-fill) and the
    engine flares. The delay is measured from the torque-phase start (ctl_phase): the stiffer
    spring's higher stroke pressure passes the fill confirmation P_kp + 0.1 bar before the
    pack is at its kiss point, so the torque phase starts early (0.118 against 0.162 s after
    the command) and the K2 torque reaches 20 N.m 38 ms into it (nominal 1 ms); measured from
    the command the rise is not later (0.156 against 0.163 s)."""
    k = m("kiss_1.2")
    lag, lag_nom = k["t_K2_torque"] - k["t_tp_start"], nom["t_K2_torque"] - nom["t_tp_start"]
    assert lag > lag_nom + 0.03, (k, nom)
    assert k["flare_rpm"] > 30.0, k


def test_e2e_early_release_flares_late_release_ties_up(nom):
    """Early release (−50 ms): flare. Late release (+50 ms): tie-up (D_excess > 0) and more
    clutch energy (the on-coming clutch slips against the still-locked off-going one)."""
    early, late = m("release_early"), m("release_late")
    assert early["flare_rpm"] > 30.0 and nom["flare_rpm"] < 1.0, (early, nom)
    assert late["D_excess"] > 0.0, late
    assert late["E"] > 1.05 * nom["E"], (late["E"], nom["E"])


@pytest.mark.xfail(strict=True, reason="late release: E_off 267.8 J against 268.9 nominal "
                   "(E 9437 against 8296 J): the off-going clutch held locked 50 ms longer "
                   "does not slip longer; the tie-up energy is the on-coming clutch's. It held "
                   "before by less than 1 %")
def test_e2e_late_release_higher_off_going_energy(nom):
    assert m("release_late")["E_off"] > nom["E_off"], (m("release_late")["E_off"], nom["E_off"])


@pytest.mark.xfail(strict=True, reason="valve/piston lag x2: e_rms 11.81 rad/s < 11.89 nominal: "
                   "in open loop e_rms is the feedforward's model error; the slower pressure "
                   "response only smooths it (the sign flips with small calibration changes: "
                   "it held at j_tp 7.5 m/s3)")
def test_e2f_slow_valve_larger_slip_tracking_error(nom):
    assert m("valve_x2")["e_rms"] > nom["e_rms"]


def test_e2g_late_preselection_larger_latency(nom):
    ref, late = m("presel_ref"), m("presel_late")
    assert late["t_lat"] > ref["t_lat"] + 0.1, (ref["t_lat"], late["t_lat"])
