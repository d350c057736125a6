"""Fill and kiss-point adaptation (estimation-and-control §4.11) in the closed loop, the
controller at its defaults: from the nominal calibration it learns each clutch's kiss point,
fill pulse and valve gain, for the perturbations of issue 16 item 4 (return-spring preload
±15 %, valve gain ±10 %, oil at 20 and 110 °C, aged friction); the learned state survives
fmi2SerializeFMUstate into fresh instances bit for bit.

The kiss point is read at the knee of a fill on the pressure sensor, where the chamber turns
stiff on the pack. The reduced hydraulics land hard (the pressure leaves the stroke's plateau
at 30-40 bar/s): the perturbation tests run there. On the physical hydraulics the open pack's
squeeze film drags the piston over the last millimetre, the chamber pressure creeps to the
landing and no knee is seen at the kiss point: the kiss point is read on the stroke's plateau
(fill_adapt::PLATEAU_SPAN), also for an under-fill and for a knee inside the pulse; the
convergence and return-spring tests run on both levels.

The drive is closed_loop.ab_scenario(4): five launches at 30 % pedal, each with its 1-2
upshift (a K2 fill from released), the coast 2-3 after the pedal lift (a K1 fill) and the
braking 3-2 / 2-1, so each clutch fills from released at least five times.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from closed_loop import LAUNCH_30, LEVELS, ab_scenario, run_closed_loop, shift_metrics  # noqa: E402,E501
# the perturbations of issue 16 item 4 and the plant's return-spring preloads, as the main
# job's robustness table runs them
from robustness import F_RS0, PERTURBATIONS  # noqa: E402

BAR = 1e5
NOMINAL_KP = {1: 1.53 * BAR, 2: 0.95 * BAR}  # ctl_P_kp_K1/K2 defaults
A_P = 6.0e-3  # piston area of both clutches (plant-model §4.6) [m²]


def learned(log, k):
    """The learned values (kiss point, pulse, valve gain) after each fill of clutch k that the
    adaptation learned from."""
    n = log[f"ctl_fill_learned_K{k}"]
    idx = np.nonzero(np.diff(n) > 0)[0] + 2
    return [(float(log[f"ctl_P_kp_hat_K{k}"][i]), float(log[f"ctl_t_pulse_K{k}"][i]))
            for i in idx if i < len(n)]


@pytest.fixture(scope="module")
def runs(plant_fmu_path, controller_fmu_path):
    out = {}

    def run(name, level=0):
        if (name, level) not in out:
            plant = {} if name == "nominal" else PERTURBATIONS[name]
            log = run_closed_loop(plant_fmu_path, controller_fmu_path,
                                  {**ab_scenario(4), "plant_start": {**LEVELS[level], **plant}})
            assert log["_error"] is None, (name, log["_error"])
            out[(name, level)] = log
        return out[(name, level)]
    return run


# not met yet, measured per hydraulic level (strict xfails: they fail today)
NOT_CONVERGED: dict[str, str] = {}
NOT_CONVERGED_PHYSICAL = {
    "oil_20C": "K1 learns 4 of its 5 fills: the first four are under-fills (no knee, the "
               "landing 0.32 s after the command: the hold pushes the piston slowly through the "
               "cold oil), their plateau reads 1.40 bar (kiss point 1.56) and each lengthens the "
               "pulse by 10 % (0.080 -> 0.108 s); in the fifth the pressure rises past the "
               "knee's rate 59 ms into that pulse with the piston 0.7 of its 1.2 mm to the pack "
               "(the cold open pack's squeeze film; contact at 112 ms), and that pulse "
               "innovation (-0.59 against a band of 0.45) is rightly rejected: a fifth learned "
               "fill needs a sixth engagement",
}
NOT_BACK_IN_BAND = {
    "aged_friction": "the last 1-2's O 0.166 (> 0.15): with the aged set's negative slope "
                     "(mu_s 0.135 > mu_k 0.115) the on-coming clutch closes its last 5 rad/s "
                     "at mu(5 rad/s)'s pressure (ClutchGeom::pressure_for_closing) and sticks "
                     "at once (j 9.0 m/s3, lock-up slip rate 1 rad/s2; following mu's rise it "
                     "stuck and broke loose at the lock, 12.7 m/s3), the axle torque over its "
                     "post-shift value by 17 % at the stick",
}


def _xfail(table, name):
    return [pytest.mark.xfail(strict=True, reason=table[name])] if name in table else []


@pytest.mark.parametrize("level", [0, 1], ids=["reduced", "physical"])
@pytest.mark.parametrize("name", ["nominal", *PERTURBATIONS])
def test_adaptation_converges_within_five_fills(runs, name, level, request):
    """Each clutch learns from at least five fills, at most one is rejected, and from the
    fifth on the learned kiss point moves by at most one bounded step (0.05 bar) and the pulse
    by at most 10 % per fill; every shift completes at its first command and no fault is
    raised. On both hydraulic levels (the physical one reads most kiss points on the stroke
    plateau)."""
    reason = (NOT_CONVERGED if level == 0 else NOT_CONVERGED_PHYSICAL).get(name)
    if reason:
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))
    log = runs(name, level)
    for k in (1, 2):
        hist = learned(log, k)
        assert len(hist) >= 5, (k, hist)
        assert log[f"ctl_fill_rejected_K{k}"][-1] <= 1, k
        (kp4, tp4), (kp5, tp5) = hist[3], hist[4]
        assert abs(kp5 - kp4) <= 0.05 * BAR + 1.0 and abs(tp5 - tp4) <= 0.1 * tp4, (k, hist)
    shifts = shift_metrics(log)
    assert all(s["t_lock"] is not None for s in shifts), shifts
    assert int(log["ctl_fault"].max()) == 0


@pytest.mark.parametrize("sign", [+1, -1])
def test_kiss_point_follows_the_return_spring(runs, sign):
    """Preload ±15 % moves the plant's kiss point by ±0.15 F_rs0/A_p (K1 ±0.20 bar, K2 ±0.125
    bar): after five fills the learned kiss points have moved the same way, by at least 75 %
    of it, against the nominal run's (the 0.05 bar step bound lets K1 take 0.2 bar in four)."""
    nom = runs("nominal")
    per = runs("preload+15%" if sign > 0 else "preload-15%")
    for k in (1, 2):
        d_true = sign * 0.15 * F_RS0[k] / A_P
        d_hat = learned(per, k)[4][0] - learned(nom, k)[4][0]
        assert np.sign(d_hat) == sign and abs(d_hat) >= 0.75 * abs(d_true), (k, d_hat, d_true)


@pytest.mark.parametrize("sign", [+1, -1])
def test_kiss_point_follows_the_return_spring_on_the_physical_hydraulics(runs, sign):
    """As test_kiss_point_follows_the_return_spring, on the physical hydraulics, whose
    film-damped landing shows no knee at the kiss point: the kiss point is read on the stroke
    plateau (fill_adapt::PLATEAU_SPAN). Preload -15 %: K1 1.58 -> 1.388 bar (plant 1.383),
    K2 0.99 -> 0.866 (plant 0.865) in five fills; +15 %: K1 -> 1.761 (1.783: the 0.05 bar
    step), K2 -> 1.111 (1.115)."""
    nom = runs("nominal", 1)
    per = runs("preload+15%" if sign > 0 else "preload-15%", 1)
    for k in (1, 2):
        d_true = sign * 0.15 * F_RS0[k] / A_P
        assert len(learned(per, k)) >= 5, (k, learned(per, k))
        d_hat = learned(per, k)[4][0] - learned(nom, k)[-1][0]
        assert np.sign(d_hat) == sign and abs(d_hat) >= 0.75 * abs(d_true), (k, d_hat, d_true)


@pytest.mark.parametrize("factor", [1.1, 0.9])
def test_valve_gain_is_learned(runs, factor):
    """Valve gain ±10 % (hyd_K_F): the learned gain factors of N215/N216 end within 0.03 of
    the plant's factor (K_F·(i − i0) − F_s0 over the nominal map at the drive's holds)."""
    log = runs("valve_gain+10%" if factor > 1 else "valve_gain-10%")
    for k in (1, 2):
        g = float(log[f"ctl_valve_gain_K{k}"][-1])
        assert abs(g - factor) < 0.03, (k, g)


# §6.4 nominal-band thresholds of the last cycle's 1-2 upshift
LAST_12_LIMITS = {"t_shift": 0.8, "j_peak": 10.0, "flare_rpm": 30.0, "O": 0.15,
                  "D_excess": 0.10, "slip_rate_lock": 100.0}


def last_12(log):
    return [s for s in shift_metrics(log) if (s["from"], s["to"]) == (1, 2)][-1]


def test_nominal_last_upshift_in_band(runs):
    """The nominal plant's last 1-2 (reduced hydraulics, after four cycles of adaptation)
    meets every §6.4 nominal-band threshold."""
    nom = last_12(runs("nominal"))
    bad = {k: (nom[k], lim) for k, lim in LAST_12_LIMITS.items() if not nom[k] <= lim}
    assert not bad, bad


@pytest.mark.parametrize("name", [pytest.param(n, marks=_xfail(NOT_BACK_IN_BAND, n))
                                  for n in PERTURBATIONS])
def test_upshifts_back_in_band_after_the_adaptation(runs, name):
    """The last cycle's 1-2 upshift meets every §6.4 nominal-band threshold that the nominal
    plant's does (the adaptation brings the perturbed unit back to the calibration)."""
    nom, per = last_12(runs("nominal")), last_12(runs(name))
    bad = {k: (per[k], lim) for k, lim in LAST_12_LIMITS.items()
           if nom[k] <= lim and not per[k] <= lim}
    assert not bad, bad


def test_learned_state_survives_serialization_into_fresh_instances(plant_fmu_path,
                                                                   controller_fmu_path):
    """After the launch's 1-2 and 2-3 (reduced hydraulics: both clutches learned), both FMUs'
    states serialized, the instances freed and fresh ones restored from the bytes at t = 5 s:
    the rest of the run, the learned kiss points, pulses and gains included, equals the
    uninterrupted run bit for bit."""
    sc = {**LAUNCH_30, "duration": 7.0, "plant_start": LEVELS[0]}
    ref = run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    cut = run_closed_loop(plant_fmu_path, controller_fmu_path, {**sc, "restore_at": [5.0]})
    assert ref["_error"] is None and cut["_error"] is None
    assert ref["ctl_fill_learned_K1"][5000] >= 1 and ref["ctl_fill_learned_K2"][5000] >= 1
    for name in ("ctl_P_kp_hat_K1", "ctl_P_kp_hat_K2", "ctl_t_pulse_K1", "ctl_t_pulse_K2",
                 "ctl_valve_gain_K1", "ctl_valve_gain_K2", "eng_speed", "veh_v", "hyd_p_c1",
                 "hyd_p_c2", "ctl_p_cmd_K1", "ctl_p_cmd_K2"):
        assert np.array_equal(ref[name], cut[name]), name
