"""Robustness of the default calibration (issue 16 item 4): the plant perturbed as a unit,
a temperature or a wear state would perturb it, the controller at its defaults, and after at
most five engagements of each clutch every shift type checked against its §6.4 band.

Each case runs ``closed_loop.ab_scenario(4)`` (five launches at 30 % pedal, each with its 1-2
and 2-3, the pedal lifted and the brake applied to a stop after each of the first four: 3rd
drives until its shaft reaches idle, then the launch control opens the clutch and engages 1st,
a launch that ``shift_metrics`` does not count as a shift), so each clutch fills from released
at least five times; the shifts judged are the last of each gear pair (the fifth launch's 1-2
and 2-3), by type (``shift_metrics.shift_type``, ``band_check``). (The first cycles' 1-2
windows hold the driver's brake application and their 2-3 comes while braking; the last cycle
has neither.)

    .venv/bin/python tools/robustness.py [--out out/robustness.md] [--workers N]
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import shift_metrics as sm  # noqa: E402
from closed_loop import (  # noqa: E402
    CONTROLLER_FMU, LEVEL_NAMES, LEVELS, PLANT_FMU, ab_scenario, run_closed_loop,
)

# the plant's return springs (plant-model §4.6): preload F_rs0 of K1 and K2 [N]
F_RS0 = {1: 800.0, 2: 500.0}
# issue 16 item 4: return-spring preload ±15 %, valve gain ±10 % (hyd_K_F, nominal 10 N/A),
# oil at 20 and 110 °C (the plant starts at 80 °C), aged friction (clutch_friction_set 1)
PERTURBATIONS = {
    "preload+15%": {"clu1_F_rs0": 1.15 * F_RS0[1], "clu2_F_rs0": 1.15 * F_RS0[2]},
    "preload-15%": {"clu1_F_rs0": 0.85 * F_RS0[1], "clu2_F_rs0": 0.85 * F_RS0[2]},
    "valve_gain+10%": {"hyd_K_F": 11.0},
    "valve_gain-10%": {"hyd_K_F": 9.0},
    "oil_20C": {"init_T_oil": 293.15},
    "oil_110C": {"init_T_oil": 383.15},
    "aged_friction": {"clutch_friction_set": 1},
}
CASES = ("nominal", *PERTURBATIONS)


def run_case(name: str, level: int, plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU) -> dict:
    """One perturbation on one hydraulic level: the last shift of each gear pair with its
    type, band check and metrics, the number of shift commands and of gear changes, the
    faults and the learned kiss points."""
    plant = {} if name == "nominal" else PERTURBATIONS[name]
    log = run_closed_loop(plant_fmu, controller_fmu,
                          {**ab_scenario(4), "plant_start": {**LEVELS[level], **plant}})
    error = log.get("_error")
    log = {k: v for k, v in log.items() if not k.startswith("_")}
    shifts, faults = sm.analyze(log)
    last = {}
    for s in shifts:
        last[(s.gear_from, s.gear_to)] = s
    rows = []
    for (a, b), s in sorted(last.items()):
        check = sm.band_check(s)
        rows.append({"shift": f"{a}-{b}", "type": sm.shift_type(s), "j_peak": s.j_peak,
                     "t_shift": s.t_shift, "F_rpm": s.F_rpm, "O": s.O,
                     "bad": [k for k, ok in check.items() if not ok]})
    commands = int(np.max(log["ctl_shift_id"]) - np.min(log["ctl_shift_id"]))
    return {"name": name, "level": level, "error": error, "shifts": rows,
            "n_shifts": len(shifts), "commands": commands, "faults": len(faults),
            "ctl_fault": int(np.max(log["ctl_fault"])),
            "fills": [int(log[f"ctl_fill_learned_K{k}"][-1]) for k in (1, 2)],
            "v_max_kmh": float(np.max(log["veh_v"]) * 3.6)}


def verdict(res: dict, kind: str) -> str:
    """The table cell of one shift type: its last shifts' worst figures and the band."""
    rows = [r for r in res["shifts"] if r["type"] == kind]
    if not rows:
        return "–"
    bad = sorted({b for r in rows for b in r["bad"]})
    j = max(r["j_peak"] for r in rows)
    t = max(r["t_shift"] for r in rows)
    f = max(r["F_rpm"] for r in rows)
    figures = f"j {j:.1f}, t {t:.2f} s, F {f:.0f}"
    return f"{'in band' if not bad else 'OUT: ' + ', '.join(bad)} ({figures})"


def table(results: list[dict]) -> str:
    head = ("| level | case | " + " | ".join(sm.SHIFT_TYPES) +
            " | gear changes / commands | faults | fills learned K1 / K2 |")
    lines = [head, "|" + "---|" * (len(sm.SHIFT_TYPES) + 5)]
    for r in results:
        if r["error"]:
            cells = [f"run failed: {r['error']}"] + [""] * (len(sm.SHIFT_TYPES) - 1)
        else:
            cells = [verdict(r, k) for k in sm.SHIFT_TYPES]
        lines.append(f"| {LEVEL_NAMES[r['level']]} | {r['name']} | " + " | ".join(cells) +
                     f" | {r['n_shifts']} / {r['commands']} | {r['faults']} (ctl_fault "
                     f"{r['ctl_fault']}) | {r['fills'][0]} / {r['fills'][1]} |")
    return "\n".join(lines)


def _one(args):
    return run_case(*args)


def run_all(workers: int | None = None) -> list[dict]:
    jobs = [(name, level) for level in (1, 0) for name in CASES]
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as ex:
        return list(ex.map(_one, jobs))


def report(results: list[dict]) -> str:
    n_in = sum(1 for r in results if not r["error"] and r["shifts"]
               and all(not s["bad"] for s in r["shifts"]))
    return ("# Robustness of the default calibration (issue 16 item 4)\n\n"
            "Each case: `closed_loop.ab_scenario(4)`, five launches at 30 % pedal with their "
            "1-2 and 2-3 and four brakings to a stop with their downshift to 1st, both FMUs at "
            "their defaults but for the plant's perturbation; judged: the last shift of each "
            "gear pair (after four engagements of each clutch), the worst of a type's figures "
            "(j_peak m/s³, t_shift, flare rpm) and the §6.4 thresholds it misses. (Braking to a "
            "stop, 3rd drives until its shaft reaches idle, then the launch control opens the "
            "clutch and engages 1st: that 3-1 is a launch, not a shift, and is not judged; "
            "`shift_metrics.detect_shifts`.)\n\n" + table(results) +
            f"\n\n{n_in} of {len(results)} cases with every judged shift in its band.\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/robustness.md"))
    ap.add_argument("--workers", type=int)
    args = ap.parse_args()
    text = report(run_all(args.workers))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
