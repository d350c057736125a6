"""Mean-value engine through the packed DctPlant.fmu: plant-model.md §10 checks #3, #4,
#10, #11, #12 (verification profile, 80 degC oil, default parameters)."""

import math

import numpy as np
import pytest

from plant_sim import DEG, RPM, Sim

VERIFY = {"profile": 1}

# plant-model §3.7: steady WOT brake torque at p_m = 0.97 bar, lambda 1, MBT, T_acc included
WOT_TABLE = [  # rpm, mdot_cyl [g/s], T_e [N.m]
    (1000, 16.3, 170.4),
    (2000, 34.1, 177.1),
    (3000, 52.8, 180.2),
    (3500, 62.2, 180.5),
    (4000, 71.6, 179.8),
    (5000, 89.7, 175.9),
    (6000, 106.5, 168.4),
    (6500, 114.1, 163.3),
]


def prescribed(rpm, **extra):
    """Engine speed prescribed by the test harness (clutch-dyno mode of §10)."""
    return {**VERIFY, "mech_prescribe_speeds": True, "tst_w_e": rpm * RPM, **extra}


def steady_after(sim, throttle, settle=1.5):
    sim.set(eng_throttle_cmd=throttle)
    sim.run(settle)
    return sim.get("eng_p_man")


@pytest.mark.parametrize("rpm,mdot_ref,torque_ref", WOT_TABLE)
def test_wot_map_check3(rpm, mdot_ref, torque_ref):
    """#3: at a prescribed speed, with the throttle set (by a bracketing secant search in
    the master) so that the manifold sits at the table's 0.97 bar, the steady brake torque
    is within 1 % of §3.7. (The fully open 56 mm throttle loses only 0.2-1.5 kPa, so the
    table's 0.97 bar is a part-open plate: see the issue note.)"""
    p_target = 0.97e5
    with Sim(start_values=prescribed(rpm, eng_spark_mode=1, eng_spark_reserve=0.0,
                                     eng_throttle_cmd=0.2)) as sim:
        lo, hi = 0.05, 1.449  # plate angle bracket [rad]
        f_lo, f_hi = steady_after(sim, lo) - p_target, steady_after(sim, hi) - p_target
        assert f_lo < 0 < f_hi, "0.97 bar must be reachable at this speed"
        for _ in range(30):
            mid = lo - f_lo * (hi - lo) / (f_hi - f_lo)  # regula falsi, Illinois variant
            f_mid = steady_after(sim, mid) - p_target
            if abs(f_mid) < 5.0:
                break
            if (f_mid < 0) == (f_lo < 0):
                lo, f_lo, f_hi = mid, f_mid, f_hi / 2
            else:
                hi, f_hi, f_lo = mid, f_mid, f_lo / 2
        res = sim.run(0.5, record=("eng_p_man", "eng_torque_brake", "eng_mdot_air_cyl",
                                   "eng_lambda", "eng_spark_eff"))
    p_m = res["eng_p_man"].mean()
    assert abs(p_m - p_target) < 20.0, f"throttle search did not settle: p_m = {p_m} Pa"
    assert np.ptp(res["eng_torque_brake"]) < 0.01, "not steady"
    assert abs(res["eng_lambda"][-1] - 1.0) < 1e-3
    assert res["eng_spark_eff"][-1] == pytest.approx(1.0, abs=1e-12)
    torque = res["eng_torque_brake"].mean()
    mdot = res["eng_mdot_air_cyl"].mean() * 1e3
    assert torque == pytest.approx(torque_ref, rel=0.01), f"T_e {torque:.2f} vs {torque_ref}"
    assert mdot == pytest.approx(mdot_ref, rel=0.01), f"mdot_cyl {mdot:.2f} vs {mdot_ref}"


def test_idle_check4():
    """#4: neutral, free engine, throttle 1.50 deg, 10 deg spark reserve, accessory load
    chosen so that T_acc + T_pump = 7 N.m: 750 rpm +- 3 %, p_m 0.21 bar +- 5 %."""
    t_acc = 3.0
    for _ in range(3):  # T_pump depends weakly on the settled speed: fix-point on T_acc
        with Sim(start_values={**VERIFY, "eng_throttle_cmd": 1.5 * DEG, "eng_spark_mode": 1,
                               "eng_spark_reserve": 10.0, "eng_T_acc": t_acc}) as sim:
            sim.run(15.0)
            res = sim.run(2.0, record=("eng_speed_rpm", "eng_p_man", "hyd_T_pump",
                                       "eng_running", "veh_v"))
        t_pump = res["hyd_T_pump"].mean()
        t_acc_new = 7.0 - t_pump
        if abs(t_acc_new - t_acc) < 1e-3:
            break
        t_acc = t_acc_new
    assert abs(t_acc + t_pump - 7.0) < 2e-3
    rpm = res["eng_speed_rpm"].mean()
    assert np.ptp(res["eng_speed_rpm"]) < 0.5, "idle not steady"
    assert rpm == pytest.approx(750.0, rel=0.03), f"idle {rpm:.1f} rpm"
    assert res["eng_p_man"].mean() / 1e5 == pytest.approx(0.21, rel=0.05)
    assert res["eng_running"].all()
    assert np.abs(res["veh_v"]).max() == 0.0  # neutral: the car does not move


def test_manifold_filling_check10():
    """#10: prescribed 2000 rpm, throttle 6.0 -> 6.3 deg (choked): p_m rises with the
    linearised time constant ~94 ms (+-10 %); steady p_m 0.298 bar at 6 deg, 0.161 at 3."""
    # a fast actuator so that the manifold's own time constant is what is measured
    fast = {"eng_tau_th": 1e-4, "eng_alpha_rate_max": 1000.0}
    with Sim(start_values=prescribed(2000, eng_throttle_cmd=3.0 * DEG, **fast)) as sim:
        sim.run(3.0)
        p3 = sim.get("eng_p_man")
        sim.set(eng_throttle_cmd=6.0 * DEG)
        sim.run(3.0)
        p6 = sim.get("eng_p_man")
        sim.set(eng_throttle_cmd=6.3 * DEG)
        res = sim.run(1.5, record=("eng_p_man",))
    assert p3 / 1e5 == pytest.approx(0.161, rel=0.01)
    assert p6 / 1e5 == pytest.approx(0.298, rel=0.01)
    p = res["eng_p_man"]
    t = res["time"] - res["time"][0]
    p_end = p[-1]
    frac = (p - p6) / (p_end - p6)
    tau = np.interp(1.0 - math.exp(-1.0), frac, t)  # 63.2 % rise time
    assert tau == pytest.approx(0.094, rel=0.10), f"tau = {tau * 1e3:.1f} ms"
    # the response is first order: 86.5 % at 2 tau
    assert np.interp(2 * tau, t, frac) == pytest.approx(1 - math.exp(-2), abs=0.02)


def test_wall_wetting_check11():
    """#11: constant air flow, +10 % step of injected fuel: cylinder fuel jumps by
    (1 - X) 10 % = 7 % and approaches 10 % with tau_f; fuel mass is conserved to 1e-9."""
    rpm = 2000
    tau_f = max(0.05, 0.35 - 0.05 * rpm / 1000)
    with Sim(start_values=prescribed(rpm, eng_throttle_cmd=6.0 * DEG, eng_fuel_mode=1,
                                     eng_fuel_cmd=2.0e-3 / 14.7 * 1.0)) as sim:
        # settle air path and film with a fuel flow near stoichiometric
        sim.run(1.0)
        mdot_air = sim.get("eng_mdot_air_cyl")
        fuel0 = mdot_air / 14.7
        sim.set(eng_fuel_cmd=fuel0)
        sim.run(4.0)
        before = sim.get("eng_mdot_fuel_cyl")
        film0 = sim.get("eng_m_fuel_film")
        burned0 = sim.get("E_fuel") / 43.0e6
        t0 = sim.t
        sim.set(eng_fuel_cmd=1.1 * fuel0)
        res = sim.run(2.0, record=("eng_mdot_fuel_cyl", "eng_m_fuel_film", "E_fuel",
                                   "eng_mdot_air_cyl", "eng_lambda"))
    assert before == pytest.approx(fuel0, rel=1e-6)
    assert np.ptp(res["eng_mdot_air_cyl"]) < 1e-9, "air flow must stay constant"
    rel = res["eng_mdot_fuel_cyl"] / fuel0 - 1.0
    assert rel[1] == pytest.approx(0.07, abs=0.003), f"jump {rel[1]:.4f}"
    t = res["time"] - t0
    frac = (rel - 0.07) / 0.03
    tau = np.interp(1.0 - math.exp(-1.0), frac[1:], t[1:])
    assert tau == pytest.approx(tau_f, rel=0.02)
    assert rel[-1] == pytest.approx(0.10, abs=1e-4)
    # lean-to-target transient: lambda starts above 1/1.1 and approaches it
    assert res["eng_lambda"][1] > 1.0 / 1.1 + 0.02
    assert res["eng_lambda"][-1] == pytest.approx(1.0 / 1.1, rel=1e-3)
    # conservation: injected - entered cylinders = change of film mass
    injected = 1.1 * fuel0 * (res["time"][-1] - t0)
    entered = res["E_fuel"][-1] / 43.0e6 - burned0
    d_film = res["eng_m_fuel_film"][-1] - film0
    assert abs(injected - entered - d_film) <= 1e-9 * injected


def test_spark_cut_check12():
    """#12: a step of spark from MBT to MBT - 20 deg cuts T_ind by 18 % within one
    communication step (no lag)."""
    with Sim(start_values=prescribed(3000, eng_throttle_cmd=10.0 * DEG)) as sim:
        sim.run(1.0)
        mbt = sim.get("eng_spark_mbt")
        sim.set(eng_spark_adv=mbt)
        sim.run(2.0)
        mbt = sim.get("eng_spark_mbt")
        sim.set(eng_spark_adv=mbt)
        sim.run(0.5)
        t_before = sim.get("eng_torque_ind")
        assert sim.get("eng_spark_eff") == pytest.approx(1.0, abs=1e-9)
        sim.set(eng_spark_adv=mbt - 20.0)
        sim.step()
        t_after = sim.get("eng_torque_ind")
    assert t_after / t_before == pytest.approx(0.82, abs=2e-3)


def crossley_cook_torque(m_a, afr, sigma, n):
    """plant-model §3.6: the Crossley-Cook (1991) brake-torque regression of the 1.6 L
    engine [N.m] (m_a [g] per intake event, sigma [deg], n [rad/s])."""
    return (-181.3 + 379.36 * m_a + 21.91 * afr - 0.85 * afr ** 2 + 0.26 * sigma
            - 0.0028 * sigma ** 2 + 0.027 * n - 0.000107 * n ** 2 + 0.00048 * n * sigma
            + 2.55 * sigma * m_a - 0.05 * sigma ** 2 * m_a)


@pytest.mark.parametrize("rpm,throttle_deg", [(1500, 8.0), (3000, 15.0)])
def test_crossley_cook_engine_check27(rpm, throttle_deg):
    """#27 (eng_model = 1) at a prescribed speed: at every sample the torque is the §3.6
    regression at the reported air charge, AFR, spark and speed, scaled by V_d/1.6 L, to 1e-9;
    after settling, the manifold sits where the regression's throttle flow f(theta) g(P_m)
    equals its pumping flow (root found here by bisection) and the charge is one intake
    event's pumped air, mdot_ao pi/N."""
    scale = 1.984 / 1.6
    w = rpm * RPM
    with Sim(start_values=prescribed(rpm, eng_model=1,
                                     eng_throttle_cmd=throttle_deg * DEG)) as sim:
        sim.run(2.0)
        res = sim.run(0.5, record=("eng_torque_ind", "eng_air_charge", "eng_mdot_air_cyl",
                                   "eng_mdot_fuel_cyl", "eng_spark_used", "eng_speed",
                                   "eng_p_man", "eng_throttle"))
        p_amb = sim.get("env_p_amb") / 1e5
    afr = res["eng_mdot_air_cyl"] / res["eng_mdot_fuel_cyl"]
    t_ref = scale * crossley_cook_torque(res["eng_air_charge"] * 1e3, afr,
                                         res["eng_spark_used"], res["eng_speed"])
    assert np.all(np.abs(res["eng_torque_ind"] / t_ref - 1.0) < 1e-9)

    theta = res["eng_throttle"][-1] / DEG
    f = 2.821 - 0.05231 * theta + 0.10299 * theta ** 2 - 0.00063 * theta ** 3

    def balance(pm):  # throttle minus pumping flow of the 1.6 L engine [g/s]
        g = 1.0 if pm <= p_amb / 2 else 2.0 / p_amb * math.sqrt(max(pm * p_amb - pm * pm, 0.0))
        pumped = -0.366 + 0.08979 * w * pm - 0.0337 * w * pm ** 2 + 0.0001 * w ** 2 * pm
        return f * g - pumped

    lo, hi = 0.01, p_amb
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if balance(mid) > 0 else (lo, mid)
    p_m = res["eng_p_man"][-1] / 1e5
    assert p_m == pytest.approx(lo, rel=1e-4), (p_m, lo)
    pumped = res["eng_mdot_air_cyl"][-1] * 1e3 / scale
    assert res["eng_air_charge"][-1] * 1e3 == pytest.approx(pumped * math.pi / w, rel=1e-4)
