"""Re-exports the project's small fmpy master (tools/dctsim.py) for the physics tests."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

from dctsim import DEG, KMH, PLANT_FMU, RPM, Sim  # noqa: E402,F401
