"""ABI-02: C types and signatures match the official FMI 2.0 headers.

A C master (tests_py/c/abi_check.c) is compiled with gcc against fmpy's copy of the official
headers (`fmi2Functions.h`, `fmi2FunctionTypes.h`, `fmi2TypesPlatform.h`), loads the FMU's
library with dlopen, takes all 34 functions through the header's `fmi2...TYPE` pointer types,
and runs instantiate / setup / init / 10 doSteps / getReal / state round trip / reset /
terminate / free with a real variadic C logger. The type sizes it prints are checked here.
The ctypes declarations used by the rest of the suite (fmi2capi.py) are checked against the
same numbers.
"""

from __future__ import annotations

import ctypes
import re
import subprocess
from pathlib import Path

import pytest

import fmpy
from fmi2capi import SIGNATURES, fmi2CallbackFunctions
from smmodel import Reps

HEADERS = Path(fmpy.__file__).parent / "c-code"
SRC = Path(__file__).parent / "c" / "abi_check.c"


@pytest.fixture(scope="module")
def abi_exe(tmp_path_factory, tools_available):
    exe = tmp_path_factory.mktemp("abi") / "abi_check"
    cmd = ["gcc", "-std=c11", "-D_GNU_SOURCE", "-Wall", "-Wextra", "-Werror", "-O1",
           f"-I{HEADERS}", str(SRC), "-o", str(exe), "-ldl", "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"compiling against the official headers failed:\n{p.stderr}"
    return exe


def test_headers_present():
    for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        assert (HEADERS / h).is_file(), h


def test_c_master_against_official_headers(abi_exe, fmu_loaded):
    """ABI-02: the C program runs to completion (exit 0) and the header types have the sizes
    the ABI-02 mapping requires (f64, i32, i32, u32, c_int enums, 5-pointer callbacks)."""
    f = fmu_loaded
    out_vr = Reps.of(f.md).real_out.vr
    p = subprocess.run([str(abi_exe), str(f.so), f.guid, f.resource_uri, str(out_vr)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    assert p.stdout.rstrip().endswith("OK"), p.stdout
    assert p.stderr == "", f"the FMU wrote to stderr: {p.stderr!r}"
    sizes = dict((k, int(v)) for k, v in re.findall(r"^sizeof (\w+) (\d+)", p.stdout, re.M))
    assert sizes == {"fmi2CallbackFunctions": 40, "fmi2Real": 8, "fmi2Integer": 4,
                     "fmi2Boolean": 4, "fmi2ValueReference": 4, "fmi2Status": 4,
                     "fmi2StatusKind": 4, "fmi2Type": 4, "fmi2Component": 8, "size_t": 8}
    assert "symbols 34" in p.stdout
    assert re.search(r"offsetof componentEnvironment 32", p.stdout)
    # the ctypes mirror used by the other tests agrees with the C compiler
    assert ctypes.sizeof(fmi2CallbackFunctions) == sizes["fmi2CallbackFunctions"]
    assert fmi2CallbackFunctions.componentEnvironment.offset == 32
    assert len(SIGNATURES) == 34


def test_header_prototypes_match_ctypes(abi_exe):
    """ABI-02: every function of SIGNATURES has a `<name>TYPE` typedef in the header with the
    same parameter count (guards the ctypes declarations against drift)."""
    text = (HEADERS / "fmi2FunctionTypes.h").read_text()
    for name, (_, argtypes) in SIGNATURES.items():
        m = re.search(r"typedef\s+[\w\s\*]+?\b" + name + r"TYPE\s*\(([^;]*?)\);", text, re.S)
        assert m, f"{name}TYPE not found in the header"
        params = m.group(1).strip()
        n = 0 if params in ("", "void") else params.count(",") + 1
        assert n == len(argtypes), f"{name}: header has {n} parameters, ctypes {len(argtypes)}"
