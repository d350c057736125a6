"""Console entry points (pyproject.toml): ``dct-sweep`` (also tools/sweep.py) and
``dct-closed-loop``.

    dct-sweep DESIGN --out DIR [--scheduler ADDRESS | --workers N | --serial] [--resume]
    dct-sweep plot DIR [--x F --y F] [--metrics j_peak,t_shift,E] [--prefix PATH]
    dct-closed-loop SCENARIO (.csv | .json) --out LOG.npy [--fmpy] [--record NAME,...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import CONTROLLER_FMU, PLANT_FMU


def _sweep_parser():
    p = argparse.ArgumentParser(
        prog="dct-sweep",
        description="Run a sweep design (TOML/JSON) of closed-loop shifts on Dask into a "
                    "Parquet dataset, or `dct-sweep plot DIR` its heat maps.")
    p.add_argument("design", help="design file (.toml or .json)")
    p.add_argument("--out", required=True, help="output directory (a Parquet dataset)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (default: a LocalCluster)")
    g.add_argument("--workers", type=int, metavar="N",
                   help="LocalCluster worker processes (default: one per core)")
    g.add_argument("--serial", action="store_true", help="run the cases in this process")
    p.add_argument("--resume", action="store_true",
                   help="run only the cases of DIR that have no results yet")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--plant", default=str(PLANT_FMU), help="DctPlant.fmu")
    p.add_argument("--controller", default=str(CONTROLLER_FMU), help="DctController.fmu")
    return p


def _plot_parser():
    p = argparse.ArgumentParser(prog="dct-sweep plot",
                                description="Heat maps / response surfaces of a sweep.")
    p.add_argument("dir", help="sweep output directory (or a .parquet file)")
    p.add_argument("--x", help="factor on the x axis (default: the first factor)")
    p.add_argument("--y", help="factor on the y axis (default: the second factor)")
    p.add_argument("--metrics", default="j_peak,t_shift,E",
                   help="comma-separated metric columns (default j_peak,t_shift,E)")
    p.add_argument("--prefix", help="output path prefix (default DIR/sweep_); one PNG a shift")
    return p


def sweep_main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    from .design import DesignError, load_design
    if argv and argv[0] == "plot":
        from .plot import plot_sweep
        a = _plot_parser().parse_args(argv[1:])
        try:
            paths = plot_sweep(a.dir, x=a.x, y=a.y, metrics=a.metrics.split(","),
                               prefix=a.prefix)
        except (ValueError, FileNotFoundError) as e:
            print(f"dct-sweep plot: error: {e}", file=sys.stderr)
            return 2
        for p in paths:
            print(p)
        return 0
    a = _sweep_parser().parse_args(argv)
    from .runner import RunnerError
    from .sweep import run_sweep
    try:
        design = load_design(a.design, a.plant, a.controller)
        summary = run_sweep(design, a.out, scheduler=a.scheduler, workers=a.workers,
                            serial=a.serial, resume=a.resume, progress=not a.no_progress,
                            plant_fmu=a.plant, controller_fmu=a.controller)
    except (DesignError, RunnerError, OSError) as e:
        print(f"dct-sweep: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


def closed_loop_main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="dct-closed-loop",
        description="One closed-loop run of both FMUs (native runner, or fmpy with --fmpy); "
                    "the log as .npy (numpy.load: one record per step), the §6.1 metrics of "
                    "each shift printed as JSON lines.")
    p.add_argument("scenario", help="scenarios/*.csv file or a .json scenario dict")
    p.add_argument("--out", help="log file (.npy)")
    p.add_argument("--fmpy", action="store_true", help="the Python master (closed_loop.py)")
    p.add_argument("--record", default="", help="extra plant outputs to log, comma-separated")
    a = p.parse_args(argv)
    import numpy as np

    import closed_loop
    from .runner import RunnerError, run_native
    path = Path(a.scenario)
    try:
        sc = (json.loads(path.read_text()) if path.suffix == ".json"
              else closed_loop.scenario_from_file(path))
        record = [r for r in a.record.split(",") if r]
        log = (closed_loop.run_closed_loop(scenario=sc, record=record) if a.fmpy
               else run_native(sc, record=record))
    except (OSError, ValueError, RunnerError) as e:
        print(f"dct-closed-loop: error: {e}", file=sys.stderr)
        return 2
    names = [n for n in log if not n.startswith("_")]
    if a.out:
        rec = np.rec.fromarrays([log[n] for n in names], names=names)
        np.save(a.out, rec)
    if len(log.get("time", ())) > 1:
        for s in closed_loop.shift_metrics(log):
            print(json.dumps({k: v for k, v in s.items() if k != "faults"}, default=float))
    if log["_error"]:
        print(f"dct-closed-loop: {log['_error']}", file=sys.stderr)
        return 1
    return 0
