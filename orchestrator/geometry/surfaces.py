"""Closed triangle surfaces as users bring them (scans, CAD exports, textured models): read, repair
what can be repaired safely, refuse the rest with the defect and where it is, decimate dense scans.

``load_surface(path, scale=1e-3)`` returns ``Repaired(mesh, repairs)``: a watertight, consistently
and outwardly oriented ``trimesh.Trimesh`` in metres (the file's frame), and one line per repair
made (for a report). The repairs, in order, all in the file's units:

1. vertices closer than ``MERGE_TOLERANCE`` x the bounding-box diagonal are merged (texture seams,
   split normals, float32 round-off of the duplicates);
2. faces with a repeated vertex are removed; a face repeated with the same orientation is kept
   once; a face present with both orientations (an internal wall of zero thickness, e.g. two
   parts glued along a face) is removed with its twin;
3. edges in more than two faces are refused (``MeshError`` naming the edge's end points and its
   faces): they are parts touching along an edge or inner walls, and which faces belong together
   is not knowable safely;
4. face winding is made consistent with the neighbours (refused if the surface is not orientable);
5. holes whose boundary is at most ``MAX_HOLE_FRACTION`` of the object's size across (and at most
   ``MAX_HOLE_EDGES`` edges) are closed by a fan from their centroid; larger ones are refused with
   their size and position;
6. each closed shell is turned outward, except shells inside another (cavities), turned inward;
7. several bodies are refused with their count, or, with ``union=True``, replaced by their boolean
   union (``manifold3d`` through ``trimesh.boolean``), which must be one body.

Not checked: self-intersections and vertices where two sheets touch (fTetWild, in tetra.py, meshes
the solid such a surface encloses, by winding number); faces of zero area that have three distinct
vertices are kept (removing one would open a crack).

A ``MeshWarning`` says when the object is implausibly large or small after scaling (the units are
probably wrong: an 80 mm object read as metres is 80 m across). ``decimate(mesh, target_nodes)``
reduces dense scans (50k-1M faces) by quadric error to ``faces_for_nodes(target_nodes)`` faces before
tetrahedralisation: ``fast-simplification`` (the pyvista project's wrapper of
Fast-Quadric-Mesh-Simplification, the one trimesh calls), checked and retried, with VTK's quadric
decimation as the fallback (see ``decimate``).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import meshing

__all__ = ["DECIMATION_MAX_VOLUME_CHANGE", "MAX_HOLE_EDGES", "MAX_HOLE_FRACTION", "MERGE_TOLERANCE", "Repaired",
           "decimate", "faces_for_nodes", "load_surface", "repair_surface"]

#: Vertices closer than this fraction of the bounding-box diagonal are one vertex.
MERGE_TOLERANCE = 1e-6
#: Holes at most this fraction of the bounding-box diagonal across are closed...
MAX_HOLE_FRACTION = 0.10
#: ... if their boundary has at most this many edges.
MAX_HOLE_EDGES = 100
#: A decimated surface may differ in volume from the input by at most this fraction (a collapsed part
#: is far more; quadric decimation of scans changes the volume by -0.05..-0.4 %).
DECIMATION_MAX_VOLUME_CHANGE = 0.02
#: fast-simplification's aggressiveness (0-10), tried in turn (its default is 7).
_DECIMATION_AGGRESSION = (5, 7)
#: Object sizes (largest extent, m) outside this range trigger the units warning.
PLAUSIBLE_SIZE = (0.005, 1.0)

_UNIT_NAMES = {1.0: "m", 1e-2: "cm", 1e-3: "mm", 1e-6: "um", 0.0254: "in"}


class Repaired(NamedTuple):
    """A repaired surface (``trimesh.Trimesh``) and the repairs made, one sentence each."""

    mesh: object
    repairs: list


# --------------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------------


def load_surface(path, *, scale: float = 1e-3, union: bool = False, target_nodes: int | None = None) -> Repaired:
    """Read a triangle surface with trimesh, repair it (see the module docstring), scale it to metres.

    ``scale`` is metres per file unit (1e-3: the file is in mm). ``union=True`` meshes a file of
    several bodies as their union. With ``target_nodes`` the surface is also decimated to suit that
    node count (``decimate``). Messages and repairs give coordinates in the file's units. Raises
    ``MeshError`` naming the file for a missing, unreadable or unrepairable surface.
    """
    import trimesh  # noqa: PLC0415

    src = str(path)
    p = Path(path)
    try:
        s = float(scale)
    except (TypeError, ValueError):
        raise meshing.MeshError(f"scale must be a number (metres per file unit), got {scale!r}", source=src,
                                field="scale") from None
    if not (math.isfinite(s) and s > 0):
        raise meshing.MeshError(f"scale must be positive (metres per file unit), got {scale!r}", source=src,
                                field="scale")
    if not p.exists():
        raise meshing.MeshError("mesh file not found", source=src)
    if not p.is_file():
        raise meshing.MeshError("not a regular file", source=src)
    ext = p.suffix.lower().lstrip(".")
    if ext not in set(trimesh.available_formats()):
        raise meshing.MeshError(f"unsupported mesh format {p.suffix or '(no extension)'!r}; use STL, OBJ or PLY",
                                source=src)
    if ext == "stl":
        _check_stl(p, src)
    try:
        # trimesh's normals of degenerate faces divide by zero: such faces are dealt with below, quietly
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            loaded = trimesh.load(str(p), force="mesh", process=False)
    except ImportError:  # trimesh falls back on optional text decoders for files it cannot read
        raise meshing.MeshError(f"cannot parse as {ext.upper()}: not a valid {ext.upper()} file", source=src) from None
    except Exception as exc:  # trimesh raises many types on garbage input
        raise meshing.MeshError(f"cannot parse as {ext.upper()} ({type(exc).__name__}: {' '.join(str(exc).split())})",
                                source=src) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise meshing.MeshError(f"cannot parse as {ext.upper()}: no triangles found", source=src)
    units = _UNIT_NAMES.get(s, "file units")
    surf, repairs = repair_surface(loaded.vertices, loaded.faces, source=src, units=units, union=union,
                                   report_exact_merges=ext != "stl")
    surf.apply_scale(s)
    _warn_units(surf, s, src)
    if target_nodes is not None:
        surf, note = decimate(surf, target_nodes, source=src)
        if note:
            repairs.append(note)
    return Repaired(surf, repairs)


def _check_stl(p: Path, src: str) -> None:
    """Refuse a file that is neither a binary STL (80-byte header, uint32 count N, then 50 x N bytes;
    trailing bytes are tolerated) nor an ASCII one (``solid`` ... ``facet``), before trimesh guesses at it."""
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(84)
        rest = f.read(4096) if size > 84 else b""
    if len(head) == 84:
        n = int.from_bytes(head[80:84], "little")
        if n > 0 and size >= 84 + 50 * n:
            return
    text = head + rest
    if text.lstrip().lower().startswith(b"solid") and b"facet" in text.lower():
        return
    if len(head) < 84:
        raise meshing.MeshError(f"cannot parse as STL: not a valid STL file: {size} bytes is too short for a binary STL and it is not ASCII "
                        "STL ('solid ... facet ...')", source=src)
    n = int.from_bytes(head[80:84], "little")
    raise meshing.MeshError(f"cannot parse as STL: not a valid STL file: as binary STL its header declares {n} triangles "
                    f"({84 + 50 * n} bytes) but the file has {size} bytes, and it is not ASCII STL "
                    "('solid ... facet ...')", source=src)


def _warn_units(surf, scale: float, src: str) -> None:
    extent = float(np.ptp(surf.vertices, axis=0).max())
    lo, hi = PLAUSIBLE_SIZE
    if lo <= extent <= hi:
        return
    k = 0  # the power of 1000 that brings the object between 10 mm and 1 m
    while extent * 1000.0**k > hi and k > -4:
        k -= 1
    while extent * 1000.0**k < 0.01 and k < 4:
        k += 1
    hint = f"; scale={scale * 1000.0**k:g} would make it {extent * 1000.0**k * 1e3:.3g} mm" if k else ""
    warnings.warn(f"{src}: the object is {_length(extent)} across after scaling by {scale:g} m per file unit: "
                  f"are the file's units right?{hint}", meshing.MeshWarning, stacklevel=3)


def _length(x: float) -> str:
    if x >= 1.0:
        return f"{x:.3g} m"
    if x >= 1e-3:
        return f"{x * 1e3:.3g} mm"
    return f"{x * 1e6:.3g} um"


# --------------------------------------------------------------------------------------------------
# repair
# --------------------------------------------------------------------------------------------------


def repair_surface(vertices, faces, *, source: str = "surface", units: str = "file units", union: bool = False,
                   report_exact_merges: bool = True) -> Repaired:
    """Repair a triangle soup (in the file's units, named ``units`` in messages) into a closed,
    outward surface of one body. Returns ``Repaired(trimesh.Trimesh, repairs)``; raises ``MeshError``
    (with ``source``) naming what cannot be repaired safely and where. ``report_exact_merges=False``
    leaves out the note on vertices merged at identical positions (STL files store every
    triangle's corners separately: joining them is reading the file, not a repair)."""
    import trimesh  # noqa: PLC0415

    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    fmt = _Fmt(units)
    repairs: list[str] = []
    if len(f) == 0:
        raise meshing.MeshError("no triangles", source=source)
    bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
    used = np.zeros(len(v), dtype=bool)
    used[f] = True
    bad = bad[used[bad]]
    if len(bad):
        raise meshing.MeshError(f"{len(bad)} vertex(es) with NaN or infinite coordinates, e.g. vertex {bad[0]} "
                                f"(0-based)", source=source)
    origin = np.arange(len(f))  # each face's index in the file (0-based), kept through the repairs

    # 1. merge near-coincident vertices
    diag = float(np.linalg.norm(np.ptp(v[np.unique(f)], axis=0)))
    if diag <= 0:
        raise meshing.MeshError("all vertices coincide", source=source)
    tol = MERGE_TOLERANCE * diag
    v, f, exact, near, gap = _merge_vertices(v, f, tol)
    if exact and report_exact_merges:
        repairs.append(f"merged {exact} duplicated vertices (at the same position: texture seams or split normals)")
    if near:
        repairs.append(f"merged {near} near-coincident vertices (up to {fmt.len(gap)} apart, under "
                       f"{MERGE_TOLERANCE:g} of the object's size: float round-off at seams)")

    # 2. degenerate and duplicated faces
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    if not keep.all():
        repairs.append(f"removed {int((~keep).sum())} degenerate face(s) (a vertex repeated)")
        f, origin = f[keep], origin[keep]
    f, origin, same, opposite = _remove_duplicate_faces(f, origin)
    if same:
        repairs.append(f"removed {same} duplicated face(s)")
    if opposite:
        repairs.append(f"removed {opposite} pair(s) of coincident opposite faces (internal walls of zero thickness)")
    if len(f) == 0:
        raise meshing.MeshError("no faces left after removing degenerate and duplicated ones", source=source)

    # 3. non-manifold edges
    edges = np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    key, inverse, counts = _unique_rows(edges, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    nm = np.flatnonzero(counts > 2)
    if len(nm):
        e = key[nm[0]]
        fids = origin[np.flatnonzero(inverse == nm[0]) // 3]
        raise meshing.MeshError(
            f"{len(nm)} non-manifold edge(s) (in more than two faces), e.g. the edge from {fmt.pt(v[e[0]])} to "
            f"{fmt.pt(v[e[1]])}, in faces {', '.join(str(i) for i in sorted(fids))} (0-based): parts touching "
            "along an edge, or an inner wall; separate or merge the parts in the source", source=source)

    # 4. consistent winding
    f_before = f
    f, flipped, bad_face = _orient(f)
    changed = np.flatnonzero(np.any(f != f_before, axis=1))
    if len(changed):  # a flipped row (a, c, b) has its half-edges in the order of old 2, 1, 0
        inv3 = inverse.reshape(-1, 3).copy()
        inv3[changed] = inv3[changed][:, [2, 1, 0]]
        inverse = inv3.reshape(-1)
    if bad_face is not None:
        raise meshing.MeshError(f"the surface is not orientable (a Moebius-like band), e.g. around face "
                                f"{origin[bad_face]} at {fmt.pt(v[f[bad_face]].mean(axis=0))}", source=source)
    if flipped:
        repairs.append(f"made the winding of {flipped} face(s) consistent with their neighbours")

    # 5. holes
    n_before = len(f)
    f, origin, v, filled = _fill_holes(v, f, origin, diag, fmt, source, inverse, counts)
    for loop_edges, across, centre in filled:
        repairs.append(f"closed a hole of {loop_edges} edges, {fmt.len(across)} across, at {fmt.pt(centre)}")

    # 6. shells outward (cavities inward)
    f, inverted, labels, volume = _orient_shells(v, f, inverse if len(f) == n_before else None)
    if inverted:
        repairs.append(f"turned {inverted} inside-out shell(s) the right way (outward; a shell inside another "
                       "as a cavity)")

    surf = trimesh.Trimesh(v, f, process=False)
    surf.remove_unreferenced_vertices()

    # 7. bodies
    n_bodies = int(labels.max()) + 1 if len(labels) else 0
    if n_bodies > 1:
        if not union:
            raise meshing.MeshError(
                f"the surface has {n_bodies} separate bodies (closed parts, e.g. a convex decomposition); mesh their "
                "union as one object (union=True: `softgrasp synth --union`, a scenario's `object.union: true`), or "
                "give one body per file", source=source)
        surf, note = _union(surf, labels, n_bodies, fmt, source)
        repairs.append(note)
        volume = float(surf.volume)
    if not volume > 0:
        raise meshing.MeshError("the surface encloses no volume", source=source)
    return Repaired(surf, repairs)


def _unique_rows(rows: np.ndarray, **kw):
    """``np.unique(rows, axis=0, ...)`` for small non-negative integer rows, through one int64 key per
    row (np.unique on rows sorts structured values: 10x slower on a 200k-face scan)."""
    rows = np.asarray(rows, dtype=np.int64)
    base = int(rows.max()) + 1 if rows.size else 1
    if base ** rows.shape[1] >= 2**62:
        return np.unique(rows, axis=0, **kw)
    key = np.zeros(len(rows), dtype=np.int64)
    for k in range(rows.shape[1]):
        key = key * base + rows[:, k]
    out = np.unique(key, return_index=True, **kw)
    uniq, first, rest = out[0], out[1], out[2:]
    return (rows[first], *rest) if rest else rows[first]


class _Fmt:
    """Coordinates and lengths in the file's units."""

    def __init__(self, units: str):
        self.units = units

    def pt(self, p) -> str:
        return "(" + ", ".join(f"{x:.4g}" for x in np.asarray(p, dtype=float)) + f") {self.units}"

    def len(self, x: float) -> str:
        return f"{x:.3g} {self.units}"


def _merge_vertices(v: np.ndarray, f: np.ndarray, tol: float):
    """Merge vertices closer than ``tol`` (transitively) onto the lowest-numbered one of each group;
    drops unused vertices. Returns (vertices, faces, merged at the same position, merged at a
    distance, the largest such distance)."""
    from scipy.sparse import coo_matrix  # noqa: PLC0415
    from scipy.sparse.csgraph import connected_components  # noqa: PLC0415
    from scipy.spatial import cKDTree  # noqa: PLC0415

    used = np.unique(f)
    pts = v[used]
    n = len(pts)
    remap = np.full(len(v), -1, dtype=np.int64)
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        remap[used] = np.arange(n)
        return pts, remap[f], 0, 0, 0.0
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, label = connected_components(graph, directed=False)
    first = np.full(ncomp, n, dtype=np.int64)  # representative: the lowest index of each group
    np.minimum.at(first, label, np.arange(n))
    order = np.argsort(first, kind="stable")
    new_of_comp = np.empty(ncomp, dtype=np.int64)
    new_of_comp[order] = np.arange(ncomp)
    remap[used] = new_of_comp[label]
    dist = np.linalg.norm(pts - pts[first[label]], axis=1)
    moved = np.arange(n) != first[label]
    near = int(np.count_nonzero(moved & (dist > 0)))
    exact = int(np.count_nonzero(moved)) - near
    return pts[first[order]], remap[f], exact, near, float(dist.max())


def _remove_duplicate_faces(f: np.ndarray, origin: np.ndarray):
    """Faces with the same three vertices: same orientation kept once, opposite pairs cancelled."""
    key = np.sort(f, axis=1)
    _, inverse, counts = _unique_rows(key, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if np.all(counts == 1):
        return f, origin, 0, 0
    # orientation sign relative to the sorted triple: even permutation (+1) or odd (-1)
    k = np.argmin(f, axis=1)
    rot = np.take_along_axis(f, (k[:, None] + np.arange(3)[None, :]) % 3, axis=1)
    sign = np.where(rot[:, 1] < rot[:, 2], 1, -1)
    net = np.zeros(len(counts), dtype=np.int64)
    np.add.at(net, inverse, sign)
    keep = np.zeros(len(f), dtype=bool)
    seen = np.zeros(len(counts), dtype=bool)
    for i in range(len(f)):  # first face of each group with the majority orientation
        g = inverse[i]
        if not seen[g] and net[g] != 0 and np.sign(net[g]) == sign[i]:
            keep[i] = True
            seen[g] = True
    dup = counts > 1
    opposite = int(np.sum(np.minimum((counts[dup] + net[dup]) // 2, (counts[dup] - net[dup]) // 2)))
    same = int(len(f) - keep.sum() - 2 * opposite)
    return f[keep], origin[keep], same, opposite


def _orient(f: np.ndarray) -> tuple[np.ndarray, int, int | None]:
    """Flip faces so that every manifold edge is used once in each direction (breadth-first from the
    lowest face of each component). Returns (faces, number flipped, a face that cannot be oriented)."""
    directed = f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    _, counts = _unique_rows(directed, return_counts=True)
    if np.all(counts == 1):
        return f, 0, None  # already consistent (the usual case): no traversal
    from scipy.sparse import coo_matrix  # noqa: PLC0415
    from scipy.sparse.csgraph import breadth_first_order, connected_components  # noqa: PLC0415

    und = np.sort(directed, axis=1)
    _, inverse = _unique_rows(und, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    e_sorted = inverse[order]
    pair = np.flatnonzero(e_sorted[1:] == e_sorted[:-1])  # manifold edges: two half-edges
    h1, h2 = order[pair], order[pair + 1]
    f1, f2 = h1 // 3, h2 // 3
    same_dir = np.all(directed[h1] == directed[h2], axis=1)  # same direction: one face must flip
    n = len(f)
    graph = coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(n, n)).tocsr()
    graph = graph + graph.T
    ncomp, label = connected_components(graph, directed=False)
    # parity along BFS trees
    nbr = {}
    for a, b, s in zip(f1.tolist(), f2.tolist(), same_dir.tolist()):
        nbr[(a, b)] = s
        nbr[(b, a)] = s
    flip = np.zeros(n, dtype=bool)
    done = np.zeros(n, dtype=bool)
    for c in range(ncomp):
        seed = int(np.flatnonzero(label == c)[0])
        bfs, pred = breadth_first_order(graph, seed, directed=False, return_predecessors=True)
        for node in bfs[1:].tolist():
            p = int(pred[node])
            flip[node] = flip[p] ^ nbr[(p, node)]
        done[bfs] = True
    out = f.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    # check: every manifold edge now opposite
    bad = np.flatnonzero(same_dir ^ flip[f1] ^ flip[f2])
    if len(bad):
        return out, int(flip.sum()), int(f1[bad[0]])
    # report the smaller side of each component as "flipped"
    flipped = 0
    for c in range(ncomp):
        m = label == c
        k = int(flip[m].sum())
        if k > m.sum() - k:
            out[m] = out[m][:, [0, 2, 1]]
            k = int(m.sum()) - k
        flipped += k
    return out, flipped, None


def _fill_holes(v, f, origin, diag, fmt, source, inverse, counts):
    """Close small boundary loops with a fan from their centroid (a new vertex), oriented like the
    faces around them; refuse large ones. ``inverse``, ``counts``: each half-edge's undirected edge
    and the edges' face counts. Returns (faces, origins, vertices, [(edges, across, centre)])."""
    directed = f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    open_half = np.flatnonzero(counts[inverse] == 1)
    if len(open_half) == 0:
        return f, origin, v, []
    nxt: dict[int, list[int]] = {}
    face_of: dict[tuple[int, int], int] = {}
    for h in open_half.tolist():
        a, b = int(directed[h, 0]), int(directed[h, 1])
        nxt.setdefault(a, []).append(b)
        face_of[(a, b)] = h // 3
    pinched = [a for a, bs in nxt.items() if len(bs) > 1]
    if pinched:
        a = min(pinched)
        raise meshing.MeshError(f"surface is open: a hole whose boundary touches itself at {fmt.pt(v[a])} "
                                f"(next to face {origin[face_of[(a, nxt[a][0])]]}); close it in the source",
                                source=source)
    loops = []
    visited: set[int] = set()
    for start in sorted(nxt):
        if start in visited:
            continue
        loop = [start]
        visited.add(start)
        cur = nxt[start][0]
        while cur != start:
            if cur in visited or cur not in nxt:
                raise meshing.MeshError(f"surface is open with a tangled boundary near {fmt.pt(v[cur])}; close "
                                        "it in the source", source=source)
            loop.append(cur)
            visited.add(cur)
            cur = nxt[cur][0]
        loops.append(loop)
    new_v = [v]
    new_f = [f]
    new_o = [origin]
    filled = []
    n_v = len(v)
    for loop in loops:
        pts = v[loop]
        centre = pts.mean(axis=0)
        across = float(np.max(np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)))
        if len(loop) > MAX_HOLE_EDGES or across > MAX_HOLE_FRACTION * diag:
            nearby = origin[face_of[(loop[0], nxt[loop[0]][0])]]
            raise meshing.MeshError(
                f"surface is open: a hole of {len(loop)} edges, {fmt.len(across)} across, around {fmt.pt(centre)} "
                f"(next to face {nearby}), too large to close safely (holes up to {fmt.len(MAX_HOLE_FRACTION * diag)}"
                f" across, {MAX_HOLE_FRACTION:.0%} of the object's size, are closed); close it in the source",
                source=source)
        c = n_v
        n_v += 1
        new_v.append(centre[None, :])
        a = np.asarray(loop)
        b = np.roll(a, -1)
        # a boundary half-edge a->b belongs to an existing face; the fill face must use b->a
        new_f.append(np.stack([b, a, np.full(len(a), c)], axis=1))
        new_o.append(np.full(len(a), -1))
        filled.append((len(loop), across, centre))
    return np.concatenate(new_f), np.concatenate(new_o), np.concatenate(new_v), filled


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    p = v[f]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum()) / 6.0


def _winding_numbers(points: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Generalised winding numbers of a closed oriented surface about ``points`` (1 inside, 0 outside)."""
    out = np.empty(len(points))
    step = max(1, 200_000 // max(1, len(f)))
    for i in range(0, len(points), step):
        q = points[i:i + step, None, :]
        a, b, c = (v[f[:, k]][None, :, :] - q for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        num = np.einsum("pij,pij->pi", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pij,pij->pi", a, b) * lc + np.einsum("pij,pij->pi", b, c) * la
               + np.einsum("pij,pij->pi", c, a) * lb)
        out[i:i + step] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
    return out


def _orient_shells(v: np.ndarray, f: np.ndarray, inverse: np.ndarray | None = None):
    """Orient each closed shell outward, or inward if it lies inside an odd number of other shells
    (a cavity). ``inverse``: each half-edge's undirected edge, if known. Returns (faces, shells
    inverted, body label per face (a cavity takes its container's), enclosed volume)."""
    from scipy.sparse import coo_matrix  # noqa: PLC0415
    from scipy.sparse.csgraph import connected_components  # noqa: PLC0415

    n = len(f)
    if inverse is None:
        directed = f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
        _, inverse = _unique_rows(np.sort(directed, axis=1), return_inverse=True)
        inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    pair = np.flatnonzero(inverse[order][1:] == inverse[order][:-1])
    f1, f2 = order[pair] // 3, order[pair + 1] // 3
    graph = coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(n, n))
    nshell, shell = connected_components(graph, directed=False)
    # shells in order of their first face (deterministic)
    first = np.full(nshell, n, dtype=np.int64)
    np.minimum.at(first, shell, np.arange(n))
    rank = np.empty(nshell, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(nshell)
    shell = rank[shell]
    out = f.copy()
    inverted = 0
    members = [np.flatnonzero(shell == s) for s in range(nshell)]
    vol = np.array([_signed_volume(v, f[m]) for m in members])
    container = np.arange(nshell)
    depth = np.zeros(nshell, dtype=np.int64)
    if nshell > 1:
        lo = np.array([v[np.unique(f[m])].min(axis=0) for m in members])
        hi = np.array([v[np.unique(f[m])].max(axis=0) for m in members])
        for s in range(nshell):
            # s is inside t if all its vertices are (overlapping parts, as in a convex decomposition,
            # are not nested); t's bounding box must contain s's (a cheap pre-filter)
            boxed = np.flatnonzero(np.all((lo <= lo[s]) & (hi[s] <= hi), axis=1))
            probes = v[np.unique(f[members[s]])]
            inside = [int(t) for t in boxed if t != s
                      and np.all(np.abs(_winding_numbers(probes, v, f[members[t]])) > 0.5)]
            depth[s] = len(inside)
            if inside:  # the innermost container: the smallest enclosing shell
                container[s] = min(inside, key=lambda t: abs(vol[t]))
    for s in range(nshell):
        want_positive = depth[s] % 2 == 0
        if (vol[s] > 0) != want_positive:
            out[members[s]] = out[members[s]][:, [0, 2, 1]]
            inverted += 1
    # bodies: even-depth shells; a cavity (odd depth) belongs to its container's body
    body_of_shell = np.arange(nshell)
    for s in range(nshell):
        if depth[s] % 2 == 1:
            body_of_shell[s] = container[s]
    _, body = np.unique(body_of_shell, return_inverse=True)
    return out, inverted, body.reshape(-1)[shell], float(np.abs(vol).sum() - 2 * np.abs(vol[depth % 2 == 1]).sum())


def _union(surf, labels: np.ndarray, n_bodies: int, fmt: _Fmt, source: str):
    import trimesh  # noqa: PLC0415

    parts = []
    for b in range(n_bodies):
        part = trimesh.Trimesh(surf.vertices, surf.faces[labels == b], process=False)
        part.remove_unreferenced_vertices()
        parts.append(part)
    before = float(sum(p.volume for p in parts))
    try:
        united = trimesh.boolean.union(parts, engine="manifold")
    except Exception as exc:  # manifold3d missing, or a part it refuses
        raise meshing.MeshError(f"cannot unite the {n_bodies} bodies ({type(exc).__name__}: {exc})",
                                source=source) from None
    united = trimesh.Trimesh(np.asarray(united.vertices), np.asarray(united.faces), process=False)
    if len(united.faces) == 0:
        raise meshing.MeshError(f"the union of the {n_bodies} bodies is empty", source=source)
    pieces = int(united.body_count)
    if pieces != 1:
        raise meshing.MeshError(f"the union of the {n_bodies} bodies still has {pieces} separate parts (they do "
                                "not all touch or overlap); give one object per file", source=source)
    vol = float(united.volume)
    return united, (f"united {n_bodies} bodies into one (boolean union, manifold3d): volume "
                    f"{before:.4g} -> {vol:.4g} {fmt.units}^3 (overlaps counted once)")


# --------------------------------------------------------------------------------------------------
# decimation
# --------------------------------------------------------------------------------------------------


def faces_for_nodes(target_nodes: int) -> int:
    """Input face count that suits a tetrahedral mesh of ``target_nodes`` nodes: about 12 input faces
    per output node (the output surface has ~0.6 of the nodes and twice as many faces, so the input
    stays ~10x finer than the mesh), at least 2000 and at most 20000 (bench/results/meshing.md:
    fTetWild's time grows with the input, its meshes do not improve past that)."""
    return int(min(max(12 * int(target_nodes), 2000), 20000))


def decimate(surf, target_nodes: int, *, source: str = "surface", max_faces: int | None = None):
    """Quadric-error decimation of a dense surface to ``faces_for_nodes(target_nodes)`` faces (or
    ``max_faces``). Returns (surface, repair note or None); surfaces already small enough are
    returned as they are.

    fast-simplification (fast: 2.5 s for 1.3M faces) does not check the link condition: on scans it
    sometimes leaves fins (a face and its reverse, removed here by ``repair_surface``) or a
    non-manifold edge. Each result is checked (closed, consistently oriented, one body, volume within
    ``DECIMATION_MAX_VOLUME_CHANGE``); a bad one is redone at another aggressiveness and with 10 %
    and 25 % more faces, and if none is good VTK's quadric decimation (through pyvista, which
    pytetwild needs anyway; always closed in our measurements, but 9x slower) is used. If that fails
    too the surface is kept as it is, with a note: it is then meshed as it is, only slower."""
    import trimesh  # noqa: PLC0415

    limit = faces_for_nodes(target_nodes) if max_faces is None else int(max_faces)
    n0 = len(surf.faces)
    if n0 <= limit:
        return surf, None
    v0 = float(surf.volume)
    verts = np.asarray(surf.vertices, dtype=np.float64)
    centre = verts.mean(axis=0)
    # fast-simplification's collapse thresholds are absolute: work at a fixed size (unit diagonal)
    norm = 1.0 / float(np.linalg.norm(np.ptp(verts, axis=0)))
    pts, tri = (verts - centre) * norm, np.asarray(surf.faces, dtype=np.int64)
    attempts = [("fast-simplification", count, agg) for count in (limit, int(1.1 * limit), int(1.25 * limit))
                for agg in _DECIMATION_AGGRESSION if count < n0] + [("VTK", limit, None)]
    last = "it would have opened the surface"
    for tool, count, agg in attempts:
        p2, t2 = _simplify(tool, pts, tri, count, agg, source)
        fins = ""
        if not _closed_single_body(p2, t2):
            try:
                fixed, notes = repair_surface(p2, t2, source=source, report_exact_merges=False)
            except meshing.MeshError:
                continue
            p2, t2 = np.asarray(fixed.vertices), np.asarray(fixed.faces)
            if not _closed_single_body(p2, t2):
                continue
            fins = f" ({'; '.join(notes)})" if notes else ""
        out = trimesh.Trimesh(p2 / norm + centre, t2, process=False)
        out.remove_unreferenced_vertices()
        change = out.volume / v0 - 1.0
        if abs(change) > DECIMATION_MAX_VOLUME_CHANGE:
            last = f"it would change the volume by {change * 100:+.2f} %"
            continue
        return out, (f"decimated {n0} -> {len(out.faces)} faces (quadric error, {tool}): volume "
                     f"{change * 100:+.3f} %{fins}")
    return surf, f"kept all {n0} faces: decimation failed ({last})"


def _simplify(tool: str, pts: np.ndarray, tri: np.ndarray, count: int, agg, source: str):
    if tool == "VTK":
        try:
            import pyvista as pv  # noqa: PLC0415
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise meshing.MeshError(f"decimation needs pyvista ({exc})", source=source) from None
        poly = pv.PolyData(pts, np.c_[np.full(len(tri), 3), tri].ravel())
        out = poly.decimate(1.0 - count / len(tri), volume_preservation=True)
        return np.asarray(out.points, dtype=np.float64), np.asarray(out.faces, dtype=np.int64).reshape(-1, 4)[:, 1:]
    try:
        from fast_simplification import simplify  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise meshing.MeshError(f"decimation needs fast-simplification ({exc}); pip install fast-simplification",
                                source=source) from None
    p2, t2 = simplify(pts, tri, target_count=int(count), agg=agg)
    return np.asarray(p2, dtype=np.float64), np.asarray(t2, dtype=np.int64)


def _closed_single_body(v: np.ndarray, f: np.ndarray) -> bool:
    """Every edge in exactly two faces, once in each direction, and one connected body."""
    from scipy.sparse import coo_matrix  # noqa: PLC0415
    from scipy.sparse.csgraph import connected_components  # noqa: PLC0415

    if len(f) < 4:
        return False
    directed = f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    _, counts = _unique_rows(directed, return_counts=True)
    if np.any(counts != 1):
        return False
    _, counts = _unique_rows(np.sort(directed, axis=1), return_counts=True)
    if np.any(counts != 2):
        return False
    n = int(f.max()) + 1
    graph = coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 1]], np.r_[f[:, 1], f[:, 2]])), shape=(n, n))
    used = np.unique(f)
    ncomp, label = connected_components(graph, directed=False)
    return len(np.unique(label[used])) == 1
