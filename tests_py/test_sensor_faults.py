"""Sensor-fault campaign in the closed loop (issue 18 item 6, extending E13): every sensor
input of DctController (interface.md), each of stuck / +10 % / -10 % of its range / 10x its
nominal noise / a drop to 0, injected by the master (dct-run's sensor_faults) during a launch,
a power-on 1-2, a 3-2 kickdown and a 4-3 coast downshift, on the plant's default (physical)
hydraulics: 260 cases of about 1-2 s simulated each, on two dct-run --serve processes
(tools/sensor_faults.py; the same campaign writes out/sensor_faults.md in the main job).

What must hold in every case: no clutch tie-up (shift_metrics.detect_faults, the plant's
dct_tieup_fault), no engine overspeed (6500 rpm, I4), no clutch friction surface above 250 degC
(paper-based lining), no controller fault before the injection (a false positive), and a
detectable fault (tools/sensor_faults.detectable, decided on the fault-free baseline) sets the
SENSOR bit within 100 ms. After a detection the controller holds a safe gear: no shift starts,
no fork engages a new gear, and the run ends in gear or below 20 km/h — except when I6 trips
(a pressure sensor offset over its 3 bar, E13 b's SAFE).
"""

from __future__ import annotations

import subprocess

import pytest

import sensor_faults as sf
from dct_tools import ROOT

PRESSURE_BIT = 32


@pytest.fixture(scope="module")
def campaign(plant_fmu_path, controller_fmu_path):
    r = subprocess.run(["cargo", "build", "--release", "-q", "-p", "dct-runner", "--bin",
                        "dct-run"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows, info = sf.run_campaign(workers=2, plant_fmu=plant_fmu_path,
                                 controller_fmu=controller_fmu_path)
    print(f"sensor-fault campaign: {len(rows)} cases in {info['wall_s']} s")
    return rows, info


def _bad(rows, pred):
    return [(r["input"], r["fault"], r["maneuver"], r["verdict"], r["detected_ms"],
             r["safe_text"], r["max_eng_rpm"], r["max_T_surf_C"]) for r in rows if pred(r)]


def test_the_campaign_covers_every_sensor_fault_and_manoeuvre(campaign):
    rows, info = campaign
    assert len(rows) == 13 * 5 * 4
    assert {r["input"] for r in rows} == {s[0] for s in sf.SENSORS}
    assert {r["maneuver"] for r in rows} == {"launch", "upshift", "kickdown", "coast"}
    # each baseline shows its manoeuvre, fault-free
    b = info["baselines"]
    assert (1, 2) in b["upshift"]["shifts"] and (3, 2) in b["kickdown"]["shifts"]
    assert (4, 3) in b["coast"]["shifts"]
    # most faults are detectable; the stuck fork and oil sensors are not (stated per row)
    det = [r for r in rows if r["detectable"]]
    assert len(det) >= 180, len(det)
    assert not any(r["detectable"] for r in rows
                   if r["fault"] == "stuck" and r["input"].startswith(("act_x_", "oil_T")))


def test_no_false_positive_in_the_baselines_or_before_any_injection(campaign):
    rows, info = campaign
    assert all(v["ctl_fault"] == 0 and not v["tieup"] for v in info["baselines"].values()), \
        info["baselines"]
    assert not _bad(rows, lambda r: r["false_positive"])


def test_no_tie_up_overspeed_or_hot_clutch_in_any_case(campaign):
    rows, _ = campaign
    assert not _bad(rows, lambda r: r["tieup"])
    assert not _bad(rows, lambda r: r["max_eng_rpm"] > sf.OVERSPEED_RPM)
    assert not _bad(rows, lambda r: r["max_T_surf_C"] > sf.T_SURF_MAX_C)
    assert not _bad(rows, lambda r: r["verdict"].startswith("FAIL: run failed"))


def test_every_detectable_fault_sets_the_sensor_bit_within_100_ms(campaign):
    rows, _ = campaign
    late = _bad(rows, lambda r: r["detectable"] and (r["detected_ms"] is None
                                                     or r["detected_ms"] > sf.DETECT_MS))
    assert not late, late
    assert all(r["verdict"] == "pass" for r in rows), _bad(rows, lambda r: r["verdict"] != "pass")


def test_a_detected_fault_holds_a_safe_gear(campaign):
    rows, _ = campaign
    unsafe = _bad(rows, lambda r: r["safe_gear"] is False
                  and not r["other_faults"] & PRESSURE_BIT)
    assert not unsafe, unsafe
    # at speed (not the launch) the limp holds a gear in most detected cases
    held = [r for r in rows if r["maneuver"] != "launch" and r["safe_gear"]
            and "held" in r["safe_text"]]
    assert len(held) >= 150, len(held)
