"""Helpers shared by the conformance tests: crash isolation, state prefixes, comparisons."""

from __future__ import annotations

import functools
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from fmi2capi import Fmi2Library, Instance
from mdinfo import ModelDescription

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
# Overridable for developing the suite against another build (normally unset):
DIST = Path(os.environ.get("DCT_FMU_DIST") or REPO / "dist")
FMU_PACK = Path(os.environ.get("DCT_FMU_PACK") or REPO / "fmu-pack")


# ---- crash isolation -----------------------------------------------------------------------
def forked(timeout: float = 300.0):
    """Run the decorated test body in a forked child process.

    Abuse tests hand the FMU NULLs, freed handles and hostile buffers; an FMU bug there is a
    segfault, which must fail *that* test (with the signal named) instead of killing the whole
    pytest session. Assertion failures in the child are reported with their traceback.
    """

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            with tempfile.NamedTemporaryFile(prefix="forked-", suffix=".txt", delete=False) as f:
                report = f.name
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:  # child
                code = 0
                try:
                    fn(*args, **kwargs)
                except BaseException:  # noqa: BLE001 - everything must reach the parent
                    code = 1
                    try:
                        Path(report).write_text(traceback.format_exc())
                    except BaseException:
                        pass
                finally:
                    sys.stdout.flush()
                    sys.stderr.flush()
                os._exit(code)
            deadline = time.monotonic() + timeout
            try:
                while True:
                    wpid, status = os.waitpid(pid, os.WNOHANG)
                    if wpid:
                        break
                    if time.monotonic() > deadline:
                        pytest.fail(f"test body did not finish within {timeout} s (hang)")
                    time.sleep(0.002)
            except BaseException:
                # our own timeout, pytest-timeout or Ctrl-C: never leave the child behind
                try:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                except ChildProcessError:
                    pass
                if os.path.exists(report):
                    os.unlink(report)
                raise
            text = Path(report).read_text() if os.path.exists(report) else ""
            os.unlink(report)
            if os.WIFSIGNALED(status):
                sig = os.WTERMSIG(status)
                pytest.fail(f"the process crashed with signal {signal.Signals(sig).name} "
                            f"(the FMU must never crash its host)\n{text}")
            code = os.WEXITSTATUS(status)
            if code != 0:
                pytest.fail(f"failure in the isolated test body:\n{text}", pytrace=False)

        return wrapper

    return deco


# ---- comparisons -----------------------------------------------------------------------------
def bits(a) -> np.ndarray:
    """Bit pattern view of a float array (NaN-safe exact comparison)."""
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return a.view(np.uint64)


def assert_bit_identical(a, b, what="results"):
    a = np.asarray(a)
    b = np.asarray(b)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    if a.dtype.names:
        for n in a.dtype.names:
            assert_bit_identical(a[n].astype(np.float64), b[n].astype(np.float64), f"{what}[{n}]")
        return
    ba, bb = bits(a), bits(b)
    if not np.array_equal(ba, bb):
        idx = np.argwhere(ba != bb)
        first = tuple(idx[0])
        raise AssertionError(f"{what}: {len(idx)} values differ; first at {first}: "
                             f"{a[first]!r} vs {b[first]!r}")


def assert_close_struct(a, b, rtol, atol, what="results", skip=("time",)):
    """Compare two structured arrays variable by variable; the message names the worst one."""
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    worst = []
    for n in a.dtype.names:
        if n in skip:
            continue
        x = a[n].astype(np.float64)
        y = b[n].astype(np.float64)
        tol = atol + rtol * np.maximum(np.abs(x), np.abs(y))
        err = np.abs(x - y)
        bad = ~(err <= tol)
        if bad.any():
            i = int(np.argmax(np.where(bad, err - tol, -np.inf)))
            worst.append(f"{n}: {int(bad.sum())} samples off, e.g. [{i}] {x[i]!r} vs {y[i]!r}")
    assert not worst, f"{what} differ beyond rtol={rtol}, atol={atol}:\n  " + "\n  ".join(worst)


def python_exe() -> str:
    return sys.executable


def run_python(code: str, *args, timeout=600, cwd=None, env=None) -> subprocess.CompletedProcess:
    """Run a Python snippet in a fresh interpreter (same venv), capturing its output."""
    e = dict(os.environ)
    e["PYTHONPATH"] = str(TESTS) + os.pathsep + e.get("PYTHONPATH", "")
    if env:
        e.update(env)
    return subprocess.run([python_exe(), "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=e)


def f64(x: float) -> bytes:
    return struct.pack("<d", x)


def run_fmu_pack(out_dir: Path, *extra, timeout=3600, env=None) -> subprocess.CompletedProcess:
    """./fmu-pack [extra] --out-dir OUT (the pack script's own CLI)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [str(FMU_PACK), *extra, "--out-dir", str(out_dir)]
    e = dict(os.environ)
    e.update(env or {})
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=e)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout[-4000:]}\n"
                    f"{p.stderr[-4000:]}", pytrace=False)
    return p


# ---- a packed FMU, extracted and loaded --------------------------------------------------
@dataclass
class Fmu:
    """One packed FMU: its file, extracted tree, model description and loaded library."""
    path: Path
    dir: Path
    md: ModelDescription
    so: Path
    lib: Fmi2Library
    instances: list = field(default_factory=list)

    @property
    def guid(self) -> str:
        return self.md.guid

    @property
    def resource_uri(self) -> str:
        return (self.dir / "resources").as_uri()

    def new(self, name="inst", guid=None, **kw) -> Instance:
        """Instantiate (freed automatically at the end of the test that asked for it)."""
        kw.setdefault("resource_uri", self.resource_uri)
        inst = Instance(self.lib, self.guid if guid is None else guid, name=name, **kw)
        self.instances.append(inst)
        return inst

    def free_all(self):
        for inst in self.instances:
            if inst.c and not inst.freed:
                inst.free()
        self.instances.clear()


def _extract(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(into)
    return into


def load_fmu(path: Path, into: Path, mode=None) -> Fmu:
    d = _extract(path, into)
    md = ModelDescription((d / "modelDescription.xml").read_bytes())
    so = d / "binaries" / "linux64" / f"{md.model_identifier}.so"
    lib = Fmi2Library(so) if mode is None else Fmi2Library(so, mode=mode)
    return Fmu(path=path, dir=d, md=md, so=so, lib=lib)


