"""A small fmpy master: one FMU instance driven step by step (tests, main job, bench).

The tests of plant-model.md §10 need closed loops in the master (a throttle trim, a
brake-torque schedule) and exact control of when inputs change, so they use this thin
wrapper around ``fmpy.fmi2.FMU2Slave`` instead of ``simulate_fmu``.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi1 import calloc, free

DIST = Path(__file__).resolve().parent.parent / "dist"  # repo/dist
PLANT_FMU = DIST / "DctPlant.fmu"

DEG = math.pi / 180.0
RPM = math.pi / 30.0
KMH = 1.0 / 3.6


class Sim:
    """One co-simulation instance with named get/set and a recording loop."""

    def __init__(self, fmu_path=PLANT_FMU, start_values=None, step=1e-3, name="plant"):
        self.path = Path(fmu_path)
        self.md = read_model_description(str(self.path))
        self.unzip = extract(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        # Our own callbacks: fmpy's default logger goes through a process-global proxy that
        # simulate_fmu(logger=...) re-points at a temporary Python callable, which later
        # default users then call after it was freed (a crash). DctPlant passes fully
        # formatted messages (no variadic arguments), so a plain ctypes logger is exact.
        self.log = []
        self._logger = fmi2CallbackLoggerTYPE(self._log_message)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu.instantiate(callbacks=self._callbacks)
        self.h = step
        self.t = 0.0
        self._t_base = 0.0  # time of the last non-default step
        self._n = 0  # default steps since _t_base (time = base + n*h, no drift)
        self.set(**(start_values or {}))
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def _log_message(self, env, instance, status, category, message):
        self.log.append((status, (category or b"").decode(), (message or b"").decode()))

    # -- variable access -------------------------------------------------------
    def _split(self, names):
        groups = {"Real": [], "Integer": [], "Boolean": []}
        for n in names:
            v = self.vars[n]
            groups[v.type].append(v.valueReference)
        return groups

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                raise TypeError(f"{name}: unsupported type {v.type}")

    def get(self, name):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        return bool(self.fmu.getBoolean([v.valueReference])[0])

    def get_many(self, names):
        return [self.get(n) for n in names]

    # -- stepping ----------------------------------------------------------------
    def step(self, h=None):
        h = self.h if h is None else h
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        if h == self.h:
            self._n += 1
            self.t = self._t_base + self._n * self.h
        else:
            self._t_base, self._n = self.t + h, 0
            self.t = self._t_base

    def run(self, duration, record=(), control=None):
        """Steps for ``duration`` seconds; returns {name: array} with 'time' first.

        ``control(sim)``, if given, is called before every step (inputs for the step).
        """
        n_steps = int(round(duration / self.h))
        out = {k: np.empty(n_steps + 1) for k in ("time", *record)}
        out["time"][0] = self.t
        for k in record:
            out[k][0] = self.get(k)
        for j in range(1, n_steps + 1):
            if control is not None:
                control(self)
            self.step()
            out["time"][j] = self.t
            for k in record:
                out[k][j] = self.get(k)
        return out

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzip, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
