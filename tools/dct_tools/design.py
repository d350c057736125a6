"""Sweep designs: the factors, their levels or ranges, and the cases they give.

A design is a TOML or JSON file::

    design = "full"          # "full" (full factorial), "lhs" (Latin hypercube), "sobol"
    samples = 16             # lhs / sobol: number of cases (sobol: a power of 2 is balanced)
    seed = 1                 # lhs / sobol: scipy.stats.qmc seed (the same seed, the same cases)
    scenario = "upshift"     # a rolling start into forced upshifts, or a scenario file path
                             # (scenarios/*.csv format, relative to the design file): a drive
    upshifts = 1             # upshift: number of successive forced upshifts from `gear`
    t_first = 0.5            # upshift: time of the first forced upshift [s]
    spacing = 1.5            # upshift: time between two forced upshifts [s]
    duration = 2.0           # [s]; default t_first + upshifts x spacing (upshift), the file's
    timeout = 600            # wall-time limit of one case [s]; past it the case is an error row

    [factors]                # a list of levels, or {min, max} (+ levels = n for "full")
    pedal = [0.2, 0.3, 0.5]
    v_kmh = { min = 15, max = 39, levels = 13 }
    "plant.clu1_mu_k" = { min = 0.11, max = 0.14 }
    "controller.ctl_adapt_enable" = [0, 1]

The upshift scenario is the rolling start of estimation-and-control §6.2 (closed_loop.rolling_start:
the plant moving at ``v_kmh`` in ``gear`` with its clutch applied, the next gear preselected),
``drv_shift_force`` holding ``gear`` and then forcing gear + 1, gear + 2, ... at t_first,
t_first + spacing, ...; so each shift happens at the case's pedal and (about) its speed, whatever
the schedule would do there. Each forced upshift is one row of the results.

Factors: ``plant.<parameter>`` / ``controller.<parameter>`` (any variable of causality
parameter of that FMU, set as a start value) and the scenario inputs of ``SCENARIO_FACTORS``.
Every level (every range end) is checked against the declared min/max of the variable it sets
in the FMU's modelDescription.xml (pedal and grade against scenario_file.RANGES) before anything
runs; anything wrong raises DesignError naming the file and the factor. Both FMUs otherwise run
at their defaults.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import closed_loop
import scenario_file

from . import CONTROLLER_FMU, PLANT_FMU

# scenario factor -> what it sets
SCENARIO_FACTORS = {
    "pedal": "accelerator pedal drv_pedal, constant from t = 0 [1] (0 ... 1)",
    "v_kmh": "initial vehicle speed of the rolling start [km/h] (plant init_speed)",
    "gear": "initial gear of the rolling start; the upshifts go from it (plant init_gear)",
    "grade": "road grade veh_grade, constant [rad] (-0.3 ... 0.3)",
    "friction_scale": "both clutches' Stribeck mu_s, mu_k, c_v x scale (clutch_friction_set 2)",
    "oil_temp_C": "initial oil, clutch-pack and surface temperature [degC] (plant init_T_oil)",
}
UPSHIFT_ONLY = ("pedal", "v_kmh", "gear")
DEFAULT_LEVELS = {"pedal": 0.3, "v_kmh": 15.0, "gear": 1}
KEYS = {"design", "samples", "seed", "scenario", "upshifts", "t_first", "spacing", "duration",
        "timeout", "step", "factors"}
KINDS = ("full", "lhs", "sobol")


class DesignError(ValueError):
    """A design that cannot run; the message names the file and the factor or key."""


@dataclass
class Factor:
    name: str
    levels: list[float] | None = None  # explicit levels
    lo: float | None = None  # or a range
    hi: float | None = None
    n: int | None = None  # number of levels of a range in a full factorial
    integer: bool = False

    def grid(self) -> list[float]:
        if self.levels is not None:
            return list(self.levels)
        vals = np.linspace(self.lo, self.hi, self.n)
        return [float(round(v)) if self.integer else float(v) for v in vals]

    def from_unit(self, u: float) -> float:
        """The value at u in [0, 1) of a space-filling design: a range maps linearly (integer
        parameters rounded), a list of levels is a categorical factor (equal shares)."""
        if self.levels is not None:
            return self.levels[min(int(u * len(self.levels)), len(self.levels) - 1)]
        v = self.lo + u * (self.hi - self.lo)
        return float(round(v)) if self.integer else float(v)

    def extremes(self) -> list[float]:
        return list(self.levels) if self.levels is not None else [self.lo, self.hi]


@dataclass
class Design:
    source: str
    kind: str
    factors: list[Factor]
    samples: int | None = None
    seed: int | None = None
    scenario: str = "upshift"
    scenario_path: Path | None = None
    upshifts: int = 1
    t_first: float = 0.5
    spacing: float = 1.5
    duration: float | None = None
    timeout: float = 600.0
    step: float = 1e-3
    raw: dict = field(default_factory=dict)

    def cases(self) -> list[dict]:
        """The cases in order: [{"case_index", "case_id", "values": {factor: value}}]."""
        if self.kind == "full":
            grids = [f.grid() for f in self.factors]
            points = [dict(zip((f.name for f in self.factors), p))
                      for p in itertools.product(*grids)]
        else:
            from scipy.stats import qmc
            d = len(self.factors)
            sampler = (qmc.LatinHypercube(d=d, seed=self.seed) if self.kind == "lhs"
                       else qmc.Sobol(d=d, scramble=True, seed=self.seed))
            u = sampler.random(self.samples)
            points = [{f.name: f.from_unit(float(x)) for f, x in zip(self.factors, row)}
                      for row in u]
        out = []
        for k, values in enumerate(points):
            sc = self.scenario_of(values)
            key = json.dumps({"scenario": closed_loop_json(sc), "step": self.step},
                             sort_keys=True)
            out.append({"case_index": k, "values": values,
                        "case_id": hashlib.sha256(key.encode()).hexdigest()[:16]})
        return out

    def scenario_of(self, values: dict) -> dict:
        """The closed_loop scenario dict of one case (factor values)."""
        v = {**DEFAULT_LEVELS, **values}
        plant, ctl = {}, {}
        if self.scenario == "upshift":
            gear = int(v["gear"])
            plant.update(closed_loop.rolling_start(float(v["v_kmh"]), gear=gear,
                                                   preselect=gear + 1))
            force = [(0.0, gear)] + [(self.t_first + k * self.spacing, gear + 1 + k)
                                     for k in range(self.upshifts)]
            # the pedal is 1 at t = 0 only: the controller takes a rolling start over in the
            # schedule's gear at the first step's pedal (sequencer: rolling engagement), which
            # at full pedal is the start gear up to its full-load upshift line; from the
            # first step on it is the case's pedal
            sc = {"duration": self.total_duration(), "drv_selector": [(0.0, 1)],
                  "drv_brake": [(0.0, 0.0)],
                  "drv_pedal": [(0.0, 1.0), (self.step, float(v["pedal"]))],
                  "drv_shift_force": force}
        else:
            sc = closed_loop.scenario_from_file(self.scenario_path)
            if self.duration is not None:
                sc["duration"] = self.duration
            sc["brake_torque_max"] = scenario_file.BRAKE_TORQUE_MAX
        if "grade" in values:
            sc["veh_grade"] = [(0.0, float(values["grade"]))]
        if "friction_scale" in values:
            plant.update(closed_loop.scaled_friction(float(values["friction_scale"])))
        if "oil_temp_C" in values:
            plant["init_T_oil"] = float(values["oil_temp_C"]) + 273.15
        for name, x in values.items():
            if name.startswith("plant."):
                plant[name[6:]] = x
            elif name.startswith("controller."):
                ctl[name[11:]] = x
        sc["plant_start"] = plant
        if ctl:
            sc["controller_start"] = ctl
        return sc

    def total_duration(self) -> float:
        if self.duration is not None:
            return self.duration
        return self.t_first + self.upshifts * self.spacing


def closed_loop_json(sc: dict) -> dict:
    from .runner import scenario_json
    return scenario_json(sc)


# ---- loading and checking -------------------------------------------------------------------
def _read(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as e:
        raise DesignError(f"{path}: cannot read the design file: {e.strerror or e}") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise DesignError(f"{path}: not a readable {kind} design: {e}") from None
    if not isinstance(data, dict):
        raise DesignError(f"{path}: the design must be a table/object of keys")
    return data


def _num(src, what, x, integer=False):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise DesignError(f"{src}: {what}: {x!r} is not a finite number")
    if integer and x != int(x):
        raise DesignError(f"{src}: {what}: {x!r} is not an integer")
    return x


class _Fmus:
    """The variables of both FMUs' modelDescription.xml, read once."""

    def __init__(self, plant_fmu, controller_fmu):
        from fmpy import read_model_description
        self.vars = {}
        for who, path in (("plant", plant_fmu), ("controller", controller_fmu)):
            try:
                md = read_model_description(str(path))
            except Exception as e:  # noqa: BLE001 - a missing or broken FMU, named
                raise DesignError(f"{path}: cannot read the FMU's modelDescription "
                                  f"(./fmu-pack first): {e}") from None
            self.vars[who] = (md.modelName, {v.name: v for v in md.modelVariables})

    def check(self, src, factor, who, name, value, parameter_only, level=None):
        """The value `value` that level `level` (default: the value) of `factor` sets on
        variable `name` of `who`, against that variable's causality, type and range."""
        level = value if level is None else level
        model, vs = self.vars[who]
        v = vs.get(name)
        if v is None:
            raise DesignError(f"{src}: factor {factor!r}: {model} has no variable {name!r}")
        if parameter_only and v.causality != "parameter":
            raise DesignError(f"{src}: factor {factor!r}: {model} {name} is an {v.causality}, "
                              f"not a parameter")
        if v.type in ("Integer", "Boolean") and value != int(value):
            raise DesignError(f"{src}: factor {factor!r}: level {level!r} sets {model} {name} "
                              f"({v.type}) = {value!r}, not an integer")
        lo = float(v.min) if v.min is not None else (0.0 if v.type == "Boolean" else -math.inf)
        hi = float(v.max) if v.max is not None else (1.0 if v.type == "Boolean" else math.inf)
        if not lo <= value <= hi:
            raise DesignError(f"{src}: factor {factor!r}: level {level!r} sets {model} {name} "
                              f"= {value!r}, outside its declared range [{v.min}, {v.max}] "
                              f"(modelDescription.xml)")

    def is_integer(self, who, name):
        v = self.vars[who][1].get(name)
        return v is not None and v.type in ("Integer", "Boolean")


def _factor(src, name, spec, kind, fmus) -> Factor:
    what = f"factor {name!r}"
    if name.startswith(("plant.", "controller.")):
        who, var = name.split(".", 1)
        integer = fmus.is_integer(who, var)
    elif name in SCENARIO_FACTORS:
        integer = name == "gear"
    else:
        known = ", ".join(SCENARIO_FACTORS)
        raise DesignError(f"{src}: unknown factor {name!r} (known: {known}; "
                          f"plant.<parameter>, controller.<parameter>)")
    if isinstance(spec, list):
        if not spec:
            raise DesignError(f"{src}: {what}: no levels")
        levels = [_num(src, what, x, integer) for x in spec]
        return Factor(name, levels=[float(x) for x in levels], integer=integer)
    if isinstance(spec, dict):
        extra = set(spec) - {"min", "max", "levels"}
        if extra or "min" not in spec or "max" not in spec:
            raise DesignError(f"{src}: {what}: a range is {{min, max}} (+ levels = n for a full "
                              f"factorial), got keys {sorted(spec)}")
        lo, hi = _num(src, what, spec["min"]), _num(src, what, spec["max"])
        if not lo < hi:
            raise DesignError(f"{src}: {what}: min {lo} is not below max {hi}")
        n = spec.get("levels")
        if kind == "full":
            if n is None or isinstance(n, bool) or not isinstance(n, int) or n < 2:
                raise DesignError(f"{src}: {what}: a range in a full factorial needs "
                                  f"levels = n >= 2")
        elif n is not None:
            raise DesignError(f"{src}: {what}: levels = n is for a full factorial; {kind} "
                              f"samples the range")
        return Factor(name, lo=float(lo), hi=float(hi), n=n, integer=integer)
    raise DesignError(f"{src}: {what}: {spec!r} is neither a list of levels nor {{min, max}}")


def _check_levels(src, design: Design, fmus: _Fmus):
    """Every level (range end) of every factor against what it sets."""
    for f in design.factors:
        if design.scenario != "upshift" and f.name in UPSHIFT_ONLY:
            raise DesignError(f"{src}: factor {f.name!r} is an input of the upshift scenario, "
                              f"not of the scenario file {design.scenario!r}")
        for x in f.extremes():
            if f.name in ("pedal", "grade"):
                lo, hi = scenario_file.RANGES["drv_pedal" if f.name == "pedal" else "veh_grade"]
                if not lo <= x <= hi:
                    raise DesignError(f"{src}: factor {f.name!r}: level {x!r} outside "
                                      f"[{lo}, {hi}]")
                continue
            if f.name.startswith(("plant.", "controller.")):
                who, var = f.name.split(".", 1)
                fmus.check(src, f.name, who, var, x, parameter_only=True)
                continue
            if f.name == "gear" and not 1 <= x <= 6 - design.upshifts:
                raise DesignError(f"{src}: factor 'gear': level {x!r}: {design.upshifts} "
                                  f"upshift(s) from it need a gear in 1 ... "
                                  f"{6 - design.upshifts}")
            if f.name == "friction_scale" and not x > 0:
                raise DesignError(f"{src}: factor 'friction_scale': level {x!r} is not > 0")
            # the start values this level implies, against the plant's declared ranges
            sc = design.scenario_of({f.name: x})
            for name, value in sc["plant_start"].items():
                fmus.check(src, f.name, "plant", name, value, parameter_only=False, level=x)


def load_design(path, plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU) -> Design:
    """Reads and checks a design file (DesignError naming what is wrong)."""
    path = Path(path)
    src = str(path)
    data = _read(path)
    unknown = set(data) - KEYS
    if unknown:
        raise DesignError(f"{src}: unknown key(s) {sorted(unknown)} (known: {sorted(KEYS)})")
    kind = data.get("design", "full")
    if kind not in KINDS:
        raise DesignError(f"{src}: design {kind!r} is none of {', '.join(KINDS)}")
    factors_raw = data.get("factors")
    if not isinstance(factors_raw, dict) or not factors_raw:
        raise DesignError(f"{src}: no [factors] table")
    fmus = _Fmus(plant_fmu, controller_fmu)
    factors = [_factor(src, n, s, kind, fmus) for n, s in factors_raw.items()]
    d = Design(source=src, kind=kind, factors=factors, raw=data)
    if kind != "full":
        d.samples = int(_num(src, "samples", data.get("samples", 0), integer=True))
        if d.samples < 1:
            raise DesignError(f"{src}: design {kind!r} needs samples = n >= 1")
        d.seed = int(_num(src, "seed", data.get("seed", 0), integer=True))
    sc = data.get("scenario", "upshift")
    if not isinstance(sc, str):
        raise DesignError(f"{src}: scenario {sc!r} is not 'upshift' or a file path")
    d.scenario = sc
    if sc != "upshift":
        p = (path.parent / sc).resolve()
        try:
            scenario_file.load_scenario(p)
        except (OSError, ValueError) as e:
            raise DesignError(f"{src}: scenario {sc!r}: {e}") from None
        d.scenario_path = p
    for key in ("t_first", "spacing", "duration", "timeout", "step"):
        if key in data:
            x = _num(src, key, data[key])
            if x <= 0:
                raise DesignError(f"{src}: {key} = {x} is not > 0")
            setattr(d, key, float(x))
    if "upshifts" in data:
        d.upshifts = int(_num(src, "upshifts", data["upshifts"], integer=True))
        if not 1 <= d.upshifts <= 5:
            raise DesignError(f"{src}: upshifts = {d.upshifts} is not in 1 ... 5")
    _check_levels(src, d, fmus)
    return d
