"""Reset, threads, multiple instances, loading/unloading, memory.

Conformance items: RST-01, RST-02 (also 100 resets with flat memory), THR-01..THR-04, MI-01
(8 live instances with different parameters == 8 separate runs), MI-02 (two copies of the
library loaded with RTLD_GLOBAL, plus the controller when it is packed), INST-08 (1000
instantiate/free cycles with flat RSS). MI-03 (load/unload cycles) is test_load_unload.py.

All comparisons use every variable of the model, so they stay meaningful as the physics grows
(with the placeholder model outputs are constant; once the dut integrates, different
parameters give different trajectories and the tests check each instance keeps its own).
"""

from __future__ import annotations

import os
import shutil
import threading

import numpy as np
import psutil
import pytest

import fmpy
from fmi2capi import ERROR, OK, Fmi2Library, Instance, anon_bytes
from mdinfo import in_range_value
from smmodel import H, SC, build
from support import assert_bit_identical, forked, load_fmu
from test_state import drive, snapshot

N_STEPS = 400


def _param(md):
    return md.pick("Real", "parameter", "tunable", prefer=("eng_T_acc", "veh_C_rr"), ranged=True)


def _schedule(md):
    real_in = [v for v in md.inputs if v.type == "Real" and v.max is not None]
    return {50: [(v, in_range_value(v)) for v in real_in],
            200: [(v, v.start) for v in real_in]}


def _run(fmu, name="r", param_value=None, n=N_STEPS, inst=None):
    md = fmu.md
    if inst is None:
        inst = fmu.new(name)
    assert inst.setup(0.0) == OK
    if param_value is not None:
        assert inst.set(_param(md), param_value) == OK, inst.log
    assert inst.enter_init() == OK and inst.exit_init() == OK
    return drive(inst, md, n, _schedule(md))


# ---- RST ------------------------------------------------------------------------------------
def test_reset_run_equals_fresh_run_fmpy(dut_session):
    """RST-02 (fmpy): simulate via fmu_instance (terminate=False), reset, simulate again:
    bit-identical to a fresh instance; a run with changed parameters before the reset leaves
    no trace (start values restored, RST-01)."""
    from fmpy.fmi2 import FMU2Slave
    f = dut_session
    md = f.md
    p = _param(md)
    kw = dict(stop_time=0.2, output_interval=1e-3, timeout=600)
    fresh = fmpy.simulate_fmu(str(f.dir), **kw)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(f.dir), modelIdentifier=md.model_identifier,
                    instanceName="R")
    fmu.instantiate()
    try:
        r1 = fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, terminate=False,
                               start_values={p.name: in_range_value(p)}, **kw)
        fmu.reset()
        r2 = fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, terminate=False, **kw)
        fmu.reset()
        r3 = fmpy.simulate_fmu(str(f.dir), fmu_instance=fmu, terminate=False,
                               start_values={p.name: in_range_value(p)}, **kw)
    finally:
        fmu.freeInstance()
    assert_bit_identical(fresh, r2, "run after reset vs fresh run")
    assert_bit_identical(r1, r3, "same parameters before and after reset")


@forked(timeout=900)
def test_reset_loop_identical_and_flat_memory(dut):
    """RST-02: 100 reset + run cycles on one instance, each bit-identical to a fresh run;
    RSS flat (< 2 MB growth after warm-up)."""
    md = dut.md
    ref = _run(dut, "fresh", n=60)
    inst = dut.new("loop")
    first = _run(dut, inst=inst, n=60)
    assert_bit_identical(ref, first, "first run")
    mem0 = None
    for k in range(100):
        assert inst.reset() == OK
        got = _run(dut, inst=inst, n=60)
        assert_bit_identical(ref, got, f"run after reset no. {k + 1}")
        if k == 9:
            mem0 = anon_bytes()
    grown = anon_bytes() - mem0
    assert grown < 2 * 2**20, (f"anonymous resident memory grew by {grown / 2**20:.2f} MB "
                              "over 90 reset cycles")


@forked()
def test_reset_restores_start_values_keeps_states(dut):
    """RST-01: after Reset every exact variable is back at its start, setup is needed again
    (DoStep is illegal), and FMU states taken before the reset stay valid."""
    md = dut.md
    inst = build(dut, SC)
    p = _param(md)
    assert inst.set(p, in_range_value(p)) == OK
    for v in md.inputs:
        inst.set(v, in_range_value(v))
    drive(inst, md, 5)
    s, st = inst.get_state()
    t1 = inst.time
    before = drive(inst, md, 5)
    assert inst.reset() == OK
    assert inst.do_step(t1, H) == ERROR
    assert inst.reset() == OK
    assert inst.setup(0.0) == OK and inst.enter_init() == OK
    for v in md.variables:
        if v.causality in ("parameter", "input") and v.start is not None:
            s, x = inst.get(v)
            assert s == OK and x == (int(v.start) if v.type == "Boolean" else v.start), v.name
    assert inst.set_state(st) == OK, "an FMU state taken before Reset must stay valid"
    inst.time = t1
    assert_bit_identical(before, drive(inst, md, 5), "state from before the reset")


# ---- THR --------------------------------------------------------------------------------------
@forked(timeout=900)
def test_two_instances_in_two_threads(dut):
    """THR-01: two instances driven concurrently from two threads (ctypes releases the GIL
    during FMU calls) give the same results as sequential runs."""
    md = dut.md
    p = _param(md)
    vals = [p.start, in_range_value(p)]
    seq = [_run(dut, f"seq{i}", vals[i]) for i in range(2)]
    results = [None, None]
    barrier = threading.Barrier(2)
    errors = []

    def worker(i):
        try:
            inst = dut.new(f"thr{i}")
            barrier.wait()
            results[i] = _run(dut, inst=inst, param_value=vals[i])
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    for i in range(2):
        assert_bit_identical(seq[i], results[i], f"threaded instance {i}")


@forked()
def test_one_instance_from_changing_threads(dut):
    """THR-02: one instance called from a different thread for every step equals the
    single-thread run (no thread-local state bound to an instance)."""
    md = dut.md
    ref = _run(dut, "ref", n=100)
    inst = dut.new("hop")
    inst.setup(0.0)
    inst.enter_init()
    inst.exit_init()
    rows = []
    sched = _schedule(md)
    for k in range(100):
        def one():
            for v, x in sched.get(k, []):
                inst.set(v, x)
            assert inst.step(H) == OK
            rows.append(snapshot(inst, md))
        t = threading.Thread(target=one)
        t.start()
        t.join()
    assert_bit_identical(ref, np.array(rows), "thread-hopping instance")


@forked()
def test_concurrent_calls_do_not_corrupt_other_instances(dut):
    """THR-03: while one instance is hammered with calls from two threads, another instance
    stepped in a third thread is unaffected."""
    md = dut.md
    ref = _run(dut, "ref")
    victim = build(dut, SC, name="hammered")
    stop = threading.Event()

    def hammer():
        vrs = [v.vr for v in md.variables if v.type == "Real"]
        while not stop.is_set():
            victim.get_real(vrs)
            victim.get_status(0)

    hs = [threading.Thread(target=hammer) for _ in range(2)]
    for t in hs:
        t.start()
    out = []
    t = threading.Thread(target=lambda: out.append(_run(dut, "other")))
    t.start()
    t.join()
    stop.set()
    for h in hs:
        h.join()
    assert_bit_identical(ref, out[0], "instance run next to a hammered one")


@forked()
def test_fmu_starts_no_threads(dut):
    """THR-04: instantiate, simulate, state round trip, free: the process thread count never
    changes (nothing runs after FreeInstance)."""
    proc = psutil.Process()
    n0 = proc.num_threads()
    inst = build(dut, SC)
    drive(inst, dut.md, 20)
    assert proc.num_threads() == n0
    s, st = inst.get_state()
    inst.serialize(st)
    inst.free()
    assert proc.num_threads() == n0


# ---- MI ---------------------------------------------------------------------------------------
@forked(timeout=900)
def test_eight_live_instances_with_different_parameters(dut):
    """MI-01: 8 live instances with different values of a tunable parameter, stepped
    interleaved, each equal to a separate single-instance run."""
    md = dut.md
    p = _param(md)
    lo, hi = p.min, p.max
    values = [lo + (hi - lo) * k / 7.0 for k in range(8)]
    single = [_run(dut, f"single{k}", values[k], n=150) for k in range(8)]
    insts = [dut.new(f"multi{k}") for k in range(8)]
    for inst, val in zip(insts, values):
        assert inst.setup(0.0) == OK
        assert inst.set(p, val) == OK, inst.log
        assert inst.enter_init() == OK and inst.exit_init() == OK
    rows = [[] for _ in insts]
    sched = _schedule(md)
    for k in range(150):
        for i, inst in enumerate(insts):
            for v, x in sched.get(k, []):
                inst.set(v, x)
            assert inst.step(H) == OK
            rows[i].append(snapshot(inst, md))
    for i in range(8):
        assert_bit_identical(single[i], np.array(rows[i]), f"instance {i} ({p.name}={values[i]})")
    # each instance really kept its own parameter
    for inst, val in zip(insts, values):
        assert inst.get(p) == (OK, val)


@forked(timeout=900)
def test_library_loaded_twice_with_rtld_global(dut, tmp_path, all_fmus):
    """MI-02: two copies of the dut library (and the controller, when packed) loaded with
    RTLD_GLOBAL in one process: no symbol interference, each copy gives the normal results;
    a component of one copy is unknown to the other (ABI-07)."""
    md = dut.md
    ref = _run(dut, "ref", n=100)
    libs = []
    for k in range(2):
        d = tmp_path / f"copy{k}"
        shutil.copytree(dut.dir, d)
        so = d / "binaries" / "linux64" / f"{md.model_identifier}.so"
        libs.append(Fmi2Library(so, mode=os.RTLD_GLOBAL))
    others = []
    for fmu in all_fmus:
        if fmu.stem != md.model_identifier:
            others.append(load_fmu(fmu, tmp_path / f"other-{fmu.stem}", mode=os.RTLD_GLOBAL))
    insts = [Instance(lib, md.guid, name=f"g{k}", resource_uri=dut.resource_uri)
             for k, lib in enumerate(libs)]
    for inst in insts:
        assert inst.c, inst.log
    for o in others:
        oi = Instance(o.lib, o.guid, name="other", resource_uri=o.resource_uri)
        assert oi.c, oi.log
        oi.init()
        assert oi.step(H) == OK
        # the dut GUID is refused by the other model's library (no cross-talk)
        assert not Instance(o.lib, md.guid, resource_uri=o.resource_uri).c
        oi.free()
    for inst in insts:
        got = _run(dut, inst=inst, n=100)
        assert_bit_identical(ref, got, f"copy loaded with RTLD_GLOBAL ({inst.name})")
    assert libs[1].fmi2DoStep(insts[0].c, insts[0].time, H, 1) == ERROR, \
        "copy 2 accepted a component of copy 1"
    for inst in insts:
        inst.free()


@pytest.mark.slow
@forked(timeout=900)
def test_instantiate_free_cycles_flat_memory(dut):
    """INST-08 / SM-03: 1000 instantiate/init/step/free cycles without RSS growth."""
    def cycle():
        inst = Instance(dut.lib, dut.guid, name="cyc", resource_uri=dut.resource_uri)
        assert inst.c
        inst.init()
        assert inst.step(H) == OK
        s, st = inst.get_state()   # left for FreeInstance to free (SM-03)
        inst.free()

    for _ in range(100):
        cycle()
    mem0 = anon_bytes()
    for _ in range(1000):
        cycle()
    grown = anon_bytes() - mem0
    assert grown < 2 * 2**20, (f"anonymous resident memory grew by {grown / 2**20:.2f} MB "
                              "over 1000 instances")
