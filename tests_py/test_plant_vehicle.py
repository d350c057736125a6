"""Longitudinal vehicle and driveline in neutral through the packed DctPlant.fmu:
plant-model.md §10 checks #9 (coast-down against its closed form) and #23 (rest), and
independence of the results from the communication step."""

import math

import numpy as np
import pytest

from plant_sim import KMH, Sim

# §10 #9 closed form: m_eff = m + (J_nd + J_w + J_d)/r_w^2, F0 = C_rr m g, c_a = rho C_d A_f / 2
M_EFF = 1500.0 + (2.4 + 2.6 + 0.15) / 0.31**2
F0 = 0.011 * 1500.0 * 9.81
C_A = 0.5 * 1.20 * 0.32 * 2.22


def coast_speed(t, v0):
    k = math.sqrt(F0 / C_A)
    return k * math.tan(math.atan(v0 / k) - t * math.sqrt(F0 * C_A) / M_EFF)


def coast_time_distance(v0, v1):
    k = math.sqrt(C_A / F0)
    t = M_EFF / math.sqrt(F0 * C_A) * (math.atan(v0 * k) - math.atan(v1 * k))
    x = M_EFF / (2 * C_A) * math.log((F0 + C_A * v0**2) / (F0 + C_A * v1**2))
    return t, x


def test_closed_form_reproduces_spec_numbers():
    """The oracle itself against the spec's [D] numbers (guards the test, not the FMU)."""
    v0 = 100 * KMH
    assert M_EFF == pytest.approx(1553.6, abs=0.05)
    for t, v_ref in ((10, 89.42), (20, 80.20), (30, 72.04)):
        assert coast_speed(t, v0) / KMH == pytest.approx(v_ref, abs=0.01)
    t50, x50 = coast_time_distance(v0, 50 * KMH)
    assert t50 == pytest.approx(63.56, abs=0.01)
    assert x50 == pytest.approx(1273, abs=1)


@pytest.fixture(scope="module")
def coast_down():
    v0 = 100 * KMH
    with Sim(start_values={"profile": 1, "init_mode": 1, "init_gear": 0,
                           "init_speed": v0}, step=1e-3) as sim:
        res = sim.run(66.0, record=("veh_v", "veh_x", "dct_w_wheel", "veh_kappa",
                                    "E_aero", "E_roll", "E_tyre_slip", "E_hs_damp",
                                    "E_mech_stored", "E_brake", "E_grade", "E_mesh_spin",
                                    "E_eng_out", "E_pump", "E_clutch1", "E_clutch2",
                                    "E_sync", "eng_speed_rpm"))
    return v0, res


def test_coast_down_check9(coast_down):
    """#9: neutral coast-down from 100 km/h within 0.5 % of the closed form."""
    v0, res = coast_down
    t = res["time"]
    for t_check in (10.0, 20.0, 30.0):
        v_sim = np.interp(t_check, t, res["veh_v"])
        assert v_sim == pytest.approx(coast_speed(t_check, v0), rel=0.005)
    t50_ref, x50_ref = coast_time_distance(v0, 50 * KMH)
    v = res["veh_v"]
    t50 = np.interp(-50 * KMH, -v, t)  # v is decreasing
    x50 = np.interp(t50, t, res["veh_x"])
    assert t50 == pytest.approx(t50_ref, rel=0.005)
    assert x50 == pytest.approx(x50_ref, rel=0.005)


def test_coast_down_energy_balance(coast_down):
    """§10 #22 over the coast-down (verification profile): engine work minus pump work
    equals the change of stored mechanical energy plus all losses, residual < 0.1 %."""
    _, res = coast_down
    losses = sum(res[k][-1] for k in ("E_aero", "E_roll", "E_tyre_slip", "E_hs_damp",
                                      "E_brake", "E_grade", "E_mesh_spin", "E_clutch1",
                                      "E_clutch2", "E_sync"))
    d_stored = res["E_mech_stored"][-1] - res["E_mech_stored"][0]
    supplied = res["E_eng_out"][-1] - res["E_pump"][-1]
    residual = supplied - d_stored - losses
    assert losses > 1e5  # the car lost most of its kinetic energy (~0.45 MJ)
    assert abs(residual) < 1e-3 * (losses + abs(supplied))


def test_rest_flat_check23():
    """#23: idling in neutral on a flat road without brake: |v| < 1e-6 m/s for 60 s."""
    with Sim(start_values={"profile": 1}) as sim:
        res = sim.run(60.0, record=("veh_v", "eng_speed_rpm"))
    assert np.abs(res["veh_v"]).max() < 1e-6
    assert res["eng_speed_rpm"].min() > 600.0


def test_rest_on_grade_with_brake_check23():
    """#23: on a 10 % grade with 2000 N.m brake torque: |v| < 1e-4 m/s."""
    grade = math.atan(0.10)
    with Sim(start_values={"profile": 1, "veh_grade": grade,
                           "veh_brake_torque_cmd": 2000.0}) as sim:
        res = sim.run(60.0, record=("veh_v", "veh_F_grade", "veh_F_brake_rear",
                                    "veh_T_brake_front"))
    assert np.abs(res["veh_v"]).max() < 1e-4
    assert res["veh_F_grade"][-1] == pytest.approx(1500 * 9.81 * math.sin(grade), rel=1e-9)
    # the brakes hold the grade force (rear on the body, front through the tyre); both are
    # positive when opposing forward motion, so holding against an uphill grade is negative
    held = -(res["veh_F_brake_rear"][-1] + res["veh_T_brake_front"][-1] / 0.31)
    assert held == pytest.approx(res["veh_F_grade"][-1], rel=1e-3)


def test_grade_without_brake_rolls_back():
    """Counter-check of #23: the same grade without brake makes the car roll backwards
    with the closed-form initial acceleration -g sin(theta) m / m_eff (rolling
    resistance vanishes at rest)."""
    grade = math.atan(0.10)
    with Sim(start_values={"profile": 1, "veh_grade": grade}) as sim:
        res = sim.run(1.0, record=("veh_v",))
    a = res["veh_v"][-1] / 1.0
    assert a < 0
    # over 1 s the speed is small, so rolling resistance (tanh, 0.05 m/s) saturates:
    a_ref = -(1500 * 9.81 * math.sin(grade) - F0 * math.cos(grade)) / M_EFF
    assert a == pytest.approx(a_ref, rel=0.02)


def _runup_and_coast(step):
    """Engine run-up with throttle steps, then the car coasting in neutral."""
    with Sim(start_values={"init_mode": 1, "init_gear": 0, "init_speed": 20.0},
             step=step) as sim:
        schedule = [(0.0, 0.026), (0.5, 0.30), (1.5, 0.05), (2.5, 0.026)]
        names = ("eng_speed", "eng_p_man", "eng_torque_brake", "veh_v", "dct_w_wheel",
                 "dct_T_halfshaft", "veh_kappa")
        rec = {k: [] for k in ("time", *names)}
        for j in range(int(round(4.0 / step))):
            t = j * step
            cmd = [c for (ts, c) in schedule if ts <= t + 1e-12][-1]
            sim.set(eng_throttle_cmd=cmd)
            sim.step()
            if abs(sim.t * 100 - round(sim.t * 100)) < 1e-9:  # every 10 ms
                rec["time"].append(sim.t)
                for k in names:
                    rec[k].append(sim.get(k))
    return {k: np.array(v) for k, v in rec.items()}


def test_results_independent_of_communication_step():
    """1 ms against 10 ms communication steps agree within the solver tolerance."""
    fine = _runup_and_coast(1e-3)
    coarse = _runup_and_coast(1e-2)
    assert np.array_equal(np.round(fine["time"], 9), np.round(coarse["time"], 9))
    for k in ("eng_speed", "eng_p_man", "eng_torque_brake", "veh_v", "dct_w_wheel"):
        scale = max(np.abs(fine[k]).max(), 1e-9)
        err = np.abs(fine[k] - coarse[k]).max() / scale
        assert err < 2e-3, f"{k}: max relative difference {err:.2e}"
