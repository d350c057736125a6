"""A Python model of the instance state machine of fmi2-conformance.md §4 (SM-01 table).

Used twice: by the exhaustive function x state sweep in test_abuse.py, and by the seeded
random call-sequence test that drives a real instance and this model side by side.

States modelled: Instantiated, InitializationMode, StepComplete, Terminated, Error.
StepFailed is not reachable for the plant (DoStep returns Discard only when the model itself
requests termination, which the plant never does), so it is deliberately not listed; Fatal is
only reachable through the ABI-03 panic trigger (test_panic_trigger.py).
"""

from __future__ import annotations

from ctypes import byref, c_size_t
from dataclasses import dataclass

from fmi2capi import (
    DISCARD, ERROR, OK, Instance, fmi2DoStepStatus, fmi2Integer, fmi2LastSuccessfulTime,
    fmi2PendingStatus, fmi2Real, fmi2Terminated, vr_array,
)
from mdinfo import ModelDescription, Var

I, IM, SC, T, E = "Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error"
STATES = (I, IM, SC, T, E)
H = 1e-3   # communication step used by the prefixes

# Words by which an error message may name the state it was called in.
STATE_WORDS = {
    I: ("instantiated",), IM: ("initializationmode", "initmode", "initialization"),
    SC: ("stepcomplete",), T: ("terminated",), E: ("error",),
}


def norm(s: str) -> str:
    return "".join(ch for ch in (s or "").lower() if ch.isalnum())


def build(fmu, state: str, name="inst", **kw) -> Instance:
    """A fresh instance brought into `state` by a legal call prefix; its log is cleared."""
    inst = fmu.new(name, **kw)
    assert inst.c, f"fmi2Instantiate failed: {[str(r) for r in inst.log]}"
    assert inst.setup(0.0) == OK, inst.log
    if state != I:
        assert inst.enter_init() == OK, inst.log
        if state != IM:
            assert inst.exit_init() == OK, inst.log
            assert inst.step(H) == OK, inst.log
            if state == T:
                assert inst.terminate() == OK, inst.log
            elif state == E:
                assert inst.do_step(inst.time + 1.0, H) == ERROR, inst.log
    inst.clear_log()
    return inst


@dataclass
class Reps:
    """Representative variables of each class the state table distinguishes."""
    time: Var
    real_in: Var | None
    real_out: Var | None
    real_fixed: Var | None
    real_tunable: Var | None
    int_out: Var | None
    int_fixed: Var | None
    int_tunable: Var | None
    bool_in: Var | None
    bool_out: Var | None
    bool_fixed: Var | None
    string_var: Var | None

    @classmethod
    def of(cls, md: ModelDescription):
        return cls(
            time=md.time,
            real_in=md.pick("Real", "input", prefer=("eng_throttle_cmd",)),
            real_out=md.pick("Real", "output", prefer=("eng_speed",)),
            real_fixed=md.pick("Real", "parameter", "fixed", prefer=("veh_m",)),
            real_tunable=md.pick("Real", "parameter", "tunable", prefer=("eng_T_acc", "veh_C_rr")),
            int_out=md.pick("Integer", "output"),
            int_fixed=md.pick("Integer", "parameter", "fixed"),
            int_tunable=md.pick("Integer", "parameter", "tunable"),
            bool_in=md.pick("Boolean", "input"),
            bool_out=md.pick("Boolean", "output"),
            bool_fixed=md.pick("Boolean", "parameter", "fixed"),
            string_var=md.pick("String", ("parameter", "input", "output", "local")),
        )


def legal_in(*states, status=OK, nxt=None):
    """Expectation: `status` (and next state `nxt`, default unchanged) in `states`,
    illegal call (Error, enter Error) elsewhere."""
    def f(state):
        if state in states:
            return status, (nxt if nxt is not None else state)
        return ERROR, E
    return f


def always(status, nxt=None):
    def f(state):
        return status, (nxt if nxt is not None else (E if status == ERROR else state))
    return f


class Op:
    def __init__(self, name, fn_name, call, expect):
        self.name = name            # test id
        self.fn_name = fn_name      # C function name the log line must mention
        self.call = call            # (inst, ctx) -> status
        self.expect = expect        # state -> (status, next_state)


class Ctx:
    """Things some calls need: a helper state (StepComplete at t = H) and its bytes."""

    def __init__(self, fmu, reps: Reps):
        self.fmu = fmu
        self.reps = reps
        self._helper = None
        self._helper_state = None
        self._helper_bytes = None

    def helper_state(self):
        if self._helper is None:
            self._helper = build(self.fmu, SC, name="helper")
            s, st = self._helper.get_state()
            assert s == OK
            self._helper_state = st
            s, data = self._helper.serialize(st)
            assert s == OK and data
            self._helper_bytes = data
        return self._helper_state

    def helper_bytes(self):
        self.helper_state()
        return self._helper_bytes


def _own_state(inst):
    s, st = inst.get_state()
    assert s == OK, f"GetFMUstate must be allowed in every state: {inst.log}"
    inst.clear_log()
    return st


def _set(var: Var, value=None):
    def call(inst, ctx):
        return inst.set(var, var.start if value is None else value)
    return call


def _set_expect(var: Var):
    def f(state):
        return (OK, state) if var.settable_in(state) else (ERROR, E)
    return f


def ops_for(md: ModelDescription) -> list[Op]:
    r = Reps.of(md)
    G = (IM, SC, T, E)  # states in which Get* is allowed (SM-01 (a), (b))
    ops = [
        Op("SetDebugLogging", "fmi2SetDebugLogging", lambda i, c: i.set_debug_logging(False),
           always(OK)),
        Op("SetupExperiment", "fmi2SetupExperiment", lambda i, c: i.setup(0.0), legal_in(I)),
        Op("EnterInitializationMode", "fmi2EnterInitializationMode",
           lambda i, c: i.enter_init(), legal_in(I, nxt=IM)),
        Op("ExitInitializationMode", "fmi2ExitInitializationMode",
           lambda i, c: i.exit_init(), legal_in(IM, nxt=SC)),
        Op("Terminate", "fmi2Terminate", lambda i, c: i.terminate(), legal_in(SC, nxt=T)),
        Op("Reset", "fmi2Reset", lambda i, c: i.reset(), always(OK, I)),
        Op("GetReal", "fmi2GetReal",
           lambda i, c: i.get_real([r.time.vr] + ([r.real_out.vr] if r.real_out else []))[0],
           legal_in(*G)),
    ]
    if r.int_out:
        ops.append(Op("GetInteger", "fmi2GetInteger", lambda i, c: i.get_integer([r.int_out.vr])[0],
                      legal_in(*G)))
    if r.bool_out:
        ops.append(Op("GetBoolean", "fmi2GetBoolean", lambda i, c: i.get_boolean([r.bool_out.vr])[0],
                      legal_in(*G)))
    if r.string_var:
        ops.append(Op("GetString", "fmi2GetString", lambda i, c: i.get_string([r.string_var.vr])[0],
                      legal_in(*G)))
    else:  # no String variable: any value reference is unknown for GetString (VAR-03)
        ops.append(Op("GetString(no String variables)", "fmi2GetString",
                      lambda i, c: i.get_string([r.time.vr])[0], always(ERROR)))
    for label, var in (("SetReal(input)", r.real_in), ("SetReal(fixed parameter)", r.real_fixed),
                       ("SetReal(tunable parameter)", r.real_tunable),
                       ("SetReal(output)", r.real_out), ("SetReal(time)", r.time),
                       ("SetInteger(fixed parameter)", r.int_fixed),
                       ("SetInteger(tunable parameter)", r.int_tunable),
                       ("SetInteger(output)", r.int_out),
                       ("SetBoolean(input)", r.bool_in), ("SetBoolean(fixed parameter)", r.bool_fixed),
                       ("SetBoolean(output)", r.bool_out)):
        if var is None:
            continue
        value = var.start
        if value is None:  # outputs/time have no start: any value of the right type
            value = {"Real": 1.0, "Integer": 1, "Boolean": True}[var.type]
        ops.append(Op(f"{label}:{var.name}", f"fmi2Set{var.type}", _set(var, value),
                      _set_expect(var)))
    if r.string_var is None:
        ops.append(Op("SetString(no String variables)", "fmi2SetString",
                      lambda i, c: i.set_string([r.time.vr], ["x"]), always(ERROR)))

    def get_state(i, c):
        s, st = i.get_state()
        return s

    def set_state(i, c):
        st = c.helper_state()
        i.clear_log()
        return i.set_state(st)

    def free_state(i, c):
        st = _own_state(i)
        return i.free_state(st)

    def state_size(i, c):
        st = _own_state(i)
        n = c_size_t()
        return i.lib.fmi2SerializedFMUstateSize(i.c, st, byref(n))

    def serialize(i, c):
        st = _own_state(i)
        s, data = i.serialize(st)
        return s

    def deserialize(i, c):
        data = c.helper_bytes()
        i.clear_log()
        s, st = i.deserialize(data)
        return s

    ops += [
        Op("GetFMUstate", "fmi2GetFMUstate", get_state, always(OK)),
        Op("SetFMUstate(StepComplete state)", "fmi2SetFMUstate", set_state, always(OK, SC)),
        Op("FreeFMUstate", "fmi2FreeFMUstate", free_state, always(OK)),
        Op("SerializedFMUstateSize", "fmi2SerializedFMUstateSize", state_size, always(OK)),
        Op("SerializeFMUstate", "fmi2SerializeFMUstate", serialize, always(OK)),
        Op("DeSerializeFMUstate", "fmi2DeSerializeFMUstate", deserialize, always(OK)),
    ]

    def dir_der(i, c):
        unk = vr_array([r.real_out.vr if r.real_out else r.time.vr])
        kn = vr_array([r.real_in.vr if r.real_in else r.time.vr])
        dv = (fmi2Real * 1)(1.0)
        out = (fmi2Real * 1)()
        return i.lib.fmi2GetDirectionalDerivative(i.c, unk, 1, kn, 1, dv, out)

    def set_in_der(i, c):
        vr = vr_array([r.real_in.vr if r.real_in else r.time.vr])
        order = (fmi2Integer * 1)(1)
        val = (fmi2Real * 1)(0.0)
        return i.lib.fmi2SetRealInputDerivatives(i.c, vr, 1, order, val)

    def get_out_der(i, c):
        vr = vr_array([r.real_out.vr if r.real_out else r.time.vr])
        order = (fmi2Integer * 1)(1)
        val = (fmi2Real * 1)()
        return i.lib.fmi2GetRealOutputDerivatives(i.c, vr, 1, order, val)

    ops += [
        # CAP-01 / SM-01 (f): capabilities are off, the call always fails and enters Error
        Op("GetDirectionalDerivative", "fmi2GetDirectionalDerivative", dir_der, always(ERROR)),
        Op("SetRealInputDerivatives", "fmi2SetRealInputDerivatives", set_in_der, always(ERROR)),
        Op("GetRealOutputDerivatives", "fmi2GetRealOutputDerivatives", get_out_der, always(ERROR)),
        Op("DoStep", "fmi2DoStep", lambda i, c: i.do_step(i.time, H), legal_in(SC)),
        Op("CancelStep", "fmi2CancelStep", lambda i, c: i.lib.fmi2CancelStep(i.c), always(ERROR)),
        # STAT-01..05
        Op("GetStatus(DoStepStatus)", "fmi2GetStatus",
           lambda i, c: i.get_status(fmi2DoStepStatus)[0], legal_in(SC, T, status=DISCARD)),
        Op("GetRealStatus(LastSuccessfulTime)", "fmi2GetRealStatus",
           lambda i, c: i.get_real_status(fmi2LastSuccessfulTime)[0], legal_in(SC, T)),
        Op("GetIntegerStatus(LastSuccessfulTime)", "fmi2GetIntegerStatus",
           lambda i, c: i.get_integer_status(fmi2LastSuccessfulTime)[0],
           legal_in(SC, T, status=DISCARD)),
        Op("GetBooleanStatus(Terminated)", "fmi2GetBooleanStatus",
           lambda i, c: i.get_boolean_status(fmi2Terminated)[0], legal_in(SC, T)),
        Op("GetStringStatus(PendingStatus)", "fmi2GetStringStatus",
           lambda i, c: i.get_string_status(fmi2PendingStatus)[0],
           legal_in(SC, T, status=DISCARD)),
    ]
    return ops


def probe_state(rebuild) -> str:
    """Identify the state of an instance by legal/illegal probes. `rebuild()` must return a
    fresh instance in the state to identify (the probes are destructive, so it is called up to
    three times; everything is deterministic)."""
    inst = rebuild()
    s, _ = inst.get_real_status(fmi2LastSuccessfulTime)
    if s == OK:  # StepComplete or Terminated (status functions leave the state, STAT-05)
        s = inst.terminate()
        assert s in (OK, ERROR), s
        return SC if s == OK else T
    assert s == ERROR, s
    inst = rebuild()
    s = inst.setup(0.0)
    if s == OK:
        return I
    assert s == ERROR, s
    inst = rebuild()
    s = inst.exit_init()
    assert s in (OK, ERROR), s
    return IM if s == OK else E
