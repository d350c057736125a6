"""Benchmark: DctPlant's cost per simulated second at a 1 ms communication step,
natively (cargo bench, Model trait: with the distribution of one do_step's wall time and
the right-hand sides, Jacobians and LU factorisations per communication step) and through
fmpy, beside the floor of the same fmpy loop with doStep replaced by a no-op FMI call
(fmi2GetRealStatus), the distribution of one plant fmi2DoStep's wall and CPU time over the
reference drive (both levels and the fixed-step mode), and the closed loop of
tools/closed_loop.py (fmpy) and of ecospy running dist/DctDrive.ssp natively. Prints
ratios, the solver
statistics (sol_steps, sol_rejected, sol_events) and the real-time factors of the full plant
(hyd_level = syn_level = clutch_level = vehicle_level = 1) and of the reduced plant (all
levels 0) against issue 17's targets (TARGETS).

The closed loop also runs in the native runner (dct-run, runner/), whose per-step overhead
(both doSteps a no-op call) is printed beside the Python master's. ``--sweep`` benchmarks
sweeps instead (cases per minute with 1 and 2 Dask workers, the 1,281-case grid).

Usage: .venv/bin/python tools/bench.py [--seconds S] [--sweep [--grid-cases N]]
       (after ./fmu-pack and cargo build --release -p dct-runner)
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
from closed_loop import (LAUNCH_30, run_closed_loop,  # noqa: E402
                         scenario_from_file)

ROOT = Path(__file__).resolve().parent.parent
OUTPUTS = ("eng_speed", "eng_p_man", "veh_v", "hyd_p_line", "dct_T_halfshaft")


FULL = {"hyd_level": 1, "syn_level": 1, "clutch_level": 1, "vehicle_level": 1}
REDUCED = {"hyd_level": 0, "syn_level": 0, "clutch_level": 0, "vehicle_level": 0}
LAUNCH = {"init_mode": 1, "init_gear": 1}
# issue 17's targets [x real time]: the native plant (cargo bench, slowest implicit case of
# each level), the plant through fmpy, the closed loop (controller + plant)
TARGETS = {"native": {"full": 50.0, "reduced": 200.0},
           "fmpy": {"full": 40.0, "reduced": 100.0},
           "closed loop": {"full": 25.0, "reduced": 40.0}}


def launch_inputs(t: float) -> tuple[float, float]:
    """Throttle [rad] and N215 current [A] of the launch in 1st: a 45 ms fill pulse, then
    the valve's static characteristic ramped to 10 bar in 1.5 s, 11 degrees throttle."""
    if t < 0.045:
        return 0.2, 1.0
    p_c = 1.0e6 * min(1.0, t / 1.5)
    return 0.2, 0.1 + (p_c * 8e-6 + 0.5) / 10.0


def fmpy_loop(sim: Sim, seconds: float, step_call, launch: bool) -> float:
    """Wall seconds per simulated second of: set the inputs, step, read five outputs."""
    vr_in = [sim.vars[n].valueReference for n in ("eng_throttle_cmd", "hyd_i_N215")]
    vr_out = [sim.vars[n].valueReference for n in OUTPUTS]
    n = int(round(seconds / sim.h))
    t0 = time.perf_counter()
    for k in range(n):
        if launch:
            sim.fmu.setReal(vr_in, list(launch_inputs(k * sim.h)))
        else:
            sim.fmu.setReal(vr_in[:1], [0.026 if (k // 1000) % 2 == 0 else 0.12])
        step_call(k)
        sim.fmu.getReal(vr_out)
    return (time.perf_counter() - t0) / seconds


def fmpy_costs(seconds: float, start_values: dict, launch: bool):
    with Sim(PLANT_FMU, start_values=start_values) as sim:
        h = sim.h

        def do_step(k):
            sim.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)

        plant = fmpy_loop(sim, seconds, do_step, launch)
        stats = {k: int(sim.get(k)) for k in ("sol_steps", "sol_rejected", "sol_events")}
    with Sim(PLANT_FMU, start_values=start_values) as sim:
        floor = fmpy_loop(sim, seconds, lambda k: sim.fmu.getRealStatus(2), launch)
    return plant, floor, stats


NATIVE_ROW = re.compile(r"^(.*?)\s{2,}([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)/([0-9.]+)/([0-9.]+)"
                        r"\s+(\d+)\s+(\d+)\s+(\d+)\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)"
                        r"\s+([0-9.]+)\s*$")


def native_costs() -> dict[str, float]:
    """Runs `cargo bench --bench plant` (which prints per case the cost, the distribution of
    one do_step's wall time, the solver counters and the right-hand sides, Jacobians, LU
    factorisations and switching-function evaluations per communication step) and returns
    {case: seconds per simulated second}."""
    out = subprocess.run(["cargo", "bench", "--bench", "plant"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    print(out.strip())
    costs = {}
    for line in out.splitlines():
        m = NATIVE_ROW.match(line)
        if m:
            costs[m.group(1).strip()] = float(m.group(2)) * 1e-3
    return costs


DRIVE = ROOT / "scenarios" / "reference_drive.csv"
DRIVE_CASES = (("reduced (levels 0), implicit", {"hyd_level": 0, "syn_level": 0}),
               ("reduced (levels 0), fixed-step RK4 0.1 ms", {"hyd_level": 0, "syn_level": 0,
                                                             "solver": 1}),
               ("full (levels 1), implicit", {"hyd_level": 1, "syn_level": 1}))


def drive_step_times() -> None:
    """Prints the distribution of one plant fmi2DoStep's wall time and thread CPU time (the
    CPU time leaves out the waits for the processor, which dominate the wall-time tail on a
    loaded machine) over the reference drive (tools/closed_loop.py with DctController, 1 ms),
    with the events and internal steps per communication step (worst case for HIL)."""
    import numpy as np

    print("one plant fmi2DoStep over the reference drive (closed loop, 1 ms; us)")
    print(f"{'case':<44} {'wall median/p99.9/max':>24} {'CPU median/p99.9/max':>24} "
          f"{'max/median':>10} {'events/step':>11} {'steps/step':>10}")
    for name, plant_start in DRIVE_CASES:
        # (the controller at its defaults on both levels: one calibration, issue 16)
        sc = {**scenario_from_file(DRIVE), "plant_start": plant_start}
        ns = []
        log = run_closed_loop(scenario=sc, record=("sol_steps", "sol_events"), plant_step_ns=ns)
        wall, cpu = (np.array(ns, dtype=float) / 1e3).T
        events = np.diff(log["sol_events"])
        steps = np.diff(log["sol_steps"])

        def dist(a):
            return f"{np.median(a):.0f}/{np.quantile(a, 0.999):.0f}/{a.max():.0f}"

        ok = "" if log["_error"] is None else f"  ({log['_error']})"
        print(f"{name:<44} {dist(wall):>24} {dist(cpu):>24} {cpu.max() / np.median(cpu):>10.1f} "
              f"{events.max():>11.0f} {steps.max():>10.0f}{ok}")
    print()


def ecospy_worker(spec_json: str) -> None:
    """Runs dist/DctDrive.ssp in ecospy (Ecos, C++): a launch at 30 % pedal in D from t = 0
    (start values; no Python call per step: one step_until) and prints the wall seconds of
    the run (after loading and initialising) and the end state."""
    import json

    from ecospy.EcosSimulation import EcosSimulation

    spec = json.loads(spec_json)
    sim = EcosSimulation(step_size=1e-3, ssp_path=spec["ssp"])
    for name, value in spec["plant_start"].items():
        sim.set_integer(f"plant::{name}", int(value))
    # a launch at 30 % pedal from t = 0 in D: start values only (ecospy 0.7.2's scenario
    # actions after t = 0 were not applied here, and its integer actions are looked up
    # among the reals)
    sim.set_real("ctrl::drv_pedal", 0.3)
    sim.set_real("ctrl::drv_brake", 0.0)
    sim.set_integer("ctrl::drv_selector", 1)
    sim.init()
    t0 = time.perf_counter()
    sim.step_until(spec["seconds"])
    wall = time.perf_counter() - t0
    print(f"ECOSPY {wall} {sim.get_time()} {sim.get_real('plant::veh_v')} "
          f"{sim.get_integer('ctrl::ctl_gear_cur')}")
    sim.terminate()
    sim.free()


def native_closed_loop(seconds: float) -> dict[str, float]:
    """The closed loop DctController + DctPlant in a native master: ecospy 0.7.2 running
    dist/DctDrive.ssp (tools/ssp.py), a launch at 30 % pedal with its upshifts, in a
    subprocess per level; returns {level: wall seconds per simulated second}."""
    import json

    from ssp import SSP_PATH, write_ssp

    write_ssp()
    costs = {}
    print("closed loop in a native master (ecospy 0.7.2, dist/DctDrive.ssp, 1 ms, launch at "
          "30 % pedal from t = 0, no per-step Python calls)")
    print(f"{'case':<46} {'ms/sim s':>9} {'RT x':>7}  end state")
    for level, plant_start in (("full", FULL), ("reduced", REDUCED)):
        spec = json.dumps({"ssp": str(SSP_PATH), "plant_start": plant_start,
                           "seconds": seconds})
        p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--ecospy-worker",
                            spec], capture_output=True, text=True, timeout=1800)
        line = next((x for x in p.stdout.splitlines() if x.startswith("ECOSPY ")), None)
        name = f"ecospy, plant {level} (levels {1 if level == 'full' else 0})"
        if p.returncode != 0 or line is None:
            print(f"{name:<46} failed ({p.returncode}): {(p.stdout + p.stderr)[-400:]}")
            continue
        wall, t_end, v, gear = line.split()[1:]
        cost = float(wall) / seconds
        costs[level] = cost
        print(f"{name:<46} {cost * 1e3:>9.2f} {1 / cost:>7.1f}  t = {float(t_end):.3f} s, "
              f"v = {float(v) * 3.6:.1f} km/h, gear {gear}")
    print()
    return costs


def native_runner_costs(sc: dict, python_floor: float) -> None:
    """The same closed loop in the native runner (dct-run: the fmi crate's importer, no
    per-step Python calls), with its per-step overhead (both doSteps replaced by the no-op
    fmi2GetRealStatus) beside the Python master's. The runner times its stepping loop itself
    (no process start or FMU extraction in it)."""
    from dct_tools.runner import RunnerError, run_native

    print("closed loop in the native runner (dct-run, the fmi crate's FMI 2 importer, same "
          "scenario)")
    print(f"{'case':<46} {'ms/sim s':>9} {'RT x':>7}")
    try:
        floor = run_native(sc, no_op_steps=True)["_run"]
        for name, plant_start in (("dct-run, plant full (levels 1)", FULL),
                                  ("dct-run, plant reduced (levels 0)", REDUCED)):
            run = run_native({**sc, "plant_start": plant_start})["_run"]
            cost = run["loop_s"] / sc["duration"]
            ok = "" if run["error"] is None else f"  ({run['error']})"
            print(f"{name:<46} {cost * 1e3:>9.2f} {1 / cost:>7.1f}{ok}")
    except RunnerError as e:
        print(f"dct-run failed: {e}")
        print()
        return
    cost = floor["loop_s"] / sc["duration"]
    print(f"{'floor: dct-run, both doSteps -> no-op call':<46} {cost * 1e3:>9.2f} "
          f"{1 / cost:>7.1f}")
    print(f"per-step overhead of the master (both doSteps a no-op call): Python master "
          f"(closed_loop.py, fmpy) {python_floor * 1e3:.1f} us, native runner (dct-run) "
          f"{floor['per_step_us']:.2f} us")
    print()


SCALING_REPEATS = 2


def sweep_bench(grid_cases: int | None) -> int:
    """tools/bench.py --sweep: cases per minute of a sweep of single 1-2 upshifts (rolling
    start, 1.6 s simulated) with 1 and 2 LocalCluster workers, and the wall time of the
    21 x 61 = 1,281-case pedal x speed grid of single upshifts on all cores (issue 19's
    target: <= 2 min here)."""
    import tempfile

    from dct_tools.design import load_design
    from dct_tools.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = "t_first = 0.3\nduration = 1.6\n[factors]\n"
        (tmp / "s.toml").write_text(base + "pedal = {min = 0.1, max = 0.5, levels = 4}\n"
                                    "v_kmh = {min = 14, max = 30, levels = 24}\n")
        # this VM's speed drifts by up to +-15 % between runs of a few seconds: the two
        # cluster sizes run interleaved, SCALING_REPEATS times, and each keeps its best rate
        rate = {1: 0.0, 2: 0.0}
        for k in range(SCALING_REPEATS):
            for n in (1, 2):
                res = run_sweep(load_design(tmp / "s.toml"), tmp / f"w{n}-{k}", workers=n,
                                progress=False)
                # steady state: from the first result to the last (no cluster start)
                r = 60.0 * (res["ran"] - 1) / (res["wall_s"] - res["first_result_s"])
                rate[n] = max(rate[n], r)
                print(f"sweep, {n} worker(s): {res['ran']} cases in {res['wall_s']:.1f} s "
                      f"({res['first_result_s']:.1f} s to the first result), {r:.1f} "
                      f"cases/min after it, {res['failed']} failed")
        print(f"scaling 2 workers / 1 worker (best of {SCALING_REPEATS} each): "
              f"{rate[2]:.1f} / {rate[1]:.1f} cases/min = {rate[2] / rate[1]:.2f}x "
              f"(target >= 1.8x)")
        (tmp / "g.toml").write_text(base + "pedal = {min = 0.1, max = 0.5, levels = 21}\n"
                                    "v_kmh = {min = 14, max = 38, levels = 61}\n")
        d = load_design(tmp / "g.toml")
        if grid_cases is not None:
            d.factors[1].n = max(2, grid_cases // 21)
        res = run_sweep(d, tmp / "grid", progress=True)
        wall = res["wall_s"]
        if res["ran"] != 1281:  # a part of the grid: the whole one at the same steady rate
            per_case = (wall - res["first_result_s"]) / (res["ran"] - 1)
            wall = res["first_result_s"] + 1280 * per_case
            print(f"grid part of {res['ran']} single upshifts on {os.cpu_count()} workers: "
                  f"{res['wall_s']:.1f} s ({res['failed']} failed)")
        verdict = "meets" if wall <= 120 else "misses"
        print(f"1,281-case grid of single upshifts on {os.cpu_count()} workers: {wall:.1f} s"
              f"{' (extrapolated)' if res['ran'] != 1281 else ''}, {verdict} the 2 min target")
    return 0


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == "--ecospy-worker":
        ecospy_worker(sys.argv[2])
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--sweep", action="store_true",
                    help="the sweep benchmark instead: cases/min with 1 and 2 workers, the "
                         "1,281-case grid")
    ap.add_argument("--grid-cases", type=int, help="--sweep: run only about N grid cases")
    args = ap.parse_args()
    if args.sweep:
        return sweep_bench(args.grid_cases)
    native = native_costs()
    print()
    drive_step_times()
    print("fmpy (FMU2Slave, 1 ms step, set inputs + doStep + 5 gets per step)")
    print(f"{'case':<46} {'ms/sim s':>9} {'RT x':>7} {'/floor':>7} {'steps':>7} "
          f"{'rejected':>8} {'events':>6}")
    cases = (("full: launch in 1st through currents", "full", {**FULL, **LAUNCH}, True),
             ("full: idle + throttle blips", "full", FULL, False),
             ("reduced: launch in 1st through currents", "reduced", {**REDUCED, **LAUNCH},
              True),
             ("reduced: idle + throttle blips", "reduced", REDUCED, False),
             ("reduced: idle + blips, RK4 0.1 ms", "reduced", {**REDUCED, "solver": 1},
              False))
    worst = {}
    floors = []
    for name, level, sv, launch in cases:
        plant, floor, st = fmpy_costs(args.seconds, sv, launch)
        floors.append(floor)
        if "RK4" not in name:
            worst[level] = max(worst.get(level, 0.0), plant)
        print(f"{name:<46} {plant * 1e3:>9.2f} {1 / plant:>7.1f} {plant / floor:>7.2f} "
              f"{st['sol_steps']:>7} {st['sol_rejected']:>8} {st['sol_events']:>6}")
    floor = min(floors)
    print(f"{'floor: same loop, doStep -> no-op FMI call':<46} {floor * 1e3:>9.2f} "
          f"{1 / floor:>7.1f}")
    print()
    print()
    print("closed loop (tools/closed_loop.py: DctController + DctPlant, fmpy, 1 ms, "
          "launch at 30 % pedal with the 1-2 and 2-3 upshifts)")
    print(f"{'case':<46} {'ms/sim s':>9} {'RT x':>7} {'/floor':>7}")
    sc = {**LAUNCH_30, "duration": args.seconds + 1.0}
    t0 = time.perf_counter()
    run_closed_loop(scenario=sc, no_op_steps=True)
    loop_floor = (time.perf_counter() - t0) / sc["duration"]
    loop_cost = {}
    for name, level, plant_start in (("closed loop, plant full (levels 1)", "full", FULL),
                                     ("closed loop, plant reduced (levels 0)", "reduced",
                                      REDUCED)):
        t0 = time.perf_counter()
        log = run_closed_loop(scenario={**sc, "plant_start": plant_start})
        cost = (time.perf_counter() - t0) / sc["duration"]
        loop_cost[level] = cost
        ok = "" if log["_error"] is None else f"  ({log['_error']})"
        print(f"{name:<46} {cost * 1e3:>9.2f} {1 / cost:>7.1f} {cost / loop_floor:>7.2f}{ok}")
    print(f"{'floor: same master, both doSteps -> no-op call':<46} {loop_floor * 1e3:>9.2f} "
          f"{1 / loop_floor:>7.1f}")
    print()
    native_runner_costs(sc, loop_floor)
    eco_cost = native_closed_loop(sc["duration"])
    native_worst = {}
    for name, cost in native.items():
        level = name.split(":")[0].split()[0]
        if "RK4" not in name:
            native_worst[level] = max(native_worst.get(level, 0.0), cost)
    # the closed loop's target is for a native master (ecospy); tools/closed_loop.py's fmpy
    # master is printed beside it
    for kind, worst_of, master in (("native", native_worst, ""), ("fmpy", worst, ""),
                                   ("closed loop", eco_cost, " (ecospy, native master)"),
                                   ("closed loop", loop_cost, " (fmpy master in Python)")):
        for level, target in TARGETS[kind].items():
            if level not in worst_of:
                continue
            rt = 1.0 / worst_of[level]
            verdict = "meets" if rt >= target else "misses"
            print(f"{kind} {level} plant{master}: {rt:.1f}x real time (slowest case) "
                  f"{verdict} the {target:.0f}x target")
    print(f"(the fmpy loop alone allows at most {1 / floor:.0f}x, the closed-loop master "
          f"{1 / loop_floor:.0f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
