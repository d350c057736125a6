"""Sweeps of a design (dct_tools.design) on Dask distributed into a Parquet dataset.

    from dct_tools.design import load_design
    from dct_tools.sweep import run_sweep, read_results
    run_sweep(load_design("grid.toml"), "out/grid")            # LocalCluster, one worker a core
    run_sweep(design, "out/grid", scheduler="tcp://host:8786")  # an existing cluster
    table = read_results("out/grid")                            # pyarrow.Table

Each case is one closed-loop run through the native runner (dct-run) and gives one row per
commanded shift with the §6.1 metrics of closed_loop.shift_metrics (tools/shift_metrics.py, the
one implementation), the log's faults (shift_metrics.detect_faults), the wall time, both FMU
GUIDs and the git commit; a case without a shift gives one row with shift_index = -1, a case
that fails (an FMU error, a timeout, a lost worker) one row with its `error`, and the sweep goes
on. The FMUs and the runner binary are shipped to every worker once (scattered), written to the
worker's temp dir and loaded by one ``dct-run --serve`` process per worker, which extracts the
FMUs once. Cases are pure (the same case gives the same rows), so Dask's retry after a lost
worker is safe, and the task key is the case id, so a case never runs twice at once.

The output directory holds ``design.json`` (the design and its cases), ``cases/<case_id>.parquet``
(one file per finished Dask task, named by its first case: the rows of its cases, written
atomically as the results come; a serial sweep writes a file per case) and, at the end,
``sweep.parquet`` (all rows, by case and shift). ``resume=True`` runs only the cases that no
file holds (``done_cases``); without it a directory that already holds results is an error.
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

import closed_loop
import shift_metrics as sm

from . import CONTROLLER_FMU, PLANT_FMU, ROOT
from .design import Design, DesignError
from .runner import Runner, load_log, runner_binary, scenario_json

# columns that differ run to run (timing, where it ran); every other column is a pure
# function of the case
VOLATILE = ("wall_s", "runner_loop_s", "worker")

_TYPES = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string(),
          "list[str]": pa.string()}
SHIFT_COLUMNS = [(f.name, _TYPES[str(f.type)]) for f in dataclasses.fields(sm.Shift)]
EXTRA_COLUMNS = [("from", pa.int64()), ("to", pa.int64()), ("t_lock", pa.float64()),
                 ("flare_rpm", pa.float64()), ("j_peak_excl_50ms", pa.float64()),
                 ("tieup_fault", pa.bool_()), ("post_lock_p2p_rel", pa.float64()),
                 ("ctl_fault", pa.int64())]
CASE_COLUMNS = [("case_id", pa.string()), ("case_index", pa.int64()),
                ("shift_index", pa.int64()), ("n_shifts", pa.int64())]
TAIL_COLUMNS = [("log_faults", pa.string()), ("n_log_faults", pa.int64()),
                ("t_end", pa.float64()), ("error", pa.string()), ("wall_s", pa.float64()),
                ("runner_loop_s", pa.float64()), ("plant_guid", pa.string()),
                ("controller_guid", pa.string()), ("git_commit", pa.string()),
                ("worker", pa.string())]


def schema(design: Design) -> pa.Schema:
    seen, cols = set(), []
    for name, ty in (CASE_COLUMNS + [(f.name, pa.float64()) for f in design.factors]
                     + EXTRA_COLUMNS + SHIFT_COLUMNS + TAIL_COLUMNS):
        if name not in seen:
            seen.add(name)
            cols.append(pa.field(name, ty))
    return pa.schema(cols)


def git_commit() -> str:
    """`git describe --always --dirty --abbrev=40` of the project, or "unknown"."""
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"],
                              cwd=ROOT, capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ---- one case (runs on a worker) ------------------------------------------------------------
_WORKER: dict = {}


def _worker_runner(assets: dict) -> Runner:
    """The worker's dct-run --serve process over its own copies of the shipped FMUs (written
    and extracted once per worker process and asset set)."""
    if _WORKER.get("key") != assets["key"]:
        old = _WORKER.pop("runner", None)
        if old is not None:
            old.close()
        d = Path(tempfile.mkdtemp(prefix="dct-sweep-worker-"))
        paths = {}
        for name in ("plant", "controller", "runner"):
            p = d / assets["names"][name]
            p.write_bytes(assets[name])
            paths[name] = p
        paths["runner"].chmod(0o755)
        _WORKER.update(key=assets["key"], dir=d,
                       runner=Runner(paths["plant"], paths["controller"], paths["runner"]))
    return _WORKER["runner"]


def _value(x):
    if isinstance(x, list):
        return "; ".join(map(str, x))
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def run_case(case: dict, assets: dict) -> list[dict]:
    """Runs one case; its rows (one per commanded shift, or one with the error). Never raises
    for a failing case."""
    t0 = time.perf_counter()
    base = {"case_id": case["case_id"], "case_index": case["case_index"], **case["values"],
            "git_commit": assets["git_commit"],
            "worker": f"{platform.node()}:{os.getpid()}"}
    reply: dict = {}
    try:
        runner = _worker_runner(assets)
        out = Path(_WORKER["dir"]) / f"{case['case_id']}.npy"
        reply = runner.run(case["scenario"], out, timeout=case["timeout"], step=case["step"])
        log = load_log(out) if out.is_file() else None
        out.unlink(missing_ok=True)
        error = reply.get("error")
        rows = []
        if log is not None and len(log["time"]) > 1:
            faults = sm.detect_faults(log)
            tail = {"log_faults": "; ".join(f"{f.kind}: {f.detail} {f.t_begin:.3f}-"
                                            f"{f.t_end:.3f} s" for f in faults),
                    "n_log_faults": len(faults), "t_end": float(log["time"][-1])}
            shifts = closed_loop.shift_metrics(log)
            for k, s in enumerate(shifts):
                row = {**base, **{n: _value(v) for n, v in s.items()}, **tail,
                       "shift_index": k, "n_shifts": len(shifts)}
                rows.append(row)
            if not shifts:
                rows.append({**base, **tail, "shift_index": -1, "n_shifts": 0})
        if not rows:
            rows.append({**base, "shift_index": -1, "n_shifts": 0})
        for r in rows:
            r["error"] = error
    except Exception as e:  # noqa: BLE001 - any failure of the case is its error row
        rows = [{**base, "shift_index": -1, "n_shifts": 0, "error": f"{type(e).__name__}: {e}"}]
    wall = time.perf_counter() - t0
    for r in rows:
        r.update(wall_s=wall, runner_loop_s=reply.get("loop_s"),
                 plant_guid=reply.get("plant_guid"), controller_guid=reply.get("controller_guid"))
    return rows


def close_worker():
    """Ends the worker's runner process (for the serial mode and tests)."""
    r = _WORKER.pop("runner", None)
    if r is not None:
        r.close()
    d = _WORKER.pop("dir", None)
    if d is not None:
        shutil.rmtree(d, ignore_errors=True)
    _WORKER.clear()


atexit.register(close_worker)  # a worker's runner and FMU copies go with its process


# ---- the sweep (runs on the client) ---------------------------------------------------------
def _assets(plant_fmu, controller_fmu) -> dict:
    a = {"plant": Path(plant_fmu).read_bytes(), "controller": Path(controller_fmu).read_bytes(),
         "runner": runner_binary().read_bytes(), "git_commit": git_commit(),
         "names": {"plant": Path(plant_fmu).name, "controller": Path(controller_fmu).name,
                   "runner": "dct-run"}}
    h = hashlib.sha256()
    for k in ("plant", "controller", "runner"):
        h.update(a[k])
    a["key"] = h.hexdigest()
    return a


def _specs(design: Design) -> list[dict]:
    return [{**c, "scenario": scenario_json(design.scenario_of(c["values"])),
             "timeout": design.timeout, "step": design.step} for c in design.cases()]


def _write_batch(out: Path, sch: pa.Schema, results: list[list[dict]]) -> tuple[str, pa.Table]:
    """Writes the rows of a batch of finished cases (a Dask task's) as one Parquet file,
    atomically, named by its first case id; returns (file stem, table)."""
    rows = [r for case_rows in results for r in case_rows]
    cols = {f.name: [r.get(f.name) for r in rows] for f in sch}
    table = pa.Table.from_pydict(cols, schema=sch)
    stem = rows[0]["case_id"]
    final = out / "cases" / f"{stem}.parquet"
    tmp = final.with_suffix(".parquet.part")
    pq.write_table(table, tmp)
    os.replace(tmp, final)
    return stem, table


def done_cases(out) -> set[str]:
    """The ids of the cases whose rows the sweep in `out` holds (its cases/ files)."""
    cases_dir = Path(out) / "cases"
    if not cases_dir.is_dir():
        return set()
    return {c for p in cases_dir.glob("*.parquet")
            for c in pq.read_table(p, columns=["case_id"]).column("case_id").to_pylist()}


def _prepare(design: Design, out: Path, specs: list[dict], resume: bool) -> list[dict]:
    """The cases still to run; writes or checks design.json."""
    cases_dir = out / "cases"
    stored = out / "design.json"
    record = {"design": design.raw, "source": design.source,
              "cases": [{"case_id": s["case_id"], "values": s["values"]} for s in specs]}
    done = done_cases(out)
    if stored.is_file() or done:
        if not resume:
            raise DesignError(f"{out} already holds a sweep: --resume to run its missing "
                              f"cases, or choose another --out")
        try:
            old = json.loads(stored.read_text())
        except (OSError, ValueError) as e:
            raise DesignError(f"{stored}: cannot read it to resume: {e}") from None
        if [c["case_id"] for c in old.get("cases", [])] != [s["case_id"] for s in specs]:
            raise DesignError(f"{out}: the design's cases differ from those of the sweep "
                              f"there ({stored}): resume it with the same design")
    cases_dir.mkdir(parents=True, exist_ok=True)
    stored.write_text(json.dumps(record, indent=1))
    return [s for s in specs if s["case_id"] not in done]


def _progress(total, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="case", desc="sweep", smoothing=0.1)


def run_sweep(design: Design, out, scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, resume: bool = False, progress: bool = True,
              plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU, on_result=None) -> dict:
    """Runs the design's missing cases; returns {"cases", "ran", "failed", "wall_s",
    "first_result_s" (cluster start and the first batch), "out"}. `serial` runs them in this
    process (no Dask); otherwise on the cluster at `scheduler`, or on a LocalCluster of
    `workers` (default: one per core) single-threaded worker processes.
    `on_result(case_id, rows, client)` is called for each case once its batch is written."""
    out = Path(out)
    specs = _specs(design)
    pending = _prepare(design, out, specs, resume)
    sch = schema(design)
    assets = _assets(plant_fmu, controller_fmu)
    t0 = time.perf_counter()
    bar = _progress(len(pending), progress)
    failed = 0
    first = []
    tables: dict[str, pa.Table] = {}  # this run's files (by stem), as written

    def written(results, client=None):
        """A finished batch: its cases' rows (one list per case)."""
        nonlocal failed
        if not first:
            first.append(time.perf_counter() - t0)
        stem, table = _write_batch(out, sch, results)
        tables[stem] = table
        failed += sum(rows[0].get("error") is not None for rows in results)
        if bar is not None:
            bar.update(len(results))
        if on_result is not None:
            for rows in results:
                on_result(rows[0]["case_id"], rows, client)

    try:
        if serial:
            try:
                for s in pending:
                    written([run_case(s, assets)])
            finally:
                close_worker()
        elif pending:
            _run_dask(pending, assets, scheduler, workers, written)
    finally:
        if bar is not None:
            bar.close()
    table = read_results(out, tables)
    pq.write_table(table, out / "sweep.parquet")
    return {"cases": len(specs), "ran": len(pending), "failed": failed,
            "wall_s": time.perf_counter() - t0, "first_result_s": first[0] if first else None,
            "out": str(out)}


MAX_SUBMITS = 3  # a batch lost with its worker is run again, this often in all
# Cases per Dask task: up to MAX_BATCH, so that each worker still gets BATCHES_PER_WORKER
# tasks or more (a short sweep runs a case a task). A task costs the client ~10 ms of CPU
# (serialising the specs and the rows, the scheduler's bookkeeping), against ~0.15 s of
# worker CPU per single-upshift case: on a 2-core machine, where the client shares the cores
# with the workers, one case a task gave that share to the client.
MAX_BATCH = 8
BATCHES_PER_WORKER = 8


def run_cases(cases: list[dict], assets: dict) -> list[list[dict]]:
    """`run_case` for each case of a batch (a Dask task); the rows of each, in order."""
    return [run_case(c, assets) for c in cases]


def batch_size(n_cases: int, n_workers: int) -> int:
    """Cases per task for `n_cases` on `n_workers` (see MAX_BATCH)."""
    return max(1, min(MAX_BATCH, n_cases // (BATCHES_PER_WORKER * max(1, n_workers))))


def _lost_rows(s: dict, assets: dict, error: Exception) -> list[dict]:
    return [{"case_id": s["case_id"], "case_index": s["case_index"], **s["values"],
             "shift_index": -1, "n_shifts": 0, "git_commit": assets["git_commit"],
             "error": f"{type(error).__name__} (submitted {MAX_SUBMITS} times): {error}"}]


def _run_dask(pending, assets, scheduler, workers, written):
    from distributed import Client, LocalCluster, as_completed

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # inherited by the worker processes
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
    client = Client(scheduler or cluster)
    try:
        shipped = client.scatter(assets, broadcast=True)
        n_workers = len(client.scheduler_info().get("workers", {})) or workers or 1
        size = batch_size(len(pending), n_workers)
        batches = [pending[k:k + size] for k in range(0, len(pending), size)]
        # run_case never raises for a failing case, so an exception from a future is the
        # cluster's (a lost worker, KilledWorker, a future caught between event loops after
        # a worker's death): the cases are pure, so the batch is submitted again,
        # MAX_SUBMITS in all, and only then are its cases error rows
        tries: dict[str, int] = {}
        by_key: dict = {}

        def submit(batch):
            first = batch[0]["case_id"]
            n = tries[first] = tries.get(first, 0) + 1
            fut = client.submit(run_cases, batch, shipped,
                                key=f"dct-cases-{first}-{len(batch)}-{n}", pure=False)
            by_key[fut.key] = batch
            return fut

        done = as_completed([submit(b) for b in batches])
        for fut in done:
            batch = by_key.pop(fut.key)
            error = None
            try:
                results = fut.result()
            except Exception as e:  # noqa: BLE001 - see above
                error = e
            fut.release()
            if error is not None:
                if tries[batch[0]["case_id"]] < MAX_SUBMITS:
                    done.add(submit(batch))
                    continue
                results = [_lost_rows(s, assets, error) for s in batch]
            written(results, client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def read_results(out, known: dict[str, pa.Table] | None = None) -> pa.Table:
    """All rows of the sweep in `out` (its cases/ dataset), by case_index and shift_index.
    `known`: the contents of files by their stem (run_sweep's own, so that it reads back
    only the files of earlier runs)."""
    out = Path(out)
    known = known or {}
    parts = sorted((out / "cases").glob("*.parquet"))
    if not parts:
        stored = out / "sweep.parquet"
        if stored.is_file():
            return pq.read_table(stored)
        raise FileNotFoundError(f"{out}: no results (cases/*.parquet)")
    table = pa.concat_tables([known[p.stem] if p.stem in known else pq.read_table(p)
                              for p in parts])
    return table.sort_by([("case_index", "ascending"), ("shift_index", "ascending")])
