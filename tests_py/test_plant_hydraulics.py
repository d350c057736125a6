"""Hydraulic actuation through the packed DctPlant.fmu: plant-model.md §10 checks #7, #8,
#16, #17, #18, #19, #20 driven through the valves (hyd_level = syn_level = 1, the defaults),
each with its sensitivity check where the spec asks for one; the scripted 1->2 upshift
through the valve currents with the oil-flow and energy balances; the reduced hydraulics
against the physical ones on the same current steps."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from plant_sim import RPM, Sim

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from scenarios import LAUNCH_UPSHIFT_CURRENTS, drive  # noqa: E402

BAR = 1e5
RATIO_1 = 3.462 * 4.058
RATIO_2 = 2.050 * 4.058
# test-bench mode: engine and input shafts at prescribed speeds, verification profile
BENCH = {"profile": 1, "mech_prescribe_speeds": True}


def bench(rpm, **extra):
    w = rpm * RPM
    return {**BENCH, "tst_w_e": w, "tst_w_1": w, "tst_w_2": w, **extra}


def start_value(sim, name):
    return float(sim.vars[name].start)


def peak_to_peak(x):
    return float(np.max(x) - np.min(x))


# ---- #7 line pressure ---------------------------------------------------------------------
@pytest.mark.parametrize("hyd_level", [1, 0])
def test_line_pressure_and_regulator_force_balance_check7(hyd_level):
    """#7: behavioural N217 at 0.5 A, 2000 rpm, no consumers: p_L in [11.5, 13] bar and
    p_L = (F_r0 + k_r x_r + A_pil p_pil + F_ff)/A_fb with the simulated x_r to 0.5 %."""
    with Sim(start_values={**BENCH, "tst_w_e": 2000 * RPM, "hyd_i_N217": 0.5,
                           "hyd_level": hyd_level, "syn_level": hyd_level}) as sim:
        res = sim.run(0.5, record=("hyd_p_line", "hyd_x_reg", "hyd_p_pilot"))
        par = {n: start_value(sim, n) for n in ("hyd_F_r0", "hyd_k_r", "hyd_A_fb_r",
                                                 "hyd_A_pil_r", "hyd_w_r", "hyd_x_lap_r",
                                                 "hyd_k_ffc", "hyd_C_d_spool")}
    p_l, x_r, p_pil = res["hyd_p_line"][-1], res["hyd_x_reg"][-1], res["hyd_p_pilot"][-1]
    assert 11.5 * BAR <= p_l <= 13.0 * BAR
    ff = (par["hyd_k_ffc"] * 2 * par["hyd_C_d_spool"] * 0.98 * math.cos(math.radians(69))
          * par["hyd_w_r"] * max(0.0, x_r - par["hyd_x_lap_r"]) * p_l)
    balance = (par["hyd_F_r0"] + par["hyd_k_r"] * x_r + par["hyd_A_pil_r"] * p_pil
               + ff) / par["hyd_A_fb_r"]
    assert p_l == pytest.approx(balance, rel=5e-3)
    # steady: the regulator loop does not oscillate
    assert peak_to_peak(res["hyd_p_line"][-200:]) < 0.01 * BAR


# ---- #8 clutch valve static characteristic -------------------------------------------------
def test_clutch_valve_static_characteristic_check8():
    """#8: closed chamber after the fill: p_c = 4.4 / 7.5 / 10.6 bar at 0.5 / 0.75 / 1.0 A
    (+-2 %) on both valves, and never above p_L (a low line pressure caps it)."""
    with Sim(start_values=bench(1500, hyd_i_N217=0.35)) as sim:
        sim.set(hyd_i_N215=1.0, hyd_i_N216=1.0)
        sim.run(0.3)
        for i_cmd, p_ref in ((0.5, 4.4), (0.75, 7.5), (1.0, 10.6)):
            sim.set(hyd_i_N215=i_cmd, hyd_i_N216=i_cmd)
            res = sim.run(0.3, record=("hyd_p_c1", "hyd_p_c2", "hyd_p_line"))
            for name in ("hyd_p_c1", "hyd_p_c2"):
                assert res[name][-1] == pytest.approx(p_ref * BAR, rel=0.02), (i_cmd, name)
            assert np.all(res["hyd_p_c1"] <= res["hyd_p_line"] + 1.0)
        # line pressure lowered below the valve's setpoint: once settled the clutch
        # follows p_L (while p_L falls the chamber empties back through the supply edge)
        sim.set(hyd_i_N217=0.8)
        res = sim.run(0.6, record=("hyd_p_c1", "hyd_p_line"))
    settled = res["time"] >= res["time"][0] + 0.3
    assert res["hyd_p_line"][-1] < 9.0 * BAR
    assert np.all(res["hyd_p_c1"][settled] <= res["hyd_p_line"][settled] + 1.0)
    assert res["hyd_p_c1"][-1] == pytest.approx(res["hyd_p_line"][-1], rel=0.02)


# ---- #16 clutch valve dynamics ---------------------------------------------------------------
def fill_and_step(extra=None, hold=0.45, step_to=0.75):
    """Fill pulse 1 A for 40 ms, then `hold` A for 0.36 s, then a step to `step_to` A, with
    p_L = 15 bar at 1000 rpm (little centrifugal pressure)."""
    with Sim(start_values=bench(1000, hyd_i_N217=0.35, **(extra or {}))) as sim:
        sim.run(0.3)
        p_line = sim.get("hyd_p_line")
        names = ("hyd_p_c1", "clu1_x_p", "clu1_F_a")
        sim.set(hyd_i_N215=1.0)
        a = sim.run(0.04, record=names)
        sim.set(hyd_i_N215=hold)
        b = sim.run(0.36, record=names)
        sim.set(hyd_i_N215=step_to)
        c = sim.run(0.2, record=names)
        x_kiss = start_value(sim, "clu1_x_kiss")
    fill = {k: np.concatenate([a[k], b[k][1:]]) for k in ("time", *names)}
    fill["time"] = fill["time"] - a["time"][0]
    c["time"] = c["time"] - c["time"][0]
    return p_line, x_kiss, fill, c


def test_clutch_fill_and_pressure_step_check16():
    """#16: fill pulse 1 A / 40 ms then 0.45 A at p_L = 15 bar: kiss point 55-100 ms after
    the pulse starts, fill-phase pressure 1.4-1.9 bar (on the stroke's plateau, 20-75 % of
    the travel; approaching the kiss point the squeeze film lifts it), settled p_c = 3.7 bar; a step
    0.45 -> 0.75 A rises 10-90 % in 5-20 ms with a ripple below 0.05 bar after 50 ms."""
    p_line, x_kiss, fill, step = fill_and_step()
    assert p_line == pytest.approx(15 * BAR, rel=0.03)
    t, x_p, p_c = fill["time"], fill["clu1_x_p"], fill["hyd_p_c1"]
    k_kiss = int(np.argmax(x_p >= x_kiss))
    assert x_p[k_kiss] >= x_kiss and 0.055 <= t[k_kiss] <= 0.100
    stroking = (x_p > 0.2 * x_kiss) & (x_p < 0.75 * x_kiss)
    assert stroking.sum() > 10
    assert np.all((p_c[stroking] >= 1.4 * BAR) & (p_c[stroking] <= 1.9 * BAR))
    assert p_c[-50:].mean() == pytest.approx(3.7 * BAR, rel=0.03)
    p, ts = step["hyd_p_c1"], step["time"]
    p0, p1 = p[0], p[-50:].mean()
    assert p1 == pytest.approx(7.5 * BAR, rel=0.02)
    t10 = ts[np.argmax(p >= p0 + 0.1 * (p1 - p0))]
    t90 = ts[np.argmax(p >= p0 + 0.9 * (p1 - p0))]
    assert 0.005 <= t90 - t10 <= 0.020
    assert peak_to_peak(p[ts >= 0.050]) < 0.05 * BAR


def test_clutch_valve_loop_is_modelled_not_faked_check16():
    """#16 sensitivity: b_s = 4 N.s/m must produce a sustained pressure oscillation at the
    hold point (the default holds it flat)."""
    _, _, flat, _ = fill_and_step()
    _, _, osc, _ = fill_and_step({"hyd_b_s": 4.0})
    late = flat["time"] > 0.3
    assert peak_to_peak(flat["hyd_p_c1"][late]) < 0.01 * BAR
    ripple = peak_to_peak(osc["hyd_p_c1"][late])
    assert ripple > 0.08 * BAR
    # sustained: as large in the last 50 ms as in the 50 ms before
    last = osc["time"] > 0.35
    prev = (osc["time"] > 0.3) & ~last
    assert peak_to_peak(osc["hyd_p_c1"][last]) > 0.7 * peak_to_peak(osc["hyd_p_c1"][prev])


def h8_ratio(m, b, k, c_h, k_q, k_c, a_fb):
    return (b * c_h + m * k_c) * (k * c_h + b * k_c) / (m * c_h * (k * k_c + a_fb * k_q))


def test_clutch_valve_design_rule_check16():
    """#16 design rule (H8) at the 3.7 bar hold point with the spec's numbers (k_load 6e7
    N/m, K_q 0.18 m2/s, K_c 2e-12, k 2350 N/m): 1.6 with the spec's m_s = 10 g and b_s = 15,
    below 1 at b_s = 6; the FMU's defaults (read from it) keep it satisfied."""
    with Sim(start_values=bench(1000)) as sim:
        m_s, b_s = start_value(sim, "hyd_m_s"), start_value(sim, "hyd_b_s")
        a_p, v_c0 = start_value(sim, "clu1_A_p"), start_value(sim, "clu1_V_c0")
        beta, a_fb = start_value(sim, "hyd_beta_eff"), start_value(sim, "hyd_A_fb")
    c_h = v_c0 / beta + a_p ** 2 / 6e7
    assert h8_ratio(0.010, 15.0, 2350.0, c_h, 0.18, 2e-12, a_fb) == pytest.approx(1.6, rel=0.1)
    assert h8_ratio(0.010, 6.0, 2350.0, c_h, 0.18, 2e-12, a_fb) < 1.0
    assert h8_ratio(m_s, b_s, 2350.0, c_h, 0.18, 2e-12, a_fb) > 1.6


# ---- #17 line-pressure regulator ----------------------------------------------------------
def regulator_run(b_r=None):
    extra = {} if b_r is None else {"hyd_b_r": b_r}
    # behavioural N217: p_pil = 5 bar (1 - (i - 0.1)/0.8): 2 bar at 0.58 A, 4 bar at 0.26 A
    with Sim(start_values={**BENCH, "tst_w_e": 2000 * RPM, "hyd_i_N217": 0.58,
                           **extra}) as sim:
        sim.run(0.3)
        sim.set(hyd_i_N217=0.26)
        step = sim.run(0.4, record=("hyd_p_line", "hyd_p_pilot"))
        sim.set(tst_Q_line=1e-4)  # 6 L/min
        dip = sim.run(0.05, record=("hyd_p_line",))
        sim.set(tst_Q_line=0.0)
        rec = sim.run(0.3, record=("hyd_p_line",))
    return step, dip, rec


def test_line_pressure_regulator_check17():
    """#17: pilot step 2 -> 4 bar at 2000 rpm: new steady p_L about 17.7 bar without
    sustained oscillation; a 6 L/min consumer for 50 ms dips p_L by about 3 bar and it
    recovers. (With the widened dump edge the spring droop is smaller: 17.3 bar.)"""
    step, dip, rec = regulator_run()
    assert step["hyd_p_pilot"][-1] == pytest.approx(4.0 * BAR, rel=1e-3)
    p_new = step["hyd_p_line"][-1]
    assert p_new == pytest.approx(17.7 * BAR, rel=0.04)
    assert peak_to_peak(step["hyd_p_line"][-200:]) < 0.01 * BAR
    drop = p_new - min(dip["hyd_p_line"].min(), rec["hyd_p_line"].min())
    assert 2.0 * BAR <= drop <= 4.0 * BAR
    assert rec["hyd_p_line"][-1] == pytest.approx(p_new, abs=0.05 * BAR)


def test_line_pressure_regulator_limit_cycles_with_little_damping_check17():
    """#17 sensitivity: b_r = 20 N.s/m must limit-cycle."""
    step, _, rec = regulator_run(b_r=20.0)
    assert peak_to_peak(step["hyd_p_line"][-200:]) > 2.0 * BAR
    assert peak_to_peak(rec["hyd_p_line"][-100:]) > 2.0 * BAR


def test_line_pressure_regulator_design_rule_check17():
    """#17 (H8): with the spec's 6 mm dump edge (K_q 0.27) and b_r = 120 the ratio is about
    4; the widened edge of this plant (hyd_w_r, read from the FMU) needs its larger b_r."""
    with Sim(start_values={**BENCH, "tst_w_e": 2000 * RPM}) as sim:
        w_r, b_r = start_value(sim, "hyd_w_r"), start_value(sim, "hyd_b_r")
        m_r, v_l = start_value(sim, "hyd_m_r"), start_value(sim, "hyd_V_L")
        beta = start_value(sim, "hyd_beta_eff")
    c_h = v_l / beta
    assert h8_ratio(m_r, 120.0, 3000.0, c_h, 0.27, 1.4e-10, 1e-4) == pytest.approx(4.2, rel=0.1)
    k_q = 0.7 * w_r * math.sqrt(2 * 17.7e5 / 850.0)
    assert h8_ratio(m_r, 120.0, 3000.0, c_h, k_q, 1.4e-10, 1e-4) < 1.0
    assert h8_ratio(m_r, b_r, 3000.0, c_h, k_q, 1.4e-10, 1e-4) > 1.5


# ---- #18 multiplexer -----------------------------------------------------------------------
def test_multiplexer_stroke_times_check18():
    """#18: N92 on with p_L >= 8 bar: x_m reaches x_m,max in 10-35 ms; off: returns in
    10-40 ms (both counted from the command, the valve's dead time included)."""
    with Sim(start_values={**BENCH, "tst_w_e": 2000 * RPM, "hyd_i_N217": 0.5}) as sim:
        sim.run(0.2)
        assert sim.get("hyd_p_line") >= 8 * BAR
        x_max = start_value(sim, "hyd_x_m_max")
        sim.set(hyd_u_N92=True)
        on = sim.run(0.1, record=("hyd_x_mux", "hyd_mux_xi"))
        sim.set(hyd_u_N92=False)
        off = sim.run(0.1, record=("hyd_x_mux", "hyd_mux_xi"))
    t_on = on["time"] - on["time"][0]
    t_off = off["time"] - off["time"][0]
    k = int(np.argmax(on["hyd_x_mux"] >= 0.999 * x_max))
    assert on["hyd_x_mux"][k] >= 0.999 * x_max and 0.010 <= t_on[k] <= 0.035
    assert on["hyd_mux_xi"][-1] == pytest.approx(1.0)
    k = int(np.argmax(off["hyd_x_mux"] <= 0.01 * x_max))
    assert off["hyd_x_mux"][k] <= 0.01 * x_max and 0.010 <= t_off[k] <= 0.040
    assert off["hyd_mux_xi"][-1] == pytest.approx(0.0)


# ---- #19 gear engagement through the valves --------------------------------------------------
def test_gear_engagement_through_the_valves_check19():
    """#19 (syn_level = 1): shaft 1 and vehicle at rest, p_L = 15 bar, multiplexer A, N88
    on: SF13 travels 0 -> s4 in 30-90 ms through P0 -> P2 -> P3 -> P4 with no time in P1
    (no slip to synchronise); after N88 off the fork stays engaged (detent)."""
    sv = {**BENCH, "tst_w_e": 1500 * RPM, "tst_w_1": 0.0, "tst_w_2": 0.0,
          "hyd_i_N217": 0.35}
    with Sim(start_values=sv) as sim:
        sim.run(0.2)
        assert sim.get("hyd_p_line") == pytest.approx(15 * BAR, rel=0.03)
        s4 = start_value(sim, "syn_s4")
        sim.set(hyd_u_N88=True)
        res = sim.run(0.2, record=("syn_phase_SF13", "act_x_SF13", "act_pA_SF13",
                                   "dct_gear_1"))
        sim.set(hyd_u_N88=False)
        after = sim.run(0.5, record=("syn_phase_SF13", "act_x_SF13", "dct_gear_1"))
    ph = [int(p) for p in res["syn_phase_SF13"]]
    seen = [p for k, p in enumerate(ph) if k == 0 or p != ph[k - 1]]
    assert seen[0] == 0 and seen[-1] == 4 and seen == sorted(seen) and 1 not in seen
    t = res["time"] - res["time"][0]
    k_s4 = int(np.argmax(res["act_x_SF13"] >= 0.99 * s4))
    assert 0.030 <= t[k_s4] <= 0.090
    assert res["act_pA_SF13"][-1] == pytest.approx(15 * BAR, rel=0.03)
    assert np.all(after["dct_gear_1"] == 1) and after["syn_phase_SF13"][-1] == 4
    assert after["act_x_SF13"][-1] >= 0.99 * s4


# ---- #20 synchronisation through the valves --------------------------------------------------
def test_synchronisation_through_the_valves_check20():
    """#20 (syn_level = 1): in 1st at 3000 rpm with shaft 2 dragged near engine speed, N90
    on: the fork waits at s1 while the slip is large; t_sync = J_2 i_2^2 |dw| / (T_cone/F
    F_ax) with F_ax the actuator force A_g (p_A - p_B) the plant reports (minus the detent
    at s1), within 20 %; 2nd engages."""
    w0 = 3000 * RPM
    sv = {"profile": 1, "init_mode": 1, "init_gear": 1, "init_speed": w0 / RATIO_1 * 0.31,
          "hyd_i_N215": 1.0, "hyd_i_N217": 0.35, "eng_throttle_cmd": 0.2}
    with Sim(start_values=sv, step=1e-4) as sim:
        sim.run(0.5)
        s1 = start_value(sim, "syn_s1")
        f_d, s4 = start_value(sim, "act_F_d"), start_value(sim, "syn_s4")
        sim.set(hyd_u_N90=True)
        res = sim.run(0.3, record=("syn_phase_SF24", "act_x_SF24", "syn_dw_g2",
                                   "dct_gear_2", "act_F_SF24", "E_sync"))
    ph = res["syn_phase_SF24"]
    held = ph == 1
    assert held.sum() > 50
    assert np.allclose(res["act_x_SF24"][held], s1, atol=1e-6)
    k1 = int(np.argmax(held))
    k2 = k1 + int(np.argmax(ph[k1:] >= 2))
    t_sync = res["time"][k2] - res["time"][k1]
    d_dw = abs(res["syn_dw_g2"][k1] - res["syn_dw_g2"][k2])
    f_det = f_d * math.sin(2 * math.pi * s1 / s4)  # the detent pulls back toward neutral
    f_ax = float(np.mean(res["act_F_SF24"][k1:k2])) - f_det
    t_cone_per_f = 3 * 0.10 * 0.045 / math.sin(math.radians(6.5))
    t_ref = 0.008 * 2.05 ** 2 * d_dw / (t_cone_per_f * f_ax)
    assert t_sync == pytest.approx(t_ref, rel=0.2)
    assert res["dct_gear_2"][-1] == 2 and res["E_sync"][-1] > res["E_sync"][0]


# ---- the scripted 1->2 upshift through the currents ------------------------------------------
@pytest.fixture(scope="module")
def upshift_through_currents():
    names = ("eng_speed", "dct_w_diff", "clu1_stuck", "clu2_stuck", "clu1_T", "clu1_T_max",
             "dct_gear_1", "dct_gear_2", "hyd_p_c1", "hyd_p_c2", "hyd_p_line", "E_eng_out",
             "E_pump", "E_mech_stored", "E_clutch1", "E_clutch2", "E_sync", "E_mesh_spin",
             "E_hs_damp", "E_tyre_slip", "E_brake", "E_aero", "E_roll", "E_grade",
             "hyd_V_pump", "hyd_V_dump", "hyd_V_consumers", "hyd_V_leak", "veh_v")
    return drive(LAUNCH_UPSHIFT_CURRENTS, start_values={"profile": 1}, record=names)


def test_scripted_upshift_through_the_currents(upshift_through_currents):
    """The 1->2 clutch-to-clutch upshift of the mechanics issue, now through the N215/N216
    currents with fill pulses and the N90 valve: launch locks K1 in 1st, the engine goes
    from R_1 w_d to R_2 w_d, never both clutches stuck, K1 breaks away at its capacity,
    K2 ends stuck; the vehicle comes to rest under the brake."""
    r = upshift_through_currents
    t = r["time"]
    s1, s2 = r["clu1_stuck"].astype(bool), r["clu2_stuck"].astype(bool)
    assert not np.any(s1 & s2)
    before = (t > 1.5) & (t < 2.7)
    after = (t > 3.8) & (t < 9.0)
    assert s1[before].all() and s2[after].all()
    assert np.allclose(r["eng_speed"][before], RATIO_1 * r["dct_w_diff"][before], atol=0.1)
    assert np.allclose(r["eng_speed"][after], RATIO_2 * r["dct_w_diff"][after], atol=0.1)
    # K1 breaks away when its falling capacity passes the transmitted torque: stuck within
    # its capacity at the last stuck sample, the capacity one step later below that torque
    # (the break lies between the samples; 1 % slack for the torque's own change)
    k = int(np.argmax(~s1 & (t > 2.7)))
    t_stuck, cap = abs(r["clu1_T"][k - 1]), r["clu1_T_max"]
    assert t_stuck <= cap[k - 1] * (1 + 1e-9) and cap[k] <= 1.01 * t_stuck, (t_stuck, cap[k - 1:k + 1])
    assert r["dct_gear_1"][-1] == 1 and r["dct_gear_2"][-1] == 2
    assert abs(r["veh_v"][-1]) < 1e-3


def test_oil_flow_balance_over_a_drive(upshift_through_currents):
    """Pump flow = consumers + leakage + dump (+ the line volume's compression) within
    0.5 % of the pumped volume, over the drive with fills and a preselection."""
    r = upshift_through_currents
    v_pump = r["hyd_V_pump"][-1]
    stored = 2.0e-4 / 8e8 * (r["hyd_p_line"][-1] - r["hyd_p_line"][0])
    residual = v_pump - r["hyd_V_dump"][-1] - r["hyd_V_consumers"][-1] - r["hyd_V_leak"][-1]
    assert abs(residual - stored) < 5e-3 * v_pump
    assert r["hyd_V_consumers"][-1] > 1e-5  # the fills and the fork were drawn from the line


def test_energy_balance_with_the_hydraulics(upshift_through_currents):
    """#22 with the physical hydraulics: E_eng,out - E_pump = dE_mech + all losses, residual
    below 0.1 % of E_eng,out (verification profile)."""
    r = upshift_through_currents
    sinks = sum(r[k][-1] for k in ("E_clutch1", "E_clutch2", "E_sync", "E_mesh_spin",
                                   "E_hs_damp", "E_tyre_slip", "E_brake", "E_aero", "E_roll",
                                   "E_grade"))
    residual = r["E_eng_out"][-1] - r["E_pump"][-1] - sinks - (r["E_mech_stored"][-1]
                                                                - r["E_mech_stored"][0])
    assert abs(residual) < 1e-3 * r["E_eng_out"][-1]


# ---- reduced against physical hydraulics ------------------------------------------------------
def test_reduced_hydraulics_follow_the_physical_ones():
    """hyd_level 0 against hyd_level 1 on the same current steps (fill pulse, hold, steps up
    and down, release): the clutch pressures agree within 0.3 bar from 50 ms after each step
    on. The fill is the one exception: the physical clutch is still in its engagement
    transient 50 ms after its kiss point (the chamber stiffens at the kiss: K1 overshoots by
    about 0.7 bar, K2 undershoots by about 0.6 bar, which the reduced closed-chamber lag does
    not model), so that segment is compared from 100 ms after the kiss; and the release to
    0 A strokes the piston back (the physical return runs at (F_rs - F_seal - damping)/A_p,
    the reduced drain at (F_rs - F_seal)/A_p without the damping and valve dynamics), so
    there both only have to be empty (below 0.3 bar) within 0.6 s (the return stroke is
    flow-limited: 0.2-0.4 s in both)."""
    schedule = [(0.0, 0.0), (0.2, 1.0), (0.245, 0.45), (0.6, 0.75), (0.9, 1.0), (1.2, 0.5),
                (1.5, 0.3), (1.8, 0.0), (2.4, 0.0)]
    runs = {}
    for level in (1, 0):
        with Sim(start_values=bench(1500, hyd_i_N217=0.35, hyd_level=level,
                                    syn_level=level)) as sim:
            x_kiss = [start_value(sim, "clu1_x_kiss"), start_value(sim, "clu2_x_kiss")]
            out = []
            for (t0, i_cmd), (t1, _) in zip(schedule, schedule[1:]):
                sim.set(hyd_i_N215=i_cmd, hyd_i_N216=i_cmd)
                res = sim.run(t1 - t0, record=("hyd_p_c1", "hyd_p_c2", "clu1_x_p",
                                               "clu2_x_p"))
                out.append(res)
            runs[level] = out
    compared = 0
    for k, (a, b) in enumerate(zip(runs[1], runs[0])):
        t = a["time"]
        if t[-1] - t[0] <= 0.050:  # the 45 ms fill pulse itself
            continue
        if k == 7:  # release to 0 A
            for name in ("hyd_p_c1", "hyd_p_c2"):
                assert a[name][-1] < 0.3 * BAR and b[name][-1] < 0.3 * BAR, name
            compared += 1
            continue
        for c in (1, 2):
            t_from = t[0] + 0.050
            if k == 2:  # the hold after the fill pulse: from 100 ms after the kiss
                t_from = t[int(np.argmax(a[f"clu{c}_x_p"] >= x_kiss[c - 1]))] + 0.100
                assert t_from < t[-1] - 0.2
            keep = t >= t_from - 1e-9
            name = f"hyd_p_c{c}"
            assert np.max(np.abs(a[name][keep] - b[name][keep])) < 0.3 * BAR, (k, name)
        compared += 1
    assert compared == 7
