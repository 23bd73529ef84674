"""Deterministic post-processing of rumoca 0.9.20's ``fmi3`` output before it is compiled (issue 17, item 1).

rumoca writes ``modelDescription.xml``, ``sources/<id>.c`` and ``sources/CMakeLists.txt`` into its output
folder. Several things an FMU user needs are dropped or wrong there; :func:`postprocess` repairs them in
that folder, in place, driven by a small declarative table (:class:`VariableInfo` per variable name or name
pattern). Same inputs, same bytes: no dates, no machine paths, sorted and fixed formatting throughout.

What it does (numbers refer to issue 17, item 1):

1. ``DefaultExperiment`` from the model's ``experiment`` annotation (given by the caller:
   :func:`orchestrator.fmu.models.experiment_annotation` reads it from the Modelica text).
2. ``nominal`` attributes from the table, and the same values returned by the C function
   ``fmi3GetNominalsOfContinuousStates`` (rumoca hard-codes 1.0; importers scale their absolute
   tolerances with it: CVode in fmpy uses atol = rtol * nominal).
3. ``UnitDefinitions`` with ``BaseUnit`` exponents (kg, m, s, A, K, mol, cd, rad; factor) for every unit
   used, ``DisplayUnit`` entries (mm, MPa, mm/s, g, ...), a unit on every variable the table or a rule
   gives one (``der(x)`` gets unit(x)/s), and ``displayUnit`` defaults on the variables.
4. Error messages through the FMU's logger. The generated C discards the ``logMessage`` callback: the
   instance struct gets ``sg_logger``/``sg_log_errors`` (kept across ``fmi3SetFMUState``), and every
   ``return fmi3Error;`` of the FMI functions becomes a logged return naming the API function and the
   reason; conditions joined by ``||`` are split so the message names the one that failed. Returns that
   only pass on an error already logged by a helper, and checks of a NULL instance (nothing to log to),
   stay bare: :attr:`PostprocessReport.error_returns` counts each kind. Non-finite equation results
   name the variable (``sg_bad_index``). Parameter bounds (``min``/``max``, exclusive where the table
   says so) are enforced in ``fmi3SetFloat64``: an out-of-range or non-finite value is refused with
   ``fmi3Error`` and a message naming the variable, its value and its bounds.
5. A new ``modelIdentifier`` (XML, the ``.c`` file, CMakeLists, buildDescription.xml if present) and an
   ``instantiationToken`` derived from the SHA-256 of the processed XML and C (both files carry it).
6. A working ``sources/CMakeLists.txt`` (``PREFIX ""``, the right target and file names, ``libm``), and
   the binaries no longer need glibc >= 2.29: on x86_64 glibc the math functions that got new symbol
   versions in 2.29 (exp, exp2, log, log2, pow) are bound to their GLIBC_2.2.5 versions by ``.symver``
   (same implementation in current glibc; only the legacy error-handling wrapper differs).
7. Only states, derivatives, parameters, inputs, outputs, the independent variable, the table's exact
   names and what ``keep_locals`` accepts stay in ``ModelVariables`` (FMI 3.0 lets an FMU omit local
   variables; the C code addresses variables by value reference and never reads the XML, so value
   references do not change). Every kept variable gets a description (table or rule). ``Output`` and
   ``ContinuousStateDerivative`` get ``dependencies`` (states and inputs) from a data-flow analysis of
   the generated equations, done only when every statement of the equation sections has the known
   form (else they are left out, meaning "depends on everything", and the report says why).
   ``InitialUnknown`` dependencies are not written (the knowns at initialisation include parameters;
   "depends on all knowns" is the conservative, correct default). Start values are written as
   ``repr(float(x))``; a value within 4 ulp of a decimal of at most 12 significant digits (float noise
   of the generator, e.g. -0.052000000000000005) is written as that decimal in both the XML and the
   C defaults, so the two stay equal.

Use (in the build, between rumoca's codegen and gcc: :func:`orchestrator.fmu.build.build_fmu`)::

    report = postprocess(gen_dir, **softgrasp_inputs(model, modelica_text))

with :data:`POSTPROCESS_VERSION` in the build's cache key. This module knows nothing of the SoftGrasp
models: their tables (units, nominals, descriptions from :mod:`orchestrator.model.interface`, kept locals,
the bound convention) are :func:`orchestrator.fmu.models.softgrasp_inputs`.

Not covered (limits): unit of ``K`` (N/m^n has a non-integer exponent for Hertz contact, which FMI base
units cannot express); the 33 checks of a NULL instance (no logger to call) and 2 returns passing on an
error a helper already logged stay bare; a step-size underflow of the built-in RK45 reports only
"integration stopped; the state was restored to t = ..."; checks in code compiled only with clocks
(N_CLOCKS > 0) fall back to "refused: <C condition>"; log categories other than errors (the generated
code has nothing to report below an error); ``FMI3_FUNCTION_PREFIX`` for static linking (the C has no
prefix support of its own). FMI bounds are inclusive: an exclusive bound (E > 0, nu < 0.5) stays the
inclusive ``min``/``max`` in the XML and is refused by the FMU's own check, whose message says so.
"""

from __future__ import annotations

import hashlib
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

__all__ = [
    "POSTPROCESS_VERSION", "VariableInfo", "PostprocessReport", "PostprocessError", "postprocess", "short_literal", "parse_unit",
    "derivative_unit", "BASE",
]


#: changes whenever the output of :func:`postprocess` changes for the same input, and whenever the SoftGrasp
#: tables of :mod:`orchestrator.fmu.models` change (part of the build cache key and of each FMU's build record)
POSTPROCESS_VERSION = "3"


class PostprocessError(RuntimeError):
    """The generated folder does not have the structure this post-processor understands."""


@dataclass(frozen=True)
class VariableInfo:
    """What the table says about one variable (None: keep what rumoca wrote, or apply the rules).

    In a pattern entry, ``description`` may use ``{0}``, ``{1}``... for the pattern's groups (or the entry
    is a function of the match returning the VariableInfo), and fills in only a missing description;
    an exact entry's description replaces rumoca's.
    ``min_exclusive``/``max_exclusive``: the bound itself is refused too (FMI bounds are inclusive, so the
    XML keeps the bound and the FMU's own check refuses the bound value, with the message saying so).
    """

    unit: str | None = None
    display_unit: str | None = None
    nominal: float | None = None
    description: str | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool | None = None
    max_exclusive: bool | None = None


@dataclass
class PostprocessReport:
    """What :func:`postprocess` did (sizes in bytes, counts of variables)."""

    model_identifier: str
    old_identifier: str
    instantiation_token: str
    xml_bytes_before: int
    xml_bytes_after: int
    variables_before: int
    variables_after: int
    undescribed_before: int
    undescribed_after: int
    states: int
    units: list[str]
    no_unit: list[str]
    denoised_starts: dict[str, tuple[str, str]]
    bounds_checked: int
    error_returns: dict[str, int]
    dependencies: str
    notes: list[str] = field(default_factory=list)


# ============================================================================ units

#: exponents in the order of FMI's BaseUnit attributes
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

_SYMBOLS: dict[str, tuple[dict[str, int], float]] = {
    "1": ({}, 1.0),
    "kg": ({"kg": 1}, 1.0), "m": ({"m": 1}, 1.0), "s": ({"s": 1}, 1.0), "A": ({"A": 1}, 1.0),
    "K": ({"K": 1}, 1.0), "mol": ({"mol": 1}, 1.0), "cd": ({"cd": 1}, 1.0), "rad": ({"rad": 1}, 1.0),
    "g": ({"kg": 1}, 1e-3),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "min": ({"s": 1}, 60.0), "h": ({"s": 1}, 3600.0),
    "deg": ({"rad": 1}, math.pi / 180),
    "%": ({}, 1e-2),
}
_PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "m": 1e-3, "c": 1e-2, "d": 1e-1, "k": 1e3, "M": 1e6, "G": 1e9}

#: display units offered per unit (name, factor): value_display = factor * value_unit (FMI 3.0, 2.4.3)
DISPLAY_UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "m": (("mm", 1e3), ("um", 1e6)),
    "m/s": (("mm/s", 1e3),),
    "m/s2": (("mm/s2", 1e3),),
    "m2": (("mm2", 1e6),),
    "m3": (("mm3", 1e9), ("cm3", 1e6)),
    "Pa": (("kPa", 1e-3), ("MPa", 1e-6), ("GPa", 1e-9)),
    "kg": (("g", 1e3),),
    "kg/m3": (("g/cm3", 1e-3),),
    "N": (("mN", 1e3),),
    "N/m": (("N/mm", 1e-3),),
    "N.s/m": (("N.s/mm", 1e-3),),
    "N.m": (("N.mm", 1e3),),
    "J": (("mJ", 1e3),),
    "s": (("ms", 1e3),),
    "rad/s": (("deg/s", 180 / math.pi),),
    "1": (("%", 100.0),),
}
#: the display unit a variable of this unit shows by default (``displayUnit`` attribute)
DEFAULT_DISPLAY = {"m": "mm", "m/s": "mm/s", "m/s2": "mm/s2", "m2": "mm2", "m3": "mm3", "Pa": "MPa", "kg": "g",
                   "kg/m3": "g/cm3", "N/m": "N/mm"}


def _symbol(token: str) -> tuple[dict[str, int], float]:
    if token in _SYMBOLS:
        return _SYMBOLS[token]
    if len(token) > 1 and token[0] in _PREFIXES and token[1:] in _SYMBOLS and token[1:] not in ("1", "%"):
        exps, factor = _SYMBOLS[token[1:]]
        return exps, factor * _PREFIXES[token[0]]
    raise ValueError(f"unknown unit symbol {token!r}")


def _factors(text: str, sign: int, exps: dict[str, int]) -> float:
    factor = 1.0
    text = text.strip()
    if text.startswith("(") and text.endswith(")"):
        inner, f = parse_unit(text[1:-1])
        for k, v in inner.items():
            exps[k] = exps.get(k, 0) + sign * v
        return f ** sign
    for item in text.split("."):
        m = re.fullmatch(r"([A-Za-z%]+|1)([+-]?\d+)?", item.strip())
        if not m:
            raise ValueError(f"cannot parse unit factor {item!r}")
        e, f = _symbol(m.group(1))
        p = int(m.group(2)) if m.group(2) else 1
        for k, v in e.items():
            exps[k] = exps.get(k, 0) + sign * p * v
        factor *= f ** (sign * p)
    return factor


def parse_unit(unit: str) -> tuple[dict[str, int], float]:
    """Base-unit exponents and factor of a Modelica unit string ("N.s/m2" -> {kg: 1, m: -1, s: -1}, 1.0).

    Syntax of Modelica's unit strings: factors joined by '.', integer exponents written after the
    symbol ("m2", "s-1"), at most one '/', SI prefixes on symbols; "1" is dimensionless."""
    depth, slash = 0, -1
    for i, ch in enumerate(unit):
        depth += (ch == "(") - (ch == ")")
        if ch == "/" and depth == 0:
            if slash >= 0:
                raise ValueError(f"more than one '/' in unit {unit!r}")
            slash = i
    exps: dict[str, int] = {}
    if slash < 0:
        factor = _factors(unit, 1, exps)
    else:
        factor = _factors(unit[:slash], 1, exps) * _factors(unit[slash + 1:], -1, exps)
    return {k: v for k, v in exps.items() if v}, factor


def derivative_unit(unit: str) -> str:
    """The unit of der(x) for x in ``unit`` (unit/s), written the Modelica way: m -> m/s, m/s -> m/s2,
    1 -> 1/s, N/m -> N/(m.s)."""
    if unit in ("", "1"):
        return "1/s"
    if "/" not in unit:
        return f"{unit}/s"
    num, den = unit.split("/", 1)
    if den.startswith("(") and den.endswith(")"):
        den = den[1:-1]
    parts = den.split(".")
    for i, p in enumerate(parts):
        m = re.fullmatch(r"s(\d*)", p)
        if m:
            parts[i] = f"s{int(m.group(1) or 1) + 1}"
            break
    else:
        parts.append("s")
    # Modelica's unit grammar takes one factor after '/', or a parenthesised expression
    return f"{num}/{parts[0]}" if len(parts) == 1 else f"{num}/({'.'.join(parts)})"


def _base_unit_attrs(unit: str) -> dict[str, str]:
    exps, factor = parse_unit(unit)
    attrs = {k: str(exps[k]) for k in BASE if exps.get(k)}
    if factor != 1.0:
        attrs["factor"] = short_literal(factor)
    return attrs


# ============================================================================ literals

def short_literal(x: float) -> str:
    """``repr(float(x))``, except that float noise is dropped: a value within 4 ulp of a decimal of at most
    12 significant digits is written as that decimal (-0.052000000000000005 -> -0.052). A genuine
    full-precision value (5.801786029325411) has no such decimal nearby and is kept as it is."""
    x = float(x)
    if not math.isfinite(x) or x == 0.0:
        return repr(x)
    for digits in range(1, 13):
        y = float(f"{x:.{digits}g}")
        if y == x or abs(y - x) <= 4 * math.ulp(x):
            return repr(y)
    return repr(x)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _fmt_literal(text: str) -> str:
    """``text`` as the literal part of a printf format inside a C string."""
    return text.replace("\\", "\\\\").replace('"', '\\"').replace("%", "%%").replace("\n", " ")


def _attr(value: str) -> str:
    return (value.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
            .replace("\n", "&#10;").replace("\t", "&#9;"))


# ============================================================================ the generated C: layout

@dataclass
class _Layout:
    counts: dict[str, int]
    names: dict[str, list[str]]   # x, y, u, w, p -> names in flat order

    @property
    def nx(self) -> int:
        return self.counts["N_STATES"]

    def vr_base(self) -> dict[str, int]:
        nx, ny, nu, nw, np_ = (len(self.names[k]) for k in "xyuwp")
        return {"x": 0, "xdot": nx, "y": 2 * nx, "u": 2 * nx + ny, "w": 2 * nx + ny + nu, "p": 2 * nx + ny + nu + nw,
                "time": 2 * nx + ny + nu + nw + np_ + self.counts.get("N_DISCRETE_REAL", 0) + self.counts.get("N_DISCRETE_VAL", 0)}

    def solve_y_names(self) -> list[str]:
        return self.names["x"] + self.names["y"] + self.names["w"]


def _layout(src: str) -> _Layout:
    counts = {k: int(v) for k, v in re.findall(r"^#define (N_[A-Z_]+)\s+(\d+)\s*$", src, re.M)}
    for key in ("N_STATES", "N_ALGEBRAICS", "N_INPUTS", "N_OUTPUTS", "N_PARAMETERS"):
        if key not in counts:
            raise PostprocessError(f"the generated C has no '#define {key} <n>'")
    names: dict[str, list[str]] = {}
    for kind in "xyuwp":
        m = re.search(rf"static const int {kind}_flat_offset\[\] = \{{(.*?)\}};", src, re.S)
        c = re.search(rf"static const int {kind}_var_count\[\] = \{{(.*?)\}};", src, re.S)
        if not m or not c:
            names[kind] = []
            continue
        entries = re.findall(r"(\d+),?\s*/\* (.*?) \*/", m.group(1))
        if [int(i) for i, _ in entries] != list(range(len(entries))):
            raise PostprocessError(f"{kind}_flat_offset is not 0, 1, 2, ...: array variables are not supported")
        if set(re.findall(r"\d+", c.group(1))) - {"1"}:
            raise PostprocessError(f"{kind}_var_count has entries other than 1: array variables are not supported")
        names[kind] = [n for _, n in entries]
    expect = {"x": "N_STATES", "y": "N_ALGEBRAICS", "u": "N_INPUTS", "w": "N_OUTPUTS", "p": "N_PARAMETERS"}
    for kind, key in expect.items():
        if len(names[kind]) != counts[key]:
            raise PostprocessError(f"{len(names[kind])} names in {kind}_flat_offset but {key} = {counts[key]}")
    return _Layout(counts, names)


# ============================================================================ dependencies

_MATH = {"fmin", "fmax", "pow", "sqrt", "fabs", "exp", "log", "log10", "sin", "cos", "tan", "asin", "acos", "atan",
         "atan2", "sinh", "cosh", "tanh", "floor", "ceil", "fmod", "isfinite", "exp2", "log2", "hypot", "cbrt"}
_NUMBER = re.compile(r"(?<![\w.])\d+\.?\d*(?:[eE][-+]?\d+)?")


def _section(src: str, start: str, end: str) -> str:
    a = src.find(start)
    if a < 0:
        raise KeyError(start)
    b = src.find(end, a + len(start))
    if b < 0:
        raise KeyError(end)
    return src[a + len(start):b]


def _dependencies(src: str, lay: _Layout) -> tuple[dict[int, list[int]] | None, dict[int, list[int]] | None, str]:
    """(output index -> known VRs, state index -> known VRs of its derivative, how) from the equations.

    Knowns are continuous states (VR = index) and inputs. Returns (None, None, reason) when a statement
    of the equation sections is not of the understood form."""
    nx, ny, nw = lay.nx, len(lay.names["y"]), len(lay.names["w"])
    np_, nu = len(lay.names["p"]), len(lay.names["u"])
    if lay.counts.get("N_DISCRETE_REAL", 0) or lay.counts.get("N_DISCRETE_VAL", 0) or lay.counts.get("N_EVENT_INDICATORS", 0):
        return None, None, "not derived: the model has discrete variables or event indicators"
    user_funcs = set(re.findall(r"^static double (\w+)\(", src, re.M)) - {"__rumoca_solve_y", "__rumoca_solve_p"}
    for fname in user_funcs:
        body = re.search(rf"^static double {fname}\([^)]*\) \{{(.*?)^\}}", src, re.S | re.M)
        if body and "m->" in body.group(1):
            return None, None, f"not derived: function {fname} reads the instance"
    try:
        alg = _section(src, "static void compute_algebraics(ModelInstance* m) {", "\n}\n")
        der = _section(src, "memset(m->xdot, 0, sizeof(m->xdot));", "m->dirty_values = 0;")
    except KeyError as exc:
        return None, None, f"not derived: no {exc} in the generated C"
    block = re.compile(r"\{\s*const int y_index = (\d+);\s*const double value = (.*?);\s*if \(!isfinite\(value\)\) \{\s*"
                       r"m->evaluation_error = 1;\s*(?:m->sg_bad_index = y_index;\s*)?return;\s*\}\s*"
                       r"__rumoca_solve_set_y\(m, y_index, value\);\s*\}", re.S)
    exprs: list[tuple[tuple[str, int], str]] = [(("y", int(m.group(1))), m.group(2)) for m in block.finditer(alg)]
    if block.sub("", alg).strip():
        return None, None, "not derived: compute_algebraics has statements of an unknown form"
    for stmt in (s.strip() for s in der.split(";")):
        if not stmt:
            continue
        m = re.fullmatch(r"double __r(\d+) = (.*)", stmt, re.S) or re.fullmatch(r"m->xdot\[(\d+)\] = (.*)", stmt, re.S)
        if not m:
            return None, None, f"not derived: unknown statement in compute_derivatives: {stmt[:60]!r}"
        exprs.append((("r" if stmt.startswith("double") else "xdot", int(m.group(1))), m.group(2)))
    ref = re.compile(r"__rumoca_solve_([yp])\(m, (\d+)\)|__r(\d+)\b")
    parsed = []
    for key, expr in exprs:
        refs = [(("y", int(i)) if k == "y" else ("p", int(i))) if k else ("r", int(r)) for k, i, r in ref.findall(expr)]
        rest = _NUMBER.sub(" ", ref.sub(" ", expr))
        unknown = set(re.findall(r"[A-Za-z_]\w*", rest)) - _MATH - user_funcs
        if unknown:
            return None, None, f"not derived: {key[0]}[{key[1]}] uses {sorted(unknown)[0]!r}"
        parsed.append((key, refs))
    # bit i < nx: state i; bit nx + j: input j
    known: dict[tuple[str, int], int] = {}
    defined = {key for key, _ in parsed}
    for key, refs in parsed:
        for r in refs:
            if r[0] == "y" and r[1] >= nx and r not in defined:
                return None, None, f"not derived: solve-y {r[1]} is read but never computed"
            if r[0] == "p" and r[1] >= np_ + nu:
                return None, None, "not derived: discrete variables in the equations"
    for _ in range(len(parsed) + 1):  # fixpoint; converges in one pass when blocks are in evaluation order
        changed = False
        for key, refs in parsed:
            bits = 0
            for kind, i in refs:
                if kind == "y":
                    bits |= (1 << i) if i < nx else known.get(("y", i), 0)
                elif kind == "p":
                    if i >= np_:
                        bits |= 1 << (nx + i - np_)
                else:
                    bits |= known.get(("r", i), 0)
            if known.get(key) != bits:
                known[key] = bits
                changed = True
        if not changed:
            break
    base = lay.vr_base()

    def vrs(bits: int) -> list[int]:
        out, i = [], 0
        while bits:
            if bits & 1:
                out.append(i if i < nx else base["u"] + (i - nx))
            bits >>= 1
            i += 1
        return out

    outputs = {}
    for j in range(nw):
        key = ("y", nx + ny + j)
        if key not in known:
            return None, None, f"not derived: output {lay.names['w'][j]} is never computed"
        outputs[j] = vrs(known[key])
    derivs = {}
    for i in range(nx):
        derivs[i] = vrs(known.get(("xdot", i), 0))
    n_dep = sum(map(len, outputs.values())) + sum(map(len, derivs.values()))
    return outputs, derivs, f"derived from the equations ({n_dep} dependencies)"


# ============================================================================ the generated C: patches

def _match_forward(text: str, i: int, open_ch: str, close_ch: str) -> int:
    """Index of the bracket closing the one at ``i`` (skips strings, chars and comments)."""
    depth, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == '"' or c == "'":
            j = i + 1
            while text[j] != c:
                j += 2 if text[j] == "\\" else 1
            i = j
        elif text.startswith("/*", i):
            i = text.index("*/", i) + 1
        elif text.startswith("//", i):
            i = text.index("\n", i)
        elif c == open_ch:
            depth += 1
        elif c == close_ch:
            depth -= 1
            if depth == 0:
                return i
        i += 1
    raise PostprocessError(f"unbalanced {open_ch}{close_ch}")


def _match_backward(text: str, i: int, open_ch: str, close_ch: str) -> int:
    """Index of the bracket opening the one closed at ``i`` (the generated boilerplate has no brackets in
    strings or comments inside function bodies)."""
    depth = 0
    while i >= 0:
        c = text[i]
        if c == close_ch:
            depth += 1
        elif c == open_ch:
            depth -= 1
            if depth == 0:
                return i
        i -= 1
    raise PostprocessError(f"unbalanced {open_ch}{close_ch}")


def _enclosing_open(text: str, i: int) -> int:
    """Index of the '{' of the innermost block around position ``i``."""
    depth = 0
    while i >= 0:
        c = text[i]
        if c == "}":
            depth += 1
        elif c == "{":
            if depth == 0:
                return i
            depth -= 1
        i -= 1
    raise PostprocessError("no enclosing block")


def _ends_with_if(text: str, i: int) -> int:
    """Start of an ``if`` keyword ending just before position ``i`` (blanks between), or -1."""
    j = i
    while j > 0 and text[j - 1] in " \t\r\n":
        j -= 1
    if text[j - 2:j] == "if" and not (text[j - 3].isalnum() or text[j - 3] == "_"):
        return j - 2
    return -1


def _skip_back(text: str, i: int) -> int:
    """Index of the last non-blank character before ``i``, skipping preprocessor lines."""
    while True:
        while i > 0 and text[i - 1] in " \t\r\n":
            i -= 1
        line_start = text.rfind("\n", 0, i) + 1
        if text[line_start:i].lstrip().startswith("#"):
            i = line_start
            continue
        return i - 1


def _split_or(cond: str) -> list[str]:
    terms, depth, start = [], 0, 0
    for i, ch in enumerate(cond):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and cond.startswith("||", i):
            terms.append(cond[start:i])
            start = i + 2
    terms.append(cond[start:])
    return [_norm(t) for t in terms]


def _norm(term: str) -> str:
    term = " ".join(term.split())
    while term.startswith("(") and _match_forward(term, 0, "(", ")") == len(term) - 1:
        term = term[1:-1].strip()
    return term


#: helper -> the FMI function whose call it serves (C expression of the name)
_API_OF = {
    "get_float64_by_vr": '"fmi3GetFloat64"', "set_float64_by_vr": '"fmi3SetFloat64"',
    "validate_float64_buffers": 'for_set ? "fmi3SetFloat64" : "fmi3GetFloat64"',
    "restore_integration_point": '"fmi3DoStep"', "rk4_integrate": '"fmi3DoStep"', "rk45_eval": '"fmi3DoStep"',
    "rk45_integrate": '"fmi3DoStep"',
}
#: helpers that log their own errors: a failed call of one of them is passed on without a second message
_LOGGING_HELPERS = ("validate_float64_buffers", "get_float64_by_vr", "set_float64_by_vr", "rk45_eval",
                    "rk4_integrate", "rk45_integrate", "sg_check_bounds")
_COUNT_NAMES = {"N_STATES": "continuous states", "N_DERIVATIVES": "continuous states", "N_EVENT_INDICATORS": "event indicators"}


def _term_message(term: str, fname: str) -> tuple[str, list[str]] | str:
    """(format, C arguments) of the message for a failed check ``term``; "bare" if nothing can be logged,
    "propagate" if the term is a call of a helper that logged already."""
    t = term
    if re.fullmatch(r"!(m|instance)", t):
        return "bare"
    if any(re.search(rf"\b{h}\(", t) for h in _LOGGING_HELPERS):
        return "propagate"
    rules: list[tuple[str, Callable[[re.Match], tuple[str, list[str]]]]] = [
        (r"(\w+)->state != (model\w+)", lambda m: (f"not allowed in state %s (only in {m[2][5:]})", [f"sg_state_name({m[1]}->state)"])),
        (r"!(\w+)->is_co_simulation", lambda m: ("only allowed for a Co-Simulation instance", [])),
        (r"(\w+)->is_co_simulation", lambda m: ("only allowed for a Model Exchange instance", [])),
        (r"(\w+)->is_co_simulation && !\1->event_mode_used",
         lambda m: ("not allowed for a Co-Simulation instance without event mode", [])),
        (r"!(\w+)->event_mode_used", lambda m: ("only allowed for a Co-Simulation instance in event mode", [])),
        (r"(\w+)->evaluation_error", lambda m: ("the model equations gave a non-finite value of %s at t = %.17g",
                                                [f"sg_solve_y_name({m[1]}->sg_bad_index)", f"{m[1]}->time"])),
        (r"!isfinite\(dxdt\[i\]\)", lambda m: ("der(%s) = %g is not finite at t = %.17g", ["sg_solve_y_name(i)", "dxdt[i]", "t"])),
        (r"!isfinite\((\w+)\)", lambda m: (f"{m[1]} = %g is not finite", [m[1]])),
        (r"(\w+) <= 0\.0", lambda m: (f"{m[1]} = %g must be > 0", [m[1]])),
        (r"(t_stop|stopTime) < (t_start|startTime)", lambda m: (f"{m[1]} = %.17g is below {m[2]} = %.17g", [m[1], m[2]])),
        (r"required > nValues|\(size_t\)count > nValues - required",
         lambda m: ("nValues = %zu is too small for the value references given", ["nValues"])),
        (r"saved->(\w+) != \1", lambda m: (f"the saved FMU state has another {m[1]} than this instance", [])),
        (r"seed_offset < 0|seed_offset >= N_SOLVE_SEEDS",
         lambda m: ("value reference %u in knowns is not a continuous state, input or parameter", ["(unsigned)knowns[j]"])),
        (r"u_offset < 0|u_offset \+ u_count > N_SOLVE_JACOBIAN_ROWS",
         lambda m: ("value reference %u in unknowns is not a state derivative (the only unknowns with directional "
                    "derivatives here)", ["(unsigned)unknowns[i]"])),
        (r"seed_idx \+ \(size_t\)\w+ >= nSeed|seed_idx != nSeed",
         lambda m: ("nSeed = %zu does not match the value references given", ["nSeed"])),
        (r"sens_idx \+ \(size_t\)\w+ >= nSensitivity|sens_idx != nSensitivity",
         lambda m: ("nSensitivity = %zu does not match the value references given", ["nSensitivity"])),
        (r"(\w+) && \(!isfinite\((\w+)\) \|\| \2 <= 0\.0\)", lambda m: (f"{m[2]} = %g must be finite and > 0", [m[2]])),
        (r"(\w+) && \(!isfinite\((\w+)\) \|\| \2 < (\w+)\)",
         lambda m: (f"{m[2]} = %.17g must be finite and >= {m[3]} = %.17g", [m[2], m[3]])),
        (r"(\w+) > 0 && !(\w+)", lambda m: (f"argument {m[2]} is NULL although {m[1]} = %zu", [f"(size_t){m[1]}"])),
        (r"!copy", lambda m: ("out of memory", [])),
        (r"!(\w+)", lambda m: (f"argument {m[1]} is NULL", [])),
        (r"(\w+) != (N_[A-Z_]+)", lambda m: (f"{m[1]} = %zu, but this FMU has %d {_COUNT_NAMES.get(m[2], m[2])}",
                                             [f"(size_t){m[1]}", f"(int){m[2]}"])),
        (r"size != sizeof\(ModelInstance\)", lambda m: ("size = %zu, expected %zu (the size of a serialized state)",
                                                        ["size", "sizeof(ModelInstance)"])),
        (r"N_SOLVE_JACOBIAN_ROWS == 0", lambda m: ("this FMU provides no directional derivatives", [])),
        (r"fabs\(currentCommunicationPoint - m->time\) > .*",
         lambda m: ("currentCommunicationPoint = %.17g differs from the FMU's time %.17g", ["currentCommunicationPoint", "m->time"])),
        (r"count <= 0", lambda m: ("value reference %u is not %s", [
            "(unsigned)valueReferences[i]",
            'for_set ? "a settable Float64 variable (continuous state, input or parameter)" : "a Float64 variable of this FMU"'])
         if fname == "validate_float64_buffers" else ("count <= 0", [])),
    ]
    for pattern, make in rules:
        m = re.fullmatch(pattern, t)
        if m:
            return make(m)
    return (f"refused: {_fmt_literal(t)}", [])


_FINAL_MESSAGES = {
    "get_float64_by_vr": ("value reference %u is not a Float64 variable of this FMU", ["(unsigned)vr"]),
    "set_float64_by_vr": ("value reference %u is not a settable Float64 variable (only continuous states, inputs and "
                          "parameters can be set)", ["(unsigned)vr"]),
    "restore_integration_point": ("integration stopped; the state was restored to t = %.17g", ["t"]),
}


def _log_call(inst: str, api: str, fmt: str, args: Sequence[str]) -> str:
    rest = "".join(f", {a}" for a in args)
    return f'sg_error({inst}, "%s: {fmt}", {api}{rest})'


def _patch_error_returns(src: str) -> tuple[str, dict[str, int]]:
    """Replace every ``return fmi3Error;`` in function bodies by a logging return (see module docstring)."""
    stats = {"logged": 0, "propagated": 0, "no_instance": 0}
    edits: list[tuple[int, int, str]] = []
    head = re.compile(r"^(?:FMI3_Export\s+)?(?:static\s+)?(?:inline\s+)?[A-Za-z_]\w*[\s*]+(\w+)\s*\(", re.M)
    for fm in head.finditer(src):
        fname = fm.group(1)
        p_open = fm.end() - 1
        p_close = _match_forward(src, p_open, "(", ")")
        k = p_close + 1
        while src[k] in " \t\r\n":
            k += 1
        if src[k] != "{":
            continue
        body_open = k
        body_close = src.find("\n}", body_open)
        body = src[body_open:body_close]
        if "return fmi3Error;" not in body:
            continue
        if _match_forward(src, body_open, "{", "}") != body_close + 1:
            raise PostprocessError(f"{fname}: the function body does not end with a '}}' in column 0")
        params = src[p_open + 1:p_close]
        has_m = bool(re.search(r"ModelInstance\s*\*\s*m\b", params))
        m_decl = src.find("ModelInstance* m = (ModelInstance*)instance;", body_open, body_close)
        api = _API_OF.get(fname, f'"{fname}"')
        for rm in re.finditer(r"return fmi3Error;", body):
            p = body_open + rm.start()
            p_end = p + len("return fmi3Error;")
            # m is in scope if it is a parameter, or declared earlier in the same preprocessor branch
            m_visible = 0 <= m_decl < p and not re.search(r"^\s*#", src[m_decl:p], re.M)
            inst = "m" if (has_m or m_visible) else "(const ModelInstance*)instance"
            prev = _skip_back(src, p)
            kind, cond, span = None, None, None
            if src[prev] == ")":
                o = _match_backward(src, prev, "(", ")")
                start = _ends_with_if(src, o)
                if start >= 0:
                    kind, cond, span = "if", src[o + 1:prev], (start, p_end)
            elif src[prev] == "{" and prev != body_open:
                after = p_end
                while src[after] in " \t\r\n":
                    after += 1
                q = _skip_back(src, prev)
                if src[after] == "}" and src[q] == ")":
                    o = _match_backward(src, q, "(", ")")
                    start = _ends_with_if(src, o)
                    if start >= 0:
                        kind, cond, span = "if", src[o + 1:q], (start, after + 1)
            if kind is None:
                blk = _enclosing_open(src, p - 1)
                if blk == body_open:
                    # a return at function level: a stub (only (void) casts before it, after the last
                    # preprocessor line) or the function's final fallback
                    seg = src[body_open + 1:p]
                    lines = seg.split("\n")
                    last_pp = max([i for i, line in enumerate(lines) if line.lstrip().startswith("#")], default=-1)
                    stmts = [x.strip() for x in "\n".join(lines[last_pp + 1:]).split(";")]
                    stub = all(not x or x.startswith("(void)") for x in stmts)
                    if fname in _FINAL_MESSAGES:
                        fmt, args = _FINAL_MESSAGES[fname]
                    elif stub:
                        fmt, args = "not supported by this FMU", []
                    else:
                        fmt, args = "failed", []
                    edits.append((p, p_end, f"return {_log_call(inst, api, fmt, args)};"))
                    stats["logged"] += 1
                    continue
                q = _skip_back(src, blk)
                kind, cond, span = "if-block", None, (p, p_end)
                if src[q] == ")":
                    o = _match_backward(src, q, "(", ")")
                    if _ends_with_if(src, o) >= 0:
                        cond = src[o + 1:q]
            if kind == "if":
                terms = _split_or(cond)
                indent = src[src.rfind("\n", 0, span[0]) + 1:span[0]]
                lines = []
                for t in terms:
                    msg = _term_message(t, fname)
                    if msg == "bare":
                        stats["no_instance"] += 1
                        lines.append(f"if ({t}) return fmi3Error;")
                    elif msg == "propagate":
                        stats["propagated"] += 1
                        lines.append(f"if ({t}) return fmi3Error;")
                    else:
                        stats["logged"] += 1
                        lines.append(f"if ({t}) return {_log_call(inst, api, msg[0], msg[1])};")
                edits.append((span[0], span[1], ("\n" + indent).join(lines)))
            else:
                msg = _term_message(_norm(cond), fname) if cond is not None else ("refused", [])
                if msg in ("bare", "propagate"):
                    stats["no_instance" if msg == "bare" else "propagated"] += 1
                    continue
                stats["logged"] += 1
                edits.append((span[0], span[1], f"return {_log_call(inst, api, msg[0], msg[1])};"))
    for a, b, text in sorted(edits, reverse=True):
        src = src[:a] + text + src[b:]
    # the buffer check that ends in a conditional expression
    old = "    return required == nValues ? fmi3OK : fmi3Error;"
    if old in src:
        src = src.replace(old, '    if (required != nValues) return sg_error(m, "%s: nValues = %zu, but the value references need %zu '
                                'values", for_set ? "fmi3SetFloat64" : "fmi3GetFloat64", nValues, required);\n    return fmi3OK;')
        stats["logged"] += 1
    return src, stats


def _replace_once(src: str, old: str, new: str, what: str, count: int = 1) -> str:
    n = src.count(old)
    if n != count:
        raise PostprocessError(f"{what}: expected {count} occurrence(s) of {old[:70]!r} in the generated C, found {n}")
    return src.replace(old, new)


_INSTANTIATE_TERMS = {
    "!instanceName": ("instanceName is NULL", []),
    "!instantiationToken": ("instantiationToken is NULL", []),
    "!RUMOCA_COSIM_SUPPORTED": ("Co-Simulation is not supported by this FMU", []),
    "eventModeUsed": ("eventModeUsed = true is not supported (no event mode in Co-Simulation)", []),
    "earlyReturnAllowed": ("earlyReturnAllowed = true is not supported", []),
    "nRequiredIntermediateVariables != 0": ("intermediate variable access is not supported", []),
    "strcmp(instantiationToken, MODEL_INSTANTIATION_TOKEN) != 0":
        ('instantiationToken \\"%s\\" does not match this FMU\'s \\"%s\\" (modelDescription.xml and binary differ)',
         ["instantiationToken", "MODEL_INSTANTIATION_TOKEN"]),
}


def _patch_instantiate(src: str) -> str:
    for fname, flag in (("fmi3InstantiateModelExchange", "0"), ("fmi3InstantiateCoSimulation", "1")):
        a = src.index(f"FMI3_Export fmi3Instance {fname}(")
        b = src.index("\n}\n", a)
        body = src[a:b]
        m = re.search(r"if \((.*?)\) \{\s*return NULL;\s*\}", body, re.S)
        if not m:
            raise PostprocessError(f"{fname}: no argument check of the known form")
        indent = "    "
        lines = []
        for t in _split_or(m.group(1)):
            if t not in _INSTANTIATE_TERMS:
                raise PostprocessError(f"{fname}: unknown check {t!r}")
            fmt, args = _INSTANTIATE_TERMS[t]
            rest = "".join(f", {x}" for x in args)
            lines.append(f'if ({t}) {{\n{indent}    sg_log_callback(logMessage, instanceEnvironment, "{fname}: {fmt}"{rest});\n'
                         f"{indent}    return NULL;\n{indent}}}")
        body = body[:m.start()] + ("\n" + indent).join(lines) + body[m.end():]
        body = _replace_once(body, "    if (!m) return NULL;\n",
                             f'    if (!m) {{\n        sg_log_callback(logMessage, instanceEnvironment, "{fname}: out of memory");\n'
                             "        return NULL;\n    }\n", fname)
        body = _replace_once(body, f"    m->is_co_simulation = {flag};\n",
                             f"    m->is_co_simulation = {flag};\n    m->sg_logger = logMessage;\n    m->sg_log_errors = 1;\n"
                             "    m->instance_environment = instanceEnvironment;\n", fname)
        src = src[:a] + body + src[b:]
    old = "    (void)logMessage; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;\n    return NULL;"
    src = _replace_once(src, old, "    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;\n"
                        '    sg_log_callback(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: Scheduled '
                        'Execution is not supported by this FMU");\n    return NULL;', "fmi3InstantiateScheduledExecution")
    return src


def _helpers(lay: _Layout, bounds: list[tuple[int, str, str, float, float, bool, bool, str]]) -> str:
    names = ",\n".join(f"    {_c_string(n)}" for n in lay.solve_y_names()) or '    ""'
    rows = []
    for vr, name, unit, lo, hi, lo_open, hi_open, rule in bounds:
        def c(v: float) -> str:
            return "-INFINITY" if v == -math.inf else "INFINITY" if v == math.inf else repr(float(v))
        rows.append(f"    {{{vr}u, {_c_string(name)}, {_c_string(unit)}, {c(lo)}, {c(hi)}, {int(lo_open)}, {int(hi_open)}, {_c_string(rule)}}}")
    if rows:
        table = "static const SgBound sg_bounds[] = {\n" + ",\n".join(rows) + "\n};\n#define SG_N_BOUNDS (sizeof(sg_bounds) / sizeof(sg_bounds[0]))\n"
        check = """static fmi3Status sg_check_bounds(const ModelInstance* m, fmi3ValueReference vr, const fmi3Float64* values) {
    size_t lo = 0, hi = SG_N_BOUNDS;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        if (sg_bounds[mid].vr < vr) lo = mid + 1; else hi = mid;
    }
    if (lo == SG_N_BOUNDS || sg_bounds[lo].vr != vr) return fmi3OK;
    {
        const SgBound* b = &sg_bounds[lo];
        const double v = values[0];
        if (!isfinite(v) || v < b->lo || v > b->hi || (b->lo_open && v == b->lo) || (b->hi_open && v == b->hi)) {
            return sg_error(m, "fmi3SetFloat64: %s = %.15g%s%s refused: %s", b->name, v, b->unit[0] ? " " : "", b->unit, b->rule);
        }
    }
    return fmi3OK;
}
"""
    else:
        table = ""
        check = """static fmi3Status sg_check_bounds(const ModelInstance* m, fmi3ValueReference vr, const fmi3Float64* values) {
    (void)m; (void)vr; (void)values;
    return fmi3OK;
}
"""
    return f"""
/* =========================================================================
 * Added by orchestrator/fmu/postprocess.py (softgrasp): error messages through
 * the logger, names for them, and the parameter bounds checked by fmi3SetFloat64.
 * ========================================================================= */
#include <stdarg.h>

static void sg_vlog(fmi3LogMessageCallback cb, fmi3InstanceEnvironment env, fmi3Status status,
                    const char* category, const char* fmt, va_list ap) {{
    char buf[1024];
    if (!cb) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    cb(env, status, category, buf);
}}

static void sg_log_callback(fmi3LogMessageCallback cb, fmi3InstanceEnvironment env, const char* fmt, ...) {{
    va_list ap;
    va_start(ap, fmt);
    sg_vlog(cb, env, fmi3Error, "logError", fmt, ap);
    va_end(ap);
}}

static fmi3Status sg_error(const ModelInstance* m, const char* fmt, ...) {{
    if (m && m->sg_logger && m->sg_log_errors) {{
        va_list ap;
        va_start(ap, fmt);
        sg_vlog(m->sg_logger, m->instance_environment, fmi3Error, "logError", fmt, ap);
        va_end(ap);
    }}
    return fmi3Error;
}}

static const char* sg_state_name(ModelState s) {{
    switch (s) {{
    case modelStartAndEnd: return "StartAndEnd";
    case modelInstantiated: return "Instantiated";
    case modelInitializationMode: return "InitializationMode";
    case modelContinuousTimeMode: return "ContinuousTimeMode";
    case modelEventMode: return "EventMode";
    case modelStepMode: return "StepMode";
    case modelTerminated: return "Terminated";
    case modelError: return "Error";
    case modelConfigurationMode: return "ConfigurationMode";
    }}
    return "unknown";
}}

static const char* const sg_solve_y_names[] = {{
{names}
}};

static const char* sg_solve_y_name(int i) {{
    return (i >= 0 && i < (int)(sizeof(sg_solve_y_names) / sizeof(sg_solve_y_names[0]))) ? sg_solve_y_names[i] : "(unknown)";
}}

typedef struct {{
    fmi3ValueReference vr;
    const char* name;
    const char* unit;
    double lo;
    double hi;
    int lo_open;
    int hi_open;
    const char* rule;
}} SgBound;

{table}
{check}"""


_GLIBC_229 = ("exp", "exp2", "log", "log2", "pow")


def _patch_c(src: str, *, token: str, lay: _Layout, nominals: list[float], bounds, start_changes: dict[str, tuple[str, str]]) -> tuple[str, dict[str, int]]:
    # 5. instantiation token
    src, n = re.subn(r'^#define MODEL_INSTANTIATION_TOKEN "[^"]*"$', f'#define MODEL_INSTANTIATION_TOKEN "{token}"', src, flags=re.M)
    if n != 1:
        raise PostprocessError("no '#define MODEL_INSTANTIATION_TOKEN' in the generated C")
    # 4. logging: error returns first (on rumoca's text), then the structural additions
    src, stats = _patch_error_returns(src)
    src = _replace_once(src, "} ModelInstance;\n",
                        "    fmi3LogMessageCallback sg_logger;\n    fmi3Boolean  sg_log_errors;\n    int          sg_bad_index;\n"
                        "} ModelInstance;\n" + _helpers(lay, bounds), "instance struct")
    src = _patch_instantiate(src)
    src, n = re.subn(r"(const int y_index = \d+;\n\s*const double value = [^\n]*;\n(\s*)if \(!isfinite\(value\)\) \{\n\s*"
                     r"m->evaluation_error = 1;\n)", r"\1\2    m->sg_bad_index = y_index;\n", src)
    if n != len(re.findall(r"const int y_index = \d+;", src)):
        raise PostprocessError("not every equation block of compute_algebraics has the known form")
    src = _replace_once(src, "    m->evaluation_error = 0;\n    /* Compute algebraics first",
                        "    m->evaluation_error = 0;\n    m->sg_bad_index = -1;\n    /* Compute algebraics first", "compute_derivatives")
    src = _replace_once(src, "    const fmi3Boolean early_return_allowed = m->early_return_allowed;\n",
                        "    const fmi3Boolean early_return_allowed = m->early_return_allowed;\n"
                        "    const fmi3LogMessageCallback sg_logger = m->sg_logger;\n"
                        "    const fmi3Boolean sg_log_errors = m->sg_log_errors;\n", "fmi3SetFMUState")
    src = _replace_once(src, "    m->early_return_allowed = early_return_allowed;\n    m->dirty_values = 1;\n",
                        "    m->early_return_allowed = early_return_allowed;\n    m->sg_logger = sg_logger;\n"
                        "    m->sg_log_errors = sg_log_errors;\n    m->dirty_values = 1;\n", "fmi3SetFMUState")
    src = _replace_once(src, "    copy->intermediateUpdate = NULL;\n", "    copy->intermediateUpdate = NULL;\n    copy->sg_logger = NULL;\n",
                        "fmi3GetFMUState/fmi3DeserializeFMUState", count=2)
    src = _replace_once(src, "    (void)loggingOn; (void)nCategories; (void)categories;\n    return fmi3OK;", """    {
        ModelInstance* sg_m = (ModelInstance*)instance;
        size_t i;
        if (nCategories == 0) {
            sg_m->sg_log_errors = loggingOn;
            return fmi3OK;
        }
        for (i = 0; i < nCategories; i++) {
            if (strcmp(categories[i] ? categories[i] : "", "logAll") == 0 || strcmp(categories[i] ? categories[i] : "", "logError") == 0 ||
                strcmp(categories[i] ? categories[i] : "", "logStatusWarning") == 0) {
                sg_m->sg_log_errors = loggingOn;
            } else {
                return sg_error(sg_m, "fmi3SetDebugLogging: unknown log category \\"%s\\" (known: logAll, logError, logStatusWarning)",
                                categories[i] ? categories[i] : "(NULL)");
            }
        }
    }
    return fmi3OK;""", "fmi3SetDebugLogging")
    # min/max: refused in fmi3SetFloat64
    src = _replace_once(src, "static fmi3Status set_float64_by_vr(ModelInstance* m, fmi3ValueReference vr, const fmi3Float64* values, int* count) {\n",
                        "static fmi3Status set_float64_by_vr(ModelInstance* m, fmi3ValueReference vr, const fmi3Float64* values, int* count) {\n"
                        "    {\n        const fmi3Status sg_status = sg_check_bounds(m, vr, values);\n"
                        "        if (sg_status != fmi3OK) {\n            *count = 0;\n            return sg_status;\n        }\n    }\n",
                        "set_float64_by_vr")
    # 2. nominals of the continuous states
    a = src.index("FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(")
    b = src.index("\n}\n", a)
    body = src[a:b]
    found = [int(i) for i in re.findall(r"^\s*nominals\[(\d+)\] = 1\.0;$", body, re.M)]
    if found != list(range(lay.nx)):
        raise PostprocessError("fmi3GetNominalsOfContinuousStates does not set nominals[0..N_STATES-1] = 1.0")
    body = re.sub(r"^(\s*)nominals\[(\d+)\] = 1\.0;$", lambda m: f"{m[1]}nominals[{m[2]}] = {repr(float(nominals[int(m[2])]))};",
                  body, flags=re.M)
    src = src[:a] + body + src[b:]
    # 7. start values: the same literal as in the XML
    if start_changes:
        a = src.index("static void initialize_defaults(ModelInstance* m) {")
        b = src.index("\n}\n", a)
        body = src[a:b]
        done = set()

        def alias_sub(m: re.Match) -> str:
            name = m.group(6)
            if name in start_changes:
                old, new = start_changes[name]
                if float(m[3]) != float(old):
                    raise PostprocessError(f"{name}: start {old} in the XML but {m[3]} in initialize_defaults")
                done.add(name)
                return f"{m[1]}{m[2]} = {new};\n{m[4]}m->{m[5]}"
            return m.group(0)

        body = re.sub(r"^(\s*)(\w+) = ([^;\n]+);\n(\s*)m->(\w\[\d+\] = \2;  /\* (.+?) \*/)", alias_sub, body, flags=re.M)

        def direct_sub(m: re.Match) -> str:
            name = m.group(4)
            if name in start_changes and name not in done:
                old, new = start_changes[name]
                if float(m[3]) != float(old):
                    raise PostprocessError(f"{name}: start {old} in the XML but {m[3]} in initialize_defaults")
                done.add(name)
                return f"{m[1]}m->{m[2]} = {new};  /* {name} */"
            return m.group(0)

        body = re.sub(r"^(\s*)m->(\w\[\d+\]) = ([-+0-9.eE]+);  /\* (.+?) \*/$", direct_sub, body, flags=re.M)
        missing = set(start_changes) - done
        if missing:
            raise PostprocessError(f"start values of {sorted(missing)[:3]} not found in initialize_defaults")
        src = src[:a] + body + src[b:]
    # 6. glibc: bind the math functions versioned anew in glibc 2.29 to their baseline versions
    used = [f for f in _GLIBC_229 if re.search(rf"\b{f}\(", src)]
    if used:
        lines = "\n".join(f'__asm__(".symver {f},{f}@GLIBC_2.2.5");' for f in used)
        src = _replace_once(src, '#include "fmi3Functions.h"\n',
                            '#include "fmi3Functions.h"\n\n/* softgrasp: run on glibc < 2.29 too (the 2.2.5 versions of these are the same\n'
                            "   code behind the legacy error-handling wrapper); define SG_NO_SYMVER to link the default versions */\n"
                            "#if defined(__GLIBC__) && defined(__x86_64__) && !defined(SG_NO_SYMVER)\n" + lines + "\n#endif\n",
                            "includes")
    return src, stats


def _cmakelists(ident: str) -> str:
    return f"""cmake_minimum_required(VERSION 3.10)
project({ident} C)

# Written by orchestrator/fmu/postprocess.py: builds binaries/<platform>/{ident}.<so|dylib|dll>.
set(CMAKE_C_STANDARD 99)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

add_library({ident} SHARED {ident}.c)
# the binary is named after the modelIdentifier, without the 'lib' prefix
set_target_properties({ident} PROPERTIES PREFIX "" OUTPUT_NAME "{ident}")
if(MSVC)
  target_compile_options({ident} PRIVATE /W3)
else()
  target_compile_options({ident} PRIVATE -Wall)
endif()
if(NOT WIN32)
  target_link_libraries({ident} PRIVATE m)
endif()

string(TOLOWER "${{CMAKE_SYSTEM_PROCESSOR}}" FMU_PROCESSOR)
if(FMU_PROCESSOR MATCHES "^(arm64|aarch64)$")
  set(FMU_ARCH "aarch64")
elseif(FMU_PROCESSOR MATCHES "^(amd64|x86_64)$")
  set(FMU_ARCH "x86_64")
else()
  message(FATAL_ERROR "Unsupported architecture for FMI 3.0 FMU packaging: ${{CMAKE_SYSTEM_PROCESSOR}}")
endif()

if(WIN32)
  set(FMU_PLATFORM "${{FMU_ARCH}}-windows")
elseif(APPLE)
  set(FMU_PLATFORM "${{FMU_ARCH}}-darwin")
elseif(UNIX)
  set(FMU_PLATFORM "${{FMU_ARCH}}-linux")
else()
  message(FATAL_ERROR "Unsupported platform for FMI 3.0 FMU packaging")
endif()

install(TARGETS {ident}
    RUNTIME DESTINATION binaries/${{FMU_PLATFORM}}
    LIBRARY DESTINATION binaries/${{FMU_PLATFORM}})
"""


# ============================================================================ the model description

_VAR_ORDER = ("name", "valueReference", "description", "causality", "variability", "initial", "canHandleMultipleSetPerTimeInstant",
              "intermediateUpdate", "previous", "clocks", "derivative", "reinit", "declaredType", "quantity", "unit", "displayUnit",
              "relativeQuantity", "unbounded", "min", "max", "nominal", "start")


def _element(tag: str, attrs: Mapping[str, str], indent: str, children: Sequence[str] = ()) -> list[str]:
    text = indent + "<" + tag + "".join(f' {k}="{_attr(v)}"' for k, v in attrs.items())
    if not children:
        return [text + "/>"]
    return [text + ">", *children, f"{indent}</{tag}>"]


def _copy(el: ET.Element, indent: str) -> list[str]:
    kids = [line for c in el for line in _copy(c, indent + "  ")]
    return _element(el.tag, dict(el.attrib), indent, kids)


def _info_for(name: str, variables: Mapping[str, VariableInfo], patterns: Sequence[tuple[re.Pattern, object]]
              ) -> tuple[VariableInfo | None, bool]:
    """(info, exact) for ``name``."""
    if name in variables:
        return variables[name], True
    for rx, info in patterns:
        m = rx.fullmatch(name)
        if m:
            if callable(info):
                return info(m), False
            if info.description and m.groups():
                return replace(info, description=info.description.format(*m.groups())), False
            return info, False
    return None, False


def _bound_rule(lo: float, hi: float, lo_open: bool, hi_open: bool, unit: str) -> str:
    u = "" if unit in ("", "1") else f" {unit}"

    def g(v: float) -> str:
        return f"{v:.15g}"

    if lo == -math.inf and hi == math.inf:
        return "must be finite"
    if hi == math.inf:
        return f"must be {'>' if lo_open else '>='} {g(lo)}{u}"
    if lo == -math.inf:
        return f"must be {'<' if hi_open else '<='} {g(hi)}{u}"
    return f"must be in {'(' if lo_open else '['}{g(lo)}, {g(hi)}{')' if hi_open else ']'}{u}"


def postprocess(gen_dir: str | Path, *, model_identifier: str, default_experiment: Mapping[str, float] | None = None,
                variables: Mapping[str, VariableInfo] | None = None,
                patterns: Sequence[tuple[str, VariableInfo | Callable[[re.Match], VariableInfo]]] = (),
                keep_locals: Callable[[str], bool] | None = None,
                exclusive_bounds: Callable[[str, str, float | None, float | None], tuple[bool, bool]] | None = None,
                dependencies: bool = True, model_name: str | None = None) -> PostprocessReport:
    """Post-process rumoca's output folder ``gen_dir`` in place (before compiling; see the module docstring).

    ``model_identifier``: the new modelIdentifier (a C identifier); ``default_experiment``: keys
    startTime, stopTime, tolerance, stepSize (FMI names) or StartTime, StopTime, Tolerance, Interval
    (Modelica names); ``variables``: table by exact name (these locals are kept); ``patterns``:
    (regular expression, info) pairs tried in order on names not in ``variables`` (full match);
    ``keep_locals``: which other local variables to keep (default: none); ``exclusive_bounds(name,
    unit, min, max) -> (min_exclusive, max_exclusive)``: a rule for bounds the table does not settle.
    Raises :class:`PostprocessError` if the folder is not of the known form; nothing is written then.
    """
    gen = Path(gen_dir)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", model_identifier):
        raise PostprocessError(f"modelIdentifier {model_identifier!r} is not a C identifier")
    variables = dict(variables or {})
    compiled = [(re.compile(p), info) for p, info in patterns]
    md_path = gen / "modelDescription.xml"
    xml_before = md_path.read_bytes()
    root = ET.fromstring(xml_before)
    if root.tag != "fmiModelDescription" or not str(root.get("fmiVersion", "")).startswith("3."):
        raise PostprocessError("modelDescription.xml is not an FMI 3.0 model description")
    idents = {el.get("modelIdentifier") for el in root if el.tag in ("ModelExchange", "CoSimulation", "ScheduledExecution")}
    if len(idents) != 1:
        raise PostprocessError(f"expected one modelIdentifier, found {sorted(map(str, idents))}")
    old_ident = idents.pop()
    c_old = gen / "sources" / f"{old_ident}.c"
    if not c_old.exists():
        raise PostprocessError(f"sources/{old_ident}.c is missing")
    src = c_old.read_text()
    if "sg_error(" in src:
        raise PostprocessError(f"sources/{old_ident}.c is already post-processed (run postprocess on rumoca's output)")
    lay = _layout(src)
    base = lay.vr_base()

    mv = root.find("ModelVariables")
    ms = root.find("ModelStructure")
    if mv is None or ms is None:
        raise PostprocessError("modelDescription.xml has no ModelVariables or ModelStructure")
    var_els = list(mv)
    by_vr = {int(el.get("valueReference")): el for el in var_els}
    by_name = {el.get("name"): el for el in var_els}
    # the XML and the C must describe the same layout (the C addresses variables by these references)
    for kind in "xyuwp":
        for i, name in enumerate(lay.names[kind]):
            el = by_vr.get(base[kind] + i)
            if el is None or el.get("name") != name:
                raise PostprocessError(f"value reference {base[kind] + i} is {el.get('name') if el is not None else None!r} "
                                       f"in the XML but {name!r} in the C")
    states = {int(el.get("derivative")) for el in var_els if el.get("derivative") is not None}
    if states != set(range(lay.nx)):
        raise PostprocessError("the derivative attributes do not name the states 0..N_STATES-1")
    state_name = {i: lay.names["x"][i] for i in range(lay.nx)}

    undescribed_before = sum(1 for el in var_els if not el.get("description"))
    notes: list[str] = []
    kept: list[ET.Element] = []
    for el in var_els:
        name, caus = el.get("name"), el.get("causality", "local")
        vr = int(el.get("valueReference"))
        is_state_or_der = vr < 2 * lay.nx
        if caus != "local" or is_state_or_der or name in variables or (keep_locals is not None and keep_locals(name)):
            kept.append(el)

    # resolve attributes
    units_used: set[str] = set()
    no_unit: list[str] = []
    start_changes: dict[str, tuple[str, str]] = {}
    denoised: dict[str, tuple[str, str]] = {}
    bounds = []
    nominals = [1.0] * lay.nx
    var_lines: list[str] = []
    resolved_units: dict[str, str] = {}
    undescribed: list[str] = []
    for el in kept:  # units of states first (der(x) needs them)
        info, _exact = _info_for(el.get("name"), variables, compiled)
        unit = (info.unit if info and info.unit is not None else None) or el.get("unit")
        if unit:
            resolved_units[el.get("name")] = unit
    for el in kept:
        name = el.get("name")
        vr = int(el.get("valueReference"))
        attrs = dict(el.attrib)
        info, exact = _info_for(name, variables, compiled)
        info = info or VariableInfo()
        der_of = state_name.get(int(attrs["derivative"])) if "derivative" in attrs else None
        unit = info.unit if info.unit is not None else attrs.get("unit")
        if not unit and der_of is not None and der_of in resolved_units:
            unit = derivative_unit(resolved_units[der_of])
        if unit:
            parse_unit(unit)  # refuse what we cannot express
            attrs["unit"] = unit
            units_used.add(unit)
        elif el.get("causality") != "independent":
            no_unit.append(name)
        if info.description is not None and (exact or not attrs.get("description")):
            attrs["description"] = info.description
        elif not attrs.get("description") and der_of is not None:
            attrs["description"] = f"Time derivative of {der_of}"
        disp = info.display_unit if info.display_unit is not None else DEFAULT_DISPLAY.get(unit or "")
        if disp:
            if disp not in {d for d, _ in DISPLAY_UNITS.get(unit or "", ())}:
                raise PostprocessError(f"{name}: display unit {disp!r} is not defined for unit {unit!r}")
            attrs["displayUnit"] = disp
        for key in ("min", "max"):
            value = getattr(info, key)
            if value is not None:
                attrs[key] = repr(float(value))
            elif key in attrs:
                attrs[key] = repr(float(attrs[key]))
        if info.nominal is not None:
            if not (info.nominal > 0 and math.isfinite(info.nominal)):
                raise PostprocessError(f"{name}: nominal must be finite and > 0, got {info.nominal}")
            attrs["nominal"] = repr(float(info.nominal))
            if vr < lay.nx:
                nominals[vr] = float(info.nominal)
        elif "nominal" in attrs:
            attrs["nominal"] = repr(float(attrs["nominal"]))
        if "start" in attrs:
            old = attrs["start"]
            new = short_literal(float(old))
            if float(new) != float(old):
                start_changes[name] = (old, new)
                denoised[name] = (old, new)
            attrs["start"] = new
        if el.get("causality") in ("parameter", "input") and (el.get("causality") == "parameter" or "min" in attrs or "max" in attrs):
            lo = float(attrs["min"]) if "min" in attrs else -math.inf
            hi = float(attrs["max"]) if "max" in attrs else math.inf
            rule_lo, rule_hi = (exclusive_bounds(name, unit or "", None if lo == -math.inf else lo, None if hi == math.inf else hi)
                                if exclusive_bounds else (False, False))
            lo_open = info.min_exclusive if info.min_exclusive is not None else rule_lo
            hi_open = info.max_exclusive if info.max_exclusive is not None else rule_hi
            bounds.append((vr, name, "" if unit in (None, "", "1") else unit, lo, hi, bool(lo_open and lo != -math.inf),
                           bool(hi_open and hi != math.inf), _bound_rule(lo, hi, lo_open, hi_open, unit or "")))
        if not attrs.get("description") and el.get("causality") != "independent":
            undescribed.append(name)
        ordered = {k: attrs[k] for k in _VAR_ORDER if k in attrs}
        ordered.update({k: v for k, v in attrs.items() if k not in ordered})
        var_lines += _element(el.tag, ordered, "    ", [line for c in el for line in _copy(c, "      ")])
    bounds.sort()

    # model structure: every referenced variable must be kept
    kept_vrs = {int(el.get("valueReference")) for el in kept}
    outputs_dep, derivs_dep, dep_how = (_dependencies(src, lay) if dependencies else (None, None, "not requested"))
    structure_lines: list[str] = []
    for el in ms:
        attrs = dict(el.attrib)
        vr = int(attrs["valueReference"])
        if vr not in kept_vrs:
            raise PostprocessError(f"ModelStructure/{el.tag} references value reference {vr}, which is not kept")
        if el.tag == "Output" and outputs_dep is not None and "dependencies" not in attrs:
            attrs["dependencies"] = " ".join(map(str, outputs_dep[vr - base["w"]]))
        if el.tag == "ContinuousStateDerivative" and derivs_dep is not None and "dependencies" not in attrs:
            attrs["dependencies"] = " ".join(map(str, derivs_dep[vr - base["xdot"]]))
        structure_lines += _element(el.tag, attrs, "    ")

    # units
    unit_lines = []
    for unit in sorted(units_used):
        kids = _element("BaseUnit", _base_unit_attrs(unit), "      ")
        kids += [line for name, factor in DISPLAY_UNITS.get(unit, ()) for line in
                 _element("DisplayUnit", {"name": name, "factor": repr(float(factor))}, "      ")]
        unit_lines += _element("Unit", {"name": unit}, "    ", kids)

    # the document
    placeholder = "@@SOFTGRASP-INSTANTIATION-TOKEN@@"
    top = {k: v for k, v in root.attrib.items()}
    top["instantiationToken"] = placeholder
    if model_name:
        top["modelName"] = model_name
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    out.append("<fmiModelDescription" + "".join(f'\n    {k}="{_attr(v)}"' for k, v in top.items()) + ">")
    for el in root:
        if el.tag in ("ModelExchange", "CoSimulation", "ScheduledExecution"):
            attrs = dict(el.attrib)
            attrs["modelIdentifier"] = model_identifier
            out += _element(el.tag, attrs, "  ", [line for c in el for line in _copy(c, "    ")])
    if unit_lines:
        out += ["  <UnitDefinitions>", *unit_lines, "  </UnitDefinitions>"]
    for el in root:
        if el.tag in ("TypeDefinitions", "LogCategories"):
            out += _copy(el, "  ")
    exp = _experiment_attrs(default_experiment) if default_experiment else None
    if exp is None:
        old = root.find("DefaultExperiment")
        if old is not None:
            out += _copy(old, "  ")
    else:
        out += _element("DefaultExperiment", exp, "  ")
    for el in root:
        if el.tag == "Annotations":
            out += _copy(el, "  ")
    out += ["  <ModelVariables>", *var_lines, "  </ModelVariables>", "  <ModelStructure>", *structure_lines, "  </ModelStructure>",
            "</fmiModelDescription>", ""]
    xml_text = "\n".join(out)
    c_text, stats = _patch_c(src, token=placeholder, lay=lay, nominals=nominals, bounds=bounds, start_changes=start_changes)
    digest = hashlib.sha256(xml_text.encode() + b"\0" + c_text.encode()).hexdigest()
    token = "{" + f"{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}" + "}"
    xml_text = xml_text.replace(placeholder, token)
    c_text = c_text.replace(placeholder, token)
    ET.fromstring(xml_text.encode())  # well-formed

    # write
    md_path.write_text(xml_text)
    c_new = gen / "sources" / f"{model_identifier}.c"
    if c_new != c_old:
        c_old.unlink()
    c_new.write_text(c_text)
    (gen / "sources" / "CMakeLists.txt").write_text(_cmakelists(model_identifier))
    bd = gen / "sources" / "buildDescription.xml"
    if bd.exists():
        text = bd.read_text().replace(f'"{old_ident}"', f'"{model_identifier}"').replace(f'"{old_ident}.c"', f'"{model_identifier}.c"')
        bd.write_text(text)
    build_sh = gen / "build.sh"
    if build_sh.exists() and old_ident != model_identifier:
        build_sh.write_text(build_sh.read_text().replace(old_ident, model_identifier))
    if stats.get("propagated"):
        notes.append(f"{stats['propagated']} bare returns pass on an error a helper already logged")
    if stats.get("no_instance"):
        notes.append(f"{stats['no_instance']} bare returns are checks of a NULL instance (no logger to call)")
    return PostprocessReport(
        model_identifier=model_identifier, old_identifier=old_ident, instantiation_token=token,
        xml_bytes_before=len(xml_before), xml_bytes_after=len(xml_text.encode()),
        variables_before=len(var_els), variables_after=len(kept), undescribed_before=undescribed_before,
        undescribed_after=len(undescribed), states=lay.nx, units=sorted(units_used), no_unit=no_unit,
        denoised_starts=denoised, bounds_checked=len(bounds), error_returns=stats, dependencies=dep_how, notes=notes)


# ============================================================================ default experiment

_EXP_KEYS = {"StartTime": "startTime", "StopTime": "stopTime", "Tolerance": "tolerance", "Interval": "stepSize",
             "startTime": "startTime", "stopTime": "stopTime", "tolerance": "tolerance", "stepSize": "stepSize"}


def _experiment_attrs(exp: Mapping[str, float]) -> dict[str, str]:
    out = {}
    for key, value in exp.items():
        if key not in _EXP_KEYS:
            raise PostprocessError(f"unknown DefaultExperiment key {key!r}")
        out[_EXP_KEYS[key]] = short_literal(float(value))
    return {k: out[k] for k in ("startTime", "stopTime", "tolerance", "stepSize") if k in out}
