"""The grasp-body FMU: generated for a mesh and three contacts, built on demand, and driven through
one small adapter.

:func:`body_fmu` places the mesh on the table, picks the contact-candidate facets near each
fingertip's closing path, checks the tetrahedra, writes the Modelica model of the body law
(:func:`orchestrator.model.modelgen.grasp_body_model`) and builds it, or reuses a committed FMU in
``fmus/`` or a cached build with the same Modelica text. :class:`GraspBody` is a running instance
with the interface of :mod:`orchestrator.model.interface`: set the fingertip centres and the
table height, read per-finger and object quantities. The closing
(:mod:`orchestrator.sim.closing`) and the execution (:mod:`orchestrator.sim.execution`) use it.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SoftGraspError
from ..fmu.build import DEFAULT_OPT, build_fmu, build_info, cached_build, valid_fmu_file
from ..fmu.cosim import CoSimulation, FMUModel
from ..fmu.library import functions_text
from ..grasp.liftable import GraspContacts, paper_grasp
from ..model import modelgen
from ..model.interface import AXES, FINGERS, GRASP_BODY_OUTPUTS, TABLE_HEIGHT, fingertip_command, fingertip_start
from ..model.material import Law, NeoHookean
from ..model import portable
from ..model.network import Network
from ..model.tet_network import TetNetwork
from ..paths import FMU_DIR
from ..paths import cache_dir as default_cache
from .options import ClosingOptions

#: the committed grasp bodies of the paper's objects (fmus/<name>.fmu)
PAPER_FMU_NAMES = {"sphere": "GraspBodySphere", "cube": "GraspBodyCube", "cylinder": "GraspBodyCylinder"}
#: contact candidates: facets within R + this margin of a fingertip's closing path, m
CANDIDATE_MARGIN = 0.006
#: nodes this close to the table at rest may touch it, m
TABLE_BAND = 0.004
#: contact candidates face the finger: their outward normal . the contact's outward normal >= this
#: (perpendicular facets, e.g. across a cube's edge, stay; the far side of a thin feature goes)
FACING_MIN = -0.1


class BodyMeshError(SoftGraspError):
    """The mesh cannot carry the body law (tetrahedra of non-positive volume): no model is generated."""


# ----------------------------------------------------------------------------- geometry

def on_table(nodes: np.ndarray) -> tuple[np.ndarray, float]:
    """Shift nodes (N, 3) so the lowest is at z = 0 (the table); returns (nodes, shift along z)."""
    shift = -float(nodes[:, 2].min())
    return nodes + np.array([0.0, 0.0, shift]), shift


def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> float:
    """Euclidean distance from point p (3,) to the triangle tri (3, 3): the closest point by the
    Voronoi regions of the vertices, edges and face (Ericson, Real-Time Collision Detection, 5.1.5)."""
    a, b, c = tri
    ab, ac, ap = b - a, c - a, p - a
    dot, norm = portable.dot3, portable.norm3  # not BLAS: the candidates must not depend on the CPU
    d1, d2 = dot(ab, ap), dot(ac, ap)
    if d1 <= 0 and d2 <= 0:
        return float(norm(ap))
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    if d3 >= 0 and d4 <= d3:
        return float(norm(bp))
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return float(norm(p - (a + ab * d1 / (d1 - d3))))
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    if d6 >= 0 and d5 <= d6:
        return float(norm(cp))
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return float(norm(p - (a + ac * d2 / (d2 - d6))))
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return float(norm(p - (b + (c - b) * (d4 - d3) / ((d4 - d3) + (d5 - d6)))))
    denom = 1.0 / (va + vb + vc)
    return float(norm(p - (a + ab * vb * denom + ac * vc * denom)))


def contact_candidates(nodes: np.ndarray, faces: np.ndarray, paths: list[np.ndarray], R: float,
                       margin: float, normals: np.ndarray | None = None) -> tuple[tuple[int, ...], ...]:
    """Per finger, the surface facets (rows of faces (F, 3), outward) within R + margin of any point of
    its fingertip-centre path (P, 3) that face the finger: the cosine between their outward normal and
    the finger's outward contact normal (``normals`` (3, 3); None: every facet) is at least
    ``FACING_MIN``.

    A facet facing away is the far side of a feature thinner than the fingertip (a star's arm, a
    thin wall) or the other side of a sharp edge: the fingertip, pressing from outside, cannot touch
    it, but the model's facet contact would count a centre behind its plane, over the facet, as a
    penetration of R plus the depth behind it (thousands of newtons at the first state). Dropping it
    loses no contact: an edge it shares with a facet facing the finger is that facet's edge too."""
    facing = None
    if normals is not None:
        # not BLAS (portable): the candidates must not depend on the CPU
        cross = portable.cross3(nodes[faces[:, 1]] - nodes[faces[:, 0]], nodes[faces[:, 2]] - nodes[faces[:, 0]])
        unit = cross / portable.norm3(cross)[:, None]
        n = np.asarray(normals, float)
        facing = np.stack([portable.dot3(unit, n[f]) for f in range(len(n))], axis=1) >= FACING_MIN  # (F, fingers)
    out = []
    for f, path in enumerate(paths):
        near = facets_near(nodes, faces, path, R + margin)
        out.append(tuple(sorted(t for t in near if facing is None or facing[t, f])))
    return tuple(out)


def facets_near(nodes: np.ndarray, faces: np.ndarray, path: np.ndarray, reach: float) -> set[int]:
    """The surface facets (rows of faces (F, 3)) within ``reach`` (m) of any point of ``path`` (P, 3): a
    bounding-sphere prefilter, then the exact point-triangle distance."""
    path = np.asarray(path, float).reshape(-1, 3)
    tri = nodes[np.asarray(faces)]
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    d = np.linalg.norm(path[:, None, :] - centre[None], axis=2)          # (P, F)
    near = set()
    for t in np.flatnonzero((d - radius[None]).min(axis=0) <= reach):
        close = path[d[:, t] - radius[t] <= reach]
        if min(point_triangle_distance(q, tri[t]) for q in close) <= reach:
            near.add(int(t))
    return near


def uncovered_facets(fmu: "BodyFMU", mesh, paths, R: float, margin: float = 1e-3) -> list[tuple[int, ...]]:
    """Per finger, the surface facets a fingertip of radius ``R`` (m) following ``paths[f]`` (P, 3) (tip
    centres, object frame, m) comes within ``margin`` of, and that are not among the body FMU's contact
    candidates: the contact model of that FMU does not see them (empty tuples: the FMU covers the paths)."""
    nodes, _shift = on_table(np.asarray(mesh.nodes, float))
    faces = np.asarray(mesh.surface_faces)
    up = np.array([0.0, 0.0, fmu.z_shift])
    return [tuple(sorted(facets_near(nodes, faces, np.asarray(path, float) + up, R + margin) - set(fmu.candidates[f])))
            for f, path in enumerate(paths)]


def first_touch(mesh, path: np.ndarray, R: float) -> int | None:
    """Index of the first point of ``path`` (P, 3) (fingertip centres, object frame, m) where a tip of
    radius ``R`` meets the undeformed surface of ``mesh`` (None: never)."""
    nodes = np.asarray(mesh.nodes, float)
    faces = np.asarray(mesh.surface_faces)
    for i, q in enumerate(np.asarray(path, float)):
        if facets_near(nodes, faces, q, R):
            return i
    return None


def hand_touches(mesh, paths: np.ndarray, R: float, planned: GraspContacts, first=None) -> GraspContacts:
    """Where fingertips of radius ``R`` (m) moving along ``paths`` (T, 3, 3) (tip centres per FMU finger,
    object frame, m) first meet the undeformed surface of ``mesh``: the contact point (the surface point
    nearest the tip centre there, trimesh.triangles.closest_point) and the outward normal (from it to the
    tip centre), per finger; a finger that never touches keeps its ``planned`` contact. On hand paths
    these are the contacts the closing's thresholds belong to: the fingers do not pass through the
    planned ones (a 1:3 closing of a finger planned on a breakaway touches 4-7 mm from it). ``first``:
    the per-finger :func:`first_touch` indices when the caller has them (None: computed here)."""
    from trimesh.triangles import closest_point

    tri = np.asarray(mesh.nodes, float)[np.asarray(mesh.surface_faces)]
    points, normals = np.array(planned.points, float), np.array(planned.normals, float)
    for f in range(3):
        i = first_touch(mesh, paths[:, f], R) if first is None else first[f]
        if i is None:
            continue
        q = np.asarray(paths[i, f], float)
        near = closest_point(tri, np.repeat(q[None], len(tri), axis=0))
        d = np.sqrt(((near - q) ** 2).sum(axis=1))
        p = near[int(np.argmin(d))]
        if d.min() > 1e-9:
            points[f], normals[f] = p, (q - p) / d.min()
    return GraspContacts(points, normals)


def finger_order(reference: GraspContacts, contacts: GraspContacts) -> tuple[int, int, int]:
    """The order of ``contacts`` that puts each near the reference's contact of the same finger: ``perm``
    with finger j taking contact ``perm[j]``, the smallest sum of squared distances (m^2) between
    ``reference.points[j]`` and ``contacts.points[perm[j]]`` (ties: the first permutation in lexicographic
    order). Grasps of one shared body in this order need few extra facet candidates per finger."""
    ref, pts = np.asarray(reference.points, float), np.asarray(contacts.points, float)
    best = min(itertools.permutations(range(3)),
               key=lambda p: (float(sum(np.sum((ref[j] - pts[p[j]]) ** 2) for j in range(3))), p))
    return tuple(int(i) for i in best)


def straight_paths(contacts: GraspContacts, R: float, gap: float, depth: float, n: int = 9) -> list[np.ndarray]:
    """Fingertip-centre paths along the inward normals: from R + gap outside to ``depth`` inside."""
    s = np.linspace(-(R + gap), depth - R, n)
    return [contacts.points[f] - np.outer(s, contacts.normals[f]) for f in range(3)]


# ----------------------------------------------------------------------------- FMU on demand

@dataclass(frozen=True)
class BodyFMU:
    """A grasp-body FMU on disk and what the closing needs to know about its body (SI)."""

    path: Path
    key: str
    cached: bool
    model_name: str
    z_shift: float           # object frame -> table frame: z_table_frame = z_object + z_shift
    mass_per_density: float  # m^3: mass = rho * this
    radius: float            # m, largest node distance from the centre of mass
    candidates: tuple
    codegen_s: float
    compile_s: float
    far_side_guard: bool = False  # a shared body (several grasps): see modelgen.GraspBodySpec.far_side_guard
    grasps: int = 1               # how many grasps' facet candidates the body carries
    # the mesh in the FMU's table frame: rest node positions (N, 3) m and lumped node volumes (N,) m^3
    rest_nodes: np.ndarray | None = field(default=None, compare=False, repr=False)
    node_volumes: np.ndarray | None = field(default=None, compare=False, repr=False)


def _grasps(contacts) -> list[GraspContacts]:
    """One grasp (GraspContacts) or several (a sequence of them: a shared body) as a list."""
    return [contacts] if isinstance(contacts, GraspContacts) else list(contacts)


def body_spec(mesh, contacts, *, R: float, gap: float, max_depth: float, law: Law = NeoHookean(),
              margin: float = CANDIDATE_MARGIN, table_band: float = TABLE_BAND,
              name: str = "GraspBody", paths=None) -> tuple[modelgen.GraspBodySpec, float]:
    """What the body model of ``mesh`` for ``contacts`` is generated from, and the object frame's
    shift onto the table (m). ``law`` gives the body law's structure (its parameter values are
    the FMU's defaults). BodyMeshError when a tetrahedron has no positive volume.

    The contact candidates are the facets within R + ``margin`` of the straight paths along the
    inward normals that face the finger (:func:`contact_candidates`), and of ``paths[f]`` (P, 3)
    (other fingertip-centre paths, object frame: the hand's, when they leave that region; facing the
    finger too) when given.

    ``contacts``: one grasp (GraspContacts), or a sequence of grasps that share one body (the
    candidates of a ranking, each in its FMU finger order, :func:`finger_order`): finger f's facet
    candidates are then the union over the grasps of the facets near their finger-f paths (``paths``
    then holds one per-finger sequence, or None, per grasp), the fingertips' default starts are the
    first grasp's (they are FMU parameters: every closing sets its own) and the model carries the
    far-side guard (modelgen.GraspBodySpec.far_side_guard). One grasp, or a sequence of one, gives
    exactly the single-grasp body."""
    grasps = _grasps(contacts)
    if not grasps:
        raise ValueError("body_spec needs at least one grasp")
    extra = [paths] if isinstance(contacts, GraspContacts) else list(paths if paths is not None else [None] * len(grasps))
    nodes, shift = on_table(np.asarray(mesh.nodes))
    faces = np.asarray(mesh.surface_faces)
    up = np.array([0.0, 0.0, shift])
    moved = [GraspContacts(g.points + up, g.normals) for g in grasps]
    cands = [set() for _ in range(3)]
    for m, more in zip(moved, extra):
        for f, c in enumerate(contact_candidates(nodes, faces, straight_paths(m, R, gap, max_depth), R, margin, m.normals)):
            cands[f] |= set(c)
        if more is not None:
            shifted = [np.asarray(p, float) + up for p in more]
            for f, c in enumerate(contact_candidates(nodes, faces, shifted, R, margin, m.normals)):
                cands[f] |= set(c)
    cands = tuple(tuple(sorted(c)) for c in cands)
    table = tuple(int(i) for i in np.flatnonzero(nodes[:, 2] < table_band))
    starts = tuple(tuple(float(x) for x in moved[0].points[f] + (R + gap) * moved[0].normals[f]) for f in range(3))
    tets = np.asarray(mesh.tets)
    try:
        TetNetwork.from_arrays(nodes, tets)
    except ValueError as exc:  # a broken mesh: well posed for any mesh of positive tetrahedra
        raise BodyMeshError(f"the mesh cannot carry the body law: {exc}") from None
    network = Network.from_tets(nodes, tets)
    spec = modelgen.GraspBodySpec(name, network, tets, faces, cands, table, law, finger_starts=starts,
                                  far_side_guard=len(grasps) > 1)
    return spec, shift


def body_fmu(mesh, contacts, *, R: float = 0.01, options: ClosingOptions = ClosingOptions(),
             law: Law = NeoHookean(), out: Path | None = None, cache_dir: Path | None = None,
             opt: str = DEFAULT_OPT, paths=None) -> BodyFMU:
    """Generate and build (or reuse) the grasp-body FMU for ``mesh`` and ``contacts`` (one grasp, or a
    sequence of grasps sharing one body; ``paths``: other fingertip-centre paths whose facets are
    contact candidates too: :func:`body_spec`).

    Reused as they are: a committed FMU in ``fmus/`` built from the same Modelica text, or a valid
    cached build (``cache_dir``, default ``<cache>/fmus``). Cache key: the generated Modelica text
    (which contains the mesh, the contact candidates and the generator version), the compiler
    versions and flags. The body law's structure (its type and exponents) is part of the text; its
    parameter values (E, nu, ...) and the numerics are FMU parameters, so changing them needs no rebuild.
    """
    spec, shift = body_spec(mesh, contacts, R=R, gap=options.approach_gap, max_depth=options.max_depth, law=law,
                            paths=paths)
    modelica = body_modelica(spec)
    digest = hashlib.sha256(modelica.encode()).hexdigest()
    vol = spec.network.node_volume
    com = (vol[:, None] * spec.nodes).sum(0) / vol.sum()
    radius = float(portable.norm3(spec.nodes - com).max())

    def result(path, key, cached, codegen_s=0.0, compile_s=0.0):
        return BodyFMU(Path(path), key, cached, spec.model_name, shift, float(vol.sum()), radius, spec.contact_facets,
                       codegen_s, compile_s, spec.far_side_guard, len(_grasps(contacts)),
                       np.array(spec.nodes, float), np.array(vol, float))

    if out is None:
        for committed in sorted(FMU_DIR.glob("*.fmu")):
            if build_info(committed).get("source_sha256") == digest and valid_fmu_file(committed):
                return result(committed, digest, True)
    report = build_fmu(modelica, f"SoftGrasp.{spec.model_name}", out, opt=opt,
                       generator_version=modelgen.GENERATOR_VERSION,
                       cache_dir=cache_dir if cache_dir is not None else default_cache() / "fmus")
    return result(report.fmu, report.key, report.cached, report.codegen_s, report.compile_s)


def needs_build(mesh, contacts, *, R: float = 0.01, options: ClosingOptions = ClosingOptions(),
                law: Law = NeoHookean(), cache_dir: Path | None = None, opt: str = DEFAULT_OPT) -> bool:
    """Whether :func:`body_fmu` would have to build this body: no committed FMU in ``fmus/`` from the same
    Modelica text and no valid cached build (the same look-ups as :func:`body_fmu`, nothing is built).
    About a second and no compiler needed: the runtime install can tell before any work (issue 17)."""
    spec, _shift = body_spec(mesh, contacts, R=R, gap=options.approach_gap, max_depth=options.max_depth, law=law)
    modelica = body_modelica(spec)
    digest = hashlib.sha256(modelica.encode()).hexdigest()
    for committed in sorted(FMU_DIR.glob("*.fmu")):
        if build_info(committed).get("source_sha256") == digest and valid_fmu_file(committed):
            return False
    cache = cache_dir if cache_dir is not None else default_cache() / "fmus"
    return cached_build(modelica, f"SoftGrasp.{spec.model_name}", opt=opt, generator_version=modelgen.GENERATOR_VERSION,
                        cache_dir=cache) is None


def body_modelica(spec: modelgen.GraspBodySpec) -> str:
    """A self-contained single-file package: the library's Functions and the generated body model."""
    text = modelgen.grasp_body_model(spec)
    return "package SoftGrasp\n" + functions_text() + "\n" + text.replace("within SoftGrasp;\n", "") + "end SoftGrasp;\n"


def build_paper_body(name: str, out_dir: Path = FMU_DIR, *, R: float = 0.01) -> BodyFMU:
    """Build the grasp-body FMU of a paper object (committed in fmus/) for its Algorithm-1 grasp."""
    mesh, contacts = paper_grasp(name)
    return body_fmu(mesh, contacts, R=R, out=Path(out_dir) / f"{PAPER_FMU_NAMES[name]}.fmu")


# ----------------------------------------------------------------------------- a running body

def per_finger(*stems: str) -> list[str]:
    """Per-finger output names, finger-major (fn0, ft0, ..., fn1, ...)."""
    return [GRASP_BODY_OUTPUTS[s].name(f) for f in range(FINGERS) for s in stems]


def per_finger_axis(*stems: str) -> list[str]:
    return [GRASP_BODY_OUTPUTS[s].name(f, ax) for s in stems for f in range(FINGERS) for ax in AXES]


def per_axis(*stems: str) -> list[str]:
    return [GRASP_BODY_OUTPUTS[s].name(None, ax) for s in stems for ax in AXES]


class GraspBody:
    """One running grasp-body FMU (Co-Simulation): fingertip centres and the table height in,
    forces and the object's state out. Arrays are SI, in the body's table frame.

    ``starts`` (3, 3): the fingertips' initial centres (they are FMU parameters too);
    ``outputs``: the output names logged every step (those the FMU lacks are left out).
    """

    def __init__(self, fmu: BodyFMU, parameters: dict, starts: np.ndarray, outputs: list[str], *,
                 table_input: bool = True, model: FMUModel | None = None):
        self.model = model or FMUModel.load(fmu.path)
        params = dict(parameters)
        for f in range(FINGERS):
            for k, ax in enumerate(AXES):
                params[fingertip_start(f, ax)] = float(starts[f][k])
        inputs = self.commands(starts)
        if table_input:
            inputs[TABLE_HEIGHT] = 0.0
        self.sim = CoSimulation(self.model, params, outputs=[n for n in outputs if n in self.model.variables],
                                inputs=inputs)

    @staticmethod
    def commands(centres) -> dict[str, float]:
        """The fingertip command inputs for centres (3, 3)."""
        return {fingertip_command(f, ax): float(centres[f][k]) for f in range(FINGERS) for k, ax in enumerate(AXES)}

    def step(self, dt: float, centres=None, z_table: float | None = None) -> dict[str, float]:
        """Hold the new fingertip centres and/or table height over ``dt``; returns the outputs."""
        inputs = self.commands(centres) if centres is not None else {}
        if z_table is not None:
            inputs[TABLE_HEIGHT] = float(z_table)
        return self.sim.step(dt, inputs)

    @property
    def time(self) -> float:
        return self.sim.time

    def outputs(self) -> dict[str, float]:
        return self.sim.outputs()

    def trace(self, last: int | None = None):
        return self.sim.trace(last=last)

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> "GraspBody":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # reading the outputs
    @staticmethod
    def fingers(out: dict, stem: str) -> np.ndarray:
        """(3,) the per-finger output ``stem`` (fn, delta, slipRate, ...)."""
        return np.array([out[GRASP_BODY_OUTPUTS[stem].name(f)] for f in range(FINGERS)])

    @staticmethod
    def finger_vectors(out: dict, stem: str) -> np.ndarray:
        """(3, 3) the per-finger vector output ``stem`` (c, n, f): row f is finger f."""
        port = GRASP_BODY_OUTPUTS[stem]
        return np.array([[out[port.name(f, ax)] for ax in AXES] for f in range(FINGERS)])

    @staticmethod
    def vector(out: dict, stem: str) -> np.ndarray:
        """(3,) an object vector output ``stem`` (com, vcom, fNet, ...)."""
        port = GRASP_BODY_OUTPUTS[stem]
        return np.array([out[port.name(None, ax)] for ax in AXES])
