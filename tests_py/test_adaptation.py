"""Online friction estimation inside DctController.fmu and the adaptive feedforward
(estimation-and-control.md §3.8, §4.6, §6.3 E5/E6/E10 in part), through the packed FMUs in
closed loop (tools/closed_loop.py).

What is asserted is what the estimator and the adaptation achieve here: the online
estimate becomes valid during the launch and matches the plant's true contact friction;
with the plant's friction lowered by 20 % the adaptive controller ends the 2-3 and 3-4
upshifts without flare and closer to the nominal shift time than the non-adaptive one. The
full A/B rule of §6.4 is not met yet (the adaptive 2-3 upshift has a higher jerk peak), see
the issue notes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
from closed_loop import LAUNCH_30, run_closed_loop, shift_metrics  # noqa: E402
from main_job import stribeck  # noqa: E402

NOMINAL = {"mu_s": 0.100, "mu_k": 0.125, "c_v": 5e-5}  # the plant's healthy set


def scaled_plant(scale: float) -> dict:
    """Plant start values: both clutches' custom Stribeck set at `scale` x healthy (μ_s, μ_k
    and c_v together, §5.4)."""
    sv = {"clutch_friction_set": 2}
    for c in (1, 2):
        for k, v in NOMINAL.items():
            sv[f"clu{c}_{k}"] = v * scale
    return sv


def launch(plant=None, adapt=True, duration=9.0):
    log = run_closed_loop(scenario={**LAUNCH_30, "duration": duration,
                                    "plant_start": plant or {},
                                    "controller_start": {"ctl_adapt_enable": adapt}},
                          record=("clu1_mu_a", "clu2_mu_a", "clu1_slip", "clu2_slip"))
    assert log["_error"] is None, log["_error"]
    return log


@pytest.fixture(scope="module")
def nominal(plant_fmu_path, controller_fmu_path):
    return launch()


def test_online_estimate_matches_the_plant_friction(nominal):
    """Both clutches' estimates are valid after the launch and the 1-2 / 2-3 upshifts; the
    estimated friction curve (final levels, nominal shape) matches the plant's true contact
    friction coefficient clu*_mu_a wherever the clutch slipped under load, within 3 % RMS."""
    log = nominal
    for c in (1, 2):
        assert log[f"est_valid_K{c}"][-1] > 0.5, c
        assert log[f"est_updates_K{c}"][-1] > 100, c
        slip = log[f"clu{c}_slip"]
        loaded = (np.abs(slip) > 2.0) & (np.abs(log[f"clu{c}_T"]) > 30.0)
        assert loaded.sum() > 100, c
        mu_est = stribeck(log[f"est_mu_s_K{c}"][-1], log[f"est_mu_k_K{c}"][-1],
                          log[f"est_mu_v_K{c}"][-1], slip[loaded])
        mu_true = log[f"clu{c}_mu_a"][loaded]
        e_mu = np.sqrt(np.mean(((mu_est - mu_true) / mu_true) ** 2))
        assert e_mu < 0.03, (c, e_mu)


def test_adaptation_switch(nominal, plant_fmu_path, controller_fmu_path):
    """ctl_adapt_enable: with adaptation the feedforward takes the estimate once valid
    (ctl_adapt_active follows est_valid); without it the estimator still runs but the
    feedforward keeps the nominal set."""
    on = nominal
    for c in (1, 2):
        valid, active = on[f"est_valid_K{c}"] > 0.5, on[f"ctl_adapt_active_K{c}"] > 0.5
        assert np.array_equal(valid[1:], active[1:]) and active.any()
    off = launch(adapt=False, duration=5.0)
    assert np.all(off["ctl_adapt_active_K1"] < 0.5) and np.all(off["ctl_adapt_active_K2"] < 0.5)
    assert off["est_valid_K1"][-1] > 0.5


def test_adaptive_upshifts_at_reduced_friction(nominal, plant_fmu_path, controller_fmu_path):
    """E5/E6 on the 2-3 and 3-4 upshifts (E10): plant friction x 0.8. The non-adaptive
    feedforward (nominal friction) under-fills the torque hand-over: flare above the
    §6.4 limit of 30 rpm and a longer shift. The adaptive one, with the online estimate
    (valid for K1 after the launch, for K2 after the 1-2), ends both without flare and
    closer to the nominal shift time."""
    def by_name(shifts):
        return {f"{int(s['from'])}-{int(s['to'])}": s for s in shifts}

    ref = by_name(shift_metrics(nominal)[:3])
    low = scaled_plant(0.8)
    arms = {adapt: by_name(shift_metrics(launch(low, adapt))[:3]) for adapt in (False, True)}
    flared = [k for k in ("2-3", "3-4") if arms[False][k]["flare_rpm"] > 30.0]
    assert flared, arms[False]
    for k in ("2-3", "3-4"):
        a, n = arms[True][k], arms[False][k]
        assert a["flare_rpm"] <= 30.0, (k, a)
        assert a["ctl_fault"] == 0 and n["ctl_fault"] == 0
        t_nom = ref[k]["t_shift"]
        assert abs(a["t_shift"] - t_nom) < 0.8 * abs(n["t_shift"] - t_nom), (k, a, n, t_nom)
