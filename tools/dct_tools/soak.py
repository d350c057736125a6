"""The soak (issue 18 item 4): the reference drive repeated in closed loop for hours, both
FMUs' states serialized and restored into fresh instances every 60 s simulated, against the
same loop uninterrupted.

The loop runs in the native runner (``dct-run --soak``, runner/src/soak.rs): one process
steps the soaked pair and the uninterrupted reference pair in lockstep, compares every output
of both FMUs bit for bit at every communication point, checks that each restored instance
serializes back to the bytes it came from, and reports per drive cycle the wall time, the
process's RSS, the plant's energy balance and the FMU log messages per instance and category.
This module builds the scenario, runs it with a progress bar and judges the figures:

    from dct_tools.soak import run_soak, verdict
    res = run_soak(level=1, duration=7200.0, restore_every=60.0)
    verdict(res)      # {check: (ok, text)}

The checks (``verdict``):

- bit-exact: no value of either FMU differs from the uninterrupted run, and every restored
  state serializes back to its bytes;
- RSS: grows by less than 1 MB from the end of the first drive cycle to the end of the run
  (the heap in live allocations is reported beside it);
- state size: the serialized states do not grow by more than 1 kB over the run;
- energy: |E_eng_out − E_pump − ΔE_mech_stored − Σ losses| stays below 0.1 % of the supplied
  E_eng_out − E_pump at every communication point of the run (the plant's own bookkeeping,
  plant-model §10 #22; see runner/src/soak.rs);
- log messages: the restores add none (the soaked pair logs what the reference pair logs,
  message for message per category), no warning, discard or error message of either FMU is
  logged after the first drive cycle, and no category's count per cycle grows with the cycle
  number (from 8 whole cycles on: the least-squares line through the counts per cycle rises by
  at most 2 messages, or half the mean count, from the first cycle to the last).
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from pathlib import Path

from . import CONTROLLER_FMU, PLANT_FMU, ROOT
from .runner import runner_binary, scenario_json

REFERENCE_DRIVE = ROOT / "scenarios" / "reference_drive.csv"
# the plant start values of both hydraulic levels (closed_loop.LEVELS)
LEVELS = {1: {"hyd_level": 1, "syn_level": 1}, 0: {"hyd_level": 0, "syn_level": 0}}
RSS_LIMIT_KB = 1024
# growth of the serialized states over the run [B]: a rate-limited warning text the FMU keeps
# adds its length; a state that grows with time would exceed it
STATE_GROWTH_LIMIT = 1024
ENERGY_LIMIT = 1e-3
# whole cycles needed to judge the growth of a count per cycle (the events of a drive vary by
# a few messages from one drive to the next)
GROWTH_CYCLES = 8
# categories of messages that must not repeat: every status category but the events
QUIET = ("logStatusWarning", "logStatusDiscard", "logStatusError/Fatal")


def repeated(drive: dict, duration: float) -> dict:
    """The scenario dict `drive` (closed_loop.scenario_from_file) played again and again up to
    `duration`: every series' breakpoints shifted by k × the drive's length (a drive that ends
    where it starts, at rest, restarts with a step of its inputs)."""
    period = float(drive["duration"])
    n = max(1, int(-(-duration // period)))
    out = {k: v for k, v in drive.items() if not isinstance(v, list)}
    out["duration"] = float(duration)
    for name, points in drive.items():
        if isinstance(points, list):
            out[name] = [(k * period + float(t), float(x)) for k in range(n) for t, x in points]
    return out


def reference_drive() -> dict:
    """scenarios/reference_drive.csv as closed_loop's scenario dict (88 s)."""
    from closed_loop import scenario_from_file
    return scenario_from_file(REFERENCE_DRIVE)


def soak_scenario(level: int = 1, duration: float = 7200.0) -> tuple[dict, float]:
    """(scenario, cycle length): the reference drive repeated to `duration` on a level."""
    drive = reference_drive()
    sc = repeated(drive, duration)
    sc["plant_start"] = dict(LEVELS[level])
    return sc, float(drive["duration"])


def run_soak(level: int = 1, duration: float = 7200.0, restore_every: float = 60.0,
             step: float | None = None, progress: bool = True, plant_fmu=PLANT_FMU,
             controller_fmu=CONTROLLER_FMU, binary=None, out_json=None) -> dict:
    """Runs the soak in ``dct-run --soak``; returns its summary ({"summary"} of runner/src/
    soak.rs: restores, diffs, energy, messages) with "cycles" the list of its per-cycle
    reports (wall time, RSS, heap, diffs, energy, log counts), "level", "restore_every",
    "cycle_s" and "process_wall_s". `out_json`: also write the result there."""
    sc, cycle = soak_scenario(level, duration)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "soak.json"
        path.write_text(json.dumps(scenario_json(sc)))
        cmd = [str(binary or runner_binary()), "--soak", "--plant", str(plant_fmu),
               "--controller", str(controller_fmu), "--scenario", str(path),
               "--restore-every", repr(float(restore_every)), "--cycle", repr(cycle)]
        if step is not None:
            cmd += ["--step", repr(float(step))]
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=round(duration), unit="s sim", desc=f"soak level {level}",
                       dynamic_ncols=True)
        t0 = time.perf_counter()
        summary, cycles = None, []
        with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) as proc:
            done = 0.0
            for line in proc.stdout:
                v = json.loads(line)
                if "cycle" in v:
                    c = v["cycle"]
                    cycles.append(c)
                    if bar is not None:
                        bar.update(round(c["t_end"] - done))
                        bar.set_postfix(rss_MB=f"{c['rss_kb'] / 1024:.1f}",
                                        diff=c["n_diff_values"])
                    done = round(c["t_end"])
                elif "summary" in v:
                    summary = v["summary"]
            stderr = proc.stderr.read()
            code = proc.wait()
        if bar is not None:
            bar.close()
    if summary is None:
        raise RuntimeError(f"dct-run --soak exited with status {code}: {stderr.strip()[-500:]}")
    if summary["cycles"] != len(cycles):
        raise RuntimeError(f"dct-run --soak reported {summary['cycles']} cycles, "
                           f"{len(cycles)} read")
    summary.update(cycles=cycles, level=level, restore_every=float(restore_every), cycle_s=cycle,
                   process_wall_s=time.perf_counter() - t0)
    if out_json is not None:
        Path(out_json).write_text(json.dumps(summary, indent=1))
    return summary


def category_counts(res: dict, instance: str) -> list[dict[str, int]]:
    """Per cycle, {category: messages} of one instance ("plant", "controller", "plant-ref",
    "controller-ref")."""
    out = []
    for c in res["cycles"]:
        per = {}
        for key, n in c["logs"].items():
            who, cat = key.split("/", 1)
            if who == instance:
                per[cat] = per.get(cat, 0) + n
        out.append(per)
    return out


def rss_growth_kb(res: dict) -> int:
    """RSS at the end of the run less RSS at the end of the first cycle [kB]."""
    rss = [c["rss_kb"] for c in res["cycles"]]
    return rss[-1] - rss[0]


def count_growth(counts) -> tuple[float, float]:
    """(growth, mean) of messages per cycle: growth is the least-squares line's rise from the
    first cycle to the last (0 for fewer than 3 cycles). Over many cycles a count that
    fluctuates about a rate (a physical event a few times a drive) rises by a fraction of a
    message; one that grows with the cycle number by about that growth."""
    n = len(counts)
    mean = sum(counts) / n if n else 0.0
    if n < 3:
        return 0.0, mean
    xm = (n - 1) / 2
    slope = (sum((k - xm) * (c - mean) for k, c in enumerate(counts))
             / sum((k - xm) ** 2 for k in range(n)))
    return slope * (n - 1), mean


def verdict(res: dict) -> dict[str, tuple[bool, str]]:
    """The soak's checks (module docstring): {name: (passed, what was measured)}."""
    out = {}
    out["ran"] = (res["ok"] and res["t_end"] > 0, res["error"] or f"t_end {res['t_end']:.0f} s")
    exact = res["n_diff_values"] == 0 and res["roundtrip_mismatches"] == 0 and res["restores"] > 0
    first = res.get("first_diff")
    out["bit-exact"] = (exact, f"{res['n_diff_values']} values differ (max |Δ| "
                               f"{res['max_abs_diff']:.3g}"
                               + (f", first {first['name']} at t = {first['t']:.3f} s" if first
                                  else "")
                               + f"), {res['roundtrip_mismatches']} of {res['restores']} "
                                 f"restored states do not serialize back to their bytes")
    if len(res["cycles"]) >= 2:
        g = rss_growth_kb(res)
        heap = [c["heap_kb"] for c in res["cycles"] if "heap_kb" in c]
        out["rss"] = (g < RSS_LIMIT_KB, f"{g} kB after the first cycle "
                                        f"({res['cycles'][0]['rss_kb']} kB then"
                                        + (f"; heap in use {heap[-1] - heap[0]:+d} kB)" if heap
                                           else ")"))
    else:
        out["rss"] = (False, "a single cycle: no growth after the first one to measure")
    sizes = [sum(c["state_bytes"]) for c in res["cycles"]
             if c.get("restores") and "state_bytes" in c]
    if sizes:
        grown = max(sizes) - sizes[0]
        out["state size"] = (grown <= STATE_GROWTH_LIMIT,
                             f"serialized plant + controller {sizes[0]} B at the first restore, "
                             f"{sizes[-1]} B at the last ({grown:+d} B at most)")
    rel = res["residual_max_rel"]
    out["energy"] = (res["supplied_J"] > 0 and rel < ENERGY_LIMIT,
                     f"max |residual| {res['residual_max_abs_J']:.3g} J = {rel:.2e} of the "
                     f"{res['supplied_J'] / 1e6:.1f} MJ supplied")
    problems = []
    for fmu in ("plant", "controller"):
        soaked, ref = category_counts(res, fmu), category_counts(res, fmu + "-ref")
        if soaked != ref:
            problems.append(f"{fmu}: the restored instances log {soaked} per cycle, the "
                            f"uninterrupted ones {ref}")
        for k, per in enumerate(soaked[1:], start=2):
            for cat in QUIET:
                if per.get(cat, 0):
                    problems.append(f"{fmu}: {per[cat]} {cat} messages in cycle {k}")
        full = [p for p, c in zip(soaked, res["cycles"]) if c["full"]]
        for cat in sorted({c for p in full for c in p} if len(full) >= GROWTH_CYCLES else ()):
            growth, mean = count_growth([p.get(cat, 0) for p in full])
            if growth > max(2.0, 0.5 * mean):
                problems.append(f"{fmu}: {cat} grows by {growth:.1f} messages a cycle over the "
                                f"run ({mean:.2f} a cycle on average)")
    totals = {}
    for m in res["messages"]:
        if not m["instance"].endswith("-ref"):
            key = f"{m['instance']}/{m['category']}"
            totals[key] = totals.get(key, 0) + m["count"]
    seen = ", ".join(f"{n} {k}" for k, n in sorted(totals.items())) or "none"
    n_full = sum(1 for c in res["cycles"] if c["full"])
    note = (f"; growth per cycle not judged on {n_full} whole cycles"
            if n_full < GROWTH_CYCLES else "")
    out["log messages"] = (not problems,
                           "; ".join(problems) or f"bounded ({seen} in all{note})")
    return out


def table(res: dict) -> str:
    """The summary table: one row per cycle, then the totals and the verdict."""
    cats = sorted({k for c in res["cycles"] for k in c["logs"] if not k.split("/")[0]
                   .endswith("-ref")})
    head = ["cycle", "t_end s", "wall s", "RSS MB", "heap MB", "state B", "restores",
            "values ≠", "max |Δ|", "energy residual",
            *[c.replace("logStatus", "") for c in cats]]
    rows = []
    for c in res["cycles"]:
        rel = c["residual_J"] / c["supplied_J"] if c["supplied_J"] else 0.0
        rows.append([str(c["cycle"]), f"{c['t_end']:.0f}", f"{c['wall_s']:.1f}",
                     f"{c['rss_kb'] / 1024:.2f}", f"{c.get('heap_kb', 0) / 1024:.2f}",
                     str(sum(c.get("state_bytes", [0]))) if c["restores"] else "-",
                     str(c["restores"]),
                     str(c["n_diff_values"]), f"{c['max_abs_diff']:.3g}", f"{rel:.1e}",
                     *[str(c["logs"].get(k, 0)) for k in cats]])
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(head)]
    lines = [" ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines += [" ".join(x.rjust(w) for x, w in zip(r, widths)) for r in rows]
    lines.append("")
    lines.append(f"level {res['level']}: {res['t_end']:.0f} s simulated in {res['wall_s']:.0f} s "
                 f"wall ({res['steps']} steps x 2 loops, {res['compared_per_step']} values "
                 f"compared a step), {res['restores']} restores every {res['restore_every']:g} s")
    for m in res["messages"]:
        lines.append(f"  {m['count']:6d} x {m['instance']}/{m['category']}: {m['text']}")
    for name, (ok, text) in verdict(res).items():
        lines.append(f"{'PASS' if ok else 'FAIL'} {name}: {text}")
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse
    p = argparse.ArgumentParser(
        prog="soak.py", description="The reference drive repeated in closed loop, both FMUs "
        "restored into fresh instances from their serialized states every PERIOD s, against "
        "the uninterrupted run (dct-run --soak).")
    p.add_argument("--duration", type=float, default=7200.0, help="simulated time [s] "
                   "(default 7200)")
    p.add_argument("--level", type=int, choices=(0, 1), action="append",
                   help="hydraulic level hyd_level = syn_level (default: both, 1 then 0)")
    p.add_argument("--restore-every", type=float, default=60.0, metavar="PERIOD",
                   help="save/restore period [s] (default 60)")
    p.add_argument("--json", metavar="PREFIX", help="write PREFIX<level>.json per level")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    ok = True
    for level in a.level or (1, 0):
        res = run_soak(level, a.duration, a.restore_every, progress=not a.no_progress,
                       out_json=f"{a.json}{level}.json" if a.json else None)
        print(table(res), flush=True)
        ok &= all(v[0] for v in verdict(res).values())
    return 0 if ok else 1
