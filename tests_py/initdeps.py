"""Initialization-mode input dependencies of the outputs (MD-13), measured on the packed FMU.

`modelDescription/<Model>.initdeps` lists, for every output whose value at
`fmi2ExitInitializationMode` depends on an input, the inputs it depends on; build.rs writes
them into `<InitialUnknowns>` (together with every parameter, the other knowns). The file is
measured, not guessed: for each configuration of CONFIGS (the switch parameters that change
how the initial state is built) every input is set, one at a time, to several values (its
bounds, its middle, a scaled start, values outside the range, every Integer in range, the
other Boolean) in Initialization Mode, and every output that then differs from the
unperturbed run depends on that input. The union over the configurations is the table.
`test_model_structure.py` re-measures it and compares with the committed file both ways, so
a model change that adds (or removes) a dependency fails until the table is regenerated:

    ./fmu-pack && .venv/bin/python tests_py/initdeps.py      # rewrites both .initdeps files
"""

from __future__ import annotations

import struct
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from fmi2capi import ERROR, OK, WARNING  # noqa: E402
from support import DIST, REPO, Fmu, load_fmu  # noqa: E402

# Parameter settings under which the initial state is built differently (plant-model 8,
# interface.md); the defaults first.
CONFIGS: dict[str, list[dict[str, object]]] = {
    "DctPlant": [
        {},
        {"init_mode": 1},
        {"init_mode": 1, "init_gear": 2, "init_preselect": 3},
        {"init_mode": 1, "init_gear": 3, "init_preselect": 4},
        {"init_mode": 1, "init_gear": -1},
        {"hyd_level": 0, "syn_level": 0},
        {"hyd_level": 0, "syn_level": 0, "init_mode": 1, "init_gear": 2, "init_preselect": 1},
        {"hyd_level": 0, "syn_level": 0, "clutch_cmd_mode": 1, "init_mode": 1},
        {"hyd_level": 0, "syn_level": 0, "clutch_cmd_mode": 1, "init_mode": 1, "init_gear": 2,
         "init_preselect": 1},
        {"hyd_level": 0, "syn_level": 0, "syn_cmd_mode": 1},
        {"hyd_level": 0, "syn_level": 0, "solver": 1},
        {"mech_prescribe_speeds": True},
        {"eng_fuel_mode": 1, "eng_spark_mode": 1},
        {"vehicle_level": 0, "clutch_level": 0, "init_mode": 1},
        {"n217_model": 1, "profile": 1},
    ],
    "DctController": [
        {},
        {"ctl_est_mode": 0},
        {"ctl_fb_enable": False, "ctl_adapt_enable": False},
    ],
}

HEADER = """\
# {model}: inputs each output depends on in Initialization Mode (<InitialUnknowns>, MD-13),
# besides every parameter. Outputs not listed depend on no input there. Measured on the packed
# FMU, not written by hand: regenerate with `.venv/bin/python tests_py/initdeps.py` after
# ./fmu-pack (tests_py/test_model_structure.py fails while this file is out of date).
# Format: output | input input ...
"""


def path_for(model: str) -> Path:
    return REPO / "modelDescription" / f"{model}.initdeps"


def read(path: Path) -> dict[str, set[str]]:
    deps: dict[str, set[str]] = {}
    for line in path.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        out, _, ins = line.partition("|")
        deps[out.strip()] = set(ins.split())
    return deps


def render(model: str, deps: dict[str, set[str]], order: list[str]) -> str:
    rank = {n: k for k, n in enumerate(order)}
    lines = [HEADER.format(model=model)]
    width = max((len(o) for o in deps), default=0)
    for out in sorted(deps, key=rank.__getitem__):
        lines.append(f"{out:<{width}} | {' '.join(sorted(deps[out], key=rank.__getitem__))}")
    return "\n".join(lines) + "\n"


def _candidates(v) -> list:
    """Values to try for input `v` (its start excluded)."""
    if v.type == "Boolean":
        return [not v.start]
    if v.type == "Integer":
        lo = int(v.min) if v.min is not None else v.start - 2
        hi = int(v.max) if v.max is not None else v.start + 2
        return [x for x in range(lo - 1, hi + 2) if x != v.start]
    s = v.start
    xs = [s * 1.3 + 0.1, s - 1.0]
    if v.min is not None and v.max is not None:
        span = v.max - v.min
        xs += [v.min, v.max, 0.5 * (v.min + v.max), v.min - span, v.max + span]
    return [x for x in dict.fromkeys(xs) if x != s]


def _outputs(inst, md) -> dict:
    out = {}
    for v in md.outputs:
        s, x = inst.get(v)
        assert s == OK, (v.name, inst.log)
        out[v.name] = struct.pack("<d", x) if v.type == "Real" else x
    return out


def measure(fmu: Fmu, configs=None) -> dict[str, set[str]]:
    """output -> inputs it depends on at initialization, over `configs` (default CONFIGS).
    Each perturbed run starts from the FMU state captured in Initialization Mode right after
    the configuration was set (cheaper than a new instance; STATE-04 restores the mode)."""
    md = fmu.md
    deps: dict[str, set[str]] = {}
    inst = fmu.new("initdeps")
    for config in configs if configs is not None else CONFIGS[md.model_identifier]:
        assert inst.reset() == OK and inst.setup(0.0) == OK, inst.log
        for name, val in config.items():
            assert inst.set(md.by_name[name], val) == OK, (name, val, inst.log)
        assert inst.enter_init() == OK, inst.log
        s, st = inst.get_state()
        assert s == OK, inst.log
        assert inst.exit_init() in (OK, WARNING), f"configuration {config}: {inst.log}"
        base = _outputs(inst, md)
        for v in md.inputs:
            if v.name in config:
                continue
            for x in _candidates(v):
                assert inst.set_state(st) == OK, inst.log
                s = inst.set(v, x)
                if s == ERROR:   # e.g. an Integer outside its range is refused
                    continue
                assert s in (OK, WARNING), (v.name, x, s)
                if inst.exit_init() not in (OK, WARNING):
                    continue
                for out, val in _outputs(inst, md).items():
                    if val != base[out]:
                        deps.setdefault(out, set()).add(v.name)
        assert inst.free_state(st) == OK
    return deps


def main():
    for model in CONFIGS:
        with tempfile.TemporaryDirectory() as d:
            fmu = load_fmu(DIST / f"{model}.fmu", Path(d))
            deps = measure(fmu)
            order = [v.name for v in fmu.md.variables]
        p = path_for(model)
        p.write_text(render(model, deps, order))
        n = sum(len(x) for x in deps.values())
        print(f"wrote {p}: {len(deps)} outputs, {n} output-input pairs")


if __name__ == "__main__":
    main()
