"""Sweeps (issue 19): the native runner against the Python master, a sweep on a 2-worker
LocalCluster against the same cases run serially, a worker killed mid-sweep, --resume after an
interrupted sweep, a failing case as a row, and each bad input of a design erroring clearly
before anything runs.

The cases are short: a rolling start in 1st (estimation-and-control §6.2) at 16 or 22 km/h with
one forced 1->2 upshift at 0.3 s, 1.6 s simulated (the shift takes about 0.75 s, the metrics'
window ends 0.5 s after the lock); about 0.25 s of wall time each.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import closed_loop
from dct_tools import ROOT
from dct_tools.design import DesignError, load_design
from dct_tools.runner import run_native
from dct_tools.sweep import VOLATILE, done_cases, read_results, run_sweep

CASE = 't_first = 0.3\nduration = 1.6\n'


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c, Client(c) as client:
        yield c, client


def design_file(tmp_path, text, name="design.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def rows_of(out):
    """Rows without the volatile columns, NaN made comparable."""
    rows = []
    for r in read_results(out).to_pylist():
        rows.append({k: ("nan" if isinstance(v, float) and math.isnan(v) else v)
                     for k, v in r.items() if k not in VOLATILE})
    return rows


def check_upshift_rows(rows, n_cases):
    assert sorted({r["case_index"] for r in rows}) == list(range(n_cases))
    for r in rows:
        assert r["error"] is None, r
        assert (r["from"], r["to"], r["n_shifts"]) == (1, 2, 1), r
        assert 0.3 < r["t_shift"] < 1.0 and r["E"] > 0, r
        assert r["plant_guid"].startswith("{") and r["controller_guid"].startswith("{")


def test_native_runner_equals_the_python_master(dct_run, plant_fmu_path, controller_fmu_path):
    """dct-run (the JSON scenario path, veh_grade, start values of both FMUs) gives the log of
    closed_loop.run_closed_loop value for value."""
    sc = {"duration": 0.8, "drv_selector": [(0.0, 1)], "drv_brake": [(0.0, 0.0)],
          "drv_pedal": [(0.0, 1.0), (0.001, 0.35)], "drv_shift_force": [(0.0, 1), (0.2, 2)],
          "veh_grade": [(0.0, 0.0), (0.8, 0.05)],
          "plant_start": closed_loop.rolling_start(18.0), "controller_start":
          {"ctl_adapt_enable": False}}
    ref = closed_loop.run_closed_loop(plant_fmu_path, controller_fmu_path, sc)
    nat = run_native(sc, plant_fmu_path, controller_fmu_path)
    assert ref["_error"] is None and nat["_error"] is None
    names = [n for n in ref if not n.startswith("_")]
    assert names == [n for n in nat if not n.startswith("_")]
    for n in names:
        np.testing.assert_allclose(nat[n], ref[n], rtol=1e-9, atol=1e-12, err_msg=n)
    assert nat["ctl_gear_tgt"][-1] == 2 and nat["ctl_shift_id"][-1] >= 1


def test_two_workers_give_the_serial_rows(dct_run, cluster, tmp_path):
    d = load_design(design_file(tmp_path, CASE + "[factors]\npedal = [0.2, 0.4]\n"
                                "v_kmh = [16, 22]\n"))
    serial = run_sweep(d, tmp_path / "serial", serial=True, progress=False)
    c, _client = cluster
    par = run_sweep(d, tmp_path / "dask", scheduler=c.scheduler_address, progress=False)
    assert serial["ran"] == par["ran"] == 4 and serial["failed"] == par["failed"] == 0
    a, b = rows_of(tmp_path / "serial"), rows_of(tmp_path / "dask")
    check_upshift_rows(a, 4)
    assert a == b
    # the factors reached the runs: the pedal changes the clutch energy
    assert len({r["E"] for r in a}) == 4
    workers = {r["worker"] for r in read_results(tmp_path / "dask").to_pylist()}
    assert len(workers) == 2, workers
    # the picture of it: one PNG for the 1->2 shifts, three panels of a 2 x 2 heat map
    from dct_tools.plot import plot_sweep
    import matplotlib.image
    (png,) = plot_sweep(tmp_path / "dask", x="pedal", y="v_kmh")
    assert png == tmp_path / "dask" / "sweep_12.png"
    img = matplotlib.image.imread(png)
    assert img.shape[1] > 1000 and img[..., :3].std() > 0.1
    with pytest.raises(ValueError, match="'speed' is not a factor of the sweep"):
        plot_sweep(tmp_path / "dask", x="speed", y="v_kmh")


def test_batched_tasks_give_the_serial_rows(dct_run, cluster, tmp_path, monkeypatch):
    """Several cases a Dask task (sweep.batch_size: 2 here, up to MAX_BATCH on a big sweep)
    give the rows of the same cases run serially, every case once, and the sweep's
    sweep.parquet (composed from the rows as written) holds what its case files hold."""
    from dct_tools import sweep
    assert sweep.batch_size(1281, 2) == sweep.MAX_BATCH
    assert sweep.batch_size(24, 2) == 1 and sweep.batch_size(0, 2) == 1
    monkeypatch.setattr(sweep, "BATCHES_PER_WORKER", 1)
    assert sweep.batch_size(4, 2) == 2
    d = load_design(design_file(tmp_path, CASE + "[factors]\npedal = [0.2, 0.4]\n"
                                "v_kmh = [16, 22]\n"))
    serial = run_sweep(d, tmp_path / "serial", serial=True, progress=False)
    c, _client = cluster
    par = run_sweep(d, tmp_path / "dask", scheduler=c.scheduler_address, progress=False)
    assert serial["ran"] == par["ran"] == 4 and par["failed"] == 0
    assert rows_of(tmp_path / "serial") == rows_of(tmp_path / "dask")
    import pyarrow.parquet as pq
    assert pq.read_table(tmp_path / "dask" / "sweep.parquet").equals(
        read_results(tmp_path / "dask"))
    # a file per task: two files of two cases each hold the four cases
    files = sorted((tmp_path / "dask" / "cases").glob("*.parquet"))
    assert [pq.read_table(f).num_rows for f in files] == [2, 2]
    assert done_cases(tmp_path / "dask") == {x["case_id"] for x in d.cases()}


def test_a_killed_worker_still_gives_every_case_once(dct_run, cluster, tmp_path):
    d = load_design(design_file(tmp_path, CASE + "[factors]\npedal = [0.2, 0.3, 0.4]\n"
                                "v_kmh = [16, 22]\n"))
    c, client = cluster
    killed = []

    def kill_one(case_id, rows, cl):
        if killed:
            return
        busy = {w: ks for w, ks in cl.processing().items() if ks}
        assert busy, "nothing in flight to kill"
        addr = sorted(busy)[0]
        pid = cl.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        killed.append((addr, pid, list(busy[addr])))

    res = run_sweep(d, tmp_path / "k", scheduler=c.scheduler_address, progress=False,
                    on_result=kill_one)
    assert killed and killed[0][2], "no worker was killed with a case in flight"
    rows = rows_of(tmp_path / "k")
    assert res["ran"] == 6 and res["failed"] == 0, [r["error"] for r in rows if r["error"]]
    assert sorted(r["case_id"] for r in rows) == sorted(x["case_id"] for x in d.cases())
    check_upshift_rows(rows, 6)
    client.wait_for_workers(2, timeout=60)


def test_resume_runs_only_the_missing_cases(dct_run, tmp_path):
    path = design_file(tmp_path, "t_first = 0.3\nduration = 2.0\n[factors]\n"
                       "pedal = [0.2, 0.4]\nv_kmh = [16, 22]\n")
    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, str(ROOT / "tools" / "sweep.py"), str(path),
                          "--out", str(out), "--serial", "--no-progress"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not list((out / "cases").glob("*.parquet")):
        assert p.poll() is None, p.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    p.kill()  # interrupted after its first case
    p.wait()
    p.stderr.close()
    done = done_cases(out)
    d = load_design(path)
    ids = [c["case_id"] for c in d.cases()]
    assert 1 <= len(done) < 4, "the sweep was not interrupted"
    with pytest.raises(DesignError, match="already holds a sweep: --resume"):
        run_sweep(d, out, serial=True, progress=False)
    ran = []
    res = run_sweep(d, out, serial=True, resume=True, progress=False,
                    on_result=lambda cid, rows, cl: ran.append(cid))
    assert sorted(ran) == sorted(set(ids) - done) and res["ran"] == len(ran)
    rows = rows_of(out)
    assert sorted(r["case_id"] for r in rows) == sorted(ids)
    check_upshift_rows(rows, 4)
    # nothing left to run: a second resume runs nothing
    assert run_sweep(d, out, serial=True, resume=True, progress=False)["ran"] == 0


def test_a_failing_case_is_a_row_with_its_error(dct_run, tmp_path):
    d = load_design(design_file(tmp_path, CASE + "timeout = 0.02\n[factors]\n"
                                "v_kmh = [16, 22]\n"))
    res = run_sweep(d, tmp_path / "t", serial=True, progress=False)
    rows = read_results(tmp_path / "t").to_pylist()
    assert res["ran"] == 2 and res["failed"] == 2 and len(rows) == 2
    for r in rows:
        assert "timeout" in r["error"] and r["shift_index"] == -1, r


@pytest.mark.parametrize("text, message", [
    ("[factors]\npedl = [0.2]\n", "unknown factor 'pedl'"),
    ("[factors]\n'plant.no_such' = [1.0]\n", "DctPlant has no variable 'no_such'"),
    ("[factors]\n'plant.clu1_mu_k' = [0.1, 2.0]\n",
     "level 2.0 sets DctPlant clu1_mu_k = 2.0, outside its declared range [0, 1]"),
    ("[factors]\nv_kmh = {min = 10, max = 300, levels = 3}\n",
     "factor 'v_kmh': level 300.0 sets DctPlant init_speed = 83.3"),
    ("[factors]\npedal = [1.5]\n", "factor 'pedal': level 1.5 outside [0.0, 1.0]"),
    ("[factors]\n'plant.veh_v' = [1.0]\n", "DctPlant veh_v is an output, not a parameter"),
    ("[factors]\n'controller.no_such' = [1.0]\n", "DctController has no variable 'no_such'"),
    ("design = 'lhs'\nsamples = 4\n[factors]\n'plant.init_T_oil' = {min = 200, max = 300}\n",
     "level 200.0 sets DctPlant init_T_oil = 200.0, outside its declared range [240, 420]"),
    ("design = 'halton'\n[factors]\npedal = [0.2]\n", "design 'halton' is none of"),
    ("[factors\npedal = [0.2]\n", "not a readable TOML design"),
])
def test_bad_designs_error_naming_what_is_wrong(tmp_path, text, message):
    with pytest.raises(DesignError, match=_escape(message)):
        load_design(design_file(tmp_path, text))


def _escape(s):
    import re
    return re.escape(s)


def test_bad_input_errors_before_anything_runs(tmp_path):
    out = tmp_path / "never"
    for args, message in [
        ([str(tmp_path / "missing.toml")], "cannot read the design file"),
        ([str(design_file(tmp_path, "{not json", "d.json"))], "not a readable JSON design"),
        ([str(design_file(tmp_path, "[factors]\n'plant.clu1_mu_k' = [7]\n"))],
         "outside its declared range"),
    ]:
        r = subprocess.run([sys.executable, str(ROOT / "tools" / "sweep.py"), *args,
                            "--out", str(out)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r
        assert "dct-sweep: error:" in r.stderr and message in r.stderr, r.stderr
        assert not out.exists()


def test_space_filling_designs_are_seeded_and_in_range(tmp_path):
    text = ("design = '{}'\nsamples = 8\nseed = 3\n[factors]\npedal = {{min = 0.1, max = 0.5}}\n"
            "gear = [1, 2]\n'plant.clu1_mu_k' = {{min = 0.11, max = 0.14}}\n")
    for kind in ("lhs", "sobol"):
        d1 = load_design(design_file(tmp_path, text.format(kind)))
        d2 = load_design(design_file(tmp_path, text.format(kind)))
        c1, c2 = d1.cases(), d2.cases()
        assert [c["values"] for c in c1] == [c["values"] for c in c2]
        assert len({c["case_id"] for c in c1}) == 8
        pedals = sorted(c["values"]["pedal"] for c in c1)
        assert 0.1 <= pedals[0] and pedals[-1] <= 0.5 and pedals[-1] - pedals[0] > 0.2
        assert {c["values"]["gear"] for c in c1} == {1.0, 2.0}
        if kind == "lhs":  # one sample in each eighth of the range
            assert sorted(int((p - 0.1) / 0.05) for p in pedals) == list(range(8))
        sc = d1.scenario_of(c1[0]["values"])
        assert sc["plant_start"]["clu1_mu_k"] == c1[0]["values"]["plant.clu1_mu_k"]
        assert json.dumps(sc)  # a JSON-able scenario for the runner
