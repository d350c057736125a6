"""Closed-loop co-simulation of DctController and DctPlant (fmpy, hand-written master).

Same-name wiring (interface.md): every controller input except the drv_* ones is read from
the plant output of the same name, every controller output that is a plant input drives it.
The master also sets the plant's veh_brake_torque_cmd from drv_brake (and veh_grade from the
scenario). Jacobi coupling at a fixed step (1 ms): at each communication point both FMUs'
outputs are read, exchanged, then both step; the controller has no direct feedthrough
(a documented one-step delay), so the loop is well posed.

    from closed_loop import run_closed_loop
    log = run_closed_loop("dist/DctPlant.fmu", "dist/DctController.fmu", {
        "duration": 8.0,
        "drv_pedal": [(0, 0), (1.0, 0), (1.001, 0.3)],   # (t, value), linear in between
        "drv_brake": [(0, 1), (0.9, 1), (1.0, 0)],
        "drv_selector": [(0, 1)],                         # held (piecewise constant)
    })
    log["time"], log["veh_v"], log["ctl_phase"], ...

Scenario keys: "duration"; time series for any controller drv_* input and "veh_grade";
"plant_start" / "controller_start" start values; "brake_torque_max" [N·m] for drv_brake = 1;
"sensor_bias": {sensor: (t_from, bias)} adds a bias to what the controller reads and
"sensor_hold": {sensor: (t_from, value)} holds it at a value (E13);
"set_at": [(t, "plant" | "controller", name, value), ...] sets a tunable parameter at the
first communication point at or after t (§5.4 friction steps, E13 test hooks);
"restore_at": [t, ...] at the first communication point at or after each t serializes both
FMUs' states (fmi2SerializeFMUstate), frees the instances and continues in fresh ones
restored from those bytes (fmi2DeSerializeFMUstate + fmi2SetFMUstate).
Both FMUs start with their defaults (the plant's physical hydraulics, hyd_level = syn_level
= 1, and the controller's one calibration, which learns each clutch's kiss point, fill pulse
and valve gain, estimation-and-control §4.11) unless "plant_start" / "controller_start"
override them; LEVELS names the plant start values of both hydraulic levels.
Returns {name: numpy array} for "time", every wired signal, every ctl_*/est_* output and
the plant ground truth listed in PLANT_TRUTH.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
import shift_metrics as sm
from scenario_file import BRAKE_TORQUE_MAX, load_scenario
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
    fmi2Warning,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ROOT = Path(__file__).resolve().parent.parent
PLANT_FMU = ROOT / "dist" / "DctPlant.fmu"
CONTROLLER_FMU = ROOT / "dist" / "DctController.fmu"

def scenario_from_file(path) -> dict:
    """A scenario file (tools/scenario_file.py: time, drv_*, veh_grade) as the scenario dict
    of run_closed_loop (duration = the file's last time)."""
    sf = load_scenario(path)
    out = {"duration": float(sf.duration)}
    for name, values in sf.columns.items():
        out[name] = [(float(t), float(v)) for t, v in zip(sf.time, values)]
    return out


# plant start values of the two hydraulic levels (plant-model §9.3): the physical valves,
# chambers and spools (the plant's default) and the reduced static characteristics with lags
LEVELS = {1: {"hyd_level": 1, "syn_level": 1}, 0: {"hyd_level": 0, "syn_level": 0}}
LEVEL_NAMES = {1: "physical", 0: "reduced"}

PLANT_TRUTH = (
    "veh_v", "veh_a", "veh_x", "dct_gear_1", "dct_gear_2", "clu1_stuck", "clu2_stuck",
    "clu1_T", "clu2_T", "clu1_slip", "clu2_slip", "dct_T_halfshaft", "eng_running",
    "dct_tieup_fault", "eng_torque_brake", "syn_clash", "clu1_P", "clu2_P",
)
HELD = ("drv_selector", "drv_tip", "drv_shift_force")


def series_value(points, t, held=False):
    """Value at t of a list of (t_k, v_k): piecewise linear, or held if `held`."""
    if t <= points[0][0]:
        return points[0][1]
    for (t0, v0), (t1, v1) in zip(points, points[1:]):
        if t < t1:
            if held or t1 <= t0:
                return v0
            a = (t - t0) / (t1 - t0)
            return v0 * (1.0 - a) + v1 * a
    return points[-1][1]


class _Fmu:
    def __init__(self, path, name, start_values):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log = []
        self._set_plans = {}
        self._raw_calls = {}
        self._logger = fmi2CallbackLoggerTYPE(self._log_message)
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = self._logger
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.failed = False
        self.fmu.instantiate(callbacks=self._cb)
        self.fmu.setupExperiment(startTime=0.0)
        self.set(start_values or {})
        self.fmu.enterInitializationMode()

    def _log_message(self, env, instance, status, category, message):
        self.log.append((status, (category or b"").decode(), (message or b"").decode()))

    def names(self, causality):
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    # The per-step exchange calls the FMI functions through fmpy's ctypes function objects
    # with value-reference and value arrays built once per list of names (fmpy's getReal /
    # setReal build both arrays and go through its call wrapper at every call, most of the
    # master's cost per step). The FMUs see the same calls with the same values in the same
    # order (reals, integers, booleans), and a status above fmi2Warning raises fmpy's
    # FMICallException as before.
    _TYPES = (("Real", "fmi2SetReal", "fmi2GetReal", fmi2Real),
              ("Integer", "fmi2SetInteger", "fmi2GetInteger", fmi2Integer),
              ("Boolean", "fmi2SetBoolean", "fmi2GetBoolean", fmi2Boolean))
    _CAST = {"Real": float, "Integer": int, "Boolean": bool}

    def _raw(self, fname):
        """The FMI function `fname` of the current instance without fmpy's call wrapper,
        checking the status like it (fmpy's own method where the wrapper is unknown or an
        FMI call logger is set)."""
        call = self._raw_calls.get(fname)
        if call is None:
            call = self._raw_calls[fname] = self._make_raw(fname)
        return call

    def _make_raw(self, fname):
        fmu = self.fmu
        functions = getattr(fmu, "_functions", None)
        f = functions.get(fname) if isinstance(functions, dict) else None
        if f is None or getattr(fmu, "fmiCallLogger", None) is not None:
            wrapped = getattr(fmu, fname)
            return lambda *args: wrapped(fmu.component, *args)

        def call(*args):
            res = f(fmu.component, *args)
            if res > fmi2Warning:
                raise FMICallException(function=fname, status=res)
            return res
        return call

    def _plan(self, names):
        """Per FMI type present in `names`: (type, positions in `names`, vr array, value
        buffer, setter name, getter name)."""
        plan = []
        for ty, set_name, get_name, ctype in self._TYPES:
            pos = [k for k, n in enumerate(names) if self.vars[n].type == ty]
            if pos:
                vrs = [self.vars[names[k]].valueReference for k in pos]
                plan.append((ty, pos, (fmi2ValueReference * len(pos))(*vrs),
                             (ctype * len(pos))(), set_name, get_name))
        return plan

    def set(self, values):
        names = tuple(values)
        plan = self._set_plans.get(names)
        if plan is None:
            plan = self._set_plans[names] = self._plan(names)
        vals = list(values.values())
        for ty, pos, vr, buf, set_name, _ in plan:
            cast = self._CAST[ty]
            for j, k in enumerate(pos):
                buf[j] = cast(vals[k])
            self._raw(set_name)(vr, len(pos), buf)

    def getter(self, names):
        """A function returning the values of `names` (in that order) as floats."""
        plan = self._plan(list(names))
        n = len(names)

        def get():
            out = [0.0] * n
            for ty, pos, vr, buf, _, get_name in plan:
                self._raw(get_name)(vr, len(pos), buf)
                vals = buf[:]
                if ty == "Real":
                    for k, x in zip(pos, vals):
                        out[k] = x
                else:
                    for k, x in zip(pos, vals):
                        out[k] = float(x)
            return out
        return get

    def close(self):
        try:
            if not self.failed:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)

    def reincarnate(self, name):
        """Serializes the instance's FMU state, frees it and continues in a fresh instance of
        the same unpacked FMU restored from the bytes (fmi2DeSerializeFMUstate)."""
        state = self.fmu.getFMUstate()
        data = self.fmu.serializeFMUstate(state)
        self.fmu.freeFMUstate(state)
        self.fmu.freeInstance()
        self._raw_calls = {}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._cb)
        restored = self.fmu.deSerializeFMUstate(data)
        self.fmu.setFMUstate(restored)
        self.fmu.freeFMUstate(restored)


def wiring(plant_md_vars, ctl_md_vars):
    """(plant→controller names, controller→plant names) by the same-name rule."""
    p_out = {n for n, v in plant_md_vars.items() if v.causality == "output"}
    p_in = {n for n, v in plant_md_vars.items() if v.causality == "input"}
    to_ctl = [n for n, v in ctl_md_vars.items()
              if v.causality == "input" and not n.startswith("drv_") and n in p_out]
    to_plant = [n for n, v in ctl_md_vars.items() if v.causality == "output" and n in p_in]
    return to_ctl, to_plant


def run_closed_loop(plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU, scenario=None,
                    step=1e-3, record=(), no_op_steps=False, plant_step_ns=None):
    """Runs the scenario; returns {name: numpy array} (see the module docstring).
    `no_op_steps` replaces both doStep calls by a no-op FMI call (fmi2GetRealStatus): the
    master's own cost with the same exchange of values, for benchmarks. `plant_step_ns`, a
    list, receives (wall time, thread CPU time) of each of the plant's fmi2DoStep calls [ns]
    (the CPU time leaves out the time the thread waited for the processor)."""
    sc = dict(scenario or {})
    duration = float(sc.get("duration", 5.0))
    brake_max = float(sc.get("brake_torque_max", BRAKE_TORQUE_MAX))
    # sensor faults injected by the master (E13): {sensor name: (from time, additive bias)}
    bias_of = dict(sc.get("sensor_bias") or {})
    # ... and {sensor name: (from time, value held)} (a stuck sensor)
    held_of = dict(sc.get("sensor_hold") or {})
    set_at = sorted(sc.get("set_at") or [], key=lambda e: e[0])
    restore_at = sorted(float(x) for x in (sc.get("restore_at") or []))
    for _t, who_, _n, _v in set_at:
        if who_ not in ("plant", "controller"):
            raise ValueError(f"set_at: {who_!r} is neither 'plant' nor 'controller'")
    plant = _Fmu(plant_fmu, "plant", sc.get("plant_start"))
    ctl = _Fmu(controller_fmu, "controller", sc.get("controller_start"))
    try:
        to_ctl, to_plant = wiring(plant.vars, ctl.vars)
        drv = [n for n in ctl.names("input") if n.startswith("drv_")]
        ctl_diag = [n for n in ctl.names("output") if n.startswith(("ctl_", "est_"))]
        truth = [n for n in (*PLANT_TRUTH, *record) if n in plant.vars and n not in to_ctl]
        get_p = plant.getter(to_ctl + truth)
        get_c = ctl.getter(to_plant + ctl_diag)

        def driver(t):
            vals = {}
            for n in drv:
                if n in sc:
                    vals[n] = series_value(sc[n], t, held=n in HELD)
            return vals

        def plant_extra(t, d):
            extra = {"veh_brake_torque_cmd": brake_max * float(d.get("drv_brake", 0.0))}
            if "veh_grade" in sc:
                extra["veh_grade"] = series_value(sc["veh_grade"], t)
            return extra

        # initialisation: driver values and the plant's initial outputs into the controller
        d0 = driver(0.0)
        plant.set(plant_extra(0.0, d0))
        plant.fmu.exitInitializationMode()
        pv = get_p()
        ctl.set({**dict(zip(to_ctl, pv[:len(to_ctl)])), **d0})
        ctl.fmu.exitInitializationMode()
        cv = get_c()
        n_steps = int(round(duration / step))
        names = ["time", *drv, *to_ctl, *truth, *to_plant, *ctl_diag]
        data = np.empty((n_steps + 1, len(names)))
        n_drv = len(drv)

        def row(k, t, d, pv, cv):
            data[k, 0] = t
            data[k, 1:1 + n_drv] = [float(d.get(n, 0.0)) for n in drv]
            data[k, 1 + n_drv:] = pv + cv

        row(0, 0.0, d0, pv, cv)
        error = None
        last = n_steps
        for k in range(1, n_steps + 1):
            t = (k - 1) * step
            d = driver(t)
            who = ctl
            try:
                sensed = dict(zip(to_ctl, pv[:len(to_ctl)]))
                for name, (t_from, bias) in bias_of.items():
                    if t >= t_from and name in sensed:
                        sensed[name] += bias
                for name, (t_from, value) in held_of.items():
                    if t >= t_from and name in sensed:
                        sensed[name] = value
                while set_at and set_at[0][0] <= t + 1e-9:
                    _t, target, name, value = set_at.pop(0)
                    (plant if target == "plant" else ctl).set({name: value})
                if restore_at and restore_at[0] <= t + 1e-9:
                    restore_at = [x for x in restore_at if x > t + 1e-9]
                    ctl.reincarnate("controller")
                    plant.reincarnate("plant")
                ctl.set({**sensed, **d})
                who = plant
                plant.set({**dict(zip(to_plant, cv[:len(to_plant)])), **plant_extra(t, d)})
                if no_op_steps:
                    ctl.fmu.getRealStatus(2)
                    plant.fmu.getRealStatus(2)
                else:
                    who = ctl
                    ctl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
                    who = plant
                    t_call, c_call = time.perf_counter_ns(), time.thread_time_ns()
                    plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
                    if plant_step_ns is not None:
                        plant_step_ns.append((time.perf_counter_ns() - t_call,
                                              time.thread_time_ns() - c_call))
            except Exception as e:  # noqa: BLE001 - reported in the result
                who.failed = True
                error = f"t = {t:.3f}: {who.fmu.instanceName}: {e}"
                last = k - 1
                break
            pv = get_p()
            cv = get_c()
            row(k, k * step, d, pv, cv)
        out = {n: data[:last + 1, j].copy() for j, n in enumerate(names)}
        out["_logs"] = {"plant": plant.log, "controller": ctl.log}
        out["_error"] = error
        return out
    finally:
        ctl.close()
        plant.close()


LAUNCH_30 = {
    "duration": 9.0,
    "drv_selector": [(0.0, 1)],
    "drv_brake": [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)],
    "drv_pedal": [(0.0, 0.0), (1.0, 0.0), (1.001, 0.3)],
    "brake_torque_max": 1500.0,
}


# ---- metrics (estimation-and-control §6.1): tools/shift_metrics.py is the one implementation
def shift_metrics(log):
    """One dict per shift the controller commands (each increment of ctl_shift_id), with the
    §6.1 metrics of shift_metrics.detect_shifts (every field of its Shift) for the plant
    shift that completes the command (the first lock on the target gear before the next
    command), plus the keys the tests use: from, to (the controller's current and target
    gear), t_cmd (the command), t_lock and t_shift (None if the shift never locked),
    flare_rpm (F), j_peak_excl_50ms, tieup_fault (the plant's dct_tieup_fault, two gears on
    one shaft, in the window), tieup (a clutch tie-up of §6.1: both locked on different
    gears, or opposed clutch torques, the smaller above 30 % of the larger, for 20 ms) and
    ctl_fault (at the window's end). A command that no
    detected shift completes (the engagement out of neutral, which is no gear-to-gear
    shift) gets t_lock from the on-coming clutch's lock (§6.1: stuck for >= 50 ms) and no
    other metric."""
    log = {k: v for k, v in log.items() if not k.startswith("_")}
    shifts = sm.detect_shifts(log)
    t = np.asarray(log["time"], float)
    dt = t[1] - t[0]
    sid = np.rint(log["ctl_shift_id"]).astype(int)
    gear = np.rint(log["ctl_gear_cur"]).astype(int)
    tgt = np.rint(log["ctl_gear_tgt"]).astype(int)
    n50 = int(round(sm.MIN_LOCK / dt))
    starts = np.nonzero(np.diff(sid) > 0)[0] + 1
    out = []
    for n, k0 in enumerate(starts):
        k_next = starts[n + 1] if n + 1 < len(starts) else len(t)
        g_from, g_to = int(gear[k0 - 1]), int(tgt[k0])
        t_next = t[k_next] if k_next < len(t) else np.inf
        done = [s for s in shifts if s.gear_to == g_to and t[k0] <= s.t_lock < t_next]
        m = done[0].as_dict() if done else {}
        if done:
            t_lock = done[0].t_lock
        else:
            stuck = sm.locked(log, sm.SHAFT.get(g_to, 1))
            k_lock = next((k for k in range(k0, k_next - n50) if stuck[k:k + n50].all()), None)
            t_lock = None if k_lock is None else float(t[k_lock])
        k_end = k_next if t_lock is None else min(len(t), int(np.searchsorted(
            t, t_lock + sm.POST)) + 1)
        m.update({
            "from": g_from, "to": g_to, "t_cmd": float(t[k0]), "t_lock": t_lock,
            "t_shift": None if t_lock is None else t_lock - float(t[k0]),
            "flare_rpm": m.get("F_rpm", 0.0), "j_peak_excl_50ms": m.get("j_peak_excl"),
            "tieup_fault": bool(np.any(log["dct_tieup_fault"][k0:k_end] > 0.5)),
            "tieup": bool(m.get("tieup", False)),
            "post_lock_p2p_rel": (m["post_lock_p2p"] / m["T_ax_post"]
                                  if done and m["T_ax_post"] else float("nan")),
            "ctl_fault": int(log["ctl_fault"][k_end - 1]),
        })
        out.append(m)
    return out


# ---- A/B rule for adaptive vs non-adaptive (estimation-and-control §6.4), one implementation
# for the tests and the main job's report ----------------------------------------------------
# The compared metrics and the floor of the relative change's denominator (a metric whose
# non-adaptive value is below its floor, e.g. no flare at all, can neither improve nor worsen by
# a relative amount; [R]: the spec gives no floors).
AB_METRICS = {"e_rms": 0.5, "j_peak": 0.5, "dt_shift": 0.01, "slip_rate_lock": 5.0,
              "flare_rpm": 1.0, "D_excess": 0.01}
AB_IMPROVE, AB_WORSEN, AB_E_WORSEN, AB_T_NOMINAL = 0.20, 0.05, 0.10, 0.10


def ab_rule(adaptive, non_adaptive, nominal):
    """§6.4 A/B rule for one shift: `adaptive`, `non_adaptive` and `nominal` are shift_metrics
    dicts of the same shift (the nominal one at nominal friction, the E1 reference). The
    adaptive arm must improve at least three of e_rms, j_peak, |t_shift − t_shift,nominal|,
    the lock-up slip rate, the flare F and D_excess by at least 20 % relative, worsen none of
    them by more than 5 %, worsen the clutch energy E by at most 10 %, and have its t_shift
    within 10 % of the nominal one. The relative change of a metric x is
    (x_non − x_ad) / max(|x_non|, floor) (> 0: the adaptive arm is better). Returns
    {"pass", "improved", "worsened", "rel": {metric: change}, "E_rel", "t_shift_rel"}.

    D_excess is compared by its distance from the ideal 0 [R]: the axle torque of a complete
    hand-over falls to the ratio floor T_ideal (D_excess = 0); above 0 the clutches tie up,
    below 0 the torque phase ended with the off-going clutch still carrying torque (the axle
    torque never reached the floor: the dip and the flare follow in the inertia phase), which
    the signed value would count as an improvement."""
    def value(m, k):
        if k == "dt_shift":
            return abs(m["t_shift"] - nominal["t_shift"])
        if k == "D_excess":
            return abs(m[k])
        return m[k]

    rel = {}
    for k, floor in AB_METRICS.items():
        a, n = value(adaptive, k), value(non_adaptive, k)
        rel[k] = (n - a) / max(abs(n), floor)
    improved = [k for k, r in rel.items() if r >= AB_IMPROVE]
    worsened = [k for k, r in rel.items() if r < -AB_WORSEN]
    e_rel = (adaptive["E"] - non_adaptive["E"]) / non_adaptive["E"]
    t_rel = abs(adaptive["t_shift"] - nominal["t_shift"]) / nominal["t_shift"]
    ok = (len(improved) >= 3 and not worsened and e_rel <= AB_E_WORSEN
          and t_rel <= AB_T_NOMINAL)
    return {"pass": bool(ok), "improved": improved, "worsened": worsened, "rel": rel,
            "E_rel": float(e_rel), "t_shift_rel": float(t_rel)}


# the plant's healthy Stribeck set (plant-model §4.6); every test and report takes it from here
HEALTHY_FRICTION = {"mu_s": 0.100, "mu_k": 0.125, "w_st": 8.0, "delta": 1.0, "c_v": 5e-5}


def friction_values(p=None, scale=1.0):
    """Plant tunables of both clutches' custom Stribeck set `p` (default the healthy set) with
    μ_s, μ_k and c_v × `scale` (§5.4 "μ × 0.8"); for start values add clutch_friction_set = 2
    (`scaled_friction`), at a communication point set these through "set_at"."""
    p = HEALTHY_FRICTION if p is None else p
    out = {}
    for c in (1, 2):
        out[f"clu{c}_mu_s"] = p["mu_s"] * scale
        out[f"clu{c}_mu_k"] = p["mu_k"] * scale
        out[f"clu{c}_c_v"] = p["c_v"] * scale
        out[f"clu{c}_w_st"] = p["w_st"]
        out[f"clu{c}_delta_st"] = p["delta"]
    return out


def scaled_friction(scale, p=None):
    """Plant start values: the custom friction set (clutch_friction_set = 2) of
    `friction_values(p, scale)`."""
    return {"clutch_friction_set": 2, **friction_values(p, scale)}


def ab_scenario(n_warm=3, period=5.5):
    """A/B protocol for the 30 % upshifts (E5–E7, E10's 2-3) [R]: `n_warm` warm-up cycles,
    each a launch from rest at 30 % pedal with the 1-2 and 2-3 upshifts, then pedal 0 and
    the brake (50 % of 3000 N·m) to a stop with the 3-2 / 2-1 downshifts, then the measured
    launch with its 1-2 and 2-3. The online estimator sees both clutches slip under load in
    every cycle (K1 in the launch and the 2-3, K2 in the 1-2), so it has converged on
    `n_warm` prior shifts of each clutch when the measured shifts start. Both arms and the
    nominal reference run this same scenario from the same initial state (deterministic
    co-simulation), differing only in ctl_adapt_enable or the plant friction; the measured
    shifts are the last 1-2 and 2-3 (`ab_shifts`)."""
    pedal = [(0.0, 0.0), (1.0, 0.0), (1.001, 0.3)]
    brake = [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0)]
    for k in range(n_warm):
        t0 = 1.0 + k * period
        pedal += [(t0 + 2.8, 0.3), (t0 + 2.801, 0.0), (t0 + period, 0.0),
                  (t0 + period + 0.001, 0.3)]
        brake += [(t0 + 2.8, 0.0), (t0 + 2.9, 0.5), (t0 + period - 0.1, 0.5),
                  (t0 + period, 0.0)]
    return {"duration": 1.0 + n_warm * period + 4.5, "drv_selector": [(0.0, 1)],
            "brake_torque_max": 3000.0, "drv_pedal": pedal, "drv_brake": brake}


def ab_shifts(log):
    """The measured shifts of `ab_scenario`: {"1-2": metrics, "2-3": metrics} (the last ones)."""
    out = {}
    for s in shift_metrics(log):
        if (s["from"], s["to"]) in ((1, 2), (2, 3)):
            out[f"{s['from']}-{s['to']}"] = s
    return out


def time_to_speed(log, v_kmh, t_from=0.0):
    """First time after t_from at which veh_v reaches v_kmh, minus t_from (None if never)."""
    t = log["time"]
    k = np.nonzero((t >= t_from) & (log["veh_v"] * 3.6 >= v_kmh))[0]
    return None if k.size == 0 else float(t[k[0]] - t_from)


def rolling_start(v_kmh=15.0, gear=1, preselect=2, p_clutch=6.0e5):
    """plant_start values of the rolling start of estimation-and-control §6.2: the plant in
    `gear` at `v_kmh` with `preselect` engaged on the other shaft (plant-model §8 init_mode 1)
    and the gear's clutch applied at `p_clutch` [Pa] through its valve current (the plant
    then starts with the engine locked to that shaft). DctController takes such a start over
    in DRIVE(gear) from the measured pressure, without an engagement."""
    odd = gear in (1, 3, 5, -1)
    # valve characteristic of the reduced hydraulics (the controller's calibration, §5.2):
    # i = i0 + p / gain with i0 = 0.15 A, gain = 12.5 bar/A
    current = 0.15 + p_clutch / 12.5e5
    return {"init_mode": 1, "init_gear": gear, "init_preselect": preselect,
            "init_speed": v_kmh / 3.6, ("hyd_i_N215" if odd else "hyd_i_N216"): current}


# Rolling through the gears and back: launch at 30 % pedal, kickdown at ≈60 km/h (pedal step
# to 1.0), tip-out and coast, braking to a stop with the brake held (E12-like drive cycle).
DRIVE_CYCLE = {
    "duration": 32.0,
    "drv_selector": [(0.0, 1)],
    "drv_brake": [(0.0, 1.0), (0.9, 1.0), (1.0, 0.0), (20.0, 0.0), (20.5, 0.4)],
    "drv_pedal": [(0.0, 0.0), (1.0, 0.0), (1.001, 0.3), (9.0, 0.3), (9.001, 1.0), (12.0, 1.0),
                  (12.001, 0.0)],
    "brake_torque_max": 3000.0,
}
