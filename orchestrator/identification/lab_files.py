"""Reading compression test files as labs export them (CSV or Excel) into nominal strain / stress in SI.

It reads files nobody has cleaned up:

* **Header row found automatically** after title, metadata or comment lines: the header is the row
  whose following rows are numeric in the columns it names (a row of units right under it, as
  Instron Bluehill writes ``"(s)","(mm)","(N)"``, is read too). ``--skip-rows N`` / ``skip_rows: N``
  says "the header is line N+1" when the guess is wrong.
* **Columns recognised by name** when the map does not give them: displacement ("Compression",
  "Displacement", "Extension", "Crosshead", "Position", "Deformation", "Weg", "Traverse") or strain
  ("Strain", "Dehnung", "Stauchung"); force ("Load", "Force", "Kraft", "F") or stress ("Stress",
  "Spannung"); time ("Time", "Zeit"); lateral ("Lateral", "Diameter change", "Transverse strain",
  "Querdehnung"). A unit in the name decides between length and strain, force and stress
  ("Stauchung in mm" is a displacement), and rules out rates ("Load rate (N/s)"). Raw measurements
  are preferred to derived ones (displacement to strain, force to stress), engineering to true
  values, with a note; two equally good candidates are an error that names both and the option
  that chooses. Time and lateral columns are optional and read when recognised.
* **Units read from the names** when none is given: "Load (N)", "Stress [kPa]", "Strain [-]",
  "Strain %", "Weg in mm", "Spannung in N/mm²", "F / N"; a bare name means SI (a strain column with
  values beyond 1, impossible as a fraction in compression, is read in %).
* **European exports**: semicolon or tab separators with decimal commas, cp1252 text; also
  column-aligned text exports (whitespace-separated) and UTF-8 / UTF-16 with a BOM.
* **Either sign**: a column recorded negative in compression is flipped (with a note).
* **True or engineering** strain / stress: a column named "True stress" / "Wahre Dehnung" (or given
  ``kind: true``) is converted to the nominal values the fit uses. With compression positive, the
  true strain is t = -ln(1 - e), so e = 1 - exp(-t) exactly; the true stress is F / A with the
  current area A, so s_nominal = s_true * A / A0: with a lateral column A / A0 = (1 + lateral)^2
  (the specimen's measured expansion), without one the specimen is taken as incompressible,
  A / A0 = 1 / (1 - e) -- exact if the testing software made the same assumption, an approximation
  for a real (compressible) foam, and said so in the notes.
* **Specimen geometry from the metadata** ("Cylinder Diameter: 50mm", "Height, 30 mm",
  "Specimen diameter = 5 cm", "Shape: cube", "Durchmesser;50,0;mm") when the map does not give it.

The YAML column map (every entry optional)::

    specimen: {shape: cylinder, diameter_mm: 40, height_mm: 30}   # or {shape: cube, side_mm: .., height_mm: ..}
    columns:
      displacement: {column: "Crosshead (mm)", unit: mm}           # or strain: {column: .., unit: "%", kind: true}
      force: {column: "Load (N)"}                                  # unit from the name when omitted
      lateral: {column: "Diameter change (mm)", unit: mm}          # a length = change of side/diameter,
                                                                   # "1" or "%" a lateral strain
      time: {column: "Time (s)", unit: s}
    kind: engineering                                              # or true, or {strain: true, stress: engineering}
    skip_rows: 7                                                   # lines before the header (default: found)
    sheet: 0                                                       # Excel only (name or index)
    files:                                                         # per-file overrides
      test_2.csv: {height_mm: 29.6, skip_rows: 3}

Conventions: SI inside; compression positive; lateral expansion positive; only the loading branch
(up to the largest compression) is kept unless ``branch="all"``. Precedence for the geometry:
``files:`` entry > options / ``specimen:`` > the file's metadata. Errors are one line naming the
file, the column and the file line (spreadsheet row for Excel).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field, replace
from difflib import get_close_matches
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..units import to_unit

SHAPES = ("cube", "cylinder")
#: quantity -> (SI unit in Modelica syntax, what the unit must be, an example)
QUANTITIES = {
    "displacement": ("m", "a length", "mm"),
    "force": ("N", "a force", "N"),
    "strain": ("1", "dimensionless", "%"),
    "stress": ("Pa", "a pressure", "MPa"),
    "time": ("s", "a time", "s"),
}
KINDS = ("engineering", "true")
#: the quantities a kind (true / engineering) applies to
KIND_QUANTITIES = ("strain", "stress", "lateral")
_ALTERNATIVE = {"displacement": "strain", "strain": "displacement", "force": "stress", "stress": "force"}
_EXCEL = (".xlsx", ".xlsm", ".xls", ".ods")
#: how many rows are searched for the header, and the most following rows that make its score
_HEADER_SEARCH = _HEADER_SCORE_ROWS = 1000
_PLACEHOLDERS = {"n/a", "na", "nan", "none", "null", "-", "--", "#n/a", "inf", "-inf", "?"}


# ============================================================================ specimen and column map


@dataclass(frozen=True)
class Specimen:
    """Specimen geometry in metres: side (cube) or diameter (cylinder) ``width`` and ``height``."""

    shape: str
    width: float
    height: float

    @property
    def area(self) -> float:
        return self.width ** 2 if self.shape == "cube" else math.pi * self.width ** 2 / 4

    def describe(self) -> str:
        dim = "side" if self.shape == "cube" else "diameter"
        return f"{self.shape}, {dim} {self.width * 1e3:g} mm, height {self.height * 1e3:g} mm"


@dataclass(frozen=True)
class ColumnSpec:
    """A column of the file: its name, its unit (None: from the name, else SI) and, for strain,
    stress and lateral strain, its kind ("true" or "engineering"; None: from the name)."""

    column: str
    unit: str | None = None
    kind: str | None = None


@dataclass
class ColumnMap:
    """Where the data are in a test file and the specimen geometry (SI). Everything is optional:
    what is missing is recognised from the file (columns by name, geometry from the metadata)."""

    columns: dict[str, ColumnSpec] = field(default_factory=dict)   # displacement|strain, force|stress, lateral, time
    shape: str | None = None
    width: float | None = None
    height: float | None = None
    sheet: str | int = 0
    per_file: dict[str, dict] = field(default_factory=dict)        # file name -> {"width": m, "height": m, "shape": .., "skip_rows": n}
    source: str = "column map"
    skip_rows: int | None = None                                   # lines before the header; None: found
    kind: dict[str, str] = field(default_factory=dict)             # quantity -> "true" | "engineering"

    def _override(self, path: Path) -> dict:
        return self.per_file.get(path.name, self.per_file.get(str(path), {}))

    def skip_rows_for(self, path: Path) -> int | None:
        return self._override(Path(path)).get("skip_rows", self.skip_rows)

    def specimen_for(self, path: Path, found: dict | None = None, notes: list[str] | None = None) -> Specimen:
        """The specimen of ``path``: its ``files:`` entry, else the map / options, else ``found``
        (the geometry read from the file's metadata, see :func:`read_geometry`)."""
        over = self._override(Path(path))
        found = found or {}
        notes = notes if notes is not None else []
        given = {k: over.get(k, getattr(self, k)) for k in ("shape", "width", "height")}
        shape = given["shape"]
        used = []
        if shape is None and "shape" in found:
            shape = found["shape"][0]
            used.append(f"{shape} (line {found['shape'][1]})")
        if shape is None and "width" in found and found["width"][1]:
            shape = found["width"][1]           # "Cylinder Diameter", "diameter" -> cylinder; "side" -> cube
            used.append(f"{shape} (from '{found['width'][3]}', line {found['width'][2]})")
        width, height = given["width"], given["height"]
        if "width" in found:
            value, implied, line, _text = found["width"]
            compatible = implied in (None, shape)
            dim = "side" if shape == "cube" else "diameter"
            if width is None and compatible and shape is not None:
                width = value
                used.append(f"{dim} {value * 1e3:g} mm (line {line})")
            elif width is not None and compatible and abs(value - width) > 0.005 * width:
                notes.append(f"the file gives a {dim} of {value * 1e3:g} mm (line {line}); {width * 1e3:g} mm used")
        if "height" in found:
            value, line, _text = found["height"]
            if height is None:
                height = value
                used.append(f"height {value * 1e3:g} mm (line {line})")
            elif abs(value - height) > 0.005 * height:
                notes.append(f"the file gives a height of {value * 1e3:g} mm (line {line}); {height * 1e3:g} mm used")
        if used:
            notes.append("geometry from the file's metadata: " + ", ".join(used))
        tail = " (the file's metadata do not give it)"
        if shape is None:
            raise InputError("specimen shape missing: give --shape cube|cylinder or specimen.shape" + tail,
                             source=self.source, field="shape")
        if shape not in SHAPES:
            raise InputError(f"unknown shape {shape!r}; choose cube or cylinder", source=self.source, field="shape")
        if width is None:
            dim = "--side-mm (specimen.side_mm)" if shape == "cube" else "--diameter-mm (specimen.diameter_mm)"
            raise InputError(f"specimen {'side' if shape == 'cube' else 'diameter'} missing: give {dim}" + tail,
                             source=self.source, field="width")
        if height is None:
            raise InputError("specimen height missing: give --height-mm (specimen.height_mm)" + tail,
                             source=self.source, field="height")
        return Specimen(shape, width, height)

    def check(self, complete: bool = False) -> None:
        """Refuse contradictory or invalid entries; with ``complete``, also a missing axial or load column."""
        cols = self.columns
        axial = [q for q in ("displacement", "strain") if q in cols]
        load = [q for q in ("force", "stress") if q in cols]
        if len(axial) > 1 or (complete and not axial):
            raise InputError("give exactly one of the displacement or strain columns" + (", got both" if axial else ""),
                             source=self.source, field="displacement")
        if len(load) > 1 or (complete and not load):
            raise InputError("give exactly one of the force or stress columns" + (", got both" if load else ""),
                             source=self.source, field="force")
        for quantity, spec in cols.items():
            if spec.unit is not None:
                target = None if quantity == "lateral" else QUANTITIES[quantity][0]
                _unit_factor(spec.unit, target, quantity, spec.column, self.source)
            if spec.kind is not None:
                _check_kind(spec.kind, quantity, self.source, spec.column)
        for quantity, kind in self.kind.items():
            _check_kind(kind, quantity, self.source, "kind")
        if self.shape is not None and self.shape not in SHAPES:
            raise InputError(f"unknown shape {self.shape!r}; choose cube or cylinder", source=self.source, field="shape")
        for name, value in (("width", self.width), ("height", self.height)):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InputError(f"must be a positive length, got {value}", source=self.source, field=name)
        if self.skip_rows is not None and not (isinstance(self.skip_rows, int) and self.skip_rows >= 0):
            raise InputError(f"must be a whole number >= 0, got {self.skip_rows!r}", source=self.source, field="skip_rows")


def _check_kind(kind: str, quantity: str, source: str | None, where: str) -> None:
    if kind not in KINDS:
        raise InputError(f"unknown kind {kind!r}; choose true or engineering", source=source, field=where)
    if quantity not in KIND_QUANTITIES:
        raise InputError(f"a kind (true/engineering) applies to strain, stress and lateral-strain columns, not to {quantity}",
                         source=source, field=where)


def _kind_value(value, source: str | None, where: str) -> str:
    """'true' / 'engineering' (aliases: nominal, eng, YAML's boolean true) from a map or an option."""
    if value is True:
        return "true"
    text = str(value).strip().lower()
    text = {"nominal": "engineering", "eng": "engineering", "technical": "engineering"}.get(text, text)
    if text not in KINDS:
        raise InputError(f"unknown kind {value!r}; choose true or engineering", source=source, field=where)
    return text


def _parse_kinds(value, source: str | None, where: str) -> dict[str, str]:
    """A kind for strain and stress ('true'), or per quantity ('strain=true,stress=engineering' or a mapping)."""
    if value is None:
        return {}
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, str) and "=" in value:
        items = [part.split("=", 1) for part in value.split(",") if part.strip()]
    else:
        kind = _kind_value(value, source, where)
        return {"strain": kind, "stress": kind}
    out = {}
    for quantity, kind in items:
        quantity = str(quantity).strip()
        if quantity not in KIND_QUANTITIES:
            raise InputError(f"a kind applies to strain, stress or lateral, not {quantity!r}", source=source, field=where)
        out[quantity] = _kind_value(kind.strip() if isinstance(kind, str) else kind, source, where)
    return out


def _unit_factor(unit: str, target: str | None, quantity: str, column: str, source: str | None) -> float:
    """Multiplicative factor from ``unit`` to ``target``; for a lateral column (target None) the
    factor to m when the unit is a length (a change of side/diameter), else to a strain."""
    unit = _clean_unit(unit) or unit
    if target is None:  # lateral: a length (change of width) or a strain
        for tgt in ("m", "1"):
            try:
                return to_unit((1.0, unit), tgt)
            except InputError:
                continue
        raise InputError(f"unit {unit!r} of the lateral column is neither a length (change of side/diameter, e.g. mm) "
                         "nor a strain (1, %)", source=source, field=column)
    try:
        return to_unit((1.0, unit), target)
    except InputError:
        what, example = QUANTITIES[quantity][1], QUANTITIES[quantity][2]
        raise InputError(f"unit {unit!r} given for the {quantity} column is not {what} (e.g. {example})",
                         source=source, field=column) from None


def lateral_is_length(unit: str) -> bool:
    try:
        to_unit((1.0, _clean_unit(unit) or unit), "m")
        return True
    except InputError:
        return False


def _length_mm(value, name: str, source: str) -> float:
    """A geometry entry in mm (number) or a 'value unit' string -> metres."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value) * 1e-3
    if isinstance(value, str):
        return to_unit(value, "m", name=name, source=source)
    raise InputError(f"expected a length in mm, got {value!r}", source=source, field=name)


def _skip_rows_value(value, source: str | None, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        if isinstance(value, str) and value.strip().isdigit():
            return int(value)
        raise InputError(f"must be a whole number >= 0 (the lines before the header), got {value!r}", source=source, field=where)
    return value


def _specimen_entries(doc: dict, source: str, where: str, extra: tuple[str, ...] = ()) -> dict:
    out = {}
    if not isinstance(doc, dict):
        raise InputError("expected a mapping", source=source, field=where)
    for key, value in doc.items():
        base = key[:-3] if key.endswith("_mm") else key
        if key == "shape":
            out["shape"] = str(value).lower()
        elif base in ("side", "diameter", "width"):
            out["width"] = _length_mm(value, f"{where}.{key}", source)
        elif base == "height":
            out["height"] = _length_mm(value, f"{where}.{key}", source)
        elif key in extra:
            out[key] = _skip_rows_value(value, source, f"{where}.{key}")
        else:
            allowed = ", ".join(("shape", "side_mm", "diameter_mm", "height_mm", *extra))
            raise InputError(f"unknown specimen key {key!r} ({allowed})", source=source, field=f"{where}.{key}")
    return out


def load_column_map(path: str | Path) -> ColumnMap:
    """Read the YAML column map described in the module docstring."""
    from orchestrator.yaml_files import load_yaml

    path = Path(path)
    src = str(path)
    doc = load_yaml(path, what="column map")
    if not isinstance(doc, dict):
        raise InputError("expected a mapping with 'columns' and 'specimen'", source=src)
    keys = {"columns", "specimen", "sheet", "files", "skip_rows", "kind"}
    unknown = set(doc) - keys
    if unknown:
        raise InputError(f"unknown keys {sorted(unknown)} ({', '.join(sorted(keys))})", source=src, field=sorted(unknown)[0])
    cmap = ColumnMap(source=src, sheet=doc.get("sheet", 0))
    cols = doc.get("columns") or {}
    if not isinstance(cols, dict):
        raise InputError("expected a mapping quantity -> {column, unit}", source=src, field="columns")
    for quantity, entry in cols.items():
        if quantity not in (*QUANTITIES, "lateral"):
            raise InputError(f"unknown quantity {quantity!r} (displacement, strain, force, stress, lateral, time)",
                             source=src, field=f"columns.{quantity}")
        if isinstance(entry, str):
            entry = {"column": entry}
        if not isinstance(entry, dict) or "column" not in entry:
            raise InputError("expected {column: NAME, unit: UNIT}", source=src, field=f"columns.{quantity}")
        extra = set(entry) - {"column", "unit", "kind"}
        if extra:
            raise InputError(f"unknown keys {sorted(extra)} (column, unit, kind)", source=src, field=f"columns.{quantity}")
        unit = str(entry["unit"]) if entry.get("unit") is not None else None
        kind = _kind_value(entry["kind"], src, f"columns.{quantity}.kind") if entry.get("kind") is not None else None
        cmap.columns[quantity] = ColumnSpec(str(entry["column"]), unit, kind)
    spec = _specimen_entries(doc.get("specimen") or {}, src, "specimen")
    cmap.shape, cmap.width, cmap.height = spec.get("shape"), spec.get("width"), spec.get("height")
    for name, over in (doc.get("files") or {}).items():
        cmap.per_file[str(name)] = _specimen_entries(over, src, f"files.{name}", extra=("skip_rows",))
    if doc.get("skip_rows") is not None:
        cmap.skip_rows = _skip_rows_value(doc["skip_rows"], src, "skip_rows")
    cmap.kind = _parse_kinds(doc.get("kind"), src, "kind")
    return cmap


def parse_column_option(text: str, quantity: str) -> ColumnSpec:
    """'NAME' or 'NAME:UNIT' (the last colon separates the unit) from the command line. Without a
    unit (or when the text after the colon is no unit: 'Ch 1: Kraft') the unit is read from the
    column's name when the file is read, else SI."""
    name, sep, unit = text.rpartition(":")
    if sep and name and unit.strip() and _dimension(_clean_unit(unit) or "") is None:
        name, sep = text, ""           # 'Ch 1: Kraft': the colon is part of the name
    if not sep:
        name, unit = text, None
    if not name.strip():
        raise InputError(f"expected COLUMN or COLUMN:UNIT, got {text!r}", field=f"--{quantity}")
    return ColumnSpec(name, unit.strip() if unit else None)


def column_map_from_options(base: ColumnMap | None = None, *, columns: dict[str, str | None] | None = None,
                            shape: str | None = None, side_mm: float | None = None, diameter_mm: float | None = None,
                            height_mm: float | None = None, sheet: str | None = None, skip_rows: int | None = None,
                            kind: str | None = None) -> ColumnMap:
    """Command-line options on top of a YAML map (options win). ``skip_rows``: lines before the
    header; ``kind``: 'true' / 'engineering' for the strain and stress columns, or per quantity
    'strain=true,stress=engineering'."""
    cmap = (replace(base, columns=dict(base.columns), per_file=dict(base.per_file), kind=dict(base.kind)) if base
            else ColumnMap(source="command line"))
    for quantity, text in (columns or {}).items():
        if text:
            cmap.columns[quantity] = parse_column_option(text, quantity)
            # an axial/load quantity given on the command line replaces its alternative from the YAML
            other = _ALTERNATIVE.get(quantity)
            if other and other in cmap.columns and not (columns or {}).get(other):
                del cmap.columns[other]
    if shape:
        cmap.shape = shape
    if side_mm is not None and diameter_mm is not None:
        raise InputError("give --side-mm (cube) or --diameter-mm (cylinder), not both", field="--side-mm")
    width_mm = side_mm if side_mm is not None else diameter_mm
    if width_mm is not None:
        cmap.width = width_mm * 1e-3
        if cmap.shape is None:
            cmap.shape = "cube" if side_mm is not None else "cylinder"
    if height_mm is not None:
        cmap.height = height_mm * 1e-3
    if sheet is not None:
        cmap.sheet = int(sheet) if str(sheet).isdigit() else sheet
    if skip_rows is not None:
        cmap.skip_rows = _skip_rows_value(skip_rows, None, "--skip-rows")
    if kind is not None:
        cmap.kind.update(_parse_kinds(kind, None, "--kind"))
    return cmap


# ============================================================================ the test


@dataclass
class CompressionTest:
    """One test: nominal strain and stress (compression positive, SI), optional lateral strain and time."""

    source: str
    specimen: Specimen
    strain: np.ndarray
    stress: np.ndarray
    lateral: np.ndarray | None = None
    time: np.ndarray | None = None
    lines: np.ndarray | None = None        # file line (spreadsheet row) of every kept point
    notes: list[str] = field(default_factory=list)
    input_kind: str = "displacement/force"  # or "strain/stress"
    columns: dict[str, ColumnSpec] = field(default_factory=dict)   # the columns read, units and kinds resolved
    header_line: int = 1
    metadata: dict[str, str] = field(default_factory=dict)         # key -> value of the lines before the header

    @property
    def n(self) -> int:
        return len(self.strain)

    @property
    def force(self) -> np.ndarray:
        return self.stress * self.specimen.area

    @property
    def displacement(self) -> np.ndarray:
        return self.strain * self.specimen.height

    @property
    def name(self) -> str:
        return Path(self.source).name


# ============================================================================ units in column names


@lru_cache(maxsize=512)
def _clean_unit(text: str) -> str | None:
    """A unit as written in a column name or an option ('mm', 'N/mm²', '%', '-', '[-]', 'mm/mm', 'sec')
    as a unit string :func:`~orchestrator.units.to_unit` reads; None when it cannot be a unit (empty,
    a bare number other than 1)."""
    t = text.strip()
    while len(t) >= 2 and t[0] + t[-1] in ("()", "[]", "{}"):
        t = t[1:-1].strip()
    if t in ("-", "–", "—", "1"):
        return "1"
    if not t or not re.search(r"[^\W\d_]|%|‰", t):
        return None
    t = t.replace("²", "2").replace("³", "3").replace("^", "").replace("·", ".").replace("μ", "µ")
    return t


@lru_cache(maxsize=512)
def _dimension(unit: str) -> str | None:
    """'length', 'force', 'pressure', 'dimensionless', 'time', 'other' (a unit of another kind,
    e.g. mm/min), or None when ``unit`` is not a unit."""
    if not unit:
        return None
    for name, target in (("length", "m"), ("force", "N"), ("pressure", "Pa"), ("dimensionless", "1"), ("time", "s")):
        try:
            to_unit((1.0, unit), target)
            return name
        except InputError:
            continue
    try:
        to_unit((1.0, unit), unit)
        return "other"
    except InputError:
        return None


#: the dimension each quantity's unit must have
_QUANTITY_DIMENSION = {"displacement": "length", "strain": "dimensionless", "force": "force", "stress": "pressure",
                       "time": "time"}
_UNIT_FORMS = (
    re.compile(r"[\(\[\{]([^\(\)\[\]\{\}]*)[\)\]\}]"),        # Load (N), Strain [-], Stress {MPa}: the last group that is a unit
    re.compile(r"\s+in\s+(\S+)\s*$", re.I),                   # Weg in mm, Strain in %
    re.compile(r"\s/\s*(\S+)\s*$"),                           # F / N, Zeit / s
    re.compile(r",\s*(\S+)\s*$"),                             # Load, kN
)


def unit_from_name(name: str) -> tuple[str, str | None]:
    """A column name split into its words and the unit it writes: ('Load', 'N') for "Load (N)",
    ('Strain', '%') for "Strain %", ('Weg', 'mm') for "Weg in mm"; (name, None) without a unit.
    Brackets, 'in', '/' and ',' forms may name a unit of any kind (e.g. mm/min, which then rules
    the column out); a bare last word counts only as a length, force, pressure or '%'."""
    name = name.strip()
    brackets = list(_UNIT_FORMS[0].finditer(name))
    for m in reversed(brackets):
        unit = _clean_unit(m.group(1))
        if unit and _dimension(unit):
            return (name[:m.start()] + name[m.end():]).strip(), unit
    for form in _UNIT_FORMS[1:]:
        m = form.search(name)
        if m:
            unit = _clean_unit(m.group(1))
            if unit and _dimension(unit):
                return name[:m.start()].strip(), unit
    m = re.match(r"^(.*?\S)\s*(%|‰)$", name) or re.match(r"^(.*\S)\s+(\S+)$", name)
    if m:
        unit = _clean_unit(m.group(2))
        if unit and _dimension(unit) in ("length", "force", "pressure") or unit in ("%", "‰"):
            return m.group(1).strip(), unit
    return name, None


# ============================================================================ reading the raw table


@dataclass
class _Table:
    """The file as rows of cells (str, or numbers from a spreadsheet; None empty) with their file lines."""

    rows: list[list]
    lines: list[int]
    decimal: str = "."
    delimiter: str | None = None
    raw: list[str] | None = None       # the text lines (CSV only)


_NUMBER = {".": re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"),
           ",": re.compile(r"[+-]?(?:\d+(?:,\d*)?|,\d+)(?:[eE][+-]?\d+)?")}
_THOUSANDS = {".": re.compile(r"[+-]?\d{1,3}(?:,\d{3})+(?:\.\d*)?(?:[eE][+-]?\d+)?"),      # 1,234.5
              ",": re.compile(r"[+-]?\d{1,3}(?:\.\d{3})+(?:,\d*)?(?:[eE][+-]?\d+)?")}      # 1.234,5


def _is_empty(cell) -> bool:
    return cell is None or (isinstance(cell, float) and math.isnan(cell)) or (isinstance(cell, str) and not cell.strip())


def _number(cell, decimal: str) -> float | None:
    """A cell as a finite float, or None when it is not a plain number ('n/a', 'NaN', '', '12:30')."""
    if isinstance(cell, bool):
        return None
    if isinstance(cell, (int, float, np.integer, np.floating)):
        value = float(cell)
        return value if math.isfinite(value) else None
    if not isinstance(cell, str):
        return None
    text = cell.strip().replace("−", "-").replace("\u00a0", "")
    if _NUMBER[decimal].fullmatch(text):
        return float(text.replace(",", ".")) if decimal == "," else float(text)
    if _THOUSANDS[decimal].fullmatch(text):
        other = "," if decimal == "." else "."
        return float(text.replace(other, "").replace(",", "."))
    return None


def _is_number(cell) -> bool:
    """Numeric with either decimal mark (used before the file's decimal mark is known)."""
    return _number(cell, ".") is not None or _number(cell, ",") is not None


def _decode(data: bytes) -> str:
    """Text of a CSV export: UTF-8 (with or without BOM), UTF-16 with BOM, else cp1252 / Latin-1."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return data.decode("utf-16")
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return data.decode(encoding)
        except UnicodeDecodeError:
            continue
    return data.decode("latin-1")


def _split_whitespace(line: str) -> list[str]:
    """A line of a column-aligned text export: numbers split on any space; names on runs of two or
    more spaces ('Time (s)   Load (N)'), else on single spaces with a bracketed unit kept with its
    name ('Time (s) Load (N)')."""
    fields = []
    for part in re.split(r"\s{2,}|\t", line.strip()):
        tokens = part.split()
        if len(tokens) > 1 and (all(_is_number(t) for t in tokens) or not re.search(r"\s{2,}|\t", line.strip())):
            for token in tokens:
                if fields and re.fullmatch(r"[\(\[].*[\)\]]", token) and not all(_is_number(t) for t in tokens):
                    fields[-1] += " " + token
                else:
                    fields.append(token)
        elif part:
            fields.append(part)
    return fields


def _split(line: str, delimiter: str | None) -> list[str]:
    """One line into stripped fields: ``delimiter`` None splits a column-aligned line on whitespace."""
    if delimiter is None:
        return _split_whitespace(line)
    if '"' not in line:
        return [f.strip() for f in line.split(delimiter)]
    fields = next(csv.reader([line], delimiter=delimiter, skipinitialspace=True), [])
    return [f.strip() for f in fields]


def _numeric_rows(lines: list[str], delimiter: str | None) -> tuple[int, int]:
    """(rows with two or more fields, all numeric; their most common number of fields)."""
    counts: dict[int, int] = {}
    for line in lines:
        fields = [f for f in _split(line, delimiter) if f]
        if len(fields) >= 2 and all(_is_number(f) for f in fields):
            counts[len(fields)] = counts.get(len(fields), 0) + 1
    return sum(counts.values()), max(counts, key=counts.get) if counts else 0


def detect_delimiter(lines: list[str]) -> str | None:
    """The separator that makes the most rows numeric (",", ";", tab, "|"; whitespace as a last
    resort): "0,5;24" is two numbers with ";", none with ","."""
    sample = lines[:_HEADER_SEARCH]
    best, best_score = ",", (0, 0)
    for delimiter in (",", ";", "\t", "|"):
        score = _numeric_rows(sample, delimiter)
        if score > best_score:
            best, best_score = delimiter, score
    if best_score[0] == 0 and _numeric_rows(sample, None)[0] > 0:
        return None
    return best


def detect_decimal(rows: list[list]) -> str:
    """',' when more text cells are written with a decimal comma ("0,5") than with a point."""
    comma = point = 0
    for row in rows[:_HEADER_SEARCH * 5]:
        for cell in row:
            if isinstance(cell, str) and cell:
                if re.fullmatch(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?", cell.strip()):
                    comma += 1
                elif re.fullmatch(r"[+-]?\d*\.\d+(?:[eE][+-]?\d+)?", cell.strip()):
                    point += 1
    return "," if comma > point else "."


def _read_csv(path: Path) -> _Table:
    text = _decode(path.read_bytes())
    lines = re.split(r"\r\n|\n|\r", text)
    if lines and lines[-1] == "":
        lines.pop()
    delimiter = detect_delimiter(lines)
    rows = [_split(line, delimiter) for line in lines]
    return _Table(rows, list(range(1, len(rows) + 1)), detect_decimal(rows), delimiter, lines)


def _read_excel(path: Path, sheet, src: str) -> _Table:
    suffix = path.suffix.lower()
    _check_workbook(path, suffix, src)
    try:
        frame = pd.read_excel(path, sheet_name=sheet, header=None, dtype=object)
    except (ValueError, KeyError) as exc:
        raise InputError(f"cannot read the table: {' '.join(str(exc).split())}", source=src) from None
    except ImportError as exc:
        raise InputError(f"cannot read the workbook: {exc}", source=src) from None
    except Exception as exc:  # the Excel readers raise their own types on damaged files
        raise InputError(f"cannot read the workbook ({type(exc).__name__}: {' '.join(str(exc).split())})",
                         source=src) from None
    rows = [[None if _is_empty(c) else (c.strip() if isinstance(c, str) else c) for c in row]
            for row in frame.itertuples(index=False, name=None)]
    # pandas keeps the leading empty rows of a sheet: row i is spreadsheet row i + 1
    return _Table(rows, [int(i) + 1 for i in frame.index], detect_decimal(rows))


def read_table(path: Path, sheet=0) -> _Table:
    """The raw rows of a CSV (any separator, decimal mark and common encoding) or Excel file."""
    src = str(path)
    if not path.is_file():
        raise InputError("test file not found" if not path.exists() else "not a regular file", source=src)
    if path.stat().st_size == 0:
        raise InputError("the file is empty", source=src)
    if path.suffix.lower() in _EXCEL:
        return _read_excel(path, sheet, src)
    return _read_csv(path)


def _check_workbook(path: Path, suffix: str, src: str) -> None:
    """Refuse a file whose bytes are not the workbook its extension claims (a CSV renamed .xlsx)."""
    with open(path, "rb") as f:
        magic = f.read(8)
    is_zip, is_ole = magic[:4] == b"PK\x03\x04", magic == b"\xd0\xcf\x11\xe0\xa1\xb1\x1a\xe1"
    if (suffix == ".xls" and not (is_ole or is_zip)) or (suffix != ".xls" and not is_zip):
        kind = "an old-style .xls (OLE2) file" if suffix == ".xls" else "a zip archive"
        looks_text = all(32 <= b < 127 or b in (9, 10, 13) for b in magic)
        hint = "; it looks like text: if it is a CSV file, give it the .csv extension" if looks_text else ""
        raise InputError(f"not a {suffix} workbook: such files are {kind}, this one is not{hint}", source=src)


# ============================================================================ the header row


@dataclass
class Header:
    """The header: its row index in the table, the column names (by position), the units of a
    unit row under it (by position, None where absent) and the index of the first data row."""

    index: int
    line: int
    names: dict[int, str]
    units: dict[int, str | None]
    data_start: int


def _blank(row: list) -> bool:
    if all(type(c) is str for c in row):   # CSV cells are stripped strings
        return not any(row)
    return all(_is_empty(c) for c in row)


def _unit_row(row: list, names: dict[int, str]) -> dict[int, str | None] | None:
    """The units of a row like '(s)', '(mm)', '(N)' under the header, or None if it is not one."""
    cells = {j: c for j, c in enumerate(row) if not _is_empty(c)}
    if not cells or not set(cells) <= set(names):
        return None
    units = {}
    for j, cell in cells.items():
        unit = _clean_unit(str(cell)) if isinstance(cell, str) else None
        if unit is None or _dimension(unit) is None:
            return None
        units[j] = unit
    return units


def _header_score(rows: list[list], i: int, decimal: str) -> tuple[int, dict[int, str], dict, int]:
    """How many of the following rows (blank ones skipped, at most 1000) are numeric in at least two
    of the columns row ``i`` names, up to the first that is not; 0 when row ``i`` holds a number or a placeholder
    ('n/a', 'NaN') or names fewer than two columns."""
    row = rows[i]
    names = {j: str(c).strip() for j, c in enumerate(row) if not _is_empty(c)}
    if (len(names) < 2 or any(_number(c, decimal) is not None for c in row if not _is_empty(c))
            or any(n.lower() in _PLACEHOLDERS for n in names.values())):
        return 0, names, {}, i + 1
    k = i + 1
    while k < len(rows) and _blank(rows[k]):
        k += 1
    units = _unit_row(rows[k], names) if k < len(rows) else None
    start = k + 1 if units else i + 1
    score, k = 0, start
    while k < len(rows) and score < _HEADER_SCORE_ROWS:
        if not _blank(rows[k]):
            numeric = sum(1 for j in names if j < len(rows[k]) and _number(rows[k][j], decimal) is not None)
            if numeric < 2:
                break
            score += 1
        k += 1
    return score, names, units or {}, start


def find_header(table: _Table, skip_rows: int | None = None, source: str | None = None) -> Header:
    """The header row: the row after ``skip_rows`` lines when given, else the best scoring row of
    the first 1000 (:func:`_header_score`: the most numeric rows under it; ties go to the row naming
    more columns, then the first)."""
    rows, decimal = table.rows, table.decimal
    if skip_rows is not None:
        if skip_rows >= len(rows):
            raise InputError(f"--skip-rows {skip_rows}: the file has only {len(rows)} lines", source=source)
        # the user's word: the row may name a column with a number ('1000'); a unit row is still read
        line = table.lines[skip_rows]
        names = {j: _cell_text(c) for j, c in enumerate(rows[skip_rows]) if not _is_empty(c)}
        if len(names) < 2:
            raise InputError(f"line {line} (after --skip-rows {skip_rows}) is not a header: it names "
                             f"{len(names)} column{'s' if len(names) != 1 else ''}", source=source)
        k = skip_rows + 1
        while k < len(rows) and _blank(rows[k]):
            k += 1
        units = _unit_row(rows[k], names) if k < len(rows) else None
        return Header(skip_rows, line, names, units or {}, k + 1 if units else skip_rows + 1)
    best = None
    for i in range(min(len(rows), _HEADER_SEARCH)):
        score, names, units, start = _header_score(rows, i, decimal)
        if score and (best is None or (score, len(names)) > (best[0], len(best[1]))):
            best = (score, names, units, start, i)
    if best is None:
        first = next((k for k, row in enumerate(rows)
                      if sum(_number(c, decimal) is not None for c in row) >= 2), None)
        if first is None:
            raise InputError(f"no numeric data rows: no line has numbers in two or more columns "
                             f"({len(rows)} line{'s' if len(rows) != 1 else ''} read)", source=source)
        raise InputError(f"cannot find the header row: numbers start at line {table.lines[first]} but no line above "
                         "them names their columns; add a header line, or give --skip-rows N (skip_rows: N) with N "
                         "the number of lines before the header", source=source)
    score, names, units, start, i = best
    return Header(i, table.lines[i], names, units, start)


# ============================================================================ metadata: the specimen geometry

_GEOMETRY_KEYS = {  # words (lower case, umlauts as ae/oe/ue) -> the entry they give
    "diameter": ("diameter", "durchmesser"),
    "side": ("side", "edge", "kantenlaenge", "seitenlaenge"),
    "width": ("width", "breite"),
    "depth": ("depth", "tiefe"),
    "height": ("height", "hoehe", "thickness", "dicke"),
}
_SHAPE_KEYS = ("shape", "form", "geometry", "geometrie", "specimen", "sample", "probe", "type", "typ")
_SHAPE_WORDS = {"cylinder": ("cylind", "zylind", "circular", "round", "rund", "disc", "disk"),
                "cube": ("cube", "cubic", "wuerfel", "square", "quadrat")}
_NOT_SPECIMEN = ("platen", "plate", "platte", "anvil", "punch", "indenter", "stempel", "load cell", "kraftaufnehmer",
                 "rate", "speed", "geschwindigkeit", "final", "end ", "ende", "after", "compressed", "max", "min ",
                 "tool", "fixture")
_LENGTH_VALUE = re.compile(r"([+-]?\d+(?:[.,]\d+)?)\s*(mm|cm|dm|µm|um|m|inches|inch|in|\")?\.?")


def _normalise(text: str) -> str:
    return (text.lower().replace("ä", "ae").replace("ö", "oe").replace("ü", "ue").replace("ß", "ss")
            .replace("_", " ").strip())


def _key_value(row: list, raw: str | None = None) -> tuple[str, str] | None:
    """A metadata row as (key, value): cells ['Diameter', 50, 'mm'], 'Cylinder Diameter: 50mm',
    'Specimen diameter = 5 cm', 'Height, 30 mm', 'Diameter 50 mm'. The text line ``raw`` is read
    instead of the cells when the first cell holds 'key: value' (a separator may have cut the value,
    'Durchmesser: 50,5 mm' in a comma file) or the file is split on whitespace (``row`` None)."""
    cells = [_cell_text(c) for c in row if not _is_empty(c)] if row is not None else []
    if raw is not None and (row is None or (cells and re.search(r"[:=]\s*\S", cells[0]))):
        cells = [raw.replace('"', "").strip()] if raw.strip() else []
    if not cells:
        return None
    if len(cells) >= 2:
        key, value = cells[0], " ".join(cells[1:])
    else:
        m = re.match(r"^\s*([^:=,]+?)\s*[:=,]\s*(.+)$", cells[0]) or re.match(r"^\s*(\D+?)\s+([+-]?\d.*)$", cells[0])
        if not m:
            return None
        key, value = m.group(1), m.group(2)
    key = key.strip().rstrip(":=").strip()
    return (key, value.strip()) if key else None


def _cell_text(cell) -> str:
    if isinstance(cell, float) and cell.is_integer():
        return str(int(cell))
    return str(cell).strip()


def _length(value: str, unit_hint: str | None) -> tuple[float, bool] | None:
    """'50mm', '5 cm', '50,0' (+ a unit from the key) -> (metres, unit was given); None if not a length."""
    m = _LENGTH_VALUE.fullmatch(value.strip())
    if not m:
        return None
    unit = m.group(2) or unit_hint
    unit = {"um": "µm", '"': "inch", "inches": "inch"}.get(unit, unit)
    number = float(m.group(1).replace(",", "."))
    return to_unit((number, unit or "mm"), "m"), unit is not None


def read_geometry(rows: list[list], lines: list[int], raw: list[str] | None = None,
                  whitespace: bool = False) -> tuple[dict, dict[str, str], list[str]]:
    """The specimen geometry written in the lines before the header (``raw``: their text, for CSV;
    ``whitespace``: the file is split on whitespace, so only the text is read).

    Returns (found, metadata, notes): ``found`` holds ``shape`` (shape, line), ``width`` (m, the
    shape the key implies or None, line, key) and ``height`` (m, line, key), the first of each;
    ``metadata`` every key -> value pair; ``notes`` what was assumed (a length without a unit is mm).
    """
    found: dict = {}
    metadata: dict[str, str] = {}
    notes: list[str] = []
    depth = width_cube = None
    for i, (row, line) in enumerate(zip(rows, lines)):
        pair = _key_value(None if whitespace and raw is not None else row, raw[i] if raw is not None else None)
        if pair is None:
            continue
        key, value = pair
        metadata.setdefault(key, value)
        words, key_unit = unit_from_name(key)
        words = _normalise(words)
        implied = next((s for s, ws in _SHAPE_WORDS.items() if any(w in words for w in ws)), None)
        entry = next((e for e, ws in _GEOMETRY_KEYS.items() if any(w in words for w in ws)), None)
        if entry is None:
            if "shape" not in found and any(k in words for k in _SHAPE_KEYS):
                shape = next((s for s, ws in _SHAPE_WORDS.items() if any(w in _normalise(value) for w in ws)), None)
                if shape:
                    found["shape"] = (shape, line)
            continue
        if any(w in words + " " for w in _NOT_SPECIMEN):
            continue
        length = _length(value, key_unit if key_unit and _dimension(key_unit) == "length" else None)
        if length is None:
            continue
        metres, had_unit = length
        if not had_unit:
            notes.append(f"'{key}: {value}' (line {line}) has no unit: read in mm")
        if entry == "height":
            found.setdefault("height", (metres, line, key))
        elif entry == "diameter":
            found.setdefault("width", (metres, "cylinder" if implied != "cube" else "cube", line, key))
        elif entry == "side":
            found.setdefault("width", (metres, "cube" if implied != "cylinder" else "cylinder", line, key))
        elif entry == "width":
            width_cube = width_cube or (metres, implied if implied == "cylinder" else "cube", line, key)
        elif entry == "depth":
            depth = depth or (metres, line)
    if width_cube and "width" not in found:
        if depth and abs(depth[0] - width_cube[0]) > 0.01 * width_cube[0]:
            notes.append(f"the file gives width {width_cube[0] * 1e3:g} mm and depth {depth[0] * 1e3:g} mm: not a square "
                         "cross-section, no side taken from the file")
        else:
            found["width"] = width_cube
    return found, metadata, notes


# ============================================================================ recognising the columns

_WORDS = {  # role -> words (lower case, umlauts as ae/oe/ue); matched as parts of the name
    "exclude": ("rate", "speed", "velocity", "geschwindigkeit", "energy", "energie", "work", "arbeit", "modul",
                "stiffness", "steifigkeit", "temperat", "cycle", "zyklus", "count", "index", "number", "preload",
                "vorkraft"),
    "time": ("time", "zeit", "elapsed"),
    "lateral": ("lateral", "transverse", "radial", "diameter change", "change in diameter", "change of diameter",
                "width change", "querdehnung", "querkontraktion", "durchmesseraenderung", "breitenaenderung"),
    "strain": ("strain", "dehnung", "stauchung"),
    "stress": ("stress", "spannung"),
    "force": ("load", "force", "kraft"),
    "displacement": ("compression", "compressive", "displacement", "extension", "crosshead", "position", "deformation",
                     "deflection", "travel", "weg", "verformung", "traverse", "verschiebung"),
}
#: whole names that are symbols: 'F / N', 't [s]', 'σ (MPa)', 'ε (%)', 'ΔL (mm)'
_SYMBOLS = {"f": "force", "t": "time", "σ": "stress", "sigma": "stress", "ε": "strain", "eps": "strain",
            "epsilon": "strain", "δl": "displacement", "dl": "displacement", "δh": "displacement", "dh": "displacement"}
_TRUE_WORDS = ("true", "wahr", "hencky", "logarithmic", "cauchy")
_ENG_WORDS = ("engineering", "nominal", "nominell", "technisch")


@dataclass(frozen=True)
class Candidate:
    """A column the name recognises: its role (axial, load, time, lateral), the quantity, the
    unit and kind its name writes (None where it does not)."""

    column: str
    role: str
    quantity: str
    unit: str | None
    kind: str | None


def classify_column(name: str, unit: str | None = None) -> Candidate | None:
    """What a column holds from its name (and the unit of a unit row under the header), or None.

    Words decide the role (a time, lateral, axial or load column); the unit decides length or
    strain, force or stress ("Stauchung (mm)" is a displacement, "Compression (%)" a strain);
    without a unit, "strain"/"stress" words decide. A unit of the wrong kind rules a column out
    ("Load rate (N/s)")."""
    words, name_unit = unit_from_name(name)
    unit = unit or name_unit
    words = _normalise(words)
    dim = _dimension(unit) if unit else None
    symbol = _SYMBOLS.get(words.replace("∆", "δ"))
    has = lambda role: symbol == role or (symbol is None and any(w in words for w in _WORDS[role]))  # noqa: E731
    if has("exclude"):
        return None
    kind = "true" if any(w in words for w in _TRUE_WORDS) else ("engineering" if any(w in words for w in _ENG_WORDS) else None)
    if has("time"):
        return Candidate(name, "time", "time", unit, None) if dim in (None, "time") else None
    if has("lateral"):
        return Candidate(name, "lateral", "lateral", unit, kind) if dim in (None, "length", "dimensionless") else None
    if has("strain") or has("stress"):
        role = "axial" if has("strain") else "load"
    elif has("force"):
        role = "load"
    elif has("displacement"):
        role = "axial"
    else:
        return None
    raw, derived = ("displacement", "strain") if role == "axial" else ("force", "stress")
    if dim is None:
        quantity = derived if has("strain") or has("stress") else raw
    elif dim == _QUANTITY_DIMENSION[raw]:
        quantity = raw
    elif dim == _QUANTITY_DIMENSION[derived]:
        quantity = derived
    else:
        return None
    return Candidate(name, role, quantity, unit, kind if quantity == derived else None)


def _choose(candidates: list[Candidate], role: str, header_line: int, source: str) -> tuple[Candidate | None, str | None]:
    """The best candidate of a role: raw before derived, engineering before true; two equally
    good are an error (axial, load) naming both and the option that chooses."""
    if not candidates:
        return None, None
    rank = lambda c: (c.quantity in ("strain", "stress"), c.kind == "true")  # noqa: E731
    best = min(rank(c) for c in candidates)
    top = [c for c in candidates if rank(c) == best]
    if len(top) > 1 and role in ("axial", "load"):
        quantity = top[0].quantity
        names = ", ".join(repr(c.column) for c in top)
        raise InputError(f"{len(top)} candidate {quantity} columns in the header (line {header_line}): {names}; "
                         f"choose one with --{quantity} 'COLUMN[:UNIT]' (columns.{quantity} in a column map)", source=source)
    others = [c for c in candidates if c is not top[0]]
    note = None
    if others:
        note = (f"{top[0].quantity} column {top[0].column!r} chosen; the file also has "
                f"{', '.join(repr(c.column) for c in others)} (choose with --{others[0].quantity})")
    return top[0], note


def recognise_columns(header: Header, given: dict[str, ColumnSpec], data: dict[str, list], source: str,
                      decimal: str = ".") -> tuple[dict[str, ColumnSpec], dict[str, str], list[str]]:
    """The columns to read: those ``given``, the others recognised by name.

    Returns (specs, how, notes): ``specs`` quantity -> ColumnSpec (unit and kind as given, None
    for recognised columns), ``how`` quantity -> 'given' or 'recognised', ``notes``. Columns without a single
    number are never candidates. Time and lateral are optional: not found, nothing is read.
    """
    names = list(header.names.values())
    units_row = {header.names[j]: u for j, u in header.units.items() if u}
    candidates: dict[str, list[Candidate]] = {"axial": [], "load": [], "time": [], "lateral": []}
    for name in names:
        if not any(_number(v, decimal) is not None for v in data.get(name, [])):
            continue
        cand = classify_column(name, units_row.get(name))
        if cand:
            candidates[cand.role].append(cand)
    specs: dict[str, ColumnSpec] = {}
    how: dict[str, str] = {}
    notes: list[str] = []
    groups = {"axial": ("displacement", "strain"), "load": ("force", "stress"), "time": ("time",), "lateral": ("lateral",)}
    for role, quantities in groups.items():
        given_q = [q for q in quantities if q in given]
        if given_q:
            specs[given_q[0]], how[given_q[0]] = given[given_q[0]], "given"
            continue
        used = {s.column for s in specs.values()}
        cand, note = _choose([c for c in candidates[role] if c.column not in used], role, header.line, source)
        if cand is None:
            if role in ("axial", "load"):
                what, opts = (("displacement or strain", "--displacement or --strain") if role == "axial"
                              else ("force or stress", "--force or --stress"))
                raise InputError(f"no {what} column recognised among {', '.join(map(repr, names))} (header at line "
                                 f"{header.line}); name it with {opts} 'COLUMN[:UNIT]'", source=source)
            continue
        if note:
            notes.append(note)
        # unit and kind are resolved when the values are read: a map's kind overrides the name's
        specs[cand.quantity], how[cand.quantity] = ColumnSpec(cand.column), "recognised"
    return specs, how, notes


def _lookup(name: str, header: Header) -> str | None:
    """The header name a user's column name means: exact, else ignoring case and spacing, else
    'Load (N)' for the column 'Load' with '(N)' in the unit row."""
    names = list(header.names.values())
    if name in names:
        return name
    squash = lambda s: " ".join(s.split()).casefold()  # noqa: E731
    for candidate in names:
        if squash(candidate) == squash(name):
            return candidate
    for j, unit in header.units.items():
        if unit and squash(f"{header.names[j]} ({unit})") == squash(name):
            return header.names[j]
    return None


# ============================================================================ values and conversion


def _numeric(values: list, column: str, lines: np.ndarray, decimal: str, source: str) -> np.ndarray:
    """The column as floats; InputError naming the column and the file line of the first bad value."""
    out = np.array([_number(v, decimal) if v is not None else None for v in values], dtype=object)
    bad = np.array([v is None for v in out], dtype=bool)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        text = values[i]
        what = "empty value" if _is_empty(text) else f"non-numeric value {_cell_text(text)!r}"
        raise InputError(f"{what} at line {lines[i]} ({int(bad.sum())} bad value{'s' if bad.sum() > 1 else ''} in this column)",
                         source=source, field=column)
    return out.astype(float)


def _resolve_unit(quantity: str, spec: ColumnSpec, header: Header, values: np.ndarray, kind: str | None,
                  source: str, notes: list[str]) -> tuple[str, str]:
    """The unit of a column and where it comes from ('given', 'name', 'default'): the given unit,
    else the unit row's or the column name's, else SI -- but a strain column with values beyond 1
    (a nominal strain fraction) or 5 (a true one, 99.3 % nominal) is in %."""
    j = next(j for j, n in header.names.items() if n == spec.column)
    named = header.units.get(j) or unit_from_name(spec.column)[1]
    if spec.unit is not None:
        if named and _clean_unit(spec.unit) != named and _dimension(named) == _dimension(_clean_unit(spec.unit) or ""):
            notes.append(f"unit {spec.unit} given for {spec.column!r} overrides the {named} of its name")
        return spec.unit, "given"
    if named:
        if quantity == "lateral" and _dimension(named) in ("length", "dimensionless"):
            return named, "name"
        if quantity != "lateral" and _dimension(named) == _QUANTITY_DIMENSION[quantity]:
            return named, "name"
        option = "lateral" if quantity == "lateral" else quantity
        what = ("a length or a strain" if quantity == "lateral" else QUANTITIES[quantity][1])
        raise InputError(f"the unit {named!r} in the column name is not {what}; give the unit: --{option} "
                         f"'{spec.column}:UNIT'", source=source, field=spec.column)
    if quantity == "strain" and values.size and np.max(np.abs(values)) > (5.0 if kind == "true" else 1.0):
        notes.append(f"{spec.column!r} has no unit and values up to {np.max(np.abs(values)):g}, impossible as a "
                     "strain fraction in compression: read in %")
        return "%", "default"
    unit = "1" if quantity == "lateral" else QUANTITIES[quantity][0]
    notes.append(f"{spec.column!r} has no unit given or in its name: read in {unit} (SI)")
    return unit, "default"


def _flip_if_negative(values: np.ndarray, label: str, column: str, notes: list[str]) -> np.ndarray:
    """Compression (or lateral expansion) positive: flip a column whose large values are mostly negative."""
    big = np.abs(values) > 0.05 * np.max(np.abs(values)) if np.any(values) else np.zeros(len(values), bool)
    if big.any() and np.mean(values[big] < 0) > 0.5:
        notes.append(f"{label} column {column!r} is negative in compression: sign flipped")
        return -values
    return values


def nominal_strain(strain: np.ndarray, kind: str) -> np.ndarray:
    """Nominal (engineering) strain, compression positive, from a strain column of ``kind``: a true
    (logarithmic) compressive strain t gives e = 1 - exp(-t) (t = -ln(1 - e))."""
    return -np.expm1(-strain) if kind == "true" else strain


def nominal_stress(stress: np.ndarray, kind: str, strain: np.ndarray, lateral: np.ndarray | None) -> np.ndarray:
    """Nominal stress F / A0 (Pa) from a stress column of ``kind``. A true stress is F / A with the
    current area: A / A0 = (1 + lateral)^2 with a lateral strain (expansion positive), else
    1 / (1 - strain) for an incompressible specimen (an approximation for a foam)."""
    if kind != "true":
        return stress
    if lateral is not None:
        return stress * (1.0 + lateral) ** 2
    return stress / (1.0 - strain)


def _kind_of(quantity: str, spec: ColumnSpec, cmap: ColumnMap) -> str:
    """The kind of a strain/stress/lateral column: the column's, the map's, the name's, else engineering."""
    if quantity not in KIND_QUANTITIES:
        return "engineering"
    return spec.kind or cmap.kind.get(quantity) or classify_kind(spec.column) or "engineering"


def classify_kind(name: str) -> str | None:
    words = _normalise(unit_from_name(name)[0])
    if any(w in words for w in _TRUE_WORDS):
        return "true"
    if any(w in words for w in _ENG_WORDS):
        return "engineering"
    return None


# ============================================================================ reading a test


def _data_block(table: _Table, header: Header) -> tuple[dict[str, list], np.ndarray]:
    """The cells under the header, column name -> values, and the file line of every non-blank row."""
    rows = [(row, line) for row, line in zip(table.rows[header.data_start:], table.lines[header.data_start:])
            if not _blank(row)]
    data = {name: [row[j] if j < len(row) else None for row, _ in rows] for j, name in header.names.items()}
    return data, np.array([line for _, line in rows], dtype=int)


def _dedupe(header: Header) -> Header:
    """Two columns of the same name become 'Load (N)' and 'Load (N).1' (as pandas names them)."""
    seen: dict[str, int] = {}
    names = {}
    for j, name in header.names.items():
        if name in seen:
            seen[name] += 1
            name = f"{name}.{seen[name]}"
        else:
            seen[name] = 0
        names[j] = name
    return replace(header, names=names)


def _column_values(specs: dict[str, ColumnSpec], how: dict[str, str], header: Header, data: dict[str, list],
                   lines: np.ndarray, decimal: str, cmap: ColumnMap, source: str, notes: list[str]
                   ) -> tuple[dict[str, np.ndarray], dict[str, ColumnSpec]]:
    """Every column to read as numbers in SI (m, N, 1, Pa, s; lateral in m or 1), and its spec with
    the unit and kind resolved. A recognised time or lateral column that is not all numbers is
    left out with a note; any other bad value is an error naming the column and the line."""
    values, resolved, inferred = {}, {}, []
    for quantity, spec in specs.items():
        kind = _kind_of(quantity, spec, cmap) if quantity in KIND_QUANTITIES else None
        try:
            raw = _numeric(data[spec.column], spec.column, lines, decimal, source)
            unit, unit_from = _resolve_unit(quantity, spec, header, raw, kind, source, notes)
        except InputError:
            if how[quantity] == "recognised" and quantity in ("time", "lateral"):
                notes.append(f"{quantity} column {spec.column!r} not read (not all numbers)")
                continue
            raise
        target = None if quantity == "lateral" else QUANTITIES[quantity][0]
        values[quantity] = raw * _unit_factor(unit, target, quantity, spec.column,
                                              cmap.source if unit_from == "given" else source)
        resolved[quantity] = ColumnSpec(spec.column, unit, kind)
        if how[quantity] == "recognised" or unit_from != "given":
            inferred.append(quantity)
    if "true" in (cmap.kind.get("strain"), cmap.kind.get("stress")) and not ({"strain", "stress"} & set(values)):
        raise InputError(f"kind true given, but the columns read are {', '.join(repr(s.column) for s in resolved.values())}"
                         ": a kind applies to strain and stress columns, not to displacement or force",
                         source=cmap.source, field="kind")
    if inferred:
        notes.append("columns: " + ", ".join(f"{q} {r.column!r} in {r.unit}" + (" (true)" if r.kind == "true" else "")
                                             for q, r in resolved.items()))
    return values, resolved


def to_nominal(values: dict[str, np.ndarray], columns: dict[str, ColumnSpec], specimen: Specimen, lines: np.ndarray,
               source: str, notes: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Nominal strain (1), nominal stress (Pa) and lateral strain (1, or None), compression and
    lateral expansion positive, from the SI columns of :func:`_column_values`: signs flipped,
    displacement / height, force / area, true values converted (:func:`nominal_strain`,
    :func:`nominal_stress`), a lateral length divided by the side/diameter."""
    axial_q = "displacement" if "displacement" in values else "strain"
    load_q = "force" if "force" in values else "stress"
    axial, load = columns[axial_q], columns[load_q]
    axial_values = _flip_if_negative(values[axial_q], axial_q, axial.column, notes)
    load_values = _flip_if_negative(values[load_q], load_q, load.column, notes)
    if axial_q == "displacement":
        strain = axial_values / specimen.height
    else:
        strain = nominal_strain(axial_values, axial.kind)
        if axial.kind == "true":
            notes.append(f"true strain {axial.column!r} converted to nominal: e = 1 - exp(-true strain)")
    if np.max(strain) >= 1.0:
        i = int(np.argmax(strain))
        raise InputError(f"a nominal strain of {strain[i] * 100:.6g} % at line {lines[i]}: 100 % or more is impossible "
                         "in compression; check the unit, the specimen height or the kind (true strain)",
                         source=source, field=axial.column)
    lateral = None
    if "lateral" in values:
        spec = columns["lateral"]
        lateral = values["lateral"]
        if lateral_is_length(spec.unit):
            if np.min(np.abs(lateral)) > 0.5 * specimen.width:  # the current side/diameter, not its change
                notes.append(f"lateral column {spec.column!r} is the current {'side' if specimen.shape == 'cube' else 'diameter'}"
                             " (not its change): lateral strain relative to its first reading")
                lateral = lateral / lateral[0] - 1.0
            else:
                lateral = lateral / specimen.width
        lateral = _flip_if_negative(lateral, "lateral", spec.column, notes)
        if spec.kind == "true" and not lateral_is_length(spec.unit):
            lateral = np.expm1(lateral)
    if load_q == "force":
        return strain, load_values / specimen.area, lateral
    if load.kind == "true":
        notes.append(f"true stress {load.column!r} converted to nominal with "
                     + ("the measured lateral strain: s = s_true (1 + lateral)^2" if lateral is not None else
                        "constant volume: s = s_true / (1 - e), exact if the software assumed it too, an approximation "
                        "for a compressible foam (a lateral column gives the real area)"))
    return strain, nominal_stress(load_values, load.kind, strain, lateral), lateral


def _select_points(strain: np.ndarray, time: np.ndarray | None, lines: np.ndarray, branch: str,
                   max_strain: float | None, notes: list[str]) -> np.ndarray:
    """The indices of the points to fit: in time order, up to the largest compression for the
    loading ``branch``, and at most ``max_strain``."""
    order = np.arange(len(strain))
    if time is not None:
        order = np.argsort(time, kind="stable")
        if np.any(order != np.arange(len(order))):
            notes.append("rows sorted by time")
    keep = np.ones(len(strain), bool)
    if branch == "loading":
        peak = int(np.argmax(strain[order]))
        if peak < len(strain) - 1:
            notes.append(f"loading branch kept: {peak + 1} of {len(strain)} points "
                         f"(unloading after line {lines[order][peak]} dropped)")
        keep[peak + 1:] = False
    elif branch != "all":
        raise InputError(f"unknown branch {branch!r}; choose loading or all", field="--branch")
    if max_strain is not None:
        beyond = keep & (strain[order] > max_strain)
        if beyond.any():
            notes.append(f"{int(beyond.sum())} points beyond {max_strain * 100:g} % strain dropped")
        keep &= strain[order] <= max_strain
    return order[keep]


def read_test(path: str | Path, cmap: ColumnMap | None = None, *, branch: str = "loading",
              max_strain: float | None = None) -> CompressionTest:
    """Read one test file into a :class:`CompressionTest` (SI, nominal, compression positive).

    ``cmap`` may give any part of the columns and the geometry; the rest is found in the file (see
    the module docstring). ``branch``: "loading" keeps the points up to the largest compression (in
    time order when a time column is read), "all" keeps loading and unloading. ``max_strain`` drops
    points beyond it.
    """
    path = Path(path)
    src = str(path)
    cmap = cmap if cmap is not None else ColumnMap(source=src)
    cmap.check()
    table = read_table(path, cmap.sheet)
    header = _dedupe(find_header(table, cmap.skip_rows_for(path), src))
    notes: list[str] = []
    if header.line != table.lines[0] or header.units:
        notes.append(f"header at line {header.line}" + (f" after {header.index} lines of metadata" if header.index else "")
                     + (", units in the line under it" if header.units else ""))
    found, metadata, geometry_notes = read_geometry(table.rows[:header.index], table.lines[:header.index],
                                                    table.raw[:header.index] if table.raw is not None else None,
                                                    whitespace=table.raw is not None and table.delimiter is None)
    data, lines = _data_block(table, header)
    if len(lines) == 0:
        raise InputError(f"no data rows after the header (line {header.line})", source=src)
    given = {quantity: replace(spec, column=_given_column(spec.column, header, src)) for quantity, spec in cmap.columns.items()}
    specs, how, choice_notes = recognise_columns(header, given, data, src, table.decimal)
    notes += choice_notes
    specimen = cmap.specimen_for(path, found, notes)
    if any(n.startswith("geometry from the file") for n in notes):
        notes += geometry_notes
    values, columns = _column_values(specs, how, header, data, lines, table.decimal, cmap, src, notes)
    strain, stress, lateral = to_nominal(values, columns, specimen, lines, src, notes)
    axial = columns["displacement" if "displacement" in columns else "strain"]
    load = columns["force" if "force" in columns else "stress"]
    if np.max(strain) <= 0:
        raise InputError("no compression in the data (all displacements/strains are zero)", source=src, field=axial.column)
    if np.max(stress) <= 0:
        raise InputError("no compressive load in the data (every force/stress is zero or of the wrong sign)", source=src,
                         field=load.column)
    time = values.get("time")
    keep = _select_points(strain, time, lines, branch, max_strain, notes)
    if len(keep) == 0:
        raise InputError("no points left after selecting the loading branch and --max-strain", source=src)
    return CompressionTest(src, specimen, strain[keep], stress[keep], None if lateral is None else lateral[keep],
                           None if time is None else time[keep], lines[keep], notes,
                           "displacement/force" if "displacement" in columns else "strain/stress",
                           columns, header.line, metadata)


def _given_column(name: str, header: Header, source: str) -> str:
    """The header name of a column the map or an option gives; an error listing the file's columns."""
    column = _lookup(name, header)
    if column is None:
        names = list(header.names.values())
        near = get_close_matches(name, names, n=2)
        hint = f"; did you mean {', '.join(map(repr, near))}?" if near else ""
        raise InputError(f"no such column in the header (line {header.line}); the file has "
                         f"{', '.join(map(repr, names))}{hint}", source=source, field=name)
    return column


def read_tests(paths, cmap: ColumnMap | None = None, **kw) -> list[CompressionTest]:
    if not paths:
        raise InputError("give at least one compression test file", field="files")
    return [read_test(p, cmap, **kw) for p in paths]
