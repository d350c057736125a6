"""The project's Python side as a package (issue 19).

- ``dct_tools.runner``: the native closed-loop runner (``dct-run``, runner/) from Python;
- ``dct_tools.design``: sweep design files (factors, levels, full factorial / Latin hypercube /
  Sobol) checked against the FMUs' modelDescription before anything runs;
- ``dct_tools.sweep``: running a design on Dask distributed into a Parquet dataset;
- ``dct_tools.plot``: heat maps / response surfaces of a sweep;
- ``dct_tools.cli``: the console entry points ``dct-sweep`` and ``dct-closed-loop``.

The older tools (``closed_loop``, ``shift_metrics``, ``scenario_file``, ...) are top-level
modules of the same distribution (pyproject.toml): ``import closed_loop`` works in the venv.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DIST = ROOT / "dist"
PLANT_FMU = DIST / "DctPlant.fmu"
CONTROLLER_FMU = DIST / "DctController.fmu"
