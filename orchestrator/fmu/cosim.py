"""Co-simulation core: FMI 3.0 FMUs driven from Python through fmpy.

Follows pinocchio's model/data split: :class:`FMUModel` is the static, validated description of an
FMU file (variables, units, limits); :class:`CoSimulation` is one running Co-Simulation instance
stepped by the orchestrator with inputs per communication step, logging every step. Model Exchange
runs go through fmpy's CVode driver (:func:`simulate_me`), for open-loop checks against CS.
"""

from __future__ import annotations

import math
import shutil
import zipfile
from dataclasses import dataclass, field
from difflib import get_close_matches
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import pandas as pd

from ..errors import FMUError, InputError
from ..files import scratch_dir
from ..units import to_unit


@dataclass(frozen=True)
class Variable:
    """One scalar Float64 variable of an FMU."""

    name: str
    value_reference: int
    causality: str
    variability: str
    unit: str
    start: float | None
    min: float | None
    max: float | None
    description: str


@dataclass
class FMUModel:
    """A validated FMU on disk: its model description and variables by name."""

    path: Path
    model_name: str
    variables: dict[str, Variable]
    default_step: float | None
    _description: object = field(repr=False)

    @classmethod
    def load(cls, path: str | Path) -> "FMUModel":
        """Read and validate ``path`` (fmpy's schema and structure checks); raise FMUError if unusable."""
        from fmpy import read_model_description

        path = Path(path)
        if not path.is_file():
            raise FMUError(f"{path}: FMU file not found")
        if not zipfile.is_zipfile(path):
            raise FMUError(f"{path}: not an FMU (not a zip archive)")
        version = _fmi_version(path)
        if not version.startswith("3."):
            raise FMUError(f"{path}: an FMI {version} FMU (fmiVersion in modelDescription.xml); expected FMI 3.0")
        try:
            md = read_model_description(str(path), validate=True)
        except Exception as exc:  # fmpy raises plain Exception with the validation problems, one per line
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            first = next((ln for ln in lines if not ln.lower().startswith("failed to validate")), lines[0] if lines else "")
            more = f" (and {len(lines) - 1} more lines)" if len(lines) > 1 else ""
            raise FMUError(f"{path}: invalid modelDescription.xml: {first}{more}") from None
        if not md.fmiVersion.startswith("3."):
            raise FMUError(f"{path}: FMI {md.fmiVersion} FMU, expected FMI 3.0")
        units = {u.name: u for u in (md.unitDefinitions or [])}
        del units  # unit definitions are informative; variables carry the unit string we check against
        variables = {}
        for v in md.modelVariables:
            if v.type not in ("Float64", "Real"):
                continue
            variables[v.name] = Variable(
                name=v.name,
                value_reference=v.valueReference,
                causality=v.causality,
                variability=v.variability,
                unit=(v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""),
                start=_float_or_none(v.start),
                min=_float_or_none(v.min),
                max=_float_or_none(v.max),
                description=v.description or "",
            )
        step = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
        return cls(path, md.modelName, variables, _float_or_none(step), md)

    @property
    def description(self):
        """fmpy's ModelDescription."""
        return self._description

    def names(self, causality: str | None = None) -> list[str]:
        return [n for n, v in self.variables.items() if causality is None or v.causality == causality]

    def variable(self, name: str) -> Variable:
        """The variable called ``name``; FMUError with the nearest names if there is none."""
        try:
            return self.variables[name]
        except KeyError:
            near = get_close_matches(name, self.variables, n=3)
            hint = f"; did you mean {', '.join(near)}?" if near else ""
            raise FMUError(f"{self.path.name}: no variable {name!r}{hint}") from None

    def check_parameters(self, values: Mapping[str, object], *, source: str | None = None) -> dict[str, float]:
        """Convert user values to the FMU's declared units and check them against min/max.

        Values may be numbers (already in the declared unit), 'value unit' strings or (value, unit)
        pairs. Bounds are the model's ``min``/``max``; a parameter whose max is 0.5 (Poisson's ratio)
        must be strictly below it, since nu = 0.5 makes eq. 7 and the material incompressible.
        """
        checked = {}
        for name, raw in values.items():
            var = self.variable(name)
            if var.causality not in ("parameter", "input"):
                raise FMUError(f"{self.path.name}: {name!r} is a {var.causality} variable and cannot be set")
            value = to_unit(raw, var.unit, name=name, source=source)
            if not math.isfinite(value):
                raise InputError(f"must be finite, got {value}", source=source, field=name)
            unit = "" if var.unit in (None, "", "1") else f" {var.unit}"
            if var.min is not None and var.min == 0 and value == 0 and unit:
                raise InputError(f"must be > 0{unit}, got {value:g}", source=source, field=name)
            if var.min is not None and value < var.min:
                raise InputError(f"must be >= {var.min:g}{unit}, got {value:g}", source=source, field=name)
            if var.max is not None and var.max == 0.5 and value >= 0.5:
                raise InputError(f"must be < 0.5{unit}, got {value:g}", source=source, field=name)
            if var.max is not None and value > var.max:
                raise InputError(f"must be <= {var.max:g}{unit}, got {value:g}", source=source, field=name)
            checked[name] = value
        return checked


def _fmi_version(path: Path) -> str:
    """The ``fmiVersion`` attribute of the FMU's modelDescription.xml; FMUError if unreadable."""
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except KeyError:
        raise FMUError(f"{path}: not an FMU (no modelDescription.xml in the archive)") from None
    except ET.ParseError as exc:
        raise FMUError(f"{path}: modelDescription.xml is not well-formed XML ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise FMUError(f"{path}: cannot read the archive ({exc})") from None
    return str(root.get("fmiVersion", "(none)"))


def _float_or_none(x) -> float | None:
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


class CoSimulation:
    """One FMI 3.0 Co-Simulation instance, stepped with inputs per communication step.

    Every step is logged (time, inputs, outputs); :meth:`trace` returns the log as a DataFrame.
    Use as a context manager so the instance is always freed.
    """

    def __init__(self, model: FMUModel, parameters: Mapping[str, object] | None = None, *,
                 outputs: list[str] | None = None, inputs: Mapping[str, float] | None = None,
                 start_time: float = 0.0, tolerance: float | None = None, source: str | None = None):
        from fmpy import extract
        from fmpy.fmi3 import FMU3Slave

        md = model.description
        if md.coSimulation is None:
            raise FMUError(f"{model.path.name}: no Co-Simulation interface")
        self.model = model
        self.parameters = model.check_parameters(parameters or {}, source=source)
        self.output_names = list(outputs) if outputs is not None else model.names("output")
        self._out_vrs = [model.variable(n).value_reference for n in self.output_names]
        self.input_names = model.names("input")
        self.time = float(start_time)
        self._rows: list[list[float]] = []
        self._tmp = str(scratch_dir("fmu"))
        self._inputs = {n: (model.variables[n].start or 0.0) for n in self.input_names}
        for name, value in (inputs or {}).items():
            if name not in self._inputs:
                model.variable(name)  # raises with the nearest names
                raise FMUError(f"{model.path.name}: {name!r} is not an input")
            self._inputs[name] = float(value)
        try:
            unzipdir = extract(str(model.path), unzipdir=self._tmp)
            self._fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="softgrasp")
            self._fmu.instantiate()
            self._fmu.enterInitializationMode(tolerance=tolerance, startTime=self.time)
            self._set(self.parameters)
            self._set(self._inputs)
            self._fmu.exitInitializationMode()
        except FMUError:
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise FMUError(f"{model.path.name}: initialisation failed: {exc}") from None
        self._log()

    def _set(self, values: Mapping[str, float]) -> None:
        if values:
            vrs = [self.model.variable(n).value_reference for n in values]
            self._fmu.setFloat64(vrs, [float(v) for v in values.values()])

    def get(self, names: list[str]) -> np.ndarray:
        vrs = [self.model.variable(n).value_reference for n in names]
        return np.asarray(self._fmu.getFloat64(vrs, len(vrs)), dtype=float)

    def reader(self, names: list[str]):
        """A function returning the present values (array, a fresh copy each call) of ``names`` with
        the value references and buffers made once: for variables read at every step."""
        import ctypes

        vr = (ctypes.c_uint32 * len(names))(*[self.model.variable(n).value_reference for n in names])
        buf = (ctypes.c_double * len(names))()

        def read() -> np.ndarray:
            status = self._fmu.fmi3GetFloat64(self._fmu.component, vr, len(names), buf, len(names))
            if status not in (0, 1):   # fmi3OK, fmi3Warning
                raise FMUError(f"{self.model.path.name}: fmi3GetFloat64 failed (status {status}) at t = {self.time:.6g} s")
            return np.frombuffer(buf, dtype=float).copy()

        return read

    def outputs(self) -> dict[str, float]:
        return dict(zip(self.output_names, self._fmu.getFloat64(self._out_vrs, len(self._out_vrs))))

    def _log(self) -> None:
        values = self._fmu.getFloat64(self._out_vrs, len(self._out_vrs)) if self._out_vrs else []
        self._rows.append([self.time, *self._inputs.values(), *values])

    def step(self, dt: float, inputs: Mapping[str, float] | None = None) -> dict[str, float]:
        """Set ``inputs`` (held over the step), advance by ``dt`` seconds, log and return the outputs."""
        if inputs:
            unknown = [n for n in inputs if n not in self._inputs]
            if unknown:
                self.model.variable(unknown[0])  # raises with the nearest names
                raise FMUError(f"{self.model.path.name}: {unknown[0]!r} is not an input")
            self._inputs.update({n: float(v) for n, v in inputs.items()})
            self._set(inputs)
        try:
            _event, terminate, _early, _last = self._fmu.doStep(self.time, dt)
        except Exception as exc:
            raise FMUError(self._failure(f"step failed ({exc})", dt)) from None
        if terminate:
            raise FMUError(self._failure("the FMU asked to terminate", dt))
        self.time += dt
        out = self.outputs()
        if not all(math.isfinite(v) for v in out.values()):
            bad = [n for n, v in out.items() if not math.isfinite(v)]
            raise FMUError(self._failure(f"non-finite outputs {bad}", dt))
        self._log()
        return out

    def _failure(self, what: str, dt: float) -> str:
        last = dict(zip(["time", *self._inputs, *self.output_names], self._rows[-1])) if self._rows else {}
        shown = ", ".join(f"{k}={v:.6g}" for k, v in list(last.items())[:12])
        return f"{self.model.path.name}: {what} at t = {self.time:.6g} s (step {dt:g} s); last values: {shown}"

    def trace(self, last: int | None = None) -> pd.DataFrame:
        """Every logged step (or the ``last`` ones): columns time, inputs, outputs (SI units of the FMU)."""
        rows = self._rows if last is None else self._rows[-last:]
        columns = ["time", *self._inputs, *self.output_names]
        return pd.DataFrame(np.asarray(rows, dtype=float).reshape(len(rows), len(columns)), columns=columns)

    def close(self) -> None:
        fmu = getattr(self, "_fmu", None)
        if fmu is not None:
            try:
                fmu.terminate()
            except Exception:
                pass
            try:
                fmu.freeInstance()
            except Exception:
                pass
            self._fmu = None
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> "CoSimulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def simulate_cs(model: FMUModel, parameters: Mapping[str, object], inputs: Callable[[float], Mapping[str, float]] | None,
                t_end: float, dt: float, *, outputs: list[str] | None = None, source: str | None = None) -> pd.DataFrame:
    """Open-loop Co-Simulation from 0 to ``t_end`` with inputs ``inputs(t)`` sampled at each step start."""
    n_steps = int(round(t_end / dt))
    with CoSimulation(model, parameters, outputs=outputs, source=source) as sim:
        for i in range(n_steps):
            sim.step(dt, inputs(i * dt) if inputs else None)
        return sim.trace()


def simulate_me(model: FMUModel, parameters: Mapping[str, object], inputs: Callable[[float], Mapping[str, float]] | None,
                t_end: float, dt: float, *, outputs: list[str] | None = None, relative_tolerance: float | None = 1e-8,
                source: str | None = None) -> pd.DataFrame:
    """Model Exchange with fmpy's CVode; inputs ``inputs(t)`` held over each interval ``dt`` as in CS.

    ``relative_tolerance=None``: what an importer does by default, the DefaultExperiment's tolerance or
    fmpy's 1e-5; fmpy's CVode sets absolute tolerances of rtol times each state's ``nominal``."""
    from fmpy import simulate_fmu

    params = model.check_parameters(parameters, source=source)
    out_names = list(outputs) if outputs is not None else model.names("output")
    signal = None
    times = np.arange(0.0, t_end + dt / 2, dt)
    input_names = model.names("input")
    if inputs is not None and input_names:
        # The same zero-order hold as the co-simulation loop: u(t) = inputs(t_i) on [t_i, t_i+1),
        # written as a staircase (fmpy treats repeated time points as steps).
        rows = []
        for i, t in enumerate(times):
            u = inputs(t)
            values = [float(u.get(n, 0.0)) for n in input_names]
            if i > 0:
                rows.append((t, *previous))
            rows.append((t, *values))
            previous = values
        signal = np.array(rows, dtype=[("time", float)] + [(n, float) for n in input_names])
    try:
        result = simulate_fmu(str(model.path), fmi_type="ModelExchange", solver="CVode", start_time=0.0,
                              stop_time=t_end, output_interval=dt, relative_tolerance=relative_tolerance,
                              start_values=params, input=signal, output=out_names, record_events=False)
    except Exception as exc:
        raise FMUError(f"{model.path.name}: Model Exchange simulation failed: {exc}") from None
    frame = pd.DataFrame({name: result[name] for name in result.dtype.names})
    return frame


def write_trace(frame: pd.DataFrame, directory: str | Path, stem: str = "trace", *, parquet: bool = True) -> list[Path]:
    """Write ``frame`` as CSV (and Parquet) in ``directory``; returns the files written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / f"{stem}.csv"]
    frame.to_csv(written[0], index=False, float_format="%.10g")
    if parquet:
        written.append(directory / f"{stem}.parquet")
        frame.to_parquet(written[1], index=False)
    return written
