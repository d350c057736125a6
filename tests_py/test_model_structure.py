"""<ModelStructure> as importers read it (MD-12, MD-13, CPL-02): no algebraic loop through the
equal-name wiring, at initialization or at a step, and initialization dependencies that are
measured, not assumed.

FMI 2.0 reads an `<Unknown>` without a `dependencies` attribute as "depends on all knowns",
inputs included. With the outputs of both FMUs listed that way in `<InitialUnknowns>`,
OMSimulator 3.0 saw an algebraic loop of size 24 between plant and controller and failed in
`initialize`. The graphs below are built the way the standard defines them, from the packed
model descriptions; `test_absent_dependencies_would_be_a_loop` shows the same builder finds
that loop when the attribute is removed (so the acyclicity tests can fail).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import initdeps
from mdinfo import ModelDescription
from support import DIST

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import ssp  # noqa: E402

SECTIONS = {"init": "initial_unknowns_structure", "step": "outputs_structure"}


@pytest.fixture(scope="module")
def pair():
    plant = ModelDescription.from_fmu(DIST / "DctPlant.fmu")
    ctrl = ModelDescription.from_fmu(DIST / "DctController.fmu")
    wiring = ssp.wire(ssp.ports_from_fmu(DIST / "DctPlant.fmu"),
                      ssp.ports_from_fmu(DIST / "DctController.fmu"))
    return {ssp.PLANT: plant, ssp.CTRL: ctrl}, wiring.connections


def dependency_graph(mds: dict[str, ModelDescription], connections, section: str,
                     strip: bool = False) -> dict[tuple, set[tuple]]:
    """Edges known -> unknown over (component, variable) nodes: inside each FMU from every
    input an `<Unknown>` of `section` depends on (the attribute absent, or `strip`: every
    input, FMI 2.0's "all knowns"), and along each connection output -> input."""
    g: dict[tuple, set[tuple]] = {}
    for comp, md in mds.items():
        by_index = {v.index: v for v in md.variables}
        inputs = [v for v in md.variables if v.causality == "input"]
        for u in getattr(md, SECTIONS[section]):
            unknown = by_index[int(u["index"])]
            if strip or "dependencies" not in u:
                deps = inputs
            else:
                deps = [by_index[int(k)] for k in u["dependencies"].split()]
            for d in deps:
                if d.causality == "input":
                    g.setdefault((comp, d.name), set()).add((comp, unknown.name))
    for src, name, dst in connections:
        g.setdefault((src, name), set()).add((dst, name))
    return g


def find_cycle(g: dict[tuple, set[tuple]]) -> list[tuple] | None:
    """One cycle of `g` as a node list, or None (iterative depth-first search)."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour: dict[tuple, int] = {}
    for root in g:
        if colour.get(root, WHITE) != WHITE:
            continue
        path = [root]
        stack = [iter(sorted(g.get(root, ())))]
        colour[root] = GREY
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                colour[path.pop()] = BLACK
                stack.pop()
                continue
            c = colour.get(nxt, WHITE)
            if c == GREY:
                return path[path.index(nxt):] + [nxt]
            if c == WHITE:
                colour[nxt] = GREY
                path.append(nxt)
                stack.append(iter(sorted(g.get(nxt, ()))))
    return None


def test_find_cycle_on_known_graphs():
    """The cycle finder itself: a chain has none, a triangle and a self-loop are found."""
    assert find_cycle({"a": {"b"}, "b": {"c"}}) is None
    cyc = find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "x": {"a"}})
    assert cyc is not None and cyc[0] == cyc[-1] and set(cyc) == {"a", "b", "c"}
    assert find_cycle({"s": {"s"}}) == ["s", "s"]


@pytest.mark.parametrize("section", ["init", "step"])
def test_equal_name_wiring_has_no_algebraic_loop(pair, section):
    """MD-12 / MD-13 / CPL-02: the initialization graph (InitialUnknowns) and the step graph
    (Outputs) of plant + controller wired by equal names are acyclic, so an importer can
    initialize and step the pair in one pass (OMSimulator, SSP masters)."""
    mds, conns = pair
    assert len(conns) >= 20, f"the wiring has only {len(conns)} connections"
    g = dependency_graph(mds, conns, section)
    cyc = find_cycle(g)
    assert cyc is None, f"algebraic loop in the {section} graph: {' -> '.join(map(str, cyc))}"


def test_absent_dependencies_would_be_a_loop(pair):
    """The defect of the issue, reproduced: with `dependencies` absent (= all knowns) the
    initialization graph of the same wiring has a loop through the controller and the plant."""
    mds, conns = pair
    cyc = find_cycle(dependency_graph(mds, conns, "init", strip=True))
    assert cyc is not None
    assert {c for c, _ in cyc} == {ssp.PLANT, ssp.CTRL}, cyc


def test_initial_unknown_dependencies_are_the_table(dut_md):
    """MD-13: every InitialUnknown carries `dependencies`: every non-constant initial-exact
    variable (the parameters) plus the inputs of modelDescription/<Model>.initdeps, nothing
    else; single spaces (fmpy splits on ' ')."""
    md = dut_md
    table = initdeps.read(initdeps.path_for(md.model_identifier))
    params = {v.index for v in md.variables
              if v.initial == "exact" and v.variability != "constant"
              and v.causality != "independent"}
    by_index = {v.index: v for v in md.variables}
    by_name = md.by_name
    assert md.initial_unknowns_structure
    for u in md.initial_unknowns_structure:
        name = by_index[int(u["index"])].name
        assert "dependencies" in u, f"{name}: no dependencies attribute (= all knowns)"
        text = u["dependencies"]
        assert "  " not in text and text == text.strip(), f"{name}: {text!r}"
        got = [int(k) for k in text.split()]
        assert got == sorted(set(got)), f"{name}: dependencies not ascending and unique"
        want = params | {by_name[i].index for i in table.get(name, ())}
        assert set(got) == want, (
            f"{name}: extra {sorted(by_index[k].name for k in set(got) - want)}, "
            f"missing {sorted(by_index[k].name for k in want - set(got))}")


@pytest.mark.slow
def test_initdeps_table_is_measured(dut):
    """MD-13 exact: the inputs each output depends on at ExitInitializationMode, measured
    over the configurations of initdeps.CONFIGS (every input perturbed on its own), equal the
    committed table: no dependency missing (a loop an importer would not see) and none stale
    (a loop it would see that is not there). Regenerate with tests_py/initdeps.py."""
    md = dut.md
    measured = initdeps.measure(dut)
    table = initdeps.read(initdeps.path_for(md.model_identifier))
    missing = {o: sorted(i - table.get(o, set())) for o, i in measured.items()
               if i - table.get(o, set())}
    stale = {o: sorted(i - measured.get(o, set())) for o, i in table.items()
             if i - measured.get(o, set())}
    hint = "run ./fmu-pack && .venv/bin/python tests_py/initdeps.py and review the diff"
    assert not missing, f"undeclared initialization dependencies {missing}; {hint}"
    assert not stale, f"declared but not measured {stale}; {hint}"
    assert measured, "no output depends on any input at initialization? the probe is broken"
