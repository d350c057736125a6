"""ABI-03 / SM-02: a Rust panic never crosses the C boundary.

`./fmu-pack --features panic-trigger --out-dir <tmp>` builds a variant whose DctPlant has the
extra tunable Integer parameter `dbg_panic_trigger` (vr 99999): set to 42, the next fmi2DoStep
panics inside the FMU. The variant is compiled once per session (fixture `panic_plant`, a few
minutes: marker `build`, run by default and required). The release FMU must not have the
trigger (checked in test_model_description.py::test_every_variable_gettable_with_its_type).
"""

from __future__ import annotations

import pytest

from fmi2capi import FATAL, OK, Instance, component_calls
from smmodel import H, SC, build
from support import forked

pytestmark = [pytest.mark.build, pytest.mark.timeout(3600)]

TRIGGER_VR = 99999
MAGIC = 42


def _trigger_var(md):
    v = md.by_name.get("dbg_panic_trigger")
    assert v is not None, "the panic-trigger build has no dbg_panic_trigger variable"
    return v


def test_trigger_variable_declared(panic_plant, plant_md):
    """The variant declares dbg_panic_trigger as a tunable Integer parameter, vr 99999, whose
    range admits 42; its GUID differs from the release FMU (MD-03: the XML differs)."""
    v = _trigger_var(panic_plant.md)
    assert (v.vr, v.type, v.causality, v.variability) == (TRIGGER_VR, "Integer", "parameter",
                                                           "tunable")
    assert v.min is None or v.min <= MAGIC
    assert v.max is None or v.max >= MAGIC
    assert panic_plant.guid != plant_md.guid, "different model descriptions need different GUIDs"


@forked(timeout=600)
def test_panic_becomes_fatal_and_host_survives(panic_plant):
    """ABI-03 / SM-02: the panicking DoStep returns fmi2Fatal (4) with one logStatusFatal line;
    the process is alive; every later call except FreeInstance / GetTypesPlatform / GetVersion
    returns 4 without further log lines; FreeInstance works; a new instance works; an
    instance that lived next to the panicking one is unaffected."""
    f = panic_plant
    trig = _trigger_var(f.md)
    bystander = build(f, SC, name="bystander")
    inst = build(f, SC, name="victim")
    assert inst.step(H) == OK
    assert inst.set(trig, MAGIC) == OK, inst.log
    inst.clear_log()
    s = inst.step(H)
    assert s == FATAL, f"the panicking DoStep returned {s}: {[str(r) for r in inst.log]}"
    fatal = [r for r in inst.log if r.status == FATAL]
    assert len(fatal) == 1 and fatal[0].category == "logStatusFatal", [str(r) for r in inst.log]
    assert len([r for r in inst.log if (r.category or "").startswith("logStatus")]) == 1
    inst.clear_log()
    calls = component_calls(f.lib, inst.c, int_vr=TRIGGER_VR)
    wrong = {name: s for name, call in calls.items() if (s := call()) != FATAL}
    assert not wrong, f"in Fatal these did not return fmi2Fatal: {wrong}"
    assert len(calls) == 30
    assert [r for r in inst.log if (r.category or "").startswith("logStatus")] == [], \
        "SM-02: at most one log line per instance in Fatal"
    assert f.lib.fmi2GetVersion() == b"2.0" and f.lib.fmi2GetTypesPlatform() == b"default"
    inst.free()
    # the host and the library are fine
    for _ in range(10):
        assert bystander.step(H) == OK
    fresh = build(f, SC, name="after")
    for _ in range(10):
        assert fresh.step(H) == OK
    fresh2 = Instance(f.lib, f.guid, name="after2", resource_uri=f.resource_uri)
    assert fresh2.c
    fresh2.init()
    assert fresh2.step(H) == OK
    fresh2.free()


@forked(timeout=600)
def test_trigger_other_values_are_harmless(panic_plant):
    """Only the magic value panics: other values of the trigger leave the model running."""
    f = panic_plant
    trig = _trigger_var(f.md)
    inst = build(f, SC)
    for val in (0, 1, 41, 43):
        if (trig.min is None or trig.min <= val) and (trig.max is None or val <= trig.max):
            assert inst.set(trig, val) == OK
            assert inst.step(H) == OK
