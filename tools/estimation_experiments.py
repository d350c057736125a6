"""Estimator experiments in closed loop (estimation-and-control.md §6.3 E8, E9) through the
packed FMUs, shared by tests_py/test_estimation_experiments.py and the main job's report.

E9: 10 repeated 1->2 / 2->1 cycles (forced shifts, drv_shift_force): a rolling start in 1st,
1->2 power-on at 30 % pedal, a short brake, 2->1 coast downshift at pedal 0, 30 % pedal in 1st
again. K2 slips in the 1->2 inertia phases, K1 in the launch and the 2->1 coast downshifts,
so each cycle gives each clutch one engagement window. The plant friction (custom Stribeck set,
clutch_friction_set = 2, both clutches) steps to 0.8 x (mu_s, mu_k, c_v together, §5.4) at a
communication point after cycle 3.

The estimate evaluated is the one the controller PUBLISHES (est_mu_s/k/v_Kx, §4.6: what the
feedforward uses), read just after each of the clutch's window ends (est_windows_Kx), against
the plant's Stribeck set at the plant's true surface temperature at that time (§3.10, the
plant friction has the factor 1 + k_T (T_s - T_ref) that the estimator's family has too).
"""

from __future__ import annotations

import numpy as np

from closed_loop import HEALTHY_FRICTION, friction_values, run_closed_loop, scaled_friction

K_T, T_REF = -1.0e-3, 353.0
BOUNDS = {"mu_k": (0.02, 0.3), "mu_s": (0.02, 0.3), "mu_v": (-1e-3, 1e-3)}
RECORD = ("clu1_mu_a", "clu2_mu_a", "clu1_T_surf", "clu2_T_surf")


def cycles_scenario(n_cycles=10, t_first=2.3, t_up=1.0, t_down=2.3, pedal=0.3, brake=0.8):
    """Forced 1->2 / 2->1 cycles; returns (scenario, [t of each cycle's 2->1 command])."""
    force = [(0.0, 1)]
    ped = [(0.0, 0.0), (1.0, 0.0), (1.001, pedal)]
    br = [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)]
    t = t_first
    t_down_cmd = []
    for _ in range(n_cycles):
        force.append((t, 2))
        tc = t + t_up  # coast from here
        ped += [(tc, pedal), (tc + 0.2, 0.0)]
        br += [(tc + 0.2, 0.0), (tc + 0.4, brake), (tc + 1.0, brake), (tc + 1.2, 0.0)]
        force.append((tc + 1.2, 1))
        t_down_cmd.append(tc + 1.2)
        ped += [(t + t_up + t_down - 0.6, 0.0), (t + t_up + t_down - 0.4, pedal)]
        t += t_up + t_down
    sc = {"duration": t + 0.5, "drv_selector": [(0.0, 1)], "drv_brake": br,
          "drv_pedal": ped, "drv_shift_force": force, "brake_torque_max": 1500.0}
    return sc, t_down_cmd, t_first + (t_up + t_down) * np.arange(n_cycles)


def e9_run(step_after_cycle=3, scale=0.8, truth=HEALTHY_FRICTION, controller_start=None, n_cycles=10):
    """Runs E9; returns (log, t_step). The step is set 1.0 s after the 2->1 command of cycle
    `step_after_cycle` (after that downshift has locked, before the next upshift)."""
    sc, t_dn, _ = cycles_scenario(n_cycles)
    t_step = t_dn[step_after_cycle - 1] + 0.8
    sc["plant_start"] = scaled_friction(1.0, truth)
    if scale != 1.0:
        sc["set_at"] = [(t_step, "plant", n, v) for n, v in friction_values(truth, scale).items()]
    sc["controller_start"] = dict(controller_start or {})
    log = run_closed_loop(scenario=sc, record=RECORD)
    return log, t_step


def mu_curve(mu_s, mu_k, w_st, delta, mu_v, s):
    s = np.abs(s)
    return mu_k + (mu_s - mu_k) * np.exp(-(s / w_st) ** delta) + mu_v * s


LOADED_SLIP, LOADED_TORQUE = 2.0, 30.0


def final_estimate_error(log, clutch, w_st=8.0, delta=1.0):
    """The run's last published estimate of `clutch` against the plant's true contact friction
    coefficient clu*_mu_a wherever the clutch slipped under load (|slip| > 2 rad/s,
    |T| > 30 N.m); the log needs RECORD. Compared at the same surface temperature (§3.10): the
    published set carries the factor 1 + k_T (T̂_s − T_ref) of the estimator's last sample
    (est_T_surf); it is moved to the plant's surface temperature of each loaded sample (the
    plant's mu_a has its own factor). Returns (e_mu, loaded mask, the estimate at T_ref
    (mu_s, mu_k, mu_v))."""
    slip = log[f"clu{clutch}_slip"]
    loaded = (np.abs(slip) > LOADED_SLIP) & (np.abs(log[f"clu{clutch}_T"]) > LOADED_TORQUE)
    f_pub = 1.0 + K_T * (log[f"est_T_surf_K{clutch}"][-1] - T_REF)
    theta = tuple(float(log[f"est_{q}_K{clutch}"][-1]) / f_pub for q in ("mu_s", "mu_k", "mu_v"))
    f_true = 1.0 + K_T * (log[f"clu{clutch}_T_surf"][loaded] - T_REF)
    mu_est = mu_curve(theta[0], theta[1], w_st, delta, theta[2], slip[loaded]) * f_true
    mu_true = log[f"clu{clutch}_mu_a"][loaded]
    e_mu = float(np.sqrt(np.mean(((mu_est - mu_true) / mu_true) ** 2))) if loaded.any() else np.inf
    return e_mu, loaded, theta


def window_table(log, clutch, t_step, truth=HEALTHY_FRICTION, scale=0.8, w_st=8.0, delta=1.0):
    """One row per completed window of `clutch`: the published estimate just after it and
    the §3.10 errors against the plant set in force at that time (true surface temperature).
    e_mu over 100 log-spaced points in the window's observed slip range (s > 1 rad/s)."""
    t = log["time"]
    win = log[f"est_windows_K{clutch}"].astype(int)
    ends = np.nonzero(np.diff(win) > 0)[0] + 1
    slip = np.abs(log[f"clu{clutch}_slip"])
    rows = []
    prev_end = 0
    for n, k in enumerate(ends):
        # the window's slip range: the slipping samples since the previous window end
        seg = slip[prev_end:k]
        seg = seg[seg > 1.0]
        s_hi = float(seg.max()) if seg.size else 10.0
        prev_end = k
        j = min(k + 1, len(t) - 1)
        sc = scale if t[k] >= t_step else 1.0
        f_t = 1.0 + K_T * (log[f"clu{clutch}_T_surf"][j] - T_REF)
        mu_s_t, mu_k_t, mu_v_t = (truth["mu_s"] * sc * f_t, truth["mu_k"] * sc * f_t,
                                  truth["c_v"] * sc * f_t)
        est = {q: float(log[f"est_{q}_K{clutch}"][j]) for q in ("mu_s", "mu_k", "mu_v")}
        sg = np.geomspace(1.0, max(s_hi, 10.0), 100)
        mu_t = mu_curve(mu_s_t, mu_k_t, truth["w_st"], truth["delta"], mu_v_t, sg)
        mu_h = mu_curve(est["mu_s"], est["mu_k"], w_st, delta, est["mu_v"], sg)
        rows.append({
            "n": n + 1, "t": float(t[k]), "after_step": bool(t[k] >= t_step),
            "valid": bool(log[f"est_valid_K{clutch}"][j] > 0.5),
            "active": bool(log[f"ctl_adapt_active_K{clutch}"][j] > 0.5),
            **est, "mu_s_true": mu_s_t, "mu_k_true": mu_k_t, "mu_v_true": mu_v_t,
            "s_max": s_hi,
            "e_mu": float(np.sqrt(np.mean((mu_h - mu_t) ** 2)) / np.mean(mu_t)),
            "e_mu_k": est["mu_k"] / mu_k_t - 1.0, "e_mu_s": est["mu_s"] / mu_s_t - 1.0,
            "e_mu_v": abs(est["mu_v"] - mu_v_t),
        })
    return rows


def published_out_of_bounds(log):
    """Samples at which a published est_* value lies outside the §3.7 bounds."""
    bad = 0
    for c in (1, 2):
        for q, (lo, hi) in BOUNDS.items():
            x = log[f"est_{q}_K{c}"]
            bad += int(np.sum(~np.isfinite(x) | (x < lo) | (x > hi)))
    return bad


# ---- E8: negative slope (mu_s raised to 1.15 mu_k) -------------------------------------------
E8_SET = dict(HEALTHY_FRICTION, mu_s=1.15 * HEALTHY_FRICTION["mu_k"])


def e8_run(n_cycles=4, controller_start=None):
    """The E9 cycles without a step, plant set E8_SET (both clutches) from the start."""
    return e9_run(scale=1.0, truth=E8_SET, controller_start=controller_start, n_cycles=n_cycles)[0]


def slope_signs(mu_s, mu_k, w_st, delta, mu_v, truth, speeds=(5.0, 20.0, 50.0), tol=1e-4):
    """§3.10 slope-sign agreement at `speeds` where |dmu_true/ds| > tol: list of
    (s, sign_true, sign_est)."""
    ds = 1e-3
    out = []
    for s in speeds:
        d_true = (mu_curve(truth["mu_s"], truth["mu_k"], truth["w_st"], truth["delta"],
                           truth["c_v"], s + ds)
                  - mu_curve(truth["mu_s"], truth["mu_k"], truth["w_st"], truth["delta"],
                             truth["c_v"], s - ds)) / (2 * ds)
        if abs(d_true) > tol:
            d_hat = (mu_curve(mu_s, mu_k, w_st, delta, mu_v, s + ds)
                     - mu_curve(mu_s, mu_k, w_st, delta, mu_v, s - ds)) / (2 * ds)
            out.append((s, int(np.sign(d_true)), int(np.sign(d_hat))))
    return out


# plant-model §4.6 Stribeck sets (K1) and temperature law
AGED = dict(HEALTHY_FRICTION, mu_s=0.135, mu_k=0.115)


def mu_set(p, s, t_surf):
    """The plant's μ for the set `p` (plant-model names, `c_v`) at surface temperature `t_surf`."""
    base = mu_curve(p["mu_s"], p["mu_k"], p["w_st"], p["delta"], p["c_v"], s)
    return base * (1.0 + K_T * (t_surf - T_REF))


def mu_fit(par, s):
    """The fitted curve of a `dct-estimate` JSON's `parameters`."""
    return mu_curve(par["mu_s"], par["mu_k"], par["w_st"], par["delta"], par["mu_v"], s)


def offline_metrics(res, truth_log, truth_set, clutch=1):
    """§3.10 measures of one offline estimate (the `dct-estimate` JSON `res` of `clutch`)
    against the plant's truth in `truth_log` and the Stribeck set `truth_set`."""
    par = res["parameters"]
    cloud = np.array(res["mu_samples"])  # time, slip, mu, y
    t = truth_log["time"]
    idx = np.searchsorted(t, cloud[:, 0] - 1e-9)
    assert np.allclose(t[idx], cloud[:, 0], atol=1e-9)
    s_true = np.abs(truth_log[f"clu{clutch}_slip"][idx])
    mu_true = truth_log[f"clu{clutch}_mu_a"][idx]
    t_surf = float(np.mean(truth_log[f"clu{clutch}_T_surf"][idx]))
    curve = np.array(res["mu_vs_slip"])
    assert curve.shape == (50, 2)
    # mu_vs_slip against the true clu1_mu_a vs clu1_slip (log-slip interpolation)
    mu_hat = np.interp(np.log(s_true), np.log(curve[:, 0]), curve[:, 1])
    e_cloud = np.sqrt(np.mean((mu_hat - mu_true) ** 2)) / np.mean(mu_true)
    # e_μ of §3.10: 100 log-spaced points over the observed slip range, true set at mean T_s
    lo, hi = res["quality"]["slip_range"]
    sg = np.geomspace(lo, hi, 100)
    mu_t = mu_set(truth_set, sg, t_surf)
    e_curve = np.sqrt(np.mean((mu_fit(par, sg) - mu_t) ** 2)) / np.mean(mu_t)
    f_t = 1.0 + K_T * (t_surf - T_REF)
    ds = 1e-3
    signs = []
    for s in (5.0, 20.0, 50.0):
        d_true = (mu_set(truth_set, s + ds, t_surf) - mu_set(truth_set, s - ds, t_surf)) / (2 * ds)
        if abs(d_true) > 1e-4:
            d_hat = (mu_fit(par, s + ds) - mu_fit(par, s - ds)) / (2 * ds)
            signs.append(bool(np.sign(d_hat) == np.sign(d_true)))
    b_v_true = float(np.median(truth_log[f"clu{clutch}_T_visc"][idx] / np.maximum(s_true, 1e-6)))
    y = cloud[:, 3]
    t_cl = np.abs(truth_log[f"clu{clutch}_T"][idx])
    return dict(
        e_cloud=e_cloud, e_curve=e_curve,
        mu_k=par["mu_k"] / (truth_set["mu_k"] * f_t) - 1.0,
        mu_s=par["mu_s"] / (truth_set["mu_s"] * f_t) - 1.0,
        w_st=par["w_st"] / truth_set["w_st"] - 1.0,
        mu_v=abs(par["mu_v"] - truth_set["c_v"] * f_t),
        reduced=res["reduced"],
        b_v=par["b_v"] / b_v_true - 1.0,
        signs=signs,
        nrmse=float(np.sqrt(np.mean((y - t_cl) ** 2)) / np.sqrt(np.mean(t_cl ** 2))),
        n=res["n_samples"],
    )
