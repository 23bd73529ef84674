"""Evaluate an FMU's equations at a chosen state (Model Exchange through fmpy), for tests that
compare a generated model with its numpy mirror at the same state."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Model


class Probe:
    """One instantiated ME FMU: set parameters once, then :meth:`at` a state (state name -> value,
    the others zero), reading any variables (outputs and locals) by name."""

    def __init__(self, path: Path, parameters: dict | None = None, inputs: dict | None = None):
        self.md = read_model_description(str(path))
        self._dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.states = [d.variable.derivative.name for d in self.md.derivatives]
        self.fmu = FMU3Model(guid=self.md.instantiationToken, unzipDirectory=self._dir,
                             modelIdentifier=self.md.modelExchange.modelIdentifier, instanceName="probe")
        self.fmu.instantiate()
        self.fmu.enterInitializationMode()
        values = {**(parameters or {}), **(inputs or {})}
        if values:
            self.fmu.setFloat64([self.vr[k] for k in values], [float(v) for v in values.values()])
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()

    def at(self, state: dict[str, float], names: list[str]) -> np.ndarray:
        x = (ctypes.c_double * len(self.states))(*(float(state.get(n, 0.0)) for n in self.states))
        self.fmu.setContinuousStates(x, len(self.states))
        return np.array(self.fmu.getFloat64([self.vr[n] for n in names]))

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()

    def __enter__(self) -> "Probe":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
