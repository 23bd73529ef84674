"""Build FMI 3.0 FMUs (Model Exchange + Co-Simulation) from Modelica with rumoca 0.9.20 and gcc.

Pipeline per model: Modelica text -> rumoca ``fmi3`` codegen (C sources + modelDescription.xml) ->
post-processing of rumoca's output (:mod:`orchestrator.fmu.postprocess`: DefaultExperiment, nominals,
units, messages and parameter bounds in the FMU, a distinct modelIdentifier, descriptions) ->
``gcc`` shared library for x86_64-linux -> zip with ``sources/`` and ``sources/buildDescription.xml``
so that the FMU stands alone (any C compiler rebuilds it from its sources, nothing refers to the
building machine). Zips are deterministic: sorted entries, fixed timestamps and permissions, so a
rebuild with the same toolchain gives the same bytes. Builds are cached by content hash
(Modelica text, model name, generator, post-processor and compiler versions, flags) under ``.cache/fmus/``.
:func:`compiler_problem` says, without building, whether this machine can build at all (the runtime
installs without the compiler: committed and cached FMUs need none).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError
from ..processes import die_with_parent
from ..paths import cache_dir
from ..files import atomic_file, copy_atomic, file_lock, scratch, write_atomic
from .models import softgrasp_inputs
from .postprocess import POSTPROCESS_VERSION, PostprocessError, postprocess

RUMOCA_VERSION = "0.9.20"
#: gcc flags of every build, committed and on demand: -O2 (issue 18, bench/body_opt.py). On the paper
#: cube's body it closes 1.5x (quasi-static) to 2.5x (dynamic) faster in CPU than the earlier
#: "-O1 -finline-small-functions", in 0.92x of its gcc CPU, with bit-identical results; plain -O1 does
#: not inline rumoca's accessors (17x slower right-hand sides).
DEFAULT_OPT = "-O2"
OPT_CHOICES = ("-O0", "-O1", "-O1 -finline-small-functions", DEFAULT_OPT)
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
PLATFORM = "x86_64-linux"
#: how to install the compiler (the `build` extra of pyproject.toml)
INSTALL_HINT = "pip install -e '.[build]' (rumoca 0.9.20 builds from source with cargo, about 15 min the first time)"


@dataclass(frozen=True)
class BuildReport:
    """What a build produced and what each stage cost (seconds)."""

    model: str
    fmu: Path
    key: str
    cached: bool
    modelica_lines: int
    c_lines: int
    codegen_s: float
    compile_s: float
    opt: str


# ----------------------------------------------------------------------------- toolchain

def rumoca_version() -> str:
    try:
        from importlib.metadata import version

        return version("rumoca")
    except Exception:
        return "missing"


def gcc_version() -> str:
    try:
        return subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "missing"


def compiler_problem() -> str | None:
    """Why this machine cannot build FMUs (rumoca 0.9.20 and gcc are needed), or None if it can."""
    if rumoca_version() != RUMOCA_VERSION:
        have = "is not installed" if rumoca_version() == "missing" else f"{rumoca_version()} is installed"
        return f"the Modelica compiler rumoca {RUMOCA_VERSION} {have}: {INSTALL_HINT}"
    if gcc_version() == "missing":
        return "gcc is not installed (the FMUs' C sources are compiled with it)"
    return None


def build_key(modelica: str, model: str, opt: str, generator_version: str, postprocessed: bool = True) -> str:
    """The cache key of a build. It names the rumoca version a build needs (only RUMOCA_VERSION builds),
    not the installed one, so a cached FMU is found without the compiler installed. A build without the
    post-processor (``postprocessed=False``, as the FMUs committed before it were built) has the key it had
    before the post-processor existed."""
    h = hashlib.sha256()
    parts = (modelica, model, opt, generator_version, RUMOCA_VERSION, *((POSTPROCESS_VERSION,) if postprocessed else ()),
             gcc_version(), PLATFORM)
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _codegen(modelica_file: Path, model: str, outdir: Path) -> None:
    try:
        import rumoca
    except ImportError:
        raise BuildError(f"the Modelica compiler rumoca {RUMOCA_VERSION} is not installed: {INSTALL_HINT}") from None
    if rumoca_version() != RUMOCA_VERSION:
        raise BuildError(f"rumoca {rumoca_version()} installed; only {RUMOCA_VERSION} has a working FMI 3.0 target")
    try:
        rumoca.Session().codegen_file(str(modelica_file), model, "fmi3", str(outdir))
    except Exception as exc:
        raise BuildError(f"rumoca failed on {model}: {exc}") from None


def _compile(sources: list[Path], identifier: str, out: Path, opt: str, cwd: Path) -> None:
    # Relative paths and no debug info: the binary names no directory of this machine.
    cmd = ["gcc", "-shared", "-fPIC", *opt.split(), "-std=c99", "-w", "-ffile-prefix-map=" + str(cwd) + "=.",
           "-Wl,--build-id=none", "-o", str(out.relative_to(cwd)), *[str(s.relative_to(cwd)) for s in sources], "-lm"]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, preexec_fn=die_with_parent)
    if proc.returncode != 0:
        raise BuildError(f"gcc failed on {identifier}:\n{proc.stderr[-3000:]}")


def _build_description(identifier: str, sources: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{s}"/>' for s in sources)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{identifier}" description="Plain C99; link with the math library (-lm)">
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def write_deterministic_zip(root: Path, out: Path) -> None:
    """Zip ``root`` into ``out`` with sorted names, fixed dates and permissions (same bytes every time).

    Written through a temporary sibling named after this process and renamed over ``out``, so a
    reader never sees a partial FMU and concurrent writers do not mix their bytes."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    with atomic_file(out) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
            for path in files:
                info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                info.create_system = 3
                zf.writestr(info, path.read_bytes(), compresslevel=9)


def _count_lines(paths) -> int:
    return sum(p.read_text(errors="replace").count("\n") for p in paths)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def valid_fmu_file(path: Path, sha256: str | None = None) -> bool:
    """``path`` is a readable FMU archive (every member's CRC checks, a modelDescription.xml) and,
    with ``sha256``, has exactly those bytes."""
    try:
        with zipfile.ZipFile(path) as zf:
            if "modelDescription.xml" not in zf.namelist() or zf.testzip() is not None:
                return False
    except (OSError, zipfile.BadZipFile, EOFError, ValueError):
        return False
    return sha256 is None or file_sha256(path) == sha256


def _cache_entry(cache_dir: Path, key: str, model: str) -> tuple[Path, Path]:
    entry = Path(cache_dir) / key[:16]
    return entry / f"{model.split('.')[-1]}.fmu", entry / f"{model.split('.')[-1]}.json"


def _cached_report(fmu: Path, meta: Path, model: str, key: str, opt: str) -> dict | None:
    """The record of a valid cache entry, else None (a missing, partial or corrupt entry)."""
    try:
        info = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if info.get("key") != key or not valid_fmu_file(fmu, info.get("sha256")):
        return None
    return info


def build_fmu(modelica: str, model: str, out: Path | None, *, opt: str = DEFAULT_OPT, generator_version: str = "library",
              cache_dir: Path | None = None, postprocessed: bool = True) -> BuildReport:
    """Build ``model`` (a class of the single-file package text ``modelica``) into the FMU ``out``
    (``out=None`` with a ``cache_dir``: the FMU is the cache entry itself, no copy).

    With ``cache_dir``, a valid earlier build with the same key is copied instead of rebuilt. One
    process builds a key at a time (a lock per key); the others wait and reuse its result. Every
    cache hit is checked (a readable archive with the recorded SHA-256); a bad entry is rebuilt.
    ``out`` and cache entries are written through temporary siblings and renamed into place.
    ``postprocessed=False``: rumoca's output compiled as it is, without :mod:`orchestrator.fmu.postprocess`
    (how the FMUs committed before the post-processor were built: the stale check reproduces them so).
    """
    key = build_key(modelica, model, opt, generator_version, postprocessed)
    mo_lines = modelica.count("\n")
    if out is None and cache_dir is None:
        raise ValueError("build_fmu needs an output path or a cache folder")
    if cache_dir is None:
        out = Path(out)
        with file_lock(_lock_path(out)):
            c_lines, t_codegen, t_compile = _build(modelica, model, out, opt, generator_version, postprocessed)
        return BuildReport(model, out, key, False, mo_lines, c_lines, t_codegen, t_compile, opt)
    cached, meta = _cache_entry(Path(cache_dir), key, model)
    out = cached if out is None else Path(out)
    with file_lock(Path(cache_dir) / "locks" / f"{key[:16]}.lock"):
        info = _cached_report(cached, meta, model, key, opt)
        fresh = info is None
        if fresh:
            c_lines, t_codegen, t_compile = _build(modelica, model, cached, opt, generator_version, postprocessed)
            info = {"model": model, "key": key, "modelica_lines": mo_lines, "c_lines": c_lines, "codegen_s": t_codegen,
                    "compile_s": t_compile, "opt": opt, "sha256": file_sha256(cached)}
            write_atomic(meta, json.dumps(info) + "\n")
    if cached.resolve() != out.resolve():
        out.parent.mkdir(parents=True, exist_ok=True)
        copy_atomic(cached, out)
    if fresh:
        return BuildReport(model, out, key, False, mo_lines, info["c_lines"], info["codegen_s"], info["compile_s"], opt)
    return BuildReport(model, out, key, True, info["modelica_lines"], info["c_lines"], 0.0, 0.0, opt)


def cached_build(modelica: str, model: str, *, opt: str = DEFAULT_OPT, generator_version: str = "library",
                 cache_dir: Path) -> Path | None:
    """The FMU of a valid earlier build with this key in ``cache_dir`` (nothing is built), else None."""
    key = build_key(modelica, model, opt, generator_version)
    fmu, meta = _cache_entry(Path(cache_dir), key, model)
    return fmu if _cached_report(fmu, meta, model, key, opt) is not None else None


def _lock_path(out: Path) -> Path:
    """A lock for builds into ``out`` (beside the build cache, not in the output folder)."""
    digest = hashlib.sha256(str(Path(out).absolute()).encode()).hexdigest()[:16]
    return cache_dir() / "locks" / f"out-{digest}.lock"


def _build(modelica: str, model: str, out: Path, opt: str, generator_version: str,
           postprocessed: bool = True) -> tuple[int, float, float]:
    """Codegen + gcc + zip into ``out``; returns (C lines, codegen s, compile s)."""
    with scratch("build") as tmp:
        mo_file = tmp / "model.mo"
        mo_file.write_text(modelica)
        gen = tmp / "gen"
        t0 = time.perf_counter()
        _codegen(mo_file, model, gen)
        t_codegen = time.perf_counter() - t0
        md = gen / "modelDescription.xml"
        if not md.exists():
            raise BuildError(f"rumoca wrote no modelDescription.xml for {model}")
        if postprocessed:
            try:
                postprocess(gen, **softgrasp_inputs(model, modelica))
            except PostprocessError as exc:
                raise BuildError(f"post-processing rumoca's output for {model} failed: {exc}") from None
        ident = re.search(r'modelIdentifier="([^"]+)"', md.read_text()).group(1)
        sources = sorted((gen / "sources").glob("*.c"))
        c_lines = _count_lines(sorted((gen / "sources").glob("*.[ch]")))
        # rumoca's helper script at the FMU root is not part of the standard layout; sources/ keeps
        # its CMakeLists.txt and our buildDescription.xml (which also names the math library).
        (gen / "build.sh").unlink(missing_ok=True)
        (gen / "sources" / "buildDescription.xml").write_text(_build_description(ident, [s.name for s in sources]))
        bindir = gen / "binaries" / PLATFORM
        bindir.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        _compile(sources, ident, bindir / f"{ident}.so", opt, gen)
        t_compile = time.perf_counter() - t0
        # FMI 3.0 'extra/' folder, reverse-domain named: how this FMU was built (no machine paths)
        extra = gen / "extra" / "org.softgrasp"
        extra.mkdir(parents=True, exist_ok=True)
        record = {"model": model, "generator_version": generator_version, "rumoca": rumoca_version(),
                  "gcc": gcc_version(), "flags": opt, "platform": PLATFORM,
                  "source_sha256": hashlib.sha256(modelica.encode()).hexdigest()}
        if postprocessed:  # absent: built before the post-processor (or without it)
            record["postprocess"] = POSTPROCESS_VERSION
        (extra / "build.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
        _check_no_machine_paths(gen, tmp)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_deterministic_zip(gen, out)
    return c_lines, t_codegen, t_compile


def build_info(fmu: Path) -> dict:
    """The build record ``extra/org.softgrasp/build.json`` of an FMU built here ({} if none)."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read("extra/org.softgrasp/build.json"))
    except (KeyError, zipfile.BadZipFile, OSError, ValueError):
        return {}


def _check_no_machine_paths(gen: Path, tmp: Path) -> None:
    """Refuse to ship an FMU whose files name the build directory."""
    needle = str(tmp).encode()
    for path in gen.rglob("*"):
        if path.is_file() and needle in path.read_bytes():
            raise BuildError(f"{path.relative_to(gen)} contains the build path {tmp}; refusing to ship it")
