"""dist/DctDrive.ssp (fmi2-conformance CPL-01, tools/ssp.py): the SSD generated from the
plant's model description and the controller's (a synthetic one from interface.md while
dist/DctController.fmu is not packed), validated against the SSP 1.0 schema; the wiring
errors; the libcosim SSP runner on a plant-only system against fmpy; and, once both FMUs
exist, the closed loop through libcosim."""

import os
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd
from lxml import etree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import ssp  # noqa: E402
from dctsim import Sim  # noqa: E402
from scenario_file import brake_torque, load_scenario  # noqa: E402

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}

# interface.md, as a controller model description would list them
CTRL_OUT = [("eng_throttle_cmd", "Real", "rad"), ("eng_spark_adv", "Real", "deg"),
            ("hyd_i_N215", "Real", "A"), ("hyd_i_N216", "Real", "A"),
            ("hyd_i_N217", "Real", "A"), ("hyd_i_N218", "Real", "A"),
            ("hyd_u_N88", "Boolean", ""), ("hyd_u_N89", "Boolean", ""),
            ("hyd_u_N90", "Boolean", ""), ("hyd_u_N91", "Boolean", ""),
            ("hyd_u_N92", "Boolean", "")]
CTRL_IN = [("eng_speed", "Real", "rad/s"), ("dct_w_in1", "Real", "rad/s"),
           ("dct_w_in2", "Real", "rad/s"), ("dct_w_diff", "Real", "rad/s"),
           ("hyd_p_c1", "Real", "Pa"), ("hyd_p_c2", "Real", "Pa"), ("hyd_p_line", "Real", "Pa"),
           ("act_x_SF13", "Real", "m"), ("act_x_SF24", "Real", "m"),
           ("act_x_SF5N", "Real", "m"), ("act_x_SF6R", "Real", "m"), ("oil_T", "Real", "K"),
           ("eng_p_man", "Real", "Pa")]
DRV = [("drv_pedal", "Real", ""), ("drv_brake", "Real", ""), ("drv_selector", "Integer", ""),
       ("drv_tip", "Integer", ""), ("drv_shift_force", "Integer", "")]
DIAG = [("ctl_phase", "Integer", ""), ("ctl_p_cmd_K1", "Real", "Pa"),
        ("est_mu_k_K1", "Real", "")]


def synthetic_controller():
    return ([ssp.Port(n, "output", t, u) for n, t, u in CTRL_OUT + DIAG]
            + [ssp.Port(n, "input", t, u) for n, t, u in CTRL_IN + DRV])


@pytest.fixture(scope="module")
def plant_ports(plant_fmu_path):
    return ssp.ports_from_fmu(plant_fmu_path)


def write_ssd_zip(tmp_path, text):
    p = tmp_path / "x.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", text)
    return p


def test_ssd_from_the_plant_and_the_interface(plant_ports, tmp_path):
    text = ssp.build_ssd(plant_ports, synthetic_controller(), stop_time=90.0)
    path = write_ssd_zip(tmp_path, text)
    read_ssd(str(path), validate=True)  # SSP 1.0 schema (fmpy's copy of the XSD)
    root = etree.fromstring(text.encode())
    conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
              c.get("endConnector")) for c in root.iterfind(".//ssd:Connection", NS)}
    want = ({("ctrl", n, "plant", n) for n, _, _ in CTRL_OUT}
            | {("plant", n, "ctrl", n) for n, _, _ in CTRL_IN})
    assert conns == want  # 24 same-name pairs, no drv_*, no diagnostics
    plant_md = {p.name: p for p in plant_ports}
    comps = {c.get("name"): c for c in root.iterfind(".//ssd:Component", NS)}
    assert comps["plant"].get("source") == "resources/DctPlant.fmu"
    assert comps["ctrl"].get("source") == "resources/DctController.fmu"
    for comp_name, comp in comps.items():
        for con in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            name, kind = con.get("name"), con.get("kind")
            type_ = etree.QName(con[0]).localname
            if comp_name == "plant":  # kind and type exactly as in the plant's XML
                assert (kind, type_) == (plant_md[name].causality, plant_md[name].type)
    sys_conns = root.findall("ssd:System/ssd:Connectors/ssd:Connector", NS)
    assert {(c.get("name"), etree.QName(c[0]).localname) for c in sys_conns} == {
        ("drv_pedal", "Real"), ("drv_brake", "Real"), ("drv_selector", "Integer"),
        ("veh_brake_torque_cmd", "Real"), ("veh_grade", "Real")}
    assert all(c.get("kind") == "input" for c in sys_conns)
    assert root.find("ssd:DefaultExperiment", NS).get("stopTime") == "90"


def test_system_inputs_can_be_wired_for_tools_that_support_it(plant_ports, tmp_path):
    text = ssp.build_ssd(plant_ports, synthetic_controller(), wire_system_inputs=True)
    read_ssd(str(write_ssd_zip(tmp_path, text)), validate=True)
    root = etree.fromstring(text.encode())
    from_system = {(c.get("endElement"), c.get("endConnector"))
                   for c in root.iterfind(".//ssd:Connection", NS)
                   if c.get("startElement") is None}
    assert from_system == {("ctrl", "drv_pedal"), ("ctrl", "drv_brake"),
                           ("ctrl", "drv_selector"), ("plant", "veh_brake_torque_cmd"),
                           ("plant", "veh_grade")}


@pytest.mark.parametrize("mutate,fragment", [
    (lambda c: c + [ssp.Port("eng_speedx", "input", "Real", "rad/s")], "'eng_speedx'"),
    (lambda c: c + [ssp.Port("hyd_i_N299", "output", "Real", "A")], "'hyd_i_N299'"),
    (lambda c: [ssp.Port(p.name, p.causality, p.type, "rpm") if p.name == "eng_speed" else p
                for p in c], "unit 'rpm'"),
    (lambda c: [ssp.Port(p.name, p.causality, "Real") if p.name == "hyd_u_N92" else p
                for p in c], "type Real"),
    (lambda c: [p for p in c if p.name != "drv_selector"], "drv_selector"),
])
def test_wiring_errors_name_the_variable(plant_ports, mutate, fragment):
    with pytest.raises(ssp.SspError, match=fragment.replace("(", r"\(")):
        ssp.build_ssd(plant_ports, mutate(synthetic_controller()))


def test_write_ssp_needs_both_fmus(tmp_path, plant_fmu_path):
    with pytest.raises(FileNotFoundError, match="nope.fmu"):
        ssp.write_ssp(tmp_path / "a.ssp", plant_fmu_path, tmp_path / "nope.fmu")


PLANT_ONLY_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="PlantOnly" {ns}>
  <ssd:System name="Root">
    <ssd:Connectors>
      <ssd:Connector name="veh_grade" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary"
          source="resources/DctPlant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="veh_grade" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="veh_brake_torque_cmd" kind="input"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
""".format(ns=ssp.SSD_NS)


def test_libcosim_ssp_runner_on_a_plant_only_system(tmp_path, plant_fmu_path):
    """The runner loads an .ssp in libcosim, applies a scenario file (grade and brake via
    brake_torque) at every step and records by name; the vehicle, rolling at 36 km/h in
    neutral, decelerates exactly as in an fmpy run with the same inputs."""
    path = tmp_path / "plant_only.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", PLANT_ONLY_SSD)
        z.write(plant_fmu_path, "resources/DctPlant.fmu")
    scen = tmp_path / "s.csv"
    scen.write_text("time,drv_brake,veh_grade\n0,0,0\n0.3,0.2,0.05\n1,0.2,0.05\n")
    params = {"init_mode": 1, "init_gear": 0, "init_speed": 10.0}
    rec = ("veh_v", "plant.veh_grade", "veh_brake_torque_cmd")
    res, log = ssp.run_ssp_libcosim(path, stop_time=1.0, scenario=scen, record=rec,
                                    parameters={f"plant.{k}": v for k, v in params.items()})
    assert len(res["time"]) == 1000
    assert res["time"][0] == pytest.approx(1e-3) and res["time"][-1] == pytest.approx(1.0)
    s = load_scenario(scen)
    assert res["plant.veh_grade"][-1] == pytest.approx(0.05)
    assert res["veh_brake_torque_cmd"][-1] == pytest.approx(brake_torque(0.2))
    with Sim(start_values=params) as sim:
        def control(x):
            v = s.at(x.t)
            x.set(veh_grade=v["veh_grade"], veh_brake_torque_cmd=brake_torque(v["drv_brake"]))
        ref = sim.run(1.0, record=("veh_v",), control=control)
    assert np.allclose(res["veh_v"], ref["veh_v"][1:], rtol=1e-6, atol=1e-9)
    assert ref["veh_v"][-1] < 9.8  # it did decelerate (brake and grade acted)
    # the only [error] lines allowed: FMIL's known false positive on the start value of
    # `time` (MD-09; test_importers._fmil_errors checks that it is the `time` line)
    errors = [ln for ln in log.splitlines() if "[error]" in ln]
    assert all("Start attribute is required" in ln for ln in errors), errors


def test_closed_loop_ssp_in_libcosim_matches_the_fmpy_master(tmp_path, plant_fmu_path,
                                                             controller_fmu_path):
    """Both FMUs: write the SSP from the two model descriptions, check the connections are
    those of the real controller, and run the hill start through libcosim at 1 ms: every
    wired plant input follows the controller output (one communication step of delay at
    most), the vehicle leaves the hill, and the run agrees with the project's fmpy master
    (tools/closed_loop.py) on the same scenario file."""
    from closed_loop import run_closed_loop, scenario_from_file

    out = ssp.write_ssp(tmp_path / "DctDrive.ssp", plant_fmu_path, controller_fmu_path)
    read_ssd(str(out), validate=True)
    ctrl = ssp.ports_from_fmu(controller_fmu_path)
    wired = [c.name for c in ctrl if c.causality == "output"
             and not c.name.startswith(("ctl_", "est_"))]
    rec = tuple(f"{comp}.{n}" for n in wired for comp in ("ctrl", "plant")) + (
        "veh_v", "veh_x", "eng_speed")
    scenario = ssp.ROOT / "scenarios" / "hill_start.csv"
    stop = 8.0
    # the SSP as shipped: both FMUs with their defaults (the plant's physical hydraulics)
    res, _ = ssp.run_ssp_libcosim(out, stop_time=stop, scenario=scenario, record=rec)
    for n in wired:
        c, p = res[f"ctrl.{n}"], res[f"plant.{n}"]
        assert np.allclose(p[1:], c[1:]) or np.allclose(p[1:], c[:-1]), n
    assert res["veh_x"][-1] > res["veh_x"][0] + 1.0
    ref = run_closed_loop(plant_fmu_path, controller_fmu_path,
                          {**scenario_from_file(scenario), "duration": stop})
    assert ref["_error"] is None, ref["_error"]
    # both masters: fixed 1 ms, the same wiring; compare on the common time grid
    t = res["time"]
    v_ref = np.interp(t, ref["time"], ref["veh_v"])
    assert np.max(np.abs(res["veh_v"] - v_ref)) < 0.05 * max(1.0, np.max(np.abs(v_ref)))
    x_ref = np.interp(t, ref["time"], ref["veh_x"])
    assert abs(res["veh_x"][-1] - x_ref[-1]) < 0.05 * abs(x_ref[-1]) + 0.05


# the scenarios of the main job, their stop time [s] and the gear changes they make
SHIPPED_DRIVES = {"hill_start": (10.0, 2), "reference_drive": (88.0, 12)}


@pytest.mark.parametrize("drive", ["hill_start",
                                   pytest.param("reference_drive", marks=pytest.mark.slow)])
def test_ssp_as_shipped_in_libcosim_shifts_in_band(tmp_path, plant_fmu_path,
                                                   controller_fmu_path, drive):
    """The SSP as the main job ships it (dist/DctDrive.ssp, written by ssp.write_ssp from the
    two FMUs: both at their defaults, the plant's physical hydraulics) in libcosim, the hill
    start on its 10 % grade and the whole reference drive: every shift at its first command,
    every §6.4 threshold of its type's band met (shift_metrics.band_check), no fault. (The
    reference drive's 88 s take 43 s of libcosim here: its 12 shifts measured as through the
    fmpy master within 0.01 s of t_shift and 0.2 m/s³ of j_peak.)"""
    from shift_metrics import LOG_COLUMNS, analyze, band_check

    stop, n_shifts = SHIPPED_DRIVES[drive]
    out = ssp.write_ssp(tmp_path / "DctDrive.ssp", plant_fmu_path, controller_fmu_path)
    scenario = ssp.ROOT / "scenarios" / f"{drive}.csv"
    res, _ = ssp.run_ssp_libcosim(out, stop_time=stop, scenario=scenario,
                                  record=tuple(LOG_COLUMNS) + ("ctl_shift_id",))
    shifts, faults = analyze(res)
    assert len(shifts) == n_shifts, [(s.gear_from, s.gear_to) for s in shifts]
    bad = {f"{s.gear_from}-{s.gear_to} at {s.t_cmd:.2f} s":
           [k for k, ok in band_check(s).items() if not ok] for s in shifts}
    assert not any(bad.values()), bad
    assert int(res["ctl_shift_id"].max() - res["ctl_shift_id"].min()) == len(shifts)
    assert not faults, faults
    assert int(np.max(res["ctl_fault"])) == 0


# ecospy: the reference drive (item 8 of issue 18). REFERENCE_SECONDS of it in CI (the launch
# and the 1-2, 2-3 upshifts). SSP_REFERENCE_SECONDS=88 runs the whole drive (ecospy 69 s,
# libcosim 251 s here; measured on the calibration before issue 16's, per sample: a clutch
# temperature 0.12 K apart, 4e-4 relative, and one pressure transient at 87.4 s a step apart,
# gears identical, veh_v within 2.6e-4 m/s, eng_speed within 0.033 rad/s).
REFERENCE_SECONDS = float(os.environ.get("SSP_REFERENCE_SECONDS", "12"))
SOLVER_RTOL = 1e-4   # the plant's solver_rtol (DctPlant.vars)


def _tube_error(a: np.ndarray, b: np.ndarray, w: int = 1) -> np.ndarray:
    """|a_k - b_j| minimised over j in k-w .. k+w: the difference of two runs whose events may
    fall w communication steps apart."""
    e = np.abs(a - b)
    for j in range(1, w + 1):
        e[j:] = np.minimum(e[j:], np.abs(a[j:] - b[:-j]))
        e[:-j] = np.minimum(e[:-j], np.abs(a[:-j] - b[j:]))
    return e


# round-off perturbations of the reference master's run that measure the model's own spread:
# the initial oil temperature scaled by 1 + k NOISE_STEP (k = 1 .. NOISE_RUNS), as
# tools/compare_drive.py --noise does; a master's difference passes within NOISE_FACTOR times
# the largest spread (or the solver-tolerance floor)
NOISE_RUNS, NOISE_STEP, NOISE_FACTOR = 3, 1e-12, 2.0
INIT_T_OIL = 353.0  # the plant's init_T_oil start value (DctPlant.vars)


@pytest.mark.slow
def test_reference_drive_ssp_in_ecospy_matches_libcosim(tmp_path, plant_fmu_path,
                                                         controller_fmu_path):
    """CPL-01 / STEP-05: ecospy (Ecos, C++) runs DctDrive.ssp on the reference drive
    (scenarios/reference_drive.csv, the plant's reduced hydraulics hyd_level = syn_level = 0
    as parameters) and agrees with libcosim. The two masters differ: Ecos accumulates t += h
    in a double (10 s end at 9.999999999999897), libcosim counts integer nanoseconds, and the
    controller inputs they record are a communication step apart (ctrl.oil_T from the first
    step on); the closed loop's discrete decisions (a phase change, the fill pulse, a gear)
    may therefore fall a step apart, so signals are compared within a one-step tube.

    The bound is the model's own spread, not a fixed share: the libcosim run repeated with the
    initial oil temperature changed by 1e-12 relative (NOISE_RUNS times) moves the closed loop
    more than the other master does. Measured at 4a75f86 on 12 s: dct_w_in1 by 22.2 rad/s and
    clu2_T by 9.0 N.m (SF13's approach to neutral at 9.95 s leaves the controller's 1 mm band
    or not, and the 5th's move starts 32 ms apart), against ecospy's 0.13 rad/s and 0.14 N.m;
    with a fixed bound of 20 x the solver tolerance (0.76 rad/s, 0.35 N.m) a round-off change
    of the reduced level passed or failed this test at random (cbe4dda failed on dct_w_in1
    22.2; a build with another open-pack drag on clu2_T 0.355 > 0.351). So each signal passes
    within NOISE_FACTOR x its largest spread among the perturbed runs, and at least 20 x the
    plant solver's relative tolerance of its magnitude; the gears differ from libcosim's no
    more than in a perturbed run. (On the physical hydraulics, the SSP as shipped, the stiff
    valve and piston modes carry the one-step input difference into pressure transients up to
    0.5 bar apart at 9.4 s; the SSP as shipped is run through libcosim against the fmpy master
    by test_closed_loop_ssp_in_libcosim_matches_the_fmpy_master.)"""
    out = ssp.write_ssp(tmp_path / "DctDrive.ssp", plant_fmu_path, controller_fmu_path)
    scenario = ssp.ROOT / "scenarios" / "reference_drive.csv"
    rec = ("veh_v", "veh_x", "eng_speed", "dct_w_in1", "dct_w_in2", "hyd_p_c1", "hyd_p_c2",
           "clu1_T", "clu2_T", "ctrl.hyd_i_N215", "ctrl.hyd_i_N216", "ctrl.eng_throttle_cmd",
           "ctrl.ctl_gear_cur", "dct_gear_1", "dct_gear_2")
    level = {"plant.hyd_level": 0, "plant.syn_level": 0}
    kw = dict(stop_time=REFERENCE_SECONDS, scenario=scenario, record=rec)
    ref, _ = ssp.run_ssp_libcosim(out, parameters=level, **kw)
    eco, _ = ssp.run_ssp_ecospy(out, parameters=level, **kw)
    noise = [ssp.run_ssp_libcosim(
        out, parameters={**level, "plant.init_T_oil": INIT_T_OIL * (1.0 + k * NOISE_STEP)},
        **kw)[0] for k in range(1, NOISE_RUNS + 1)]
    n = int(round(REFERENCE_SECONDS / 1e-3))
    assert len(eco["time"]) == len(ref["time"]) == n
    assert np.max(np.abs(eco["time"] - ref["time"])) < 1e-9 * REFERENCE_SECONDS
    gears = ("ctrl.ctl_gear_cur", "dct_gear_1", "dct_gear_2")
    for name in rec:
        a, b = eco[name], ref[name]
        assert np.all(np.isfinite(a)), name
        if name in gears:
            continue
        spread = max(float(np.max(_tube_error(r[name], b))) for r in noise)
        floor = 20.0 * SOLVER_RTOL * max(1.0, float(np.max(np.abs(b))))
        tol = max(floor, NOISE_FACTOR * spread)
        err = float(np.max(_tube_error(a, b)))
        assert err <= tol, (f"{name}: ecospy vs libcosim differ by {err:g} (> {tol:g}; "
                            f"round-off spread {spread:g})")
    # (the gears within two steps: a dog's release or engagement is the plant's own event at a
    # fork travel, which a fork command a step late crosses in the step after the one the other
    # master's did, or the one after that: 3rd out at 9.979 against 9.981 s on a build whose
    # neutral band is 1.5 mm)
    for name in gears:
        spread = max(float(np.max(_tube_error(r[name], ref[name], 2))) for r in noise)
        assert np.max(_tube_error(eco[name], ref[name], 2)) <= spread, name
    assert ref["ctrl.ctl_gear_cur"].max() >= 3, "the drive did not reach 3rd gear"
    assert ref["veh_v"][-1] > 5.0
