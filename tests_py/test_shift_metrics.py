"""Shift detection and §6.1 metrics (tools/shift_metrics.py): on synthetic logs with known
answers, and on the plant's scripted launch and 1->2 upshift through the valve currents."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import shift_metrics as sm  # noqa: E402
from scenarios import LAUNCH_UPSHIFT_CURRENTS, drive  # noqa: E402

R1, R2 = 3.462 * 4.058, 2.050 * 4.058
RPM = math.pi / 30


# ---- filter and jerk -----------------------------------------------------------------------
def test_butterworth_coefficients():
    """scipy.signal.butter(2, 20, fs=1000) (published values), and the single-pass gain
    1/sqrt(2) at the cut-off and 1 at DC."""
    b, a = sm.butter2_lowpass(20.0, 1000.0)
    assert b == pytest.approx([0.00362168, 0.00724336, 0.00362168], rel=1e-5)
    assert a == pytest.approx([1.0, -1.82269493, 0.83718165], rel=1e-7)
    z = np.exp(1j * 2 * math.pi * 20.0 / 1000.0)
    h = np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)
    assert abs(h) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert b.sum() / a.sum() == pytest.approx(1.0, rel=1e-12)


def test_jerk_of_a_slow_sine_and_a_ramp():
    """a = A sin(2 pi f t) at 1 Hz: jerk = 2 pi f A cos(...) (zero-phase filter: no lag, the
    20 Hz double pass attenuates 1 Hz by (1/20)^4); a ramp k t gives jerk k everywhere."""
    t = np.arange(0.0, 3.0, 1e-3)
    a = 2.0 * np.sin(2 * math.pi * t)
    a_f, j = sm.jerk(t, a)
    inner = (t > 0.2) & (t < 2.8)
    assert np.max(np.abs(a_f - a)[inner]) < 2e-3
    assert np.max(np.abs(j - 4 * math.pi * np.cos(2 * math.pi * t))[inner]) < 0.02
    _, j = sm.jerk(t, 3.0 * t + 1.0)
    assert np.max(np.abs(j - 3.0)) < 1e-4  # odd-reflection padding: exact up to start-up


def test_filter_removes_a_100hz_ripple():
    t = np.arange(0.0, 2.0, 1e-3)
    a_f, _ = sm.jerk(t, 1.0 + 0.5 * np.sin(2 * math.pi * 100 * t))
    # double pass at 100 Hz: |H|^2 = 1/(1 + (tan(pi/10)/tan(pi/50))^4) = 1.4e-3
    assert np.max(np.abs(a_f - 1.0)[(t > 0.2) & (t < 1.8)]) < 0.5 * 1.5e-3


# ---- synthetic shift -----------------------------------------------------------------------
def synthetic_upshift(tieup=False, slip_ref_offset=2.0, dt=1e-3):
    """Power-on 1->2 upshift at constant output speed ww = 20 rad/s:
    torque phase 0.9..1.0 s (T2 0 -> 120 N.m linearly, T1 120 -> 0, K1 locked),
    flare: engine +5 rad/s above R1 ww at 1.0..1.05 s, then the inertia phase to 1.3 s
    (engine linearly down to R2 ww, T2 = 120 N.m), K2 locked from 1.3 s.
    Axle torque: 600 before, linear dip from 0.91 s to 400 at 1.0 s, 700 in the inertia phase,
    500 after 1.3 s."""
    t = np.arange(0.0, 2.5 + dt / 2, dt)
    ww = np.full_like(t, 20.0)
    w1, w2 = R1 * ww, R2 * ww
    we = w1.copy()
    fl = (t >= 1.0) & (t < 1.05)
    we[fl] = w1[fl] + 5.0 * np.sin(math.pi * (t[fl] - 1.0) / 0.05)
    ip = (t >= 1.05) & (t < 1.3)
    we[ip] = w1[ip] + (w2[ip] - w1[ip]) * (t[ip] - 1.05) / 0.25
    we[t >= 1.3] = w2[t >= 1.3]
    T2 = np.interp(t, [0, 0.9, 1.0, 1.3, 2.5], [1.0, 1.0, 120.0, 120.0, 120.0])
    T1 = np.interp(t, [0, 0.9, 1.0, 2.5], [120.0, 120.0, 0.0, 0.0])
    if tieup:  # K1 is dragged negative while K2 takes over: 1.00..1.06 s at -60 N.m
        T1[(t >= 1.0) & (t < 1.06)] = -60.0
    s1 = t < 1.0
    s2 = t >= 1.3
    tax = np.interp(t, [0, 0.91, 1.0, 1.0001, 1.3, 1.3001, 2.5],
                    [600, 600, 400, 700, 700, 500, 500])
    log = {"time": t, "eng_speed": we, "dct_w_in1": w1, "dct_w_in2": w2, "dct_w_diff": ww,
           "dct_gear_1": np.ones_like(t), "dct_gear_2": np.full_like(t, 2.0),
           "clu1_T": T1, "clu2_T": T2, "clu1_stuck": s1.astype(float),
           "clu2_stuck": s2.astype(float), "veh_a": tax / 1000.0, "dct_T_halfshaft": tax,
           "ctl_slip_ref": (we - w2) - slip_ref_offset}
    return log


def test_synthetic_upshift_known_answers():
    log = synthetic_upshift()
    shifts = sm.detect_shifts(log)
    assert len(shifts) == 1
    s = shifts[0]
    dt = 1e-3
    assert (s.gear_from, s.gear_to, s.kind, s.power_on) == (1, 2, "up", True)
    assert (s.clutch_off, s.clutch_on) == (1, 2)
    assert s.t_lock == pytest.approx(1.3, abs=dt)
    # T2 passes 10 N.m at 0.9 + 0.1 * 9/119
    t10 = 0.9 + 0.1 * 9 / 119
    assert s.t_start == pytest.approx(t10, abs=1.5 * dt)
    assert s.t_cmd_source == "t_start" and s.phase_source == "signals"
    assert s.t_tp == pytest.approx(1.0 - t10, abs=1.5 * dt)
    assert s.t_ip_start == pytest.approx(1.0, abs=dt)
    assert s.t_ip == pytest.approx(0.3, abs=dt)
    assert s.t_shift == pytest.approx(1.3 - t10, abs=1.5 * dt)
    assert s.T_ax_pre == pytest.approx(600.0, rel=1e-6)
    assert s.T_ax_post == pytest.approx(500.0, rel=1e-6)
    assert s.D == pytest.approx(200 / 600, rel=1e-3)
    assert s.D_excess == pytest.approx((R2 / R1 * 600 - 400) / 600, rel=1e-3)
    assert s.O == pytest.approx(200 / 500, rel=1e-3)
    assert s.F_rpm == pytest.approx(5.0 / RPM, rel=1e-3)
    # E_on: torque phase: T2 ramp x slip (R1-R2) ww; flare: 120 x (we - w2);
    # inertia: 120 x linear slip from (R1-R2) ww to 0 over 0.25 s
    dw0 = (R1 - R2) * 20.0
    e_tp = 0.5 * (10 + 120) * (1.0 - t10) * dw0
    e_flare = 120 * (dw0 * 0.05 + 5.0 * 0.05 * 2 / math.pi)
    e_ip = 120 * 0.5 * dw0 * 0.25
    assert s.E_on == pytest.approx(e_tp + e_flare + e_ip, rel=5e-3)
    assert s.E_off == pytest.approx(0.0, abs=1e-9)  # K1 locked while it carries torque
    assert s.e_rms == pytest.approx(2.0, rel=1e-6)
    assert s.e_max == pytest.approx(2.0, rel=1e-6)
    assert s.e_rms_rel == pytest.approx(2.0 / dw0, rel=1e-3)
    assert s.slip_rate_lock == pytest.approx(dw0 / 0.25, rel=1e-3)
    assert s.post_lock_p2p == pytest.approx(200.0, rel=1e-3)  # 700 at t_lock -> 500
    assert not s.tieup and s.faults == []
    assert sm.detect_faults(log) == []


def test_synthetic_tieup_is_detected():
    log = synthetic_upshift(tieup=True)
    faults = sm.detect_faults(log)
    assert len(faults) == 1
    f = faults[0]
    assert f.kind == "tieup" and "opposed" in f.detail
    assert f.t_begin == pytest.approx(1.0, abs=1.5e-3)
    assert f.t_end == pytest.approx(1.059, abs=1.5e-3)
    s = sm.detect_shifts(log)[0]
    assert s.tieup and s.E_off > 0


def test_both_locked_on_different_gears_is_a_tieup():
    log = synthetic_upshift()
    log["clu2_stuck"] = np.where((log["time"] > 0.5) & (log["time"] < 0.6), 1.0,
                                 log["clu2_stuck"])
    kinds = [(f.kind, f.detail) for f in sm.detect_faults(log)]
    assert ("tieup", "both clutches locked on different gears") in kinds


def test_gear_change_on_a_loaded_shaft_is_an_interlock_fault():
    log = synthetic_upshift()
    g1 = log["dct_gear_1"].copy()
    g1[log["time"] > 0.5] = 3.0  # shaft 1 changes gear while K1 carries 120 N.m
    log["dct_gear_1"] = g1
    faults = sm.detect_faults(log)
    assert any(f.kind == "interlock" and "shaft 1" in f.detail
               and f.t_begin == pytest.approx(0.501, abs=1.5e-3) for f in faults)


def test_controller_phase_and_command_columns_are_used():
    log = synthetic_upshift()
    t = log["time"]
    log["ctl_gear_tgt"] = np.where(t >= 0.7, 2.0, 1.0)
    log["ctl_phase"] = np.select([t < 0.75, t < 0.9, t < 1.0, t < 1.3, t < 1.35],
                                 [10, 1, 2, 3, 4], 0).astype(float)
    s = sm.detect_shifts(log)[0]
    assert s.t_cmd == pytest.approx(0.7, abs=1e-9) and s.t_cmd_source == "ctl_gear_tgt"
    assert s.phase_source == "ctl_phase"
    assert s.t_tp == pytest.approx(0.1, abs=1.5e-3)
    assert s.t_ip == pytest.approx(0.3, abs=1.5e-3)
    assert s.t_lat == pytest.approx(0.05, abs=1.5e-3)
    assert s.t_shift == pytest.approx(0.6, abs=1.5e-3)


def test_a_take_up_by_the_launch_control_is_not_a_shift():
    """The same gear change with the launch control (ctl_phase 7, or 17 while a fork moves)
    between the off-going lock's end and the on-coming lock: a launch, not a shift; with the
    shift phases instead it is the one shift."""
    log = synthetic_upshift()
    t = log["time"]
    log["ctl_gear_tgt"] = np.where(t >= 0.7, 2.0, 1.0)
    shifting = np.select([t < 0.75, t < 0.9, t < 1.0, t < 1.3, t < 1.35],
                         [0, 1, 2, 3, 4], 0).astype(float)
    launching = np.where((t >= 1.0) & (t < 1.3), np.where(t < 1.1, 17.0, 7.0), 0.0)
    assert len(sm.detect_shifts({**log, "ctl_phase": shifting})) == 1
    assert sm.detect_shifts({**log, "ctl_phase": launching}) == []


def test_analyze_and_log_columns():
    log = synthetic_upshift()
    shifts, faults = sm.analyze(log)
    assert len(shifts) == 1 and faults == []
    # LOG_COLUMNS covers every column the metrics read from this log
    assert set(log) - {"time"} <= set(sm.LOG_COLUMNS)


def test_missing_column_is_named():
    log = synthetic_upshift()
    del log["veh_a"]
    with pytest.raises(sm.LogError, match="veh_a"):
        sm.detect_shifts(log)


def test_report_and_plot(tmp_path):
    log = synthetic_upshift()
    shifts = sm.detect_shifts(log)
    text = sm.report(shifts)
    lines = text.strip().splitlines()
    assert len(lines) == 3 and lines[2].startswith("| 1→2 (up, power-on)")
    assert "n/a" not in lines[2]  # every metric applies to this shift
    assert "(no shifts)" in sm.report([])
    png = sm.plot_drive(log, shifts, tmp_path / "drive.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_load_log_roundtrip(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text('"time","eng_speed"\n0,1.5\n0.001,2.5\n')
    log = sm.load_log(p)
    assert list(log) == ["time", "eng_speed"] and log["eng_speed"][1] == 2.5


# ---- the plant's scripted launch and 1->2 upshift ------------------------------------------
NAMES = ("eng_speed", "dct_w_diff", "dct_w_in1", "dct_w_in2", "clu1_stuck", "clu2_stuck",
         "clu1_T", "clu2_T", "veh_a", "veh_v", "dct_T_halfshaft", "dct_gear_1", "dct_gear_2",
         "dct_tieup_fault", "E_clutch1", "E_clutch2")


@pytest.fixture(scope="module")
def scripted():
    return drive(LAUNCH_UPSHIFT_CURRENTS, record=NAMES)


def test_scripted_upshift_metrics(scripted):
    """One 1->2 power-on upshift (the launch lock is not a shift), no tie-up and no interlock
    fault; the clutch energies equal the plant's own dissipation integrals E_clutch1/2 over
    the window (2 %); the script releases K1 before K2 takes torque, so the engine flares
    above R1 w_d and K2 then locks hard (large jerk)."""
    r = scripted
    shifts = sm.detect_shifts(r)
    assert [(s.gear_from, s.gear_to) for s in shifts] == [(1, 2)]
    s = shifts[0]
    t = r["time"]
    # K2 stuck from t_lock on (the plant's flag), K1 stuck before t_start
    k = np.searchsorted(t, s.t_lock)
    assert r["clu2_stuck"][k:k + 500].all() and not r["clu2_stuck"][k - 1]
    assert 2.7 < s.t_start < s.t_lock < 3.3
    assert r["clu1_stuck"][np.searchsorted(t, s.t_start) - 1]
    assert s.kind == "up" and s.power_on
    assert 0.05 < s.t_shift < 0.5
    for c, e in ((1, s.E_off), (2, s.E_on)):
        i0, i1 = np.searchsorted(t, s.t_cmd), np.searchsorted(t, s.t_end)
        plant = r[f"E_clutch{c}"][i1] - r[f"E_clutch{c}"][i0]
        assert e == pytest.approx(plant, rel=0.02)
    assert 20.0 < s.F_rpm < 500.0
    assert s.j_peak > 30.0 and s.j_peak >= s.j_rms
    assert s.T_ax_pre > 0 and s.T_ax_post > 0
    assert not s.tieup and s.faults == []
    assert sm.detect_faults(r) == []


def test_band_check_thresholds_and_nan():
    """§6.4 nominal band: each threshold passes inside, fails just outside; NaN fails."""
    base = dict(gear_from=1, gear_to=2, kind="up", power_on=True, clutch_off=1, clutch_on=2,
                t_cmd=0.0, t_cmd_source="ctl_gear_tgt", t_start=0.2, t_ip_start=0.35,
                t_lock=0.7, t_end=1.2, phase_source="ctl_phase", t_shift=0.7, t_tp=0.15,
                t_ip=0.35, j_peak=9.9, D_excess=0.05, O=0.1, F_rpm=5.0, e_rms_rel=0.04,
                slip_rate_lock=80.0, post_lock_p2p=100.0, T_ax_post=1000.0)
    ok = sm.band_check(sm.Shift(**base))
    assert all(ok.values()), ok
    for name, bad in (("t_tp", 0.09), ("t_tp", 0.26), ("t_ip", 0.51), ("t_shift", 0.81),
                      ("j_peak", 10.1), ("D_excess", 0.11), ("O", 0.16), ("F_rpm", 31.0),
                      ("e_rms_rel", 0.051), ("slip_rate_lock", 101.0), ("j_peak", math.nan)):
        res = sm.band_check(sm.Shift(**{**base, name: bad}))
        assert not res[name] and sum(not v for v in res.values()) == 1, (name, bad, res)
    res = sm.band_check(sm.Shift(**{**base, "post_lock_p2p": 201.0}))
    assert not res["post_lock_rel"]
    res = sm.band_check(sm.Shift(**{**base, "tieup": True, "faults": ["tieup:x@0.3"]}))
    assert not res["tieup"] and not res["faults"]


def test_band_of_each_shift_type():
    """§6.4 every shift type: a power-on downshift allows 15 m/s3, 0.8 s and 50 rpm of engine
    overshoot over the target speed; a coast shift 10 m/s3 and 30 rpm (no time bound)."""
    base = dict(gear_from=6, gear_to=3, kind="down", power_on=True, clutch_off=2, clutch_on=1,
                t_cmd=0.0, t_cmd_source="ctl_gear_tgt", t_start=0.2, t_ip_start=0.2,
                t_lock=0.7, t_end=1.2, phase_source="ctl_phase", t_shift=0.7, j_peak=14.9,
                F_rpm=49.0)
    s = sm.Shift(**base)
    assert sm.shift_type(s) == "power-on down" and all(sm.band_check(s).values())
    for name, bad in (("t_shift", 0.81), ("j_peak", 15.1), ("F_rpm", 51.0)):
        res = sm.band_check(sm.Shift(**{**base, name: bad}))
        assert not res[name] and sum(not v for v in res.values()) == 1, (name, res)
    for kind in ("up", "down"):
        c = sm.Shift(**{**base, "kind": kind, "power_on": False, "j_peak": 9.9,
                        "F_rpm": 29.0, "t_shift": 2.0})
        assert sm.shift_type(c) == f"coast {kind}" and all(sm.band_check(c).values())
        assert not sm.band_check(sm.Shift(**{**c.as_dict(), "j_peak": 10.1}))["j_peak"]
        assert not sm.band_check(sm.Shift(**{**c.as_dict(), "F_rpm": 31.0}))["F_rpm"]


def test_downshift_flare_ends_when_the_new_gear_stops_driving():
    """A coast 2->1 downshift (inertia phase 1.0..1.3 s, the engine pulled up to R1 ww with an
    overshoot of 3 rad/s at 1.32 s) whose 1st-gear clutch opens again at 1.6 s, the vehicle
    braked below 1st gear's idle speed (the fall-back to creep): F is the 3 rad/s overshoot
    (28.6 rpm), not the idling engine above R1 ww after the release."""
    dt = 1e-3
    t = np.arange(0.0, 2.5 + dt / 2, dt)
    ww = np.interp(t, [0.0, 2.5], [8.0, 4.0])
    w1, w2 = R1 * ww, R2 * ww
    we = w2.copy()
    ip = (t >= 1.0) & (t < 1.3)
    we[ip] = w2[ip] + (w1[ip] - w2[ip]) * (t[ip] - 1.0) / 0.3
    after = t >= 1.3
    we[after] = w1[after]
    bump = (t >= 1.3) & (t < 1.34)
    we[bump] += 3.0 * np.sin(math.pi * (t[bump] - 1.3) / 0.04)
    rel = t >= 1.6
    we[rel] = np.maximum(w1[rel], 80.0)  # released: the engine idles at 80 rad/s
    s2, s1 = t < 1.0, (t >= 1.3) & (t < 1.6)
    T2 = np.where(t < 1.0, -15.0, 0.0)
    T1 = np.where(ip, -40.0, np.where(s1, -15.0, 0.0))
    tax = np.where(t < 1.0, -120.0, np.where(s1, -200.0, -60.0))
    log = {"time": t, "eng_speed": we, "dct_w_in1": w1, "dct_w_in2": w2, "dct_w_diff": ww,
           "dct_gear_1": np.ones_like(t), "dct_gear_2": np.full_like(t, 2.0),
           "clu1_T": T1, "clu2_T": T2, "clu1_stuck": s1.astype(float),
           "clu2_stuck": s2.astype(float), "veh_a": tax / 1000.0, "dct_T_halfshaft": tax}
    assert np.max((we - R1 * ww)[rel]) > 20.0  # the idling engine is far above R1 ww there
    (s,) = sm.detect_shifts(log)
    assert (s.gear_from, s.gear_to, s.kind, s.power_on) == (2, 1, "down", False)
    assert s.F_rpm == pytest.approx(3.0 / RPM, rel=1e-3)
    assert sm.shift_type(s) == "coast down"
