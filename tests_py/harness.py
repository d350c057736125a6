"""Run one FMU scenario through independent importers and get comparable results.

    run_fmpy(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None)
    run_libcosim(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None)
    run_libcosim_with_log(...) -> (result, log_text)
    run_ctypes(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None)

All return a numpy structured array with a `time` column (float64) followed by one column per
requested variable (default: every output), one row per communication point t_k = start + k*step
(k = 0 .. N for fmpy and ctypes; k = 1 .. N for libcosim, which has no sample before its first
step). Use `align(a, b)` to cut two results to their common time points.

`fmu` is the path of a .fmu (or of an extracted FMU directory for fmpy/ctypes).
`inputs` uses fmpy's input convention: a structured array whose first field is `time` and whose
other fields are input names; Reals are interpolated linearly, Integers/Booleans held, and a
repeated time point is a step change (fmpy.simulation.Input). All three masters apply the inputs
exactly the way fmpy does (they reuse fmpy's own interpolation), at the start of every
communication step. Keep input events on the step grid when comparing importers (fmpy shortens
a step to hit an event; libcosim cannot).
`parameters` is {name: value}, applied before initialization (start values).

libcosim runs in a subprocess (so its C++ logging can be captured and a crash cannot take the
caller down); its log is returned by run_libcosim_with_log.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


# ---- shared helpers ---------------------------------------------------------------------------
def _md(fmu):
    from mdinfo import ModelDescription
    p = Path(fmu)
    if p.is_dir():
        return ModelDescription((p / "modelDescription.xml").read_bytes())
    return ModelDescription.from_fmu(p)


def _columns(md, outputs):
    names = outputs if outputs is not None else [v.name for v in md.outputs]
    return [md.by_name[n] for n in names]


def _dtype(cols):
    m = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_}
    return [("time", np.float64)] + [(v.name, m[v.type]) for v in cols]


def n_steps(start, stop, step) -> int:
    n = int(round((stop - start) / step))
    assert abs(start + n * step - stop) <= 1e-9 * max(1.0, abs(stop)), \
        "stop - start must be a whole number of steps"
    return n


class InputTable:
    """fmpy's input semantics, evaluated with fmpy's own Input.interpolate."""

    def __init__(self, md, signals):
        from fmpy.simulation import Input
        self._interp = Input.interpolate
        self.items = []
        if signals is None:
            return
        self.t = np.asarray(signals[signals.dtype.names[0]], dtype=np.float64)
        for name in signals.dtype.names[1:]:
            v = md.by_name[name]
            discrete = not (v.type == "Real" and v.variability not in ("discrete", "tunable"))
            table = np.asarray(signals[name], dtype=np.float64).reshape(1, -1)
            self.items.append((v, table, discrete))

    def values(self, t, after_event=True):
        out = []
        for v, table, discrete in self.items:
            x, _ = self._interp(time=t, t=self.t, table=table, discrete=discrete,
                                after_event=after_event)
            x = float(np.asarray(x).ravel()[0])
            out.append((v, x if v.type == "Real" else (int(round(x)) if v.type == "Integer"
                                                        else bool(x))))
        return out


def align(a, b):
    """Rows of a and b at common time points (exact match within 1e-12)."""
    ta, tb = a["time"], b["time"]
    ia, ib = [], []
    j = 0
    for i, t in enumerate(ta):
        while j < len(tb) and tb[j] < t - 1e-12:
            j += 1
        if j < len(tb) and abs(tb[j] - t) <= 1e-12:
            ia.append(i)
            ib.append(j)
    return a[ia], b[ib]


# ---- fmpy ---------------------------------------------------------------------------------
def run_fmpy(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None, start=0.0,
             timeout=600, **kw):
    import fmpy
    md = _md(fmu)
    cols = _columns(md, outputs)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", start_time=start, stop_time=stop,
                            output_interval=step, input=inputs, start_values=parameters or {},
                            output=[v.name for v in cols], timeout=timeout, **kw)
    out = np.zeros(len(res), dtype=_dtype(cols))
    for name in out.dtype.names:
        out[name] = res[name]
    return out


# ---- ctypes (our own minimal master, same semantics as fmpy) ---------------------------------
def run_ctypes(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None, start=0.0,
               lib=None, instance=None):
    """A plain master loop through fmi2capi (t_k = start + k*step, like fmpy)."""
    from fmi2capi import OK, WARNING, Fmi2Library, Instance
    p = Path(fmu)
    tmp = None
    if not p.is_dir():
        tmp = tempfile.TemporaryDirectory()
        with zipfile.ZipFile(p) as z:
            z.extractall(tmp.name)
        p = Path(tmp.name)
    md = _md(p)
    cols = _columns(md, outputs)
    if instance is None:
        lib = lib or Fmi2Library(p / "binaries" / "linux64" / f"{md.model_identifier}.so")
        inst = Instance(lib, md.guid, name="harness", resource_uri=(p / "resources").as_uri())
        assert inst.c, inst.log
    else:
        inst = instance
    tab = InputTable(md, inputs)
    n = n_steps(start, stop, step)
    assert inst.setup(start, stop) == OK, inst.log
    for name, val in (parameters or {}).items():
        assert inst.set(md.by_name[name], val) in (OK, WARNING), inst.log
    assert inst.enter_init() == OK, inst.log
    for v, x in tab.values(start, after_event=False):
        assert inst.set(v, x) in (OK, WARNING), inst.log
    assert inst.exit_init() == OK, inst.log
    out = np.zeros(n + 1, dtype=_dtype(cols))
    by_type = {}
    for k, v in enumerate(cols):
        by_type.setdefault(v.type, []).append((k, v))
    getters = {"Real": inst.get_real, "Integer": inst.get_integer, "Boolean": inst.get_boolean}

    def sample(row, t):
        out["time"][row] = t
        for ty, items in by_type.items():
            s, vals = getters[ty]([v.vr for _, v in items])
            assert s == OK, inst.log
            for (_, v), x in zip(items, vals):
                out[v.name][row] = x

    sample(0, start)
    t = start
    for k in range(n):
        for v, x in tab.values(t):
            assert inst.set(v, x) in (OK, WARNING), inst.log
        t_next = start + (k + 1) * step
        s = inst.do_step(t, t_next - t)
        assert s in (OK, WARNING), (t, s, inst.log)
        t = t_next
        sample(k + 1, t)
    if instance is None:
        inst.terminate()
        inst.free()
    if tmp is not None:
        tmp.cleanup()
    return out


# ---- libcosim -----------------------------------------------------------------------------
def run_libcosim(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None,
                 timeout=900):
    return run_libcosim_with_log(fmu, inputs, stop, step, parameters, outputs, timeout)[0]


def run_libcosim_with_log(fmu, inputs=None, stop=1.0, step=1e-3, parameters=None, outputs=None,
                          timeout=900, log_level="TRACE", instances=1):
    """As run_libcosim, plus the captured log text. With instances=N > 1 the same scenario runs
    on N slaves of one execution (libcosim steps them on worker threads) and a list of N
    results is returned."""
    with tempfile.TemporaryDirectory(prefix="libcosim-run-") as d:
        d = Path(d)
        spec = {"fmu": str(Path(fmu).resolve()), "stop": stop, "step": step,
                "parameters": parameters or {}, "outputs": outputs, "log_level": log_level,
                "instances": instances}
        (d / "spec.json").write_text(json.dumps(spec))
        if inputs is not None:
            np.save(d / "inputs.npy", inputs, allow_pickle=False)
        env = dict(os.environ)
        env["PYTHONPATH"] = str(HERE) + os.pathsep + env.get("PYTHONPATH", "")
        p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "libcosim-worker",
                            str(d)], capture_output=True, text=True, timeout=timeout, env=env)
        log = p.stdout + p.stderr
        if p.returncode != 0:
            raise RuntimeError(f"libcosim worker failed ({p.returncode}):\n{log[-6000:]}")
        res = [np.load(d / f"result_{i}.npy", allow_pickle=False) for i in range(instances)]
        return (res[0] if instances == 1 else res), log


def _libcosim_worker(d: Path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    spec = json.loads((d / "spec.json").read_text())
    log_output_level(getattr(CosimLogLevel, spec["log_level"]))
    inputs = np.load(d / "inputs.npy") if (d / "inputs.npy").exists() else None
    md = _md(spec["fmu"])
    cols = _columns(md, spec["outputs"])
    tab = InputTable(md, inputs)
    step_ns = int(round(spec["step"] * 1e9))
    n = n_steps(0.0, spec["stop"], spec["step"])
    ex = CosimExecution.from_step_size(step_size=step_ns)
    slaves = [CosimLocalSlave(fmu_path=spec["fmu"], instance_name=f"fmu{i}")
              for i in range(spec["instances"])]
    idxs = [ex.add_local_slave(sl) for sl in slaves]
    assert all(i >= 0 for i in idxs), f"add_local_slave failed: {idxs}"
    obs = CosimObserver.create_last_value()
    assert ex.add_observer(obs)
    man = CosimManipulator.create_override()
    assert ex.add_manipulator(man)
    inits = {"Real": ex.real_initial_value, "Integer": ex.integer_initial_value,
             "Boolean": ex.boolean_initial_value}
    for idx in idxs:
        for name, val in spec["parameters"].items():
            v = md.by_name[name]
            assert inits[v.type](idx, v.vr, val), f"initial value {v.name}"
        for v, x in tab.values(0.0, after_event=False):
            assert inits[v.type](idx, v.vr, x), f"initial value {v.name}"
    setters = {"Real": man.slave_real_values, "Integer": man.slave_integer_values,
               "Boolean": man.slave_boolean_values}
    getters = {"Real": obs.last_real_values, "Integer": obs.last_integer_values,
               "Boolean": obs.last_boolean_values}
    by_type = {}
    for v in cols:
        by_type.setdefault(v.type, []).append(v)
    outs = [np.zeros(n, dtype=_dtype(cols)) for _ in idxs]
    for k in range(n):
        t = k * step_ns * 1e-9
        for v, x in tab.values(t):
            for idx in idxs:
                assert setters[v.type](idx, [v.vr], [x]), f"set {v.name}"
        assert ex.step(), f"libcosim step {k} failed"
        now = ex.status().current_time * 1e-9
        for idx, out in zip(idxs, outs):
            out["time"][k] = now
            for ty, vs in by_type.items():
                vals = getters[ty](idx, [v.vr for v in vs])
                for v, x in zip(vs, vals):
                    out[v.name][k] = x
    for i, out in enumerate(outs):
        np.save(d / f"result_{i}.npy", out, allow_pickle=False)
    del man, obs, slaves, ex


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "libcosim-worker":
        sys.path.insert(0, str(HERE))
        _libcosim_worker(Path(sys.argv[2]))
    else:
        sys.exit(__doc__)
