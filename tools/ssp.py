"""The SSP 1.0 system ``dist/DctDrive.ssp`` (fmi2-conformance CPL-01); libcosim and ecospy runs.

``write_ssp`` reads the two model descriptions from the FMUs and writes a zip holding
``SystemStructure.ssd`` and ``resources/DctPlant.fmu`` + ``resources/DctController.fmu``.
The SSD wires by equal names (interface.md): every controller output to the plant input of
the same name, every controller input except ``drv_*`` from the plant output of the same
name; a name without its counterpart, or a pair whose type or unit differ (CPL-03), raises
``SspError``. The driver inputs ``drv_pedal``, ``drv_brake``, ``drv_selector`` and the
master-set plant inputs ``veh_brake_torque_cmd``, ``veh_grade`` are declared as connectors
of the top-level system (kind ``input``) and of their components. By default they are not
joined to the components by ``<Connection>`` elements: libcosim's SSP parser
(``ssp_parser.cpp``) requires ``startElement`` and ``endElement`` on every connection and
looks both up among the components, so a connection from a system connector makes it refuse
the file. The master sets ``ctrl.drv_*`` and ``plant.veh_*`` directly
(``run_ssp_libcosim`` does). ``wire_system_inputs=True`` adds those system connections for
tools that support them (fmpy's ``simulate_ssp``).

``run_ssp_libcosim`` loads the ``.ssp`` with ``CosimExecution.from_ssp_file`` (libcosimpy
0.0.6: ``from_ssp_file(ssp_path, step_size=None)``, which unzips an ``.ssp`` itself), drives
the inputs from a scenario file at every step through an override manipulator, and returns
the recorded variables per communication point (t = h, 2h, …; libcosim has no sample at 0).
It runs in a subprocess, as tests_py/harness.py does, so a crash cannot take the caller down
and libcosim's log is captured. ``run_ssp_ecospy`` is the same run in ecospy (Ecos).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"
PLANT_FMU = DIST / "DctPlant.fmu"
CONTROLLER_FMU = DIST / "DctController.fmu"
SSP_PATH = DIST / "DctDrive.ssp"
PLANT, CTRL = "plant", "ctrl"
DRIVER_INPUTS = ("drv_pedal", "drv_brake", "drv_selector")
MASTER_PLANT_INPUTS = ("veh_brake_torque_cmd", "veh_grade")
SSD_NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
          'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"')


class SspError(ValueError):
    """The two FMUs cannot be wired by equal names (the message names the variable)."""


@dataclass(frozen=True)
class Port:
    """An input or output of an FMU: name, causality, FMI type (Real/Integer/Boolean), unit."""

    name: str
    causality: str
    type: str
    unit: str = ""


def ports_from_model_description(md) -> list[Port]:
    """Inputs and outputs of an ``fmpy.read_model_description`` result."""
    out = []
    for v in md.modelVariables:
        if v.causality not in ("input", "output"):
            continue
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        out.append(Port(v.name, v.causality, v.type, unit))
    return out


def ports_from_fmu(path: str | Path) -> list[Port]:
    """Inputs and outputs read from the modelDescription.xml inside an FMU."""
    from fmpy import read_model_description

    return ports_from_model_description(read_model_description(str(path)))


@dataclass(frozen=True)
class Wiring:
    """The connections of the system: (source component, variable, target component)."""

    connections: list[tuple[str, str, str]]
    plant_connectors: list[Port]
    ctrl_connectors: list[Port]
    system_inputs: list[Port]


def wire(plant: list[Port], ctrl: list[Port]) -> Wiring:
    """Same-name wiring of interface.md, checked for type and unit; raises SspError."""
    p_in = {p.name: p for p in plant if p.causality == "input"}
    p_out = {p.name: p for p in plant if p.causality == "output"}
    conns: list[tuple[str, str, str]] = []
    plant_conn: dict[str, Port] = {}
    for c in ctrl:
        if c.name.startswith("drv_"):
            continue
        if c.causality == "output":
            other = p_in.get(c.name)
            if other is None:
                if c.name.startswith(("ctl_", "est_")):
                    continue  # controller diagnostics go to the logger only
                raise SspError(f"controller output {c.name!r} has no plant input of that name")
            src = CTRL
        else:
            other = p_out.get(c.name)
            if other is None:
                raise SspError(f"controller input {c.name!r} has no plant output of that name")
            src = PLANT
        if other.type != c.type:
            raise SspError(f"{c.name!r}: type {c.type} in the controller, {other.type} in "
                           f"the plant")
        if other.unit != c.unit:
            raise SspError(f"{c.name!r}: unit {c.unit!r} in the controller, {other.unit!r} "
                           f"in the plant")
        conns.append((src, c.name, PLANT if src == CTRL else CTRL))
        plant_conn[c.name] = other
    missing_drv = [n for n in DRIVER_INPUTS
                   if not any(c.name == n and c.causality == "input" for c in ctrl)]
    if missing_drv:
        raise SspError(f"controller lacks the driver input(s) {missing_drv}")
    for n in MASTER_PLANT_INPUTS:
        if n not in p_in:
            raise SspError(f"plant lacks the input {n!r}")
        plant_conn[n] = p_in[n]
    ctrl_conn = [c for c in ctrl if c.causality in ("input", "output")]
    system = [Port(c.name, "input", c.type, c.unit) for c in ctrl if c.name in DRIVER_INPUTS]
    system += [Port(n, "input", p_in[n].type, p_in[n].unit) for n in MASTER_PLANT_INPUTS]
    return Wiring(conns, sorted(plant_conn.values(), key=lambda p: p.name), ctrl_conn, system)


def _connector(p: Port, indent: str) -> str:
    return (f'{indent}<ssd:Connector name={quoteattr(p.name)} kind="{p.causality}">'
            f"<ssc:{p.type}/></ssd:Connector>")


def build_ssd(plant: list[Port], ctrl: list[Port], stop_time: float = 10.0,
              wire_system_inputs: bool = False,
              plant_source: str = "resources/DctPlant.fmu",
              ctrl_source: str = "resources/DctController.fmu") -> str:
    """The text of SystemStructure.ssd for the two port lists (see the module doc)."""
    w = wire(plant, ctrl)
    i4, i6, i8 = " " * 4, " " * 6, " " * 10
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription version="1.0" name="DctDrive" {SSD_NS}>',
             '  <ssd:System name="Root" description="DctController and DctPlant wired by '
             'equal names (interface.md); drv_* and veh_brake_torque_cmd, veh_grade are set '
             'by the master">',
             f"{i4}<ssd:Connectors>"]
    lines += [_connector(p, i6) for p in w.system_inputs]
    lines += [f"{i4}</ssd:Connectors>", f"{i4}<ssd:Elements>"]
    for name, source, ports in ((PLANT, plant_source, w.plant_connectors),
                                (CTRL, ctrl_source, w.ctrl_connectors)):
        lines.append(f'{i6}<ssd:Component name="{name}" '
                     f'type="application/x-fmu-sharedlibrary" source={quoteattr(source)}>')
        lines.append(f"{i6}  <ssd:Connectors>")
        lines += [_connector(p, i8) for p in ports]
        lines += [f"{i6}  </ssd:Connectors>", f"{i6}</ssd:Component>"]
    lines += [f"{i4}</ssd:Elements>", f"{i4}<ssd:Connections>"]
    for src, var, dst in w.connections:
        lines.append(f'{i6}<ssd:Connection startElement="{src}" startConnector="{var}" '
                     f'endElement="{dst}" endConnector="{var}"/>')
    if wire_system_inputs:
        for p in w.system_inputs:
            dst = CTRL if p.name in DRIVER_INPUTS else PLANT
            lines.append(f'{i6}<ssd:Connection startConnector="{p.name}" endElement="{dst}" '
                         f'endConnector="{p.name}"/>')
    lines += [f"{i4}</ssd:Connections>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop_time:g}"/>',
              "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


def write_ssp(out: str | Path = SSP_PATH, plant_fmu: str | Path = PLANT_FMU,
              ctrl_fmu: str | Path = CONTROLLER_FMU, stop_time: float = 10.0,
              wire_system_inputs: bool = False) -> Path:
    """Writes the SSP zip (SystemStructure.ssd + resources/<both FMUs>); returns its path.
    Raises FileNotFoundError naming a missing FMU, SspError for a wiring problem."""
    plant_fmu, ctrl_fmu, out = Path(plant_fmu), Path(ctrl_fmu), Path(out)
    for f in (plant_fmu, ctrl_fmu):
        if not f.is_file():
            raise FileNotFoundError(f"{f} does not exist (pack the FMUs first: ./fmu-pack)")
    ssd = build_ssd(ports_from_fmu(plant_fmu), ports_from_fmu(ctrl_fmu), stop_time,
                    wire_system_inputs)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(plant_fmu, "resources/DctPlant.fmu")
        z.write(ctrl_fmu, "resources/DctController.fmu")
    os.replace(tmp, out)
    return out


# ---- libcosim and ecospy runs ------------------------------------------------------------
def _run_worker(engine: str, ssp, stop_time, step, scenario, record, parameters, timeout):
    with tempfile.TemporaryDirectory(prefix=f"ssp-{engine}-") as d:
        d = Path(d)
        spec = {"ssp": str(Path(ssp).resolve()), "stop": stop_time, "step": step,
                "scenario": str(Path(scenario).resolve()) if scenario else None,
                "record": list(record), "parameters": parameters or {}}
        (d / "spec.json").write_text(json.dumps(spec))
        env = dict(os.environ)
        env["PYTHONPATH"] = str(Path(__file__).resolve().parent) + os.pathsep + env.get(
            "PYTHONPATH", "")
        p = subprocess.run([sys.executable, str(Path(__file__).resolve()), f"{engine}-worker",
                            str(d)], capture_output=True, text=True, timeout=timeout, env=env)
        log = p.stdout + p.stderr
        if p.returncode != 0:
            raise RuntimeError(f"{engine} SSP run failed ({p.returncode}):\n{log[-6000:]}")
        data = np.load(d / "result.npz")
        return {k: data[k] for k in ["time", *record]}, log


def run_ssp_libcosim(ssp: str | Path = SSP_PATH, stop_time: float = 10.0, step: float = 1e-3,
                     scenario: str | Path | None = None, record: tuple[str, ...] = (),
                     parameters: dict[str, float] | None = None,
                     timeout: float = 900.0) -> tuple[dict[str, np.ndarray], str]:
    """Runs an SSP in libcosim at a fixed ``step`` [s] until ``stop_time``.

    ``scenario``: a scenario CSV (tools/scenario_file.py); at every step its values are set on
    ``ctrl.drv_pedal``/``drv_brake``/``drv_selector`` and on ``plant.veh_grade`` and
    ``plant.veh_brake_torque_cmd`` (= ``brake_torque(drv_brake)``), skipping a component the
    system does not hold. ``record``: ``"component.variable"`` or a bare name (looked up in
    ``plant`` first, then ``ctrl``); the result keys are the names as given, plus ``time``.
    ``parameters``: ``{"component.variable": value}`` initial values.
    Returns (log dict, libcosim's log text); raises RuntimeError if the run fails."""
    return _run_worker("libcosim", ssp, stop_time, step, scenario, record, parameters, timeout)


def run_ssp_ecospy(ssp: str | Path = SSP_PATH, stop_time: float = 10.0, step: float = 1e-3,
                   scenario: str | Path | None = None, record: tuple[str, ...] = (),
                   parameters: dict[str, float] | None = None,
                   timeout: float = 900.0) -> tuple[dict[str, np.ndarray], str]:
    """The same run as ``run_ssp_libcosim`` in ecospy (Ecos, ``EcosSimulation(step_size,
    ssp_path)``; its engine needs Debian's libtbb12): parameters are set before ``init``, the
    scenario's values before every step, the recorded values read after it. Ecos accumulates
    its time in a double (t_k = t_{k-1} + h), libcosim counts integer nanoseconds."""
    return _run_worker("ecospy", ssp, stop_time, step, scenario, record, parameters, timeout)


def _scenario_targets(has):
    """(scenario column, (component, variable)) pairs a scenario drives, for a system whose
    variables satisfy ``has((component, variable))``."""
    targets = [(col, (comp, col)) for col, comp in (
        ("drv_pedal", CTRL), ("drv_brake", CTRL), ("drv_selector", CTRL), ("veh_grade", PLANT))
        if has((comp, col))]
    if has((PLANT, "veh_brake_torque_cmd")):
        targets.append(("brake_torque", (PLANT, "veh_brake_torque_cmd")))
    return targets


def _scenario_values(scen, t):
    from scenario_file import brake_torque

    values = scen.at(t)
    values["brake_torque"] = brake_torque(values["drv_brake"])
    return values


def _libcosim_worker(d: Path) -> None:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    from scenario_file import load_scenario

    spec = json.loads((d / "spec.json").read_text())
    log_output_level(CosimLogLevel.INFO)
    step_ns = int(round(spec["step"] * 1e9))
    ex = CosimExecution.from_ssp_file(spec["ssp"], step_size=step_ns)
    names = {}  # component -> index
    variables: dict[tuple[str, str], tuple[int, int, int]] = {}  # -> (index, vr, type)
    for info in ex.slave_infos():
        comp = info.name.decode()
        names[comp] = info.index
        for v in ex.slave_variables(info.index):
            variables[(comp, v.name.decode())] = (info.index, v.reference, v.type)

    def find(key: str) -> tuple[int, int, int]:
        if "." in key:
            comp, var = key.split(".", 1)
            if (comp, var) in variables:
                return variables[(comp, var)]
        for comp in (PLANT, CTRL, *names):
            if (comp, key) in variables:
                return variables[(comp, key)]
        raise KeyError(f"no variable {key!r} in the components {sorted(names)}")

    real, integer, boolean = (CosimVariableType.REAL.value, CosimVariableType.INTEGER.value,
                              CosimVariableType.BOOLEAN.value)
    inits = {real: ex.real_initial_value, integer: ex.integer_initial_value,
             boolean: ex.boolean_initial_value}
    for key, value in spec["parameters"].items():
        idx, vr, ty = find(key)
        assert inits[ty](idx, vr, value), f"initial value {key}"
    obs = CosimObserver.create_last_value()
    assert ex.add_observer(obs)
    man = CosimManipulator.create_override()
    assert ex.add_manipulator(man)
    setters = {real: man.slave_real_values, integer: man.slave_integer_values,
               boolean: man.slave_boolean_values}
    getters = {real: obs.last_real_values, integer: obs.last_integer_values,
               boolean: obs.last_boolean_values}
    scen = load_scenario(spec["scenario"]) if spec["scenario"] else None
    targets = [] if scen is None else [  # (scenario column or "brake torque", variable)
        (col, variables[key]) for col, key in _scenario_targets(variables.__contains__)]
    rec = [(k, find(k)) for k in spec["record"]]
    n = int(round(spec["stop"] / spec["step"]))
    out = {"time": np.empty(n), **{k: np.empty(n) for k, _ in rec}}
    for k in range(n):
        t = k * step_ns * 1e-9
        if scen is not None:
            values = _scenario_values(scen, t)
            for col, (idx, vr, ty) in targets:
                x = values[col]
                x = int(x) if ty == integer else (bool(x) if ty == boolean else float(x))
                assert setters[ty](idx, [vr], [x]), f"set {col}"
        assert ex.step(), f"libcosim step {k} failed"
        out["time"][k] = ex.status().current_time * 1e-9
        for key, (idx, vr, ty) in rec:
            out[key][k] = getters[ty](idx, [vr])[0]
    np.savez(d / "result.npz", **out)
    del man, obs, ex


def _ssp_variable_types(ssp: Path) -> dict[tuple[str, str], str]:
    """(component, variable) -> FMI type of every variable of every component of an SSP."""
    from fmpy import read_model_description
    from lxml import etree

    types = {}
    with zipfile.ZipFile(ssp) as z, tempfile.TemporaryDirectory() as d:
        z.extractall(d)
        root = etree.parse(str(Path(d) / "SystemStructure.ssd")).getroot()
        ns = "http://ssp-standard.org/SSP1/SystemStructureDescription"
        for comp in root.iter(f"{{{ns}}}Component"):
            md = read_model_description(str(Path(d) / comp.get("source")))
            for v in md.modelVariables:
                types[(comp.get("name"), v.name)] = v.type
    return types


def _ecospy_worker(d: Path) -> None:
    from ecospy.EcosSimulation import EcosSimulation

    from scenario_file import load_scenario

    spec = json.loads((d / "spec.json").read_text())
    types = _ssp_variable_types(Path(spec["ssp"]))

    def key(name: str) -> tuple[str, str]:
        if "." in name and tuple(name.split(".", 1)) in types:
            return tuple(name.split(".", 1))
        for comp in (PLANT, CTRL):
            if (comp, name) in types:
                return comp, name
        raise KeyError(f"no variable {name!r} in the SSP")

    sim = EcosSimulation(step_size=spec["step"], ssp_path=spec["ssp"])
    setters = {"Real": lambda i, x: sim.set_real(i, float(x)),
               "Integer": lambda i, x: sim.set_integer(i, int(x)),
               "Boolean": lambda i, x: sim.set_bool(i, bool(x))}
    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}

    def ident(k: tuple[str, str]) -> str:
        return f"{k[0]}::{k[1]}"

    for name, value in spec["parameters"].items():
        k = key(name)
        setters[types[k]](ident(k), value)
    scen = load_scenario(spec["scenario"]) if spec["scenario"] else None
    targets = [] if scen is None else [
        (col, ident(k), setters[types[k]]) for col, k in _scenario_targets(types.__contains__)]
    rec = [(name, ident(key(name)), getters[types[key(name)]]) for name in spec["record"]]
    sim.init()
    n = int(round(spec["stop"] / spec["step"]))
    out = {"time": np.empty(n), **{name: np.empty(n) for name, _, _ in rec}}
    for k in range(n):
        if scen is not None:
            values = _scenario_values(scen, k * spec["step"])
            for col, ident_, set_ in targets:
                set_(ident_, values[col])
        out["time"][k] = sim.step()
        for name, ident_, get in rec:
            out[name][k] = get(ident_)
    np.savez(d / "result.npz", **out)
    sim.terminate()
    sim.free()


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] in ("libcosim-worker", "ecospy-worker"):
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        worker = _libcosim_worker if sys.argv[1] == "libcosim-worker" else _ecospy_worker
        worker(Path(sys.argv[2]))
    elif len(sys.argv) == 1 or sys.argv[1:] == ["write"]:
        print(write_ssp())
    else:
        sys.exit("usage: tools/ssp.py [write]   (writes dist/DctDrive.ssp from dist/*.fmu)")
