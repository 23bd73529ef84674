"""SSP export: an FMU with a parameter set, as a System Structure and Parameterization 1.0 package.

An ``.ssp`` is a zip (SSP 1.0, Modelica Association 2019) that other tools open as it is (fmpy's
``fmpy.ssp``, OMSimulator, Simulink's SSP import, ...)::

    SystemStructure.ssd        the system: one component (the FMU), its connectors (inputs, outputs and
                               parameters, with units), the system's own inputs and outputs wired to the
                               component's, the units with their base units, a DefaultExperiment (the
                               FMU's) and, as an annotation, the plan (per-finger thresholds) the run found
    resources/<body>.fmu       the FMU, byte for byte the one the run simulated
    resources/<name>.ssv       a parameter set (SSV 1.0): the values the run set on the FMU, in its units,
                               bound to the component (ssd:ParameterBinding)

:func:`export_result` reads a ``softgrasp run`` result (``summary.json``: ``closing.fmu`` names the
body FMU by file name and SHA-256, ``closing.parameters_SI`` the parameters the closing set, the
fingertips' initial centres included) and writes the package with :func:`write_ssp`. The FMU is looked
up in ``fmus/`` and in the build cache and must have the recorded SHA-256. Bad input raises
:class:`~orchestrator.errors.InputError` naming the file and the field; the package is written through a
temporary sibling and a rename (never half-written), with sorted entries and fixed dates (the same
result gives the same bytes).
"""

from __future__ import annotations

import json
import math
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from ..errors import FMUError, InputError
from ..files import check_output_file, scratch
from ..model.interface import out as output_name
from ..paths import FMU_DIR, cache_dir
from .build import file_sha256, valid_fmu_file, write_deterministic_zip
from .cosim import FMUModel
from .postprocess import BASE, parse_unit, short_literal

__all__ = ["SSD", "SSC", "SSV", "PLAN_ANNOTATION", "Plan", "ExportInputs", "write_ssp", "read_result", "export_result"]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: the namespace and annotation type of the plan written into the SSD
PLAN_NS = "https://softgrasp.org/ssp/plan/1"
PLAN_ANNOTATION = "org.softgrasp.plan"
GENERATOR = "softgrasp export-ssp"

for _prefix, _uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("sg", PLAN_NS)):
    ET.register_namespace(_prefix, _uri)


@dataclass(frozen=True)
class Plan:
    """What the run planned, written as the SSD's ``org.softgrasp.plan`` annotation (forces N, times s)."""

    thresholds: tuple[float, ...]                 # per FMU finger (fn0, fn1, fn2 at equilibrium)
    hand_fingers: tuple[int, ...] = ()            # the hand's finger (1-based) of each FMU finger, if known
    equilibrium_time: float | None = None
    stable: bool | None = None
    reason: str = ""
    scenario: str = ""
    inputs_sha256: str = ""


@dataclass(frozen=True)
class ExportInputs:
    """Everything :func:`write_ssp` needs, read from a result folder."""

    name: str
    fmu: Path
    parameters: dict[str, float]
    plan: Plan
    description: str = ""
    notes: list[str] = field(default_factory=list)


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _real(parent: ET.Element, ns: str, unit: str | None, **attrs: str) -> ET.Element:
    el = ET.SubElement(parent, _q(ns, "Real"), attrs)
    if unit:
        el.set("unit", unit)
    return el


def _units(parent: ET.Element, ns: str, units: list[str]) -> None:
    if not units:
        return
    box = ET.SubElement(parent, _q(ns, "Units"))
    for unit in units:
        u = ET.SubElement(box, _q(SSC, "Unit"), {"name": unit})
        exps, factor = parse_unit(unit)
        attrs = {k: str(exps[k]) for k in BASE if exps.get(k)}
        if factor != 1.0:
            attrs["factor"] = short_literal(factor)
        ET.SubElement(u, _q(SSC, "BaseUnit"), attrs)


def _text(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n").encode()


def _plan_annotation(parent: ET.Element, plan: Plan) -> None:
    box = ET.SubElement(parent, _q(SSD, "Annotations"))  # ssd:Annotations of type ssc:TAnnotations
    ann = ET.SubElement(box, _q(SSC, "Annotation"), {"type": PLAN_ANNOTATION})
    attrs = {"scenario": plan.scenario, "inputsSha256": plan.inputs_sha256}
    if plan.equilibrium_time is not None:
        attrs["equilibriumTime"] = repr(float(plan.equilibrium_time))
    if plan.stable is not None:
        attrs["stable"] = "true" if plan.stable else "false"
    if plan.reason:
        attrs["reason"] = plan.reason
    el = ET.SubElement(ann, _q(PLAN_NS, "Plan"), {k: v for k, v in attrs.items() if v})
    th = ET.SubElement(el, _q(PLAN_NS, "Thresholds"), {"unit": "N", "quantity": "normal force per finger at the "
                                                       "static equilibrium that holds the weight (the closing's plan)"})
    for f, value in enumerate(plan.thresholds):
        item = {"fmuFinger": str(f), "output": output_name("fn", f), "value": repr(float(value))}
        if f < len(plan.hand_fingers):
            item["handFinger"] = str(plan.hand_fingers[f])
        ET.SubElement(th, _q(PLAN_NS, "Finger"), item)


def write_ssp(out: str | Path, fmu: str | Path, parameters: Mapping[str, float], *, name: str, description: str = "",
              plan: Plan | None = None) -> Path:
    """Write the SSP package ``out`` for ``fmu`` with the parameter set ``parameters`` (FMU names, SI in
    the FMU's units, checked against its min/max) and ``plan`` as an annotation; returns ``out``."""
    out = check_output_file(out, field="--out")
    model = FMUModel.load(fmu)
    values = model.check_parameters(dict(parameters))
    md = model.description
    comp = Path(fmu).stem
    variables = sorted(model.variables.values(), key=lambda v: v.value_reference)
    ports = [v for v in variables if v.causality in ("input", "output")]
    params = [v for v in variables if v.causality == "parameter"]
    units = sorted({v.unit for v in ports + params if v.unit})

    # the system structure
    root = ET.Element(_q(SSD, "SystemStructureDescription"), {"version": "1.0", "name": name, "generationTool": GENERATOR})
    if description:
        root.set("description", description)
    system = ET.SubElement(root, _q(SSD, "System"), {"name": name})
    conns = ET.SubElement(system, _q(SSD, "Connectors"))
    for v in ports:
        c = ET.SubElement(conns, _q(SSD, "Connector"), {"name": v.name, "kind": v.causality, "description": v.description})
        _real(c, SSC, v.unit)
    elements = ET.SubElement(system, _q(SSD, "Elements"))
    component = ET.SubElement(elements, _q(SSD, "Component"), {
        "name": comp, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{Path(fmu).name}",
        "description": md.description or md.modelName})
    cc = ET.SubElement(component, _q(SSD, "Connectors"))
    for v in ports + params:
        c = ET.SubElement(cc, _q(SSD, "Connector"), {"name": v.name, "kind": v.causality, "description": v.description})
        _real(c, SSC, v.unit)
    bindings = ET.SubElement(component, _q(SSD, "ParameterBindings"))
    ET.SubElement(bindings, _q(SSD, "ParameterBinding"), {"type": "application/x-ssp-parameter-set",
                                                          "source": f"resources/{name}.ssv"})
    connections = ET.SubElement(system, _q(SSD, "Connections"))
    for v in ports:
        if v.causality == "input":
            ET.SubElement(connections, _q(SSD, "Connection"), {"startConnector": v.name, "endElement": comp,
                                                               "endConnector": v.name})
        else:
            ET.SubElement(connections, _q(SSD, "Connection"), {"startElement": comp, "startConnector": v.name,
                                                               "endConnector": v.name})
    _units(root, SSD, units)
    exp = md.defaultExperiment
    if exp is not None and (exp.startTime is not None or exp.stopTime is not None):
        attrs = {k: repr(float(getattr(exp, k))) for k in ("startTime", "stopTime") if getattr(exp, k) is not None}
        ET.SubElement(root, _q(SSD, "DefaultExperiment"), attrs)
    if plan is not None:
        _plan_annotation(root, plan)

    # the parameter set: every value set, in the FMU's order
    pset = ET.Element(_q(SSV, "ParameterSet"), {"version": "1.0", "name": name, "generationTool": GENERATOR})
    box = ET.SubElement(pset, _q(SSV, "Parameters"))
    for v in params:
        if v.name in values:
            p = ET.SubElement(box, _q(SSV, "Parameter"), {"name": v.name, "description": v.description})
            _real(p, SSV, v.unit, value=repr(float(values[v.name])))
    _units(pset, SSV, sorted({v.unit for v in params if v.name in values and v.unit}))

    with scratch("ssp") as tmp:
        (tmp / "resources").mkdir()
        (tmp / "SystemStructure.ssd").write_bytes(_text(root))
        (tmp / "resources" / f"{name}.ssv").write_bytes(_text(pset))
        shutil.copyfile(fmu, tmp / "resources" / Path(fmu).name)
        write_deterministic_zip(tmp, out)
    return out


# ------------------------------------------------------------------------------------------ a run result

def _field(data: Mapping, dotted: str, source: str):
    cur = data
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            raise InputError("missing", source=source, field=dotted)
        cur = cur[part]
    return cur


def _find_fmu(info: Mapping, source: str, explicit: Path | None) -> Path:
    """The body FMU the run used: ``explicit``, or fmus/<file>, or its build-cache entry; the recorded
    SHA-256 must match."""
    sha = _field(info, "closing.fmu.sha256", source)
    file = _field(info, "closing.fmu.file", source)
    if explicit is not None:
        if not Path(explicit).is_file():
            raise InputError(f"{explicit}: FMU file not found", field="--fmu")
        if file_sha256(Path(explicit)) != sha:
            raise InputError(f"{explicit} is not the FMU of this result (its SHA-256 differs from closing.fmu.sha256 in "
                             f"{source})", field="--fmu")
        return Path(explicit)
    key = str(info["closing"]["fmu"].get("source_key", ""))
    model = str(info["closing"]["fmu"].get("model", "GraspBody"))
    candidates = [FMU_DIR / str(file), cache_dir() / "fmus" / key[:16] / f"{model.split('.')[-1]}.fmu"]
    for cand in candidates:
        if cand.is_file() and valid_fmu_file(cand, sha):
            return cand
    raise InputError(f"no FMU {file} with SHA-256 {sha[:12]}... in fmus/ or the build cache ({cache_dir() / 'fmus'}): "
                     "give it with --fmu, or run the scenario again", source=source, field="closing.fmu.sha256")


def read_result(result_dir: str | Path, *, fmu: str | Path | None = None) -> ExportInputs:
    """What to export from the ``softgrasp run`` result folder ``result_dir`` (InputError naming the file and
    the field when something is missing: not a result, no closing, no FMU, non-numeric parameters)."""
    res = Path(result_dir)
    if not res.is_dir():
        raise InputError(f"{result_dir} is not a folder (give the folder of a `softgrasp run` result)", field="RESULT_DIR")
    path = res / "summary.json"
    source = str(path)
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("not found: not the folder of a `softgrasp run` result", source=source) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"unreadable ({exc})", source=source) from None
    if not isinstance(info, dict):
        raise InputError("not a JSON object", source=source)
    if "closing" not in info:
        stop = info.get("stop_after", "?")
        raise InputError(f"no closing in this result (the run stopped after {stop!r}): only a closing names a body FMU "
                         "and its parameters", source=source, field="closing")
    path_fmu = _find_fmu(info, source, Path(fmu) if fmu is not None else None)
    raw = _field(info, "closing.parameters_SI", source)
    if not isinstance(raw, Mapping):
        raise InputError("must be an object of FMU parameter names and numbers", source=source, field="closing.parameters_SI")
    params: dict[str, float] = {}
    for k, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise InputError(f"must be a finite number, got {v!r}", source=source, field=f"closing.parameters_SI.{k}")
        params[str(k)] = float(v)
    thresholds = _field(info, "closing.thresholds_N", source)
    if not (isinstance(thresholds, list) and all(isinstance(v, (int, float)) for v in thresholds)):
        raise InputError("must be a list of numbers", source=source, field="closing.thresholds_N")
    c = info["closing"]
    # pregrasp.assignment[k] (1-based) is the synthesis contact = FMU finger of hand finger k + 1
    assignment = (info.get("pregrasp") or {}).get("assignment") or []
    hand = {int(a) - 1: k + 1 for k, a in enumerate(assignment) if isinstance(a, int)}
    plan = Plan(thresholds=tuple(float(v) for v in thresholds),
                hand_fingers=tuple(hand[f] for f in range(len(thresholds))) if len(hand) == len(thresholds) else (),
                equilibrium_time=c.get("equilibrium_pseudo_time_s", c.get("equilibrium_time_s")), stable=c.get("stable"), reason=str(c.get("reason", "")),
                scenario=str(info.get("scenario", "")), inputs_sha256=str(info.get("inputs_sha256", "")))
    name = str(info.get("scenario") or res.name)
    notes = []
    if not any(k.startswith("c0") and k.endswith("0") for k in params):
        notes.append("the result predates recorded fingertip starts: the FMU's defaults stand for them")
    return ExportInputs(name=name, fmu=path_fmu, parameters=params, plan=plan,
                        description=f"softgrasp run {name!r}: the grasp body FMU with the parameters of its closing",
                        notes=notes)


def export_result(result_dir: str | Path, out: str | Path | None = None, *, fmu: str | Path | None = None) -> tuple[Path, ExportInputs]:
    """The SSP of a run result: ``out`` (default ``<result_dir>/<scenario>.ssp``) and what was exported."""
    if out is not None:
        check_output_file(out, field="--out")  # before any reading: a bad --out is refused first
    inputs = read_result(result_dir, fmu=fmu)
    target = Path(out) if out is not None else Path(result_dir) / f"{inputs.name}.ssp"
    try:
        write_ssp(target, inputs.fmu, inputs.parameters, name=inputs.name, description=inputs.description, plan=inputs.plan)
    except FMUError as exc:
        raise InputError(str(exc), source=str(Path(result_dir) / "summary.json"), field="closing.fmu") from None
    except InputError as exc:
        if exc.source is None and exc.field and exc.field != "--out":  # a parameter the FMU refuses
            raise exc.with_context(source=str(Path(result_dir) / "summary.json"),
                                   field=f"closing.parameters_SI.{exc.field}") from None
        raise
    return target, inputs
