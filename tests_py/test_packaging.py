"""Packaging and binary interface of the packed FMUs.

Conformance items: PKG-01..PKG-07, ABI-01 (exactly the 34 FMI 2.0 CS exports), PKG-06 glibc
baseline documented. Zip rules are checked with Python's zipfile plus a raw parse of the local
headers and the end-of-central-directory record (zipinfo is not needed).
"""

from __future__ import annotations

import hashlib
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest

import fmpy
from support import run_fmu_pack
from fmi2capi import FMI2_CS_FUNCTIONS, FMI2_ME_ONLY_FUNCTIONS

# PKG-01 / PKG-04: the exact entry list of each FMU, in archive order (= sorted order, PKG-07).
# Keep in sync with ./fmu-pack when content is added on purpose.
EXPECTED_ENTRIES = {
    "DctPlant": ["binaries/linux64/DctPlant.so", "documentation/index.html",
                 "documentation/licenses/license.txt", "modelDescription.xml"],
    "DctController": ["binaries/linux64/DctController.so", "documentation/index.html",
                      "documentation/licenses/license.txt", "modelDescription.xml"],
}
REQUIRED_ENTRIES = ["modelDescription.xml", "documentation/index.html",
                    "documentation/licenses/license.txt"]
SYSTEM_LIBS = {"libc.so.6", "libm.so.6", "libgcc_s.so.1", "libpthread.so.0", "libdl.so.2",
               "ld-linux-x86-64.so.2"}


def _mid(fmu: Path) -> str:
    return fmu.stem


@pytest.fixture
def zf(fmu_file):
    with zipfile.ZipFile(fmu_file) as z:
        yield z


@pytest.fixture
def so_path(fmu_loaded) -> Path:
    return fmu_loaded.so


# ---- PKG-01 / PKG-02 / PKG-04 ---------------------------------------------------------------
def test_required_entries(zf, fmu_file):
    """PKG-01 / PKG-02: modelDescription.xml at the root and binaries/linux64/<id>.so."""
    names = zf.namelist()
    assert "modelDescription.xml" in names
    assert f"binaries/linux64/{_mid(fmu_file)}.so" in names
    for n in REQUIRED_ENTRIES:
        assert n in names, f"{n} missing"
    assert not [n for n in names if n.startswith("sources/")], "binary-only FMU: no sources/"
    assert not [n for n in names if n.startswith("binaries/") and
                not n.startswith("binaries/linux64/")], "only linux64 binaries"
    assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", _mid(fmu_file))


def test_entry_list_exact(zf, fmu_file):
    """PKG-04: optional content only at the standard paths; the entry list is exactly the
    documented one."""
    names = [n for n in zf.namelist() if not n.endswith("/")]
    allowed = re.compile(r"^(modelDescription\.xml|model\.png|binaries/linux64/[^/]+\.so|"
                         r"documentation/.+|resources/.+|extra/[a-z0-9.-]+\.[a-z0-9.-]+/.+)$")
    bad = [n for n in names if not allowed.match(n)]
    assert not bad, f"entries outside the standard layout: {bad}"
    for n in names:
        if n.startswith("extra/"):
            dom = n.split("/")[1]
            assert not dom.startswith(("org.fmi-standard", "org.modelica")) or \
                dom == "org.fmi-standard.fmi-ls-ref", f"reserved extra/ prefix: {n}"
    assert _mid(fmu_file) in EXPECTED_ENTRIES, "add the new FMU's entry list to EXPECTED_ENTRIES"
    assert names == EXPECTED_ENTRIES[_mid(fmu_file)]


def test_fmpy_supported_platforms(fmu_file):
    """PKG-01: fmpy.supported_platforms == ['linux64']."""
    assert fmpy.supported_platforms(str(fmu_file)) == ["linux64"]


def test_fmpy_loads_library_by_model_identifier(fmu_file, tmp_path):
    """PKG-02: fmpy's FMU2Slave finds binaries/linux64/<modelIdentifier>.so and instantiates."""
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(str(fmu_file))
    d = fmpy.extract(str(fmu_file), unzipdir=str(tmp_path / "x"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="pkg")
    fmu.instantiate()
    fmu.freeInstance()


# ---- PKG-03 ---------------------------------------------------------------------------------
def test_zip_structure(zf, fmu_file):
    """PKG-03: stored/deflate only, version needed <= 2.0 (central + local headers), no
    encryption, no zip64, not spanned, no symlinks, ASCII names with forward slashes, no
    absolute/./.. paths, no duplicates; PKG-07: sorted, fixed timestamps."""
    infos = zf.infolist()
    names = [i.filename for i in infos]
    assert len(names) == len(set(names)), "duplicate entries"
    assert names == sorted(names), f"entries not sorted: {names}"
    raw = fmu_file.read_bytes()
    for i in infos:
        n = i.filename
        assert i.compress_type in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED), (n, i.compress_type)
        assert i.extract_version <= 20, (n, i.extract_version)
        assert not i.flag_bits & 0x1, f"{n} is encrypted"
        assert i.file_size < 0xFFFFFFFF and i.compress_size < 0xFFFFFFFF and \
            i.header_offset < 0xFFFFFFFF, f"{n} needs zip64"
        assert b"\x01\x00" not in _extra_ids(i.extra), f"{n} has a zip64 extra field"
        mode = i.external_attr >> 16
        assert (mode & 0o170000) != 0o120000, f"{n} is a symbolic link"
        assert n.isascii(), n
        assert "\\" not in n and not n.startswith(("/", "./")), n
        assert ".." not in n.split("/"), n
        sig, ver, flags, method = struct.unpack_from("<IHHH", raw, i.header_offset)
        assert sig == 0x04034B50, f"{n}: bad local header"
        assert ver <= 20 and method == i.compress_type and not flags & 1, (n, ver, method, flags)
    eocd = raw.rfind(b"PK\x05\x06")
    assert eocd >= 0
    disk, cd_disk, n_this, n_total = struct.unpack_from("<HHHH", raw, eocd + 4)
    assert disk == 0 and cd_disk == 0 and n_this == n_total == len(infos), "split/spanned zip"
    assert raw.rfind(b"PK\x06\x06") < 0, "zip64 end record"
    assert len({i.date_time for i in infos}) == 1, "timestamps are not fixed (PKG-07)"


def _extra_ids(extra: bytes) -> list[bytes]:
    out, k = [], 0
    while k + 4 <= len(extra):
        hid = extra[k:k + 2]
        ln = struct.unpack_from("<H", extra, k + 2)[0]
        out.append(hid)
        k += 4 + ln
    return out


# ---- PKG-05 ---------------------------------------------------------------------------------
def test_runs_with_binaries_and_resources_only(fmu_file, tmp_path):
    """PKG-05: simulate with only binaries/ and resources/ extracted (fmpy's partial extract,
    plus an explicit one without documentation/ and extra/)."""
    r = fmpy.simulate_fmu(str(fmu_file), stop_time=0.05, output_interval=0.01, timeout=120)
    assert len(r) >= 5
    d = tmp_path / "partial"
    with zipfile.ZipFile(fmu_file) as z:
        for n in z.namelist():
            if n.startswith(("binaries/", "resources/")) or n == "modelDescription.xml":
                z.extract(n, d)
    r2 = fmpy.simulate_fmu(str(d), stop_time=0.05, output_interval=0.01, timeout=120)
    assert r.dtype == r2.dtype and r.tobytes() == r2.tobytes()


# ---- PKG-06 / ABI-01 ------------------------------------------------------------------------
def _run(*cmd) -> str:
    return subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=120).stdout


def test_needed_libraries_and_no_rpath(so_path, tools_available):
    """PKG-06: NEEDED only system libraries; no RPATH/RUNPATH."""
    dyn = _run("readelf", "-d", str(so_path))
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dyn))
    assert needed, dyn
    assert needed <= SYSTEM_LIBS, f"non-system dependencies: {needed - SYSTEM_LIBS}"
    assert "(RPATH)" not in dyn and "(RUNPATH)" not in dyn, dyn


def test_exports_exactly_the_fmi2_cs_functions(so_path, tools_available):
    """ABI-01: `nm -D --defined-only` lists exactly the 34 FMI 2.0 CS functions (no Model
    Exchange functions, nothing else)."""
    out = _run("nm", "-D", "--defined-only", str(so_path))
    syms = sorted(line.split()[-1] for line in out.splitlines() if line.strip())
    syms = [s.split("@")[0] for s in syms]
    assert syms == FMI2_CS_FUNCTIONS, (
        f"missing {sorted(set(FMI2_CS_FUNCTIONS) - set(syms))}, "
        f"extra {sorted(set(syms) - set(FMI2_CS_FUNCTIONS))}")
    assert not set(syms) & set(FMI2_ME_ONLY_FUNCTIONS)
    for line in out.splitlines():
        if line.split()[-1] in FMI2_CS_FUNCTIONS:
            assert line.split()[1] == "T", f"not a text (function) symbol: {line}"


def _max_glibc(so_path) -> str:
    out = _run("objdump", "-T", str(so_path))
    vers = set(re.findall(r"GLIBC_([0-9][0-9.]*)", out))
    assert vers, "no GLIBC symbol versions found"
    return max(vers, key=lambda v: tuple(int(x) for x in v.split(".")))


def test_glibc_baseline_documented(so_path, fmu_file, tools_available):
    """PKG-06 SHOULD: the highest required GLIBC_x.y is stated in documentation/index.html."""
    top = _max_glibc(so_path)
    print(f"highest required glibc symbol version of {so_path.name}: GLIBC_{top}")
    with zipfile.ZipFile(fmu_file) as z:
        doc = z.read("documentation/index.html").decode("utf-8")
    stated = set(re.findall(r"(?:GLIBC_|glibc\s*)([0-9]+\.[0-9]+(?:\.[0-9]+)?)", doc, re.I))
    assert stated, "documentation/index.html states no glibc baseline"
    assert top in stated, f"binary needs GLIBC_{top}, documentation states {sorted(stated)}"
    assert max(stated, key=lambda v: tuple(int(x) for x in v.split("."))) == top, \
        f"documentation states {sorted(stated)} but the binary needs at most GLIBC_{top}"


def test_documentation_content(fmu_file):
    """CPL-06 / PKG-04 / STATE-08: documentation/index.html lists every variable, the
    recommended communication step, the state-serialization format version and the glibc
    baseline; the license file is not empty."""
    from mdinfo import ModelDescription
    md = ModelDescription.from_fmu(fmu_file)
    with zipfile.ZipFile(fmu_file) as z:
        doc = z.read("documentation/index.html").decode("utf-8")
        lic = z.read("documentation/licenses/license.txt").decode("utf-8")
    missing = [v.name for v in md.variables if v.name not in doc]
    assert not missing, f"variables not documented: {missing[:20]}"
    assert re.search(r"format version", doc, re.I), "state format version not documented"
    assert re.search(r"glibc", doc, re.I)
    assert md.default_experiment["stepSize"] in doc or \
        str(float(md.default_experiment["stepSize"])) in doc, "recommended step not documented"
    assert len(lic) > 200 and "MIT" in lic


def test_library_file_is_elf_x86_64(so_path):
    """PKG-01: the binary under linux64 is an x86-64 ELF shared object."""
    head = so_path.read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and head[4] == 2, "not a 64-bit ELF"
    assert struct.unpack_from("<H", head, 16)[0] == 3, "not ET_DYN"
    assert struct.unpack_from("<H", head, 18)[0] == 62, "not x86-64"


# ---- PKG-07 ---------------------------------------------------------------------------------
@pytest.mark.build
@pytest.mark.timeout(3600)
def test_reproducible_pack(plant_fmu_path, tmp_path):
    """PKG-07: a second, clean build of the same sources in another directory (fresh
    --target-dir, so nothing is reused from target/) packs a byte-identical .fmu: build paths
    are remapped, timestamps fixed, entries sorted, the GUID deterministic."""
    import calendar
    import time as _time
    from mdinfo import ModelDescription
    # same SOURCE_DATE_EPOCH as the pack of dist/ (a commit in between would change it)
    stamp = ModelDescription.from_fmu(plant_fmu_path).root.get("generationDateAndTime")
    epoch = calendar.timegm(_time.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ"))
    target = tmp_path / "clean-target"
    try:
        run_fmu_pack(tmp_path / "again", "--target-dir", str(target),
                     env={"SOURCE_DATE_EPOCH": str(epoch)})
    finally:
        shutil.rmtree(target, ignore_errors=True)
    again = tmp_path / "again" / plant_fmu_path.name
    assert again.is_file()
    h1 = hashlib.sha256(plant_fmu_path.read_bytes()).hexdigest()
    h2 = hashlib.sha256(again.read_bytes()).hexdigest()
    if h1 != h2:
        with zipfile.ZipFile(plant_fmu_path) as a, zipfile.ZipFile(again) as b:
            diff = [i.filename for i in a.infolist()
                    if i.filename not in b.namelist() or a.read(i) != b.read(i.filename)]
        pytest.fail(f"clean rebuild differs (sha256 {h1[:12]} vs {h2[:12]}); entries differing: "
                    f"{diff} (if the sources changed after dist/ was packed, re-run ./fmu-pack)")
