"""fmi2DoStep: communication points, step sizes, stop time, splitting, callbacks.

Conformance items: STEP-02 (delta boundary, both values in the log with 17 digits), STEP-03,
STEP-04, STEP-05 (accumulated-time master: 10^5 steps of 1 ms through ctypes -- the spec's
10^6 would take ~10x longer through Python for the same property; the FMU takes its time from
the master's arguments, so drift cannot build up differently after 10^5 or 10^6 steps; the
Rust-side integration test covers the 10^6), STEP-06 (one step of 0.1 vs 10 x 0.01 vs
0.03 + 0.07), STEP-07 (inputs held over the step), STEP-08, STEP-09, STEP-10, VAR-08.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from fmi2capi import ERROR, OK, PENDING, Callbacks, check_one_status_line, fmi2True
from mdinfo import in_range_value
from smmodel import H, SC, build
from support import assert_bit_identical, forked
from test_state import drive, snapshot


def delta(t):
    return 1e-9 * max(1.0, abs(t))


# ---- STEP-02 / STEP-05 ------------------------------------------------------------------------
@forked()
@pytest.mark.parametrize("t0", [0.0, 1000.0])
def test_communication_point_tolerance(dut, t0):
    """STEP-02: |tc - t| <= delta(t) is accepted, and the new time is tc + h from the master's
    arguments (STEP-05); beyond delta it is an illegal call whose line gives both times with
    17 significant digits."""
    md = dut.md
    inst = dut.new()
    inst.init(start=t0)
    tc = t0 + 0.9 * delta(t0)
    assert inst.do_step(tc, 1e-3) == OK, inst.log
    assert inst.get_real([md.time.vr]) == (OK, [tc + 1e-3])
    t = tc + 1e-3
    assert inst.do_step(t - 0.9 * delta(t), 1e-3) == OK, inst.log
    t_now = t - 0.9 * delta(t) + 1e-3
    assert inst.get_real([md.time.vr]) == (OK, [t_now])
    inst.clear_log()
    bad = t_now + 2.5 * delta(t_now)
    assert inst.do_step(bad, 1e-3) == ERROR
    r = check_one_status_line(inst.log, ERROR, must_contain=["fmi2DoStep"])
    assert f"{bad:.17g}" in r.text and f"{t_now:.17g}" in r.text, \
        f"the line must give {bad:.17g} and {t_now:.17g}: {r.text}"


@forked()
@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf, -math.inf, -0.0],
                         ids=["zero", "negative", "nan", "inf", "-inf", "-zero"])
def test_bad_step_size(dut, h):
    """STEP-03: communicationStepSize must be finite and > 0."""
    inst = build(dut, SC)
    assert inst.do_step(inst.time, h) == ERROR
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2DoStep"])


@forked()
def test_stop_time(dut):
    """STEP-04: an accumulated-time master may land within delta of the stop time; a step
    ending beyond stopTime + delta(stopTime) is an illegal call."""
    md = dut.md
    inst = dut.new()
    inst.init(stop=0.1)
    t = 0.0
    for _ in range(10):
        assert inst.do_step(t, 0.01) == OK, inst.log
        t += 0.01
    assert t != 0.1   # 0.09999999999999999: the master drifted, the FMU follows it
    inst.clear_log()
    assert inst.do_step(t, 0.01) == ERROR
    check_one_status_line(inst.log, ERROR, must_contain=["fmi2DoStep"])
    ok = dut.new("edge")
    ok.init(stop=1.0)
    assert ok.do_step(0.0, 1.0 + 0.5e-9) == OK, ok.log
    over = dut.new("over")
    over.init(stop=1.0)
    assert over.do_step(0.0, 1.0 + 3e-9) == ERROR


@pytest.mark.slow
@forked(timeout=1800)
def test_accumulated_time_master(dut):
    """STEP-05: a master that accumulates time (t += h) for 10^5 steps of 1 ms never trips
    STEP-02 and the FMU time is exactly the accumulated t."""
    md = dut.md
    inst = dut.new()
    inst.init()
    step = dut.lib.fmi2DoStep
    c = inst.c
    t = 0.0
    h = 1e-3
    for k in range(100_000):
        s = step(c, t, h, fmi2True)
        if s != OK:
            pytest.fail(f"step {k} at t={t!r} returned {s}: {[str(r) for r in inst.log]}")
        t += h
    assert inst.get_real([md.time.vr]) == (OK, [t])
    assert inst.get_real_status(2) == (OK, t)
    assert t != 100.0  # the accumulated time really drifted from k*h


# ---- STEP-06 / 07 / 08 ------------------------------------------------------------------------
SPLITS = {"1x0.1": [0.1], "10x0.01": [0.01] * 10, "0.03+0.07": [0.03, 0.07],
          "100x0.001": [0.001] * 100}
# agreement required between splittings of the same interval (STEP-06, "within the documented
# tolerance": documentation/index.html states the solver's error control, solver_rtol = 1e-4);
# the internal integrator restarts at every communication point and shortens its last
# sub-step to land on tc + h, so only the error-controlled grids differ (the largest
# difference, 2e-5, is in the lagged cooling flow hyd_Q_cool at 100 x 1 ms).
SPLIT_RTOL, SPLIT_ATOL = 1e-4, 1e-9


def _split_run(dut, parts, t_warm=0.05):
    md = dut.md
    inst = build(dut, SC)
    drive(inst, md, int(round(t_warm / H)) - 1)
    for v in md.inputs:   # a change at the start of the compared interval, held (STEP-07)
        if v.type == "Real" and v.max is not None:
            inst.set(v, in_range_value(v))
    t = inst.time
    for h in parts:
        assert inst.do_step(t, h) == OK, inst.log
        t = t + h
    return snapshot(inst, md), t


@forked()
def test_step_splitting_agrees(dut):
    """STEP-06 / STEP-07: one step of 0.1 s, 10 x 0.01 s, 0.03 + 0.07 s and 100 x 1 ms over the
    same interval with inputs held -> every variable within tolerance (sol_* counters and
    time excepted)."""
    md = dut.md
    names = [v.name for v in md.variables if v.type == "Real"] + \
            [v.name for v in md.variables if v.type == "Integer"] + \
            [v.name for v in md.variables if v.type == "Boolean"]
    skip = {i for i, n in enumerate(names) if n.startswith("sol_") or n == "time"}
    res = {k: _split_run(dut, parts) for k, parts in SPLITS.items()}
    ref, t_ref = res["1x0.1"]
    bad = []
    for k, (x, t) in res.items():
        assert abs(t - t_ref) < 1e-15
        for i, (a, b) in enumerate(zip(ref, x)):
            if i in skip:
                continue
            if not abs(a - b) <= SPLIT_ATOL + SPLIT_RTOL * max(abs(a), abs(b)):
                bad.append(f"{k}: {names[i]} {b!r} vs {a!r}")
    assert not bad, "step splittings disagree:\n" + "\n".join(bad[:30])


@forked()
def test_no_set_fmu_state_prior_flag_does_not_change_results(dut):
    """STEP-08: noSetFMUStatePriorToCurrentPoint true/false give bit-identical results."""
    md = dut.md
    rows = []
    for flag in (0, 1):
        inst = build(dut, SC, name=f"f{flag}")
        r = []
        for k in range(100):
            assert inst.do_step(inst.time, H, flag) == OK
            r.append(snapshot(inst, md))
        rows.append(np.array(r))
    assert_bit_identical(rows[0], rows[1], "noSetFMUStatePriorToCurrentPoint")


@forked()
def test_step_never_pending_and_ok_status(dut):
    """STEP-09: DoStep returns OK during a normal run (never Pending, never Discard)."""
    inst = build(dut, SC)
    for h in (1e-4, 1e-3, 1e-2, 0.1, 0.5):
        s = inst.step(h)
        assert s == OK and s != PENDING, (h, s, inst.log)


# ---- STEP-10 ------------------------------------------------------------------------------
@forked()
def test_step_finished_called_once_per_step(dut):
    """STEP-10: stepFinished is called exactly once per successful DoStep, on the calling
    thread, with the stored componentEnvironment and the status returned."""
    cb = Callbacks(step_finished=True, env=0xABCD)
    inst = dut.new(callbacks=cb)
    inst.init()
    assert cb.steps == [], "stepFinished called outside DoStep"
    for _ in range(25):
        assert inst.step(H) == OK
    assert len(cb.steps) == 25
    me = threading.get_ident()
    assert all(env == 0xABCD and st == OK and th == me for env, st, th in cb.steps), cb.steps[:3]
    cb.steps.clear()
    done = []

    def worker():
        assert inst.step(H) == OK
        done.append(threading.get_ident())

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert len(cb.steps) == 1 and cb.steps[0][2] == done[0], "not on the calling thread"
    cb.steps.clear()
    assert inst.do_step(inst.time + 1.0, H) == ERROR
    assert len(cb.steps) <= 1 and all(st == ERROR for _, st, _ in cb.steps), \
        "a stepFinished for a failed DoStep must carry the returned status"
