"""DctController through its packed FMU: the interface contract with DctPlant
(interface.md "Same-name wiring"), and the reaction to implausible inputs (the FMI layer
refuses NaN/Inf with fmi2Error and clamps out-of-range inputs with one warning; the
controller treats a sensor sitting on its range limit as a sensor fault and opens both
clutches, estimation-and-control §4.9).
"""

from __future__ import annotations

import math

import pytest

from fmi2capi import ERROR, OK, WARNING, check_one_status_line
from mdinfo import ModelDescription
from smmodel import SC, build

# interface.md, "What crosses the interface"
ACTUATORS = {
    "eng_throttle_cmd", "eng_spark_adv", "hyd_i_N215", "hyd_i_N216", "hyd_i_N217",
    "hyd_i_N218", "hyd_u_N88", "hyd_u_N89", "hyd_u_N90", "hyd_u_N91", "hyd_u_N92",
}
SENSORS = {
    "eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "hyd_p_c1", "hyd_p_c2", "hyd_p_line",
    "act_x_SF13", "act_x_SF24", "act_x_SF5N", "act_x_SF6R", "oil_T", "eng_p_man",
}
DRIVER = {"drv_pedal", "drv_brake", "drv_selector"}


@pytest.fixture(scope="module")
def mds(plant_fmu_path, controller_fmu_path):
    return (ModelDescription.from_fmu(plant_fmu_path),
            ModelDescription.from_fmu(controller_fmu_path))


def test_same_name_wiring(mds):
    """Every controller input except drv_* is a plant output of the same name, type and unit;
    every controller output that is not a ctl_/est_ diagnostic is a plant input alike."""
    plant, ctl = mds
    p_out = {v.name: v for v in plant.outputs}
    p_in = {v.name: v for v in plant.inputs}
    for v in ctl.inputs:
        if v.name.startswith("drv_"):
            continue
        assert v.name in p_out, f"controller input {v.name} is no plant output"
        pv = p_out[v.name]
        assert (v.type, v.unit) == (pv.type, pv.unit), f"{v.name}: {v.type}/{v.unit} vs plant {pv.type}/{pv.unit}"
    for v in ctl.outputs:
        if v.name.startswith(("ctl_", "est_")):
            continue
        assert v.name in p_in, f"controller output {v.name} is no plant input"
        pv = p_in[v.name]
        assert (v.type, v.unit) == (pv.type, pv.unit), f"{v.name}: {v.type}/{v.unit} vs plant {pv.type}/{pv.unit}"


def test_interface_table_is_complete(mds):
    """The controller reads exactly the sensors and drives exactly the actuators of
    interface.md, plus the driver inputs; parameters never collide with plant names."""
    plant, ctl = mds
    ins = {v.name for v in ctl.inputs}
    outs = {v.name for v in ctl.outputs if not v.name.startswith(("ctl_", "est_"))}
    assert outs == ACTUATORS
    assert SENSORS | DRIVER <= ins
    assert all(n in SENSORS or n.startswith("drv_") for n in ins), ins
    plant_names = {v.name for v in plant.variables}
    for v in ctl.variables:
        if v.causality == "parameter":
            assert v.name.startswith("ctl_") and v.name not in plant_names, v.name
    assert plant.guid != ctl.guid


def _launching(controller):
    """Controller at rest in D with 1st and 2nd engaged, engine at idle, 30 % pedal: K1 is
    being applied for the launch."""
    md = controller.md
    inst = build(controller, SC)
    by = md.by_name
    for name, value in (("act_x_SF13", 8e-3), ("act_x_SF24", 8e-3), ("act_x_SF5N", -8.5e-3),
                        ("eng_speed", 1000 * math.pi / 30), ("eng_p_man", 0.9e5),
                        ("hyd_p_line", 10e5), ("drv_pedal", 0.3)):
        assert inst.set(by[name], value) == OK
    assert inst.set(by["drv_selector"], 1) == OK
    for _ in range(400):
        assert inst.step(1e-3) == OK, inst.log
    s, i_k1 = inst.get(by["hyd_i_N215"])
    assert s == OK and i_k1 > 0.2, f"K1 not applied in the launch: {i_k1} A"
    s, phase = inst.get(by["ctl_phase"])
    assert phase % 10 == 7
    inst.clear_log()
    return inst


def test_out_of_range_sensor_opens_both_clutches(controller):
    """A sensor beyond its range: one warning (the layer clamps it onto its limit), and from
    the next step on the controller is SAFE: both clutch currents 0, fork valves off."""
    inst = _launching(controller)
    by = controller.md.by_name
    v = by["dct_w_diff"]
    assert inst.set(v, v.max + 50.0) == WARNING
    check_one_status_line(inst.log, WARNING, must_contain=["dct_w_diff"])
    inst.clear_log()
    assert inst.step(1e-3) == OK
    for name in ("hyd_i_N215", "hyd_i_N216"):
        assert inst.get(by[name]) == (OK, 0.0), name
    for name in ("hyd_u_N88", "hyd_u_N89", "hyd_u_N90", "hyd_u_N91"):
        assert inst.get(by[name]) == (OK, 0), name
    assert inst.get(by["ctl_phase"])[1] % 10 == 6
    assert inst.get(by["ctl_fault"])[1] & 256
    # a plausible value again does not re-apply the clutches by itself (SAFE is latched)
    assert inst.set(v, 0.0) == OK
    for _ in range(50):
        assert inst.step(1e-3) == OK
    assert inst.get(by["hyd_i_N215"]) == (OK, 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sensor_is_refused(controller, bad):
    """NaN/Inf: fmi2Error with one line naming the variable; the value is not stored, so no
    command is ever computed from it (the instance is in Error: only reset or free)."""
    inst = _launching(controller)
    by = controller.md.by_name
    v = by["hyd_p_c1"]
    before = inst.get(v)[1]
    assert inst.set(v, bad) == ERROR
    check_one_status_line(inst.log, ERROR, must_contain=["hyd_p_c1"])
    assert inst.get(v) == (OK, before)
    assert inst.step(1e-3) == ERROR
    # after a reset the controller starts again from its safe initial state
    assert inst.reset() == OK
    assert inst.setup(0.0) == OK and inst.enter_init() == OK and inst.exit_init() == OK
    assert inst.get(by["hyd_i_N215"]) == (OK, 0.0)
    assert inst.get(by["hyd_i_N216"]) == (OK, 0.0)
