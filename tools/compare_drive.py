"""Compares two plants on the reference drive: the same controller FMU closes the loop
(tools/closed_loop.py) around a baseline DctPlant.fmu and a candidate one, on the reduced
hydraulics (hyd_level = syn_level = 0) and on the physical ones (hyd_level = syn_level = 1,
the plant's default; the controller with its defaults on both), and prints the per-shift metrics of
estimation-and-control §6.1 (closed_loop.shift_metrics) side by side with their differences.

A metric passes when it moved by less than 0.5 % relative, or by less than its absolute
floor where it is near zero (TOLERANCE): jerk 0.05 m/s3, flare 1 rpm and the speeds' slip
metrics 1 rpm, the dimensionless dip/overshoot ratios 0.005, times one communication step
(1 ms: t_lock is a sample), energies 1 J, axle torques 0.5 N.m. Exit status 1 if any
metric of any level fails, if a run fails, or if the shift lists differ.

Usage: .venv/bin/python tools/compare_drive.py --baseline DIR_OR_PLANT_FMU
           [--plant dist/DctPlant.fmu] [--controller FMU] [--levels 0 1] [--markdown FILE]
  --baseline    the baseline DctPlant.fmu, or a folder holding DctPlant.fmu (and
                DctController.fmu, then the default --controller)
  --controller  the one controller FMU both plants run with (default: the baseline
                folder's DctController.fmu, else dist/DctController.fmu)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import closed_loop as cl  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DRIVE = ROOT / "scenarios" / "reference_drive.csv"
RPM = math.pi / 30.0
REL = 5e-3
# metric -> absolute floor (in the metric's unit) below which a change counts as zero
TOLERANCE = {
    "t_shift": 1e-3, "t_tp": 1e-3, "t_ip": 1e-3, "t_lat": 1e-3,
    "j_peak": 0.05, "j_peak_excl": 0.05, "j_rms": 0.05, "a_p2p": 0.005,
    "D": 0.005, "D_excess": 0.005, "O": 0.005, "F_rpm": 1.0,
    "E_on": 1.0, "E_off": 1.0, "E": 1.0,
    "e_rms": RPM, "e_max": RPM, "slip_rate_lock": RPM / 0.02,
    "T_ax_pre": 0.5, "T_ax_post": 0.5, "post_lock_p2p": 0.5,
}
def run(plant: Path, controller: Path, level: int):
    sc = {**cl.scenario_from_file(DRIVE), "plant_start": cl.LEVELS[level]}
    t0 = time.perf_counter()
    log = cl.run_closed_loop(plant, controller, sc)
    wall = time.perf_counter() - t0
    return log, cl.shift_metrics(log), wall


def moved(name: str, a, b) -> tuple[float, bool]:
    """(relative change, within tolerance) of metric `name` from a to b."""
    if a is None or b is None:
        return (0.0, a is None and b is None)
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return (0.0, math.isnan(a) and math.isnan(b))
    d = abs(b - a)
    rel = d / abs(a) if a != 0.0 else (0.0 if d == 0.0 else math.inf)
    return (rel, d <= max(REL * abs(a), TOLERANCE[name]))


def compare_level(base: Path, cand: Path, controller: Path, level: int, lines: list[str]):
    """Runs both plants on one level; appends the markdown table; returns
    (ok, worst relative change over metrics above their floor, wall times)."""
    (log_a, sa, wall_a), (log_b, sb, wall_b) = (run(base, controller, level),
                                                run(cand, controller, level))
    lines.append(f"\n### hyd_level = syn_level = {level}\n")
    ok = True
    for tag, log in (("baseline", log_a), ("candidate", log_b)):
        if log["_error"] is not None:
            lines.append(f"- {tag} run failed: {log['_error']}")
            ok = False
    pairs_a = [(s["from"], s["to"]) for s in sa]
    pairs_b = [(s["from"], s["to"]) for s in sb]
    if pairs_a != pairs_b:
        lines.append(f"- shift lists differ: baseline {pairs_a}, candidate {pairs_b}")
        return False, math.inf, (wall_a, wall_b)
    names = list(TOLERANCE)
    lines.append("| shift | " + " | ".join(names) + " |")
    lines.append("|---|" + "---|" * len(names))
    worst = (0.0, "")
    for sa_k, sb_k in zip(sa, sb):
        cells = []
        for n in names:
            a, b = sa_k.get(n), sb_k.get(n)
            rel, good = moved(n, a, b)
            ok &= good
            d = abs(float(b) - float(a)) if a is not None and b is not None else 0.0
            if good and d > TOLERANCE[n] and rel > worst[0]:
                worst = (rel, f"{sa_k['from']}-{sa_k['to']} {n}")
            if not good:
                worst = (max(worst[0], rel), f"{sa_k['from']}-{sa_k['to']} {n} (FAILS)")
            cell = "n/a" if a is None or (isinstance(a, float) and math.isnan(a)) else \
                f"{float(a):.4g} → {float(b):.4g} ({100 * rel:+.3f} %)" if d else f"{float(a):.4g} ="
            cells.append(cell + ("" if good else " **FAIL**"))
        lines.append(f"| {sa_k['from']}-{sa_k['to']} @ {sa_k['t_cmd']:.2f} s | "
                     + " | ".join(cells) + " |")
    for sig in ("veh_v", "eng_speed", "dct_T_halfshaft"):
        if sig in log_a and sig in log_b and len(log_a[sig]) == len(log_b[sig]):
            dmax = float(abs(log_a[sig] - log_b[sig]).max())
            lines.append(f"\nmax |Δ {sig}| over the drive: {dmax:.3g}")
    lines.append(f"\nworst relative change above the absolute floors: {100 * worst[0]:.3f} % "
                 f"({worst[1] or 'none'}); wall time {wall_a:.1f} s → {wall_b:.1f} s")
    return ok, worst[0], (wall_a, wall_b)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", required=True, type=Path)
    ap.add_argument("--plant", type=Path, default=cl.PLANT_FMU)
    ap.add_argument("--controller", type=Path)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1], choices=sorted(cl.LEVELS))
    ap.add_argument("--markdown", type=Path, help="also write the tables to this file")
    args = ap.parse_args()
    base = args.baseline / "DctPlant.fmu" if args.baseline.is_dir() else args.baseline
    controller = args.controller
    if controller is None:
        beside = base.parent / "DctController.fmu"
        controller = beside if beside.exists() else cl.CONTROLLER_FMU
    lines = [f"Reference drive ({DRIVE.name}), controller {controller}: baseline plant {base} "
             f"against {args.plant}; a metric passes within {100 * REL:.1f} % relative or its "
             "absolute floor (tools/compare_drive.py TOLERANCE)."]
    all_ok = True
    for level in args.levels:
        ok, _worst, _walls = compare_level(base, args.plant, controller, level, lines)
        all_ok &= ok
    lines.append(f"\n{'PASS' if all_ok else 'FAIL'}")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
