"""The soak (issue 18 item 4), CI-sized: the reference drive repeated for 5 minutes simulated on
both hydraulic levels, both FMUs serialized and restored into fresh instances every 60 s, in
the native runner (``dct-run --soak``) against the same loop uninterrupted; the 2-hour run is
``tools/soak.py`` (README "Soak"). The two levels run at once, one dct-run process each (the
lockstep pair costs about 2 x 80 µs a step on level 1, 2 x 50 µs on level 0).
"""

from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import closed_loop
from dct_tools.runner import run_native
from dct_tools.soak import (RSS_LIMIT_KB, reference_drive, repeated, run_soak, table,
                            verdict)

DURATION = 300.0
PERIOD = 60.0


@pytest.fixture(scope="module")
def soaks(dct_run, plant_fmu_path, controller_fmu_path):
    def one(level):
        return run_soak(level, DURATION, PERIOD, progress=False, plant_fmu=plant_fmu_path,
                        controller_fmu=controller_fmu_path, binary=dct_run)
    with ThreadPoolExecutor(2) as pool:
        return dict(zip((1, 0), pool.map(one, (1, 0))))


@pytest.mark.slow
@pytest.mark.parametrize("level", [1, 0])
def test_five_minutes_restored_every_minute_equal_the_uninterrupted_run(soaks, level):
    res = soaks[level]
    print(table(res))
    assert res["ok"], res["error"]
    assert res["t_end"] == DURATION and res["steps"] == 300_000
    # 88 s drives: three whole ones and the start of a fourth; restores at 60, 120, 180, 240 s
    assert [c["t_end"] for c in res["cycles"]] == [88.0, 176.0, 264.0, 300.0]
    assert res["restores"] == 4 and [c["restores"] for c in res["cycles"]] == [1, 1, 2, 0]
    # every output of both FMUs, every step, bit for bit; every restored state round-trips
    assert res["compared_per_step"] > 200
    assert res["n_diff_values"] == 0 and res["max_abs_diff"] == 0.0, res["first_diff"]
    assert res["roundtrip_mismatches"] == 0
    rss = [c["rss_kb"] for c in res["cycles"]]
    assert rss[0] > 1000 and rss[-1] - rss[0] < RSS_LIMIT_KB, rss
    # the serialized states keep their size (no warning text was added in 5 minutes)
    sizes = {tuple(c["state_bytes"]) for c in res["cycles"] if c["restores"]}
    assert len(sizes) == 1 and min(sizes.pop()) > 1000
    # the plant's energy balance over 5 minutes of driving (several MJ through the engine)
    assert res["supplied_J"] > 3e6
    assert res["residual_max_rel"] < 1e-3
    checks = verdict(res)
    assert all(ok for ok, _ in checks.values()), {k: v for k, v in checks.items() if not v[0]}


def test_the_soaks_of_both_levels_differ(soaks):
    """The level reached the plant: the reduced hydraulics take a different trajectory."""
    assert soaks[1]["supplied_J"] != soaks[0]["supplied_J"]


def good_result():
    """A soak summary that passes every check (the shape of runner/src/soak.rs's)."""
    cycle = {"cycle": 1, "t_end": 88.0, "full": True, "wall_s": 10.0, "rss_kb": 9000,
             "heap_kb": 2500, "restores": 1, "roundtrip_mismatches": 0,
             "state_bytes": [60000, 9000], "n_diff_values": 0,
             "max_abs_diff": 0.0, "first_diff": None, "supplied_J": 2e6, "residual_J": 0.1,
             "residual_max_abs_J": 0.1, "cycle_supplied_J": 2e6, "cycle_residual_J": 0.1,
             "logs": {"plant/logEvents": 2, "plant-ref/logEvents": 2,
                      "plant/logStatusWarning": 1, "plant-ref/logStatusWarning": 1}}
    cycles = []
    for k in range(10):
        c = copy.deepcopy(cycle)
        c.update(cycle=k + 1, t_end=88.0 * (k + 1), rss_kb=9000 + 100 * k,
                 supplied_J=2e6 * (k + 1))
        if k:
            c["logs"] = {"plant/logEvents": 2, "plant-ref/logEvents": 2}
        cycles.append(c)
    return {"ok": True, "error": None, "steps": 880_000, "t_end": 880.0, "wall_s": 100.0,
            "restores": 14, "roundtrip_mismatches": 0, "n_diff_values": 0, "max_abs_diff": 0.0,
            "first_diff": None, "compared_per_step": 216, "rss_start_kb": 8000,
            "supplied_J": 2e7, "residual_end_rel": 1e-8, "residual_max_rel": 2e-8,
            "residual_max_abs_J": 0.16, "messages": [], "cycles": cycles, "level": 1,
            "restore_every": 60.0, "cycle_s": 88.0}


@pytest.mark.parametrize("defect, check", [
    (lambda r: r.update(n_diff_values=3, max_abs_diff=1e-12,
                        first_diff={"t": 60.001, "name": "eng_speed"}), "bit-exact"),
    (lambda r: r.update(roundtrip_mismatches=1), "bit-exact"),
    (lambda r: r.update(restores=0), "bit-exact"),
    (lambda r: r["cycles"][-1].update(rss_kb=9000 + RSS_LIMIT_KB), "rss"),
    (lambda r: r["cycles"][2].update(state_bytes=[60000, 10100]), "state size"),
    (lambda r: r.update(residual_max_rel=1.1e-3), "energy"),
    # a warning in a later cycle, one the restores add, a category that grows per cycle
    (lambda r: r["cycles"][2]["logs"].update({"plant/logStatusWarning": 1,
                                              "plant-ref/logStatusWarning": 1}),
     "log messages"),
    (lambda r: r["cycles"][0]["logs"].update({"controller/logStatusWarning": 1}),
     "log messages"),
    (lambda r: [c["logs"].update({"plant/logEvents": 2 * k, "plant-ref/logEvents": 2 * k})
                for k, c in enumerate(r["cycles"])], "log messages"),
    (lambda r: r.update(ok=False, error="t = 61.000: plant: fmi2DoStep: Error"), "ran"),
])
def test_the_verdict_fails_on_each_defect(defect, check):
    assert all(ok for ok, _ in verdict(good_result()).values())
    r = good_result()
    defect(r)
    failed = {k for k, (ok, _) in verdict(r).items() if not ok}
    assert failed == {check}, verdict(r)


def test_events_that_vary_from_drive_to_drive_are_bounded():
    """A physical event logged 1 to 4 times a drive (the plant's Karnopp-band notice) is no
    growing count; the same counts rising by one message every other cycle are."""
    r = good_result()
    for c, n in zip(r["cycles"], (2, 4, 1, 3, 2, 4, 2, 1, 3, 2)):
        c["logs"].update({"plant/logEvents": n, "plant-ref/logEvents": n})
    assert verdict(r)["log messages"][0], verdict(r)["log messages"]
    for k, c in enumerate(r["cycles"]):
        c["logs"].update({"plant/logEvents": 2 + k // 2, "plant-ref/logEvents": 2 + k // 2})
    assert not verdict(r)["log messages"][0]


def test_the_repeated_drive_is_the_drive_again():
    drive = reference_drive()
    sc = repeated(drive, 200.0)
    assert sc["duration"] == 200.0 and len(sc["drv_pedal"]) == 3 * len(drive["drv_pedal"])
    for name in ("drv_pedal", "drv_brake", "drv_selector"):
        held = name in closed_loop.HELD
        for t in np.arange(0.0, 88.0, 0.37):
            v = closed_loop.series_value(drive[name], t, held)
            for k in (1, 2):
                if t + 88.0 * k <= 200.0:
                    assert closed_loop.series_value(sc[name], t + 88.0 * k, held) == \
                        pytest.approx(v, abs=1e-9), (name, t, k)


def test_a_logged_run_restored_every_second_is_the_uninterrupted_log(dct_run, plant_fmu_path,
                                                                      controller_fmu_path):
    """dct-run --restore-every (a request's restore_every) through a launch with its 1-2 on
    the reduced hydraulics: every column of the log bit for bit."""
    sc = {**closed_loop.LAUNCH_30, "duration": 4.0, "plant_start": closed_loop.LEVELS[0]}
    ref = run_native(sc, plant_fmu_path, controller_fmu_path)
    cut = run_native(sc, plant_fmu_path, controller_fmu_path, restore_every=1.0)
    assert ref["_error"] is None and cut["_error"] is None
    names = [n for n in ref if not n.startswith("_")]
    assert names == [n for n in cut if not n.startswith("_")]
    for n in names:
        assert np.array_equal(ref[n], cut[n]), n
    assert ref["ctl_shift_id"][-1] >= 1 and ref["veh_v"][-1] > 3.0
