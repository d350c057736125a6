"""Scripted plant scenarios (no controller): pressure ramps and valve timings from a
table, as a test rig or a third-party controller would drive DctPlant through its
interface. Used by the main job and by the tests of plant-model §10 (#22, #24, the
convergence study).
"""

from __future__ import annotations

from dctsim import Sim

BAR = 1e5


def piecewise_linear(points, t):
    """Value at t of the polyline through (t_k, v_k) (held beyond both ends)."""
    if t <= points[0][0]:
        return points[0][1]
    for (t0, v0), (t1, v1) in zip(points, points[1:]):
        if t <= t1:
            if t1 <= t0:
                return v1
            a = min(1.0, max(0.0, (t - t0) / (t1 - t0)))
            return v0 * (1.0 - a) + v1 * a  # exact at both ends (no -1e-10 below a 0)
    return points[-1][1]


# Launch in 1st, preselect 2nd, clutch-to-clutch 1->2 upshift, preselect 3rd, 2->3,
# then tip-out, coast and braking to a stop.
#   p_c1, p_c2: clutch pressure commands [Pa] against time [s] (clutch_cmd_mode = 1)
#   throttle [rad], brake [N.m], valves: (t_on, t_off, name)
LAUNCH_SHIFTS = {
    "duration": 14.0,
    "throttle": [(0.0, 0.026), (0.2, 0.20), (7.4, 0.20), (7.5, 0.026)],
    "brake": [(0.0, 0.0), (9.0, 0.0), (9.5, 2500.0)],
    "p_c1": [(0.0, 0.0), (0.1, 1.6 * BAR), (1.0, 5.0 * BAR), (1.4, 10.0 * BAR),
             (2.8, 10.0 * BAR), (2.9, 2.0 * BAR), (3.05, 0.0),
             (5.3, 0.0), (5.45, 1.6 * BAR), (5.55, 4.0 * BAR), (5.85, 5.0 * BAR),
             (6.2, 10.0 * BAR), (9.3, 10.0 * BAR), (9.5, 0.0)],
    "p_c2": [(0.0, 0.0), (2.8, 0.0), (2.85, 1.2 * BAR), (3.0, 4.5 * BAR),
             (3.3, 5.5 * BAR), (3.6, 10.0 * BAR),
             (5.4, 10.0 * BAR), (5.5, 2.5 * BAR), (5.6, 0.0)],
    "valves": [(1.5, 1.8, "hyd_u_N90"),   # SF24 -> 2nd (preselect on shaft 2)
               (4.0, 4.3, "hyd_u_N89")],  # SF13 -> 3rd (out of 1st, preselect 3rd)
}

# pressure commands and the reduced actuation (the mechanics issue's scripted drive)
START = {"init_mode": 1, "init_gear": 1, "init_speed": 0.0, "clutch_cmd_mode": 1,
         "hyd_level": 0, "syn_level": 0}


# N215/N216 static characteristic (plant-model §6.2 [D]) with the default valve parameters:
# p_c = (K_F (i - i_0) - F_s0) / A_fb
VALVE_K_F, VALVE_I0, VALVE_F_S0, VALVE_A_FB = 10.0, 0.10, 0.5, 8.0e-6
FILL_CURRENT, FILL_TIME = 1.0, 0.045


def current_for_pressure(p_c):
    """Valve current whose static pressure is `p_c` [Pa] (0 A for no pressure)."""
    if p_c <= 0.0:
        return 0.0
    return VALVE_I0 + (p_c * VALVE_A_FB + VALVE_F_S0) / VALVE_K_F


def currents_from_pressures(points, fills=()):
    """The pressure polyline `points` as valve currents, with a fill pulse of FILL_CURRENT
    for FILL_TIME starting at each time in `fills` (the fill a real TCU commands before a
    clutch takes torque; the pressure script starts its ramps at the kiss point)."""
    out = [(t, current_for_pressure(p)) for (t, p) in points]
    for t0 in fills:
        before = [q for q in out if q[0] < t0]
        after = [q for q in out if q[0] > t0 + FILL_TIME]
        hold = current_for_pressure(1.0 * BAR)
        out = before + [(t0, 0.0), (t0, FILL_CURRENT), (t0 + FILL_TIME, FILL_CURRENT),
                        (t0 + FILL_TIME, hold)] + after
    return out


# Launch and the clutch-to-clutch 1->2 upshift through the valve currents (hyd_level = 1,
# the mechatronic unit's signals), then 2nd held through tip-out, coast and braking. The
# 2->3 part of LAUNCH_SHIFTS is left out: with the hydraulic fork (flow-limited to about
# 0.13 m/s) K1's drag re-opens the 3rd-gear slip beyond syn_dw_dog between the end of the
# synchronisation and the dog contact, the sleeve clashes, and a script cannot retry
# (a controller does).
LAUNCH_UPSHIFT_CURRENTS = {
    "duration": 12.0,
    "throttle": LAUNCH_SHIFTS["throttle"],
    "brake": LAUNCH_SHIFTS["brake"],
    "i_c1": currents_from_pressures([q for q in LAUNCH_SHIFTS["p_c1"] if q[0] <= 3.05],
                                    fills=(0.02,)),
    "i_c2": currents_from_pressures([(0.0, 0.0), (2.8, 0.0), (2.85, 1.2 * BAR),
                                     (3.0, 4.5 * BAR), (3.3, 5.5 * BAR), (3.6, 10.0 * BAR),
                                     (9.3, 10.0 * BAR), (9.5, 0.0)], fills=(2.7,)),
    "valves": [(1.5, 2.0, "hyd_u_N90")],  # SF24 -> 2nd (preselect on shaft 2)
}
START_CURRENTS = {"init_mode": 1, "init_gear": 1, "init_speed": 0.0}


def drive(scenario=LAUNCH_SHIFTS, start_values=None, record=(), step=1e-3, until=None):
    """Runs `scenario` on a fresh DctPlant instance; returns {name: array}. A scenario with
    `i_c1`/`i_c2` drives the valve currents (physical hydraulics), otherwise `p_c1`/`p_c2`
    are pressure commands (reduced hydraulics)."""
    currents = "i_c1" in scenario
    sv = {**(START_CURRENTS if currents else START), **(start_values or {})}
    duration = scenario["duration"] if until is None else until

    def control(sim):
        t = sim.t
        sim.set(eng_throttle_cmd=piecewise_linear(scenario["throttle"], t),
                veh_brake_torque_cmd=piecewise_linear(scenario["brake"], t))
        if currents:
            sim.set(hyd_i_N215=piecewise_linear(scenario["i_c1"], t),
                    hyd_i_N216=piecewise_linear(scenario["i_c2"], t))
        else:
            sim.set(hyd_p_c1_cmd=piecewise_linear(scenario["p_c1"], t),
                    hyd_p_c2_cmd=piecewise_linear(scenario["p_c2"], t))
        for (t_on, t_off, name) in scenario["valves"]:
            sim.set(**{name: t_on <= t + 1e-12 < t_off})

    with Sim(start_values=sv, step=step) as sim:
        return sim.run(duration, record=record, control=control)
