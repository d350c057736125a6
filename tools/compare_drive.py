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

Some of these metrics are not determined to 0.5 % by the model at the plant's default
tolerance: a round-off-sized change of the numerical path moves them more. Measured on the
reference drive (main 24a0e86): the initial oil temperature scaled by 1 + k 1e-12 (k = 1..6,
a change of 3.5e-10 K) moves the physical level's 2-3 j_peak over 9.14-9.26 m/s3 (1.3 %),
and the solver's relative tolerance scaled by 1 + k 1e-9 (k = 1..3) moves the reduced
level's 1-2 slip_rate_lock by up to 16 % and its 3-4 t_ip by 3 ms.
``--noise K`` measures that spread: it also runs the baseline K times (in parallel), with
the initial oil temperature, the initial engine speed or the solver's relative tolerance in
turn scaled by 1 + j 1e-12, 1e-13 or 1e-9 (NOISE_STEPS, j = 1, 2, ...), and widens each
metric's tolerance to NOISE_FACTOR (2) times the largest change among those runs (printed
as "noise"): a candidate then passes where it moved no more than the baseline moves under
round-off perturbations of itself. The largest change of K runs is a sample's extreme:
another perturbation exceeds it with probability 1/(K + 1) per metric, hence the factor;
the count of metrics above 1 x the noise is printed. Take K >= 9: with 3 runs the physical
2-3 j_peak's spread read 0.014 m/s3, with 12 0.092.

Usage: .venv/bin/python tools/compare_drive.py --baseline DIR_OR_PLANT_FMU
           [--plant dist/DctPlant.fmu] [--controller FMU] [--levels 0 1] [--noise K]
           [--markdown FILE]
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
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from fmpy import read_model_description  # noqa: E402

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
# the parameters the noise runs perturb in turn (run k: parameter k mod 3 scaled by
# 1 + ceil(k/3) step), each far below what the solution resolves: the initial oil, pack and
# surface temperature and the initial engine speed (the initial state), the solver's
# relative tolerance (its step-size sequence)
NOISE_STEPS = (("init_T_oil", 1e-12), ("init_w_idle", 1e-13), ("solver_rtol", 1e-9))


def noise_start(base: Path, k: int) -> dict:
    """The start values of noise run k (k = 1, 2, ...)."""
    name, step = NOISE_STEPS[(k - 1) % len(NOISE_STEPS)]
    return {name: start_value(base, name) * (1.0 + (k + 2) // 3 * step)}


def run(plant: Path, controller: Path, level: int, extra_start: dict | None = None):
    sc = {**cl.scenario_from_file(DRIVE),
          "plant_start": {**cl.LEVELS[level], **(extra_start or {})}}
    t0 = time.perf_counter()
    log = cl.run_closed_loop(plant, controller, sc)
    wall = time.perf_counter() - t0
    return log, cl.shift_metrics(log), wall


def change(a, b) -> float:
    """|b - a| of two metric values; 0 where both are missing (None or NaN), inf where only
    one is."""
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return 0.0 if math.isnan(a) and math.isnan(b) else math.inf
    return abs(b - a)


def moved(name: str, a, b, noise: float = 0.0) -> tuple[float, bool]:
    """(relative change, within tolerance) of metric `name` from a to b; `noise` widens the
    tolerance to the change a round-off perturbation of the baseline makes (--noise)."""
    d = change(a, b)
    if d == 0.0 or math.isinf(d):
        return (0.0, d == 0.0)
    a = float(a)
    rel = d / abs(a) if a != 0.0 else math.inf
    return (rel, d <= max(REL * abs(a), TOLERANCE[name], noise))


def start_value(fmu: Path, name: str) -> float:
    """The start value of the FMU's variable `name` (its modelDescription's)."""
    md = read_model_description(str(fmu))
    var = next((v for v in md.modelVariables if v.name == name), None)
    if var is None or var.start is None:
        raise SystemExit(f"compare_drive: {fmu} has no start value for {name}")
    return float(var.start)


# a metric passes within this multiple of its noise (the largest change among K noise runs
# is a sample's extreme, not the spread's bound: a second round-off perturbation of the
# baseline exceeds the first K's largest change with probability 1/(K + 1) per metric)
NOISE_FACTOR = 2.0


def _noise_run(args) -> list:
    base, controller, level, perturbed = args
    return run(base, controller, level, perturbed)[1]


def noise_of(base: Path, controller: Path, level: int, metrics_a: list, runs: int) -> list:
    """Per shift and metric, the largest change among `runs` baseline runs with one of the
    NOISE_STEPS parameters perturbed (noise_start; run in parallel processes); None if a
    run's shift list differs."""
    jobs = [(base, controller, level, noise_start(base, k)) for k in range(1, runs + 1)]
    with ProcessPoolExecutor(max_workers=min(runs, os.cpu_count() or 1)) as pool:
        perturbed_metrics = list(pool.map(_noise_run, jobs))
    noise = [dict.fromkeys(TOLERANCE, 0.0) for _ in metrics_a]
    pairs = [(s["from"], s["to"]) for s in metrics_a]
    for sk in perturbed_metrics:
        if [(s["from"], s["to"]) for s in sk] != pairs:
            return None
        for nz, sa_k, sk_k in zip(noise, metrics_a, sk):
            for n in TOLERANCE:
                d = change(sa_k.get(n), sk_k.get(n))
                if not math.isinf(d):
                    nz[n] = max(nz[n], d)
    return noise


def compare_level(base: Path, cand: Path, controller: Path, level: int, lines: list[str],
                  noise_runs: int = 0):
    """Runs both plants on one level (and the baseline's noise runs); appends the markdown
    table; returns (ok, worst relative change over metrics above their floor, wall times)."""
    (log_a, sa, wall_a), (log_b, sb, wall_b) = (run(base, controller, level),
                                                run(cand, controller, level))
    noise = noise_of(base, controller, level, sa, noise_runs) if noise_runs else None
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
    if noise_runs and noise is None:
        lines.append("- a noise run of the baseline changed the shift list (no noise band)")
    names = list(TOLERANCE)
    lines.append("| shift | " + " | ".join(names) + " |")
    lines.append("|---|" + "---|" * len(names))
    worst = (0.0, "")
    above_noise = 0
    for i, (sa_k, sb_k) in enumerate(zip(sa, sb)):
        cells = []
        for n in names:
            a, b = sa_k.get(n), sb_k.get(n)
            nz = noise[i][n] if noise else 0.0
            rel, good = moved(n, a, b, NOISE_FACTOR * nz)
            ok &= good
            d = change(a, b)
            above_noise += bool(noise) and d > max(REL * abs(float(a or 0.0)), TOLERANCE[n], nz)
            if good and d > max(TOLERANCE[n], NOISE_FACTOR * nz) and rel > worst[0]:
                worst = (rel, f"{sa_k['from']}-{sa_k['to']} {n}")
            if not good:
                worst = (max(worst[0], rel), f"{sa_k['from']}-{sa_k['to']} {n} (FAILS)")
            cell = "n/a" if a is None or (isinstance(a, float) and math.isnan(a)) else \
                f"{float(a):.4g} → {float(b):.4g} ({100 * rel:+.3f} %)" if d else f"{float(a):.4g} ="
            if noise and nz > 0.0:
                cell += f" [noise {nz:.3g}]"
            cells.append(cell + ("" if good else " **FAIL**"))
        lines.append(f"| {sa_k['from']}-{sa_k['to']} @ {sa_k['t_cmd']:.2f} s | "
                     + " | ".join(cells) + " |")
    for sig in ("veh_v", "eng_speed", "dct_T_halfshaft"):
        if sig in log_a and sig in log_b and len(log_a[sig]) == len(log_b[sig]):
            dmax = float(abs(log_a[sig] - log_b[sig]).max())
            lines.append(f"\nmax |Δ {sig}| over the drive: {dmax:.3g}")
    if noise:
        lines.append(f"\nmetrics that moved more than the tolerance and the noise (but within "
                     f"{NOISE_FACTOR:g} x the noise): {above_noise}")
    floors = "the absolute floors and the noise" if noise else "the absolute floors"
    lines.append(f"\nworst relative change above {floors}: {100 * worst[0]:.3f} % "
                 f"({worst[1] or 'none'}); wall time {wall_a:.1f} s → {wall_b:.1f} s")
    return ok, worst[0], (wall_a, wall_b)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", required=True, type=Path)
    ap.add_argument("--plant", type=Path, default=cl.PLANT_FMU)
    ap.add_argument("--controller", type=Path)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1], choices=sorted(cl.LEVELS))
    ap.add_argument("--noise", type=int, default=0, metavar="K",
                    help="widen each tolerance to the largest change of K baseline runs "
                         "with init_T_oil, init_w_idle or solver_rtol perturbed by "
                         "1e-12, 1e-13 or 1e-9 relative (take K >= 9)")
    ap.add_argument("--markdown", type=Path, help="also write the tables to this file")
    args = ap.parse_args()
    base = args.baseline / "DctPlant.fmu" if args.baseline.is_dir() else args.baseline
    controller = args.controller
    if controller is None:
        beside = base.parent / "DctController.fmu"
        controller = beside if beside.exists() else cl.CONTROLLER_FMU
    lines = [f"Reference drive ({DRIVE.name}), controller {controller}: baseline plant {base} "
             f"against {args.plant}; a metric passes within {100 * REL:.1f} % relative or its "
             "absolute floor (tools/compare_drive.py TOLERANCE)"
             + (f" or {NOISE_FACTOR:g} x the largest change of {args.noise} round-off "
                "perturbations of the baseline (init_T_oil, init_w_idle, solver_rtol in turn "
                "x (1 + j 1e-12, 1e-13, 1e-9))." if args.noise else ".")]
    all_ok = True
    for level in args.levels:
        ok, _worst, _walls = compare_level(base, args.plant, controller, level, lines,
                                           args.noise)
        all_ok &= ok
    lines.append(f"\n{'PASS' if all_ok else 'FAIL'}")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
