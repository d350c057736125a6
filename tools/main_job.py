"""The main job: simulate the packed DctPlant.fmu for the reference scenarios and write
CSV logs and PNG plots under out/.

Scenarios (no controller yet: scripted inputs, as a test rig would drive the plant):
  1. engine run-up: free engine in neutral, throttle blips from idle;
  2. neutral coast-down from 100 km/h, compared with the closed form of plant-model §10 #9;
  3. launch in 1st and clutch-to-clutch 1->2 upshift from scripted valve currents with fill
     pulses (tools/scenarios.py, physical hydraulics), with speeds, clutch torques split into
     viscous and contact parts, slips, pressures and temperatures;
  4. the clutch valve and line-pressure regulator on a test bench (plant-model §10 #16,
     #17): fill pulse, hold, pressure step; pilot-pressure step and a consumer pulse;
  5. the reference drive in closed loop with DctController (scenarios/reference_drive.csv:
     launch at 30 % pedal, upshifts to 6th, cruise, kickdown, tip-out, braking to a stop)
     and the hill start on a 10 % grade (scenarios/hill_start.csv), both FMUs with their
     default parameters, on the plant's physical hydraulics (its default) and on the reduced
     ones, with the per-shift metrics of estimation-and-control §6.1, each shift's type and
     its §6.4 band (out/<drive>_shifts.md for the physical level, out/<drive>_reduced_shifts.md
     for the reduced one), plots and the learned kiss points and fill pulses (§4.11);
  6. dist/DctDrive.ssp, the SSP wiring both FMUs by equal names;
  7. the online friction estimate against the plant's true friction after a launch
     (out/friction_estimate.png) and the adaptive against the non-adaptive controller with
     the plant's friction lowered by 20 % (out/adaptation_ab.md, out/adaptation_ab.png);
  8. E9, online estimation over 10 forced 1-2 / 2-1 cycles with the plant friction stepping
     to 0.8 x after cycle 3: the published estimator parameters against the true values per
     shift (out/e9_estimator_traces.png, out/e9_estimator_traces.md);
  9. the offline estimator (dct-estimate) on the E3 log, clean, with E4 sensor noise and with
     the E14 model errors, against the plant's true friction (out/offline_estimate.md,
     out/offline_estimate.png);
 10. the sweep of scenarios/upshift_grid.toml (issue 19): a 5 x 13 = 65-case pedal x vehicle-
     speed grid of forced 1->2 and 2->3 upshifts from a rolling start, on a Dask LocalCluster
     through the native runner (out/sweep.parquet, heat maps out/sweep_12.png, out/sweep_23.png);
 11. the sensor-fault campaign (issue 18 item 6, tools/sensor_faults.py): 13 sensors x 5 faults
     x 4 manoeuvres injected by the native runner's master, one row per case
     (out/sensor_faults.md);
 12. the robustness table (issue 16 item 4, tools/robustness.py): return-spring preload
     +-15 %, valve gain +-10 %, oil at 20 and 110 degC, aged friction, on both hydraulic
     levels, every shift type of the last cycle against its §6.4 band after four
     engagements of each clutch (out/robustness.md).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from fmpy import read_model_description  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dctsim import DEG, KMH, Sim  # noqa: E402
from scenarios import LAUNCH_UPSHIFT_CURRENTS, drive  # noqa: E402
import estimation_experiments as ee  # noqa: E402
import shift_metrics  # noqa: E402
import ssp  # noqa: E402
from closed_loop import (  # noqa: E402
    HEALTHY_FRICTION, LAUNCH_30, LEVELS, ab_rule, ab_scenario, ab_shifts, run_closed_loop,
    scaled_friction, scenario_from_file,
)

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"

OUT = Path(__file__).resolve().parent.parent / "out"


def write_csv(path: Path, res: dict) -> None:
    names = list(res)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*(res[n] for n in names)):
            w.writerow([repr(float(x)) for x in row])


def engine_runup() -> dict:
    names = ("eng_throttle", "eng_speed_rpm", "eng_p_man", "eng_torque_brake",
             "eng_torque_ind", "eng_torque_fricpump", "eng_mdot_air_th", "eng_mdot_air_cyl",
             "eng_lambda", "eng_m_fuel_film", "hyd_p_line", "hyd_T_pump", "eng_running")
    schedule = [(0.0, 1.5), (1.0, 6.0), (2.5, 1.5), (4.5, 12.0), (5.3, 1.5)]  # s, deg

    def throttle(sim):
        cmd = [deg for (ts, deg) in schedule if ts <= sim.t + 1e-12][-1]
        sim.set(eng_throttle_cmd=cmd * DEG)

    with Sim(start_values={"eng_spark_mode": 1, "eng_spark_reserve": 10.0}) as sim:
        return sim.run(8.0, record=names, control=throttle)


def coast_down() -> dict:
    names = ("veh_v", "veh_x", "veh_a", "veh_kappa", "veh_F_x", "veh_F_aero", "veh_F_roll",
             "dct_w_wheel", "dct_T_halfshaft", "E_aero", "E_roll", "E_mech_stored")
    v0 = 100 * KMH
    with Sim(start_values={"init_mode": 1, "init_gear": 0, "init_speed": v0}) as sim:
        return sim.run(60.0, record=names)


def coast_closed_form(t: np.ndarray, v0: float) -> np.ndarray:
    m_eff = 1500.0 + (2.4 + 2.6 + 0.15) / 0.31**2
    f0, c_a = 0.011 * 1500.0 * 9.81, 0.5 * 1.2 * 0.32 * 2.22
    k = math.sqrt(f0 / c_a)
    return k * np.tan(math.atan(v0 / k) - t * math.sqrt(f0 * c_a) / m_eff)


def plot_runup(res: dict, path: Path) -> None:
    t = res["time"]
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ax[0].plot(t, res["eng_throttle"] / DEG)
    ax[0].set_ylabel("throttle [deg]")
    ax[1].plot(t, res["eng_speed_rpm"])
    ax[1].set_ylabel("engine speed [rpm]")
    ax[2].plot(t, res["eng_p_man"] / 1e5)
    ax[2].set_ylabel("manifold pressure [bar]")
    ax[3].plot(t, res["eng_torque_brake"], label="brake T_e")
    ax[3].plot(t, res["eng_torque_ind"], label="indicated")
    ax[3].plot(t, res["eng_torque_fricpump"], label="friction + pumping")
    ax[3].set_ylabel("torque [N.m]")
    ax[3].legend()
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("DctPlant: engine run-up in neutral")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_coast(res: dict, path: Path) -> None:
    t = res["time"]
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(t, res["veh_v"] / KMH, label="DctPlant")
    ax[0].plot(t, coast_closed_form(t, 100 * KMH) / KMH, "--", label="closed form (§10 #9)")
    ax[0].set_ylabel("speed [km/h]")
    ax[0].legend()
    ax[1].plot(t, res["veh_F_aero"], label="aero")
    ax[1].plot(t, res["veh_F_roll"], label="rolling")
    ax[1].plot(t, -res["veh_F_x"], label="-tyre force")
    ax[1].set_ylabel("force [N]")
    ax[1].legend()
    ax[2].plot(t, res["E_mech_stored"] / 1e3, label="stored")
    ax[2].plot(t, (res["E_aero"] + res["E_roll"]) / 1e3, label="aero + rolling losses")
    ax[2].set_ylabel("energy [kJ]")
    ax[2].legend()
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("DctPlant: coast-down in neutral from 100 km/h")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


LAUNCH_NAMES = ("eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "veh_v", "eng_throttle",
                "hyd_p_c1", "hyd_p_c2", "hyd_p_line", "hyd_i_N215", "hyd_i_N216", "clu1_T", "clu1_T_visc", "clu1_T_cont", "clu2_T",
                "clu2_T_visc", "clu2_T_cont", "clu1_slip", "clu2_slip", "clu1_stuck",
                "clu2_stuck", "clu1_T_surf", "clu1_T_pack", "clu2_T_surf", "clu2_T_pack",
                "oil_T", "dct_T_halfshaft", "dct_gear_1", "dct_gear_2", "syn_phase_SF24",
                "E_clutch1", "E_clutch2")


def launch_and_upshift() -> dict:
    return drive(LAUNCH_UPSHIFT_CURRENTS, record=LAUNCH_NAMES, until=4.5)


def valve_bench() -> dict:
    """N215 at a prescribed 1000 rpm, p_L = 15 bar: 1 A fill pulse for 40 ms, 0.45 A hold,
    step to 0.75 A; then N217 from 0.35 A to 0.26 A and a 6 L/min consumer for 50 ms."""
    names = ("hyd_i_N215", "hyd_i_act_N215", "hyd_x_N215", "hyd_p_c1", "clu1_x_p",
             "hyd_p_line", "hyd_p_pilot", "hyd_x_reg", "hyd_Q_pump", "hyd_Q_dump")
    w = 1000 * math.pi / 30
    sv = {"profile": 1, "mech_prescribe_speeds": True, "tst_w_e": w, "tst_w_1": w,
          "tst_w_2": w, "hyd_i_N217": 0.35}
    schedule = [(0.0, {}), (0.1, {"hyd_i_N215": 1.0}), (0.14, {"hyd_i_N215": 0.45}),
                (0.5, {"hyd_i_N215": 0.75}), (0.8, {"hyd_i_N217": 0.26}),
                (1.1, {"tst_Q_line": 1e-4}), (1.15, {"tst_Q_line": 0.0})]

    def control(sim):
        for ts, values in schedule:
            if abs(sim.t - ts) < 1e-9:
                sim.set(**values)

    with Sim(start_values=sv) as sim:
        return sim.run(1.5, record=names, control=control)


def plot_valves(res: dict, path: Path) -> None:
    t = res["time"]
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    ax[0].plot(t, res["hyd_i_N215"], label="N215 command")
    ax[0].plot(t, res["hyd_i_act_N215"], label="N215 current")
    ax[0].set_ylabel("current [A]")
    ax[0].legend()
    ax[1].plot(t, res["hyd_p_c1"] / 1e5, label="K1 pressure")
    ax[1].plot(t, res["hyd_p_line"] / 1e5, label="line pressure")
    ax[1].plot(t, res["hyd_p_pilot"] / 1e5, label="N217 pilot")
    ax[1].set_ylabel("pressure [bar]")
    ax[1].legend()
    ax[2].plot(t, res["hyd_x_N215"] * 1e3, label="N215 spool")
    ax[2].plot(t, res["hyd_x_reg"] * 1e3, label="regulator spool")
    ax[2].plot(t, res["clu1_x_p"] * 1e3, label="K1 piston")
    ax[2].set_ylabel("position [mm]")
    ax[2].legend()
    ax[3].plot(t, res["hyd_Q_pump"] * 6e4, label="pump")
    ax[3].plot(t, res["hyd_Q_dump"] * 6e4, label="regulator dump")
    ax[3].set_ylabel("flow [L/min]")
    ax[3].legend()
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("DctPlant hydraulics: N215 fill and step, N217 pilot step, consumer pulse")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_launch(res: dict, path: Path) -> None:
    t = res["time"]
    rpm = 30 / math.pi
    fig, ax = plt.subplots(5, 1, figsize=(9, 14), sharex=True)
    ax[0].plot(t, res["eng_speed"] * rpm, label="engine")
    ax[0].plot(t, res["dct_w_in1"] * rpm, label="input shaft 1")
    ax[0].plot(t, res["dct_w_in2"] * rpm, label="input shaft 2")
    ax[0].set_ylabel("speed [rpm]")
    ax[0].legend()
    ax[1].plot(t, res["hyd_p_c1"] / 1e5, label="K1")
    ax[1].plot(t, res["hyd_p_c2"] / 1e5, label="K2")
    ax[1].plot(t, res["hyd_p_line"] / 1e5, ":", label="line")
    ax[1].set_ylabel("pressure [bar]")
    ax[1].legend()
    for c, style in ((1, "-"), (2, "--")):
        ax[2].plot(t, res[f"clu{c}_T"], style, label=f"K{c} total")
        ax[2].plot(t, res[f"clu{c}_T_cont"], style, label=f"K{c} contact")
        ax[2].plot(t, res[f"clu{c}_T_visc"], style, label=f"K{c} viscous")
    ax[2].set_ylabel("clutch torque [N.m]")
    ax[2].legend(ncol=2, fontsize="small")
    ax[3].plot(t, res["clu1_slip"], label="K1 slip")
    ax[3].plot(t, res["clu2_slip"], label="K2 slip")
    ax[3].set_ylabel("slip [rad/s]")
    ax[3].legend()
    for c in (1, 2):
        ax[4].plot(t, res[f"clu{c}_T_surf"] - 273.15, label=f"K{c} surface")
        ax[4].plot(t, res[f"clu{c}_T_pack"] - 273.15, label=f"K{c} pack")
    ax[4].plot(t, res["oil_T"] - 273.15, label="sump oil")
    ax[4].set_ylabel("temperature [degC]")
    ax[4].legend(ncol=2, fontsize="small")
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("DctPlant: launch in 1st and 1-2 upshift from scripted valve currents")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def closed_loop_drive(name: str, level: int = 1) -> tuple[dict, list, list]:
    """Runs scenarios/<name>.csv in closed loop on a hydraulic level (closed_loop.LEVELS), both
    FMUs otherwise at their defaults; returns (log, shifts, faults)."""
    log = run_closed_loop(scenario={**scenario_from_file(SCENARIOS / f"{name}.csv"),
                                    "plant_start": LEVELS[level]},
                          record=tuple(shift_metrics.LOG_COLUMNS))
    if log["_error"] is not None:
        raise RuntimeError(f"{name}: {log['_error']}")
    arrays = {k: v for k, v in log.items() if not k.startswith("_")}
    shifts, faults = shift_metrics.analyze(arrays)
    return arrays, shifts, faults


def provenance() -> dict:
    """The git commit of the tree the FMUs were packed from and both FMUs' GUIDs (§6.5)."""
    root = Path(__file__).resolve().parent.parent
    git = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                         text=True, check=False).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "src",
                            "modelDescription", "build.rs", "Cargo.toml"], capture_output=True,
                           text=True, check=False).stdout.strip() != ""
    guids = {p.stem: read_model_description(str(p)).guid
             for p in (root / "dist" / "DctPlant.fmu", root / "dist" / "DctController.fmu")}
    return {"git_commit": git, "source_modified": dirty, "fmu_guid": guids}


def write_summary(name: str, shifts: list, faults: list, extra: dict) -> Path:
    """§6.5: a JSON summary per experiment: per shift the §6.1 metrics, its type and the
    pass/fail per threshold of its type's §6.4 band (shift_metrics.band_of), the faults, the
    provenance and the experiment's own figures."""
    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    rows = []
    for s in shifts:
        row = {k: clean(v) for k, v in s.as_dict().items()}
        row["type"] = shift_metrics.shift_type(s)
        row["band_pass"] = shift_metrics.band_check(s)
        rows.append(row)
    doc = {"experiment": name, **provenance(), "shifts": rows,
           "faults": [dataclasses.asdict(f) for f in faults],
           **extra}
    path = OUT / f"{name}.json"
    path.write_text(json.dumps(doc, indent=1, default=float) + "\n")
    return path


def band_table(shifts: list) -> str:
    """Markdown: per shift its §6.4 type and the thresholds of its band it misses."""
    rows = ["| shift | type | in band | out of band |", "|---|---|---|---|"]
    for s in shifts:
        res = shift_metrics.band_check(s)
        bad = ", ".join(f"{k} {getattr(s, k):.3g}" if isinstance(getattr(s, k, None), float)
                        else k for k, ok in res.items() if not ok)
        rows.append(f"| {s.gear_from}-{s.gear_to} | {shift_metrics.shift_type(s)} | "
                    f"{'yes' if not bad else 'no'} | {bad} |")
    return "\n".join(rows)


def learned_fill(log: dict) -> str:
    """The learned kiss points, fill pulses and valve gains at the end of a drive (§4.11)."""
    def last(n):
        return float(log[n][-1]) if n in log else math.nan
    return ", ".join(
        f"K{k}: P_kp {last(f'ctl_P_kp_hat_K{k}') / 1e5:.3f} bar, pulse "
        f"{1e3 * last(f'ctl_t_pulse_K{k}'):.0f} ms, valve gain {last(f'ctl_valve_gain_K{k}'):.3f}"
        f" ({last(f'ctl_fill_learned_K{k}'):.0f} fills learned, "
        f"{last(f'ctl_fill_rejected_K{k}'):.0f} rejected)" for k in (1, 2))


def reference_drives() -> list[str]:
    lines = []
    for name, level in (("reference_drive", 1), ("hill_start", 1), ("reference_drive", 0),
                        ("hill_start", 0)):
        log, shifts, faults = closed_loop_drive(name, level)
        level_name = "physical hydraulics (the plant's default)" if level else \
            "reduced hydraulics"
        name = name if level else f"{name}_reduced"
        write_csv(OUT / f"{name}.csv", log)
        shift_metrics.plot_drive(log, shifts, OUT / f"{name}.png",
                                 title=f"DctController + DctPlant: {name.replace('_', ' ')}")
        table = shift_metrics.report(shifts)
        fault_lines = [f"- {f.kind} from {f.t_begin:.3f} s to {f.t_end:.3f} s: {f.detail}"
                       for f in faults] or ["- none"]
        ctl_fault = int(np.max(log["ctl_fault"])) if "ctl_fault" in log else 0
        commands = int(np.max(log["ctl_shift_id"]) - np.min(log["ctl_shift_id"]))
        (OUT / f"{name}_shifts.md").write_text(
            f"# {name}: per-shift metrics (estimation-and-control.md §6.1), {level_name}, "
            f"default parameters\n\n{table}\n\n## §6.4 band of each shift's type\n\n"
            f"{band_table(shifts)}\n\n{len(shifts)} gear changes for {commands} shift "
            f"commands.\n\nLearned at the end (§4.11): {learned_fill(log)}\n\n"
            f"Faults detected in the log:\n" + "\n".join(fault_lines)
            + f"\n\nController fault bits (ctl_fault, latched): {ctl_fault}\n")
        x = log["veh_x"]
        rollback = max(0.0, float(x[0] - np.min(x)))
        write_summary(name, shifts, faults, {
            "ctl_fault": ctl_fault, "rollback_m": rollback,
            "v_max_kmh": float(np.max(log["veh_v"]) / KMH),
            "eng_speed_min_rpm": float(np.min(log["eng_speed"]) * 30 / math.pi)})
        in_band = sum(all(shift_metrics.band_check(s).values()) for s in shifts)
        lines.append(f"{name} ({level_name}): {len(shifts)} shifts ({in_band} in their §6.4 "
                     f"band) for {commands} commands, {len(faults)} faults detected, ctl_fault "
                     f"{ctl_fault}, top speed {np.max(log['veh_v']) / KMH:.1f} km/h, "
                     f"roll-back {100 * rollback:.1f} cm")
        lines.append(table)
    return lines


def friction_report() -> list[str]:
    """Online estimate vs the plant's true μ after a nominal launch; adaptive vs
    non-adaptive at 0.8 x friction."""
    rec = (*ee.RECORD, "clu1_slip", "clu2_slip")
    base = run_closed_loop(scenario={**LAUNCH_30, "duration": 9.0}, record=rec)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    lines = []
    for c in (1, 2):
        slip, mu = base[f"clu{c}_slip"], base[f"clu{c}_mu_a"]
        loaded = (np.abs(slip) > 0.5) & (np.abs(base[f"clu{c}_T"]) > 30.0)
        w = np.linspace(0.0, max(1.0, np.abs(slip[loaded]).max()), 100)
        theta = tuple(base[f"est_{k}_K{c}"][-1] for k in ("mu_s", "mu_k", "mu_v"))
        # the Stribeck curve without the temperature factor, with the shape (ω_st, δ) of the
        # nominal set that the online estimator holds
        h = HEALTHY_FRICTION
        est = ee.mu_curve(theta[0], theta[1], h["w_st"], h["delta"], theta[2], w)
        nom = ee.mu_curve(h["mu_s"], h["mu_k"], h["w_st"], h["delta"], h["c_v"], w)
        ax[c - 1].plot(np.abs(slip[loaded]), mu[loaded], ".", ms=2, label="plant clu_mu_a (true)")
        ax[c - 1].plot(w, est, label="online estimate (end of run)")
        ax[c - 1].plot(w, nom, "--", label="nominal set (feedforward before)")
        ax[c - 1].set_title(f"K{c}")
        ax[c - 1].set_xlabel("slip [rad/s]")
        ax[c - 1].set_ylabel("friction coefficient")
        ax[c - 1].legend(fontsize="small")
        e, _, _ = ee.final_estimate_error(base, c)
        lines.append(f"K{c}: online estimate valid {bool(base[f'est_valid_K{c}'][-1])}, "
                     f"RMS error against the true friction at the surface temperature "
                     f"{100 * e:.2f} %")
    fig.suptitle("Online wet-clutch friction estimate after a launch and two upshifts")
    fig.tight_layout()
    fig.savefig(OUT / "friction_estimate.png", dpi=110)
    plt.close(fig)
    # A/B rule (§6.4) on the warm-up protocol of closed_loop.ab_scenario, one implementation
    # (closed_loop.ab_rule) shared with tests_py/test_adaptation.py
    arms, logs = {}, {}
    for key, scale, adapt in (("nominal", 1.0, True), ((0.8, True), 0.8, True),
                              ((0.8, False), 0.8, False), ((1.2, True), 1.2, True),
                              ((1.2, False), 1.2, False)):
        log = run_closed_loop(scenario={**ab_scenario(3), "plant_start": scaled_friction(scale),
                                        "controller_start": {"ctl_adapt_enable": adapt}})
        logs[key], arms[key] = log, ab_shifts(log)
    names = {"e_rms": "e_rms", "j_peak": "j_peak", "dt_shift": "Δt_shift to nominal",
             "slip_rate_lock": "lock-up slip rate", "flare_rpm": "F", "D_excess": "D_excess"}
    rows = ["| μ scale | shift | arm | t_shift [s] | e_rms [rad/s] | j_peak [m/s³] | "
            "slip rate [rad/s²] | F [rpm] | D_excess | E [J] | fault |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    verdicts = ["| μ scale | shift | improved ≥ 20 % | worsened > 5 % | E change | "
                "Δt_shift to nominal / t_nom | A/B rule |", "|---|---|---|---|---|---|---|"]
    for scale in (0.8, 1.2):
        for sh in ("1-2", "2-3"):
            for arm, key in (("nominal", "nominal"), ("adaptive", (scale, True)),
                             ("non-adaptive", (scale, False))):
                m = arms[key][sh]
                rows.append(f"| {scale if arm != 'nominal' else 1.0} | {sh} | {arm} | "
                            f"{m['t_shift']:.3f} | {m['e_rms']:.2f} | {m['j_peak']:.1f} | "
                            f"{m['slip_rate_lock']:.0f} | {m['flare_rpm']:.1f} | "
                            f"{m['D_excess']:.3f} | {m['E']:.0f} | {int(m['ctl_fault'])} |")
            r = ab_rule(arms[(scale, True)][sh], arms[(scale, False)][sh], arms["nominal"][sh])
            def changes(keys, r=r):
                return ", ".join(f"{names[k]} {100 * r['rel'][k]:+.0f} %" for k in keys)
            verdict = "pass" if r["pass"] else "FAIL"
            verdicts.append(
                f"| {scale} | {sh} | {changes(r['improved']) or '—'} | "
                f"{changes(r['worsened']) or '—'} | {100 * r['E_rel']:+.1f} % | "
                f"{100 * r['t_shift_rel']:.1f} % | {verdict} |")
    fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for key, name in (("nominal", "nominal friction, adaptive"),
                      ((0.8, False), "0.8 x friction, non-adaptive"),
                      ((0.8, True), "0.8 x friction, adaptive")):
        log = logs[key]
        k = log["time"] >= arms["nominal"]["1-2"]["t_cmd"] - 2.0
        ax[0].plot(log["time"][k], log["eng_speed"][k] * 30 / math.pi, label=name)
        ax[1].plot(log["time"][k], log["veh_a"][k], label=name)
    ax[0].set_ylabel("engine speed [rpm]")
    ax[1].set_ylabel("vehicle accel. [m/s²]")
    ax[1].set_xlabel("time [s]")
    ax[0].legend(fontsize="small")
    fig.suptitle("Adaptive against non-adaptive feedforward (measured launch after 3 warm-up "
                 "cycles)")
    fig.tight_layout()
    fig.savefig(OUT / "adaptation_ab.png", dpi=110)
    plt.close(fig)
    table = "\n".join(rows) + "\n\n" + "\n".join(verdicts)
    (OUT / "adaptation_ab.md").write_text(
        "# Adaptive vs non-adaptive upshifts (estimation-and-control §6.3 E5–E7, E10; §6.4 "
        "A/B rule)\n\nProtocol (closed_loop.ab_scenario): three warm-up cycles (launch at "
        "30 % pedal, 1-2, 2-3, brake to a stop), then the measured launch with its 1-2 and "
        "2-3; both arms and the nominal reference run the same scenario from the same initial "
        "state and differ only in ctl_adapt_enable or the plant friction (μ_s, μ_k, c_v "
        "scaled together). Rule: closed_loop.ab_rule (relative changes against the "
        "non-adaptive arm, floors in closed_loop.AB_METRICS; D_excess by its distance from "
        "the ideal 0, since below 0 the hand-over is incomplete).\n\n" + table + "\n")
    return lines + [table]


CLI = Path(__file__).resolve().parent.parent / "target" / "release" / "dct-estimate"


def offline_report() -> list[str]:
    """The offline estimator (`dct-estimate`) on the E3 log (tools/scenarios.py launch + 1-2 +
    2-3, healthy plant), clean, with the E4 sensor noise (seed 1) and with the E14 model
    errors put into the estimator's nominal model; the §3.10 measures against the plant's
    truth (estimation_experiments.offline_metrics), out/offline_estimate.md and
    out/offline_estimate.png."""
    import tempfile

    import estimation_logs

    log = estimation_logs.simulate()
    noisy = estimation_logs.add_noise(log, seed=1, speed_sigma=0.5, speed_quant=math.pi / 30.0,
                                      pressure_sigma=0.05e5)
    cases = [("E3 clean", "clean", []), ("E4 sensor noise (seed 1)", "noisy", []),
             ("E14 J_e x 0.9", "clean", ["--j-e-scale", "0.9"]),
             ("E14 J_e x 1.1", "clean", ["--j-e-scale", "1.1"]),
             ("E14 J_e x 0.9, nominal J_e held (--nominal-j-e)", "clean",
              ["--j-e-scale", "0.9", "--nominal-j-e"]),
             ("E14 T_e x 0.95", "clean", ["--t-e-scale", "0.95"]),
             ("E14 T_e x 1.05", "clean", ["--t-e-scale", "1.05"]),
             ("E14 road load x 0.8", "clean", ["--road-load-scale", "0.8"]),
             ("E14 road load x 1.2", "clean", ["--road-load-scale", "1.2"])]
    rows, fits = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        csvs = {"clean": Path(tmp) / "e3.csv", "noisy": Path(tmp) / "e4.csv"}
        estimation_logs.write_csv(log, csvs["clean"])
        estimation_logs.write_csv(noisy, csvs["noisy"])
        for name, which, extra in cases:
            out = Path(tmp) / "res.json"
            r = subprocess.run([str(CLI), str(csvs[which]), "--clutch", "1", "--json", str(out),
                                *extra], capture_output=True, text=True)
            if r.returncode != 0:
                rows.append(f"| {name} | refused: {r.stderr.strip()} | | | | | | |")
                continue
            res = json.loads(out.read_text())
            m = ee.offline_metrics(res, log, HEALTHY_FRICTION)
            fits[name] = res
            inertia = res["engine_inertia"]
            j_e = f"{inertia['j_e']:.4f}" + (" (estimated)" if inertia["estimated"] else "")
            rows.append(f"| {name} | {100 * m['e_curve']:.2f} | {100 * m['mu_k']:+.2f} | "
                        f"{100 * m['mu_s']:+.2f} | {100 * m['w_st']:+.1f} | {100 * m['b_v']:+.1f} | "
                        f"{100 * m['nrmse']:.2f} | {j_e} |")
    table = "\n".join([
        "| case | e_μ [%] | μ_k [%] | μ_s [%] | ω_st [%] | b_v [%] | torque NRMSE [%] | J_e [kg·m²] |",
        "|---|---|---|---|---|---|---|---|", *rows])
    (OUT / "offline_estimate.md").write_text(
        "# Offline friction estimate (dct-estimate, K1) against the plant's truth\n\n"
        "Log: the launch + 1-2 + 2-3 of tools/scenarios.py on the healthy plant. Errors are "
        "relative to the plant's Stribeck set at the windows' mean surface temperature "
        "(estimation-and-control §3.10); §6.4 clean tolerances e_μ 2 %, μ_k 2 %, μ_s 5 %, "
        "ω_st 30 %, b_v 20 % (noisy: doubled; E14: e_μ within 2 x clean). A T_e gain error "
        "of ε is an ε error on μ by (2.4): the E14 T_e rows show the physical 1:1 "
        "degradation.\n\n" + table + "\n")
    fig, ax = plt.subplots(figsize=(8, 5))
    clean = fits.get("E3 clean")
    if clean is not None:
        cloud = np.array(clean["mu_samples"])
        ax.plot(cloud[:, 1], cloud[:, 2], ".", ms=2, color="0.7", label="μ samples (clean log)")
        idx = np.searchsorted(log["time"], cloud[:, 0] - 1e-9)
        t_surf = float(np.mean(log["clu1_T_surf"][idx]))
        lo, hi = clean["quality"]["slip_range"]
        sg = np.geomspace(lo, hi, 200)
        ax.plot(sg, ee.mu_set(HEALTHY_FRICTION, sg, t_surf), "k", lw=2,
                label="plant's true set at the mean surface temperature")
    for name, res in fits.items():
        if name.startswith("E14 road"):
            continue
        curve = np.array(res["mu_vs_slip"])
        ax.plot(curve[:, 0], curve[:, 1], "--" if "nominal" in name else "-", lw=1, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("slip [rad/s]")
    ax.set_ylabel("friction coefficient")
    ax.set_title("Offline estimate (dct-estimate, K1): fitted μ(slip) against the truth")
    ax.legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(OUT / "offline_estimate.png", dpi=110)
    plt.close(fig)
    return ["offline estimate (out/offline_estimate.md):", table]


def e9_report() -> list[str]:
    """E9: published μ_s, μ_k, μ_v per clutch after each of its window ends (shift number)
    with the plant's true values, and e_μ (tools/estimation_experiments.py)."""
    log, t_step = ee.e9_run()
    if log["_error"] is not None:
        return [f"E9: simulation failed: {log['_error']}"]
    tables = {c: ee.window_table(log, c, t_step) for c in (1, 2)}
    fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex="col")
    md = ["# E9: online friction estimate per shift (estimation-and-control §6.3, §6.4)", "",
          f"Plant friction (both clutches, mu_s, mu_k, c_v) x 0.8 at t = {t_step:.2f} s (after "
          "cycle 3). Published set (§4.6) just after each window end of the clutch; true values "
          "at the plant's surface temperature. Acceptance: within 3 shifts after the step "
          "e_mu <= 5 % and mu_k +-5 %; before the step the clean tolerances x 1.5 "
          "(e_mu <= 3 %, mu_k +-3 %, mu_s +-7.5 %, mu_v +-3e-5 s/rad).", ""]
    lines = []
    for c in (1, 2):
        rows = tables[c]
        n = [r["n"] for r in rows]
        src = "launch + 2->1 coast downshifts" if c == 1 else "1->2 upshifts"
        for a, (q, lab) in enumerate((("mu_s", "μ_s"), ("mu_k", "μ_k"), ("mu_v", "μ_v [s/rad]"))):
            ax[a, c - 1].plot(n, [r[q] for r in rows], "o-", label="published estimate")
            ax[a, c - 1].plot(n, [r[f"{q}_true"] for r in rows], "k--", label="plant (true)")
            ax[a, c - 1].set_ylabel(lab)
        ax[3, c - 1].plot(n, [100 * r["e_mu"] for r in rows], "o-", label="e_μ")
        ax[3, c - 1].plot(n, [100 * abs(r["e_mu_k"]) for r in rows], "s-", label="|e_μk|")
        ax[3, c - 1].axhline(5.0, color="r", lw=0.8)
        ax[3, c - 1].set_ylabel("error [%]")
        ax[3, c - 1].set_xlabel(f"K{c} window (shift) number")
        ax[0, c - 1].set_title(f"K{c} ({src})")
        n_step = next((r["n"] for r in rows if r["after_step"]), None)
        for a in range(4 if n_step is not None else 0):
            ax[a, c - 1].axvline(n_step - 0.5, color="grey", lw=0.8)
        ax[0, c - 1].legend(fontsize="small")
        ax[3, c - 1].legend(fontsize="small")
        md += [f"## K{c} ({src})", "",
               "| window | t [s] | after step | valid | mu_s | mu_s true | mu_k | mu_k true | "
               "mu_v [s/rad] | mu_v true | e_mu [%] | e_mu_k [%] |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            md.append(f"| {r['n']} | {r['t']:.2f} | {r['after_step']} | {r['valid']} | "
                      f"{r['mu_s']:.4f} | {r['mu_s_true']:.4f} | {r['mu_k']:.4f} | "
                      f"{r['mu_k_true']:.4f} | {r['mu_v']:.2e} | {r['mu_v_true']:.2e} | "
                      f"{100 * r['e_mu']:.2f} | {100 * r['e_mu_k']:.2f} |")
        md.append("")
        after = [r for r in rows if r["after_step"]]
        if len(after) >= 3:
            lines.append(f"E9 K{c}: 3rd window after the step e_mu {100 * after[2]['e_mu']:.2f} "
                         f"%, mu_k {100 * after[2]['e_mu_k']:+.2f} %")
        else:
            lines.append(f"E9 K{c}: NOT MET, {len(rows)} windows in all, {len(after)} after the "
                         "step (fewer than 3; tests_py/test_estimation_experiments.py says why)")
            md += [f"**K{c}: {len(after)} windows after the step, the acceptance cannot be "
                   "judged (not met).**", ""]
    md.append(f"Published values outside the physical bounds: {ee.published_out_of_bounds(log)} "
              "samples.")
    fig.suptitle("E9: published friction estimate per shift, plant μ × 0.8 after cycle 3")
    fig.tight_layout()
    fig.savefig(OUT / "e9_estimator_traces.png", dpi=110)
    plt.close(fig)
    (OUT / "e9_estimator_traces.md").write_text("\n".join(md) + "\n")
    return lines


def sweep_report() -> list[str]:
    """Item 10: the 65-case grid on a LocalCluster (one worker a core), its rows in
    out/sweep.parquet and heat maps of j_peak, t_shift and E over pedal x speed per shift."""
    import shutil

    from dct_tools.design import load_design
    from dct_tools.plot import plot_sweep
    from dct_tools.sweep import run_sweep

    work = OUT / "sweep"
    shutil.rmtree(work, ignore_errors=True)
    res = run_sweep(load_design(SCENARIOS / "upshift_grid.toml"), work, progress=False)
    shutil.copy(work / "sweep.parquet", OUT / "sweep.parquet")
    pngs = plot_sweep(OUT / "sweep.parquet", x="pedal", y="v_kmh", prefix=OUT / "sweep_")
    import pyarrow.parquet as pq
    rows = pq.read_table(OUT / "sweep.parquet").to_pylist()
    lines = [f"sweep (scenarios/upshift_grid.toml): {res['cases']} cases in "
             f"{res['wall_s']:.1f} s on a LocalCluster, {res['failed']} failed, "
             f"{len(rows)} rows -> {OUT / 'sweep.parquet'}, "
             + ", ".join(str(p) for p in pngs)]
    for g0, g1 in ((1, 2), (2, 3)):
        sel = [r for r in rows if (r["from"], r["to"]) == (g0, g1) and r["error"] is None]
        if not sel:
            lines.append(f"  {g0}-{g1}: no shifts")
            continue
        desc = []
        for m, unit in (("j_peak", "m/s3"), ("t_shift", "s"), ("E", "J")):
            v = np.array([r[m] for r in sel if r[m] is not None], float)
            v = v[np.isfinite(v)]
            if v.size:
                desc.append(f"{m} {v.min():.3g} ... {v.max():.3g} {unit} (median "
                            f"{np.median(v):.3g})")
        faulty = sum(1 for r in sel if r["n_log_faults"])
        lines.append(f"  {g0}-{g1}: {len(sel)} shifts, " + ", ".join(desc)
                     + f"; {faulty} cases with faults in the log")
    return lines


def sensor_fault_report() -> list[str]:
    """Item 11: the sensor-fault campaign, its table in out/sensor_faults.md."""
    import sensor_faults

    rows, info = sensor_faults.run_campaign(workers=2)
    (OUT / "sensor_faults.md").write_text(sensor_faults.report(rows, info))
    s = sensor_faults.summary(rows)
    return [f"sensor faults: {s['cases']} cases in {info['wall_s']} s, {s['detectable']} "
            f"detectable, {s['detected_in_time']} detected within 100 ms (median "
            f"{s['det_ms_median']} ms, max {s['det_ms_max']} ms), safe gear held "
            f"{s['safe_gear_held']}, not held {s['safe_gear_not']}, tie-ups {s['tieups']}, "
            f"max {s['max_eng_rpm']:.0f} rpm, max clutch surface {s['max_T_surf_C']:.1f} degC, "
            f"{s['fails']} failed -> {OUT / 'sensor_faults.md'}"]


def robustness_report() -> list[str]:
    """The robustness table (tools/robustness.py) into out/robustness.md."""
    import robustness
    results = robustness.run_all()
    (OUT / "robustness.md").write_text(robustness.report(results))
    lines = ["robustness (out/robustness.md): the last cycle's shifts by type, after four "
             "engagements of each clutch:"]
    for r in results:
        bad = sorted({f"{x['shift']} {b}" for x in r["shifts"] for b in x["bad"]})
        state = (f"run failed: {r['error']}" if r["error"] else
                 "every shift in band" if not bad else "out of band: " + ", ".join(bad))
        lines.append(f"  {robustness.LEVEL_NAMES[r['level']]:8s} {r['name']:15s} "
                     f"{r['n_shifts']} gear changes for {r['commands']} commands, {state}")
    return lines


def main() -> int:
    OUT.mkdir(exist_ok=True)
    runup = engine_runup()
    write_csv(OUT / "engine_runup.csv", runup)
    plot_runup(runup, OUT / "engine_runup.png")
    coast = coast_down()
    write_csv(OUT / "coast_down.csv", coast)
    plot_coast(coast, OUT / "coast_down.png")
    launch = launch_and_upshift()
    write_csv(OUT / "launch_upshift.csv", launch)
    plot_launch(launch, OUT / "launch_upshift.png")
    valves = valve_bench()
    write_csv(OUT / "valve_bench.csv", valves)
    plot_valves(valves, OUT / "valve_bench.png")
    v_ref = coast_closed_form(coast["time"], 100 * KMH)
    err = np.abs(coast["veh_v"] - v_ref).max() / (100 * KMH)
    print(f"engine run-up: peak {runup['eng_speed_rpm'].max():.0f} rpm, "
          f"idle {runup['eng_speed_rpm'][-1]:.0f} rpm")
    print(f"coast-down: v(60 s) = {coast['veh_v'][-1] / KMH:.2f} km/h, "
          f"max deviation from closed form {100 * err:.3f} percent of v0")
    k = len(launch["time"]) - 1
    print(f"launch and 1-2 upshift: {launch['veh_v'][k] / KMH:.1f} km/h at "
          f"{launch['time'][k]:.1f} s in gear {int(launch['dct_gear_2'][k])}, clutch energy "
          f"K1 {launch['E_clutch1'][k] / 1e3:.1f} kJ, K2 {launch['E_clutch2'][k] / 1e3:.1f} kJ, "
          f"peak half-shaft torque {launch['dct_T_halfshaft'].max():.0f} N.m")
    p_hold = valves["hyd_p_c1"][(valves["time"] > 0.45) & (valves["time"] < 0.5)].mean()
    print(f"valve bench: K1 holds {p_hold / 1e5:.2f} bar at 0.45 A, line "
          f"{valves['hyd_p_line'][-1] / 1e5:.2f} bar at a 4 bar pilot")
    for line in reference_drives():
        print(line)
    for line in friction_report():
        print(line)
    for line in e9_report():
        print(line)
    for line in offline_report():
        print(line)
    for line in sweep_report():
        print(line)
    for line in sensor_fault_report():
        print(line)
    for line in robustness_report():
        print(line)
    print(f"SSP written: {ssp.write_ssp()}")
    print(f"results written to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
