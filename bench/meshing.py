"""Benchmark of meshing user surfaces (orchestrator/geometry): time and quality against the input face
count, the decimation target, and the choice of mesher.

    .venv/bin/python bench/meshing.py            # everything (about 4 minutes on 2 cores)
    .venv/bin/python bench/meshing.py --quick    # inputs up to 82k faces, no mesher comparison

1. Input face count, 1280 to 1.3M faces: the noisy 80 mm sphere of the test set
   (tests/data/make_test_surfaces.py ``subdivided_sphere``: 1280 faces, midpoint-subdivided, each new
   vertex jittered by 2 % of the edge), repaired (``repair_surface``), decimated to suit 300 nodes
   (``decimate``) and tetrahedralised (``tetrahedralize``, target 300). Times and quality, and their
   ratios against the 1280-face case run first in the same process.
2. The decimation target: the 327k-face sphere decimated to 1k-20k faces, then tetrahedralised:
   fTetWild's time grows with its input, the mesh does not improve (why ``faces_for_nodes`` is
   12 faces per node within 2000..20000).
3. The mesher: on every surface of tests/data/surfaces that repairs (target 300 nodes), gmsh as
   meshing.mesh_file ran it before fTetWild (classify at 40 deg, reparametrise, remesh), gmsh filling the
   volume of the discrete surface decimated to the node budget (no reparametrisation:
   ``createTopology``, a volume on the triangles as they are, Delaunay), and fTetWild
   (``tetrahedralize``); and determinism: fTetWild called twice in one process, and
   ``tetrahedralize`` twice.
Writes bench/results/meshing.md.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (str(ROOT), str(ROOT / "tests" / "data")):
    if p not in sys.path:
        sys.path.insert(0, p)

import make_test_surfaces  # noqa: E402
from orchestrator.geometry import meshing  # noqa: E402
from orchestrator.geometry.surfaces import decimate, faces_for_nodes, load_surface, repair_surface  # noqa: E402
from orchestrator.geometry.tetra import tetrahedralize  # noqa: E402

OUT = ROOT / "bench" / "results" / "meshing.md"
TARGET = 300


def quality(nodes, tets, volume):
    m = meshing.TetMesh.from_tets(nodes, tets, exact_volume=volume)
    q = m.quality()
    return m, q


def sweep(sizes):
    rows = []
    for n in sizes:
        t0 = time.perf_counter()
        dense = make_test_surfaces.subdivided_sphere(n)
        t_gen = time.perf_counter() - t0
        t0 = time.perf_counter()
        surf, _ = repair_surface(dense.vertices * 1e-3, dense.faces, units="m")
        t_rep = time.perf_counter() - t0
        t0 = time.perf_counter()
        small, note = decimate(surf, TARGET)
        t_dec = time.perf_counter() - t0
        t0 = time.perf_counter()
        nodes, tets = tetrahedralize(small.vertices, small.faces, target_nodes=TARGET, source=f"sphere-{n}")
        t_tet = time.perf_counter() - t0
        m, q = quality(nodes, tets, float(surf.volume))
        rows.append(dict(faces=len(dense.faces), gen=t_gen, repair=t_rep, decimate=t_dec, kept=len(small.faces),
                         tetra=t_tet, total=t_rep + t_dec + t_tet, nodes=q.n_nodes, tets=q.n_tets,
                         dmin=q.min_dihedral_deg, ar=q.max_aspect_ratio, vol=q.volume_error * 100,
                         hash=m.content_hash()[:12]))
        print(f"  {len(dense.faces):8d} faces: repair {t_rep:.2f} s, decimate {t_dec:.2f} s -> {len(small.faces)}, "
              f"tetrahedralize {t_tet:.2f} s, {q.n_nodes} nodes, dihedral >= {q.min_dihedral_deg:.1f}", flush=True)
    return rows


def decimation_targets(counts):
    dense = make_test_surfaces.subdivided_sphere(327_680)
    surf, _ = repair_surface(dense.vertices * 1e-3, dense.faces, units="m")
    rows = []
    for count in counts:
        t0 = time.perf_counter()
        small, note = decimate(surf, TARGET, max_faces=count)
        t_dec = time.perf_counter() - t0
        t0 = time.perf_counter()
        info: dict = {}
        nodes, tets = tetrahedralize(small.vertices, small.faces, target_nodes=TARGET, info=info)
        t_tet = time.perf_counter() - t0
        m, q = quality(nodes, tets, float(surf.volume))
        # how far the mesh's surface is from the dense input (both ways, sampled), in mm
        dev = _surface_deviation(m, dense)
        rows.append(dict(faces=len(small.faces), decimate=t_dec, tetra=t_tet, runs=len(info["runs"]),
                         per_run=np.mean([r["seconds"] for r in info["runs"]]), nodes=q.n_nodes,
                         dmin=q.min_dihedral_deg, ar=q.max_aspect_ratio, dev=dev))
        print(f"  decimated to {len(small.faces)}: tetrahedralize {t_tet:.2f} s, {q.n_nodes} nodes, deviation "
              f"{dev:.3f} mm", flush=True)
    return rows


def _surface_deviation(mesh, dense_mm) -> float:
    """RMS distance (mm) from 5000 vertices of the dense input to the mesh's surface (exact closest
    points among the 32 surface triangles with the nearest centroids)."""
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    tri = mesh.nodes[mesh.surface_faces]
    rng = np.random.default_rng(0)
    probe = np.asarray(dense_mm.vertices)[rng.choice(len(dense_mm.vertices), 5000, replace=False)] * 1e-3
    k = min(32, len(tri))
    _, cand = cKDTree(tri.mean(axis=1)).query(probe, k=k)
    c = closest_point(tri[cand.ravel()], np.repeat(probe, k, axis=0)).reshape(len(probe), k, 3)
    d = np.linalg.norm(c - probe[:, None, :], axis=2).min(axis=1)
    return float(np.sqrt(np.mean(d**2)) * 1e3)


# ---- mesher comparison ---------------------------------------------------------------------------


def gmsh_reparametrised(vertices, faces, target, where):
    """gmsh as meshing.mesh_file ran it before fTetWild: the surface (subdivided to >= 200 triangles),
    classified at 40 deg, reparametrised (createGeometry), remeshed at the size giving ``target``
    nodes (meshing's own size search, as for the primitives). Returns a TetMesh (centred)."""
    import math

    import trimesh

    surf = trimesh.Trimesh(vertices, faces, process=False)
    while len(surf.faces) < 200:
        surf = surf.subdivide()
    v, f = np.asarray(surf.vertices, dtype=np.float64), np.asarray(surf.faces, dtype=np.int64)
    volume = float(surf.volume)

    def build(gmsh):
        s = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, s, list(range(1, len(v) + 1)), v.ravel().tolist())
        gmsh.model.mesh.addElementsByType(s, 2, [], (f + 1).ravel().tolist())
        try:
            gmsh.model.mesh.classifySurfaces(math.radians(40.0), True, True, math.pi)
            gmsh.model.mesh.createGeometry()
        except Exception as exc:
            raise meshing._GeometryError(f"gmsh cannot reparametrise the surface: {exc}", source=where) from None
        loop = gmsh.model.geo.addSurfaceLoop([t for _, t in gmsh.model.getEntities(2)])
        gmsh.model.geo.addVolume([loop])
        gmsh.model.geo.synchronize()

    return meshing._resolve_size(build, volume, where, where, volume, target, None, target)


def gmsh_discrete(vertices, faces, where):
    """gmsh volume on the discrete surface as it is (no reparametrisation): createTopology, a volume
    bounded by the triangles, Delaunay, optimised; returns (nodes, tets)."""
    import gmsh

    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("discrete")
        s = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, s, list(range(1, len(vertices) + 1)), np.asarray(vertices).ravel().tolist())
        gmsh.model.mesh.addElementsByType(s, 2, [], (np.asarray(faces) + 1).ravel().tolist())
        gmsh.model.mesh.createTopology()
        loop = gmsh.model.geo.addSurfaceLoop([s])
        gmsh.model.geo.addVolume([loop])
        gmsh.model.geo.synchronize()
        for opt, val in (("Mesh.Algorithm3D", 1), ("Mesh.Optimize", 1), ("Mesh.RandomSeed", 1),
                         ("Mesh.MeshSizeFromCurvature", 0)):
            gmsh.option.setNumber(opt, val)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, enodes = gmsh.model.mesh.getElementsByType(4)
    finally:
        gmsh.finalize()
    tags = np.asarray(tags, dtype=np.int64)
    lookup = np.full(tags.max() + 1, -1, dtype=np.int64)
    lookup[tags] = np.arange(len(tags))
    return np.asarray(coords).reshape(-1, 3), lookup[np.asarray(enodes, dtype=np.int64)].reshape(-1, 4)


def compare(names):
    rows = []
    for name, union in names:
        path = ROOT / "tests" / "data" / "surfaces" / name
        surf, _ = load_surface(path, union=union)
        volume = float(surf.volume)
        row = {"name": name}
        t0 = time.perf_counter()  # gmsh as mesh_file ran it before fTetWild, on the repaired surface
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = gmsh_reparametrised(np.asarray(surf.vertices), np.asarray(surf.faces), TARGET, name)
            q = m.quality()
            row["reparam"] = (f"{q.n_nodes} n, {q.min_dihedral_deg:.1f} deg, "
                              f"{(q.volume / volume - 1) * 100:+.1f} %, {time.perf_counter() - t0:.1f} s")
        except meshing.MeshError as exc:
            row["reparam"] = "fails: " + _short(exc.message)
        # discrete: decimate the surface to about the node budget (gmsh adds few interior nodes)
        t0 = time.perf_counter()
        try:
            small, _ = decimate(surf, TARGET, max_faces=int(2 * TARGET / 1.15))
            nodes, tets = gmsh_discrete(small.vertices, small.faces, name)
            m, q = quality(nodes, tets, volume)
            row["discrete"] = (f"{q.n_nodes} n, {q.min_dihedral_deg:.1f} deg, {(q.volume / volume - 1) * 100:+.1f} %, "
                               f"{time.perf_counter() - t0:.1f} s")
        except Exception as exc:
            row["discrete"] = "fails: " + _short(getattr(exc, "message", None) or str(exc))
        t0 = time.perf_counter()
        small, _ = decimate(surf, TARGET)
        try:
            for match, key in ((True, "ftetwild"), (False, "inscribed")):
                nodes, tets = tetrahedralize(small.vertices, small.faces, target_nodes=TARGET, match_volume=match)
                m, q = quality(nodes, tets, volume)
                row[key] = (f"{q.n_nodes} n, {q.min_dihedral_deg:.1f} deg, {(q.volume / volume - 1) * 100:+.1f} %, "
                            f"{time.perf_counter() - t0:.1f} s")
                t0 = time.perf_counter()
        except meshing.MeshError as exc:
            row["ftetwild"] = "fails: " + _short(exc.message)
        rows.append(row)
        print(f"  {name}: {row}", flush=True)
    return rows


def _short(text: str) -> str:
    text = text.split(": ")[-1] if "gmsh" in text else text
    return text if len(text) < 70 else text[:67] + "..."


def determinism():
    import pytetwild

    surf, _ = load_surface(ROOT / "tests" / "data" / "surfaces" / "noisy_sphere.ply", target_nodes=TARGET)
    v, f = np.asarray(surf.vertices), np.asarray(surf.faces, dtype=np.int32)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    raw = []
    for _ in range(2):
        n, t = pytetwild.tetrahedralize(v, f, edge_length_abs=0.0138, epsilon=0.15 * 0.0138 / diag, num_threads=1)
        raw.append((len(n), hashlib.sha256(np.asarray(n).tobytes() + np.asarray(t).tobytes()).hexdigest()[:12]))
    ours = []
    for _ in range(2):
        n, t = tetrahedralize(v, f, target_nodes=TARGET)
        ours.append((len(n), hashlib.sha256(n.tobytes() + t.tobytes()).hexdigest()[:12]))
    return raw, ours


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    sizes = [1280, 5120, 20480, 81920] + ([] if args.quick else [327_680, 1_310_720])
    t_start = time.perf_counter()
    load = os.getloadavg()[0]
    print("1. input face count")
    rows = sweep(sizes)
    print("2. decimation target")
    dec = decimation_targets([1000, 2000, 3600, 8000, 20000] if not args.quick else [2000, 3600])
    comp, det = [], None
    if not args.quick:
        print("3. meshers")
        comp = compare([("noisy_sphere.ply", False), ("thin_cup.stl", False), ("star_prism.stl", False),
                        ("double_torus.stl", False), ("sphere_small_hole.stl", False), ("seams.obj", False),
                        ("lumpy_bunny.obj", False), ("decomposition.obj", True)])
        det = determinism()
    write(rows, dec, comp, det, load, time.perf_counter() - t_start)


def write(rows, dec, comp, det, load, elapsed) -> None:
    import gmsh
    import pytetwild
    import trimesh

    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    from importlib.metadata import version

    base = rows[0]
    L = ["# Meshing user surfaces (`bench/meshing.py`)", "",
         f"Machine: {cpu}, {os.cpu_count()} cores (shared; load average {load:.1f} at start), Python "
         f"{platform.python_version()}, pytetwild {version('pytetwild')} (fTetWild d7d99bb), gmsh {gmsh.__version__}, "
         f"trimesh {trimesh.__version__}, fast-simplification {version('fast-simplification')}, "
         f"manifold3d {version('manifold3d')}, pyvista {version('pyvista')}. Whole run {elapsed:.0f} s.", "",
         "## 1. Time and quality against the input face count", "",
         f"The noisy sphere (80 mm; `subdivided_sphere`: 1280 faces midpoint-subdivided, new vertices jittered by "
         f"2 % of the edge), target {TARGET} nodes: `repair_surface`, `decimate` (to `faces_for_nodes({TARGET})` = "
         f"{faces_for_nodes(TARGET)} faces), `tetrahedralize` (one child process: fTetWild size search, projection "
         "onto the input, volume matching). Ratios against the 1280-face case, run first in the same process. "
         "Volume against the repaired dense surface.", "",
         "| input faces | repair (s) | decimate (s) | faces meshed | tetrahedralize (s) | total (s) | total / 1k | "
         "nodes | tets | min dihedral (deg) | / 1k | max aspect | volume | hash |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['faces']} | {r['repair']:.2f} | {r['decimate']:.2f} | {r['kept']} | {r['tetra']:.2f} | "
                 f"{r['total']:.2f} | {r['total'] / base['total']:.2f} | {r['nodes']} | {r['tets']} | "
                 f"{r['dmin']:.1f} | {r['dmin'] / base['dmin']:.2f} | {r['ar']:.2f} | {r['vol']:+.2f} % | "
                 f"`{r['hash']}` |")
    L += ["", "## 2. What to decimate to", "",
          f"The 327,680-face sphere decimated to N faces, then `tetrahedralize` (target {TARGET}). Deviation: RMS "
          "distance from 5000 vertices of the dense input to the mesh's surface (mm; the noise of the input alone "
          "is ~0.25 mm).", "",
          "| faces meshed | decimate (s) | tetrahedralize (s) | fTetWild runs | s / run | nodes | min dihedral (deg) | "
          "max aspect | deviation (mm) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in dec:
        L.append(f"| {r['faces']} | {r['decimate']:.2f} | {r['tetra']:.2f} | {r['runs']} | {r['per_run']:.2f} | "
                 f"{r['nodes']} | {r['dmin']:.1f} | {r['ar']:.2f} | {r['dev']:.3f} |")
    if comp:
        L += ["", "## 3. Which mesher", "",
              f"Target {TARGET} nodes; each cell: nodes, min dihedral, volume against the repaired surface, time. "
              "`gmsh reparametrised`: gmsh as `meshing.mesh_file` ran it before fTetWild, on the repaired surface. "
              f"`gmsh discrete`: the surface decimated to {int(2 * TARGET / 1.15)} faces (its vertices are the "
              "surface nodes), gmsh's Delaunay volume on those triangles without reparametrising them. `fTetWild`: "
              "`tetrahedralize` (volume matched; `inscribed`: `match_volume=False`, surface nodes on the input).", "",
              "| surface | gmsh reparametrised | gmsh discrete | fTetWild (ours) | fTetWild inscribed |",
              "|---|---|---|---|---|"]
        for r in comp:
            L.append(f"| {r['name']} | {r['reparam']} | {r['discrete']} | {r.get('ftetwild', '-')} | "
                     f"{r.get('inscribed', '-')} |")
    if det:
        raw, ours = det
        L += ["", "## Determinism", "",
              f"pytetwild.tetrahedralize called twice in one process on the same input (num_threads=1): "
              f"{raw[0][0]} nodes `{raw[0][1]}`, then {raw[1][0]} nodes `{raw[1][1]}` "
              f"({'identical' if raw[0] == raw[1] else 'different'}). `tetrahedralize` twice: "
              f"{ours[0][0]} nodes `{ours[0][1]}`, {ours[1][0]} nodes `{ours[1][1]}` "
              f"({'identical' if ours[0] == ours[1] else 'DIFFERENT'}).", ""]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(L) + "\n")
    print("wrote", OUT)


if __name__ == "__main__":
    main()
