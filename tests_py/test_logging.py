"""Logging: categories, default enablement, message form, threads, re-entrancy.

Conformance items: LOG-01, LOG-02, LOG-04 (one line per non-OK return; also in test_abuse),
LOG-06, LOG-07, LOG-08, LOG-09 (logFmiCalls: one line per API call), MD-07.
LOG-03 and LOG-05 are in test_abuse.py.
"""

from __future__ import annotations

import threading
import time

import pytest

import fmpy
from fmi2capi import (
    ERROR, OK, WARNING, Callbacks, check_one_status_line, fmi2CallbackLogger, status_lines,
)
from smmodel import H, SC, build
from support import forked
from test_state import drive


def _exercise(inst, md):
    """A life cycle touching every kind of message: calls, a warning, an error, a discard."""
    inst.init()
    drive(inst, md, 3)
    ranged = [v for v in md.inputs if v.type == "Real" and v.max is not None]
    inst.set(ranged[0], ranged[0].max + 1.0)          # warning (clamped input)
    inst.get_status(0)                                   # discard
    s, st = inst.get_state()
    inst.serialize(st)
    inst.free_state(st)
    inst.set_debug_logging(True, ["noSuchCategory"])   # warning
    inst.do_step(inst.time + 1.0, H)                     # error
    inst.reset()
    inst.init()
    drive(inst, md, 2)
    inst.terminate()


@forked()
@pytest.mark.parametrize("logging_on", [True, False])
def test_message_form_and_categories(dut, logging_on):
    """LOG-01: category never NULL, always a declared one; LOG-06: valid UTF-8, no trailing
    newline, <= 1000 bytes; LOG-07: instanceName and componentEnvironment are the instance's
    own; LOG-08: on the calling thread."""
    md = dut.md
    cb = Callbacks(env=0x1234)
    inst = dut.new("form-check", callbacks=cb, logging_on=logging_on)
    _exercise(inst, md)
    assert cb.log, "no messages at all"
    declared = set(md.log_categories)
    me = threading.get_ident()
    for r in cb.log:
        assert r.category is not None and r.category in declared, str(r)
        r.raw.decode("utf-8")           # strict
        assert not r.raw.endswith((b"\n", b"\r")), str(r)
        assert len(r.raw) <= 1000, f"{len(r.raw)} bytes: {r}"
        assert r.instance_name == "form-check" and r.env == 0x1234, str(r)
        assert r.thread == me
        assert 0 <= r.status <= 4
        assert r.category != "logStatusFatal"


@forked()
def test_default_enablement(dut):
    """LOG-02: with loggingOn=False, warnings and errors are still logged, but no logEvents,
    logStatusDiscard or logFmiCalls lines appear; with loggingOn=True they do (calls)."""
    md = dut.md
    quiet = dut.new("quiet", logging_on=False)
    _exercise(quiet, md)
    cats = {r.category for r in quiet.log}
    assert cats <= {"logStatusWarning", "logStatusError"}, cats
    assert "logStatusWarning" in cats and "logStatusError" in cats
    loud = dut.new("loud", logging_on=True)
    _exercise(loud, md)
    cats = {r.category for r in loud.log}
    assert {"logFmiCalls", "logStatusWarning", "logStatusError", "logStatusDiscard"} <= cats, cats


@forked()
def test_fmi_calls_one_line_per_call(dut):
    """LOG-09 / MD-07: with logFmiCalls on, every API call gives exactly one logFmiCalls line
    that names the function."""
    md = dut.md
    inst = dut.new("calls", logging_on=True)
    real_in = [v for v in md.inputs if v.type == "Real"][0]
    calls = [
        ("fmi2SetupExperiment", lambda: inst.setup(0.0)),
        ("fmi2EnterInitializationMode", inst.enter_init),
        ("fmi2SetReal", lambda: inst.set(real_in, real_in.start)),
        ("fmi2ExitInitializationMode", inst.exit_init),
        ("fmi2DoStep", lambda: inst.step(H)),
        ("fmi2GetReal", lambda: inst.get_real([0])),
        ("fmi2GetRealStatus", lambda: inst.get_real_status(2)),
        ("fmi2Terminate", inst.terminate),
        ("fmi2Reset", inst.reset),
    ]
    for name, call in calls:
        inst.clear_log()
        call()
        lines = [r for r in inst.log if r.category == "logFmiCalls"]
        assert len(lines) == 1, f"{name}: {len(lines)} logFmiCalls lines: {[str(r) for r in inst.log]}"
        assert name in lines[0].text, f"{name} not named: {lines[0]}"


@forked()
def test_non_ok_returns_come_with_one_line(dut):
    """LOG-04: warning -> one logStatusWarning line with status 1; error -> one logStatusError
    line with status 3; OK -> none (loggingOn=False)."""
    md = dut.md
    inst = build(dut, SC)
    ranged = [v for v in md.inputs if v.type == "Real" and v.max is not None][0]
    assert inst.set(ranged, ranged.max + 1.0) == WARNING
    check_one_status_line(inst.log, WARNING)
    inst.clear_log()
    assert inst.step(H) == OK and status_lines(inst.log) == []
    assert inst.do_step(inst.time + 1.0, H) == ERROR
    check_one_status_line(inst.log, ERROR)


@forked(timeout=120)
def test_logger_may_call_back_into_the_fmu(dut):
    """LOG-08: no internal lock is held while the logger runs: a logger that calls another
    instance of the same FMU (registry lookups) does not deadlock."""
    other = build(dut, SC, name="other")
    seen = []

    def reentrant(env, name, status, category, message):
        s, v = other.get_real([0])
        seen.append((s, dut.lib.fmi2GetVersion()))

    cb = Callbacks(logger=False)
    cb._reentrant = fmi2CallbackLogger(reentrant)   # kept alive by cb
    cb.struct.logger = cb._reentrant
    inst = dut.new("reentrant", callbacks=cb)
    inst.init()
    assert inst.do_step(inst.time + 1.0, H) == ERROR    # logs -> logger calls `other`
    assert seen and all(s == OK for s, _ in seen), seen


@forked()
def test_no_logging_after_free(dut):
    """LOG-08: nothing calls the logger after FreeInstance (no background activity)."""
    cb = Callbacks()
    inst = dut.new("free", callbacks=cb, logging_on=True)
    inst.init()
    drive(inst, dut.md, 5)
    inst.free()
    n = len(cb.log)
    time.sleep(0.3)
    assert len(cb.log) == n


def test_fmpy_logger_capture(dut_session):
    """LOG-01/02 through fmpy: simulate_fmu(debug_logging=True, logger=capture) sees only
    declared categories and our instance name; with debug_logging=False a clean run logs
    nothing at all."""
    md = dut_session.md
    got = []

    def capture(env, name, status, category, message):
        got.append((name.decode(), status, category.decode(), message.decode()))

    fmpy.simulate_fmu(str(dut_session.dir), stop_time=0.01, output_interval=1e-3,
                      debug_logging=True, logger=capture, timeout=120)
    assert got, "debug logging produced no messages"
    assert {c for _, _, c, _ in got} <= set(md.log_categories)
    assert {n for n, _, _, _ in got} == {md.model_identifier}
    got.clear()
    fmpy.simulate_fmu(str(dut_session.dir), stop_time=0.01, output_interval=1e-3,
                      debug_logging=False, logger=capture, timeout=120)
    assert got == [], got
