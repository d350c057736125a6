"""modelDescription.xml: schema, structure, units, golden variable table, XML == binary.

Conformance items: MD-01..MD-14 (MD-15, the FMIL log check, is in test_importers.py), CPL-02
(dependencies="" design target), CPL-04 (distinct GUIDs / identifiers).
Tests taking `fmu_path` run for every FMU in dist/; the rest are about the dut.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from lxml import etree

import fmpy
from fmi2capi import ERROR, OK, Instance, status_lines
from mdinfo import ModelDescription
from smmodel import SC, build
from update_golden import golden_path, read_golden

NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
GUID_RE = re.compile(r"^\{[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-"
                     r"[0-9a-fA-F]{12}\}$")
XSD = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"

CS_FLAGS = {  # MD-04, exact attribute set of <CoSimulation> besides modelIdentifier
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
REQUIRED_LOG_CATEGORIES = {"logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError",
                           "logStatusFatal", "logAll", "logFmiCalls"}


@pytest.fixture
def md(fmu_file) -> ModelDescription:
    return ModelDescription.from_fmu(fmu_file)


# ---- MD-01 --------------------------------------------------------------------------------
def test_fmpy_validate_cli(fmu_file):
    """MD-01 (+ MD-05/06/10/12/13 semantic checks of fmpy): `fmpy validate` -> exit 0,
    "No problems found"."""
    p = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(fmu_file)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "No problems found" in p.stdout, p.stdout + p.stderr


def test_fmpy_validate_api(fmu_file):
    """MD-01: fmpy.validation.validate_fmu returns no problems."""
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu_file)) == []


def test_xsd_validation(md):
    """MD-01: the XML validates against the FMI 2.0 XSD bundled with fmpy (lxml)."""
    schema = etree.XMLSchema(etree.parse(str(XSD)))
    doc = etree.fromstring(md.xml_bytes)
    ok = schema.validate(doc)
    assert ok, "\n".join(str(e) for e in schema.error_log)


def test_utf8_with_declaration(md):
    """MD-01: UTF-8 with an XML declaration."""
    head = md.xml_bytes[:100]
    assert re.match(rb'<\?xml version="1\.0" encoding="(UTF|utf)-8"\?>', head), head
    md.xml_bytes.decode("utf-8")


# ---- MD-02 / MD-03 ------------------------------------------------------------------------
def test_root_attributes(md):
    """MD-02: fmiVersion, modelName, guid, flat naming; SHOULD attributes present."""
    r = md.root.attrib
    assert r.get("fmiVersion") == "2.0"
    assert r.get("modelName")
    assert r.get("variableNamingConvention") == "flat"
    for a in ("description", "author", "version", "copyright", "license", "generationTool",
              "generationDateAndTime"):
        assert r.get(a), f"SHOULD attribute {a} missing"
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", r["generationDateAndTime"])


def test_variable_names_flat(md):
    """MD-02: every name matches [A-Za-z][A-Za-z0-9_]* (no dots, brackets, spaces)."""
    bad = [v.name for v in md.variables if not NAME_RE.match(v.name)]
    assert not bad, bad


def test_guid_form(md):
    """MD-03: {8-4-4-4-12} form; SHOULD: a name-based (v3/v5) UUID."""
    assert GUID_RE.match(md.guid), md.guid
    assert uuid.UUID(md.guid.strip("{}")).version in (3, 5), \
        f"{md.guid} is not a name-based UUID (MD-03 SHOULD)"


def test_guids_and_identifiers_distinct(all_fmus):
    """MD-03 / CPL-04: GUIDs and modelIdentifiers differ between the FMUs in dist/."""
    mds = [ModelDescription.from_fmu(p) for p in all_fmus]
    assert len({m.guid for m in mds}) == len(mds)
    assert len({m.model_identifier for m in mds}) == len(mds)
    for p, m in zip(all_fmus, mds):
        assert p.stem == m.model_identifier, "file name must be <modelIdentifier>.fmu (PKG-01)"


# ---- MD-04 --------------------------------------------------------------------------------
def test_cosimulation_flags_exact(md, fmu_file):
    """MD-04: exactly one <CoSimulation>, no <ModelExchange>, exact flag set, no SourceFiles."""
    assert md.root.find("ModelExchange") is None
    assert len(md.root.findall("CoSimulation")) == 1
    attrs = dict(md.cs.attrib)
    mid = attrs.pop("modelIdentifier")
    assert mid == fmu_file.stem
    assert attrs == CS_FLAGS
    assert md.cs.find("SourceFiles") is None
    fm = fmpy.read_model_description(str(fmu_file))
    assert fm.modelExchange is None
    cs = fm.coSimulation
    assert cs.canHandleVariableCommunicationStepSize is True
    assert cs.canGetAndSetFMUstate is True and cs.canSerializeFMUstate is True
    assert cs.canInterpolateInputs is False and cs.providesDirectionalDerivative is False
    assert cs.canBeInstantiatedOnlyOncePerProcess is False


# ---- MD-05 / MD-06 ------------------------------------------------------------------------
def _unit_used(md):
    used = {v.type_attrib.get("unit") for v in md.variables} | {
        (st[0].get("unit") if len(st) else None) for st in md.simple_types.values()}
    return {u for u in used if u}


def test_units_defined_with_base_units(md):
    """MD-05: every referenced unit is defined with a BaseUnit; no empty/dimensionless units;
    every displayUnit names a DisplayUnit of the variable's unit."""
    missing = _unit_used(md) - set(md.units)
    assert not missing, f"undefined units: {missing}"
    exps = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
    for name, u in md.units.items():
        bu = u.find("BaseUnit")
        assert bu is not None, f"unit {name} has no BaseUnit"
        assert any(int(bu.get(e, "0")) != 0 for e in exps), \
            f"unit {name} is dimensionless: dimensionless quantities carry no unit (MD-05)"
    for v in md.variables:
        if v.display_unit:
            u = md.units[v.unit]
            names = {d.get("name") for d in u.findall("DisplayUnit")}
            assert v.display_unit in names, f"{v.name}: displayUnit {v.display_unit} not in {names}"


def _display(md, unit, disp):
    u = md.units.get(unit)
    assert u is not None, f"unit {unit} not defined"
    for d in u.findall("DisplayUnit"):
        if d.get("name") == disp:
            return float(d.get("factor", "1")), float(d.get("offset", "0"))
    raise AssertionError(f"unit {unit} has no DisplayUnit {disp}")


def test_display_unit_conversions(dut_md):
    """MD-05: rpm, bar, degC, km/h, deg display units with the exact factors/offsets, checked
    by converting known values (value_display = factor * value + offset)."""
    md = dut_md
    f, o = _display(md, "rad/s", "rpm")
    assert f == 9.549296585513721 and o == 0.0
    assert math.isclose(f * (2 * math.pi * 3000 / 60) + o, 3000.0, rel_tol=1e-15)
    f, o = _display(md, "Pa", "bar")
    assert f == 1e-5 and o == 0 and f * 101325 + o == pytest.approx(1.01325, rel=1e-15)
    f, o = _display(md, "K", "degC")
    assert (f, o) == (1.0, -273.15) and f * 373.15 + o == pytest.approx(100.0, abs=1e-12)
    f, o = _display(md, "m/s", "km/h")
    assert (f, o) == (3.6, 0.0) and f * 27.77777777777778 + o == pytest.approx(100.0)
    f, o = _display(md, "rad", "deg")
    assert math.isclose(f * math.pi + o, 180.0, rel_tol=1e-15)
    base = md.units["rad/s"].find("BaseUnit")
    assert base.get("rad") == "1" and base.get("s") == "-1"
    base = md.units["N.m"].find("BaseUnit") if "N.m" in md.units else None
    assert base is not None and (base.get("kg"), base.get("m"), base.get("s")) == ("1", "2", "-2")


def test_spark_advance_in_degrees(dut_md):
    """MD-05 / CPL-03: eng_spark_adv has unit deg = rad with factor pi/180."""
    v = dut_md.by_name["eng_spark_adv"]
    assert v.unit == "deg"
    bu = dut_md.units["deg"].find("BaseUnit")
    assert bu.get("rad") == "1"
    assert float(bu.get("factor")) == 0.017453292519943295
    assert float(bu.get("offset", "0")) == 0.0


def test_type_definitions(md):
    """MD-06: SimpleTypes carry quantity and unit; every declaredType refers to one; type
    names differ from variable names."""
    for name, st in md.simple_types.items():
        te = [c for c in st if isinstance(c.tag, str)][0]
        if te.tag == "Real":
            assert te.get("quantity") and te.get("unit"), f"SimpleType {name} lacks quantity/unit"
        assert name not in md.by_name, f"type name {name} equals a variable name"
    for v in md.variables:
        if v.declared_type:
            assert v.declared_type in md.simple_types, f"{v.name}: unknown type {v.declared_type}"


# ---- MD-07 / MD-08 ------------------------------------------------------------------------
def test_log_categories(md):
    """MD-07: all required categories, each with a description, unique names."""
    cats = md.root.findall("LogCategories/Category")
    names = [c.get("name") for c in cats]
    assert len(names) == len(set(names))
    assert REQUIRED_LOG_CATEGORIES <= set(names), REQUIRED_LOG_CATEGORIES - set(names)
    for c in cats:
        assert c.get("description"), f"category {c.get('name')} without description"


def test_default_experiment(md):
    """MD-08: DefaultExperiment with startTime, stopTime, stepSize (finite, ordered)."""
    de = md.default_experiment
    t0, t1, h = float(de["startTime"]), float(de["stopTime"]), float(de["stepSize"])
    assert math.isfinite(t0) and t1 > t0 and 0 < h <= t1 - t0


# ---- MD-09 .. MD-13 -----------------------------------------------------------------------
def test_first_variable_is_time(md):
    """MD-09: the first variable is `time`: Real, independent, continuous, no start/initial."""
    v = md.variables[0]
    assert (v.name, v.type, v.causality, v.variability) == ("time", "Real", "independent",
                                                            "continuous")
    assert v.start_text is None and v.initial_attr is None


def test_value_references_unique(md):
    """MD-09: unique value references (no aliases)."""
    vrs = [v.vr for v in md.variables]
    dup = {x for x in vrs if vrs.count(x) > 1}
    assert not dup, f"duplicate value references {dup}"
    assert len({v.name for v in md.variables}) == len(md.variables)


def test_golden_variable_table(md):
    """MD-09: name/vr/type/causality/variability match the checked-in golden table
    (tests_py/golden/<Model>_variables.csv): no renumbering, renaming, retyping or removal.
    Pure additions are allowed (they are listed, not failed)."""
    path = golden_path(md.model_identifier)
    assert path.is_file(), (f"{path.name} missing: create it with "
                            f".venv/bin/python tests_py/update_golden.py and commit it")
    golden = read_golden(path)
    now = {v.name: (v.name, v.vr, v.type, v.causality, v.variability) for v in md.variables}
    now_by_vr = {v.vr: v.name for v in md.variables}
    problems = []
    for row in golden:
        name, vr = row[0], row[1]
        if name not in now:
            other = now_by_vr.get(vr)
            problems.append(f"{name} (vr {vr}) removed" + (f"; vr {vr} is now {other}" if other else ""))
        elif now[name] != row:
            problems.append(f"{name}: golden {row[1:]} != now {now[name][1:]}")
    gold_vrs = {r[1] for r in golden}
    gold_names = {r[0] for r in golden}
    for name, row in now.items():
        if name not in gold_names and row[1] in gold_vrs:
            problems.append(f"new variable {name} reuses golden vr {row[1]}")
    order_now = [v.name for v in md.variables if v.name in gold_names]
    order_gold = [r[0] for r in golden if r[0] in now]
    if order_now != order_gold:
        problems.append("the order of the golden variables in <ModelVariables> changed")
    assert not problems, ("variable table changed against the golden file (MD-09); if this is "
                          "deliberate run tests_py/update_golden.py:\n  " + "\n  ".join(problems))


_LEGAL = {  # MD-10 (FMI 2.0 table of causality/variability/initial)
    ("parameter", "fixed"): {"exact"}, ("parameter", "tunable"): {"exact"},
    ("calculatedParameter", "fixed"): {"calculated", "approx"},
    ("calculatedParameter", "tunable"): {"calculated", "approx"},
    ("input", "discrete"): {None}, ("input", "continuous"): {None},
    ("output", "constant"): {"exact"}, ("output", "discrete"): {"calculated", "exact", "approx"},
    ("output", "continuous"): {"calculated", "exact", "approx"},
    ("local", "constant"): {"exact"}, ("local", "fixed"): {"calculated", "approx"},
    ("local", "tunable"): {"calculated", "approx"},
    ("local", "discrete"): {"calculated", "exact", "approx"},
    ("local", "continuous"): {"calculated", "exact", "approx"},
    ("independent", "continuous"): {None},
}


def test_causality_variability_initial(md):
    """MD-10: legal combinations; Integer/Boolean with explicit variability (only Real may be
    continuous); start present exactly where required; every variable described; start within
    [min, max]."""
    problems = []
    for v in md.variables:
        combo = (v.causality, v.variability)
        if combo not in _LEGAL or v.initial not in _LEGAL[combo]:
            problems.append(f"{v.name}: illegal {combo} initial={v.initial}")
        if v.type != "Real" and "variability" not in v.attrib:
            problems.append(f"{v.name}: {v.type} without explicit variability")
        if v.type != "Real" and v.variability == "continuous":
            problems.append(f"{v.name}: {v.type} cannot be continuous")
        needs_start = v.causality == "input" or v.initial in ("exact", "approx")
        if needs_start and v.start_text is None:
            problems.append(f"{v.name}: start missing")
        if not needs_start and v.start_text is not None:
            problems.append(f"{v.name}: start not allowed (initial {v.initial})")
        if v.causality == "input" and v.initial_attr is not None:
            problems.append(f"{v.name}: input with initial attribute")
        if not v.description:
            problems.append(f"{v.name}: no description")
        if isinstance(v.start, (int, float)) and not isinstance(v.start, bool):
            if v.min is not None and v.start < v.min or v.max is not None and v.start > v.max:
                problems.append(f"{v.name}: start {v.start} outside [{v.min}, {v.max}]")
        if v.min is not None and v.max is not None and v.min > v.max:
            problems.append(f"{v.name}: min > max")
        if v.nominal is not None and not v.nominal > 0:
            problems.append(f"{v.name}: nominal must be > 0")
    assert not problems, "\n".join(problems)


def test_interface_types(md):
    """MD-11: inputs/outputs are Real/Integer/Boolean only; SHOULD: no Enumeration/String."""
    bad = [v.name for v in md.inputs + md.outputs if v.type not in ("Real", "Integer", "Boolean")]
    assert not bad, bad
    anywhere = [v.name for v in md.variables if v.type in ("Enumeration", "String")]
    assert not anywhere, f"Enumeration/String variables (MD-11 SHOULD avoid): {anywhere}"


def test_outputs_structure(md):
    """MD-12: one <Unknown> per output, index = 1-based position, ascending; dependencies refer
    to inputs; dependenciesKind of the same length. CPL-02: dependencies="" for every output."""
    want = [v.index for v in md.outputs]
    got = [int(u["index"]) for u in md.outputs_structure]
    assert got == want, f"Outputs indices {got} != output positions {want}"
    inputs = {v.index for v in md.inputs}
    for u in md.outputs_structure:
        assert "dependencies" in u, f"Unknown {u['index']} without dependencies attribute"
        deps = u["dependencies"].split()
        assert set(map(int, deps)) <= inputs, f"Unknown {u['index']}: dependencies not inputs"
        if "dependenciesKind" in u:
            assert len(u["dependenciesKind"].split()) == len(deps)
        assert deps == [], f"output index {u['index']} has direct feedthrough {deps} (CPL-02)"


def test_initial_unknowns_structure(md):
    """MD-13: exactly the outputs with initial approx/calculated plus all calculatedParameters,
    ascending, unique; no <Derivatives>."""
    want = sorted(v.index for v in md.variables
                  if (v.causality == "output" and v.initial in ("approx", "calculated"))
                  or v.causality == "calculatedParameter")
    got = [int(u["index"]) for u in md.initial_unknowns_structure]
    assert got == want
    assert md.root.find("ModelStructure/Derivatives") is None


# ---- MD-14: XML and binary agree ------------------------------------------------------------
def test_exact_start_values_read_back(dut):
    """MD-14: after EnterInitializationMode with no sets, every initial-exact variable reads
    back its XML start value (bit-exact for Reals)."""
    md = dut.md
    inst = dut.new()
    assert inst.setup(0.0) == OK and inst.enter_init() == OK
    bad = []
    for v in md.variables:
        if v.initial != "exact" or v.start is None:
            continue
        s, x = inst.get(v)
        assert s == OK, (v.name, inst.log)
        want = int(v.start) if v.type == "Boolean" else v.start
        if x != want or (v.type == "Real" and math.copysign(1, x) != math.copysign(1, want)):
            bad.append(f"{v.name}: binary {x!r} != XML start {v.start_text}")
    assert not bad, "\n".join(bad)


def test_inputs_start_values_read_back(dut):
    """MD-14: inputs read back their XML start too (they are settable before init)."""
    inst = dut.new()
    inst.setup(0.0)
    inst.enter_init()
    for v in dut.md.inputs:
        s, x = inst.get(v)
        assert s == OK and x == (int(v.start) if v.type == "Boolean" else v.start), (v.name, x)


def test_every_variable_gettable_with_its_type(dut):
    """MD-14: every XML variable is gettable with its declared type; other value references
    (0 .. max+100, and the debug trigger 99999) are unknown to the binary with every type."""
    md = dut.md
    inst = build(dut, SC)
    getters = {"Real": inst.get_real, "Integer": inst.get_integer, "Boolean": inst.get_boolean}
    for v in md.variables:
        s, _ = getters[v.type]([v.vr])
        assert s == OK, (v.name, v.type, inst.log)
    known = {v.vr: v.type for v in md.variables}
    wrong = []
    probe = set(range(0, max(known) + 101)) | {99999}
    for vr in sorted(probe):
        for ty, g in getters.items():
            s, _ = g([vr])
            expected = OK if known.get(vr) == ty else ERROR
            if s != expected:
                wrong.append(f"vr {vr} as {ty}: {s} (XML: {known.get(vr)})")
    assert not wrong, "binary variable table differs from the XML:\n" + "\n".join(wrong[:40])


def test_guid_in_binary_equals_xml(dut):
    """MD-14 / INST-03: the XML guid is the one the binary accepts; a one-character change is
    refused."""
    good = dut.new("good")
    assert good.c
    g = dut.guid
    i = 1
    flipped = g[:i] + ("0" if g[i] != "0" else "1") + g[i + 1:]
    bad = Instance(dut.lib, flipped, resource_uri=dut.resource_uri)
    assert not bad.c
    assert len(status_lines(bad.log)) == 1
