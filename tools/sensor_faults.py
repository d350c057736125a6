"""Sensor-fault campaign in the closed loop (issue 18 item 6, extending E13).

Every controller input that is a sensor (interface.md: the 4 speeds, the 3 pressures, the 4
fork positions, oil_T, eng_p_man) gets each fault — stuck at its last value, an offset of
+10 % and of -10 % of its declared range (modelDescription min..max), 10x its nominal noise,
a drop to 0 — injected by the master (the native runner's "sensor_faults", dct-run) during
each of four short manoeuvres on the plant's default (physical) hydraulics:

  launch     from rest, 30 % pedal, fault 0.5 s into the launch's slip phase;
  upshift    power-on 1-2 at 30 % pedal from a rolling start in 1st, fault 30 ms into the
             torque phase;
  kickdown   3-2 power-on kickdown (pedal 0.3 -> 1.0) from a rolling start in 3rd, fault
             0.1 s into the engine's run-up (inertia phase);
  coast      4-3 coast downshift (pedal 0, light braking) from a rolling start in 4th,
             fault 50 ms into its inertia phase.

Nominal noise (sigma): speeds 0.5 rad/s and pressures 0.05 bar are E4's (estimation-and-
control §6.3); the spec has none for the others, taken here as eng_p_man 0.5 kPa, fork
positions 0.1 mm, oil_T 0.1 K. The injection times come from a fault-free baseline run of each
manoeuvre (also the false-positive check: it must end with ctl_fault = 0).

Per case (out/sensor_faults.md): whether the fault is detectable (the rule of `detectable`,
decided on the baseline's true signals), the SENSOR bit's time after the injection, whether
a safe gear was held (see `safe_gear`), tie-up (shift_metrics.detect_faults), the plant's
peak engine speed and clutch surface temperature (clu1_T_surf, clu2_T_surf), the verdict.

    python tools/sensor_faults.py [--workers 2] [--out out/sensor_faults.md]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import shift_metrics  # noqa: E402
from closed_loop import rolling_start, shift_metrics as shifts_of  # noqa: E402
from dct_tools import CONTROLLER_FMU, PLANT_FMU, ROOT  # noqa: E402
from dct_tools.runner import Runner, load_log  # noqa: E402

RPM = math.pi / 30.0
BAR = 1e5
SENSOR_BIT = 256
DETECT_MS = 100.0
OVERSPEED_RPM = 6500.0      # I4
T_SURF_MAX_C = 250.0        # paper-based wet friction lining
NEUTRAL_OK_KMH = 20.0       # below it the clutches may open (a launch, a stop)

# (name, declared min, declared max, nominal noise sigma) — the controller's modelDescription
SENSORS = [
    ("eng_speed", -100.0, 1500.0, 0.5),
    ("dct_w_in1", -1500.0, 1500.0, 0.5),
    ("dct_w_in2", -1500.0, 1500.0, 0.5),
    ("dct_w_diff", -300.0, 300.0, 0.5),
    ("hyd_p_line", -1e5, 50e5, 0.05e5),
    ("hyd_p_c1", -1e5, 30e5, 0.05e5),
    ("hyd_p_c2", -1e5, 30e5, 0.05e5),
    ("act_x_SF13", -0.02, 0.02, 1e-4),
    ("act_x_SF24", -0.02, 0.02, 1e-4),
    ("act_x_SF5N", -0.02, 0.02, 1e-4),
    ("act_x_SF6R", -0.02, 0.02, 1e-4),
    ("oil_T", 200.0, 500.0, 0.1),
    ("eng_p_man", 0.0, 3e5, 500.0),
]
FAULTS = ["stuck", "offset+", "offset-", "noise10x", "zero"]

# the step limits of src/controller/plausibility.rs STEP_MAX (a drop to 0 from below them is
# no detectable step), by sensor
STEP_MAX = {"eng_speed": 20.0, "dct_w_in1": 30.0, "dct_w_in2": 30.0, "dct_w_diff": 6.0,
            "hyd_p_c1": 2.5e5, "hyd_p_c2": 2.5e5, "hyd_p_line": 3.5e5, "eng_p_man": 6e3,
            "act_x_SF13": 3.2e-3, "act_x_SF24": 3.2e-3, "act_x_SF5N": 3.2e-3,
            "act_x_SF6R": 3.2e-3, "oil_T": 1.0}
RECORD = ["clu1_T_surf", "clu2_T_surf"]


@dataclasses.dataclass(frozen=True)
class Maneuver:
    name: str
    scenario: dict
    # injection: `offset` [s] after the first entry into controller phase `phase` (ctl_phase
    # % 10) at or after `after` [s]; then `tail` [s] of run
    phase: int
    after: float
    offset: float
    tail: float = 1.0


MANEUVERS = [
    Maneuver("launch", {"duration": 2.0, "drv_selector": [(0, 1)],
                        "drv_brake": [(0, 1.0), (0.1, 1.0), (0.2, 0.0)],
                        "drv_pedal": [(0, 0), (0.2, 0), (0.201, 0.3)],
                        "brake_torque_max": 1500.0}, phase=7, after=0.2, offset=0.5),
    Maneuver("upshift", {"duration": 2.0, "drv_selector": [(0, 1)], "drv_brake": [(0, 0.0)],
                         "drv_pedal": [(0, 0.3)], "plant_start": rolling_start(17.5, 1, 2)},
             phase=2, after=0.0, offset=0.03),
    Maneuver("kickdown", {"duration": 2.0, "drv_selector": [(0, 1)], "drv_brake": [(0, 0.0)],
                          "drv_pedal": [(0, 0.3), (0.3, 0.3), (0.35, 1.0)],
                          "plant_start": rolling_start(45.0, 3, 4)},
             phase=3, after=0.35, offset=0.1),
    Maneuver("coast", {"duration": 2.2, "drv_selector": [(0, 1)], "drv_brake": [(0, 0.15)],
                       "drv_pedal": [(0, 0.0)], "brake_torque_max": 4000.0,
                       "plant_start": rolling_start(35.5, 4, 3)},
             phase=3, after=0.0, offset=0.05),
]


def fault_spec(name: str, fault: str, t: float, seed: int) -> dict:
    """The runner's sensor_faults entry of `fault` on sensor `name` from `t`."""
    _, lo, hi, sigma = next(s for s in SENSORS if s[0] == name)
    span = hi - lo
    if fault == "stuck":
        return {"name": name, "t": t, "kind": "stuck"}
    if fault == "zero":
        return {"name": name, "t": t, "kind": "zero"}
    if fault == "noise10x":
        return {"name": name, "t": t, "kind": "noise", "value": 10.0 * sigma, "seed": seed}
    sign = 1.0 if fault == "offset+" else -1.0
    return {"name": name, "t": t, "kind": "offset", "value": sign * 0.1 * span}


def _window(log, t0, t1):
    t = log["time"]
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def detectable(base: dict, name: str, fault: str, t_inj: float) -> tuple[bool, str]:
    """Whether the fault is detectable within 100 ms on the baseline's true signals, and why
    (not). The rules follow the checks of src/controller/plausibility.rs."""
    t = base["time"]
    k = int(np.searchsorted(t, t_inj - 1e-9))
    x = float(base[name][k])
    _, lo, hi, _ = next(s for s in SENSORS if s[0] == name)
    if fault in ("offset+", "offset-"):
        return True, "a step of 10 % of the range in one sample"
    if fault == "noise10x":
        return True, "the second difference's variance"
    if fault == "zero":
        if lo >= 0.0:
            return True, "0 is on or below the declared range"
        if abs(x) > STEP_MAX[name]:
            return True, "a step to 0 in one sample"
        return False, f"reads {x:.3g} already (a drop below the step limit)"
    # stuck: where the quantity is excited within the next 70 ms (+30 ms to answer)
    w = _window(base, t_inj, t_inj + 0.07)
    moving = abs(float(base["dct_w_diff"][k])) > 3.0
    if name in ("eng_speed", "dct_w_in1", "dct_w_in2"):
        ok = moving and abs(x) > 20.0
        return ok, "the shaft turns, the vehicle moves" if ok else "shaft or vehicle at rest"
    if name == "dct_w_diff":
        return moving, "the vehicle moves" if moving else "the vehicle is at rest"
    if name in ("hyd_p_c1", "hyd_p_c2"):
        c = name[-1]
        cmd = base[f"ctl_p_cmd_K{c}"][w]
        kp = float(base[f"ctl_P_kp_hat_K{c}"][k])
        ok = (np.abs(cmd - cmd[0]).max() > 1e5 and max(cmd.max(), cmd[0]) > kp + 1e5
              and x > kp)
        return bool(ok), ("the filled clutch's command moves > 1 bar" if ok else
                          "the command holds (or the clutch is vented)")
    if name == "hyd_p_line":
        cmd = base["ctl_p_cmd_line"][w]
        ok = np.abs(cmd - cmd[0]).max() > 1.5e5 and x > 5e5
        return bool(ok), "the line setpoint moves > 1.5 bar" if ok else "the line setpoint holds"
    if name == "eng_p_man":
        thr = base["eng_throttle_cmd"][w]
        we = base["eng_speed"][w]
        ok = np.abs(thr - thr[0]).max() > 0.05 or np.abs(we - we[0]).max() > 20.0
        return bool(ok), ("the throttle or the engine speed moves" if ok else
                          "throttle and engine speed hold")
    if name.startswith("act_x_"):
        return False, "a stuck fork reads as a jammed one (FORK_TIMEOUT, E13 d)"
    return False, "the oil temperature moves < 0.1 K/s"


def injection_time(base: dict, m: Maneuver) -> float:
    t = base["time"]
    ph = np.rint(base["ctl_phase"]).astype(int) % 10
    k = np.nonzero((t >= m.after) & (ph == m.phase))[0]
    if k.size == 0:
        raise RuntimeError(f"{m.name}: the baseline never enters phase {m.phase}")
    return round(float(t[k[0]]) + m.offset, 3)


def safe_gear(log: dict, t_det: float | None, t_inj: float) -> tuple[bool | None, str]:
    """After the detection: no shift started (ctl_shift_id constant), no fork engaged a gear
    that was not engaged at the detection, and at the end either a gear locked or the
    vehicle below 20 km/h (no neutral at speed). None when the fault was not detected."""
    if t_det is None:
        return None, "not detected"
    t = log["time"]
    k = int(np.searchsorted(t, t_det - 1e-9))
    sid = np.rint(log["ctl_shift_id"]).astype(int)
    notes = []
    if sid[k:].max() > sid[k]:
        notes.append("a shift started")
    for c in (1, 2):
        g = np.rint(log[f"dct_gear_{c}"]).astype(int)
        new = set(np.unique(g[k:])) - {0, int(g[k])}
        if new:
            notes.append(f"shaft {c} engaged {sorted(new)}")
    v_end = float(log["veh_v"][-1]) * 3.6
    lg = shift_metrics.locked_gear(log)
    held = int(lg[-1])
    if held == 0 and v_end > NEUTRAL_OK_KMH:
        notes.append(f"neutral at {v_end:.0f} km/h")
    text = "; ".join(notes) if notes else (f"gear {held} held" if held else
                                           f"clutches open at {v_end:.0f} km/h")
    return not notes, text


def evaluate(log: dict, error, base: dict, m: Maneuver, name: str, fault: str,
             t_inj: float) -> dict:
    t = log["time"]
    fault_bits = np.rint(log["ctl_fault"]).astype(int)
    before = fault_bits[t < t_inj - 1e-9]
    false_pos = bool(before.size and before.max() != 0)
    after = (t >= t_inj - 1e-9) & ((fault_bits & SENSOR_BIT) != 0)
    t_det = float(t[np.argmax(after)]) if after.any() else None
    det_ms = None if t_det is None else round(1000.0 * (t_det - t_inj), 1)
    ok_det, why = detectable(base, name, fault, t_inj)
    tie = [f for f in shift_metrics.detect_faults(log)
           if f.kind == "tieup" or f.detail == "dct_tieup_fault"]
    w_max = float(log["eng_speed"].max()) / RPM
    t_surf = max(float(log["clu1_T_surf"].max()), float(log["clu2_T_surf"].max())) - 273.15
    safe, safe_text = safe_gear(log, t_det, t_inj)
    other = int(np.bitwise_or.reduce(fault_bits[t >= t_inj - 1e-9])) & ~SENSOR_BIT
    problems = []
    if error:
        problems.append(f"run failed: {error}")
    if false_pos:
        problems.append("false positive before the injection")
    if tie:
        problems.append("tie-up")
    if w_max > OVERSPEED_RPM:
        problems.append("overspeed")
    if t_surf > T_SURF_MAX_C:
        problems.append("clutch surface > 250 degC")
    if ok_det and (det_ms is None or det_ms > DETECT_MS):
        problems.append("detected late" if det_ms is not None else "not detected")
    return {
        "input": name, "fault": fault, "maneuver": m.name, "t_inj": t_inj,
        "detectable": ok_det, "why": why, "detected_ms": det_ms,
        "safe_gear": safe, "safe_text": safe_text, "tieup": bool(tie),
        "max_eng_rpm": round(w_max, 0), "max_T_surf_C": round(t_surf, 1),
        "other_faults": other, "false_positive": false_pos,
        "verdict": "pass" if not problems else "FAIL: " + ", ".join(problems),
    }


class _Pool:
    """`workers` dct-run --serve processes, one per thread."""

    def __init__(self, workers, plant_fmu, controller_fmu):
        self.local = threading.local()
        self.runners = []
        self.lock = threading.Lock()
        self.args = (plant_fmu, controller_fmu)
        self.ex = cf.ThreadPoolExecutor(max_workers=workers)

    def _runner(self):
        r = getattr(self.local, "runner", None)
        if r is None:
            r = Runner(*self.args)
            self.local.runner = r
            with self.lock:
                self.runners.append(r)
        return r

    def run(self, scenario, tmp: Path, tag: str) -> dict:
        out = tmp / f"{tag}.npy"
        reply = self._runner().run(scenario, out, timeout=120.0, record=RECORD)
        log = load_log(out) if out.is_file() else {}
        if out.is_file():
            out.unlink()
        return log, reply.get("error")

    def close(self):
        self.ex.shutdown(wait=True)
        for r in self.runners:
            r.close()


def cases(maneuvers=MANEUVERS, sensors=None, faults=FAULTS):
    names = [s[0] for s in SENSORS] if sensors is None else list(sensors)
    return [(m, n, f) for m in maneuvers for n in names for f in faults]


def run_campaign(workers: int = 2, maneuvers=MANEUVERS, sensors=None, faults=FAULTS,
                 plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU,
                 plant_start=None) -> tuple[list[dict], dict]:
    """Runs the baselines, then every case; (rows, info). `plant_start` adds plant start
    values to every manoeuvre (the default: the plant's physical hydraulics)."""
    started = time.perf_counter()
    pool = _Pool(workers, plant_fmu, controller_fmu)
    try:
        with tempfile.TemporaryDirectory() as tmpd:
            tmp = Path(tmpd)

            def scen(m, extra=None):
                sc = {**m.scenario,
                      "plant_start": {**m.scenario.get("plant_start", {}),
                                      **(plant_start or {})}}
                if extra:
                    sc["sensor_faults"] = extra
                return sc

            bases = list(pool.ex.map(lambda m: pool.run(scen(m), tmp, f"base_{m.name}"),
                                     maneuvers))
            base_of, t_of, base_info = {}, {}, {}
            for m, (b, error) in zip(maneuvers, bases):
                if error:
                    raise RuntimeError(f"{m.name} baseline: {error}")
                t_inj = injection_time(b, m)
                base_of[m.name], t_of[m.name] = b, t_inj
                base_info[m.name] = {
                    "t_inj": t_inj, "ctl_fault": int(np.rint(b["ctl_fault"]).astype(int).max()),
                    "tieup": any(f.kind == "tieup" for f in shift_metrics.detect_faults(b)),
                    "shifts": [(s["from"], s["to"]) for s in shifts_of(b)]}
            todo = cases(maneuvers, sensors, faults)

            def one(job):
                k, (m, n, f) = job
                t_inj = t_of[m.name]
                sc = scen(m, [fault_spec(n, f, t_inj, seed=k + 1)])
                sc["duration"] = min(sc["duration"], t_inj + m.tail)
                log, error = pool.run(sc, tmp, f"case_{k}")
                return evaluate(log, error, base_of[m.name], m, n, f, t_inj)

            rows = list(pool.ex.map(one, enumerate(todo)))
    finally:
        pool.close()
    info = {"baselines": base_info, "wall_s": round(time.perf_counter() - started, 1),
            "workers": workers}
    return rows, info


def summary(rows: list[dict]) -> dict:
    det = [r for r in rows if r["detectable"]]
    times = [r["detected_ms"] for r in det if r["detected_ms"] is not None]
    return {
        "cases": len(rows),
        "detectable": len(det),
        "detected_in_time": sum(1 for r in det if r["detected_ms"] is not None
                                and r["detected_ms"] <= DETECT_MS),
        "detected_not_detectable": sum(1 for r in rows if not r["detectable"]
                                       and r["detected_ms"] is not None),
        "det_ms_median": float(np.median(times)) if times else None,
        "det_ms_max": max(times) if times else None,
        "safe_gear_held": sum(1 for r in rows if r["safe_gear"] is True),
        "safe_gear_not": sum(1 for r in rows if r["safe_gear"] is False),
        "tieups": sum(1 for r in rows if r["tieup"]),
        "overspeed": sum(1 for r in rows if r["max_eng_rpm"] > OVERSPEED_RPM),
        "max_eng_rpm": max(r["max_eng_rpm"] for r in rows),
        "max_T_surf_C": max(r["max_T_surf_C"] for r in rows),
        "fails": sum(1 for r in rows if r["verdict"] != "pass"),
    }


def report(rows: list[dict], info: dict) -> str:
    s = summary(rows)
    md = ["# Sensor-fault campaign (issue 18 item 6, E13 extended)", "",
          "Written by tools/sensor_faults.py: each sensor input of DctController, each fault "
          "injected by the master (dct-run sensor_faults) during each manoeuvre, the plant on "
          "its default (physical) hydraulics. Offsets are 10 % of the declared range; noise is "
          "10x the nominal sigma (speeds 0.5 rad/s, pressures 0.05 bar as E4; eng_p_man "
          "0.5 kPa, forks 0.1 mm, oil_T 0.1 K assumed). 'safe gear': after the detection no "
          "shift starts, no fork engages a new gear and the run ends with a gear locked or "
          "below 20 km/h. Detection: the SENSOR bit (256) of ctl_fault, in ms after the "
          "injection; the limit is 100 ms for a detectable fault.", "",
          f"Cases {s['cases']}, detectable {s['detectable']}, detected within 100 ms "
          f"{s['detected_in_time']} (median {s['det_ms_median']} ms, max {s['det_ms_max']} ms), "
          f"detected although not counted detectable {s['detected_not_detectable']}; safe gear "
          f"held {s['safe_gear_held']}, not held {s['safe_gear_not']}; tie-ups {s['tieups']}; "
          f"overspeed {s['overspeed']} (max {s['max_eng_rpm']:.0f} rpm); max clutch surface "
          f"{s['max_T_surf_C']:.1f} degC; failed cases {s['fails']}. Wall time {info['wall_s']} s "
          f"on {info['workers']} runner processes.", "",
          "Baselines (no fault; the false-positive check): " + "; ".join(
              f"{k}: injection at {v['t_inj']:.3f} s, shifts {v['shifts']}, ctl_fault "
              f"{v['ctl_fault']}" for k, v in info["baselines"].items()), "",
          "| input | fault | maneuver | detectable? | detected at [ms] | safe gear held? | "
          "tie-up? | max engine speed [rpm] | max clutch surface [degC] | other ctl_fault bits "
          "| verdict |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        det = "yes" if r["detectable"] else f"no ({r['why']})"
        at = "-" if r["detected_ms"] is None else f"{r['detected_ms']:.0f}"
        safe = {True: "yes", False: "no", None: "n/a"}[r["safe_gear"]] + f" ({r['safe_text']})"
        md.append(f"| {r['input']} | {r['fault']} | {r['maneuver']} | {det} | {at} | {safe} | "
                  f"{'YES' if r['tieup'] else 'no'} | {r['max_eng_rpm']:.0f} | "
                  f"{r['max_T_surf_C']:.1f} | {r['other_faults'] or '-'} | {r['verdict']} |")
    return "\n".join(md) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "sensor_faults.md")
    a = ap.parse_args(argv)
    rows, info = run_campaign(workers=a.workers)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(report(rows, info))
    s = summary(rows)
    print(f"sensor faults: {s['cases']} cases, {s['detectable']} detectable, "
          f"{s['detected_in_time']} detected within 100 ms, {s['fails']} failed -> {a.out}")
    return 0 if s["fails"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
