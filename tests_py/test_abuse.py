"""Abuse suite (ctypes): illegal calls, bad arguments, NULLs, foreign pointers.

Conformance items: SM-01 (full function x state sweep), SM-03, SM-04, SM-05, SM-06, SM-07,
FN-01, INST-01..05/07/08, SETUP-01/02, INIT-01/02, VAR-01..06/08, STAT-01..05, CAP-01,
ABI-05 (NULL for every pointer argument), ABI-06 (process-global state untouched), ABI-07
(freed / random handles), LOG-03, LOG-05, RES-01/02, and a seeded random call-sequence test
against the Python model of SM-01 (smmodel.py).

Every illegal call must return fmi2Error (3), emit exactly one message in category
logStatusError with status 3 that names the function, and move the instance to Error (§0).
Each test body runs in a forked child (support.forked) so an FMU crash fails that test only.
"""

from __future__ import annotations

import ctypes
import math
import random
from ctypes import byref, c_char_p, c_int, c_size_t, c_void_p

import pytest

from fmi2capi import (
    DISCARD, ERROR, OK, WARNING, Callbacks, Instance, check_one_status_line, fmi2Boolean,
    fmi2Byte, fmi2CallbackFunctions, fmi2CoSimulation, fmi2DoStepStatus, fmi2Integer,
    fmi2LastSuccessfulTime, fmi2ModelExchange, fmi2PendingStatus, fmi2Real, fmi2Status,
    component_calls, fmi2String, fmi2Terminated, status_lines, vr_array,
)
from mdinfo import ModelDescription, in_range_value
from smmodel import (
    E, H, I, IM, SC, STATE_WORDS, STATES, T, Ctx, Reps, build, norm, ops_for, probe_state,
)
from conftest import GENERIC, session_fmu
from support import DIST, forked


# ---- parametrization of the SM-01 sweep (needs the model descriptions at collection) -----
def _md_or_none(model):
    try:
        return ModelDescription.from_fmu(DIST / f"{model}.fmu")
    except Exception:  # noqa: BLE001 - reported by the test itself
        return None


def pytest_generate_tests(metafunc):
    # one case per (FMU, operation of that FMU's variable kinds, state)
    if "sweep_case" in metafunc.fixturenames:
        cases = []
        for model in GENERIC:
            md = _md_or_none(model)
            if md is None:
                cases.append((model, f"dist/{model}.fmu missing", I))
                continue
            cases += [(model, op.name, st) for op in ops_for(md) for st in STATES]
        metafunc.parametrize("sweep_case", cases, ids=[f"{m}-{o}@{s}" for m, o, s in cases])


def assert_illegal(inst: Instance, status: int, fn_name: str, state_word: str | None = None):
    """§0: status 3 and exactly one logStatusError line naming the function (and state)."""
    assert status == ERROR, f"{fn_name}: expected fmi2Error, got {status}; log {inst.log}"
    r = check_one_status_line(inst.log, ERROR, must_contain=[fn_name])
    if state_word is not None:
        assert any(w in norm(r.message) for w in STATE_WORDS[state_word]), (
            f"the error message must name the current state {state_word}: {r}")
    return r


def assert_quiet_ok(inst: Instance, status: int, what: str):
    assert status == OK, f"{what}: expected fmi2OK, got {status}; log {[str(r) for r in inst.log]}"
    assert status_lines(inst.log) == [], f"{what}: OK call logged {[str(r) for r in inst.log]}"


# =============================================================================================
# SM-01: every function in every reachable state
# =============================================================================================
@forked()
def test_state_table(request, sweep_case):
    """SM-01 (+ STAT-05, CAP-01 (f)): status, one log line for illegal calls, next state."""
    model, op_name, state = sweep_case
    dut = session_fmu(request, model)
    request.addfinalizer(dut.free_all)
    ops = {o.name: o for o in ops_for(dut.md)}
    op = ops[op_name]
    ctx = Ctx(dut, Reps.of(dut.md))
    exp_status, exp_next = op.expect(state)

    def run():
        inst = build(dut, state)
        s = op.call(inst, ctx)
        return inst, s

    inst, s = run()
    assert s == exp_status, (f"{op_name} in {state}: expected status {exp_status}, got {s}; "
                             f"log {[str(r) for r in inst.log]}")
    if exp_status == ERROR:
        legal_somewhere = any(op.expect(st)[0] != ERROR for st in STATES)
        assert_illegal(inst, s, op.fn_name,
                       state_word=state if legal_somewhere and state != E else None)
    else:
        # OK, or Discard with loggingOn=False (logStatusDiscard is off, LOG-02)
        assert status_lines(inst.log) == [], [str(r) for r in inst.log]
    assert probe_state(lambda: run()[0]) == exp_next, f"{op_name} in {state}: wrong next state"


@forked()
@pytest.mark.parametrize("state", STATES)
def test_free_instance_in_every_state(dut, state):
    """SM-03: FreeInstance is safe in every state, frees the instance's FMU states too;
    afterwards the handle and those states are invalid (ABI-07)."""
    inst = build(dut, state)
    s, st = inst.get_state()
    assert s == OK
    inst.clear_log()
    dut.lib.fmi2FreeInstance(inst.c)
    inst.freed = True
    assert inst.log == [], "FreeInstance must not log"
    assert dut.lib.fmi2DoStep(inst.c, 0.0, H, 1) == ERROR
    assert dut.lib.fmi2Reset(inst.c) == ERROR
    other = build(dut, SC, name="other")
    s = other.set_state(st)
    assert_illegal(other, s, "fmi2SetFMUstate")


@forked()
def test_free_instance_null_is_ignored(dut):
    """SM-03: fmi2FreeInstance(NULL) does nothing."""
    dut.lib.fmi2FreeInstance(None)
    inst = build(dut, SC)
    assert inst.step(H) == OK


# =============================================================================================
# FN-01, INST-*
# =============================================================================================
def test_types_platform_and_version(dut):
    """FN-01: static strings "default" and "2.0", callable without an instance."""
    assert dut.lib.fmi2GetTypesPlatform() == b"default"
    assert dut.lib.fmi2GetVersion() == b"2.0"
    raw_tp = ctypes.cast(dut.lib.dll.fmi2GetTypesPlatform, ctypes.CFUNCTYPE(c_void_p))
    raw_v = ctypes.cast(dut.lib.dll.fmi2GetVersion, ctypes.CFUNCTYPE(c_void_p))
    assert raw_tp() == raw_tp() and raw_v() == raw_v(), "must be static strings"


@forked()
@pytest.mark.parametrize("name", [None, "", "   ", "\t\n"], ids=["NULL", "empty", "blanks", "ws"])
def test_instantiate_bad_name(dut, name):
    """INST-01: NULL/empty/whitespace instanceName -> NULL, logged through the logger."""
    inst = Instance(dut.lib, dut.guid, name=name, resource_uri=dut.resource_uri)
    assert not inst.c
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2Instantiate"])


@forked()
def test_instantiate_model_exchange(dut):
    """INST-02: fmuType ModelExchange -> NULL with a log line."""
    inst = Instance(dut.lib, dut.guid, fmu_type=fmi2ModelExchange,
                    resource_uri=dut.resource_uri)
    assert not inst.c
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2Instantiate"])
    inst = Instance(dut.lib, dut.guid, fmu_type=7, resource_uri=dut.resource_uri)
    assert not inst.c


@forked()
def test_instantiate_wrong_guid(dut):
    """INST-03: wrong GUID -> NULL; the line gives the expected and the received GUID."""
    wrong = "{00000000-0000-0000-0000-000000000000}"
    inst = Instance(dut.lib, wrong, resource_uri=dut.resource_uri)
    assert not inst.c
    r = check_one_status_line(inst.log, ERROR, must_contain=["fmi2Instantiate"])
    assert dut.guid in r.text and wrong in r.text, r


@forked()
def test_instantiate_null_guid(dut):
    """INST-03: NULL GUID -> NULL with a log line."""
    inst = Instance(dut.lib, None, resource_uri=dut.resource_uri)
    assert not inst.c
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2Instantiate"])


@forked()
def test_instantiate_null_functions(dut):
    """INST-04: functions == NULL -> NULL (and no crash)."""
    c = dut.lib.fmi2Instantiate(b"x", fmi2CoSimulation, dut.guid.encode(),
                                  dut.resource_uri.encode(), None, 0, 0)
    assert not c


@forked()
def test_instantiate_null_logger_works_and_never_logs(dut):
    """INST-04: logger NULL -> instance created; it runs and fails calls without crashing."""
    inst = dut.new(callbacks=Callbacks(logger=False, memory=False))
    assert inst.c
    inst.init()
    assert inst.step(H) == OK
    assert inst.do_step(99.0, H) == ERROR   # must not try to call a NULL logger
    assert inst.reset() == OK
    assert inst.setup(0.0) == OK


@forked()
def test_instantiate_copies_callbacks_and_name(dut):
    """INST-05: the callbacks struct and the name are copied; componentEnvironment is kept."""
    cb = Callbacks(env=0xC0FFEE)
    name_buf = ctypes.create_string_buffer(b"original-name")
    struct = fmi2CallbackFunctions()
    ctypes.memmove(byref(struct), byref(cb.struct), ctypes.sizeof(struct))
    c = dut.lib.fmi2Instantiate(name_buf, fmi2CoSimulation, dut.guid.encode(),
                                  dut.resource_uri.encode(), byref(struct), 0, 0)
    assert c
    try:
        other = Callbacks(env=0xBAD)
        ctypes.memmove(byref(struct), byref(other.struct), ctypes.sizeof(struct))
        ctypes.memset(name_buf, ord("X"), len(b"original-name"))
        assert dut.lib.fmi2DoStep(c, 0.0, H, 1) == ERROR  # illegal in Instantiated
        assert other.log == [], "the FMU read the caller's struct after fmi2Instantiate returned"
        assert len(cb.log) == 1
        assert cb.log[0].instance_name == "original-name"   # LOG-07
        assert cb.log[0].env == 0xC0FFEE                     # LOG-07
    finally:
        dut.lib.fmi2FreeInstance(c)


@forked()
def test_instantiate_distinct_independent_instances(dut):
    """INST-08: each call gives a distinct handle of an independent instance."""
    a = build(dut, SC, name="a")
    b = dut.new("b")
    assert a.c and b.c and a.c != b.c
    assert b.setup(0.0) == OK          # b is in Instantiated although a is in StepComplete
    assert a.step(H) == OK


@forked()
def test_instantiate_logging_on_flag(dut):
    """INST-07 / LOG-02: loggingOn=False: no logFmiCalls/logEvents lines for good calls;
    loggingOn=True: the calls are logged in logFmiCalls."""
    quiet = dut.new("quiet", logging_on=False)
    quiet.init()
    quiet.step(H)
    assert quiet.log == [], [str(r) for r in quiet.log]
    loud = dut.new("loud", logging_on=True)
    loud.init()
    loud.step(H)
    cats = {r.category for r in loud.log}
    assert "logFmiCalls" in cats, [str(r) for r in loud.log]


# =============================================================================================
# RES-01 / RES-02
# =============================================================================================
def _needs_resources(dut) -> bool:
    return (dut.dir / "resources").is_dir() and any((dut.dir / "resources").iterdir())


@forked()
def test_resource_location_forms(dut, tmp_path):
    """RES-01: file:///abs, file:/abs, file://localhost/abs, trailing slash, %-encoding."""
    import shutil
    import urllib.parse
    spaced = tmp_path / "dir with spaces é"
    shutil.copytree(dut.dir, spaced)
    res = spaced / "resources"
    res.mkdir(exist_ok=True)
    p = urllib.parse.quote(str(res))
    forms = [f"file://{p}", f"file://{p}/", f"file:{p}", f"file://localhost{p}",
             res.as_uri(), res.as_uri() + "/"]
    for uri in forms:
        inst = dut.new("res", resource_uri=uri)
        assert inst.c, f"fmi2Instantiate refused {uri!r}: {[str(r) for r in inst.log]}"
        inst.init()
        assert inst.step(H) == OK


@forked()
@pytest.mark.parametrize("uri", [None, "", "http://example.com/resources",
                                 "file:///nonexistent/dir/resources"],
                         ids=["NULL", "empty", "http", "missing"])
def test_resource_location_unusable(dut, uri):
    """RES-02: with resources needed, an unusable location -> NULL with a line naming the path;
    without resources, the argument is ignored."""
    inst = dut.new("res", resource_uri=uri)
    if _needs_resources(dut):
        assert not inst.c
        r = check_one_status_line(inst.log, ERROR, must_contain=["fmi2Instantiate"])
        if uri:
            assert uri.split("://")[-1].split("/")[0] in r.text or "resource" in r.text.lower()
    else:
        assert inst.c, f"the FMU has no resources but refused location {uri!r}: {inst.log}"
        inst.init()
        assert inst.step(H) == OK


# =============================================================================================
# SETUP / INIT
# =============================================================================================
NAN, INF = math.nan, math.inf


@forked()
@pytest.mark.parametrize("args", [
    (0, 0.0, NAN, 0, 0.0), (0, 0.0, INF, 0, 0.0), (0, 0.0, -INF, 0, 0.0),
    (0, 0.0, 0.0, 1, NAN), (0, 0.0, 0.0, 1, INF), (0, 0.0, 1.0, 1, 0.5),
    (1, 0.0, 0.0, 0, 0.0), (1, -1e-3, 0.0, 0, 0.0), (1, NAN, 0.0, 0, 0.0), (1, INF, 0.0, 0, 0.0),
], ids=["start-nan", "start-inf", "start-minf", "stop-nan", "stop-inf", "stop<start",
        "tol-0", "tol-neg", "tol-nan", "tol-inf"])
def test_setup_bad_arguments(dut, args):
    """SETUP-02: non-finite start/stop, stop < start, bad tolerance -> illegal call."""
    tol_def, tol, start, stop_def, stop = args
    inst = dut.new()
    s = dut.lib.fmi2SetupExperiment(inst.c, tol_def, tol, start, stop_def, stop)
    assert_illegal(inst, s, "fmi2SetupExperiment")


@forked()
def test_setup_undefined_values_are_ignored(dut):
    """SETUP-02: tolerance/stopTime are only checked when their *Defined flag is true."""
    inst = dut.new()
    s = dut.lib.fmi2SetupExperiment(inst.c, 0, NAN, 0.0, 0, NAN)
    assert_quiet_ok(inst, s, "SetupExperiment with undefined NaN tolerance/stop")


@forked()
def test_setup_last_call_wins(dut):
    """SETUP-01: repeated SetupExperiment in Instantiated, the last one wins."""
    inst = dut.new()
    assert inst.setup(1.0, stop=5.0) == OK
    assert inst.setup(2.0) == OK
    assert inst.enter_init() == OK and inst.exit_init() == OK
    assert inst.get_real([dut.md.time.vr]) == (OK, [2.0])
    assert inst.do_step(2.0, 0.01) == OK
    assert inst.do_step(2.01, 4.0) == OK   # the stop time 5 of the first call is gone


@forked()
def test_enter_init_without_setup_warns(dut):
    """INIT-01: no SetupExperiment -> start 0, no stop time, fmi2Warning with one line."""
    inst = dut.new()
    s = inst.enter_init()
    assert s == WARNING
    check_one_status_line(inst.log, WARNING)
    inst.clear_log()
    assert inst.exit_init() == OK
    assert inst.get_real([dut.md.time.vr]) == (OK, [0.0])
    assert inst.do_step(0.0, 0.1) == OK


@forked()
def test_exit_init_computes_outputs(dut):
    """INIT-02 / VAR-09: after ExitInitializationMode every Real output is finite and
    time equals the start time."""
    inst = dut.new()
    inst.init(start=0.25)
    outs = [v for v in dut.md.outputs if v.type == "Real"]
    s, vals = inst.get_real([v.vr for v in outs])
    assert s == OK
    bad = [(v.name, x) for v, x in zip(outs, vals) if not math.isfinite(x)]
    assert not bad, bad
    assert inst.get_real([dut.md.time.vr]) == (OK, [0.25])


# =============================================================================================
# SM-04 .. SM-07
# =============================================================================================
def _all_values(inst, md):
    vals = {}
    for ty, getter in (("Real", inst.get_real), ("Integer", inst.get_integer),
                       ("Boolean", inst.get_boolean)):
        vs = md.select(type=ty)
        if vs:
            s, x = getter([v.vr for v in vs])
            assert s == OK, inst.log
            vals.update({v.name: val for v, val in zip(vs, x)})
    return vals


def _bad_third(md, kind):
    reps = Reps.of(md)
    if kind == "unknown-vr":
        return md.unused_vr(), 1.0
    if kind == "nan":
        return reps.real_in.vr, NAN
    if kind == "output":
        return reps.real_out.vr, 1.0
    if kind == "param-out-of-range":
        v = reps.real_tunable
        return v.vr, v.max + abs(v.max) + 1.0


@forked()
@pytest.mark.parametrize("kind", ["unknown-vr", "nan", "output", "param-out-of-range"])
def test_partially_invalid_set_changes_nothing(dut, kind):
    """SM-04 / VAR-04: a SetReal whose 3rd entry is invalid sets none of the values; after
    SetFMUstate back to the saved state the run continues exactly like an untouched one."""
    md = dut.md
    real_inputs = [v for v in md.inputs if v.type == "Real"][:2]
    assert len(real_inputs) == 2
    inst = build(dut, SC)
    s, saved = inst.get_state()
    before = _all_values(inst, md)
    bad_vr, bad_val = _bad_third(md, kind)
    vrs = [v.vr for v in real_inputs] + [bad_vr]
    vals = [in_range_value(v) for v in real_inputs] + [bad_val]
    inst.clear_log()
    s = inst.set_real(vrs, vals)
    assert_illegal(inst, s, "fmi2SetReal")
    after = _all_values(inst, md)   # Get* stays allowed in Error (SM-01 (b))
    changed = {k: (before[k], after[k]) for k in before if before[k] != after[k]
               and not (isinstance(before[k], float) and math.isnan(before[k]))}
    assert not changed, f"illegal SetReal changed values: {changed}"
    assert inst.set_state(saved) == OK
    ref = build(dut, SC, name="ref")
    for k in range(5):
        assert inst.step(H) == OK and ref.step(H) == OK
    assert _all_values(inst, md) == _all_values(ref, md)


@forked()
def test_recover_from_error_by_set_fmu_state(dut):
    """SM-05: Error in StepComplete, SetFMUstate(saved) -> continue; identical results to an
    uninterrupted run."""
    md = dut.md
    inst = build(dut, SC)
    ref = build(dut, SC, name="ref")
    s, saved = inst.get_state()
    assert inst.do_step(inst.time + 0.5, H) == ERROR
    assert inst.step(H) == ERROR              # really in Error
    inst.time = H
    assert inst.set_state(saved) == OK
    for _ in range(20):
        assert inst.step(H) == OK and ref.step(H) == OK
    assert _all_values(inst, md) == _all_values(ref, md)


@forked()
def test_recover_from_error_by_reset(dut):
    """SM-05 / RST-01: Error -> Reset -> Instantiated; a new run equals a fresh instance's."""
    md = dut.md
    inst = build(dut, E)
    assert inst.reset() == OK
    inst.init()
    fresh = dut.new("fresh").init()
    for _ in range(20):
        assert inst.step(H) == OK and fresh.step(H) == OK
    assert _all_values(inst, md) == _all_values(fresh, md)


@forked()
def test_get_after_set_without_step(dut):
    """SM-06: in StepComplete a Get after a Set (no DoStep between) returns OK with the values
    of the last communication point (no direct feedthrough)."""
    md = dut.md
    inst = build(dut, SC)
    outs = md.outputs
    before = {v.name: inst.get(v) for v in outs}
    for v in md.inputs:
        assert inst.set(v, in_range_value(v)) == OK, (v.name, inst.log)
    after = {v.name: inst.get(v) for v in outs}
    assert before == after


@forked()
def test_terminate_keeps_values_readable(dut):
    """SM-07: Terminate -> Terminated; values stay readable with their final values; DoStep is
    illegal afterwards."""
    md = dut.md
    inst = build(dut, SC)
    for _ in range(3):
        inst.step(H)
    before = _all_values(inst, md)
    assert inst.terminate() == OK
    assert _all_values(inst, md) == before
    inst.clear_log()
    assert_illegal(inst, inst.do_step(inst.time, H), "fmi2DoStep", state_word=T)


# =============================================================================================
# VAR-*
# =============================================================================================
GETSET = ["fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
          "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString"]


@forked()
@pytest.mark.parametrize("fn", GETSET)
def test_zero_count_is_ok_with_nulls(dut, fn):
    """VAR-01: nvr == 0 -> OK without touching vr or value (both NULL here)."""
    inst = build(dut, SC)
    s = dut.lib[fn](inst.c, None, 0, None)
    assert_quiet_ok(inst, s, f"{fn} with nvr=0")
    assert inst.step(H) == OK


@forked()
@pytest.mark.parametrize("fn", GETSET)
@pytest.mark.parametrize("which", ["vr", "value"])
def test_null_arrays_with_count(dut, fn, which):
    """VAR-02 / ABI-05: vr or value NULL with nvr > 0 -> illegal call."""
    md = dut.md
    ty = fn.replace("fmi2Get", "").replace("fmi2Set", "")
    v = (md.pick(ty, "input") or md.pick(ty, "output") or md.pick(ty, "parameter")
         or md.time)
    vr = vr_array([v.vr])
    ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean,
             "String": fmi2String}[ty]
    val = (ctype * 1)()
    inst = build(dut, SC)
    s = dut.lib[fn](inst.c, None if which == "vr" else vr, 1, None if which == "value" else val)
    assert_illegal(inst, s, fn)


@forked()
@pytest.mark.parametrize("fn", GETSET)
def test_unknown_value_reference(dut, fn):
    """VAR-03: unknown value reference -> illegal call naming the value reference."""
    bad = dut.md.unused_vr()
    ty = fn.replace("fmi2Get", "").replace("fmi2Set", "")
    ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean,
             "String": fmi2String}[ty]
    val = (ctype * 1)(*([b"x"] if ty == "String" else [0]))
    inst = build(dut, SC)
    s = dut.lib[fn](inst.c, vr_array([bad]), 1, val)
    assert_illegal(inst, s, fn)
    assert str(bad) in inst.log[0].text, f"the message must name value reference {bad}"


@forked()
@pytest.mark.parametrize("fn,vtype", [("fmi2GetInteger", "Real"), ("fmi2GetReal", "Integer"),
                                      ("fmi2GetBoolean", "Real"), ("fmi2SetInteger", "Real"),
                                      ("fmi2SetReal", "Boolean"), ("fmi2SetBoolean", "Integer")])
def test_wrong_base_type(dut, fn, vtype):
    """VAR-03: a value reference of another base type -> illegal call naming it."""
    v = dut.md.pick(vtype, "input") or dut.md.pick(vtype, "output")
    assert v is not None
    ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[
        fn.replace("fmi2Get", "").replace("fmi2Set", "")]
    inst = build(dut, SC)
    s = dut.lib[fn](inst.c, vr_array([v.vr]), 1, (ctype * 1)())
    assert_illegal(inst, s, fn)
    assert str(v.vr) in inst.log[0].text, f"the message must name value reference {v.vr}"


@forked()
@pytest.mark.parametrize("value", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("cls", ["input", "tunable-parameter"])
def test_set_real_non_finite(dut, value, cls):
    """VAR-05: NaN/Inf -> illegal call."""
    reps = Reps.of(dut.md)
    v = reps.real_in if cls == "input" else reps.real_tunable
    inst = build(dut, SC)
    assert_illegal(inst, inst.set(v, value), "fmi2SetReal")


@forked()
def test_set_input_out_of_range_warns_once_per_variable(dut):
    """VAR-05: a finite input value outside [min, max] is accepted with fmi2Warning, logged once
    per variable per run; LOG-04: a non-OK return always comes with exactly one line.
    After Reset (a new run) the warning comes again."""
    ranged = [v for v in dut.md.inputs if v.type == "Real" and v.max is not None]
    assert len(ranged) >= 2
    a, b = ranged[:2]
    inst = build(dut, SC)
    s = inst.set(a, a.max + 1.0)
    assert s == WARNING, (s, inst.log)
    r = check_one_status_line(inst.log, WARNING)
    assert a.name in r.text, f"the warning must name the variable: {r}"
    inst.clear_log()
    assert inst.step(H) == OK, inst.log
    for k in range(3):  # the same variable again, same run: no second line (VAR-05) ...
        s = inst.set(a, a.max + 2.0 + k)
        assert status_lines(inst.log) == [], (
            f"VAR-05: out-of-range warning for {a.name} logged more than once per run: "
            f"{[str(x) for x in inst.log]}")
        # ... and since a non-OK return needs exactly one line (LOG-04), the repeat is OK
        assert s == OK, f"repeat out-of-range set returned {s} without a log line (LOG-04)"
        assert inst.step(H) == OK
    s = inst.set(b, b.max + 1.0)   # another variable: its own warning
    assert s == WARNING
    check_one_status_line(inst.log, WARNING)
    # new run after Reset: warns again
    assert inst.reset() == OK
    inst.init()
    inst.clear_log()
    assert inst.set(a, a.max + 1.0) == WARNING
    check_one_status_line(inst.log, WARNING)


@forked()
@pytest.mark.parametrize("state", [I, IM, SC])
def test_set_parameter_out_of_range_is_illegal(dut, state):
    """Out-of-range PARAMETER values are an illegal call (3), not clamped."""
    reps = Reps.of(dut.md)
    v = reps.real_tunable if state == SC else reps.real_fixed
    inst = build(dut, state)
    assert_illegal(inst, inst.set(v, v.max * 2 + 1.0), "fmi2SetReal")
    iv = reps.int_tunable if state == SC else reps.int_fixed
    if iv is not None and iv.max is not None:
        inst = build(dut, state)
        assert_illegal(inst, inst.set(iv, int(iv.max) + 1), "fmi2SetInteger")


@forked()
def test_boolean_any_nonzero_is_true_and_get_writes_0_or_1(dut):
    """VAR-06: SetBoolean treats non-zero as true; GetBoolean writes only 0 or 1."""
    bools = dut.md.select(type="Boolean")
    settable = [v for v in bools if v.settable_in(SC)]
    inst = build(dut, SC)
    for v in settable:
        for raw in (2, -1, 0x100):
            assert inst.set_boolean([v.vr], [raw]) == OK, inst.log
            buf = (fmi2Boolean * 1)(77)
            assert dut.lib.fmi2GetBoolean(inst.c, vr_array([v.vr]), 1, buf) == OK
            assert buf[0] == 1, f"{v.name}: set {raw}, got {buf[0]}"
    buf = (fmi2Boolean * len(bools))(*([77] * len(bools)))
    assert dut.lib.fmi2GetBoolean(inst.c, vr_array([v.vr for v in bools]), len(bools), buf) == OK
    assert set(buf) <= {0, 1}, list(buf)


@forked()
def test_get_time(dut):
    """VAR-08: GetReal(time) is the instance time (also in InitializationMode)."""
    inst = dut.new()
    inst.setup(0.5)
    inst.enter_init()
    assert inst.get_real([dut.md.time.vr]) == (OK, [0.5])
    inst.exit_init()
    t = 0.5
    for h in (0.001, 0.002, 0.0005):
        assert inst.do_step(t, h) == OK
        t = t + h
        assert inst.get_real([dut.md.time.vr]) == (OK, [t])


# =============================================================================================
# STAT-*, CAP-01
# =============================================================================================
@forked()
@pytest.mark.parametrize("logging_on", [False, True])
def test_status_discard_leaves_value_untouched(dut, logging_on):
    """STAT-01: GetStatus(DoStepStatus) and GetStringStatus(PendingStatus) return Discard and
    leave the value untouched; logged only with debug logging on (logStatusDiscard)."""
    inst = build(dut, SC, logging_on=logging_on)
    inst.clear_log()
    v = fmi2Status(-77)
    assert dut.lib.fmi2GetStatus(inst.c, fmi2DoStepStatus, byref(v)) == DISCARD
    assert v.value == -77
    if logging_on:
        check_one_status_line(inst.log, DISCARD)
    else:
        assert status_lines(inst.log) == []
    inst.clear_log()
    sv = fmi2String(b"sentinel")
    assert dut.lib.fmi2GetStringStatus(inst.c, fmi2PendingStatus, byref(sv)) == DISCARD
    assert sv.value == b"sentinel"
    assert inst.step(H) == OK   # STAT-05: state unchanged


@forked()
def test_last_successful_time_and_terminated(dut):
    """STAT-02 / STAT-03: LastSuccessfulTime == instance time; Terminated flag false (the dut
    never requests termination), in StepComplete and in Terminated."""
    inst = build(dut, SC)
    for _ in range(4):
        inst.step(0.0025)
    t = H + 0.0025 + 0.0025 + 0.0025 + 0.0025
    assert inst.get_real_status(fmi2LastSuccessfulTime) == (OK, t)
    assert inst.get_boolean_status(fmi2Terminated) == (OK, 0)
    assert inst.terminate() == OK
    assert inst.get_real_status(fmi2LastSuccessfulTime) == (OK, t)
    assert inst.get_boolean_status(fmi2Terminated) == (OK, 0)


OTHER_PAIRS = ([("fmi2GetStatus", k) for k in (1, 2, 3)]
               + [("fmi2GetRealStatus", k) for k in (0, 1, 3)]
               + [("fmi2GetIntegerStatus", k) for k in (0, 1, 2, 3)]
               + [("fmi2GetBooleanStatus", k) for k in (0, 1, 2)]
               + [("fmi2GetStringStatus", k) for k in (0, 2, 3)])
STAT_CTYPE = {"fmi2GetStatus": fmi2Status, "fmi2GetRealStatus": fmi2Real,
              "fmi2GetIntegerStatus": fmi2Integer, "fmi2GetBooleanStatus": fmi2Boolean,
              "fmi2GetStringStatus": fmi2String}


@forked()
@pytest.mark.parametrize("fn,kind", OTHER_PAIRS, ids=[f"{f[7:]}-{k}" for f, k in OTHER_PAIRS])
def test_status_other_pairs_discard(dut, fn, kind):
    """STAT-04: every other (function, kind) pair returns Discard, no state change."""
    inst = build(dut, SC)
    v = STAT_CTYPE[fn]()
    assert dut.lib[fn](inst.c, kind, byref(v)) == DISCARD
    assert status_lines(inst.log) == []
    assert inst.step(H) == OK


@forked()
@pytest.mark.parametrize("fn", list(STAT_CTYPE))
@pytest.mark.parametrize("kind", [-1, 4, 1000])
def test_status_bad_kind(dut, fn, kind):
    """STAT-04: a kind outside 0..3 is an illegal call."""
    inst = build(dut, SC)
    v = STAT_CTYPE[fn]()
    assert_illegal(inst, dut.lib[fn](inst.c, kind, byref(v)), fn)


@forked()
@pytest.mark.parametrize("fn", list(STAT_CTYPE))
def test_status_null_value(dut, fn):
    """STAT-04 / ABI-05: NULL value pointer is an illegal call."""
    inst = build(dut, SC)
    kind = {"fmi2GetStatus": 0, "fmi2GetRealStatus": 2, "fmi2GetIntegerStatus": 0,
            "fmi2GetBooleanStatus": 3, "fmi2GetStringStatus": 1}[fn]
    assert_illegal(inst, dut.lib[fn](inst.c, kind, None), fn)


@forked()
@pytest.mark.parametrize("fn,flag", [
    ("fmi2SetRealInputDerivatives", "canInterpolateInputs"),
    ("fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder"),
    ("fmi2GetDirectionalDerivative", "providesDirectionalDerivative"),
])
def test_capability_stubs(dut, fn, flag):
    """CAP-01: disabled capabilities -> fmi2Error with a line naming the flag; Error state."""
    reps = Reps.of(dut.md)
    inst = build(dut, SC)
    vr = vr_array([reps.real_in.vr])
    if fn == "fmi2GetDirectionalDerivative":
        s = dut.lib[fn](inst.c, vr_array([reps.real_out.vr]), 1, vr, 1, (fmi2Real * 1)(1.0),
                          (fmi2Real * 1)())
    else:
        s = dut.lib[fn](inst.c, vr, 1, (fmi2Integer * 1)(1), (fmi2Real * 1)(0.0))
    assert_illegal(inst, s, fn)
    assert flag.lower() in inst.log[0].text.lower(), inst.log[0]
    assert inst.step(H) == ERROR   # in Error now


@forked()
def test_cancel_step_always_illegal(dut):
    """CAP-01: fmi2CancelStep is always an illegal call."""
    inst = build(dut, SC)
    assert_illegal(inst, dut.lib.fmi2CancelStep(inst.c), "fmi2CancelStep")


# =============================================================================================
# ABI-05: NULL for every pointer argument of every function
# =============================================================================================
def _null_cases():
    """(id, callable(lib, inst, ctx) -> status, expected status, function name)."""
    cases = []
    n1 = lambda t: (t * 1)()  # noqa: E731
    for fn in ("fmi2GetDirectionalDerivative",):
        for k in range(4):
            def call(lib, inst, st, k=k, fn=fn):
                args = [vr_array([0]), 1, vr_array([0]), 1, (fmi2Real * 1)(1.0), n1(fmi2Real)]
                args[[0, 2, 4, 5][k]] = None
                return lib[fn](inst.c, *args)
            cases.append((f"{fn}-arg{k}", call, ERROR, fn))
    for fn in ("fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives"):
        for k in range(3):
            def call(lib, inst, st, k=k, fn=fn):
                args = [vr_array([1]), 1, (fmi2Integer * 1)(1), n1(fmi2Real)]
                args[[0, 2, 3][k]] = None
                return lib[fn](inst.c, *args)
            cases.append((f"{fn}-arg{k}", call, ERROR, fn))
    cases += [
        ("SetDebugLogging-categories", lambda lib, i, st: lib.fmi2SetDebugLogging(i.c, 1, 2, None),
         ERROR, "fmi2SetDebugLogging"),
        ("SetDebugLogging-element", lambda lib, i, st: lib.fmi2SetDebugLogging(
            i.c, 1, 1, (fmi2String * 1)(None)), ERROR, "fmi2SetDebugLogging"),
        ("GetFMUstate", lambda lib, i, st: lib.fmi2GetFMUstate(i.c, None), ERROR,
         "fmi2GetFMUstate"),
        ("SetFMUstate", lambda lib, i, st: lib.fmi2SetFMUstate(i.c, None), ERROR,
         "fmi2SetFMUstate"),
        ("FreeFMUstate-ptr", lambda lib, i, st: lib.fmi2FreeFMUstate(i.c, None), OK,
         "fmi2FreeFMUstate"),
        ("FreeFMUstate-value", lambda lib, i, st: lib.fmi2FreeFMUstate(i.c, byref(c_void_p())), OK,
         "fmi2FreeFMUstate"),
        ("SerializedFMUstateSize-state", lambda lib, i, st: lib.fmi2SerializedFMUstateSize(
            i.c, None, byref(c_size_t())), ERROR, "fmi2SerializedFMUstateSize"),
        ("SerializedFMUstateSize-size", lambda lib, i, st: lib.fmi2SerializedFMUstateSize(
            i.c, st, None), ERROR, "fmi2SerializedFMUstateSize"),
        ("SerializeFMUstate-state", lambda lib, i, st: lib.fmi2SerializeFMUstate(
            i.c, None, (fmi2Byte * 100000)(), 100000), ERROR, "fmi2SerializeFMUstate"),
        ("SerializeFMUstate-buffer", lambda lib, i, st: lib.fmi2SerializeFMUstate(
            i.c, st, None, 100000), ERROR, "fmi2SerializeFMUstate"),
        ("DeSerializeFMUstate-buffer", lambda lib, i, st: lib.fmi2DeSerializeFMUstate(
            i.c, None, 100, byref(c_void_p())), ERROR, "fmi2DeSerializeFMUstate"),
        ("DeSerializeFMUstate-state", lambda lib, i, st: lib.fmi2DeSerializeFMUstate(
            i.c, (fmi2Byte * 100)(), 100, None), ERROR, "fmi2DeSerializeFMUstate"),
    ]
    return cases


NULL_CASES = _null_cases()


@forked()
@pytest.mark.parametrize("case", NULL_CASES, ids=[c[0] for c in NULL_CASES])
def test_null_pointer_arguments(dut, case):
    """ABI-05 (+ STATE-06 for FreeFMUstate): NULL where data is needed -> illegal call, never
    a crash; FreeFMUstate(NULL) / FreeFMUstate(&NULL) are OK no-ops."""
    _, call, expected, fn = case
    inst = build(dut, SC)
    s, st = inst.get_state()
    inst.clear_log()
    s = call(dut.lib, inst, st)
    if expected == ERROR:
        assert_illegal(inst, s, fn)
    else:
        assert_quiet_ok(inst, s, fn)
        assert inst.step(H) == OK


COMPONENT_FUNCTIONS = sorted(component_calls(None, None))
assert len(COMPONENT_FUNCTIONS) == 30  # 34 minus GetTypesPlatform, GetVersion, Instantiate, FreeInstance


@forked()
@pytest.mark.parametrize("handle", ["NULL", "freed", "random", "zeroed-memory"])
def test_invalid_component_handles(dut, handle):
    """ABI-05 / ABI-07: NULL, freed, random and garbage component pointers -> fmi2Error for
    every function, without dereferencing (no crash); FreeInstance on them is ignored."""
    keep = None
    if handle == "NULL":
        c = None
    elif handle == "freed":
        inst = build(dut, SC)
        c = inst.c
        inst.free()
    elif handle == "random":
        c = 0x7E57_0000_1230
    else:
        keep = ctypes.create_string_buffer(1 << 16)
        c = ctypes.addressof(keep) + 4096
    calls = component_calls(dut.lib, c)
    bad = {}
    for name in COMPONENT_FUNCTIONS:
        s = calls[name]()
        if s != ERROR:
            bad[name] = s
    assert not bad, f"{handle} handle: functions that did not return fmi2Error: {bad}"
    dut.lib.fmi2FreeInstance(c)
    other = build(dut, SC, name="other")   # the FMU is still fine
    assert other.step(H) == OK
    del keep


@forked()
def test_double_free_and_foreign_fmu_state(dut):
    """STATE-06 / ABI-07: a freed or never-issued FMU state pointer is an illegal call."""
    inst = build(dut, SC)
    s, st = inst.get_state()
    stale = c_void_p(st.value)
    assert inst.free_state(st) == OK and st.value is None
    inst.clear_log()
    assert_illegal(inst, inst.free_state(stale), "fmi2FreeFMUstate")
    inst = build(dut, SC)
    assert_illegal(inst, inst.set_state(c_void_p(0x7E57_0000_4560)), "fmi2SetFMUstate")
    inst = build(dut, SC)
    junk = ctypes.create_string_buffer(4096)
    assert_illegal(inst, inst.set_state(c_void_p(ctypes.addressof(junk))), "fmi2SetFMUstate")
    inst = build(dut, SC)
    fake = c_void_p(ctypes.addressof(junk))
    assert_illegal(inst, inst.lib.fmi2GetFMUstate(inst.c, byref(fake)), "fmi2GetFMUstate")


# =============================================================================================
# LOG-03, LOG-05
# =============================================================================================
@forked()
def test_set_debug_logging_categories(dut):
    """LOG-03: n == 0 switches all categories on/off (errors included: a disabled category
    is never emitted, LOG-04); with n > 0 only the listed ones change; logAll means all;
    an unknown name -> Warning with one warning line, the instance stays usable."""
    inst = build(dut, SC)
    assert inst.set_debug_logging(True) == OK
    inst.clear_log()
    inst.step(H)
    assert any(r.category == "logFmiCalls" for r in inst.log), [str(r) for r in inst.log]
    assert inst.set_debug_logging(False) == OK
    inst.clear_log()
    assert inst.step(H) == OK
    assert inst.do_step(inst.time + 1.0, H) == ERROR
    assert inst.log == [], f"all categories off, yet: {[str(r) for r in inst.log]}"

    inst = build(dut, SC)
    assert inst.set_debug_logging(True, ["logFmiCalls"]) == OK
    inst.clear_log()
    inst.step(H)
    assert inst.log and {r.category for r in inst.log} == {"logFmiCalls"}
    assert inst.set_debug_logging(False, ["logAll"]) == OK
    inst.clear_log()
    inst.step(H)
    assert inst.do_step(inst.time + 1.0, H) == ERROR
    assert inst.log == [], "logAll off must switch every category off"
    assert inst.set_debug_logging(True, ["logStatusError"]) == OK
    inst.clear_log()
    assert inst.step(H) == ERROR                          # still in Error: illegal
    r = check_one_status_line(inst.log, ERROR)            # only the re-enabled category
    assert {x.category for x in inst.log} == {"logStatusError"}

    inst = build(dut, SC)
    s = inst.set_debug_logging(True, ["noSuchCategory"])
    assert s == WARNING
    r = check_one_status_line(inst.log, WARNING)
    assert "noSuchCategory" in r.text
    inst.clear_log()
    assert inst.step(H) == OK   # a warning does not enter Error


@forked()
def test_printf_and_hash_characters_are_doubled(dut):
    """LOG-05: '%' and '#' reach the logger doubled, never as live format directives; the
    instance name with them arrives verbatim in instanceName (LOG-07)."""
    nasty = "inst%s%n#x"
    inst = dut.new(nasty)
    assert inst.c
    inst.init()
    s = inst.set_debug_logging(True, ["cat%s%n#1"])
    assert s == WARNING
    r = check_one_status_line(inst.log, WARNING)
    assert "cat%%s%%n##1" in r.message, f"raw message must carry doubled % and #: {r.message!r}"
    assert r.instance_name == nasty
    for rec in inst.log:
        m = rec.message or ""
        stripped = m.replace("%%", "").replace("##", "")
        assert "%" not in stripped and "#" not in stripped, f"undoubled % or #: {m!r}"
    wrong_guid = "{bad%s%n#guid}"
    bad = Instance(dut.lib, wrong_guid, name=nasty, resource_uri=dut.resource_uri)
    assert not bad.c
    r = check_one_status_line(bad.log, ERROR)
    assert "{bad%%s%%n##guid}" in r.message, r.message


def test_printf_text_through_fmpy_logger(dut, tmp_path):
    """LOG-05 with fmpy's printf-style logger proxy: the literal text arrives, no crash."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi2 import fmi2CallbackFunctions as FCB, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy
    got = []

    def logger(env, name, status, category, message):
        got.append((name.decode(), status, category.decode(), message.decode()))

    cb = FCB()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    addLoggerProxy(byref(cb))
    fmu = FMU2Slave(guid=dut.guid, unzipDirectory=str(dut.dir),
                    modelIdentifier=dut.md.model_identifier, instanceName="fm%s%n#py")
    fmu.instantiate(callbacks=cb)
    try:
        s = fmu.fmi2SetDebugLogging(fmu.component, 1, 1, (fmi2String * 1)(b"c%s%n#x"))
        assert s == WARNING
        msgs = [m for (_, st, _, m) in got if st == WARNING]
        assert len(msgs) == 1 and "c%s%n##x" in msgs[0], got
    finally:
        fmu.freeInstance()


# =============================================================================================
# ABI-06: no process-global side effects
# =============================================================================================
class _Globals:
    """Snapshot of process-global state an FMU must not change (ABI-06)."""

    def __init__(self):
        libc = ctypes.CDLL(None)
        libm = ctypes.CDLL("libm.so.6")
        libm.fegetround.restype = c_int
        self.round = libm.fegetround()
        env = (ctypes.c_char * 64)()
        libm.fegetenv(env)
        raw = bytes(env)
        # glibc x86-64 fenv_t: x87 control word at 0, MXCSR at 28 (mask the 6 sticky flags)
        self.x87_control = raw[0:2]
        self.mxcsr_control = int.from_bytes(raw[28:32], "little") & ~0x3F
        libc.setlocale.restype = c_char_p
        libc.setlocale.argtypes = [c_int, c_char_p]
        self.locale = [libc.setlocale(cat, None) for cat in range(0, 7)]
        env_p = ctypes.POINTER(c_char_p).in_dll(libc, "environ")
        self.environ = []
        i = 0
        while env_p[i] is not None:
            self.environ.append(env_p[i])
            i += 1
        self.signals = {}
        act = (ctypes.c_char * 256)()
        for sig in range(1, 65):
            if libc.sigaction(sig, None, act) == 0:
                self.signals[sig] = bytes(act)[:8]   # sa_handler / sa_sigaction

    def diff(self, other):
        d = {}
        for k in ("round", "x87_control", "mxcsr_control", "locale", "environ", "signals"):
            if getattr(self, k) != getattr(other, k):
                d[k] = (getattr(self, k), getattr(other, k))
        return d


def test_no_global_side_effects(dut, capfd):
    """ABI-06: rounding mode, FP control (incl. FTZ/DAZ), locale, environment, signal
    handlers unchanged by a whole life cycle; nothing written to stdout/stderr."""
    before = _Globals()
    capfd.readouterr()
    for rep in range(2):
        inst = dut.new(f"g{rep}", logging_on=bool(rep))
        inst.init(stop=10.0)
        for _ in range(200):
            assert inst.step(H) == OK
        s, st = inst.get_state()
        s, data = inst.serialize(st)
        s, st2 = inst.deserialize(data)
        assert inst.set_state(st2) == OK
        inst.do_step(123.0, H)        # an illegal call (logged through the logger only)
        inst.reset()
        inst.free()
    out, err = capfd.readouterr()
    after = _Globals()
    assert before.diff(after) == {}
    assert out == "" and err == "", f"the FMU wrote to stdout/stderr: {out!r} {err!r}"


# =============================================================================================
# seeded random call sequences against the Python model of SM-01
# =============================================================================================
class RandomModel:
    """Predicts status and next state of each random call (smmodel table + time/state pool)."""

    def __init__(self, md):
        self.md = md
        self.reps = Reps.of(md)
        self.state = I
        self.time = 0.0
        self.setup = False     # True / False / None (unknown after SetFMUstate)
        self.pool = []         # [ctypes state, mode or None, time]
        self.stale = []


def _random_run(dut, seed: int, n_calls: int):
    rng = random.Random(seed)
    md = dut.md
    m = RandomModel(md)
    inst = dut.new(f"rnd{seed}")
    assert inst.c
    settable_vars = [v for v in md.variables
                     if v.type in ("Real", "Integer", "Boolean") and v.causality != "independent"]
    real_vars = md.select(type="Real")
    int_vars = md.select(type="Integer")
    bool_vars = md.select(type="Boolean")
    history = []

    def expect_status(status_set, s, label):
        assert s in status_set, (f"seed {seed}, call {len(history)} {label} in {m.state}: "
                                 f"got {s}, expected {status_set}\nlast calls: {history[-15:]}\n"
                                 f"log: {[str(r) for r in inst.log]}")

    for _ in range(n_calls):
        inst.clear_log()
        op = rng.choice([
            "setup", "enter", "exit", "step", "step", "step", "step_badtime", "step_badh",
            "terminate", "reset", "get_real", "get_int", "get_bool", "set", "set", "set_nan",
            "set_unknown", "get_state", "set_state", "free_state", "free_stale", "serialize",
            "status", "real_status", "bool_status", "cap", "cancel", "debug",
        ])
        st = m.state
        label = op
        nxt = st
        exp = {OK}
        if op == "setup":
            s = inst.setup(0.0)
            exp, nxt = ({OK}, I) if st == I else ({ERROR}, E)
            if st == I:
                m.setup, m.time = True, 0.0
        elif op == "enter":
            s = inst.enter_init()
            if st == I:
                exp = {OK} if m.setup is True else ({WARNING} if m.setup is False else {OK, WARNING})
                nxt = IM
                if m.setup is False:
                    m.time = 0.0
            else:
                exp, nxt = {ERROR}, E
        elif op == "exit":
            s = inst.exit_init()
            exp, nxt = ({OK}, SC) if st == IM else ({ERROR}, E)
        elif op == "step":
            h = rng.choice([1e-3, 2e-3, 5e-3])
            s = inst.lib.fmi2DoStep(inst.c, m.time, h, rng.choice([0, 1]))
            label = f"step({m.time!r}, {h})"
            if st == SC:
                exp, nxt = {OK}, SC
                m.time = m.time + h
            else:
                exp, nxt = {ERROR}, E
        elif op == "step_badtime":
            s = inst.lib.fmi2DoStep(inst.c, m.time + rng.choice([0.5, -0.5, 1e-6]), 1e-3, 1)
            exp, nxt = {ERROR}, E
        elif op == "step_badh":
            s = inst.lib.fmi2DoStep(inst.c, m.time, rng.choice([0.0, -1e-3, NAN, INF]), 1)
            exp, nxt = {ERROR}, E
        elif op == "terminate":
            s = inst.terminate()
            exp, nxt = ({OK}, T) if st == SC else ({ERROR}, E)
        elif op == "reset":
            s = inst.reset()
            exp, nxt = {OK}, I
            m.setup, m.time = False, 0.0
        elif op in ("get_real", "get_int", "get_bool"):
            pool = {"get_real": real_vars, "get_int": int_vars, "get_bool": bool_vars}[op]
            if not pool:
                continue
            vs = rng.sample(pool, k=min(len(pool), rng.randint(1, 5)))
            if op == "get_real" and rng.random() < 0.5:
                vs = [md.time] + vs
            getter = {"get_real": inst.get_real, "get_int": inst.get_integer,
                      "get_bool": inst.get_boolean}[op]
            s, vals = getter([v.vr for v in vs])
            label = f"{op}({[v.name for v in vs]})"
            if st == I:
                exp, nxt = {ERROR}, E
            else:
                exp = {OK}
                if s == OK and st in (IM, SC, T) and vs[0] is md.time:
                    assert vals[0] == m.time, f"seed {seed}: time {vals[0]!r} != {m.time!r}"
        elif op == "set":
            v = rng.choice(settable_vars)
            value = v.start if v.causality != "input" else in_range_value(v)
            if value is None:
                value = {"Real": 0.0, "Integer": 0, "Boolean": False}[v.type]
            s = inst.set(v, value)
            label = f"set({v.name}={value!r})"
            exp, nxt = ({OK}, st) if v.settable_in(st) else ({ERROR}, E)
        elif op == "set_nan":
            v = m.reps.real_in
            s = inst.set(v, NAN)
            exp, nxt = {ERROR}, E
        elif op == "set_unknown":
            s = inst.set_real([md.unused_vr()], [0.0])
            exp, nxt = {ERROR}, E
        elif op == "get_state":
            s, ptr = inst.get_state()
            exp = {OK}
            if s == OK:
                m.pool.append([ptr, st if st != E else None, m.time])
        elif op == "set_state":
            known = [p for p in m.pool if p[1] is not None]
            if not known:
                continue
            p = rng.choice(known)
            s = inst.set_state(p[0])
            label = f"set_state(mode {p[1]}, t {p[2]!r})"
            exp, nxt = {OK}, p[1]
            m.time = p[2]
            m.setup = None if p[1] == I else m.setup
        elif op == "free_state":
            if not m.pool:
                continue
            p = m.pool.pop(rng.randrange(len(m.pool)))
            addr = p[0].value
            s = inst.free_state(p[0])
            exp = {OK}
            m.stale.append(addr)
        elif op == "free_stale":
            live = {p[0].value for p in m.pool}
            cands = [a for a in m.stale if a not in live]
            if not cands:
                continue
            s = inst.free_state(c_void_p(rng.choice(cands)))
            exp, nxt = {ERROR}, E
        elif op == "serialize":
            if not m.pool:
                continue
            p = rng.choice(m.pool)
            s, data = inst.serialize(p[0])
            exp = {OK}
            if s == OK:
                s2, ptr = inst.deserialize(data)
                assert s2 == OK, inst.log
                m.pool.append([ptr, p[1], p[2]])
        elif op == "status":
            s, _ = inst.get_status(fmi2DoStepStatus)
            exp, nxt = ({DISCARD}, st) if st in (SC, T) else ({ERROR}, E)
        elif op == "real_status":
            s, val = inst.get_real_status(fmi2LastSuccessfulTime)
            exp, nxt = ({OK}, st) if st in (SC, T) else ({ERROR}, E)
            if s == OK and st in (SC, T):
                assert val == m.time
        elif op == "bool_status":
            s, val = inst.get_boolean_status(fmi2Terminated)
            exp, nxt = ({OK}, st) if st in (SC, T) else ({ERROR}, E)
        elif op == "cap":
            s = inst.lib.fmi2GetRealOutputDerivatives(
                inst.c, vr_array([m.reps.real_out.vr]), 1, (fmi2Integer * 1)(1), (fmi2Real * 1)())
            exp, nxt = {ERROR}, E
        elif op == "cancel":
            s = inst.lib.fmi2CancelStep(inst.c)
            exp, nxt = {ERROR}, E
        elif op == "debug":
            # only the call log: logStatus* enablement stays at its default so that every
            # Warning/Error must come with its line (LOG-04)
            s = inst.set_debug_logging(rng.random() < 0.5, ["logFmiCalls"])
            exp = {OK}
        history.append((label, st, s))
        expect_status(exp, s, label)
        n_status = len(status_lines(inst.log))
        want = 1 if s in (WARNING, ERROR) else 0
        assert n_status == want, (f"seed {seed} {label} in {st} -> {s}: {n_status} status lines "
                                  f"{[str(r) for r in inst.log]}")
        m.state = nxt
    return len(history)


@forked(timeout=900)
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_random_call_sequences(dut, seed):
    """SM-01 as a state machine: ~600 seeded random calls per seed (2400 in all) on one
    instance, every status and log line checked against the Python model."""
    n = _random_run(dut, seed, 700)
    assert n >= 500
