"""Fixtures of the FMI 2.0 CS conformance suite (docs: /work/shared/spec/fmi2-conformance.md).

The suite tests the packed FMUs exactly as a user receives them: `dist/DctPlant.fmu`
and `dist/DctController.fmu`. The FMU-generic suites take the `dut` fixtures (the FMU under
test, parametrized over both); plant physics tests take `plant`. It never builds `dist/` itself — the one test
command (`tools/run-tests`) runs `./fmu-pack` first — and fails clearly when `dist/` is missing.
The only builds done here are the extra variants a test needs (the `panic-trigger` feature of
ABI-03, the second pack of PKG-07), into temporary directories.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from support import DIST, Fmu, load_fmu, run_fmu_pack

PLANT = "DctPlant"
CONTROLLER = "DctController"


def _require(path: Path) -> Path:
    if not path.is_file():
        pytest.fail(f"{path} does not exist: pack the FMUs first with "
                    f"./fmu-pack (tools/run-tests does this before running pytest)",
                    pytrace=False)
    return path


@pytest.fixture(scope="session")
def plant_fmu_path() -> Path:
    return _require(DIST / f"{PLANT}.fmu")


@pytest.fixture(scope="session")
def plant_session(plant_fmu_path, tmp_path_factory) -> Fmu:
    return load_fmu(plant_fmu_path, tmp_path_factory.mktemp("DctPlant"))


@pytest.fixture
def plant(plant_session):
    """The plant FMU; instances created with plant.new() are freed after the test."""
    yield plant_session
    plant_session.free_all()


@pytest.fixture(scope="session")
def plant_md(plant_session) -> ModelDescription:
    return plant_session.md


@pytest.fixture(scope="session")
def dct_run(plant_fmu_path, controller_fmu_path) -> Path:
    """The native runner binary target/release/dct-run (test_sweep, test_soak), built like
    tools/run-tests' cargo stages build it (a no-op when it is up to date)."""
    root = Path(__file__).resolve().parent.parent
    r = subprocess.run(["cargo", "build", "--release", "-q", "-p", "dct-runner", "--bin",
                        "dct-run"], cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return root / "target" / "release" / "dct-run"


@pytest.fixture(scope="session")
def controller_fmu_path() -> Path:
    return _require(DIST / f"{CONTROLLER}.fmu")


@pytest.fixture(scope="session")
def controller_session(controller_fmu_path, tmp_path_factory) -> Fmu:
    return load_fmu(controller_fmu_path, tmp_path_factory.mktemp("DctController"))


@pytest.fixture
def controller(controller_session):
    """The controller FMU; instances created with controller.new() are freed after the test."""
    yield controller_session
    controller_session.free_all()


# ---- the FMU-generic suites run over both FMUs ------------------------------------------
GENERIC = (PLANT, CONTROLLER)


@pytest.fixture(scope="session", params=GENERIC)
def dut_session(request) -> Fmu:
    """The FMU under test of the generic conformance suites: DctPlant, then DctController."""
    return request.getfixturevalue("plant_session" if request.param == PLANT
                                   else "controller_session")


@pytest.fixture
def dut(dut_session):
    """The FMU under test; instances created with dut.new() are freed after the test."""
    yield dut_session
    dut_session.free_all()


@pytest.fixture(scope="session")
def dut_md(dut_session):
    return dut_session.md


def session_fmu(request, name: str) -> Fmu:
    """The loaded FMU `name` (for tests parametrized at collection time by model name)."""
    return request.getfixturevalue("plant_session" if name == PLANT else "controller_session")


@pytest.fixture(scope="session")
def all_fmus() -> list[Path]:
    """Every FMU in dist/ (the plant always; the controller once it is packed)."""
    _require(DIST / f"{PLANT}.fmu")
    return sorted(DIST.glob("*.fmu"))


# ---- builds of extra variants ------------------------------------------------------------
@pytest.fixture(scope="session")
def panic_plant(tmp_path_factory) -> Fmu:
    """DctPlant built with `--features panic-trigger` (ABI-03): compiled once per session."""
    out = tmp_path_factory.mktemp("panic-build")
    run_fmu_pack(out, "--features", "panic-trigger")
    fmu = out / f"{PLANT}.fmu"
    assert fmu.is_file(), f"fmu-pack --features panic-trigger wrote no {fmu.name} into {out}"
    f = load_fmu(fmu, tmp_path_factory.mktemp("panic-DctPlant"))
    yield f
    f.free_all()


def pytest_collection_modifyitems(config, items):
    # Tests that compile (marker "build") go last so the normal release build in target/
    # stays the one the earlier tests and a later ./fmu-pack see for as long as possible.
    items.sort(key=lambda it: 1 if it.get_closest_marker("build") else 0)


@pytest.fixture(scope="session")
def tools_available():
    missing = [t for t in ("gcc", "readelf", "nm", "objdump") if shutil.which(t) is None]
    if missing:
        pytest.fail(f"required tools missing: {missing} (install binutils and gcc)")
    return True


os.environ.setdefault("PYTHONHASHSEED", "0")


def pytest_generate_tests(metafunc):
    # Tests taking `fmu_path` run once per FMU in dist/ (the plant now, the controller as soon
    # as it is packed). With no FMU at all they run once on the missing plant and fail clearly.
    if "fmu_path" in metafunc.fixturenames:
        fmus = sorted(DIST.glob("*.fmu")) or [DIST / f"{PLANT}.fmu"]
        metafunc.parametrize("fmu_path", [_Lazy(p) for p in fmus], ids=[p.stem for p in fmus])


class _Lazy:
    """Parameter wrapper: the existence check happens in the test, not at collection."""

    def __init__(self, p: Path):
        self.p = p

    def __repr__(self):
        return self.p.stem


@pytest.fixture
def fmu_file(fmu_path) -> Path:
    return _require(fmu_path.p)


@pytest.fixture
def fmu_loaded(fmu_file, tmp_path_factory, request) -> Fmu:
    key = fmu_file.stem
    if key == PLANT:
        _LOADED[key] = request.getfixturevalue("plant_session")
    if key not in _LOADED:
        _LOADED[key] = load_fmu(fmu_file, tmp_path_factory.mktemp(key + "-any"))
    f = _LOADED[key]
    yield f
    f.free_all()


_LOADED: dict[str, Fmu] = {}
