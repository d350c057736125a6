"""Clean load/unload (MI-03, SM-03, STATE-11): nothing the FMU allocates outlives its last
fmi2FreeInstance, and the library really leaves the process at dlclose.

- valgrind memcheck runs the C host tests_py/c/load_cycles.c (built against the official
  headers): three cycles of dlopen -> instantiate -> step -> get/set -> FMU state get /
  serialize / deserialize / set (plus a truncated and a bit-flipped buffer) -> reset -> free ->
  dlclose per FMU, with 0 errors and 0 bytes definitely or indirectly lost. Before the fix the
  panic hook (16 bytes) and the emptied registries' B-tree roots (104 + 192 bytes) were
  orphaned at every unload.
- the same host natively, 1500 cycles: malloc's bytes in use grow by at most 4 kB over cycles
  500-1000 or over 1000-1500 (a block leaked per cycle shows 16 kB in each; the loader's
  bookkeeping steps, which level off, may fall in one of them), the anonymous resident memory
  by one high-water step;
- fmpy, 1000 cycles of simulate_fmu (which dlcloses after every run) in one fresh process: the
  anonymous resident memory grows by less than 1 MB after a warm-up (the little that remains
  is the interpreter's).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from smmodel import Reps
from support import run_python
from test_abi_header import HEADERS

SRC = Path(__file__).parent / "c" / "load_cycles.c"


@pytest.fixture(scope="module")
def host(tmp_path_factory, tools_available):
    exe = tmp_path_factory.mktemp("load_cycles") / "load_cycles"
    cmd = ["gcc", "-std=c11", "-D_GNU_SOURCE", "-Wall", "-Wextra", "-Werror", "-O1", "-g",
           f"-I{HEADERS}", str(SRC), "-o", str(exe), "-ldl", "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"compiling load_cycles.c failed:\n{p.stderr}"
    return exe


def host_args(f, cycles: int) -> list[str]:
    reps = Reps.of(f.md)
    return [str(f.so), f.guid, f.resource_uri, str(reps.real_out.vr), str(reps.real_in.vr),
            str(cycles)]


def test_valgrind_three_load_unload_cycles(host, fmu_loaded):
    """valgrind memcheck: 0 errors, 0 bytes definitely and 0 indirectly lost after three
    load/run/unload cycles; the host itself checks every status and that RTLD_NOLOAD no
    longer finds the library after each dlclose."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (tools/setup-venv installs Debian's valgrind "
                    "when run as root)", pytrace=False)
    cmd = [valgrind, "--leak-check=full", "--show-leak-kinds=definite,indirect",
           "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=99",
           str(host)] + host_args(fmu_loaded, 3)
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    report = p.stderr
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stdout}\n{report[-6000:]}"
    assert p.stdout.rstrip().endswith("OK"), p.stdout
    assert p.stdout.count("done") == 3, p.stdout
    assert re.search(r"ERROR SUMMARY: 0 errors", report), report[-3000:]
    if "All heap blocks were freed" not in report:
        assert re.search(r"definitely lost: 0 bytes in 0 blocks", report), report[-3000:]
        assert re.search(r"indirectly lost: 0 bytes in 0 blocks", report), report[-3000:]


def test_native_load_unload_cycles_flat_memory(host, fmu_loaded):
    """1500 load/run/unload cycles of the C host (no interpreter in between): the bytes malloc has
    handed out and not had back (mallinfo2 in-use + mmapped) grow by at most 4 kB in one of the
    windows of cycles 500-1000 and 1000-1500, where a leak of one block a cycle would show 16 kB
    in each (malloc's smallest chunk is 32 bytes), and the anonymous resident memory by at most
    one malloc high-water step (64 kB) from cycle 500 to 1500. The bytes in use rise in steps
    that level off, at cycles that move with the path to the library and the process's
    environment, that is with glibc's loader bookkeeping (valgrind above finds none of the
    library's blocks lost after dlclose): measured on the plant run alone 85.9 kB at cycle 100,
    95.1 kB at 500, 97.0 kB at 1200, then flat to 1500; in a pytest-xdist worker the
    controller's +4.0 / +11.2 / +1.0 kB over cycles 100-500 / 500-1000 / 1000-1500 (steps of
    0.3-2.9 kB from cycle 482 to 1007, the same at every run), the plant's +4.5 / +2.9 / +0.7
    kB, while run alone the controller's stay flat from cycle 150 on. The anonymous memory steps
    by 48-52 kB once, at a cycle that moves with the environment (cycle 375 in a pytest-xdist
    worker)."""
    p = subprocess.run([str(host)] + host_args(fmu_loaded, 1500), capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0 and p.stdout.rstrip().endswith("OK"), p.stdout[-3000:]
    rows = re.findall(r"cycle (\d+) done, anon (-?\d+) kB, heap (\d+) B", p.stdout)
    anon = {int(c): int(kb) for c, kb, _ in rows}
    heap = {int(c): int(b) for c, _, b in rows}
    assert len(rows) == 1500 and anon[500] > 0 and heap[500] > 0, p.stdout[-2000:]
    grew = {(a, b): heap[b] - heap[a] for a, b in ((500, 1000), (1000, 1500))}
    assert min(grew.values()) <= 4096, f"heap in use grew by {grew} B over those cycles"
    assert anon[1500] - anon[500] <= 64, (f"anonymous memory {anon[500]} kB after cycle 500, "
                                          f"{anon[1500]} after 1500")


_FMPY_CYCLES = r"""
import gc, sys
import fmpy
from fmi2capi import anon_bytes
d, warm, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
md = fmpy.read_model_description(d, validate=False)
kw = dict(stop_time=0.002, output_interval=1e-3, timeout=120, model_description=md,
          validate=False)
first = fmpy.simulate_fmu(d, **kw).tobytes()
for k in range(warm + n):
    if k == warm:
        mem0 = anon_bytes()
    assert fmpy.simulate_fmu(d, **kw).tobytes() == first, f"cycle {k} differs"
    if k % 10 == 9:
        gc.collect()   # fmpy's FMU objects are cyclic garbage: collect them at a steady pace
print("grown", anon_bytes() - mem0)
"""


@pytest.mark.slow
def test_fmpy_1000_load_unload_cycles_flat_memory(dut_session):
    """MI-03: in a fresh interpreter, 1000 x (dlopen -> instantiate -> simulate -> free ->
    dlclose) through fmpy.simulate_fmu after 200 warm-up cycles: every run equals the first
    and the anonymous resident memory grows by less than 1 MB (measured: 0.30 MB for either
    FMU). gc.collect() runs every 10 cycles: fmpy's objects are cyclic garbage, and without
    it the interpreter's heap grows by about 1 MB over the first 600 cycles before the
    collector keeps pace (the C host above shows the FMU's own part is zero)."""
    p = run_python(_FMPY_CYCLES, dut_session.dir, 200, 1000, timeout=1200)
    assert p.returncode == 0, p.stdout + p.stderr[-4000:]
    grown = int(re.search(r"grown (-?\d+)", p.stdout).group(1))
    assert grown < 2**20, (f"anonymous resident memory grew by {grown / 2**20:.2f} MB over "
                           "1000 load/unload cycles")
