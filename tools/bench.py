"""Benchmark: DctPlant's cost per simulated second at a 1 ms communication step,
natively (cargo bench, Model trait) and through fmpy, beside the floor of the same fmpy
loop with doStep replaced by a no-op FMI call (fmi2GetRealStatus). Prints ratios.

Usage: .venv/bin/python tools/bench.py [--seconds S]   (after ./fmu-pack)
"""

from __future__ import annotations

import os

# numpy's OpenBLAS otherwise parks a spinning worker thread on the second core, which
# competes with the FMU for the CPU on a two-core machine (seen in perf: 11 percent)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dctsim import PLANT_FMU, Sim  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUTPUTS = ("eng_speed", "eng_p_man", "veh_v", "hyd_p_line", "dct_T_halfshaft")


def fmpy_loop(sim: Sim, seconds: float, step_call) -> float:
    """Wall seconds per simulated second of: set one input, step, read five outputs."""
    vr_in = sim.vars["eng_throttle_cmd"].valueReference
    vr_out = [sim.vars[n].valueReference for n in OUTPUTS]
    n = int(round(seconds / sim.h))
    t0 = time.perf_counter()
    for k in range(n):
        sim.fmu.setReal([vr_in], [0.026 if (k // 1000) % 2 == 0 else 0.12])
        step_call(k)
        sim.fmu.getReal(vr_out)
    return (time.perf_counter() - t0) / seconds


def fmpy_costs(seconds: float, start_values: dict) -> tuple[float, float]:
    with Sim(PLANT_FMU, start_values=start_values) as sim:
        h = sim.h

        def do_step(k):
            sim.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)

        plant = fmpy_loop(sim, seconds, do_step)
    with Sim(PLANT_FMU, start_values=start_values) as sim:
        floor = fmpy_loop(sim, seconds, lambda k: sim.fmu.getRealStatus(2))
    return plant, floor


def native_costs() -> dict[str, float]:
    out = subprocess.run(["cargo", "bench", "--bench", "plant"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    print(out.strip())
    costs = {}
    for line in out.splitlines():
        m = re.match(r"^(.*?)\s{2,}([0-9.]+)\s+([0-9.]+)\s+(\d+)\s+(\d+)\s*$", line)
        if m:
            costs[m.group(1).strip()] = float(m.group(2)) * 1e-3
    return costs


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    native = native_costs()
    print()
    print("fmpy (FMU2Slave, 1 ms step, 1 set + doStep + 5 gets per step)")
    print(f"{'case':<44} {'ms per sim s':>13} {'real-time x':>12} {'/ floor':>9}")
    measured = {}
    for name, sv in (("idle + throttle blips, implicit", {}),
                     ("coast + blips, RK4 0.1 ms", {"init_mode": 1, "init_gear": 0,
                                                     "init_speed": 27.78, "solver": 1})):
        plant, floor = fmpy_costs(args.seconds, sv)
        measured[name] = plant
        print(f"{name:<44} {plant * 1e3:>13.3f} {1 / plant:>12.1f} {plant / floor:>9.2f}")
        print(f"{'  floor: same loop, doStep -> no-op call':<44} {floor * 1e3:>13.3f} "
              f"{1 / floor:>12.1f} {1.0:>9.2f}")
    key = next((k for k in native if k.startswith("idle")), None)
    if key:
        plant = measured["idle + throttle blips, implicit"]
        print(f"\nnative / fmpy for the idle case: {native[key] / plant:.2f} "
              f"(fmpy adds {(plant - native[key]) * 1e3:.1f} ms per simulated second)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
