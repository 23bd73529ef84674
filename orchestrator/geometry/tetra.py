"""Tetrahedral meshes of arbitrary closed triangle surfaces (scans, CAD exports) with fTetWild.

``tetrahedralize(vertices, faces, target_nodes=N)`` fills a closed surface (metres) with tetrahedra
and returns ``(nodes, tets)``: positively oriented tets, no unused node, every tet above
``MIN_DIHEDRAL_DEG`` (measured: 7-30 deg at 150-500 nodes), the node count within
``NODE_COUNT_TOLERANCE`` (15 %; the search usually stops within 8 %) of ``N``. The arrays pass
``meshing.TetMesh.from_tets``; the frame is the input's (not re-centred).

Why fTetWild (through ``pytetwild``) and not gmsh (bench/results/meshing.md, section 3): gmsh
needs a parametrisation of the surface to remesh it (``classifySurfaces`` + ``createGeometry``),
which fails on noisy or lumpy scans and on boolean unions ("Wrong topology of boundary mesh for
parametrization": tests/data/surfaces/lumpy_bunny.obj, the union of decomposition.obj); filling
the volume of the discrete triangles as they are (no reparametrisation) keeps their shapes, so on a
surface decimated to the node budget it gave min dihedral angles of 2 deg, refused slivers under 1
deg (thin cup, double torus) and no control of the node count (the star prism stays at 75 nodes).
fTetWild meshes inside an envelope of the input instead of on it: it takes any closed (even
self-intersecting) surface, remeshes it at the requested edge length and gives well-shaped tets.

How the node count is met: fTetWild's ideal edge length ``h`` and its envelope ``epsilon`` (how far
its surface may stray from the input) are tied, ``epsilon = ENVELOPE_PER_EDGE * h``: a coarse mesh
cannot follow a scan's noise, and at fTetWild's default envelope (1e-3 of the bounding box) it
refines the surface until it does (an 80 mm scan then never gets below ~1500 nodes). ``h`` is
searched (``_next_edge``: Newton steps on log nodes vs log h; the count is noisy, about +-10 % from
run to run) until the count is within ``SEARCH_TOLERANCE`` (8 %; 12 % after 5 runs). The surface
nodes of the chosen mesh are then moved onto the input surface (closest point; a move is kept only
where no tet inverts or degrades), so the mesh is inscribed in the input as a gmsh mesh is. An inscribed coarse mesh of a
curved solid is too small (-3 % of volume for a 300-node sphere, -7 % for the double torus, gmsh's
-13 %), so by default (``match_volume=True``) the surface nodes are then offset along their normals
by one common distance (a fraction of a mm) that gives the mesh the volume of the input: the mass
of the body is right and the surface straddles the input instead of lying inside it.
``match_volume=False`` keeps the inscribed mesh.

Determinism. fTetWild (commit d7d99bb, in pytetwild 0.4.2) is not deterministic, even on one
thread: it shuffles the input triangles with a ``std::mt19937`` seeded from ``std::random_device``
(TriangleInsertion.cpp), pytetwild does not expose its ``not_sort_input`` switch, and a static
generator carries over from call to call. So every ``tetrahedralize`` runs its whole size search in
a fresh child process, single-threaded (TBB ``num_threads=1``, ``OMP_NUM_THREADS=1``), with a
one-function C library preloaded (``LD_PRELOAD``) that makes ``std::random_device`` return a
constant; it is compiled once with the C compiler the FMU builds use (``cc``) into
``.cache/tetwild/``. The same arrays then give bit-identical meshes (tests/test_surfaces.py), on
one machine and library build (like gmsh's, fTetWild's floating point may differ on another CPU).
Without a C compiler the mesh is still made, with a ``MeshWarning`` that it is not reproducible. The
child process also bounds the time (``timeout``) and keeps a crash of the C++ code from taking the
caller down.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ..files import scratch
from ..paths import SOURCE_ROOT, cache_dir
from ..processes import die_with_parent
from . import meshing
from .quality import dihedral_angles, signed_volumes

__all__ = ["ENVELOPE_PER_EDGE", "NODE_COUNT_TOLERANCE", "TETRAHEDRALIZE_TIMEOUT", "tetrahedralize"]

#: fTetWild's envelope (max distance of its surface from the input) per unit of its edge length.
ENVELOPE_PER_EDGE = 0.15
#: The envelope is never tighter than fTetWild's default (relative to the bounding-box diagonal).
_MIN_ENVELOPE_REL = 1e-3
#: The count must end within this relative error of the target, else MeshError.
NODE_COUNT_TOLERANCE = 0.15
#: The size search stops as soon as the count is within this relative error (fTetWild's count scatters
#: by about +-10 % from run to run at one edge length, so a tighter stop costs many runs).
SEARCH_TOLERANCE = 0.08
#: ... and after this many runs within this one (a noisy surface, e.g. a boolean union, can take
#: 12 runs to land within 8 %).
_PATIENT_RUNS = 5
_LATE_TOLERANCE = 0.12
_MAX_RUNS = 12
#: fTetWild's mesh optimisation: passes and the AMIPS energy at which it stops (its defaults: 80, 10).
_OPT_ITERATIONS = 40
_STOP_ENERGY = 10.0
#: Seconds the whole search may take before its process is stopped.
TETRAHEDRALIZE_TIMEOUT = 300.0
#: A projected surface node is kept only if every tet around it keeps a dihedral angle of at least
#: max(this, half its smallest angle before the move), in degrees.
_PROJECTION_MIN_DIHEDRAL = 5.0

_SHIM_SOURCE = """\
/* softgrasp (orchestrator/geometry/tetra.py): preloaded into the fTetWild child process only.
   fTetWild seeds the shuffle of its input triangles with std::random_device; returning a
   constant from it makes the mesh reproducible. libstdc++: unsigned random_device::_M_getval(). */
unsigned int _ZNSt13random_device9_M_getvalEv(void *self) { (void)self; return 5489u; }
"""


# --------------------------------------------------------------------------------------------------
# public entry point
# --------------------------------------------------------------------------------------------------


def tetrahedralize(vertices, faces, *, target_nodes: int | None = None, edge_length: float | None = None,
                   match_volume: bool = True, timeout: float | None = None, source: str = "surface",
                   info: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedral mesh of the closed triangle surface (``vertices`` (V, 3) in m, ``faces`` (F, 3))
    with about ``target_nodes`` nodes, or (instead) at fTetWild's ideal ``edge_length`` (m, one run,
    no search). Returns ``(nodes (N, 3) float64, tets (M, 4) int64)``.

    Give it a repaired surface (``geometry.surfaces.load_surface``), decimated to a few thousand
    faces (``surfaces.decimate``): fTetWild's time grows with its input. ``match_volume`` (default)
    offsets the surface to the input's volume, else the surface nodes lie on the input (inscribed).
    Deterministic: the same arrays give bit-identical output (see the module docstring). Raises
    ``MeshError`` (naming ``source``) for a surface that is not closed, when fTetWild fails, when
    the count cannot be met within 15 %, or after ``timeout`` seconds (default 300). ``info``, if
    given, is filled with the search's record: ``runs`` (edge length, envelope, nodes, seconds of
    each fTetWild run), ``edge_length``, ``epsilon`` (m), ``projected_nodes``,
    ``inscribed_volume_error`` (the inscribed mesh against the input surface: how coarse the mesh is
    for the shape; -10 % is meshing.py's "too coarse"), ``volume_error`` (the mesh returned),
    ``seconds``. The input's vertex order does not matter: the surface is put in a canonical order
    (vertices sorted by coordinates, faces by index) before fTetWild sees it.
    """
    v, f = _canonical_surface(*_check_surface(vertices, faces, source))
    if (target_nodes is None) == (edge_length is None):
        raise meshing.MeshError("give target_nodes or edge_length (one of them)", source=source)
    if edge_length is not None:
        h = float(edge_length)
        size = float(np.ptp(v, axis=0).max())
        if not (math.isfinite(h) and 0 < h < size):
            raise meshing.MeshError(f"edge_length must be positive and under the object's size ({size:.3g} m), got "
                                    f"{edge_length!r}", source=source, field="edge_length")
        target = None
    else:
        h = None
        target = _check_target(target_nodes, source)
    request = {"vertices": v, "faces": f, "target_nodes": target, "edge_length": h, "source": source,
               "match_volume": bool(match_volume)}
    result = _run_child(request, TETRAHEDRALIZE_TIMEOUT if timeout is None else float(timeout), source)
    for message in result["warnings"]:
        warnings.warn(message, meshing.MeshWarning, stacklevel=2)
    if result["error"] is not None:
        message, fld = result["error"]
        raise meshing.MeshError(message, source=source, field=fld)
    if info is not None:
        info.update(result["info"])
    return result["nodes"], result["tets"]


def _check_surface(vertices, faces, source: str) -> tuple[np.ndarray, np.ndarray]:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
        raise meshing.MeshError(f"vertices must be a (V >= 4, 3) array, got shape {v.shape}", source=source)
    if not np.all(np.isfinite(v)):
        raise meshing.MeshError("vertices contain NaN or infinite coordinates", source=source)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4 or not np.issubdtype(f.dtype, np.integer):
        raise meshing.MeshError(f"faces must be an (F >= 4, 3) integer array, got {f.dtype} {f.shape}",
                                source=source)
    if f.min() < 0 or f.max() >= len(v):
        raise meshing.MeshError(f"faces index out of range 0..{len(v) - 1}", source=source)
    f = np.ascontiguousarray(f, dtype=np.int64)
    e = np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    if np.any(counts != 2):
        raise meshing.MeshError(f"surface not closed: {int(np.sum(counts == 1))} open and {int(np.sum(counts > 2))} "
                                "non-manifold edge(s); repair it first (orchestrator.geometry.surfaces)",
                                source=source)
    return v, f


def _canonical_surface(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same surface with unused vertices dropped, vertices sorted by (x, y, z), each face rotated
    to start at its smallest index (orientation kept) and faces sorted: two files of one surface
    with their vertices in different orders give fTetWild the same arrays, hence the same mesh."""
    used = np.unique(f)
    order = used[np.lexsort((v[used, 2], v[used, 1], v[used, 0]))]
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[order] = np.arange(len(order))
    g = remap[f]
    k = np.argmin(g, axis=1)
    g = np.take_along_axis(g, (k[:, None] + np.arange(3)[None, :]) % 3, axis=1)
    g = g[np.lexsort((g[:, 2], g[:, 1], g[:, 0]))]
    return np.ascontiguousarray(v[order]), np.ascontiguousarray(g)


def _check_target(target_nodes, source: str) -> int:
    if isinstance(target_nodes, bool) or not isinstance(target_nodes, (int, np.integer)) or target_nodes < 8:
        raise meshing.MeshError(f"target_nodes must be an integer >= 8, got {target_nodes!r}", source=source,
                                field="target_nodes")
    if target_nodes > 20000:
        raise meshing.MeshError(f"target_nodes {target_nodes} is far too many for a Modelica model",
                                source=source, field="target_nodes")
    return int(target_nodes)


# --------------------------------------------------------------------------------------------------
# the child process
# --------------------------------------------------------------------------------------------------


def _shim() -> Path | None:
    """The preload library that fixes std::random_device, compiled on first use (None: no compiler)."""
    key = hashlib.sha256(_SHIM_SOURCE.encode()).hexdigest()[:12]
    shim_dir = cache_dir() / "tetwild"
    path = shim_dir / f"fixed-random-device-{key}.so"
    if path.is_file():
        return path
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    try:
        shim_dir.mkdir(parents=True, exist_ok=True)
        with scratch("shim") as tmp:
            src, out = tmp / "shim.c", tmp / "shim.so"
            src.write_text(_SHIM_SOURCE)
            proc = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(src)], capture_output=True,
                                  text=True, timeout=60)
            if proc.returncode != 0 or not out.is_file():
                return None
            staged = path.with_name(f".{path.name}.{os.getpid()}")
            shutil.copyfile(out, staged)
            os.replace(staged, path)  # atomic: concurrent first uses both end with a whole file
    except (OSError, subprocess.SubprocessError):  # a read-only install, a broken compiler
        return None
    return path


def _run_child(request: dict, timeout: float, source: str) -> dict:
    """Run ``_worker`` in a fresh Python process in a private scratch folder (its working directory
    too: fTetWild writes ``__tracked_surface.stl`` into the current directory), removed afterwards."""
    shim = _shim()
    env = dict(os.environ)
    root = str(SOURCE_ROOT)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["OMP_NUM_THREADS"] = "1"
    if shim is not None:
        env["LD_PRELOAD"] = str(shim) + (" " + env["LD_PRELOAD"] if env.get("LD_PRELOAD") else "")
    request = dict(request, shim=None if shim is None else str(shim))
    with scratch("tetra") as tmp:
        inp, out, work = tmp / "request.pkl", tmp / "result.pkl", tmp / "work"
        work.mkdir()
        with open(inp, "wb") as fh:
            pickle.dump(request, fh)
        cmd = [sys.executable, "-c",
               "import sys; from orchestrator.geometry.tetra import _worker; _worker(*sys.argv[1:])",
               str(inp), str(out)]
        try:
            proc = subprocess.run(cmd, env=env, cwd=work, capture_output=True, text=True, timeout=timeout,
                                  preexec_fn=die_with_parent)
        except subprocess.TimeoutExpired:
            raise meshing.MeshError(f"fTetWild did not finish within {timeout:g} s; simplify the surface "
                                    "(fewer faces) or give a larger timeout", source=source) from None
        if not out.exists():
            tail = " | ".join((proc.stderr or "").strip().splitlines()[-3:])
            raise meshing.MeshError(f"the fTetWild process failed (exit code {proc.returncode}): {tail}",
                                    source=source)
        with open(out, "rb") as fh:
            return pickle.load(fh)


def _worker(request_path: str, result_path: str) -> None:
    """Child-process entry: read the request, run the size search, write arrays or an error."""
    with open(request_path, "rb") as fh:
        req = pickle.load(fh)
    result: dict = {"error": None, "warnings": [], "info": {}}
    shim = req.get("shim")
    loaded = False
    if shim:
        try:
            loaded = shim in Path("/proc/self/maps").read_text()
        except OSError:
            loaded = True  # cannot check (not Linux?): trust LD_PRELOAD
    if not loaded:
        result["warnings"].append(
            "fTetWild runs without its fixed random seed (no C compiler to build the preload library, "
            "or LD_PRELOAD ignored): the tetrahedral mesh is not reproducible from run to run")
    try:
        nodes, tets, info = _search(req["vertices"], req["faces"], req["target_nodes"], req["source"],
                                    req["match_volume"], req.get("edge_length"))
        result.update(nodes=nodes, tets=tets, info=info)
    except meshing.MeshError as exc:
        result["error"] = (exc.message, exc.field)
    with open(result_path, "wb") as fh:
        pickle.dump(result, fh)


# --------------------------------------------------------------------------------------------------
# the size search (runs in the child)
# --------------------------------------------------------------------------------------------------


def _ftetwild(vertices: np.ndarray, faces: np.ndarray, h: float, eps_rel: float) -> tuple[np.ndarray, np.ndarray]:
    """One fTetWild run: (nodes float64, tets int64) with unused nodes dropped."""
    import pytetwild  # noqa: PLC0415 - heavy (imports pyvista); only in the child

    v, t = pytetwild.tetrahedralize(vertices, faces.astype(np.int32), edge_length_abs=float(h),
                                    epsilon=float(eps_rel), num_threads=1, num_opt_iter=_OPT_ITERATIONS,
                                    stop_energy=_STOP_ENERGY, quiet=True)
    t = np.asarray(t, dtype=np.int64).reshape(-1, 4)
    v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    if len(t) == 0:
        raise meshing.MeshError(f"fTetWild made no tetrahedra at edge length {h * 1e3:.3g} mm")
    used = np.unique(t)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[t]


def _surface_measures(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, float, float]:
    p = vertices[faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = 0.5 * float(np.linalg.norm(cross, axis=1).sum())
    volume = abs(float(np.einsum("ij,ij->i", p[:, 0], cross).sum()) / 6.0)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    return volume, area, diag


def _initial_edge(volume: float, area: float, target: int) -> float:
    """Edge length for which 1.6 V / h^3 + A / h^2 = target (fitted on fTetWild meshes of a sphere
    and a thin-walled cup at 150-500 nodes: interior nodes go with the volume, surface nodes with
    the area)."""
    lo, hi = 1e-6, 10.0
    for _ in range(100):
        h = math.sqrt(lo * hi)
        if 1.6 * volume / h**3 + area / h**2 > target:
            lo = h
        else:
            hi = h
    return math.sqrt(lo * hi)


def _next_edge(runs: list[dict], target: int, last: float, k: int) -> float:
    """The next edge length to try. fTetWild's node count is a noisy, not even monotone, function of
    the edge length (on the union of a convex decomposition: 464 nodes at 10 mm, 282 at 10.5, 343
    at 12.5), so: a Newton step on log n vs log h from the run nearest the target, with the slope b
    fitted (least squares) through the (up to) 4 runs nearest the target (b in [1.5, 3]; 2 from a
    single run), kept inside the bracket of the runs that gave too many and too few nodes when they
    are in order; a length within 1 % of one already tried is moved by 2 % (alternately up and
    down), so repeated runs sample the noise instead of repeating themselves."""
    ok = [r for r in runs if r["nodes"]]
    if not ok:
        return last * 0.93  # every run failed so far: nudge the size
    lt = math.log(target)
    ok.sort(key=lambda r: abs(math.log(r["nodes"]) - lt))
    near = ok[:4]
    b = 2.0
    if len(near) >= 2:
        x = np.log([r["h"] for r in near])
        y = np.log([r["nodes"] for r in near])
        if np.ptp(x) > 1e-6:
            b = float(min(max(-np.polyfit(x, y, 1)[0], 1.5), 3.0))
    h = near[0]["h"] * (near[0]["nodes"] / target) ** (1.0 / b)
    fine = [r["h"] for r in ok if r["nodes"] > target]
    coarse = [r["h"] for r in ok if r["nodes"] < target]
    if fine and coarse and max(fine) < min(coarse):
        h = min(max(h, max(fine) * 1.005), min(coarse) / 1.005)
    if any(abs(h / r["h"] - 1.0) < 0.01 for r in runs):
        h *= 1.02 if k % 2 == 0 else 0.98
    return h


def _search(vertices: np.ndarray, faces: np.ndarray, target: int | None, source: str, match_volume: bool = True,
            edge_length: float | None = None):
    t0 = time.perf_counter()
    volume, area, diag = _surface_measures(vertices, faces)
    if volume <= 0 or diag <= 0:
        raise meshing.MeshError("surface encloses no volume")
    fixed = target is None  # one run at the given edge length
    h = float(edge_length) if fixed else _initial_edge(volume, area, target)
    runs: list[dict] = []
    best = None  # (err, h, eps, nodes, tets)
    failure = None
    for k in range(1 if fixed else _MAX_RUNS):
        key = float(np.float32(h))  # fTetWild takes float: equal float32 values are the same run
        eps_rel = max(ENVELOPE_PER_EDGE * key / diag, _MIN_ENVELOPE_REL)
        t1 = time.perf_counter()
        try:
            nodes, tets = _ftetwild(vertices, faces, key, eps_rel)
            mesh = meshing.TetMesh.from_tets(nodes, tets, name=source, canonical=False)
            n = len(mesh.nodes)
        except Exception as exc:  # a degenerate tet at this size (MeshError), or fTetWild's own errors
            failure = (exc.message if isinstance(exc, meshing.MeshError)
                       else f"fTetWild failed: {type(exc).__name__}: {exc}")
            n = None
        runs.append({"h": key, "epsilon": eps_rel * diag, "nodes": n, "seconds": time.perf_counter() - t1,
                     **({"error": failure} if n is None else {})})
        if n is not None:
            err = 0.0 if fixed else abs(n - target) / target
            if best is None or err < best[0]:
                best = (err, key, eps_rel, np.array(mesh.nodes), np.array(mesh.tets))
            if err <= (SEARCH_TOLERANCE if k < _PATIENT_RUNS else _LATE_TOLERANCE):
                break
        h = _next_edge(runs, target, key, k)
    if best is None:
        raise meshing.MeshError(failure or "fTetWild made no mesh")
    err, h, eps_rel, nodes, tets = best
    if err > NODE_COUNT_TOLERANCE:
        counts = ", ".join(str(r["nodes"]) for r in runs if r["nodes"])
        raise meshing.MeshError(f"cannot reach {target} nodes within {NODE_COUNT_TOLERANCE:.0%} (fTetWild gave "
                                f"{counts} nodes at the sizes tried)", field="target_nodes")
    nodes, moved = _project_to_surface(nodes, tets, vertices, faces, 1.5 * eps_rel * diag)
    inscribed = volume_error = float(signed_volumes(nodes, tets).sum()) / volume - 1.0
    if match_volume:
        nodes, volume_error = _match_volume(nodes, tets, volume, eps_rel * diag)
    meshing.TetMesh.from_tets(nodes, tets, name=source, canonical=False)  # the moves kept it valid: check
    info = {"runs": runs, "edge_length": h, "epsilon": eps_rel * diag, "projected_nodes": moved,
            "inscribed_volume_error": inscribed, "volume_error": volume_error, "seconds": time.perf_counter() - t0}
    return nodes, tets, info


# --------------------------------------------------------------------------------------------------
# onto the input surface
# --------------------------------------------------------------------------------------------------


def _closest_points(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray):
    """Closest points on the triangles (and the index of the triangle) for each point: exact among
    the 64 triangles whose centroids are nearest (all of them for small surfaces)."""
    from scipy.spatial import cKDTree  # noqa: PLC0415
    from trimesh.triangles import closest_point  # noqa: PLC0415

    tri = vertices[faces]
    k = min(64, len(faces))
    _, cand = cKDTree(tri.mean(axis=1)).query(points, k=k)
    cand = np.asarray(cand).reshape(len(points), k)
    q = np.repeat(points, k, axis=0)
    c = closest_point(tri[cand.ravel()], q).reshape(len(points), k, 3)
    d = np.linalg.norm(c - points[:, None, :], axis=2)
    j = np.argmin(d, axis=1)
    rows = np.arange(len(points))
    return c[rows, j], cand[rows, j]


def _vertex_normals(nodes: np.ndarray, bfaces: np.ndarray) -> np.ndarray:
    """Area-weighted outward normals (unit) at every node (zero off the surface)."""
    p = nodes[bfaces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    normal = np.zeros((len(nodes), 3))
    for k in range(3):
        np.add.at(normal, bfaces[:, k], cross)
    norm = np.linalg.norm(normal, axis=1, keepdims=True)
    return np.divide(normal, norm, out=np.zeros_like(normal), where=norm > 0)


def _safe_move(nodes: np.ndarray, tets: np.ndarray, delta: np.ndarray,
               allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add ``delta`` to the ``allowed`` nodes as far as every tet stays valid: a tet that inverts or
    falls under max(_PROJECTION_MIN_DIHEDRAL, half its former smallest dihedral) sends its nodes back
    half-way, then a quarter, ..., and after 4 halvings home. Returns the nodes and each one's step."""
    before = np.degrees(dihedral_angles(nodes, tets)).min(axis=1)
    floor = np.minimum(np.maximum(_PROJECTION_MIN_DIHEDRAL, 0.5 * before), before)
    step = allowed.astype(np.float64)
    for attempt in range(5):
        trial = nodes + step[:, None] * delta
        bad = (signed_volumes(trial, tets) <= 0) | (np.degrees(dihedral_angles(trial, tets)).min(axis=1) < floor)
        if not bad.any():
            return trial, step
        culprits = np.unique(tets[bad])
        step[culprits] = 0.0 if attempt == 3 else 0.5 * step[culprits]
    return nodes + step[:, None] * delta, step  # only original tets can remain among the culprits


def _project_to_surface(nodes: np.ndarray, tets: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                        max_move: float) -> tuple[np.ndarray, int]:
    """Move the boundary nodes onto the input surface where that keeps every tet valid.

    A node moves to its closest point on the input if that point is within ``max_move`` and on a
    face whose normal agrees with the node's (not the far side of a thin wall). Returns the new
    nodes and how many moved all the way."""
    bfaces = meshing.boundary_faces(tets)
    surf = np.unique(bfaces)
    normal = _vertex_normals(nodes, bfaces)
    target, fid = _closest_points(nodes[surf], vertices, faces)
    t = vertices[faces[fid]]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    p = vertices[faces]
    outward = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])).sum() >= 0
    agree = np.einsum("ij,ij->i", normal[surf], fn) * (1.0 if outward else -1.0) > 0
    near = np.linalg.norm(target - nodes[surf], axis=1) <= max_move
    allowed = np.zeros(len(nodes), dtype=bool)
    allowed[surf[agree & near]] = True
    delta = np.zeros_like(nodes)
    delta[surf] = target - nodes[surf]
    new, step = _safe_move(nodes, tets, delta, allowed)
    return new, int(np.count_nonzero(step == 1.0))


def _match_volume(nodes: np.ndarray, tets: np.ndarray, volume: float, max_move: float) -> tuple[np.ndarray, float]:
    """Offset the surface nodes along their normals by one common distance d so that the mesh has
    the volume of the input solid (the inscribed surface of a coarse mesh of a curved solid is too
    small: -3 % for a 300-node sphere, -7 % for the double torus). |d| <= max_move; a few Newton
    steps (dV/dd = surface area). Returns the nodes and the relative volume error left."""
    bfaces = meshing.boundary_faces(tets)
    allowed = np.zeros(len(nodes), dtype=bool)
    allowed[np.unique(bfaces)] = True
    for _ in range(3):
        v = float(signed_volumes(nodes, tets).sum())
        if abs(v - volume) <= 1e-4 * volume:
            break
        p = nodes[bfaces]
        area = 0.5 * float(np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())
        d = float(np.clip((volume - v) / area, -max_move, max_move))
        nodes, _ = _safe_move(nodes, tets, d * _vertex_normals(nodes, bfaces), allowed)
    return nodes, float(signed_volumes(nodes, tets).sum()) / volume - 1.0
