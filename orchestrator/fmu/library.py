"""The SoftGrasp Modelica library and its committed FMUs in ``fmus/``.

``LIBRARY_MODELS`` lists the models exported as FMUs. Generated members (the compression tests) are
rewritten from :mod:`orchestrator.model.modelgen` before every build, so ``modelica/`` and ``fmus/`` can
be checked for staleness: :func:`stale_files` and :func:`stale_fmus`.
"""

from __future__ import annotations

import dataclasses
import json
import re
import zipfile
from pathlib import Path

import numpy as np

from ..geometry.meshing import mesh_primitive
from ..model import modelgen
from ..model.material import Hyperfoam, Law, NeoHookean, Yeoh
from ..files import scratch
from ..paths import FMU_DIR, LIBRARY_DIR
from .build import DEFAULT_OPT, BuildReport, build_fmu, build_info
from .postprocess import POSTPROCESS_VERSION

LIBRARY_MODELS = ("SingleContact", "CompressionTestCube", "CompressionTestCylinder")


def read_package(directory: Path) -> list[str]:
    """Class texts of a package directory (package.mo first, then package.order), `within` removed."""
    pkg = (directory / "package.mo").read_text()
    pkg = re.sub(r"^\s*within[^;]*;\s*", "", pkg, count=1)
    order_file = directory / "package.order"
    names = order_file.read_text().split() if order_file.exists() else []
    for entry in sorted(directory.iterdir()):
        stem = entry.stem if entry.suffix == ".mo" else entry.name
        if entry.name != "package.mo" and (entry.suffix == ".mo" or (entry / "package.mo").exists()) and stem not in names:
            names.append(stem)
    members = []
    for name in names:
        if (directory / name / "package.mo").exists():
            members.append("\n".join(read_package(directory / name)))
        else:
            text = (directory / f"{name}.mo").read_text()
            members.append(re.sub(r"^\s*within[^;]*;\s*", "", text, count=1))
    # insert the members before the package's closing "end Name;" (after its annotation, if any)
    head, tail = re.match(r"(?s)(.*?)(\n\s*(?:annotation\(.*\);\s*)?end\s+\w+\s*;\s*)$", pkg).groups()
    return [head, *members, tail]


def flatten_library(directory: Path = LIBRARY_DIR) -> str:
    """The library as one standard single-file package (rumoca's codegen takes one file)."""
    return "\n".join(read_package(Path(directory))).strip() + "\n"




def functions_text(directory: Path = LIBRARY_DIR) -> str:
    """The library's ``Units`` and ``Functions`` packages as Modelica text (generated bodies include
    them, so each body model is a self-contained single-file package)."""
    units = re.sub(r"^\s*within[^;]*;\s*", "", (Path(directory) / "Units.mo").read_text(), count=1)
    return units + "\n" + "\n".join(read_package(Path(directory) / "Functions"))




def class_lines(name: str, library_dir: Path = LIBRARY_DIR) -> int:
    """Lines of the Modelica file of library class ``name``."""
    return (library_dir / f"{name}.mo").read_text().count("\n")


#: the library's compression tests: (shape, width m, height m, law) -- a 40 mm Yeoh cube (rubbers and
#: silicones: c2, c3 are FMU parameters) and a 40 x 30 mm hyperfoam cylinder (foams: exponents 8 and
#: -2 in the model, frac2 an FMU parameter, 0 = one term), frictionless platens, gmsh meshes of
#: about 60 nodes (frictionless platens compress any mesh homogeneously: the mesh does not matter)
LIBRARY_SPECIMENS = {"CompressionTestCube": ("cube", 0.04, 0.04, Yeoh()),
                     "CompressionTestCylinder": ("cylinder", 0.04, 0.03, Hyperfoam(alpha=8, alpha2=-2))}
SPECIMEN_NODES = 60


def compression_specimen(shape: str, width: float = 0.04, height: float = 0.04, *, law: Law | None = None,
                         target_nodes: int = 120, bonded: bool = False, name: str | None = None) -> modelgen.Specimen:
    """The meshed specimen of a compression test (gmsh, deterministic), bottom on z = 0."""
    if shape == "cube":
        if abs(width - height) > 1e-12:
            mesh = mesh_primitive("box", {"x": width, "y": width, "z": height}, target_nodes=target_nodes)
        else:
            mesh = mesh_primitive("cube", {"edge": width}, target_nodes=target_nodes)
    elif shape == "cylinder":
        mesh = mesh_primitive("cylinder", {"radius": width / 2, "length": height, "axis": "z"}, target_nodes=target_nodes)
    else:
        raise ValueError(f"unknown specimen shape {shape!r}")
    nodes = np.asarray(mesh.nodes) - np.array([0.0, 0.0, float(np.min(mesh.nodes[:, 2]))])
    return modelgen.Specimen(name or "CompressionTest" + shape.capitalize(), shape, width, height, nodes,
                    np.asarray(mesh.tets), law or NeoHookean(), bonded)


def generated_members() -> dict[str, str]:
    """File name -> Modelica text of every generated library member."""
    out = {}
    for name, (shape, width, height, law) in LIBRARY_SPECIMENS.items():
        spec = compression_specimen(shape, width, height, law=law, target_nodes=SPECIMEN_NODES, name=name)
        out[f"{spec.model_name}.mo"] = modelgen.compression_test_model(spec)
    return out


def stale_files(library_dir: Path = LIBRARY_DIR) -> list[str]:
    """Generated members whose committed text differs from what the generator writes now."""
    return [name for name, text in generated_members().items()
            if not (library_dir / name).exists() or (library_dir / name).read_text() != text]


def write_generated(library_dir: Path = LIBRARY_DIR) -> list[str]:
    changed = stale_files(library_dir)
    for name, text in generated_members().items():
        if name in changed:
            (library_dir / name).write_text(text)
    return changed


def build_library(out_dir: Path = FMU_DIR, models=LIBRARY_MODELS, *, opt: str = DEFAULT_OPT,
                  cache_dir: Path | None = None, progress=None) -> list[BuildReport]:
    """Regenerate the generated members, then build every model of ``models`` into ``out_dir``."""
    write_generated()
    text = flatten_library()
    reports = []
    for name in models:
        if progress:
            progress(name)
        report = build_fmu(text, f"SoftGrasp.{name}", Path(out_dir) / f"{name}.fmu", opt=opt,
                           generator_version=modelgen.GENERATOR_VERSION, cache_dir=cache_dir)
        reports.append(dataclasses.replace(report, modelica_lines=class_lines(name)))
    return reports


def compare_fmus(a: Path, b: Path) -> list[str]:
    """Entries that differ between two FMUs (empty when identical entry by entry).

    Binaries are compared only when both were built by the same gcc (recorded in
    ``extra/org.softgrasp/build.json``): another compiler gives other bytes from the same sources.
    """
    with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
        names = sorted(set(za.namelist()) | set(zb.namelist()))
        info = "extra/org.softgrasp/build.json"
        same_gcc = (info in za.namelist() and info in zb.namelist()
                    and json.loads(za.read(info))["gcc"] == json.loads(zb.read(info))["gcc"])
        diff = []
        for n in names:
            if (n.startswith("binaries/") or n == info) and not same_gcc:
                continue
            if n not in za.namelist() or n not in zb.namelist() or za.read(n) != zb.read(n):
                diff.append(n)
        return diff


def stale_fmus(models=LIBRARY_MODELS, *, opt: str = DEFAULT_OPT) -> dict[str, list[str]]:
    """Rebuild ``models`` from ``modelica/`` into a temporary folder and compare with ``fmus/``.

    Returns model -> differing entries (or ["missing"]). Empty dict: ``fmus/`` is up to date.

    A committed FMU is rebuilt as its build record says it was built: with the post-processor
    (:mod:`orchestrator.fmu.postprocess`) if ``extra/org.softgrasp/build.json`` names its version (an older
    version than this checkout's is reported as stale), without it if the record predates it; the
    latter are up to date against ``modelica/`` and get the post-processing at the next ``softgrasp build-fmus``.
    """
    problems: dict[str, list[str]] = {}
    with scratch("stale") as tmp:
        text = flatten_library()
        for name in models:
            committed = FMU_DIR / f"{name}.fmu"
            if not committed.exists():
                problems[name] = ["missing"]
                continue
            recorded = build_info(committed).get("postprocess")
            if recorded is not None and recorded != POSTPROCESS_VERSION:
                problems[name] = [f"post-processor version {recorded} (this checkout: {POSTPROCESS_VERSION})"]
                continue
            fresh = Path(tmp) / f"{name}.fmu"
            build_fmu(text, f"SoftGrasp.{name}", fresh, opt=opt, generator_version=modelgen.GENERATOR_VERSION,
                      postprocessed=recorded is not None)
            diff = compare_fmus(committed, fresh)
            if diff:
                problems[name] = diff
    return problems
