"""CSV logs for the offline friction estimator (estimation-and-control.md §3, E3/E4).

Runs the scripted launch + 1->2 + 2->3 scenario of ``scenarios.py`` on the packed plant and
writes a CSV in the interface format (first column ``time``, then interface names, exactly
what ``fmpy.simulate_fmu`` writes). Sensor columns are what the estimator may read; the
ground-truth columns (``clu*_T``, ``clu*_mu_a`` ...) are appended for the tests only.
Sensor noise (E4) is added here, by the master, with a recorded seed.
"""

from __future__ import annotations

import numpy as np

from scenarios import LAUNCH_SHIFTS, drive

SENSORS = ("eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "hyd_p_c1", "hyd_p_c2",
           "hyd_p_line", "eng_p_man", "oil_T", "act_x_SF13", "act_x_SF24", "act_x_SF5N",
           "act_x_SF6R", "eng_spark_adv", "eng_throttle_cmd")
TRUTH = ("clu1_T", "clu1_T_visc", "clu1_T_cont", "clu1_mu_a", "clu1_slip", "clu1_stuck",
         "clu1_F_a", "clu1_h", "clu1_T_surf", "clu2_T", "clu2_T_visc", "clu2_T_cont",
         "clu2_mu_a", "clu2_slip", "clu2_stuck", "clu2_F_a", "clu2_h", "clu2_T_surf",
         "eng_torque_brake", "hyd_T_pump", "dct_gear_1", "dct_gear_2", "veh_v")
SPEEDS = ("eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff")
PRESSURES = ("hyd_p_c1", "hyd_p_c2")


def simulate(start_values=None, scenario=LAUNCH_SHIFTS):
    """The scenario's recorded sensor and truth signals, {name: array} with 'time'."""
    return drive(scenario, start_values=start_values, record=SENSORS + TRUTH)


def add_noise(log, seed, speed_sigma=0.5, speed_quant=0.0, pressure_sigma=0.05e5):
    """E4 sensor noise on the wired signals (speeds rad/s, pressures Pa), seeded."""
    rng = np.random.default_rng(seed)
    out = dict(log)
    for k in SPEEDS:
        x = log[k] + rng.normal(0.0, speed_sigma, log[k].shape)
        out[k] = np.round(x / speed_quant) * speed_quant if speed_quant > 0 else x
    for k in PRESSURES:
        out[k] = log[k] + rng.normal(0.0, pressure_sigma, log[k].shape)
    return out


BOOLEANS = ("clu1_stuck", "clu2_stuck")
INTEGERS = ("dct_gear_1", "dct_gear_2")


def write_csv(log, path, columns=None):
    """Writes the log with fmpy's own writer (``fmpy.util.write_csv``, what
    ``fmpy.simulate_fmu`` results are saved with): quoted names, ``time`` first, Booleans
    as True/False."""
    from fmpy.util import write_csv as fmpy_write_csv

    cols = ["time"] + [c for c in (columns or log.keys()) if c != "time"]

    def dtype(c):
        return np.bool_ if c in BOOLEANS else (np.int32 if c in INTEGERS else np.float64)

    result = np.empty(len(log["time"]), dtype=[(c, dtype(c)) for c in cols])
    for c in cols:
        result[c] = np.asarray(log[c]).astype(dtype(c))
    fmpy_write_csv(str(path), result)
