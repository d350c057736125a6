"""E2: transmission-parameter sensitivity with open-loop pressure profiles (estimation-and-
control.md §6.3 E2): the SIGNS of the effects on a 1->2 power-on upshift, feedback off
(ctl_fb_enable = false), feedforward at the nominal friction (ctl_adapt_enable = false),
one parameter at a time (tools/sensitivity.py), metrics of tools/closed_loop.shift_metrics.

Signs that this plant and controller do not show are strict xfails with the measured numbers
(nominal: inertia phase to lock 0.51 s, E 11.3 kJ, j_peak 21 m/s3, O 0.42, D_excess -0.012,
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


@pytest.mark.xfail(strict=True, reason="mu +20 % in the open loop with the nominal profile: "
                   "j_peak is larger, but O 0.33 against 0.41 nominal (the overshoot sign "
                   "flips with small calibration changes: it held before the pending-upshift "
                   "preselection change, which moved the open-loop 1-2 slightly)")
def test_e2a_mu_plus_20_more_jerk_and_overshoot(nom):
    high = m("mu_1.2")
    assert high["j_peak"] > nom["j_peak"], (high["j_peak"], nom["j_peak"])
    assert high["O"] > nom["O"], (high["O"], nom["O"])


def test_e2a_mu_plus_20_tie_up(nom):
    """μ +20 %: D_excess > 0 (the stronger on-coming clutch pulls the axle torque below the
    ratio-change floor in the torque phase: a tie-up tendency)."""
    assert m("mu_1.2")["D_excess"] > max(0.0, nom["D_excess"]), (m("mu_1.2"), nom)


def test_e2b_negative_slope_larger_post_lock_oscillation(nom):
    pos, flat, neg = m("slope_positive"), m("slope_flat"), m("slope_negative")
    assert neg["post_lock_p2p"] > flat["post_lock_p2p"] > pos["post_lock_p2p"], (pos, flat, neg)
    assert neg["post_lock_p2p"] > 1.2 * pos["post_lock_p2p"]


def test_e2c_higher_viscosity_more_drag(nom):
    lo, hi = m("visc_0.7"), m("visc_1.3")
    assert hi["T_drag_K2_pre"] > nom["T_drag_K2_pre"] > lo["T_drag_K2_pre"], (lo, nom, hi)
    assert hi["E_off"] > nom["E_off"] > lo["E_off"]


@pytest.mark.xfail(strict=True, reason="viscosity +30 %: the K2 torque exceeds 20 N.m 4 ms "
                   "LATER (0.164 vs 0.160 s after the command): the thicker squeeze film delays "
                   "contact more than the larger viscous torque advances the rise")
def test_e2c_higher_viscosity_earlier_torque_rise(nom):
    assert m("visc_1.3")["t_K2_torque"] < nom["t_K2_torque"]


def test_e2d_kiss_point_plus_20_delays_torque_and_flares(nom):
    k = m("kiss_1.2")
    assert k["t_K2_torque"] > nom["t_K2_torque"] + 0.03, (k, nom)
    assert k["flare_rpm"] > 30.0, k


def test_e2e_early_release_flares_late_release_ties_up(nom):
    early, late = m("release_early"), m("release_late")
    assert early["flare_rpm"] > 30.0 and nom["flare_rpm"] < 1.0, (early, nom)
    assert late["D_excess"] > 0.0, late
    assert late["E_off"] > nom["E_off"], (late["E_off"], nom["E_off"])


@pytest.mark.xfail(strict=True, reason="valve/piston lag x2: e_rms 16.5 rad/s < 16.6 nominal: "
                   "in open loop e_rms is the feedforward's model error; the slower pressure "
                   "response only smooths it (the sign flips with small calibration changes: "
                   "it held at j_tp 7.5 m/s3)")
def test_e2f_slow_valve_larger_slip_tracking_error(nom):
    assert m("valve_x2")["e_rms"] > nom["e_rms"]


def test_e2g_late_preselection_larger_latency(nom):
    ref, late = m("presel_ref"), m("presel_late")
    assert late["t_lat"] > ref["t_lat"] + 0.1, (ref["t_lat"], late["t_lat"])
