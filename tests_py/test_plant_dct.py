"""DCT mechanics and wet clutches through the packed DctPlant.fmu: plant-model.md §10
checks #1, #2, #5, #6, #13, #21, #22, #24, #26 and the convergence study of the
mechanics issue (verification profile unless stated)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from plant_sim import KMH, RPM, Sim

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from scenarios import BAR, LAUNCH_SHIFTS, drive  # noqa: E402

RATIOS = {1: 3.462 * 4.058, 2: 2.050 * 4.058, 3: 1.300 * 4.058, 4: 0.902 * 4.058,
          5: 0.914 * 3.136, 6: 0.756 * 3.136, -1: -3.987 * 3.136}
SHAFT = {1: 1, 3: 1, 5: 1, -1: 1, 2: 2, 4: 2, 6: 2}
# the mechanics checks bypass the hydraulics (pressure commands, reduced actuation)
REDUCED = {"hyd_level": 0, "syn_level": 0}
IN_GEAR = {"profile": 1, "init_mode": 1, "clutch_cmd_mode": 1, **REDUCED}


@pytest.mark.parametrize("gear,preselect", [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 5),
                                            (-1, 2)])
def test_locked_gear_ratios_check1(gear, preselect):
    """#1: with the clutch stuck and the dog engaged, w_e/w_d = R_k within dV_c/w_e; the
    preselected gear on the other shaft gives w_s'/w_d = R_k' within 1e-6."""
    v0 = -4.0 if gear == -1 else 60.0 / RATIOS[gear] * 0.31  # engine near 60 rad/s... up
    v0 = v0 if gear == -1 else max(v0, 150.0 / RATIOS[gear] * 0.31)
    cmd = "hyd_p_c1_cmd" if SHAFT[gear] == 1 else "hyd_p_c2_cmd"
    with Sim(start_values={**IN_GEAR, "init_gear": gear, "init_preselect": preselect,
                           "init_speed": v0, cmd: 10 * BAR,
                           "eng_throttle_cmd": 0.08}) as sim:
        res = sim.run(1.0, record=("eng_speed", "dct_w_diff", "dct_w_in1", "dct_w_in2",
                                   "clu1_stuck", "clu2_stuck", "dct_gear_1", "dct_gear_2",
                                   "veh_v"))
    stuck = res["clu1_stuck"] if SHAFT[gear] == 1 else res["clu2_stuck"]
    assert stuck.all(), "the clutch of the engaged gear slipped"
    w_e, w_d = res["eng_speed"], res["dct_w_diff"]
    assert np.all(np.abs(w_e - RATIOS[gear] * w_d) <= 0.1 + 1e-9)
    w_other = res["dct_w_in2"] if SHAFT[gear] == 1 else res["dct_w_in1"]
    assert np.allclose(w_other, RATIOS[preselect] * w_d, rtol=1e-6, atol=1e-9)
    gears = {res["dct_gear_1"][-1], res["dct_gear_2"][-1]}
    assert gears == {gear, preselect}
    if gear == -1:
        assert np.all(w_e > 0) and np.all(w_d < 0) and np.all(res["veh_v"] < 0)


def test_cruise_100_kmh_in_6th_check2():
    """#2: steady 100 km/h in 6th on a flat road: F_x = 490.8 N, axle torque 152.1 N.m,
    torque into the clutch T_e - T_pump = 64.2 N.m (+-1 %), w_e = 213.0 rad/s."""
    v_target = 100 * KMH
    with Sim(start_values={**IN_GEAR, "init_gear": 6, "init_speed": v_target,
                           "hyd_p_c2_cmd": 10 * BAR, "eng_throttle_cmd": 0.1}) as sim:
        state = {"i": 0.1}

        def cruise(s):  # PI speed control on the throttle (the master's driver)
            err = v_target - s.get("veh_v")
            state["i"] = min(0.6, max(0.0, state["i"] + 0.05 * err * s.h))
            s.set(eng_throttle_cmd=min(0.6, max(0.0, state["i"] + 0.2 * err)))

        sim.run(25.0, control=cruise)
        res = sim.run(2.0, control=cruise,
                      record=("veh_v", "veh_F_x", "dct_T_halfshaft", "eng_torque_brake",
                              "hyd_T_pump", "eng_speed", "veh_kappa", "clu2_T"))
    assert np.abs(res["veh_v"] - v_target).max() < 0.01
    assert res["veh_F_x"].mean() == pytest.approx(490.8, rel=0.01)
    assert res["dct_T_halfshaft"].mean() == pytest.approx(152.1, rel=0.01)
    into_clutch = (res["eng_torque_brake"] - res["hyd_T_pump"]).mean()
    assert into_clutch == pytest.approx(64.2, rel=0.01)
    assert res["clu2_T"].mean() == pytest.approx(64.2, rel=0.01)
    assert res["eng_speed"].mean() == pytest.approx(213.0, rel=0.002)
    assert res["veh_kappa"].mean() == pytest.approx(0.0029, abs=0.0002)


def dyno(clutch, w_e, w_s, p_c, t_oil=353.15, seconds=0.3, **extra):
    other = 2 if clutch == 1 else 1
    sv = {"profile": 1, "mech_prescribe_speeds": True, "clutch_cmd_mode": 1, **REDUCED,
          "tst_w_e": w_e, f"tst_w_{clutch}": w_s, f"tst_w_{other}": w_e,
          f"hyd_p_c{clutch}_cmd": p_c, "init_T_oil": t_oil, **extra}
    names = tuple(f"clu{clutch}_{q}" for q in ("T", "T_visc", "T_cont", "F_a", "x_p", "mu_a",
                                                 "T_surf", "slip")) + (f"hyd_p_c{clutch}",)
    with Sim(start_values=sv) as sim:
        return sim.run(seconds, record=names)


@pytest.mark.parametrize("clutch,a_p,f_rs0,k_rs,r_pi,r_po", [
    (1, 6.0e-3, 800.0, 1.0e5, 0.1010, 0.110), (2, 6.0e-3, 500.0, 5.0e4, 0.0787, 0.090)])
def test_static_clutch_torque_check5(clutch, a_p, f_rs0, k_rs, r_pi, r_po):
    """#5 (clutch dyno): constant slip and pressure; at steady state the asperity force
    carries the applied force F_app = p_c A_p + F_cf - F_rs(x_p) (to 1e-3, seal friction
    set to 0: with it the piston stops anywhere inside +-F_seal), and
    T_c = T_cont + T_visc with T_cont = N_s mu_a r_eff F_a."""
    w_e, slip = 150.0, 30.0
    res = dyno(clutch, w_e, w_e - slip, 5 * BAR, seconds=0.6,
               **{f"clu{clutch}_F_seal": 0.0})
    k = f"clu{clutch}_"
    x_p = res[k + "x_p"][-1]
    t_oil = 353.15
    rho = 860 * (1 - 6.5e-4 * (t_oil - 288.15))
    f_cf = (1 - 0.96) * math.pi * rho * w_e**2 * (
        0.25 * (r_po**4 - r_pi**4) - 0.5 * 0.040**2 * (r_po**2 - r_pi**2))
    f_app = res[f"hyd_p_c{clutch}"][-1] * a_p + f_cf - (f_rs0 + k_rs * x_p)
    assert res[k + "F_a"][-1] == pytest.approx(f_app, rel=1e-3)
    assert np.ptp(res[k + "F_a"][-50:]) < 1e-3 * f_app, "not steady"
    geo = {1: (0.088, 0.108, 8), 2: (0.066, 0.085, 10)}[clutch]
    r_i, r_o, n_s = geo
    r_eff = 2 / 3 * (r_o**3 - r_i**3) / (r_o**2 - r_i**2)
    t_cont = n_s * res[k + "mu_a"][-1] * r_eff * res[k + "F_a"][-1]
    assert res[k + "T_cont"][-1] == pytest.approx(t_cont, rel=1e-9)
    assert res[k + "T"][-1] == pytest.approx(t_cont + res[k + "T_visc"][-1], rel=1e-3)


@pytest.mark.parametrize("clutch,t_oil,drag", [(1, 353.15, 2.6), (1, 313.15, 8.3),
                                                (2, 353.15, 1.5), (2, 313.15, 4.7)])
def test_open_clutch_drag_check6(clutch, t_oil, drag):
    """#6: p_c = 0, slip 100 rad/s: K1 2.6 / 8.3 N.m and K2 1.5 / 4.7 N.m at 80 / 40 degC
    (+-2 %), read right at the start (the drag heats the surface afterwards); the pack flooded
    at the N218 start current 0.3 A (test_open_clutch_drag_falls_with_the_cooling_flow)."""
    res = dyno(clutch, 150.0, 50.0, 0.0, t_oil=t_oil, seconds=0.002)
    assert res[f"clu{clutch}_x_p"][-1] == 0.0
    assert res[f"clu{clutch}_T"][1] == pytest.approx(drag, rel=0.02)


@pytest.mark.parametrize("clutch,drag", [(1, 2.6), (2, 1.5)])
def test_open_clutch_drag_falls_with_the_cooling_flow(clutch, drag):
    """The open pack's wetted share (clu*_phi_0 0.25 without cooling flow, flooded from
    clu*_Q_flood 2 L/min per pack on; an addition to the spec): with N218 closed (0.1 A) the
    #6 drag at 80 degC and 100 rad/s is a quarter of the flooded one, with N218 at 0.3 A (5
    L/min for both packs) it is the spec's, and at 0.2 A (1.25 L/min per pack) in between by
    the share's linear law."""
    share = {0.1: 0.25, 0.3: 1.0, 0.2: 0.25 + 0.75 * 1.25 / 2.0}
    for i_n218, phi in share.items():
        res = dyno(clutch, 150.0, 50.0, 0.0, seconds=0.002, hyd_i_N218=i_n218)
        assert res[f"clu{clutch}_T"][1] == pytest.approx(phi * drag, rel=0.02), i_n218


def test_launch_lock_up_check13():
    """#13 through the FMU: 1st engaged, at rest, K1 ramp 0 -> 6 bar in 0.3 s, rigid
    vehicle: the slip falls monotonically into the band once the clutch overtakes the
    engine, then K1 stays stuck with T_c = (J_v (T_e - T_pump - T_c2) + J_e T_L)/(J_e + J_v)
    (the spec's closed form plus the drag torque K2 spends spinning the free shaft 2)."""
    r1 = RATIOS[1]
    with Sim(start_values={**IN_GEAR, "init_gear": 1, "init_speed": 0.0, "vehicle_level": 0,
                           "eng_spark_mode": 1, "eng_throttle_cmd": 0.35}) as sim:
        res = sim.run(2.5, control=lambda s: s.set(hyd_p_c1_cmd=6 * BAR * min(s.t / 0.3, 1)),
                      record=("clu1_slip", "clu1_stuck", "clu1_T", "clu2_T", "eng_torque_brake",
                              "hyd_T_pump", "veh_F_roll", "veh_F_aero", "eng_speed"))
    drive_t = res["eng_torque_brake"] - res["hyd_T_pump"]
    grip = np.argmax(res["clu1_T"] > drive_t)
    lock = np.argmax(res["clu1_stuck"] > 0)
    assert 0 < grip < lock
    assert np.all(np.diff(res["clu1_slip"][grip:lock]) <= 1e-9)
    assert res["clu1_stuck"][lock:].all()
    j_v = 0.010 + (0.15 + 2.6 + (1500 + 2.4 / 0.31**2) * 0.31**2) / r1**2
    t_l = 0.31 * (res["veh_F_roll"][-1] + res["veh_F_aero"][-1]) / r1
    t_ref = (j_v * (drive_t[-1] - res["clu2_T"][-1]) + 0.2 * t_l) / (0.2 + j_v)
    assert res["clu1_T"][-1] == pytest.approx(t_ref, rel=0.005)


def test_driveline_shuffle_frequency_check21():
    """#21: locked 1st / 2nd at about 20 km/h, throttle tip-in: the half-shaft torque
    oscillates near the rigid-tyre two-inertia estimate 3.1 / 4.8 Hz (-25 % / +10 %)."""
    for gear, f_ref in ((1, 3.1), (2, 4.8)):
        cmd = "hyd_p_c1_cmd" if gear == 1 else "hyd_p_c2_cmd"
        with Sim(start_values={**IN_GEAR, "init_gear": gear, "init_speed": 20 * KMH,
                               cmd: 15 * BAR, "eng_throttle_cmd": 0.05}) as sim:
            sim.run(0.5)
            sim.set(eng_throttle_cmd=0.5)
            res = sim.run(1.5, record=("dct_T_halfshaft",))
        t, y = res["time"], res["dct_T_halfshaft"]
        # the tip-in rings down within a few periods: period = time between the first
        # two maxima of the half-shaft torque
        dy = np.diff(y)
        peaks = t[1:-1][(dy[:-1] > 0) & (dy[1:] <= 0)]
        assert len(peaks) >= 2, "no oscillation"
        f = 1.0 / (peaks[1] - peaks[0])
        assert 0.75 * f_ref <= f <= 1.10 * f_ref, f"gear {gear}: {f:.2f} Hz"


RECORD = ("E_eng_out", "E_pump", "E_mech_stored", "E_clutch1", "E_clutch2", "E_sync",
          "E_mesh_spin", "E_hs_damp", "E_tyre_slip", "E_brake", "E_aero", "E_roll", "E_grade",
          "clu1_stuck", "clu2_stuck", "eng_speed", "dct_w_diff", "clu1_T", "clu1_T_max",
          "clu2_T", "dct_T_halfshaft", "dct_gear_1", "dct_gear_2", "veh_v")
LOSSES = ("E_clutch1", "E_clutch2", "E_sync", "E_mesh_spin", "E_hs_damp", "E_tyre_slip",
          "E_brake", "E_aero", "E_roll", "E_grade")


@pytest.fixture(scope="module")
def launch_and_shifts():
    return drive(start_values={"profile": 1}, record=RECORD)


def test_energy_balance_launch_shifts_coast_braking_check22(launch_and_shifts):
    """#22: launch, 1-2 and 2-3 upshifts, coast, braking to a stop (verification profile):
    engine work - pump work = change of stored energy + all losses, residual < 0.1 %."""
    r = launch_and_shifts
    assert r["veh_v"].max() > 10.0 and abs(r["veh_v"][-1]) < 1e-3
    assert {int(g) for g in r["dct_gear_2"]} >= {2} and 3 in set(r["dct_gear_1"].astype(int))
    supplied = r["E_eng_out"] - r["E_pump"]
    residual = supplied - (r["E_mech_stored"] - r["E_mech_stored"][0]) - sum(r[k] for k in LOSSES)
    assert np.abs(residual).max() < 1e-3 * supplied[-1], f"{np.abs(residual).max()} J"
    assert r["E_clutch1"][-1] > 0 and r["E_clutch2"][-1] > 0 and r["E_brake"][-1] > 0


def test_clutch_to_clutch_upshift_1_2_check24(launch_and_shifts):
    """#24: scripted 1->2 upshift: never both clutches stuck; w_e moves from R_1 w_d to
    R_2 w_d; K1 breaks away when its capacity falls below its transmitted torque."""
    r = launch_and_shifts
    assert not np.any((r["clu1_stuck"] > 0) & (r["clu2_stuck"] > 0))
    t = r["time"]
    k_before, k_after = np.searchsorted(t, 2.7), np.searchsorted(t, 4.0)
    assert r["eng_speed"][k_before] == pytest.approx(RATIOS[1] * r["dct_w_diff"][k_before],
                                                     abs=0.1)
    assert r["eng_speed"][k_after] == pytest.approx(RATIOS[2] * r["dct_w_diff"][k_after],
                                                    abs=0.1)
    window = slice(np.searchsorted(t, 2.7), np.searchsorted(t, 3.3))
    stuck = r["clu1_stuck"][window]
    k_rel = np.argmax(stuck < 1)  # first sample with K1 slipping
    assert stuck[0] == 1 and k_rel > 0
    k = window.start + k_rel - 1  # last stuck sample
    # it held up to there, and broke away within the next step: the torque it carried was
    # within one step's fall of the capacity (the pressure ramp lowers it ~1 N.m per ms)
    margin = r["clu1_T_max"][k] - abs(r["clu1_T"][k])
    assert 0.0 <= margin <= abs(r["clu1_T_max"][k + 1] - r["clu1_T_max"][k]) + 0.005 * r["clu1_T_max"][k]


def test_stall_check26():
    """#26: K1 locked in 1st with the brake held and idle throttle: the engine is pulled
    below the stall speed, eng_running clears, w_e stays >= 0."""
    with Sim(start_values={**IN_GEAR, "init_gear": 1, "init_speed": 0.0,
                           "veh_brake_torque_cmd": 3000.0}) as sim:
        res = sim.run(3.0, control=lambda s: s.set(hyd_p_c1_cmd=10 * BAR * min(s.t / 0.5, 1)),
                      record=("eng_speed", "eng_running", "veh_v"))
    assert not res["eng_running"][-1]
    assert res["eng_speed"].min() >= -1e-9
    assert res["eng_speed"][-1] < 1.0
    assert np.abs(res["veh_v"]).max() < 1e-3


def test_shift_converges_with_the_solver_step():
    """Halving the solver's largest step (the adaptive ROS34PW2 runs at h_max = 1 ms here,
    so a tighter rtol alone would change nothing) changes the 1->2 shift's peak half-shaft
    torque and clutch energy by less than 0.5 %; the fixed-step RK4 agrees too."""
    out = []
    for sv in ({}, {"solver_h_max": 5e-4}, {"solver_h_max": 5e-4, "solver_rtol": 5e-5},
               {"solver": 1, "solver_h_fixed": 5e-5}):
        r = drive(start_values=sv, until=4.0,
                  record=("dct_T_halfshaft", "E_clutch1", "E_clutch2", "sol_steps"))
        w = r["time"] >= 2.7
        out.append((r["dct_T_halfshaft"][w].max(), r["E_clutch1"][-1] + r["E_clutch2"][-1],
                    r["sol_steps"][-1]))
    (t_a, e_a, n_a) = out[0]
    assert out[1][2] > 1.9 * n_a, "the halved step was not taken"
    for t_b, e_b, _ in out[1:]:
        assert abs(t_b / t_a - 1) < 0.005, (t_a, t_b)
        assert abs(e_b / e_a - 1) < 0.005, (e_a, e_b)


def launch_sim(extra=None):
    return Sim(start_values={**IN_GEAR, "init_gear": 1, "init_speed": 0.0, "vehicle_level": 0,
                             "eng_spark_mode": 1, "eng_throttle_cmd": 0.35, **(extra or {})})


def test_break_away_at_static_capacity_check14():
    """#14: from the stuck launch state ramp p_c down slowly: the clutch starts to slip
    when |T_c| reaches N_s mu_s r_eff F_a (the capacity output), within 1 %."""
    with launch_sim() as sim:
        sim.run(1.5, control=lambda s: s.set(hyd_p_c1_cmd=6 * BAR * min(s.t / 0.3, 1)))
        assert sim.get("clu1_stuck")
        res = sim.run(2.0, control=lambda s: s.set(hyd_p_c1_cmd=max(0.0, 6 * BAR - 3 * BAR * (s.t - 1.5))),
                      record=("clu1_stuck", "clu1_T", "clu1_T_max"))
    k = np.argmax(res["clu1_stuck"] < 1) - 1  # last stuck sample
    assert k >= 0
    margin = res["clu1_T_max"][k] - abs(res["clu1_T"][k])
    assert 0 <= margin <= 0.01 * res["clu1_T_max"][k]


def test_adiabatic_clutch_heat_check15():
    """#15: with G_0 = g_q = 0 the clutch nodes keep all slip energy:
    C_s dT_s + C_pk dT_pk = E_clutch to 0.1 % after the launch has settled."""
    with launch_sim({"clu1_G_0": 0.0, "clu1_g_q": 0.0}) as sim:
        t0 = sim.get("clu1_T_surf")
        sim.run(5.0, control=lambda s: s.set(hyd_p_c1_cmd=6 * BAR * min(s.t / 0.3, 1)))
        heat = 100 * (sim.get("clu1_T_surf") - t0) + 1000 * (sim.get("clu1_T_pack") - t0)
        energy = sim.get("E_clutch1")
    assert energy > 1e3
    assert heat == pytest.approx(energy, rel=1e-3)


def test_gear_engagement_at_standstill_check19():
    """#19 (reduced actuation): at rest, N88 on with the multiplexer in A: SF13 goes to
    1st through P0..P4 (no time in P1, the speeds match) and stays in after N88 off.
    The 30-90 ms window of the spec is the full hydraulic path (syn_level 1, next issue);
    the 450 N force with the 20 ms lag gives about 15 ms here."""
    with Sim(start_values={"profile": 1, "hyd_u_N88": True, **REDUCED}) as sim:
        res = sim.run(0.2, record=("syn_phase_SF13", "act_x_SF13", "dct_gear_1"))
        phases = [int(p) for p in res["syn_phase_SF13"]]
        seen = [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]]
        assert seen == sorted(seen) and seen[-1] == 4
        assert phases.count(1) == 0
        t4 = res["time"][phases.index(4)]
        assert 0.008 <= t4 <= 0.030
        sim.set(hyd_u_N88=False)
        res = sim.run(0.5, record=("syn_phase_SF13", "dct_gear_1", "act_x_SF13"))
    assert res["dct_gear_1"][-1] == 1 and res["syn_phase_SF13"][-1] == 4
    # engaged: between s4 - eps_s and the end stop (no detent force beyond s4)
    assert 7.8e-3 <= res["act_x_SF13"][-1] <= 8.5e-3 + 1e-12


def test_tie_up_check25():
    """#25: two dogs on shaft 1 (1st and 5th, engaged at rest) set dct_tieup_fault and
    hold the driveline even with K1 closed and the throttle open, without NaN."""
    with Sim(start_values={"profile": 1, "syn_cmd_mode": 1, "clutch_cmd_mode": 1, **REDUCED,
                           "syn_F_cmd_SF13": 450.0, "syn_F_cmd_SF5N": 450.0}) as sim:
        sim.run(0.3)
        assert sim.get("dct_tieup_fault")
        sim.set(hyd_p_c1_cmd=10 * BAR, eng_throttle_cmd=0.3)
        res = sim.run(2.0, record=("dct_w_diff", "veh_v", "dct_w_in1", "dct_tieup_fault"))
    assert all(np.isfinite(res[k]).all() for k in res)
    assert res["dct_tieup_fault"].all()
    assert np.abs(res["dct_w_diff"]).max() < 1e-6
    # the car only rocks on the half-shaft compliance against the locked carrier
    assert np.abs(res["veh_v"]).max() < 2e-3 and abs(res["veh_v"][-1]) < 1e-4


def test_simplified_clutch_level_0_launches_too():
    """clutch_level 0 (no film state) through the same launch: locks up, and the stuck
    torque obeys the same closed form as the film model (#13)."""
    with launch_sim({"clutch_level": 0}) as sim:
        res = sim.run(2.5, control=lambda s: s.set(hyd_p_c1_cmd=6 * BAR * min(s.t / 0.3, 1)),
                      record=("clu1_stuck", "clu1_T", "clu2_T", "eng_torque_brake",
                              "hyd_T_pump", "veh_F_roll", "veh_F_aero", "clu1_h"))
    assert res["clu1_stuck"][-1]
    r1 = RATIOS[1]
    j_v = 0.010 + (0.15 + 2.6 + (1500 + 2.4 / 0.31**2) * 0.31**2) / r1**2
    t_l = 0.31 * (res["veh_F_roll"][-1] + res["veh_F_aero"][-1]) / r1
    drive_t = res["eng_torque_brake"][-1] - res["hyd_T_pump"][-1] - res["clu2_T"][-1]
    assert res["clu1_T"][-1] == pytest.approx((j_v * drive_t + 0.2 * t_l) / (0.2 + j_v), rel=0.005)
    assert np.ptp(res["clu1_h"]) == 0.0  # no film dynamics


def test_aged_friction_set_has_a_negative_slope():
    """The aged fluid set (clutch_friction_set 1) gives a falling mu(slip) at small slip,
    the healthy set a rising one (the shudder criterion of [S15])."""
    def mu(fset, slip):
        r = dyno(1, 150.0, 150.0 - slip, 5 * BAR, seconds=0.05, clutch_friction_set=fset)
        return r["clu1_mu_a"][-1]
    assert mu(0, 20.0) > mu(0, 2.0)
    assert mu(1, 20.0) < mu(1, 2.0)


def test_shift_state_restore_and_step_independence_check28():
    """#28: get/set FMU state during the 1->2 shift reproduces the run bit for bit (both
    solvers); 1 ms and 0.5 ms communication steps give the same shift within tolerance."""
    from scenarios import LAUNCH_SHIFTS, START, piecewise_linear

    names = ("eng_speed", "dct_T_halfshaft", "clu1_T", "clu2_T", "E_clutch2")

    def control(sim):
        t = sim.t
        sim.set(eng_throttle_cmd=piecewise_linear(LAUNCH_SHIFTS["throttle"], t),
                hyd_p_c1_cmd=piecewise_linear(LAUNCH_SHIFTS["p_c1"], t),
                hyd_p_c2_cmd=piecewise_linear(LAUNCH_SHIFTS["p_c2"], t))
        for (t_on, t_off, name) in LAUNCH_SHIFTS["valves"]:
            sim.set(**{name: t_on <= t + 1e-12 < t_off})

    for solver in (0, 1):
        with Sim(start_values={**START, "solver": solver, "solver_h_fixed": 5e-5}) as sim:
            sim.run(2.9, control=control)
            state = sim.fmu.getFMUState()
            t_saved, n_saved, base_saved = sim.t, sim._n, sim._t_base
            first = sim.run(0.4, control=control, record=names)
            sim.fmu.setFMUState(state)
            sim.t, sim._n, sim._t_base = t_saved, n_saved, base_saved
            second = sim.run(0.4, control=control, record=names)
            sim.fmu.freeFMUState(state)
        for k in names:
            assert np.array_equal(first[k], second[k]), (solver, k)

    runs = {}
    for h in (1e-3, 5e-4):
        with Sim(start_values=START, step=h) as sim:
            r = sim.run(3.6, control=control, record=names)
            keep = np.isclose((r["time"] * 1000) % 1, 0) | np.isclose((r["time"] * 1000) % 1, 1)
            runs[h] = {k: v[keep] for k, v in r.items()}
    a, b = runs[1e-3], runs[5e-4]
    n = min(len(a["time"]), len(b["time"]))
    assert np.allclose(a["time"][:n], b["time"][:n])
    for k in ("eng_speed", "E_clutch2"):
        # the scripted inputs are sampled at the communication points, so the two runs see
        # them up to one coarse step (1 ms) apart: allow that time shift on the steepest
        # part (the K2 contact rise, ~4 kJ/s) on top of 0.2 % of the signal
        scale = np.abs(a[k][:n]).max()
        slope = np.abs(np.diff(a[k][:n]) / np.diff(a["time"][:n])).max()
        assert np.abs(a[k][:n] - b[k][:n]).max() < 2e-3 * scale + 1e-3 * slope, k
        assert abs(a[k][n - 1] - b[k][n - 1]) < 2e-3 * scale, k


def test_synchronisation_time_check20():
    """#20: in 1st at 3000 rpm with shaft 2 dragged near engine speed, N90 on: the SF24
    fork is held at s1 while the speeds differ; t_sync = J_2 i_2^2 |dw| / (T_cone/F F_ax)
    with F_ax = 450 N minus the detent at s1 (a fast actuator, tau_F 0.1 ms), within the
    spec's 20 % for K2 drag; the cone dissipates energy."""
    w0 = 3000 * RPM
    with Sim(start_values={**IN_GEAR, "init_gear": 1, "init_speed": w0 / RATIOS[1] * 0.31,
                           "hyd_p_c1_cmd": 15 * BAR, "eng_throttle_cmd": 0.2,
                           "act_tau_F": 1e-4}, step=1e-4) as sim:
        sim.run(0.5)
        sim.set(hyd_u_N90=True)
        res = sim.run(0.3, record=("syn_phase_SF24", "act_x_SF24", "syn_dw_g2", "dct_gear_2",
                                   "E_sync"))
    ph = res["syn_phase_SF24"]
    held = ph == 1
    assert held.any()
    assert np.allclose(res["act_x_SF24"][held], 3.0e-3, atol=1e-6)
    k1 = np.argmax(held)
    k2 = k1 + np.argmax(ph[k1:] >= 2)
    t_sync = res["time"][k2] - res["time"][k1]
    d_dw = abs(res["syn_dw_g2"][k1] - res["syn_dw_g2"][k2])
    t_cone_per_f = 3 * 0.10 * 0.045 / math.sin(math.radians(6.5))
    t_ref = 0.008 * 2.05**2 * d_dw / (t_cone_per_f * 407.6)
    assert t_sync == pytest.approx(t_ref, rel=0.2)
    assert res["dct_gear_2"][-1] == 2 and res["E_sync"][-1] > res["E_sync"][0]


def test_friction_is_tunable_during_a_run():
    """The thesis varies the simulated friction during runs (plant-model §9): switching
    clutch_friction_set, or a custom mu_k, mid-run changes mu_a from the next step on."""
    sv = {"profile": 1, "mech_prescribe_speeds": True, "clutch_cmd_mode": 1, **REDUCED,
          "tst_w_e": 150.0, "tst_w_1": 100.0, "tst_w_2": 150.0, "hyd_p_c1_cmd": 5 * BAR}
    with Sim(start_values=sv) as sim:
        sim.run(0.1)
        mu_healthy = sim.get("clu1_mu_a")
        sim.set(clutch_friction_set=2, clu1_mu_k=0.150)
        sim.step()
        mu_custom = sim.get("clu1_mu_a")
        sim.set(clutch_friction_set=0)
        sim.step()
        assert sim.get("clu1_mu_a") == pytest.approx(mu_healthy, rel=1e-3)
    # mu_a(50 rad/s) - mu_k is the same exponential/viscous remainder for both sets
    assert mu_custom - mu_healthy == pytest.approx(0.150 - 0.125, rel=0.02)
