"""Regenerate tests_py/golden/<Model>_variables.csv from the packed FMUs in dist/.

Only run this for a DELIBERATE change of the variable table (MD-09: value references are stable
across releases; third-party masters and saved setups refer to them). Appending new variables
does not need it (the golden test accepts pure additions); renumbering, renaming, retyping or
removing a variable does, and must be called out in the commit message.

    .venv/bin/python tests_py/update_golden.py            # all FMUs in dist/
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from mdinfo import ModelDescription  # noqa: E402
from support import DIST  # noqa: E402

HEADER = """\
# Golden variable table of {model} (fmi2-conformance MD-09): name, valueReference, type,
# causality, variability, in <ModelVariables> order. tests_py/test_model_description.py compares
# the packed dist/{model}.fmu against this file: any renumbering, renaming, retyping, change of
# causality/variability or removal fails; new variables appended with new value references pass.
# To change it DELIBERATELY (and say why in the commit message), regenerate it with
#     .venv/bin/python tests_py/update_golden.py
# after ./fmu-pack, and review the diff.
"""


def golden_path(model: str) -> Path:
    return HERE / "golden" / f"{model}_variables.csv"


def render(md: ModelDescription) -> str:
    lines = [HEADER.format(model=md.model_identifier), "name,vr,type,causality,variability"]
    for v in md.variables:
        lines.append(f"{v.name},{v.vr},{v.type},{v.causality},{v.variability}")
    return "\n".join(lines) + "\n"


def read_golden(path: Path) -> list[tuple[str, int, str, str, str]]:
    rows = []
    for line in path.read_text().splitlines():
        if not line or line.startswith("#") or line.startswith("name,"):
            continue
        name, vr, ty, caus, var = line.split(",")
        rows.append((name, int(vr), ty, caus, var))
    return rows


def main():
    fmus = sorted(DIST.glob("*.fmu"))
    if not fmus:
        sys.exit(f"no FMU in {DIST}: run ./fmu-pack first")
    for fmu in fmus:
        md = ModelDescription.from_fmu(fmu)
        p = golden_path(md.model_identifier)
        p.parent.mkdir(exist_ok=True)
        p.write_text(render(md))
        print(f"wrote {p} ({len(md.variables)} variables)")


if __name__ == "__main__":
    main()
