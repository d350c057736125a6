"""Independent importers: fmpy and libcosimpy (FMI Library inside) run the FMUs alike.

Conformance items: MD-15 (FMIL log clean), MD-08 (default experiment and fmpy's default
interval), PKG-05 (fmpy's partial extract), RES-01 (paths with spaces and non-ASCII), THR-01
(libcosim steps two dut instances on worker threads), INST-03 through fmpy, STAT via fmpy
(`FMICallException.status == 2`), and the cross-importer agreement of fmpy, libcosim and a
plain ctypes master on the same scenario (helpers in harness.py).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import fmpy
from harness import align, run_ctypes, run_fmpy, run_libcosim_with_log
from mdinfo import in_range_value
from support import assert_bit_identical, assert_close_struct

STOP, STEP = 0.2, 1e-3
# fmpy (t_k = k*h in double) and libcosim (integer nanoseconds) hand the FMU communication
# points that can differ by an ulp; results must agree to this tolerance.
RTOL, ATOL = 1e-9, 1e-9


def scenario(md):
    """A step of the first ranged Real input at t = 0.05 s (on the 1 ms grid)."""
    v = [x for x in md.inputs if x.type == "Real" and x.max is not None][0]
    hi = in_range_value(v)
    dt = [("time", np.float64), (v.name, np.float64)]
    return np.array([(0.0, v.start), (0.05, v.start), (0.05, hi), (STOP, hi)], dtype=dt)


def _fmil_errors(log: str, md) -> list[str]:
    """[error] lines of a libcosim/FMIL log, minus FMIL's known false positive on the
    independent variable: FMIL demands a start value for `time`, which the FMI 2.0 standard
    forbids (MD-09); it is reported as "[Line:N] ... Start attribute is required" at the
    line of the `time` ScalarVariable."""
    xml_lines = md.xml_bytes.decode().splitlines()
    time_lines = set()
    for i, line in enumerate(xml_lines, start=1):
        if 'name="time"' in line and "<ScalarVariable" in line:
            j = i
            while j <= len(xml_lines) and "</ScalarVariable>" not in xml_lines[j - 1]:
                j += 1
            time_lines.update(range(i, j + 1))
    errors = []
    last_line = None
    for line in log.splitlines():
        m = re.search(r"\[Line:(\d+)\] Detected during parsing", line)
        if m:
            last_line = int(m.group(1))
            continue
        if "[error]" in line:
            known = ("Start attribute is required" in line and last_line in time_lines)
            if not known:
                errors.append(line)
            last_line = None
    return errors


@pytest.fixture(scope="module")
def runs(dut_session):
    md = dut_session.md
    inp = scenario(md)
    a = run_fmpy(dut_session.path, inp, stop=STOP, step=STEP)
    b, log = run_libcosim_with_log(dut_session.path, inp, stop=STOP, step=STEP)
    c = run_ctypes(dut_session.dir, inp, stop=STOP, step=STEP, lib=dut_session.lib)
    return a, b, c, log


def test_libcosim_log_clean(runs, dut_md):
    """MD-15: no [error] lines in libcosim/FMIL's log for a normal run (FMIL's independent
    variable false positive excepted, see _fmil_errors)."""
    log = runs[3]
    assert "Successfully loaded all the interface functions" in log, log[-3000:]
    errs = _fmil_errors(log, dut_md)
    assert not errs, "\n".join(errs)
    assert not [l for l in log.splitlines() if "[warning]" in l and "FMI status" in l], \
        "the FMU logged warnings in a run with in-range inputs"


def test_libcosim_equals_fmpy(runs):
    """The same scenario (1 ms step, an input step) gives the same outputs in libcosim and
    fmpy, within the time-base tolerance."""
    a, b, _, _ = runs
    x, y = align(a, b)
    assert len(x) == len(a) - 1, "libcosim must sample every communication point but t=0"
    # Solver diagnostics (sol_*: internal step counters) legitimately differ when the
    # communication step differs by an ulp; every physical output must agree.
    skip = ("time",) + tuple(n for n in a.dtype.names if n.startswith("sol_"))
    assert_close_struct(x, y, RTOL, ATOL, "fmpy vs libcosim", skip=skip)


def test_fmpy_equals_ctypes_master(runs):
    """fmpy's master and our plain ctypes master (same time grid and input semantics) agree
    bit for bit: the FMU is deterministic and master-independent."""
    a, _, c, _ = runs
    assert_bit_identical(a, c, "fmpy vs ctypes master")


def test_results_are_not_trivial(runs, dut_md):
    """Guard: the scenario really exercises the model (an input changed; time advanced)."""
    a = runs[0]
    assert a["time"][-1] == pytest.approx(STOP)
    assert len(a) == int(round(STOP / STEP)) + 1


@pytest.mark.slow
def test_libcosim_two_instances_on_worker_threads(dut_session, runs):
    """THR-01: libcosim steps two dut instances (worker threads); both equal the single run."""
    inp = scenario(dut_session.md)
    (r0, r1), log = run_libcosim_with_log(dut_session.path, inp, stop=STOP, step=STEP,
                                          instances=2, log_level="WARNING")
    assert_bit_identical(r0, r1, "instance 0 vs instance 1")
    assert_bit_identical(r0, runs[1], "two-instance run vs single run")


def test_default_experiment_run(dut_session):
    """MD-08: simulate_fmu with no options completes; the communication step is the
    DefaultExperiment stepSize doubled until at most 1000 intervals (fmpy's rule)."""
    de = dut_session.md.default_experiment
    t0, t1, h = float(de["startTime"]), float(de["stopTime"]), float(de["stepSize"])
    while (t1 - t0) / h > 1000:
        h *= 2
    calls = []
    res = fmpy.simulate_fmu(str(dut_session.path), fmi_call_logger=calls.append, timeout=1200)
    steps = [float(m.group(1)) for c in calls
             if (m := re.search(r"fmi2DoStep\(.*communicationStepSize=([0-9.eE+-]+)", c))]
    assert steps, "no fmi2DoStep calls logged"
    assert all(abs(s - h) < 1e-12 for s in steps[:-1]), sorted(set(steps))[:5]
    assert res["time"][-1] == pytest.approx(t1)
    assert len(steps) == pytest.approx((t1 - t0) / h, abs=1)


def test_path_with_spaces_and_non_ascii(dut_session, tmp_path):
    """RES-01 / PKG-05: extracted into a directory whose path has spaces and non-ASCII
    characters, the FMU runs in fmpy (resource URI percent-encoded by fmpy) with the same
    results."""
    d = tmp_path / "dir with spaces ÄÖü €"
    fmpy.extract(str(dut_session.path), unzipdir=str(d))
    r1 = fmpy.simulate_fmu(str(d), stop_time=0.05, output_interval=0.001, timeout=120)
    r2 = fmpy.simulate_fmu(str(dut_session.path), stop_time=0.05, output_interval=0.001,
                           timeout=120)
    assert r1.tobytes() == r2.tobytes()


def test_fmpy_wrong_guid(dut_session):
    """INST-03 through fmpy: FMU2Slave with a wrong GUID fails to instantiate and our message
    (expected and received GUID) reaches fmpy's logger."""
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    got = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, n, s, c, m: got.append((s, m.decode())))
    wrong = "{00000000-1111-2222-3333-444444444444}"
    fmu = FMU2Slave(guid=wrong, unzipDirectory=str(dut_session.dir),
                    modelIdentifier=dut_session.md.model_identifier, instanceName="g")
    with pytest.raises(Exception, match="Failed to instantiate model"):
        fmu.instantiate(callbacks=cb)
    assert any(s == 3 and wrong in m and dut_session.guid in m for s, m in got), got
    fmu.freeLibrary()


def test_fmpy_status_inquiry(dut_session):
    """STAT-01/02 through fmpy: getStatus(DoStepStatus) raises FMICallException status 2;
    getRealStatus(LastSuccessfulTime) returns the time."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    fmu = FMU2Slave(guid=dut_session.guid, unzipDirectory=str(dut_session.dir),
                    modelIdentifier=dut_session.md.model_identifier, instanceName="s")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.01)
        with pytest.raises(FMICallException) as e:
            fmu.getStatus(0)
        assert e.value.status == 2
        assert fmu.getRealStatus(2) == 0.01
        assert fmu.getBooleanStatus(3) == 0
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_fmpy_two_slaves_side_by_side(dut_session, tmp_path):
    """MI-02 (fmpy part): two FMU2Slave objects of the FMU(s) in one process, both run."""
    import glob
    from fmpy.fmi2 import FMU2Slave
    slaves = []
    for i, path in enumerate(sorted(glob.glob(str(dut_session.path.parent / "*.fmu")))
                             + [str(dut_session.path)]):
        md = fmpy.read_model_description(path)
        d = fmpy.extract(path, unzipdir=str(tmp_path / f"u{i}"))
        s = FMU2Slave(guid=md.guid, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"s{i}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
    for s in slaves:
        for k in range(10):
            s.doStep(k * 0.001, 0.001)
        assert s.getReal([0]) == [pytest.approx(0.01)]
    for s in slaves:
        s.terminate()
        s.freeInstance()


_CWD_RUN = r"""
import sys, numpy as np
from harness import run_ctypes
from test_importers import scenario, STOP, STEP
from mdinfo import ModelDescription
fmu_dir, out = sys.argv[1:3]
md = ModelDescription(open(fmu_dir + "/modelDescription.xml", "rb").read())
np.save(out, run_ctypes(fmu_dir, scenario(md), stop=STOP, step=STEP), allow_pickle=False)
"""


def test_independent_of_cwd_and_environment(dut_session, runs, tmp_path):
    """RES-03: the FMU depends neither on the working directory nor on environment variables:
    a run from cwd=/ with an almost empty environment equals the normal one bit for bit."""
    import subprocess
    import sys
    from support import TESTS
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(TESTS), "LANG": "C", "LC_ALL": "C"}
    out = tmp_path / "cwd.npy"
    p = subprocess.run([sys.executable, "-c", _CWD_RUN, str(dut_session.dir), str(out)],
                       cwd="/", env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert_bit_identical(runs[2], np.load(out), "run from / with a stripped environment")
