"""A small, strict reader of an FMI 2.0 modelDescription.xml (lxml), independent of fmpy.

The tests use it to know every variable with its *effective* attributes (defaults of the FMI 2.0
standard applied: variability continuous, initial per the causality/variability table), and to
derive which variables are settable in which state (SM-01 notes (c)-(e)).
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")

# FMI 2.0 section 2.2.7: default of `initial` when the attribute is absent.
_DEFAULT_INITIAL = {
    ("parameter", "fixed"): "exact", ("parameter", "tunable"): "exact",
    ("calculatedParameter", "fixed"): "calculated", ("calculatedParameter", "tunable"): "calculated",
    ("output", "constant"): "exact", ("output", "discrete"): "calculated",
    ("output", "continuous"): "calculated",
    ("local", "constant"): "exact", ("local", "fixed"): "calculated",
    ("local", "tunable"): "calculated", ("local", "discrete"): "calculated",
    ("local", "continuous"): "calculated",
}


@dataclass
class Var:
    index: int              # 1-based position in <ModelVariables>
    name: str
    vr: int
    type: str               # Real | Integer | Boolean | String | Enumeration
    causality: str
    variability: str
    initial: str | None     # effective initial (None for inputs and independent)
    initial_attr: str | None  # as written in the XML
    start: object | None    # typed start value (float/int/bool/str) or None
    start_text: str | None
    min: float | None
    max: float | None
    nominal: float | None
    unit: str | None
    display_unit: str | None
    declared_type: str | None
    description: str | None
    attrib: dict = field(default_factory=dict)
    type_attrib: dict = field(default_factory=dict)

    # settability per state, SM-01 notes (c) (d) (e)
    def settable_in(self, state: str) -> bool:
        if self.causality == "independent" or self.variability == "constant":
            return False
        if state == "Instantiated":
            return self.causality == "input" or self.initial in ("exact", "approx")
        if state == "InitializationMode":
            return self.causality == "input" or self.initial == "exact"
        if state == "StepComplete":
            return self.causality == "input" or (
                self.causality == "parameter" and self.variability == "tunable")
        return False


def _typed(type_name: str, text: str | None):
    if text is None:
        return None
    if type_name == "Real":
        return float(text)
    if type_name in ("Integer", "Enumeration"):
        return int(text)
    if type_name == "Boolean":
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise ValueError(f"bad Boolean literal {text!r}")
    return text


def _f(x):
    return float(x) if x is not None else None


class ModelDescription:
    def __init__(self, xml_bytes: bytes):
        self.xml_bytes = xml_bytes
        self.root = etree.fromstring(xml_bytes)
        r = self.root
        assert r.tag == "fmiModelDescription", r.tag
        self.guid = r.get("guid")
        self.model_name = r.get("modelName")
        cs = r.find("CoSimulation")
        self.cs = cs
        self.model_identifier = cs.get("modelIdentifier") if cs is not None else None
        de = r.find("DefaultExperiment")
        self.default_experiment = dict(de.attrib) if de is not None else {}
        self.log_categories = [c.get("name") for c in r.findall("LogCategories/Category")]
        self.simple_types = {t.get("name"): t for t in r.findall("TypeDefinitions/SimpleType")}
        self.units = {u.get("name"): u for u in r.findall("UnitDefinitions/Unit")}
        self.variables: list[Var] = []
        for i, sv in enumerate(r.findall("ModelVariables/ScalarVariable"), start=1):
            elems = [c for c in sv if isinstance(c.tag, str) and c.tag in TYPES]
            assert len(elems) == 1, f"variable {sv.get('name')} has {len(elems)} type elements"
            te = elems[0]
            t = te.tag
            causality = sv.get("causality", "local")
            variability = sv.get("variability", "continuous")
            initial_attr = sv.get("initial")
            initial = initial_attr or _DEFAULT_INITIAL.get((causality, variability))
            unit = te.get("unit")
            dt = te.get("declaredType")
            if unit is None and dt is not None and dt in self.simple_types:
                st = self.simple_types[dt]
                se = [c for c in st if isinstance(c.tag, str)]
                if se:
                    unit = se[0].get("unit")
            self.variables.append(Var(
                index=i, name=sv.get("name"), vr=int(sv.get("valueReference")), type=t,
                causality=causality, variability=variability, initial=initial,
                initial_attr=initial_attr, start=_typed(t, te.get("start")),
                start_text=te.get("start"), min=_f(te.get("min")), max=_f(te.get("max")),
                nominal=_f(te.get("nominal")), unit=unit, display_unit=te.get("displayUnit"),
                declared_type=dt, description=sv.get("description"), attrib=dict(sv.attrib),
                type_attrib=dict(te.attrib)))
        self.by_name = {v.name: v for v in self.variables}
        self.outputs_structure = [
            dict(u.attrib) for u in r.findall("ModelStructure/Outputs/Unknown")]
        self.initial_unknowns_structure = [
            dict(u.attrib) for u in r.findall("ModelStructure/InitialUnknowns/Unknown")]

    @classmethod
    def from_fmu(cls, fmu: Path | str):
        with zipfile.ZipFile(fmu) as z:
            return cls(z.read("modelDescription.xml"))

    # ---- selections ---------------------------------------------------------------------
    def select(self, type=None, causality=None, variability=None, initial=None):
        out = []
        for v in self.variables:
            if type is not None and v.type not in _tuple(type):
                continue
            if causality is not None and v.causality not in _tuple(causality):
                continue
            if variability is not None and v.variability not in _tuple(variability):
                continue
            if initial is not None and v.initial not in _tuple(initial):
                continue
            out.append(v)
        return out

    def pick(self, type, causality, variability=None, prefer=(), ranged=False):
        """One representative variable; `prefer` names are tried first. None if no match."""
        cands = self.select(type=type, causality=causality, variability=variability)
        if ranged:
            cands = [v for v in cands if v.min is not None and v.max is not None
                     and v.min < v.max]
        for name in prefer:
            for v in cands:
                if v.name == name:
                    return v
        return cands[0] if cands else None

    @property
    def time(self) -> Var:
        return self.variables[0]

    @property
    def outputs(self):
        return self.select(causality="output")

    @property
    def inputs(self):
        return self.select(causality="input")

    def unused_vr(self) -> int:
        vrs = {v.vr for v in self.variables}
        x = 4_000_000_000
        while x in vrs:
            x += 1
        return x


def _tuple(x):
    return (x,) if isinstance(x, str) else tuple(x)


def in_range_value(v: Var):
    """A valid value for `v` different from its start where possible (for Set tests)."""
    if v.type == "Real":
        s = v.start if v.start is not None else 0.0
        lo = v.min if v.min is not None else -math.inf
        hi = v.max if v.max is not None else math.inf
        for cand in (s + 0.1 * (hi - s) if math.isfinite(hi) else s + 1.0,
                     s - 0.1 * (s - lo) if math.isfinite(lo) else s - 1.0, s):
            if lo <= cand <= hi and cand != s:
                return cand
        return s
    if v.type == "Integer":
        s = v.start if v.start is not None else 0
        lo = int(v.min) if v.min is not None else -(2**31)
        hi = int(v.max) if v.max is not None else 2**31 - 1
        for cand in (s + 1, s - 1, s):
            if lo <= cand <= hi:
                return cand
        return s
    if v.type == "Boolean":
        return not bool(v.start)
    return "x"
