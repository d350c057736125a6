"""Clean load/unload (MI-03, SM-03, STATE-11): nothing the FMU allocates outlives its last
fmi2FreeInstance, and the library really leaves the process at dlclose.

- valgrind memcheck runs the C host tests_py/c/load_cycles.c (built against the official
  headers): three cycles of dlopen -> instantiate -> step -> get/set -> FMU state get /
  serialize / deserialize / set (plus a truncated and a bit-flipped buffer) -> reset -> free ->
  dlclose per FMU, with 0 errors and 0 bytes definitely or indirectly lost. Before the fix the
  panic hook (16 bytes) and the emptied registries' B-tree roots (104 + 192 bytes) were
  orphaned at every unload.
- the same host natively, 400 cycles: resident memory after cycle 200 and at the end agree to
  two pages (measured: equal; the first ~150 cycles raise malloc's high-water mark);
- fmpy, 1000 cycles of simulate_fmu (which dlcloses after every run) in one fresh process: RSS
  grows by less than 1 MB after a warm-up (the little that remains is the interpreter's).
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


def test_native_load_unload_cycles_flat_rss(host, fmu_loaded):
    """400 load/run/unload cycles of the C host (no interpreter in between): the resident
    set after cycle 200 and after cycle 400 differ by at most two pages (a leak of 100 bytes a
    cycle would show 20 kB). Malloc's high-water mark may still step once in the first half:
    measured on the plant, 52 kB once between cycles 100 and 150, then equal to cycle 600."""
    p = subprocess.run([str(host)] + host_args(fmu_loaded, 400), capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0 and p.stdout.rstrip().endswith("OK"), p.stdout[-3000:]
    rss = {int(c): int(kb) for c, kb in re.findall(r"cycle (\d+) done, rss (-?\d+) kB",
                                                    p.stdout)}
    assert len(rss) == 400 and rss[200] > 0, p.stdout[-2000:]
    assert rss[400] - rss[200] <= 8, f"RSS {rss[200]} kB after cycle 200, {rss[400]} after 400"


_FMPY_CYCLES = r"""
import gc, sys
import fmpy
from fmi2capi import rss_bytes
d, warm, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
md = fmpy.read_model_description(d, validate=False)
kw = dict(stop_time=0.002, output_interval=1e-3, timeout=120, model_description=md,
          validate=False)
first = fmpy.simulate_fmu(d, **kw).tobytes()
for k in range(warm + n):
    if k == warm:
        rss0 = rss_bytes()
    assert fmpy.simulate_fmu(d, **kw).tobytes() == first, f"cycle {k} differs"
    if k % 10 == 9:
        gc.collect()   # fmpy's FMU objects are cyclic garbage: collect them at a steady pace
print("grown", rss_bytes() - rss0)
"""


@pytest.mark.slow
def test_fmpy_1000_load_unload_cycles_flat_memory(dut_session):
    """MI-03: in a fresh interpreter, 1000 x (dlopen -> instantiate -> simulate -> free ->
    dlclose) through fmpy.simulate_fmu after 200 warm-up cycles: every run equals the first
    and RSS grows by less than 1 MB (measured: 0.30 MB for either FMU). gc.collect() runs every
    10 cycles: fmpy's objects are cyclic garbage, and without it the interpreter's heap grows
    by about 1 MB over the first 600 cycles before the collector keeps pace (the C host above
    shows the FMU's own part is zero)."""
    p = run_python(_FMPY_CYCLES, dut_session.dir, 200, 1000, timeout=1200)
    assert p.returncode == 0, p.stdout + p.stderr[-4000:]
    grown = int(re.search(r"grown (-?\d+)", p.stdout).group(1))
    assert grown < 2**20, f"RSS grew by {grown / 2**20:.2f} MB over 1000 load/unload cycles"
