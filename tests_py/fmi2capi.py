"""ctypes binding of the FMI 2.0 Co-Simulation C API, declared from the official headers.

The declarations mirror `fmi2TypesPlatform.h` / `fmi2FunctionTypes.h` as shipped by fmpy
(`<site-packages>/fmpy/c-code/`): every one of the 34 CS functions gets its exact
`argtypes`/`restype`, so ctypes converts and checks arguments the way a C master would pass
them. `test_abi_header.py` cross-checks the same signatures with a real C compiler.

`Instance` wraps one `fmi2Component` together with the callbacks it was created with and a
list of every logger call received (`Instance.log`), which the abuse tests inspect.
Messages arrive raw, i.e. as the FMU passes them to the logger: per LOG-05 every `%` and `#`
is doubled (fmpy's printf-style proxy would undo the `%` doubling; we do not use it here).
"""

from __future__ import annotations

import ctypes
import os
import threading
from ctypes import (
    CFUNCTYPE, POINTER, Structure, byref, c_char, c_char_p, c_double, c_int, c_size_t,
    c_uint, c_void_p,
)
from dataclasses import dataclass

# ---- fmi2TypesPlatform.h -------------------------------------------------------------------
fmi2Component = c_void_p
fmi2ComponentEnvironment = c_void_p
fmi2FMUstate = c_void_p
fmi2ValueReference = c_uint
fmi2Real = c_double
fmi2Integer = c_int
fmi2Boolean = c_int
fmi2Char = c_char
fmi2String = c_char_p
fmi2Byte = c_char
fmi2Status = c_int   # enum
fmi2Type = c_int     # enum
fmi2StatusKind = c_int  # enum

fmi2True, fmi2False = 1, 0

# ---- fmi2FunctionTypes.h enums -------------------------------------------------------------
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
fmi2ModelExchange, fmi2CoSimulation = 0, 1
fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated = range(4)

# ---- callbacks -----------------------------------------------------------------------------
# The logger is variadic in C (`..., fmi2String message, ...)`); the FMU only ever calls it
# with no variadic arguments (LOG-05), so a 5-argument prototype is exact on x86-64 (fmpy
# declares it the same way).
fmi2CallbackLogger = CFUNCTYPE(None, fmi2ComponentEnvironment, fmi2String, fmi2Status,
                               fmi2String, fmi2String)
fmi2CallbackAllocateMemory = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
fmi2CallbackFreeMemory = CFUNCTYPE(None, c_void_p)
fmi2StepFinished = CFUNCTYPE(None, fmi2ComponentEnvironment, fmi2Status)


class fmi2CallbackFunctions(Structure):
    _fields_ = [
        ("logger", fmi2CallbackLogger),
        ("allocateMemory", fmi2CallbackAllocateMemory),
        ("freeMemory", fmi2CallbackFreeMemory),
        ("stepFinished", fmi2StepFinished),
        ("componentEnvironment", fmi2ComponentEnvironment),
    ]


P = POINTER
# name -> (restype, argtypes), exactly the header typedefs
SIGNATURES: dict[str, tuple] = {
    # common functions
    "fmi2GetTypesPlatform": (c_char_p, []),
    "fmi2GetVersion": (c_char_p, []),
    "fmi2SetDebugLogging": (fmi2Status, [fmi2Component, fmi2Boolean, c_size_t, P(fmi2String)]),
    "fmi2Instantiate": (fmi2Component, [fmi2String, fmi2Type, fmi2String, fmi2String,
                                        P(fmi2CallbackFunctions), fmi2Boolean, fmi2Boolean]),
    "fmi2FreeInstance": (None, [fmi2Component]),
    "fmi2SetupExperiment": (fmi2Status, [fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                         fmi2Boolean, fmi2Real]),
    "fmi2EnterInitializationMode": (fmi2Status, [fmi2Component]),
    "fmi2ExitInitializationMode": (fmi2Status, [fmi2Component]),
    "fmi2Terminate": (fmi2Status, [fmi2Component]),
    "fmi2Reset": (fmi2Status, [fmi2Component]),
    "fmi2GetReal": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Real)]),
    "fmi2GetInteger": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Integer)]),
    "fmi2GetBoolean": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Boolean)]),
    "fmi2GetString": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2String)]),
    "fmi2SetReal": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Real)]),
    "fmi2SetInteger": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Integer)]),
    "fmi2SetBoolean": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2Boolean)]),
    "fmi2SetString": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t, P(fmi2String)]),
    "fmi2GetFMUstate": (fmi2Status, [fmi2Component, P(fmi2FMUstate)]),
    "fmi2SetFMUstate": (fmi2Status, [fmi2Component, fmi2FMUstate]),
    "fmi2FreeFMUstate": (fmi2Status, [fmi2Component, P(fmi2FMUstate)]),
    "fmi2SerializedFMUstateSize": (fmi2Status, [fmi2Component, fmi2FMUstate, P(c_size_t)]),
    "fmi2SerializeFMUstate": (fmi2Status, [fmi2Component, fmi2FMUstate, P(fmi2Byte), c_size_t]),
    "fmi2DeSerializeFMUstate": (fmi2Status, [fmi2Component, P(fmi2Byte), c_size_t, P(fmi2FMUstate)]),
    "fmi2GetDirectionalDerivative": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t,
                                                  P(fmi2ValueReference), c_size_t, P(fmi2Real),
                                                  P(fmi2Real)]),
    # co-simulation functions
    "fmi2SetRealInputDerivatives": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t,
                                                 P(fmi2Integer), P(fmi2Real)]),
    "fmi2GetRealOutputDerivatives": (fmi2Status, [fmi2Component, P(fmi2ValueReference), c_size_t,
                                                  P(fmi2Integer), P(fmi2Real)]),
    "fmi2DoStep": (fmi2Status, [fmi2Component, fmi2Real, fmi2Real, fmi2Boolean]),
    "fmi2CancelStep": (fmi2Status, [fmi2Component]),
    "fmi2GetStatus": (fmi2Status, [fmi2Component, fmi2StatusKind, P(fmi2Status)]),
    "fmi2GetRealStatus": (fmi2Status, [fmi2Component, fmi2StatusKind, P(fmi2Real)]),
    "fmi2GetIntegerStatus": (fmi2Status, [fmi2Component, fmi2StatusKind, P(fmi2Integer)]),
    "fmi2GetBooleanStatus": (fmi2Status, [fmi2Component, fmi2StatusKind, P(fmi2Boolean)]),
    "fmi2GetStringStatus": (fmi2Status, [fmi2Component, fmi2StatusKind, P(fmi2String)]),
}
assert len(SIGNATURES) == 34

FMI2_CS_FUNCTIONS = sorted(SIGNATURES)

FMI2_ME_ONLY_FUNCTIONS = [
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
]


class Fmi2Library:
    """The 34 FMI2 CS functions of one loaded shared library, with header prototypes."""

    def __init__(self, path, mode: int = ctypes.DEFAULT_MODE):
        self.path = str(path)
        self.dll = ctypes.CDLL(self.path, mode=mode)
        for name, (restype, argtypes) in SIGNATURES.items():
            f = getattr(self.dll, name)
            f.restype = restype
            f.argtypes = argtypes
            setattr(self, name, f)

    def __getitem__(self, name):
        return getattr(self, name)


_libc = ctypes.CDLL(None)
_libc.calloc.restype = c_void_p
_libc.calloc.argtypes = [c_size_t, c_size_t]
_libc.free.restype = None
_libc.free.argtypes = [c_void_p]


def _py_calloc(n, size):
    return _libc.calloc(n, size)


def _py_free(p):
    _libc.free(p)


C_CALLOC = fmi2CallbackAllocateMemory(_py_calloc)
C_FREE = fmi2CallbackFreeMemory(_py_free)


@dataclass
class LogRecord:
    env: int | None
    instance_name: str | None
    status: int
    category: str | None
    message: str | None  # raw text as passed by the FMU
    raw: bytes = b""     # message bytes exactly as received
    thread: int = 0      # threading.get_ident() of the thread the logger ran on

    @property
    def text(self) -> str:
        """The message as a printf-style host shows it (%% -> %, ## -> #)."""
        return (self.message or "").replace("%%", "%").replace("##", "#")

    def __str__(self):
        return f"[{STATUS_NAMES[self.status] if 0 <= self.status < 6 else self.status}|{self.category}] {self.message}"


class Callbacks:
    """Owns a callbacks struct plus the Python closures behind it (keeps them alive)."""

    def __init__(self, logger=True, step_finished=False, env: int | None = 0x5EED,
                 memory=True):
        self.log: list[LogRecord] = []
        self.steps: list[tuple[int | None, int, int]] = []
        self.env = env
        self.struct = fmi2CallbackFunctions()
        self._logger = None
        self._step = None
        if logger:
            def _log(env, name, status, category, message):
                self.log.append(LogRecord(
                    env, name.decode("utf-8", "replace") if name is not None else None, status,
                    category.decode("utf-8", "replace") if category is not None else None,
                    message.decode("utf-8", "replace") if message is not None else None,
                    message if message is not None else b"", threading.get_ident()))
            self._logger = fmi2CallbackLogger(_log)
            self.struct.logger = self._logger
        if step_finished:
            def _sf(env, status):
                self.steps.append((env, status, threading.get_ident()))
            self._step = fmi2StepFinished(_sf)
            self.struct.stepFinished = self._step
        if memory:
            self.struct.allocateMemory = C_CALLOC
            self.struct.freeMemory = C_FREE
        self.struct.componentEnvironment = env


def vr_array(vrs):
    return (fmi2ValueReference * len(vrs))(*vrs)


class Instance:
    """One FMU instance driven directly through ctypes."""

    def __init__(self, lib: Fmi2Library, guid: str, name: str = "inst", logging_on=False,
                 resource_uri: str | None = None, callbacks: Callbacks | None = None,
                 fmu_type: int = fmi2CoSimulation, **cb_kwargs):
        self.lib = lib
        self.cb = callbacks if callbacks is not None else Callbacks(**cb_kwargs)
        self.name = name
        self.c = lib.fmi2Instantiate(
            name.encode() if name is not None else None, fmu_type,
            guid.encode() if guid is not None else None,
            resource_uri.encode() if resource_uri is not None else None,
            byref(self.cb.struct), fmi2False, fmi2True if logging_on else fmi2False)
        self.freed = False
        self.time = 0.0

    # -- bookkeeping --------------------------------------------------------------------
    @property
    def log(self) -> list[LogRecord]:
        return self.cb.log

    def clear_log(self):
        self.cb.log.clear()

    def __bool__(self):
        return bool(self.c)

    def free(self):
        if self.c and not self.freed:
            self.lib.fmi2FreeInstance(self.c)
        self.freed = True

    # -- life cycle -----------------------------------------------------------------------
    def setup(self, start=0.0, stop=None, tol=None):
        self.time = start
        return self.lib.fmi2SetupExperiment(
            self.c, fmi2True if tol is not None else fmi2False, tol or 0.0, start,
            fmi2True if stop is not None else fmi2False, stop if stop is not None else 0.0)

    def enter_init(self):
        return self.lib.fmi2EnterInitializationMode(self.c)

    def exit_init(self):
        return self.lib.fmi2ExitInitializationMode(self.c)

    def init(self, start=0.0, stop=None):
        """setup + enter + exit; asserts each returns OK. Leaves the instance in StepComplete."""
        assert self.setup(start, stop) == OK, self.log
        assert self.enter_init() == OK, self.log
        assert self.exit_init() == OK, self.log
        return self

    def do_step(self, t, h, no_prior=fmi2True):
        s = self.lib.fmi2DoStep(self.c, t, h, no_prior)
        if s in (OK, WARNING):
            self.time = t + h
        return s

    def step(self, h):
        return self.do_step(self.time, h)

    def terminate(self):
        return self.lib.fmi2Terminate(self.c)

    def reset(self):
        return self.lib.fmi2Reset(self.c)

    # -- values -----------------------------------------------------------------------------
    def get_real(self, vrs):
        v = (fmi2Real * len(vrs))()
        s = self.lib.fmi2GetReal(self.c, vr_array(vrs), len(vrs), v)
        return s, list(v)

    def get_integer(self, vrs):
        v = (fmi2Integer * len(vrs))()
        s = self.lib.fmi2GetInteger(self.c, vr_array(vrs), len(vrs), v)
        return s, list(v)

    def get_boolean(self, vrs):
        v = (fmi2Boolean * len(vrs))()
        s = self.lib.fmi2GetBoolean(self.c, vr_array(vrs), len(vrs), v)
        return s, list(v)

    def get_string(self, vrs):
        v = (fmi2String * len(vrs))()
        s = self.lib.fmi2GetString(self.c, vr_array(vrs), len(vrs), v)
        return s, list(v)

    def set_real(self, vrs, vals):
        return self.lib.fmi2SetReal(self.c, vr_array(vrs), len(vrs), (fmi2Real * len(vals))(*vals))

    def set_integer(self, vrs, vals):
        return self.lib.fmi2SetInteger(self.c, vr_array(vrs), len(vrs),
                                       (fmi2Integer * len(vals))(*vals))

    def set_boolean(self, vrs, vals):
        return self.lib.fmi2SetBoolean(self.c, vr_array(vrs), len(vrs),
                                       (fmi2Boolean * len(vals))(*vals))

    def set_string(self, vrs, vals):
        return self.lib.fmi2SetString(self.c, vr_array(vrs), len(vrs),
                                      (fmi2String * len(vals))(*[x.encode() for x in vals]))

    def get(self, var):
        """Get one variable (model_description.Variable-like: .type, .vr)."""
        fn = {"Real": self.get_real, "Integer": self.get_integer,
              "Boolean": self.get_boolean, "String": self.get_string}[var.type]
        s, v = fn([var.vr])
        return s, v[0]

    def set(self, var, value):
        fn = {"Real": self.set_real, "Integer": self.set_integer,
              "Boolean": self.set_boolean, "String": self.set_string}[var.type]
        return fn([var.vr], [value])

    # -- FMU state --------------------------------------------------------------------------
    def get_state(self, state: c_void_p | None = None):
        st = state if state is not None else c_void_p()
        s = self.lib.fmi2GetFMUstate(self.c, byref(st))
        return s, st

    def set_state(self, st):
        return self.lib.fmi2SetFMUstate(self.c, st)

    def free_state(self, st):
        return self.lib.fmi2FreeFMUstate(self.c, byref(st))

    def serialize(self, st) -> tuple[int, bytes]:
        n = c_size_t()
        s = self.lib.fmi2SerializedFMUstateSize(self.c, st, byref(n))
        if s != OK:
            return s, b""
        buf = (fmi2Byte * max(n.value, 1))()
        s = self.lib.fmi2SerializeFMUstate(self.c, st, buf, n.value)
        return s, bytes(buf)[: n.value]

    def deserialize(self, data: bytes, state: c_void_p | None = None):
        st = state if state is not None else c_void_p()
        buf = (fmi2Byte * max(len(data), 1)).from_buffer_copy(data.ljust(max(len(data), 1), b"\0"))
        s = self.lib.fmi2DeSerializeFMUstate(self.c, buf, len(data), byref(st))
        return s, st

    # -- status inquiry ---------------------------------------------------------------------
    def get_status(self, kind):
        v = fmi2Status(-77)
        s = self.lib.fmi2GetStatus(self.c, kind, byref(v))
        return s, v.value

    def get_real_status(self, kind):
        v = fmi2Real(-77.0)
        s = self.lib.fmi2GetRealStatus(self.c, kind, byref(v))
        return s, v.value

    def get_integer_status(self, kind):
        v = fmi2Integer(-77)
        s = self.lib.fmi2GetIntegerStatus(self.c, kind, byref(v))
        return s, v.value

    def get_boolean_status(self, kind):
        v = fmi2Boolean(-77)
        s = self.lib.fmi2GetBooleanStatus(self.c, kind, byref(v))
        return s, v.value

    def get_string_status(self, kind):
        v = fmi2String(None)
        s = self.lib.fmi2GetStringStatus(self.c, kind, byref(v))
        return s, v.value

    def set_debug_logging(self, on, categories=None):
        if categories is None:
            return self.lib.fmi2SetDebugLogging(self.c, fmi2True if on else fmi2False, 0, None)
        arr = (fmi2String * len(categories))(*[c.encode() for c in categories])
        return self.lib.fmi2SetDebugLogging(self.c, fmi2True if on else fmi2False,
                                            len(categories), arr)


def error_lines(log: list[LogRecord], status: int = ERROR):
    return [r for r in log if r.status == status]


def status_lines(log: list[LogRecord]):
    """Records in the logStatus* categories (what LOG-04 counts)."""
    return [r for r in log if (r.category or "").startswith("logStatus")]


STATUS_CATEGORY = {WARNING: "logStatusWarning", DISCARD: "logStatusDiscard",
                   ERROR: "logStatusError", FATAL: "logStatusFatal"}


def check_one_status_line(log: list[LogRecord], status: int, must_contain=()):
    """LOG-04 / §0: exactly one message in the logStatus* category matching `status`, with that
    status, and no other logStatus* message. Returns the record."""
    lines = status_lines(log)
    assert len(lines) == 1, (
        f"expected exactly one logStatus* message for status {STATUS_NAMES[status]}, got "
        f"{len(lines)}: {[str(r) for r in log]}")
    r = lines[0]
    assert r.status == status, str(r)
    assert r.category == STATUS_CATEGORY[status], str(r)
    for word in must_contain:
        assert word.lower() in (r.message or "").lower(), f"{word!r} not in {r}"
    return r


def anon_bytes() -> int:
    """This process's anonymous resident memory (heap and anonymous mappings): the resident
    set less its file-backed and shared pages, which vary with the page cache's fault-around
    while other processes (the parallel test workers) read files; a leak is anonymous."""
    import psutil
    m = psutil.Process(os.getpid()).memory_info()
    return m.rss - m.shared


def component_calls(lib, c, int_vr=0):
    """Every function taking a component, called with handle `c` and otherwise valid
    arguments (Integer get/set use value reference `int_vr`, a set writes 0)."""
    vr = vr_array([0])
    ivr = vr_array([int_vr])
    st = c_void_p()
    return {
        "fmi2SetDebugLogging": lambda: lib.fmi2SetDebugLogging(c, 0, 0, None),
        "fmi2SetupExperiment": lambda: lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
        "fmi2EnterInitializationMode": lambda: lib.fmi2EnterInitializationMode(c),
        "fmi2ExitInitializationMode": lambda: lib.fmi2ExitInitializationMode(c),
        "fmi2Terminate": lambda: lib.fmi2Terminate(c),
        "fmi2Reset": lambda: lib.fmi2Reset(c),
        "fmi2GetReal": lambda: lib.fmi2GetReal(c, vr, 1, (fmi2Real * 1)()),
        "fmi2GetInteger": lambda: lib.fmi2GetInteger(c, ivr, 1, (fmi2Integer * 1)()),
        "fmi2GetBoolean": lambda: lib.fmi2GetBoolean(c, vr, 1, (fmi2Boolean * 1)()),
        "fmi2GetString": lambda: lib.fmi2GetString(c, vr, 1, (fmi2String * 1)()),
        "fmi2SetReal": lambda: lib.fmi2SetReal(c, vr, 1, (fmi2Real * 1)()),
        "fmi2SetInteger": lambda: lib.fmi2SetInteger(c, ivr, 1, (fmi2Integer * 1)()),
        "fmi2SetBoolean": lambda: lib.fmi2SetBoolean(c, vr, 1, (fmi2Boolean * 1)()),
        "fmi2SetString": lambda: lib.fmi2SetString(c, vr, 1, (fmi2String * 1)(b"x")),
        "fmi2GetFMUstate": lambda: lib.fmi2GetFMUstate(c, byref(st)),
        "fmi2SetFMUstate": lambda: lib.fmi2SetFMUstate(c, None),
        "fmi2FreeFMUstate": lambda: lib.fmi2FreeFMUstate(c, byref(c_void_p())),
        "fmi2SerializedFMUstateSize": lambda: lib.fmi2SerializedFMUstateSize(
            c, None, byref(c_size_t())),
        "fmi2SerializeFMUstate": lambda: lib.fmi2SerializeFMUstate(c, None, (fmi2Byte * 8)(), 8),
        "fmi2DeSerializeFMUstate": lambda: lib.fmi2DeSerializeFMUstate(
            c, (fmi2Byte * 8)(), 8, byref(c_void_p())),
        "fmi2GetDirectionalDerivative": lambda: lib.fmi2GetDirectionalDerivative(
            c, vr, 1, vr, 1, (fmi2Real * 1)(), (fmi2Real * 1)()),
        "fmi2SetRealInputDerivatives": lambda: lib.fmi2SetRealInputDerivatives(
            c, vr, 1, (fmi2Integer * 1)(1), (fmi2Real * 1)()),
        "fmi2GetRealOutputDerivatives": lambda: lib.fmi2GetRealOutputDerivatives(
            c, vr, 1, (fmi2Integer * 1)(1), (fmi2Real * 1)()),
        "fmi2DoStep": lambda: lib.fmi2DoStep(c, 0.0, 1e-3, 1),
        "fmi2CancelStep": lambda: lib.fmi2CancelStep(c),
        "fmi2GetStatus": lambda: lib.fmi2GetStatus(c, 0, byref(fmi2Status())),
        "fmi2GetRealStatus": lambda: lib.fmi2GetRealStatus(c, 2, byref(fmi2Real())),
        "fmi2GetIntegerStatus": lambda: lib.fmi2GetIntegerStatus(c, 0, byref(fmi2Integer())),
        "fmi2GetBooleanStatus": lambda: lib.fmi2GetBooleanStatus(c, 3, byref(fmi2Boolean())),
        "fmi2GetStringStatus": lambda: lib.fmi2GetStringStatus(c, 1, byref(fmi2String())),
    }
