"""What the FMU post-processing (:mod:`orchestrator.fmu.postprocess`) is told about each SoftGrasp model.

:func:`softgrasp_inputs` gives the keyword arguments of :func:`~orchestrator.fmu.postprocess.postprocess`
for a model about to be compiled:

* the ``DefaultExperiment``, read from the ``experiment`` annotation of the class being built in the
  Modelica text that rumoca compiled (:func:`experiment_annotation`);
* the ``modelIdentifier``: the model's name with '.' -> '_', and for the generated grasp bodies (all
  called ``GraspBody``) the first 10 hex digits of the SHA-256 of their Modelica text, so that two bodies
  never share an identifier (:func:`model_identifier_for`);
* the variable tables: names, units, descriptions and bounds of the grasp body's parameters and outputs
  and of the compression tests' parameters come from :mod:`orchestrator.model.interface` (declared
  once); this module adds only what is specific to the compiled model: nominal values (the physical
  scales of each model's states and outputs), display units, descriptions of the generator's internal
  states and the locals kept in the model description.
"""

from __future__ import annotations

import hashlib
import re
from typing import Callable

from ..model.interface import COMPRESSION_PARAMETERS, GRASP_BODY_OUTPUTS, GRASP_BODY_PARAMETERS, Port, Variable, law_parameters
from ..model.material import LAWS
from .postprocess import PostprocessError, VariableInfo

__all__ = ["experiment_annotation", "model_identifier_for", "output_description", "softgrasp_exclusive", "softgrasp_inputs"]


# ============================================================================ the experiment annotation

_CLASS_PREFIX = (r"\b(?:(?:encapsulated|partial|final|replaceable|redeclare|inner|outer)\s+)*"
                 r"(?:model|block|class|package|record|connector|function|operator\s+record|expandable\s+connector)\s+")
_EXPERIMENT_KEYS = ("StartTime", "StopTime", "Tolerance", "Interval")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _mask(text: str) -> str:
    """``text`` with the insides of string literals and comments blanked (same length, same offsets)."""
    out = list(text)
    i, n = 0, len(text)

    def blank(a: int, b: int) -> None:
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        if text[i] == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i + 1, min(j, n))
            i = j + 1
        elif text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            blank(i, j)
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            blank(i, j)
            i = j
        else:
            i += 1
    return "".join(out)


def _class_span(masked: str, path: list[str]) -> tuple[int, int]:
    """(start of the body, start of ``end Name;``) of the class ``path`` (nested names) in ``masked``."""
    lo, hi = 0, len(masked)
    for depth, name in enumerate(path):
        head = re.compile(_CLASS_PREFIX + re.escape(name) + r"\b(?!\s*=)")
        m = head.search(masked, lo, hi)
        if not m:
            raise PostprocessError(f"class {'.'.join(path[:depth + 1])} not found in the Modelica text")
        end = re.compile(r"\bend\s+" + re.escape(name) + r"\s*;")
        e = end.search(masked, m.end(), hi)
        if not e:
            raise PostprocessError(f"class {'.'.join(path[:depth + 1])} has no 'end {name};'")
        lo, hi = m.end(), e.start()
    return lo, hi


def _closing_paren(masked: str, i: int) -> int:
    depth = 0
    for k in range(i, len(masked)):
        depth += (masked[k] == "(") - (masked[k] == ")")
        if depth == 0:
            return k
    raise PostprocessError("unbalanced parentheses in an annotation")


def experiment_annotation(modelica: str, model: str) -> dict[str, float] | None:
    """The ``experiment(...)`` of the class annotation of ``model`` (dotted, e.g.
    ``SoftGrasp.Examples.PressAndSlide``) in the package text ``modelica``, with Modelica's keys
    (StartTime, StopTime, Tolerance, Interval); None if the class has no experiment annotation.

    The class annotation is the one that closes the class (``annotation(...);`` right before ``end
    Name;``, Modelica 3 grammar); strings and comments are skipped, so a Documentation text that
    mentions ``experiment(`` does not count. Vendor keys (``__Dymola_...``) are ignored; a standard
    key whose value is not a number literal is refused (PostprocessError), as is a missing class.
    """
    masked = _mask(modelica)
    lo, hi = _class_span(masked, model.split("."))
    k = hi - 1
    while k > lo and masked[k].isspace():
        k -= 1
    if masked[k] != ";":
        return None
    k -= 1
    while k > lo and masked[k].isspace():
        k -= 1
    if masked[k] != ")":
        return None
    m = None
    for cand in re.finditer(r"\bannotation\s*\(", masked[lo:hi]):
        start = lo + cand.end() - 1
        if _closing_paren(masked, start) == k:
            m = start
    if m is None:
        return None
    body = masked[m + 1:k]
    # experiment( at the annotation's top level
    depth, pos = 0, None
    for j, ch in enumerate(body):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif depth == 0 and body.startswith("experiment", j) and (j == 0 or not (body[j - 1].isalnum() or body[j - 1] == "_")):
            rest = body[j + len("experiment"):]
            if rest.lstrip().startswith("("):
                pos = j + len("experiment") + (len(rest) - len(rest.lstrip()))
                break
    if pos is None:
        return None
    end = _closing_paren(body, pos)
    args = modelica[m + 1 + pos + 1:m + 1 + end]  # the original text: numbers are not masked anyway
    out: dict[str, float] = {}
    for item in args.split(","):
        if not item.strip():
            continue
        key, eq, value = item.partition("=")
        key = key.strip()
        if key not in _EXPERIMENT_KEYS:
            continue  # a vendor annotation (__Dymola_Algorithm = "Dassl", ...)
        if not eq or not re.fullmatch(_NUMBER, value.strip()):
            raise PostprocessError(f"{model}: experiment({key} = {value.strip()}): not a number literal")
        out[key] = float(value)
    return out


# ============================================================================ identifiers and bounds

def model_identifier_for(model: str, modelica: str | None = None, *, digest: str | None = None) -> str:
    """The modelIdentifier of ``model``: its name with '.' -> '_'; generated grasp bodies (all called
    ``GraspBody``) get the first 10 hex digits of the SHA-256 of their Modelica text appended (``digest``:
    that SHA-256 if the text is not at hand, e.g. ``source_sha256`` of extra/org.softgrasp/build.json)."""
    ident = model.replace(".", "_")
    if model.split(".")[-1] == "GraspBody":
        if digest is None:
            if modelica is None:
                raise ValueError("a grasp body's modelIdentifier needs its Modelica text or its SHA-256")
            digest = hashlib.sha256(modelica.encode()).hexdigest()
        ident += "_" + digest[:10]
    return ident


def softgrasp_exclusive(name: str, unit: str, lo: float | None, hi: float | None) -> tuple[bool, bool]:
    """The bound convention of :meth:`orchestrator.fmu.cosim.FMUModel.check_parameters`: a minimum of 0 on
    a quantity with a unit is exclusive (E, R, time constants, ...); a maximum of 0.5 (Poisson's ratio) is."""
    return (lo == 0 and unit not in ("", "1"), hi == 0.5)


# ============================================================================ the tables

Table = tuple[dict[str, VariableInfo], list, Callable[[str], bool]]


def _declared(variables: tuple[Variable, ...], **extra: VariableInfo) -> dict[str, VariableInfo]:
    """Exact entries for the interface's variables (unit, description, bounds), merged with ``extra``
    (display units): the interface is where these are declared."""
    out = {}
    for v in variables:
        add = extra.get(v.name, VariableInfo())
        out[v.name] = VariableInfo(unit=v.unit, description=v.description, min=v.min, max=v.max,
                                   display_unit=add.display_unit, nominal=add.nominal)
    unknown = set(extra) - set(out)
    if unknown:
        raise KeyError(f"not in the interface: {sorted(unknown)}")
    return out


def _law_variables() -> tuple[Variable, ...]:
    """The run-time parameters of every body law (a model declares those of its own law)."""
    out: dict[str, Variable] = {}
    for cls in LAWS.values():
        for v in law_parameters(cls()):
            out.setdefault(v.name, v)
    return tuple(out.values())


#: the body law's locals kept in the FMUs: the law's derived moduli and the elastic node forces
#: (``fs{x,y,z}{i}``: -dE/dx of the tetrahedra on node i, N; what a test or another tool compares)
_LAW_LOCALS = {
    "mu0": VariableInfo(description="Initial shear modulus E/(2(1 + nu))"),
    "lame": VariableInfo(description="Initial Lame constant E nu/((1 + nu)(1 - 2 nu))"),
    "kBulk": VariableInfo(description="Initial bulk modulus E/(3(1 - 2 nu))"),
    "betaFoam": VariableInfo(description="Hyperfoam's beta = nu/(1 - 2 nu)"),
    "w1c": VariableInfo(description="dW/dI1, a constant of this law"),
}
_NODE_FORCE = (r"fs([xyz])(\d+)", VariableInfo(nominal=1.0, description="Elastic force of the body law on node {1} along {0}"))
_node_force = re.compile(_NODE_FORCE[0])


def _single_contact() -> Table:
    """SingleContact (hand-written Modelica, not generated: its declarations are the source). Scales of the
    press-and-slide: depth 0.5 mm, slide 2 mm, filter 200 Hz."""
    v = {
        "pen": VariableInfo(nominal=1e-4, description="Penetration (state of the motion filter)"),
        "penRate": VariableInfo(nominal=1e-3, description="Penetration rate (state of the motion filter)"),
        "slide": VariableInfo(nominal=1e-3, description="Tangential position of the tip (state of the motion filter)"),
        "slideRate": VariableInfo(nominal=1e-2, description="Tangential velocity of the tip (state of the motion filter)"),
        "wDef": VariableInfo(nominal=1e-4, description="Tangential deformation P_c - P_s (state)"),
        "delta": VariableInfo(nominal=1e-4), "deltaDot": VariableInfo(nominal=1e-3), "u": VariableInfo(nominal=1e-3),
        "uDot": VariableInfo(nominal=1e-2), "s": VariableInfo(nominal=1e-3), "w": VariableInfo(nominal=1e-4),
        "fn": VariableInfo(nominal=10.0), "ft": VariableInfo(nominal=1.0),
        "Psi": VariableInfo(display_unit="MPa"),
        "K": VariableInfo(description="Contact stiffness (eq. 6), K = 2*Psi*sqrt(R); unit N/m^n (N/m^1.5 for Hertz), "
                                      "which FMI base units cannot express"),
        "C": VariableInfo(),
        "omega": VariableInfo(description="Angular cut-off frequency of the motion filter, 2*pi*fCrit"),
        "wn": VariableInfo(), "slipRate": VariableInfo(), "wDot": VariableInfo(),
        "E1": VariableInfo(display_unit="GPa"),
    }
    return v, [], lambda name: False


def _compression_test() -> Table:
    """The generated compression tests: parameters from the interface; the platen's and the specimen's scales
    (8 mm of a 40 mm specimen, forces of tens of newtons)."""
    v = _declared(_law_variables() + COMPRESSION_PARAMETERS, E=VariableInfo(display_unit="MPa"))
    v.update(_LAW_LOCALS)
    v.update({
        "platen": VariableInfo(nominal=1e-3), "platenRate": VariableInfo(nominal=1e-2),
        "displacement": VariableInfo(nominal=1e-3), "velocity": VariableInfo(nominal=1e-2), "force": VariableInfo(nominal=10.0),
        "stress": VariableInfo(display_unit="kPa", nominal=1e4), "strain": VariableInfo(display_unit="%"),
        "lateralStrain": VariableInfo(display_unit="%"),
        "rhoNum": VariableInfo(description="Numerical node density E/cWave^2 of the quasi-static test"),
        "d": VariableInfo(), "fTop": VariableInfo(),
    })
    p = [
        (r"u([xyz])(\d+)", VariableInfo(nominal=1e-3, description="Displacement of node {1} along {0} (state)")),
        (r"v([xyz])(\d+)", VariableInfo(nominal=1e-2, description="Velocity of node {1} along {0} (state)")),
        _NODE_FORCE,
    ]
    return v, p, lambda name: bool(_node_force.fullmatch(name))


#: nominal values of the grasp body's outputs, per port family of the interface (physical scales: forces
#: of about 1 N, penetrations of 0.1 mm, motions of mm)
_BODY_OUTPUT_NOMINALS = {"f": 1.0, "fn": 1.0, "ft": 1.0, "ftTrial": 1.0, "delta": 1e-4, "deltaDot": 1e-3, "slipRate": 1e-3,
                         "com": 1e-2, "vcom": 1e-2, "fNet": 0.1, "tNet": 1e-2, "fTable": 0.1, "kineticEnergy": 1e-6}


#: descriptions of the outputs whose interface entry has none (the generated Modelica keeps the empty one)
_MISSING_OUTPUT_DOCS = {"deltaDot": "penetration rate of fingertip {finger}"}


def output_description(port: Port, f: int | None = None, ax: str | None = None) -> str:
    """The modelDescription.xml description of one output of the grasp body: the interface's
    (:meth:`~orchestrator.model.interface.Port.doc`, also in the generated Modelica) with a capital
    first letter and, for families per axis whose text does not name it, ", <axis>" appended, so that
    ``f0x``, ``f0y`` and ``f0z`` are told apart; an empty one from :data:`_MISSING_OUTPUT_DOCS`. The
    interface's text is not changed here because the generated Modelica (whose hash identifies a
    body) carries it."""
    text = port.doc(f, ax) or Port(port.stem, port.per, port.unit, _MISSING_OUTPUT_DOCS.get(port.stem, "")).doc(f, ax)
    if not text:
        raise KeyError(f"output family {port.stem!r} has no description")
    if ax is not None and "{ax}" not in port.description:
        text += f", {ax}"
    return text[0].upper() + text[1:]


def _finger(text: str, **info) -> Callable[[re.Match], VariableInfo]:
    """A pattern entry whose description names finger/contact group 1 (0-based in the name) 1-based, as the
    generator's own descriptions do, and axis group 2."""
    def make(m: re.Match) -> VariableInfo:
        groups = m.groups()
        return VariableInfo(description=text.format(f=int(groups[0]) + 1, ax=groups[1] if len(groups) > 1 else ""), **info)
    return make


def _grasp_body() -> Table:
    """The generated grasp bodies: parameters and outputs from the interface; the generator's internal
    states, derived quantities and per-finger locals with their scales."""
    v = _declared(_law_variables() + GRASP_BODY_PARAMETERS, E1=VariableInfo(display_unit="GPa"), E=VariableInfo(display_unit="MPa"))
    v.update(_LAW_LOCALS)
    unknown = set(_BODY_OUTPUT_NOMINALS) - set(GRASP_BODY_OUTPUTS)
    if unknown:
        raise KeyError(f"nominals for outputs the interface does not declare: {sorted(unknown)}")
    for stem, port in GRASP_BODY_OUTPUTS.items():
        for name, f, ax in port.members():
            v[name] = VariableInfo(unit=port.unit, description=output_description(port, f, ax),
                                   nominal=_BODY_OUTPUT_NOMINALS.get(stem))
    v.update({
        "Psi": VariableInfo(display_unit="MPa", description="Effective modulus of the contact pair (eq. 7)"),
        "K": VariableInfo(description="Contact stiffness (eq. 6), K = 2*Psi*sqrt(R); unit N/m^n (N/m^1.5 for Hertz), "
                                      "which FMI base units cannot express"),
        "C": VariableInfo(description="Contact damping (eq. 8)"),
        "omega": VariableInfo(description="Angular cut-off frequency of the fingertip filter, 2*pi*fCrit"),
        "cScale": VariableInfo(unit="N.s/m3", description="Edge damping scale, c_e = cScale*sqrt(V_e/L0_e^2*(V_i + V_j)/4)"),
    })
    p = [
        # 0.1 mm, the scale of the contact penetrations (fingertips and table) the node displacements make:
        # with 1 mm, ME at fmpy's default tolerance put the table force of a 6 g body 2.6 % off (CS: 0.05 %)
        (r"u([xyz])(\d+)", VariableInfo(nominal=1e-4, description="Displacement of node {1} along {0} from its rest position (state)")),
        (r"v([xyz])(\d+)", VariableInfo(nominal=1e-2, description="Velocity of node {1} along {0} (state)")),
        (r"dc(\d)([xyz])", _finger("Displacement of fingertip {f} from its initial centre along {ax} (state)", nominal=1e-3)),
        (r"cv(\d)([xyz])", _finger("Velocity of fingertip {f} along {ax} (state)", nominal=1e-2)),
        (r"w(\d)([xyz])", _finger("Tangential (stick) deformation of contact {f} along {ax} (state)", nominal=1e-4)),
        (r"F(\d)W", _finger("Sum of the facet weights of contact {f}", unit="1")),
        (r"vs(\d)([xyz])", _finger("Surface velocity under fingertip {f}, {ax}")),
        (r"vt(\d)([xyz])", _finger("Tangential sliding velocity of fingertip {f}, {ax}")),
        (r"tr(\d)([xyz])", _finger("Stick force on fingertip {f}, {ax}")),
        (r"wr(\d)([xyz])", _finger("Rate of the tangential deformation of contact {f}, {ax}")),
        (r"wn(\d)", _finger("Magnitude of the tangential deformation of contact {f}")),
    ]
    p.append(_NODE_FORCE)
    finger_level = re.compile(r"F\dW|(?:vs|vt|tr|wr)\d[xyz]|wn\d")
    return v, p, lambda name: bool(finger_level.fullmatch(name) or _node_force.fullmatch(name))


def softgrasp_inputs(model: str, modelica: str) -> dict:
    """Keyword arguments of :func:`~orchestrator.fmu.postprocess.postprocess` for the SoftGrasp model
    ``model`` (as given to rumoca, e.g. "SoftGrasp.SingleContact") compiled from the package text
    ``modelica`` (which gives the experiment annotation and, for grasp bodies, the identifier's hash)."""
    short = model.split(".")[-1]
    if short == "SingleContact":
        table, pats, keep = _single_contact()
    elif short.startswith("CompressionTest"):
        table, pats, keep = _compression_test()
    elif short == "GraspBody":
        table, pats, keep = _grasp_body()
    else:  # the Examples and any other class of the library: what rumoca wrote, with units and nominals by rule
        table, pats, keep = {}, [], (lambda name: False)
    return {"model_identifier": model_identifier_for(model, modelica), "default_experiment": experiment_annotation(modelica, model),
            "variables": table, "patterns": pats, "keep_locals": keep, "exclusive_bounds": softgrasp_exclusive}
