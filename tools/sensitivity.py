"""E2: transmission-parameter sensitivity of a 1->2 power-on upshift with open-loop pressure
profiles (estimation-and-control.md §6.3 E2): feedback off (ctl_fb_enable = false: slip and
engine-speed loops, damping, flare reaction and tie-up guard off; the inertia-phase profile
ends at t_ip and the lock-up ramp closes the clutch), feedforward fixed at the nominal friction
(ctl_adapt_enable = false) and at the nominal kiss points and fill (ctl_fill_adapt = false: the
fill adaptation reads the kiss point at the fill's end and the shift's own torque model takes
it, which moved the nominal arm's flare 36 -> 18 rpm, an adaptation, not the parameter's
effect). Rolling start (§6.2, closed_loop.rolling_start): 1st, K1 applied
through its valve current and locked, 2nd preselected, 15 km/h, pedal 0.30 from t = 0; the
controller takes it over in DRIVE(1) without an engagement; the shift is forced at T_FORCE
(after >= 1 s of settled driving). (Without the valve current the plant started with K1 open
and the idling engine, and the controller engaged 1st from neutral first: with feedback off
that engagement is itself open loop, and with the kiss point +20 % it never locked: the
engine flared to 430 rad/s and the engagement timed out before the 1->2.)

One plant (or release-timing) parameter at a time; the metrics are those of
tools/closed_loop.shift_metrics (§6.1), for the 1->2 shift.
"""

from __future__ import annotations

import math

from closed_loop import (
    HEALTHY_FRICTION, rolling_start, run_closed_loop, scaled_friction, shift_metrics,
)

ROLLING = rolling_start(15.0, gear=1, preselect=2)
T_FORCE = 1.3
# Walther law of the plant oil (plant-model §4.6): log10 log10(nu + 0.7) = A - B log10 T
A_W, B_W, T_OP = 7.9319, 3.1044, 353.0


def friction(mu_s_over_mu_k=None, scale=1.0):
    """Plant start values: both clutches' custom Stribeck set (healthy shape) with mu_s, mu_k,
    c_v x scale, or mu_s = ratio x mu_k."""
    p = dict(HEALTHY_FRICTION)
    if mu_s_over_mu_k is not None:
        p["mu_s"] = mu_s_over_mu_k * HEALTHY_FRICTION["mu_k"]
    return scaled_friction(scale, p)


def walther_a_for(scale, t=T_OP):
    """A_W giving `scale` x the nominal kinematic viscosity at temperature t (B_W kept)."""
    nu = 10.0 ** (10.0 ** (A_W - B_W * math.log10(t))) - 0.7
    return math.log10(math.log10(scale * nu + 0.7)) + B_W * math.log10(t)


# return spring of the plant clutches: preload F_rs0 [N], rate k_rs [N/m], travel to the kiss
# point x_kiss [m] (plant-model §4.6 defaults); kiss-point pressure (F_rs0 + k_rs x_kiss)/A_p
SPRING = {1: (800.0, 1.0e5, 0.0012), 2: (500.0, 5.0e4, 0.0014)}


def kiss(scale):
    """Return-spring preload of both clutches set so that the kiss-point pressure is x scale
    (K1 1.53 -> 1.22/1.84 bar, K2 0.95 -> 0.76/1.14 bar)."""
    out = {}
    for c, (f0, k, x) in SPRING.items():
        out[f"clu{c}_F_rs0"] = scale * (f0 + k * x) - k * x
    return out


def valve_lag(scale):
    """Clutch valve / piston time constants x scale: the solenoid current lag hyd_tau_i (both
    levels) and the reduced level's closed-chamber pressure bandwidth hyd_w_c (inverse; on
    the physical hydraulics, the default, the chamber and spool dynamics are the valve's own
    and only the solenoid lag scales)."""
    return {"hyd_tau_i": 5e-3 * scale, "hyd_w_c": 157.07963267948966 / scale}


CASES = {
    "nominal": ({}, {}),
    "mu_0.8": (friction(scale=0.8), {}),
    "mu_1.2": (friction(scale=1.2), {}),
    "slope_positive": (friction(), {}),
    "slope_flat": (friction(mu_s_over_mu_k=1.0), {}),
    "slope_negative": (friction(mu_s_over_mu_k=1.15), {}),
    "visc_0.7": ({"oil_A_W": walther_a_for(0.7)}, {}),
    "visc_1.3": ({"oil_A_W": walther_a_for(1.3)}, {}),
    "kiss_0.8": (kiss(0.8), {}),
    "kiss_1.2": (kiss(1.2), {}),
    "release_early": ({}, {"ctl_t_off_shift": -0.05}),
    "release_late": ({}, {"ctl_t_off_shift": 0.05}),
    "valve_x0.5": (valve_lag(0.5), {}),
    "valve_x2": (valve_lag(2.0), {}),
    # late preselection: 2nd not preselected at the start, the shift requested from t = 0
    # (the nominal arm of this pair: 2nd preselected, same request time)
    "presel_ref": ({}, {}),
    "presel_late": ({"init_preselect": 0}, {}),
}
RECORD = ("clu1_P", "clu2_P", "clu1_T_visc", "clu2_T_visc", "clu2_h")


def run_case(name, duration=3.5):
    plant, ctl = CASES[name]
    t_force = 0.0 if name.startswith("presel") else T_FORCE
    sc = {"duration": duration, "drv_selector": [(0.0, 1)], "drv_brake": [(0.0, 0.0)],
          "drv_pedal": [(0.0, 0.3)], "drv_shift_force": [(0.0, 1), (t_force, 2)],
          "plant_start": {**ROLLING, **plant},
          "controller_start": {"ctl_adapt_enable": False, "ctl_fb_enable": False,
                               "ctl_fill_adapt": False, **ctl}}
    if t_force == 0.0:
        sc["drv_shift_force"] = [(0.0, 2)]
    log = run_closed_loop(scenario=sc, record=RECORD)
    return log


def drag_before(log, t_cmd=T_FORCE):
    """Mean |T| of the open K2 over the 0.3 s before the shift command (its drag torque)."""
    import numpy as np

    t = log["time"]
    pre = (t >= t_cmd - 0.3) & (t < t_cmd)
    return float(np.mean(np.abs(log["clu2_T"][pre])))


def torque_onset(log, t_cmd=T_FORCE):
    """Time from the shift command until |T| of K2 first exceeds 20 N.m [s] (NaN: never)."""
    import numpy as np

    t = log["time"]
    k0 = int(np.searchsorted(t, t_cmd - 1e-9))
    rise = np.nonzero(np.abs(log["clu2_T"][k0:]) > 20.0)[0]
    return float(t[k0 + rise[0]] - t[k0]) if rise.size else float("nan")


def upshift(log):
    """§6.1 metrics of the 1->2 upshift, plus t_ip_sync (inertia-phase start to t_lock: in
    open loop ctl_phase's inertia phase always lasts ctl_t_ip), the drag torque of K2 before
    the fill and the time its torque first exceeds 20 N.m after the command."""
    import numpy as np

    ms = [m for m in shift_metrics(log) if m["from"] == 1 and m["to"] == 2]
    if not ms:
        return None
    m = dict(ms[0])
    t = log["time"]
    k0 = int(np.searchsorted(t, m["t_cmd"] - 1e-9))
    ph = log["ctl_phase"].astype(int) % 10
    ip = np.nonzero(ph[k0:] == 3)[0]
    if m["t_lock"] is not None and ip.size:
        m["t_ip_sync"] = float(m["t_lock"] - t[k0 + ip[0]])
    else:
        m["t_ip_sync"] = float("nan")
    m["T_drag_K2_pre"] = drag_before(log, m["t_cmd"])
    m["t_K2_torque"] = torque_onset(log, m["t_cmd"])
    tp = np.nonzero(ph[k0:] == 2)[0]
    m["t_tp_start"] = float(t[k0 + tp[0]] - t[k0]) if tp.size else float("nan")
    # the off-going K1's smallest torque while still locked, relative to the drum torque
    # T_in = T_1 + T_2 there (< 0: the on-coming clutch pulls more than the drum torque and
    # the locked off-going one carries the difference backwards: the tie-up mechanism)
    k1 = int(np.searchsorted(t, m["t_lock"])) if m["t_lock"] is not None else len(t)
    held = np.nonzero(log["clu1_stuck"][k0:k1] > 0.5)[0] + k0
    if held.size:
        j = held[np.argmin(log["clu1_T"][held])]
        m["T_off_locked_min_rel"] = float(log["clu1_T"][j] / (log["clu1_T"][j] + log["clu2_T"][j]))
    else:
        m["T_off_locked_min_rel"] = float("nan")
    return m
