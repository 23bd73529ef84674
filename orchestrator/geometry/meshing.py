"""Tetrahedral meshes of the objects to grasp (SI: metres).

The deformable object is a hyperelastic body on a tetrahedral mesh: lumped masses on the nodes,
an energy per tetrahedron. This module makes those meshes, of the paper's primitives
(sphere, cube, cylinder; also a box), with the gmsh mesher (PyPI wheel, imported only when meshing),
or of a closed user surface (STL, OBJ, PLY, ... read by trimesh, repaired by ``geometry.surfaces``,
filled with tetrahedra by fTetWild in ``geometry.tetra``: gmsh's reparametrisation fails on scans). The resolution is chosen by a target
node count (the mesh size is searched until the count is within a few % of the request) or by a mesh
edge length.

Conventions of every mesh this module returns:
- object frame: centre of mass (of the meshed solid, uniform density) at the origin, z up; a cylinder
  lies with its axis along x by default (on a table parallel to the xy plane);
- tets positively oriented (signed volume > 0); no tet with a dihedral angle under
  ``MIN_DIHEDRAL_DEG`` (refused with ``MeshError``);
- ``surface_faces`` is the boundary of the tets, outward (counter-clockwise seen from outside), closed;
- canonical numbering: surface nodes first (0..K-1), then interior nodes, each group sorted by
  coordinates; tets and faces rotated to start at their smallest index (orientation kept) and sorted.
  The same call therefore gives a bit-identical mesh, and ``content_hash`` identifies it (FMUs are
  cached by it).

A TetMesh is the rest (undeformed) configuration; its constructor refuses zero/negative-volume and
sliver tets. User surfaces are tetrahedralised in a child process with a timeout (``mesh_file``,
``tetra.tetrahedralize``: it also makes fTetWild deterministic); primitives are meshed in-process.

Size matters: each node is 3 second-order ODEs and each edge a spring in the generated Modelica
model, so ask for as few nodes as the task needs; ``MeshQuality.n_edges`` is the spring count.
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .quality import (
    MIN_DIHEDRAL_DEG,
    TET_EDGES,
    TET_FACES,
    MeshQuality,
    aspect_ratios,
    dihedral_angles,
    signed_volumes,
)

__all__ = [
    "MIN_DIHEDRAL_DEG",
    "PAPER_OBJECTS",
    "MeshError",
    "MeshWarning",
    "MeshQuality",
    "TetMesh",
    "boundary_faces",
    "exact_volume",
    "mesh_file",
    "mesh_primitive",
    "paper_object",
]

#: The paper's validation objects: shape, dimensions (m) and node count of its meshes.
PAPER_OBJECTS: dict[str, tuple[str, dict, int]] = {
    "sphere": ("sphere", {"diameter": 0.080}, 182),
    "cube": ("cube", {"edge": 0.080}, 162),
    "cylinder": ("cylinder", {"radius": 0.035, "length": 0.140, "axis": "x"}, 226),
}

#: Node count asked for when a file is meshed without target_nodes or edge_length.
DEFAULT_FILE_NODES = 200
#: A target node count must be met within this relative error, else MeshError.
NODE_COUNT_TOLERANCE = 0.15
#: The size search stops as soon as the count is within this relative error.
_SEARCH_TOLERANCE = 0.03
_SEARCH_MAX_RUNS = 16
#: Primitives bigger than this (m) are almost certainly given in mm by mistake.
_MAX_OBJECT_SIZE = 2.0
_MIN_OBJECT_SIZE = 1e-3
#: Seconds a surface file's tetrahedralisation (fTetWild's size search) may take before its process is stopped.
FILE_MESH_TIMEOUT = 300.0
#: Relative volume error beyond which a MeshWarning says the mesh is too coarse for the shape.
COARSE_VOLUME_ERROR = 0.10
#: Quantum of the content hash (m).
_HASH_QUANTUM = 1e-12

_GMSH_LOCK = threading.Lock()


class MeshError(InputError):
    """A mesh that cannot be made or used: bad file, open surface, degenerate tets, unreachable size."""


class _GeometryError(MeshError):
    """The geometry itself failed (not the mesh at one size): the size search does not retry."""


class MeshWarning(UserWarning):
    """A mesh that was made but approximates the solid poorly (volume off by more than 10 %)."""


# --------------------------------------------------------------------------------------------------
# The mesh
# --------------------------------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _rotate_min_first(faces: np.ndarray) -> np.ndarray:
    """Cyclic rotation of each triangle so its smallest index comes first (orientation kept)."""
    if len(faces) == 0:
        return faces.reshape(0, 3)
    k = np.argmin(faces, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(faces, idx, axis=1)


def _canonical_tets(tets: np.ndarray) -> np.ndarray:
    """Each tet as its sorted indices, with the last two swapped if sorting was an odd permutation."""
    order = np.argsort(tets, axis=1, kind="stable")
    s = np.take_along_axis(tets, order, axis=1)
    # parity of the permutation `order` = parity of its inversion count
    inv = np.zeros(len(tets), dtype=np.int64)
    for i in range(4):
        for j in range(i + 1, 4):
            inv += order[:, i] > order[:, j]
    odd = inv % 2 == 1
    s[odd] = s[odd][:, [0, 1, 3, 2]]
    return s


def _sort_rows(a: np.ndarray) -> np.ndarray:
    if len(a) == 0:
        return a
    return a[np.lexsort(a.T[::-1])]


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """(F, 3) faces that belong to exactly one tet, oriented outward if the tets are positively oriented."""
    tets = np.asarray(tets, dtype=np.int64)
    faces = tets[:, TET_FACES].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    return faces[counts[inverse] == 1]


def _orient(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    tets = np.array(tets, dtype=np.int64, copy=True)
    neg = signed_volumes(nodes, tets) < 0
    tets[neg] = tets[neg][:, [0, 1, 3, 2]]
    return tets


@dataclass(frozen=True, eq=False)
class TetMesh:
    """A positively oriented tetrahedral mesh in metres, validated on construction.

    Construct it from arrays that already satisfy the conventions (the constructor checks, and raises
    ``MeshError`` otherwise), or with ``TetMesh.from_tets`` which orients the tets and computes the
    surface. ``exact_volume`` is the volume of the solid the mesh approximates (for the quality report).
    Two meshes compare equal when their content hashes do.
    """

    nodes: np.ndarray  # (N, 3) float, metres
    tets: np.ndarray  # (M, 4) int, positively oriented
    surface_faces: np.ndarray  # (F, 3) int into nodes, outward
    name: str = ""
    exact_volume: float | None = None
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        where = self.name or "TetMesh"
        nodes = np.asarray(self.nodes, dtype=np.float64)
        tets = np.asarray(self.tets)
        faces = np.asarray(self.surface_faces)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) < 4:
            raise MeshError(f"nodes must be an (N >= 4, 3) array, got shape {nodes.shape}", source=where)
        if not np.all(np.isfinite(nodes)):
            raise MeshError("nodes contain NaN or infinite coordinates", source=where)
        for label, arr, width in (("tets", tets, 4), ("surface_faces", faces, 3)):
            if arr.ndim != 2 or arr.shape[1] != width or len(arr) == 0:
                raise MeshError(f"{label} must be an (n > 0, {width}) array, got shape {arr.shape}", source=where)
            if not np.issubdtype(arr.dtype, np.integer):
                raise MeshError(f"{label} must be integer indices, got dtype {arr.dtype}", source=where)
            if arr.min() < 0 or arr.max() >= len(nodes):
                raise MeshError(f"{label} index out of range 0..{len(nodes) - 1}", source=where)
        tets = tets.astype(np.int64)
        faces = faces.astype(np.int64)
        if np.any(np.diff(np.sort(tets, axis=1), axis=1) == 0):
            raise MeshError("a tet repeats a node", source=where)
        unused = np.setdiff1d(np.arange(len(nodes)), tets)
        if len(unused):
            raise MeshError(f"{len(unused)} node(s) belong to no tet (they would have no mass), e.g. node {unused[0]}",
                            source=where)
        vol = signed_volumes(nodes, tets)
        scale = float(np.ptp(nodes, axis=0).max()) or 1.0
        bad = np.flatnonzero(vol <= 1e-15 * scale**3)
        if len(bad):
            i = bad[np.argmin(vol[bad])]
            raise MeshError(f"{len(bad)} tet(s) with zero or negative volume (degenerate or not positively "
                            f"oriented), e.g. tet {i} {tets[i].tolist()} with volume {vol[i]:.3g} m^3; "
                            f"TetMesh.from_tets orients tets", source=where)
        dihedral = np.degrees(dihedral_angles(nodes, tets))
        min_dihedral = dihedral.min(axis=1)
        bad = np.flatnonzero(min_dihedral < MIN_DIHEDRAL_DEG)
        if len(bad):
            i = bad[np.argmin(min_dihedral[bad])]
            raise MeshError(f"{len(bad)} degenerate tet(s) with a dihedral angle under {MIN_DIHEDRAL_DEG} deg, "
                            f"e.g. tet {i} {tets[i].tolist()} with {min_dihedral[i]:.3g} deg", source=where)
        expected = _sort_rows(_rotate_min_first(boundary_faces(tets)))
        given = _sort_rows(_rotate_min_first(faces))
        if expected.shape != given.shape or not np.array_equal(expected, given):
            raise MeshError("surface_faces is not the outward boundary of the tets "
                            "(use TetMesh.from_tets to compute it)", source=where)
        _check_closed(faces, where)
        object.__setattr__(self, "nodes", _readonly(nodes))
        object.__setattr__(self, "tets", _readonly(tets))
        object.__setattr__(self, "surface_faces", _readonly(faces))
        self._cache["volumes"] = _readonly(vol)
        self._cache["dihedral"] = dihedral

    # ---- construction ---------------------------------------------------------------------------
    @classmethod
    def from_tets(cls, nodes, tets, *, name: str = "", exact_volume: float | None = None,
                  canonical: bool = True) -> "TetMesh":
        """Orient ``tets`` positively, drop unused nodes, compute the outward surface; with
        ``canonical`` renumber in the canonical order (surface nodes first)."""
        nodes = np.asarray(nodes, dtype=np.float64)
        tets = np.asarray(tets, dtype=np.int64)
        if tets.ndim != 2 or tets.shape[1] != 4 or len(tets) == 0:
            raise MeshError(f"tets must be an (M > 0, 4) array, got shape {tets.shape}", source=name or "TetMesh")
        if nodes.ndim != 2 or nodes.shape[1] != 3:
            raise MeshError(f"nodes must be an (N, 3) array, got shape {nodes.shape}", source=name or "TetMesh")
        if tets.min() < 0 or tets.max() >= len(nodes):
            raise MeshError(f"tets index out of range 0..{len(nodes) - 1}", source=name or "TetMesh")
        used = np.unique(tets)
        remap = np.full(len(nodes), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        nodes, tets = nodes[used], remap[tets]
        tets = _orient(nodes, tets)
        faces = boundary_faces(tets)
        if canonical:
            on_surface = np.zeros(len(nodes), dtype=bool)
            on_surface[faces] = True
            # surface first, then by x, y, z
            order = np.lexsort((nodes[:, 2], nodes[:, 1], nodes[:, 0], ~on_surface))
            new = np.empty_like(order)
            new[order] = np.arange(len(order))
            nodes, tets, faces = nodes[order], new[tets], new[faces]
            tets = _sort_rows(_canonical_tets(tets))
            faces = _sort_rows(_rotate_min_first(faces))
        return cls(nodes, tets, faces, name=name, exact_volume=exact_volume)

    def translated(self, offset) -> "TetMesh":
        """The same mesh moved by ``offset`` (m)."""
        offset = np.asarray(offset, dtype=np.float64).reshape(3)
        return TetMesh(self.nodes + offset, self.tets, self.surface_faces, name=self.name,
                       exact_volume=self.exact_volume)

    def rotated(self, rotation) -> "TetMesh":
        """The same mesh turned by the proper rotation ``rotation`` (3, 3) about the origin (its
        centre of mass, in the object frame); node numbering and tets unchanged."""
        R = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        if not (np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0):
            raise MeshError("not a proper rotation matrix", source=self.name or "TetMesh")
        from .resting import rotate

        return TetMesh(rotate(R, self.nodes), self.tets, self.surface_faces, name=self.name,
                       exact_volume=self.exact_volume)

    # ---- geometry -------------------------------------------------------------------------------
    def volumes(self) -> np.ndarray:
        """(M,) tet volumes, m^3 (all positive)."""
        return self._cache["volumes"]

    def volume(self) -> float:
        """Total volume of the mesh, m^3."""
        return float(self.volumes().sum())

    def edges(self) -> np.ndarray:
        """(E, 2) unique node pairs (i < j), sorted: the springs."""
        if "edges" not in self._cache:
            e = np.sort(self.tets[:, TET_EDGES].reshape(-1, 2), axis=1)
            self._cache["edges"] = _readonly(np.unique(e, axis=0))
        return self._cache["edges"]

    def edge_lengths(self) -> np.ndarray:
        """(E,) rest lengths of the springs, m (same order as ``edges()``)."""
        e = self.edges()
        return np.linalg.norm(self.nodes[e[:, 1]] - self.nodes[e[:, 0]], axis=1)

    def surface_nodes(self) -> np.ndarray:
        """Sorted indices of the nodes on the surface (0..K-1 for the canonical numbering)."""
        if "surface_nodes" not in self._cache:
            self._cache["surface_nodes"] = _readonly(np.unique(self.surface_faces))
        return self._cache["surface_nodes"]

    def surface_points(self) -> np.ndarray:
        """(K, 3) positions of the surface nodes, m (order of ``surface_nodes()``)."""
        return self.nodes[self.surface_nodes()]

    def _face_cross(self) -> np.ndarray:
        p = self.nodes[self.surface_faces]
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # 2 * area * outward unit normal

    def surface_face_areas(self) -> np.ndarray:
        """(F,) areas of the surface faces, m^2."""
        return 0.5 * np.linalg.norm(self._face_cross(), axis=1)

    def surface_face_normals(self) -> np.ndarray:
        """(F, 3) outward unit normals of the surface faces."""
        c = self._face_cross()
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    def surface_area(self) -> float:
        return float(self.surface_face_areas().sum())

    def _scatter_to_surface(self, per_face: np.ndarray) -> np.ndarray:
        """Sum a per-face quantity onto each face's 3 nodes; rows in ``surface_nodes()`` order."""
        sn = self.surface_nodes()
        local = np.searchsorted(sn, self.surface_faces)
        out = np.zeros((len(sn),) + per_face.shape[1:])
        for k in range(3):
            np.add.at(out, local[:, k], per_face)
        return out

    def surface_normals(self) -> np.ndarray:
        """(K, 3) outward unit normals at the surface nodes: area-weighted mean of the adjacent faces'."""
        n = self._scatter_to_surface(self._face_cross())
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def surface_distance(self, points) -> np.ndarray:
        """(K,) Euclidean distance (m) from each of ``points`` (K, 3) m to the surface: the nearest of
        every surface triangle (:func:`point_triangle_distances`, exact)."""
        tri = self.nodes[self.surface_faces]
        return np.array([point_triangle_distances(p, tri).min() for p in np.atleast_2d(np.asarray(points, float))])

    def surface_node_areas(self) -> np.ndarray:
        """(K,) area associated with each surface node, m^2: a third of each adjacent face's area
        (barycentric lumping; they sum to the surface area). Order of ``surface_nodes()``."""
        return self._scatter_to_surface(self.surface_face_areas() / 3.0)

    def node_masses(self, density, *, total_mass: float | None = None) -> np.ndarray:
        """(N,) lumped masses, kg: each tet's mass (density x volume) split equally on its 4 nodes.
        ``density`` in kg/m^3, a scalar or one value per tet. With ``total_mass`` (kg) the masses are
        scaled to sum to it (e.g. density x exact volume: a curved solid's mesh is a few % short)."""
        rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (len(self.tets),))
        if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
            raise InputError(f"density must be positive and finite (kg/m^3), got {density!r}", field="density")
        m = np.zeros(len(self.nodes))
        share = rho * self.volumes() / 4.0
        for k in range(4):
            np.add.at(m, self.tets[:, k], share)
        if total_mass is not None:
            if not (math.isfinite(total_mass) and total_mass > 0):
                raise InputError(f"total_mass must be positive (kg), got {total_mass!r}", field="total_mass")
            m *= total_mass / m.sum()
        return m

    def center_of_mass(self, density=1.0) -> np.ndarray:
        """(3,) centre of mass from the tet volumes and centroids (exact for piecewise-constant density)."""
        rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (len(self.tets),))
        w = rho * self.volumes()
        centroids = self.nodes[self.tets].mean(axis=1)
        return (w[:, None] * centroids).sum(axis=0) / w.sum()

    def bounds(self) -> np.ndarray:
        """(2, 3) min and max corner of the bounding box, m."""
        return np.stack([self.nodes.min(axis=0), self.nodes.max(axis=0)])

    def quality(self) -> MeshQuality:
        if "quality" not in self._cache:
            dihedral = self._cache["dihedral"]
            rho = aspect_ratios(self.nodes, self.tets)
            lengths = self.edge_lengths()
            self._cache["quality"] = MeshQuality(
                n_nodes=len(self.nodes),
                n_tets=len(self.tets),
                n_edges=len(self.edges()),
                n_surface_nodes=len(self.surface_nodes()),
                n_surface_faces=len(self.surface_faces),
                min_dihedral_deg=float(dihedral.min()),
                max_dihedral_deg=float(dihedral.max()),
                max_aspect_ratio=float(rho.max()),
                mean_aspect_ratio=float(rho.mean()),
                min_edge=float(lengths.min()),
                mean_edge=float(lengths.mean()),
                max_edge=float(lengths.max()),
                min_tet_volume=float(self.volumes().min()),
                volume=self.volume(),
                surface_area=self.surface_area(),
                exact_volume=None if self.exact_volume is None else float(self.exact_volume),
            )
        return self._cache["quality"]

    # ---- identity -------------------------------------------------------------------------------
    def content_hash(self) -> str:
        """sha256 (hex) of the node coordinates (rounded to 1e-12 m), tets and faces; not of the name."""
        if "hash" not in self._cache:
            h = hashlib.sha256(b"softgrasp.TetMesh.v1\0")
            q = np.round(self.nodes / _HASH_QUANTUM).astype("<i8")
            for arr in (q, self.tets.astype("<i8"), self.surface_faces.astype("<i8")):
                h.update(np.asarray(arr.shape, dtype="<i8").tobytes())
                h.update(np.ascontiguousarray(arr).tobytes())
            self._cache["hash"] = h.hexdigest()
        return self._cache["hash"]

    def __reduce__(self):  # pickle through the constructor: arrays read-only again, mesh re-validated
        return (TetMesh, (self.nodes, self.tets, self.surface_faces, self.name, self.exact_volume))

    def __eq__(self, other) -> bool:
        if not isinstance(other, TetMesh):
            return NotImplemented
        return self.content_hash() == other.content_hash()

    def __hash__(self) -> int:
        return hash(self.content_hash())

    def __repr__(self) -> str:
        return (f"TetMesh(name={self.name!r}, nodes={len(self.nodes)}, tets={len(self.tets)}, "
                f"surface_faces={len(self.surface_faces)}, hash={self.content_hash()[:12]})")

    # ---- files ----------------------------------------------------------------------------------
    def save_npz(self, path) -> None:
        """Write the mesh to a ``.npz`` file (read back with ``TetMesh.load_npz``)."""
        np.savez(path, nodes=self.nodes, tets=self.tets, surface_faces=self.surface_faces,
                 name=np.array(self.name),
                 exact_volume=np.array(np.nan if self.exact_volume is None else self.exact_volume))

    @classmethod
    def load_npz(cls, path) -> "TetMesh":
        try:
            with np.load(path, allow_pickle=False) as d:
                ev = float(d["exact_volume"])
                return cls(d["nodes"], d["tets"], d["surface_faces"], name=str(d["name"]),
                           exact_volume=None if math.isnan(ev) else ev)
        except (OSError, KeyError, ValueError) as exc:
            raise MeshError(f"cannot read a TetMesh ({exc})", source=str(path)) from None

    def surface_trimesh(self):
        """The surface as a ``trimesh.Trimesh`` (for plotting, ray casts, export)."""
        import trimesh

        return trimesh.Trimesh(self.nodes.copy(), self.surface_faces.copy(), process=False)


def point_triangle_distances(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(T,) distances (m) from the point ``p`` (3,) to the triangles ``tri`` (T, 3, 3): the closest
    point by the Voronoi regions of vertices, edges and face (Ericson, Real-Time Collision Detection,
    5.1.5), vectorised over the triangles."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c

    def dot(u, v):
        return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]

    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        q = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]           # inside the face
        t_ab, t_ac = d1 / (d1 - d3), d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    regions = [  # (mask, closest point), the first that holds wins (Ericson's order)
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * t_bc[:, None]),
    ]
    for mask, point in reversed(regions):   # applied in reverse, so the first region that holds wins
        q = np.where(mask[:, None], point, q)
    r = p - q
    return np.sqrt(dot(r, r))


def _check_closed(faces: np.ndarray, where: str) -> None:
    """Each surface edge in exactly two faces, once in each direction (closed, consistently oriented)."""
    directed = faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    if np.any(counts != 2):
        raise MeshError(f"surface not closed: {int(np.sum(counts != 2))} edge(s) not shared by exactly two faces",
                        source=where)
    _, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):
        raise MeshError("surface faces not consistently oriented", source=where)


# --------------------------------------------------------------------------------------------------
# gmsh driver
# --------------------------------------------------------------------------------------------------


def _import_gmsh():
    try:
        import gmsh  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MeshError(f"the gmsh mesher is not installed ({exc}); pip install gmsh") from None
    return gmsh


def _gmsh_tets(build, h: float, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Run gmsh in a fresh session: ``build(gmsh)`` makes the geometry, then a 3D mesh of uniform size
    ``h`` (m). Returns (nodes, tets) with tets indexing nodes (unused nodes not removed)."""
    gmsh = _import_gmsh()
    with _GMSH_LOCK:
        owner = not gmsh.isInitialized()
        if owner:
            gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.Verbosity", 0)
            gmsh.option.setNumber("General.NumThreads", 1)
            gmsh.model.add(f"softgrasp-{os.getpid()}-{threading.get_ident()}")
            try:
                build(gmsh)
            except MeshError:
                raise
            except Exception as exc:
                raise _GeometryError(f"gmsh cannot build the geometry: {exc}", source=where) from None
            for opt, val in (
                ("Mesh.MeshSizeMin", h), ("Mesh.MeshSizeMax", h),
                ("Mesh.MeshSizeFromCurvature", 0), ("Mesh.MeshSizeExtendFromBoundary", 0),
                ("Mesh.MeshSizeFromPoints", 0), ("Mesh.MeshSizeFactor", 1.0),
                ("Mesh.Algorithm", 6), ("Mesh.Algorithm3D", 1),
                ("Mesh.Optimize", 1), ("Mesh.OptimizeNetgen", 1),
                ("Mesh.RandomSeed", 1), ("Mesh.ElementOrder", 1),
            ):
                gmsh.option.setNumber(opt, val)
            try:
                gmsh.model.mesh.generate(3)
            except Exception as exc:  # gmsh raises a bare Exception with its log message
                raise MeshError(f"gmsh failed to mesh at size {h * 1e3:.3g} mm: {exc}", source=where) from None
            tags, coords, _ = gmsh.model.mesh.getNodes()
            etags, enodes = gmsh.model.mesh.getElementsByType(4)
        finally:
            if owner:
                gmsh.finalize()
            else:
                gmsh.model.remove()
    if len(etags) == 0:
        raise MeshError(f"gmsh made no tetrahedra at size {h * 1e3:.3g} mm", source=where)
    tags = np.asarray(tags, dtype=np.int64)
    lookup = np.full(tags.max() + 1, -1, dtype=np.int64)
    lookup[tags] = np.arange(len(tags))
    tets = lookup[np.asarray(enodes, dtype=np.int64)].reshape(-1, 4)
    return np.asarray(coords, dtype=np.float64).reshape(-1, 3), tets


def _mesh_at_size(build, h, where, name, exact):
    nodes, tets = _gmsh_tets(build, h, where)
    mesh = TetMesh.from_tets(nodes, tets, name=name, exact_volume=exact, canonical=False)
    # object frame: centre of mass at the origin
    nodes = mesh.nodes - mesh.center_of_mass()
    return TetMesh.from_tets(nodes, mesh.tets, name=name, exact_volume=exact)


def _check_size_request(volume, where, target_nodes, edge_length, default_nodes) -> tuple[int | None, float | None]:
    """Validate a resolution request: (target node count, None) or (None, edge length in m)."""
    if target_nodes is not None and edge_length is not None:
        raise MeshError("give target_nodes or edge_length, not both", source=where)
    if edge_length is not None:
        try:
            h = float(edge_length)
        except (TypeError, ValueError):
            raise MeshError(f"edge_length must be a number of metres, got {edge_length!r}", source=where,
                            field="edge_length") from None
        if not (math.isfinite(h) and h > 0):
            raise MeshError(f"edge_length must be positive (m), got {edge_length!r}", source=where, field="edge_length")
        if volume is not None:
            size = volume ** (1 / 3)
            if h > size:
                raise MeshError(f"edge_length {h:.4g} m is larger than the object (~{size:.3g} m)", source=where,
                                field="edge_length")
            if (size / h) ** 3 > 2e5:
                raise MeshError(f"edge_length {h:.4g} m would make about {int((size / h) ** 3)} nodes; "
                                "that is far too many for a Modelica model", source=where, field="edge_length")
        return None, h
    target = default_nodes if target_nodes is None else target_nodes
    if isinstance(target, bool) or not isinstance(target, (int, np.integer)) or target < 8:
        raise MeshError(f"target_nodes must be an integer >= 8, got {target!r}", source=where, field="target_nodes")
    if target > 20000:
        raise MeshError(f"target_nodes {target} is far too many for a Modelica model", source=where,
                        field="target_nodes")
    return int(target), None


def _resolve_size(build, volume, where, name, exact, target_nodes, edge_length, default_nodes) -> TetMesh:
    target, h = _check_size_request(volume, where, target_nodes, edge_length, default_nodes)
    if h is not None:
        mesh = _mesh_at_size(build, h, where, name, exact)
        _warn_if_coarse(mesh)
        return mesh
    h = (2.0 * volume / target) ** (1 / 3)
    too_fine = too_coarse = None  # largest h with too many nodes, smallest h with too few
    best: tuple[float, TetMesh] | None = None
    tried: dict[float, TetMesh] = {}
    failure: MeshError | None = None
    for _ in range(_SEARCH_MAX_RUNS):
        key = float(np.float64(h))
        mesh = tried.get(key)
        if mesh is None:
            try:
                mesh = _mesh_at_size(build, key, where, name, exact)
            except _GeometryError:
                raise  # not a matter of size
            except MeshError as exc:  # gmsh failed or made a degenerate tet at this size: nudge it
                failure = exc
                h = key * (0.8 if best is None else 0.97)
                continue
            tried[key] = mesh
        n = len(mesh.nodes)
        err = abs(n - target) / target
        if best is None or err < best[0]:
            best = (err, mesh)
        if err <= _SEARCH_TOLERANCE:
            break
        if n > target:
            too_fine = key if too_fine is None else max(too_fine, key)
        else:
            too_coarse = key if too_coarse is None else min(too_coarse, key)
        if too_fine is not None and too_coarse is not None:
            if too_coarse / too_fine < 1.002:
                break
            h = math.sqrt(too_fine * too_coarse)
        else:
            h = key * (n / target) ** 0.4
    if best is None and failure is not None:
        raise failure
    if best is None or best[0] > NODE_COUNT_TOLERANCE:
        got = "no mesh" if best is None else f"{len(best[1].nodes)} nodes at best"
        raise MeshError(f"cannot reach {target} nodes within {NODE_COUNT_TOLERANCE:.0%} ({got})", source=where,
                        field="target_nodes")
    _warn_if_coarse(best[1])
    return best[1]


def _warn_if_coarse(mesh: TetMesh) -> None:
    err = mesh.quality().volume_error
    if err is not None and abs(err) > COARSE_VOLUME_ERROR:
        warnings.warn(f"{mesh.name}: the {len(mesh.nodes)}-node mesh has {err:+.1%} volume vs the exact solid; "
                      "it is too coarse for this shape (ask for more nodes)", MeshWarning, stacklevel=4)


# --------------------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------------------

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def _dim(dims: dict, names: tuple[str, ...], where: str, factor: float = 1.0) -> float | None:
    for n in names:
        if n in dims:
            v = dims[n]
            try:
                x = float(v)
            except (TypeError, ValueError):
                raise MeshError(f"must be a number of metres, got {v!r}", source=where, field=n) from None
            if not (math.isfinite(x) and x > 0):
                raise MeshError(f"must be positive (m), got {v!r}", source=where, field=n)
            if x * factor > _MAX_OBJECT_SIZE:
                raise MeshError(f"{x:g} m is larger than {_MAX_OBJECT_SIZE:g} m: dimensions are in metres "
                                f"(80 mm is 0.08)", source=where, field=n)
            if x * factor < _MIN_OBJECT_SIZE:
                raise MeshError(f"{x:g} m is smaller than 1 mm: dimensions are in metres", source=where, field=n)
            return x * factor
    return None


def _parse_primitive(shape: str, dims_m: dict, axis: str | None):
    """-> (canonical shape, dims dict with canonical keys, exact volume, label)."""
    where = f"mesh_primitive({shape!r})"
    if not isinstance(dims_m, dict):
        raise MeshError(f"dims_m must be a dict, got {type(dims_m).__name__}", source=where)
    s = str(shape).lower()
    allowed = {
        "sphere": {"diameter", "radius"},
        "cube": {"edge", "size", "side"},
        "box": {"x", "y", "z"},
        "cylinder": {"radius", "diameter", "length", "axis"},
    }
    if s not in allowed:
        raise MeshError(f"unknown shape {shape!r}; choose from {', '.join(allowed)}", source=where, field="shape")
    unknown = set(dims_m) - allowed[s]
    if unknown:
        raise MeshError(f"unknown dimension(s) {sorted(unknown)} for a {s}; expected {sorted(allowed[s])}",
                        source=where)
    if s == "sphere":
        r = _dim(dims_m, ("radius",), where) or _dim(dims_m, ("diameter",), where, 0.5)
        if r is None:
            raise MeshError("a sphere needs 'diameter' or 'radius' (m)", source=where)
        return s, {"radius": r}, 4.0 / 3.0 * math.pi * r**3, f"sphere-d{2 * r * 1e3:g}mm"
    if s == "cube":
        a = _dim(dims_m, ("edge", "size", "side"), where)
        if a is None:
            raise MeshError("a cube needs 'edge' (m)", source=where)
        return s, {"x": a, "y": a, "z": a}, a**3, f"cube-{a * 1e3:g}mm"
    if s == "box":
        lx, ly, lz = (_dim(dims_m, (k,), where) for k in ("x", "y", "z"))
        if None in (lx, ly, lz):
            raise MeshError("a box needs 'x', 'y' and 'z' (m)", source=where)
        return s, {"x": lx, "y": ly, "z": lz}, lx * ly * lz, f"box-{lx * 1e3:g}x{ly * 1e3:g}x{lz * 1e3:g}mm"
    # cylinder
    r = _dim(dims_m, ("radius",), where) or _dim(dims_m, ("diameter",), where, 0.5)
    length = _dim(dims_m, ("length",), where)
    if r is None or length is None:
        raise MeshError("a cylinder needs 'radius' (or 'diameter') and 'length' (m)", source=where)
    ax = axis if axis is not None else dims_m.get("axis", "x")
    if "axis" in dims_m and axis is not None and dims_m["axis"] != axis:
        raise MeshError(f"axis given twice ({dims_m['axis']!r} and {axis!r})", source=where, field="axis")
    if ax not in _AXES:
        raise MeshError(f"axis must be 'x', 'y' or 'z', got {ax!r}", source=where, field="axis")
    return (s, {"radius": r, "length": length, "axis": ax}, math.pi * r**2 * length,
            f"cylinder-r{r * 1e3:g}mm-l{length * 1e3:g}mm-{ax}")


def mesh_primitive(shape: str, dims_m: dict, *, target_nodes: int | None = None, edge_length: float | None = None,
                   axis: str | None = None) -> TetMesh:
    """Tetrahedral mesh of a primitive solid, centre of mass at the origin, dimensions in metres.

    shape and dims_m: ``"sphere"`` {diameter | radius}; ``"cube"`` {edge}; ``"box"`` {x, y, z};
    ``"cylinder"`` {radius | diameter, length, axis='x'} (``axis`` may also be a keyword).
    Resolution: ``target_nodes`` (met within 15 %, usually within 3 %) or ``edge_length`` (m, the
    mesher's target size); neither: the paper's count for sphere/cube/cylinder (182/162/226), 200 for
    a box. Raises ``MeshError`` on bad input or when the count cannot be met.
    """
    s, d, exact, label = _parse_primitive(shape, dims_m, axis)

    def build(gmsh):
        occ = gmsh.model.occ
        if s == "sphere":
            occ.addSphere(0.0, 0.0, 0.0, d["radius"])
        elif s in ("cube", "box"):
            occ.addBox(-d["x"] / 2, -d["y"] / 2, -d["z"] / 2, d["x"], d["y"], d["z"])
        else:
            u = np.asarray(_AXES[d["axis"]]) * d["length"]
            occ.addCylinder(*(-u / 2), *u, d["radius"])
        occ.synchronize()

    default = {"sphere": 182, "cube": 162, "cylinder": 226}.get(s, 200)
    return _resolve_size(build, exact, f"mesh_primitive({label})", label, exact, target_nodes, edge_length, default)


def paper_object(name: str, *, target_nodes: int | None = None) -> TetMesh:
    """One of the paper's objects ('sphere', 'cube', 'cylinder') at the paper's node count by default."""
    if name not in PAPER_OBJECTS:
        raise MeshError(f"unknown paper object {name!r}; choose from {', '.join(PAPER_OBJECTS)}")
    shape, dims, n = PAPER_OBJECTS[name]
    return mesh_primitive(shape, dims, target_nodes=n if target_nodes is None else target_nodes)


def exact_volume(shape: str, dims_m: dict) -> float:
    """Volume (m^3) of the primitive solid ``mesh_primitive(shape, dims_m)`` approximates."""
    return _parse_primitive(shape, dims_m, None)[2]


# --------------------------------------------------------------------------------------------------
# User surface files
# --------------------------------------------------------------------------------------------------


def load_surface(path, *, scale: float = 1e-3, union: bool = False):
    """Read a triangle surface, repair it and scale it to metres (``geometry.surfaces.load_surface``).

    Returns a watertight, outward ``trimesh.Trimesh`` of one body in metres (file frame, not
    re-centred). Raises ``MeshError`` naming the file if it is missing, unreadable, empty, or has a
    defect that cannot be repaired safely (a large hole, a non-manifold edge, several bodies without
    ``union``); a ``MeshWarning`` when the size after scaling suggests wrong units.
    """
    from . import surfaces

    return surfaces.load_surface(path, scale=scale, union=union).mesh


def mesh_file(path, *, scale: float = 1e-3, target_nodes: int | None = None, edge_length: float | None = None,
              timeout: float | None = None, union: bool = False, info: dict | None = None) -> TetMesh:
    """Tetrahedral mesh of the closed surface in ``path`` (STL, OBJ, PLY, ... read by trimesh).

    ``scale`` is metres per file unit (default 1e-3: the file is in mm). The surface is repaired
    (``geometry.surfaces``: seams merged, small holes closed, winding fixed; unrepairable defects
    refused with their position), with ``union=True`` a file of several bodies becomes their union,
    a dense surface is decimated to suit the resolution, and fTetWild fills it with tetrahedra
    (``geometry.tetra``) at ``target_nodes`` (default 200, met within 15 %) or at ``edge_length``
    (m). The surface nodes lie on the input surface, offset together so the mesh has the surface's
    volume. Frame: the file's axes (z up), translated so the centre of mass is at the origin.
    ``exact_volume`` is the repaired surface's volume. Deterministic (bit-identical, ``content_hash``).

    fTetWild runs in a child process stopped after ``timeout`` seconds (default ``FILE_MESH_TIMEOUT``).
    ``info``, if given, receives ``repairs`` (one sentence per repair or decimation) and the size
    search's record (``tetra.tetrahedralize``: ``runs``, ``edge_length``, ``inscribed_volume_error``...).
    """
    from . import surfaces, tetra

    src = str(path)
    name = Path(path).stem
    target, h = _check_size_request(None, src, target_nodes, edge_length, DEFAULT_FILE_NODES)
    surf, repairs = surfaces.load_surface(path, scale=scale, union=union)
    exact = float(surf.volume)
    if h is not None:
        _check_size_request(exact, src, None, h, None)  # larger than the object, far too many nodes
        budget = max(8, int(1.6 * exact / h**3 + float(surf.area) / h**2))
    else:
        budget = target
    surf, note = surfaces.decimate(surf, budget, source=src)
    if note:
        repairs.append(note)
    record: dict = {}
    limit = FILE_MESH_TIMEOUT if timeout is None else float(timeout)
    nodes, tets = tetra.tetrahedralize(surf.vertices, surf.faces, target_nodes=target, edge_length=h, timeout=limit,
                                       source=src, info=record)
    mesh = TetMesh.from_tets(nodes, tets, name=name, exact_volume=exact, canonical=False)
    # object frame: centre of mass at the origin
    mesh = TetMesh.from_tets(mesh.nodes - mesh.center_of_mass(), mesh.tets, name=name, exact_volume=exact)
    inscribed = record.get("inscribed_volume_error")
    if inscribed is not None and inscribed < -COARSE_VOLUME_ERROR:
        warnings.warn(f"{name}: the {len(mesh.nodes)}-node mesh is too coarse for this shape: with its surface nodes "
                      f"on the input surface it has {inscribed:+.1%} volume (the surface was offset to give it the "
                      "volume, but its shape is poor); ask for more nodes", MeshWarning, stacklevel=2)
    if info is not None:
        info.update(record, repairs=list(repairs))
    return mesh


# --------------------------------------------------------------------------------------------------
# Report: python -m orchestrator.geometry.meshing [sphere|cube|cylinder|FILE ...] [--nodes N] [--edge M]
# --------------------------------------------------------------------------------------------------


def _main(argv: list[str] | None = None) -> int:
    import argparse
    import time

    parser = argparse.ArgumentParser(prog="python -m orchestrator.geometry.meshing",
                                     description="Mesh the paper's objects or surface files and print the quality.")
    parser.add_argument("objects", nargs="*", default=list(PAPER_OBJECTS),
                        help="sphere, cube, cylinder (paper dimensions) or mesh files (default: the three)")
    parser.add_argument("--nodes", type=int, default=None, help="target node count")
    parser.add_argument("--edge", type=float, default=None, help="target edge length, mm")
    parser.add_argument("--scale", type=float, default=1e-3, help="metres per file unit (default 1e-3: mm)")
    parser.add_argument("--save", metavar="DIR", default=None, help="write each mesh as DIR/<name>.npz")
    args = parser.parse_args(argv)
    edge = None if args.edge is None else args.edge * 1e-3
    for obj in args.objects:
        t0 = time.perf_counter()
        try:
            if obj in PAPER_OBJECTS:
                shape, dims, n = PAPER_OBJECTS[obj]
                nodes = args.nodes if (args.nodes is not None or edge is not None) else n
                mesh = mesh_primitive(shape, dims, target_nodes=nodes, edge_length=edge)
            else:
                mesh = mesh_file(obj, scale=args.scale, target_nodes=args.nodes, edge_length=edge)
        except MeshError as exc:
            print(f"error: {exc}")
            return 2
        dt = time.perf_counter() - t0
        print(f"{mesh.name}: {mesh.quality().summary()}; {dt:.2f} s; hash {mesh.content_hash()[:16]}")
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            mesh.save_npz(Path(args.save) / f"{mesh.name}.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
