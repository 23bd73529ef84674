"""Generate Modelica models of deformable bodies from tetrahedral meshes.

The body law is the hyperelastic tetrahedral network of :mod:`orchestrator.model.tet_network`: the
squared edge lengths of each tetrahedron give the invariants I1, I2 of its right Cauchy-Green tensor,
the signed volume gives J, and a law of :mod:`orchestrator.model.material` (neo-Hookean, hyperfoam,
Yeoh) gives W_1, W_2, W_J; the node forces are edge tensions (central forces along the edges) plus
the volume force of each tetrahedron (Teschner et al. 2004). The law's derivatives are written by
running the law's own Python code on :class:`~orchestrator.model.modelica.Expr` symbols, so the
generated model and the numpy mirror share one implementation. Its run-time parameters (E, nu and
the law's shape parameters) are FMU parameters; the law's structural exponents are literals.

rumoca 0.9.20 cannot index through arrays (``x[edges[e, 1]]``), slice in equations, apply
per-element modifiers or run connect-based networks of this size, so the generator writes what it
compiles well: scalar equations with literal indices and literal ``start`` values. Integer powers
are written as products (rumoca writes every ``^`` as a libm pow call), position differences as
``(X_j - X_i) + (u_j - u_i)``. The output is standard Modelica (OpenModelica and Dymola read it
too). Never edit generated files: change this module and regenerate (``softgrasp build-fmus``).

Kinematics are written as displacements ``u`` from the rest positions (literals), so start values
are literal zeros. Parameter declarations come from :mod:`orchestrator.model.interface`; the text
is assembled by :class:`orchestrator.model.modelica.ModelWriter`, one emitter per section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .interface import (AXES, COMPRESSION_PARAMETERS, GRASP_BODY_OUTPUTS, GRASP_BODY_PARAMETERS, TABLE_HEIGHT,
                        fingertip_command, fingertip_start, law_parameters, out)
from .material import Hyperfoam, Law
from .modelica import Expr, ModelWriter, lit, num, sum_of
from . import portable
from .network import Network
from .tet_network import TET_EDGES, TetNetwork

GENERATOR_VERSION = "4"
PI = "3.14159265358979323846"
#: J below this is taken as this in the law (a dynamic step that nearly inverts a tetrahedron
#: gets the barrier's large restoring force instead of a NaN)
J_FLOOR = 1e-6
#: the ``experiment`` annotations of the generated models (they become the FMUs' DefaultExperiment)
COMPRESSION_EXPERIMENT = "StartTime = 0, StopTime = 0.2, Interval = 0.001"
GRASP_BODY_EXPERIMENT = "StartTime = 0, StopTime = 1, Interval = 0.001"


# ----------------------------------------------------------------------------- the body law

#: the law's derived moduli, declared once per model as variables (rumoca 0.9.20 freezes a
#: parameter bound to other parameters at their defaults)
_DERIVED = {"mu0": ("Pa", "E/(2*(1 + nu))", "initial shear modulus"),
            "lame": ("Pa", "E*nu/((1 + nu)*(1 - 2*nu))", "initial Lame constant"),
            "kBulk": ("Pa", "E/(3*(1 - 2*nu))", "initial bulk modulus"),
            "betaFoam": ("1", "nu/(1 - 2*nu)", "hyperfoam's beta")}


def law_view(law: Law) -> Law:
    """``law`` with its run-time parameters as model variables and its derived moduli as the
    model's derived variables (:data:`_DERIVED`); structural exponents stay literals. Running
    ``derivatives`` on it writes Modelica expressions."""
    cls = type(law)
    overrides = {"mu": property(lambda self: Expr.var("mu0")), "lame": property(lambda self: Expr.var("lame")),
                 "bulk": property(lambda self: Expr.var("kBulk")), "__post_init__": lambda self: None}
    if isinstance(law, Hyperfoam):
        overrides["beta"] = property(lambda self: Expr.var("betaFoam"))

        def terms(self):
            mu0, frac2 = Expr.var("mu0"), Expr.var("frac2")
            out = [(int(law.alpha), (1.0 - frac2) * mu0 if law.alpha2 else mu0)]
            if law.alpha2:
                out.append((int(law.alpha2), frac2 * mu0))
            return out

        overrides["terms"] = terms
    view_cls = type(f"{cls.__name__}View", (cls,), overrides)
    view = object.__new__(view_cls)
    structural = {p.name for p in law.parameter_table() if p.even_integer}
    for f in fields(cls):
        value = getattr(law, f.name) if f.name in structural or not f.metadata else Expr.var(f.name)
        object.__setattr__(view, f.name, value)
    return view


def _depends(x, names: set[str]) -> bool:
    return isinstance(x, Expr) and bool(x.names & names)


class _Law:
    """Writes a tetrahedral body's elastic node forces for one law into a model: per tetrahedron
    J (and I1, I2 where the law needs them) and the law's W_1, W_2, W_J; per edge the tension;
    per node and axis the net elastic force ``fs{ax}{i}`` (plus the edge dampers)."""

    def __init__(self, w: ModelWriter, law: Law, tets: TetNetwork, edges: np.ndarray, diff, vdiff):
        self.w, self.law, self.net = w, law, tets
        self.edges = edges
        self.edge_of = {(int(i), int(j)): e for e, (i, j) in enumerate(edges)}
        self.diff, self.vdiff = diff, vdiff           # (i, j, a) -> Expr text of x_j - x_i (v_j - v_i)
        self.view = law_view(law)
        I1, I2, J = Expr.var("I1"), Expr.var("I2"), Expr.var("J")
        W1, W2, WJ = self.view.derivatives(I1, I2 if law.uses_I2 else None, J)
        inv = {"I1", "I2", "J"}
        self.w1_constant = not _depends(W1, inv)
        self.w1_const = W1
        self.uses_I2 = bool(law.uses_I2)
        self.needs_I1 = _depends(W1, {"I1"}) or _depends(W2, {"I1"}) or _depends(WJ, {"I1"})

    def derived(self) -> None:
        """The derived moduli the law reads, and W_1 when it is a constant."""
        probe = set()
        I1, I2, J = Expr.var("I1"), Expr.var("I2"), Expr.var("J")
        for x in self.view.derivatives(I1, I2 if self.uses_I2 else None, J):
            if isinstance(x, Expr):
                probe |= x.names
        for name, (unit, binding, doc) in _DERIVED.items():
            if name in probe:
                self.w.decl(name, unit=unit, binding=binding, doc=doc)
        if self.w1_constant:
            self.w.decl("w1c", unit="Pa", binding=Expr.of(self.w1_const).text, doc="dW/dI1, a constant of this law")

    def _s(self, e: int) -> str:
        return f"s{e}"

    def emit(self, node_terms: dict, damping: str | None, node_volume: np.ndarray, edge_volume: np.ndarray) -> None:
        """Append the elastic (and edge-damping) force terms of every node to ``node_terms[(i, a)]``."""
        w, net = self.w, self.net
        n_edges = len(self.edges)
        need_s = self.needs_I1 or self.uses_I2 or damping is not None or not self.w1_constant
        if need_s:
            for e in range(n_edges):
                w.decl(self._s(e), unit="m2", doc=f"squared length of edge {e}")
        tension_terms: dict[int, list[str]] = {e: [] for e in range(n_edges)}
        for t, tet in enumerate(net.tets):
            self._tet(t, [int(n) for n in tet], node_terms, tension_terms)
        L0sq = portable.dot3(*(2 * [net.nodes[self.edges[:, 1]] - net.nodes[self.edges[:, 0]]]))
        for e, (i, j) in enumerate(self.edges):
            i, j = int(i), int(j)
            d = [self.diff(i, j, a) for a in range(3)]
            if need_s:
                w.eq(self._s(e), " + ".join(f"{x}*{x}" for x in d))
            terms = list(tension_terms[e])
            if self.w1_constant:
                C = sum(2.0 * net.volume[t] * net.i1_coeff[t, k] for t, k in self._users[e])
                terms.append(f"w1c*{num(C)}")
            if damping is not None:
                rate = " + ".join(f"{d[a]}*{self.vdiff(i, j, a)}" for a in range(3))
                cfac = math.sqrt(edge_volume[e] / L0sq[e] * (node_volume[i] + node_volume[j]) / 4)
                terms.append(f"{damping}*{lit(cfac)}*({rate})/{self._s(e)}")
            w.decl(f"t{e}", unit="N/m", doc=f"tension per length of edge {e}")
            w.eq(f"t{e}", sum_of(terms))
            for a in range(3):
                node_terms[(i, a)].append(f"t{e}*{d[a]}")
                node_terms[(j, a)].append(f"-t{e}*{d[a]}")

    @property
    def _users(self) -> dict[int, list[tuple[int, int]]]:
        if not hasattr(self, "_users_cache"):
            users: dict[int, list[tuple[int, int]]] = {e: [] for e in range(len(self.edges))}
            for t, tet in enumerate(self.net.tets):
                for k, (a, b) in enumerate(TET_EDGES):
                    i, j = sorted((int(tet[a]), int(tet[b])))
                    users[self.edge_of[(i, j)]].append((t, k))
            self._users_cache = users
        return self._users_cache

    def _tet(self, t: int, n: list[int], node_terms: dict, tension_terms: dict) -> None:
        w, net, law = self.w, self.net, self.law
        edges = []
        for a, b in TET_EDGES:
            i, j = sorted((n[a], n[b]))
            edges.append(self.edge_of[(i, j)])
        s = [Expr.var(self._s(e)) for e in edges]
        # local edge vectors from node 0 (d_k = x_k - x_0, k = 1..3) and the cofactor rows
        d = [[self.diff(n[0], n[k], a) for a in range(3)] for k in (1, 2, 3)]
        cross = []
        for (p, q) in ((1, 2), (2, 0), (0, 1)):
            u, v = d[p], d[q]
            cross.append([f"{u[1]}*{v[2]} - {u[2]}*{v[1]}", f"{u[2]}*{v[0]} - {u[0]}*{v[2]}",
                          f"{u[0]}*{v[1]} - {u[1]}*{v[0]}"])
        for k in range(3):
            for a, ax in enumerate(AXES):
                w.decl(f"x{t}_{k}{ax}", doc=f"cofactor of node {n[k + 1]} in tetrahedron {t}")
                w.eq(f"x{t}_{k}{ax}", cross[k][a])
        w.decl(f"J{t}", doc=f"volume ratio of tetrahedron {t} (signed)")
        w.eq(f"J{t}", f"({' + '.join(f'{d[0][a]}*x{t}_0{AXES[a]}' for a in range(3))})*{lit(1.0 / (6.0 * net.volume[t]))}")
        I1 = I2 = None
        if self.needs_I1 or not self.w1_constant or self.uses_I2:
            w.decl(f"I1_{t}", doc=f"first invariant of C in tetrahedron {t}")
            w.eq(f"I1_{t}", sum_of([f"{num(net.i1_coeff[t, k])}*{s[k].text}" for k in range(6)]))
            I1 = Expr.var(f"I1_{t}")
        g = None
        if self.uses_I2:
            g = []
            for k in range(6):
                w.decl(f"g{t}_{k}", doc=f"dI2/ds of edge {k} of tetrahedron {t}")
                w.eq(f"g{t}_{k}", sum_of([f"{num(net.i2_coeff[t, k, f])}*{s[f].text}" for f in range(6)]))
                g.append(Expr.var(f"g{t}_{k}"))
            w.decl(f"I2_{t}", doc=f"second invariant of C in tetrahedron {t}")
            w.eq(f"I2_{t}", "0.5*(" + " + ".join(f"{s[k].text}*{g[k].text}" for k in range(6)) + ")")
            I2 = Expr.var(f"I2_{t}")
        Jf = Expr(f"max(J{t}, {lit(J_FLOOR)})", 3, frozenset((f"J{t}",)))
        W1, W2, WJ = self.view.derivatives(I1 if I1 is not None else Expr.var("I1unused"), I2, Jf)
        w.decl(f"h{t}", unit="Pa", doc=f"dW/dJ / 6 of tetrahedron {t}")
        w.eq(f"h{t}", (Expr.of(WJ) * (1.0 / 6.0)).text)
        if not self.w1_constant or g is not None:
            if not self.w1_constant:
                w.decl(f"w1_{t}", unit="Pa", doc=f"dW/dI1 of tetrahedron {t}")
                w.eq(f"w1_{t}", Expr.of(W1).text)
            if g is not None:
                w.decl(f"w2_{t}", unit="Pa", doc=f"dW/dI2 of tetrahedron {t}")
                w.eq(f"w2_{t}", Expr.of(W2).text)
            V2 = 2.0 * net.volume[t]
            for k in range(6):
                parts = []
                if not self.w1_constant:
                    parts.append(f"w1_{t}*{num(V2 * net.i1_coeff[t, k])}")
                if g is not None:
                    parts.append(f"w2_{t}*{num(V2)}*g{t}_{k}")
                tension_terms[edges[k]].append(" + ".join(parts) if len(parts) == 1 else f"({' + '.join(parts)})")
        # the volume force -(W_J/6) cofactor on nodes 1..3, its opposite on node 0
        for k in range(3):
            for a, ax in enumerate(AXES):
                node_terms[(n[k + 1], a)].append(f"-h{t}*x{t}_{k}{ax}")
                node_terms[(n[0], a)].append(f"h{t}*x{t}_{k}{ax}")


# ----------------------------------------------------------------------------- compression specimens

@dataclass(frozen=True)
class Specimen:
    """A meshed compression specimen (SI): a gmsh cylinder (axis z) or cube, its mesh, the law and
    the platen contact (``bonded``: the platens hold the faces; else frictionless)."""

    model_name: str
    shape: str                   # "cube" or "cylinder"
    width: float                 # m, side or diameter
    height: float                # m
    nodes: np.ndarray            # (N, 3), bottom at z = 0
    tets: np.ndarray             # (M, 4)
    law: Law
    bonded: bool = False

    @property
    def area(self) -> float:
        return self.width ** 2 if self.shape == "cube" else math.pi * self.width ** 2 / 4


def compression_test_model(spec: Specimen) -> str:
    """Modelica text of a compression test of ``spec`` between rigid platens.

    Bottom nodes (z = 0) rest on the fixed platen, top nodes (z = h) move with the upper platen, whose
    displacement ``dRef`` (positive compresses) is an input smoothed by a critically damped filter;
    with frictionless platens the face nodes slide freely in x and y, bonded platens hold them. Every
    other node is a point mass under the body law (the grasp bodies' law, same code) with
    mass-proportional damping. Outputs: platen force (positive in compression), displacement,
    nominal strain and stress, and the lateral strain (least-squares radial expansion of the nodes
    at mid-height). The stress is the mesh's (force over its mean cross-section, volume/height) and
    the force that stress on the true cross-section: a meshed cylinder is a polygon inside the circle.
    """
    X = spec.nodes
    net = TetNetwork.from_arrays(X, spec.tets)
    edges = net.edges
    N = len(X)
    h_tol = 1e-9 * spec.height
    bottom = set(np.flatnonzero(X[:, 2] < h_tol).tolist())
    top = set(np.flatnonzero(X[:, 2] > spec.height - h_tol).tolist())
    w = ModelWriter(spec.model_name, f"Rigid {'bonded' if spec.bonded else 'frictionless'} platens compressing a "
                    f"{spec.shape} specimen ({N} nodes, {len(spec.tets)} tetrahedra, {type(spec.law).__name__})",
                    GENERATOR_VERSION)
    for v in law_parameters(spec.law):
        w.param(v)
    for v in COMPRESSION_PARAMETERS:
        w.param(v)
    w.decl("dRef", prefix="input", unit="m", start="0", doc="Prescribed platen displacement, positive compresses")
    w.decl("platen", unit="m", start="0", fixed=True, doc="Platen displacement (state)")
    w.decl("platenRate", unit="m/s", start="0", fixed=True, doc="Platen velocity (state)")
    for name, unit, doc in (("displacement", "m", "Platen displacement"), ("velocity", "m/s", "Platen velocity"),
                            ("force", "N", "Platen force on the specimen's true cross-section, positive in compression"),
                            ("strain", "1", "Nominal strain displacement/h"), ("stress", "Pa", "Nominal stress: platen force over the mesh's cross-section"),
                            ("lateralStrain", "1", "Best-fit uniform lateral strain of the specimen at mid-height")):
        w.decl(name, prefix="output", unit=unit, doc=doc)
    face = bottom | top
    free = {}
    for i in range(N):
        for a, ax in enumerate(AXES):
            if (a == 2 and i in face) or (spec.bonded and i in face):
                free[(i, a)] = False
            else:
                free[(i, a)] = True
                w.state(f"u{ax}{i}", "m")
                w.state(f"v{ax}{i}", "m/s")

    def u(i: int, a: int) -> tuple[int, str] | None:
        """Displacement of node i along a as (sign, variable), None when fixed."""
        if free[(i, a)]:
            return (1, f"u{AXES[a]}{i}")
        return (-1, "platen") if (a == 2 and i in top) else None

    def diff(i: int, j: int, a: int) -> str:
        """x_j - x_i along a: the rest literal plus the displacement difference."""
        coef: dict[str, int] = {}
        for sign, term in ((1, u(j, a)), (-1, u(i, a))):
            if term is not None:
                coef[term[1]] = coef.get(term[1], 0) + sign * term[0]
        plus = [v for v, c in coef.items() if c == 1]
        minus = [v for v, c in coef.items() if c == -1]
        rest = X[j, a] - X[i, a]
        parts = [num(rest)] if rest != 0 else []
        text = " + ".join(parts + plus) + "".join(f" - {v}" for v in minus)
        if not parts and not plus:
            text = "-" + " - ".join(minus) if minus else "0"
        return f"({text})"

    law = _Law(w, spec.law, net, edges, diff, lambda i, j, a: "0")
    law.derived()
    mesh_area = portable.total(net.volume) / spec.height
    w.decl("area", unit="m2", binding=lit(spec.area), doc="Cross-section of the specimen")
    w.decl("meshArea", unit="m2", binding=lit(mesh_area),
           doc="Mean cross-section of the mesh (volume/height: a meshed circle is a polygon inside it)")
    w.decl("rhoNum", unit="kg/m3", binding="E/cWave^2", doc="Numerical density of the nodes")
    w.decl("d", unit="1/s", binding=f"2*zeta*{PI}*cWave/{lit(2 * spec.height)}",
           doc="Mass-proportional damping: ratio zeta on the first axial mode")
    w.decl("fTop", unit="N", doc="Sum of the elastic forces on the top nodes along z")
    w.der("platen", "platenRate")
    w.der("platenRate", f"(2*{PI}*fCrit)^2*(dRef - platen) - 2*(2*{PI}*fCrit)*platenRate")
    w.eq("displacement", "platen")
    w.eq("velocity", "platenRate")
    node_terms: dict[tuple[int, int], list[str]] = {(i, a): [] for i in range(N) for a in range(3)}
    vol = Network.from_tets(X, spec.tets)
    law.emit(node_terms, None, vol.node_volume, vol.edge_volume)
    dofs = [(i, a) for i in range(N) for a in range(3) if free[(i, a)]]
    for i, a in dofs:
        w.decl(f"fs{AXES[a]}{i}", unit="N", doc=f"force of the body law on node {i}")
    for i, a in dofs:
        w.eq(f"fs{AXES[a]}{i}", sum_of(node_terms[(i, a)]))
    for i, a in dofs:
        ax = AXES[a]
        w.der(f"u{ax}{i}", f"v{ax}{i}")
        w.der(f"v{ax}{i}", f"fs{ax}{i}*{lit(1.0 / vol.node_volume[i])}/rhoNum - d*v{ax}{i}")
    # the platen reaction: the body pushes the top nodes up (+z) in compression
    w.eq("fTop", sum_of([t for i in sorted(top) for t in node_terms[(i, 2)]]))
    # the mesh's nominal stress, and the force of the real specimen under it (the same stress on the
    # true cross-section: exact for the homogeneous state of frictionless platens)
    w.eq("stress", "fTop/meshArea")
    w.eq("force", "stress*area")
    w.eq("strain", f"displacement/{lit(spec.height)}")
    cx, cy = portable.total(X[:, 0]) / N, portable.total(X[:, 1]) / N
    mid = [i for i in range(N) if i not in face and math.hypot(X[i, 0] - cx, X[i, 1] - cy) > 1e-12]
    terms = [f"{num(X[i, 0] - cx)}*ux{i} + {num(X[i, 1] - cy)}*uy{i}" for i in mid if free[(i, 0)]]
    den = sum((X[i, 0] - cx) ** 2 + (X[i, 1] - cy) ** 2 for i in mid if free[(i, 0)])
    w.eq("lateralStrain", f"({' + '.join(terms)})/{lit(den)}" if terms else "0")
    return w.text(experiment=COMPRESSION_EXPERIMENT, info=(
        f"<p>A {spec.shape} specimen ({spec.width * 1e3:g} mm x {spec.height * 1e3:g} mm, {N} nodes, "
        f"{len(spec.tets)} tetrahedra of a gmsh mesh) between rigid {'bonded' if spec.bonded else 'frictionless'} "
        "platens. The bottom nodes rest on the fixed platen, the top nodes follow the upper platen, whose displacement "
        "<code>dRef</code> (positive compresses) passes a critically damped filter of cut-off <code>fCrit</code>. "
        f"Body law: {type(spec.law).__name__} on the tetrahedral network (the grasp bodies' law). Outputs: the platen "
        "force, the nominal strain and stress, and the lateral strain.</p>\n<p>Generated by "
        "orchestrator/model/modelgen.py; regenerate with <code>softgrasp build-fmus</code>, never edit.</p>"))


# ----------------------------------------------------------------------------- grasp body

@dataclass(frozen=True)
class GraspBodySpec:
    """What a grasp-body model is generated from (SI units).

    ``contact_facets[f]`` lists the surface facets (rows of ``surface_faces``) that fingertip f may
    touch: the facets near its closing path (see :func:`orchestrator.sim.body.contact_candidates`).
    Restricting the candidates keeps the generated code lean (rumoca's cost grows quickly with the
    equation count). ``table_nodes`` are the nodes that may touch the table (near the bottom at rest).
    ``network`` holds the rest positions (object frame with the table at z = z_table), the edges and
    the lumped volumes; ``law`` the body law (its structure; its parameter values are the defaults).
    """

    model_name: str
    network: Network
    tets: np.ndarray             # (M, 4)
    surface_faces: np.ndarray    # (F, 3) outward
    contact_facets: tuple[tuple[int, ...], ...]  # per finger
    table_nodes: tuple[int, ...]
    law: Law
    finger_starts: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 3  # default initial centres
    z_table: float = 0.0
    #: a shared body (facet candidates of several grasps, :func:`orchestrator.sim.body.body_spec`): a centre
    #: behind a facet's plane counts over that facet only when it is less than R behind it (see _emit_contact)
    far_side_guard: bool = False

    @property
    def nodes(self) -> np.ndarray:
        return self.network.nodes


_GROUP_HEADINGS = {"material": "material of the object and numerics of the body", "fingertips": "fingertips and contact law",
                   "table": "table"}


class _Body:
    """The generated grasp body while it is written: the writer, the mesh in literals, and the
    external force terms collected per node and axis (fingers and table act on nodes)."""

    def __init__(self, spec: GraspBodySpec):
        self.spec = spec
        self.net = spec.network
        self.X = self.net.nodes
        self.faces = np.asarray(spec.surface_faces)
        self.vol = self.net.node_volume
        self.ext: dict[tuple[int, int], list[str]] = {}      # external force terms (fingers, table)
        self.node_terms: dict[tuple[int, int], list[str]] = {(i, a): [] for i in range(len(self.X)) for a in range(3)}
        self.ext_nodes: list[int] = []
        self.w = ModelWriter(spec.model_name, f"Deformable body ({len(self.X)} nodes, {len(spec.tets)} tetrahedra, "
                             f"{type(spec.law).__name__}) grasped by three hemispherical fingertips on a table",
                             GENERATOR_VERSION)
        self.law = _Law(self.w, spec.law, TetNetwork.from_arrays(self.X, spec.tets), self.net.edges, self.diff, self.vdiff)

    def p(self, i: int, a: int) -> str:
        """Position of node i along axis a: rest literal plus displacement state."""
        return f"({lit(self.X[i, a])} + u{AXES[a]}{i})"

    @staticmethod
    def v(i: int, a: int) -> str:
        return f"v{AXES[a]}{i}"

    def diff(self, i: int, j: int, a: int) -> str:
        """x_j - x_i along a, as (X_j - X_i) + (u_j - u_i)."""
        rest = self.X[j, a] - self.X[i, a]
        du = f"(u{AXES[a]}{j} - u{AXES[a]}{i})"
        return f"({num(rest)} + {du})" if rest != 0 else du

    @staticmethod
    def vdiff(i: int, j: int, a: int) -> str:
        return f"(v{AXES[a]}{j} - v{AXES[a]}{i})"

    def add_ext(self, i: int, a: int, term: str) -> None:
        self.ext.setdefault((i, a), []).append(term)


def grasp_body_model(spec: GraspBodySpec) -> str:
    """Modelica text of a tetrahedral deformable body held by three hemispherical fingertips on a table.

    Physics (SI): node masses lumped from density and tetrahedron volumes, inertia scaled by
    ``massScale`` for quasi-static relaxation while gravity acts on the true mass; the body law of
    ``spec.law`` on the tetrahedral network (see the module docstring), with Kelvin-Voigt edge
    dampers of damping ratio ``zetaEdge`` (relative motion only, so a falling body is not slowed);
    a rigid table at height ``zTable`` (input) with penalty contact and regularised Coulomb
    friction on the bottom nodes; three rigid hemispherical fingertips whose centres follow the
    inputs ``c{f}{x,y,z}Ref`` through a critically damped filter. Each fingertip contacts the surface
    facets of its candidate set: per facet the closest point to the sphere's centre (barycentric
    coordinates clamped to the facet, so edges and vertices push too) and the penetration
    R - distance; a soft maximum over the facets (weights (p/deltaRamp)^4) gives the penetration and
    normal that feed the contact law of eq. 4 once per finger (a point contact, as in the paper), with
    stick/slip friction (eqs. 9-10) in rate form on a tangential deformation state ``w{f}``. The
    finger's force is spread on the facet nodes by the same weights times the barycentric coordinates.

    rumoca 0.9.20 constraints honoured here: parameters bound to other parameters are frozen at
    their defaults (so derived quantities are variables); function arguments are plain variables,
    parameters or literals; der() appears only in its own equation (rates are variables); no
    arrays. The sections are written by one emitter each, in this order.
    """
    b = _Body(spec)
    _emit_parameters(b)
    _emit_derived(b)
    _emit_inputs(b)
    _emit_fingertips(b)
    _emit_node_states(b)
    for f, facets in enumerate(spec.contact_facets):
        _emit_contact(b, f, facets)
    _emit_table(b)
    b.law.emit(b.node_terms, "cScale", b.vol, b.net.edge_volume)
    _emit_node_dynamics(b)
    _emit_object_outputs(b)
    return b.w.text(experiment=GRASP_BODY_EXPERIMENT, info=(
        f"<p>A tetrahedral deformable body ({len(b.X)} nodes, {len(spec.tets)} tetrahedra, law "
        f"{type(spec.law).__name__}) on a table, grasped by three rigid hemispherical fingertips whose centres follow "
        "the inputs <code>c{f}{x,y,z}Ref</code> through a critically damped filter. Each fingertip contacts the surface "
        "facets near its closing path; the facet penetrations feed the contact law of Zaidi et al. 2020 (eqs. 4-8, "
        "<code>Functions.normalForce</code>) once per finger, with stick/slip friction in rate form (eqs. 9-10). Inertia "
        "is scaled by <code>massScale</code> for quasi-static relaxation; gravity acts on the true mass. Outputs per "
        "finger: force, normal and tangential force, penetration, slip; for the object: centre of mass, net force and "
        "torque, kinetic energy.</p>\n<p>Generated by orchestrator/model/modelgen.py for one mesh and grasp; never "
        "edit.</p>"))


def _output(w: ModelWriter, stem: str, f: int | None = None, ax: str | None = None, binding: str | None = None) -> None:
    """Declare one output of the grasp-body interface (name, unit and description from it)."""
    port = GRASP_BODY_OUTPUTS[stem]
    w.decl(port.name(f, ax), prefix="output", unit=port.unit, doc=port.doc(f, ax), binding=binding)


def _emit_parameters(b: _Body) -> None:
    b.w.comment(_GROUP_HEADINGS["material"])
    for v in law_parameters(b.spec.law):
        b.w.param(v)
    group = "material"
    for v in GRASP_BODY_PARAMETERS:
        if v.group != group:
            group = v.group
            b.w.comment(_GROUP_HEADINGS[group])
        b.w.param(v)
    for f in range(3):
        for a, ax in enumerate(AXES):
            b.w.declarations.append(f"  parameter Real {fingertip_start(f, ax)}(unit = \"m\") = "
                                    f"{lit(b.spec.finger_starts[f][a])} \"Initial centre of fingertip {f + 1}, {ax}\";")


def _emit_derived(b: _Body) -> None:
    w = b.w
    w.comment("derived quantities (variables: see the docstring of modelgen.grasp_body_model)")
    w.decl("Psi", unit="Pa", binding="Functions.effectiveModulus(E1, nu1, E, nu)", doc="eq. 7")
    w.decl("K", binding="Functions.contactStiffness(Psi, R)", doc="eq. 6, N/m^n")
    w.decl("C", unit="N.s/m", binding="Functions.contactDamping(R, gamma)", doc="eq. 8")
    w.decl("omega", unit="rad/s", binding=f"2*{PI}*fCrit")
    b.law.derived()
    w.decl("cScale", binding="2*zetaEdge*sqrt(E*rho*massScale)",
           doc="edge damping c_e = cScale*sqrt(V_e/L0_e^2*(V_i + V_j)/4)")
    _output(w, "mass", binding=f"rho*{lit(portable.total(b.vol))}")


def _emit_inputs(b: _Body) -> None:
    w = b.w
    w.decl(TABLE_HEIGHT, prefix="input", unit="m", start=lit(b.spec.z_table), doc="Table height (lower it to take the table away)")
    for f in range(3):
        for a, ax in enumerate(AXES):
            w.decl(fingertip_command(f, ax), prefix="input", unit="m", start=lit(b.spec.finger_starts[f][a]),
                   doc=f"Commanded centre of fingertip {f + 1}, {ax}")


def _emit_fingertips(b: _Body) -> None:
    """Fingertip centres: the commanded centres through a critically damped filter (states dc, cv)."""
    w = b.w
    for f in range(3):
        for ax in AXES:
            w.state(f"dc{f}{ax}", "m", f"Displacement of fingertip {f + 1} from its initial centre")
            w.state(f"cv{f}{ax}", "m/s")
            _output(w, "c", f, ax)
            w.state(f"w{f}{ax}", "m", f"Tangential deformation of contact {f + 1}")
            w.decl(f"wr{f}{ax}", unit="m/s", doc=f"Rate of w{f}{ax}")
    for f in range(3):
        for ax in AXES:
            w.eq(out("c", f, ax), f"{fingertip_start(f, ax)} + dc{f}{ax}")
            w.der(f"dc{f}{ax}", f"cv{f}{ax}")
            w.der(f"cv{f}{ax}", f"omega^2*({fingertip_command(f, ax)} - {out('c', f, ax)}) - 2*omega*cv{f}{ax}")


def _emit_node_states(b: _Body) -> None:
    for i in range(len(b.X)):
        for ax in AXES:
            b.w.state(f"u{ax}{i}", "m")
            b.w.state(f"v{ax}{i}", "m/s")


def _emit_contact(b: _Body, f: int, facets: tuple[int, ...]) -> None:
    """Fingertip f against its candidate facets: per facet the clamped closest point, penetration
    and weight; the soft maximum over the facets; the normal force (eq. 4), stick/slip friction in
    rate form (eqs. 9-10) and the force spread on the facet nodes."""
    w, p, v = b.w, b.p, b.v
    # the finger's output names (orchestrator.model.interface), used in the equations below
    P = {stem: out(stem, f) for stem in ("fn", "ft", "ftTrial", "delta", "deltaDot", "slipping", "nContact", "slipRate")}
    V = {stem: {ax: out(stem, f, ax) for ax in AXES} for stem in ("n", "c", "f")}
    g = f"F{f}"
    wsum, dsum = [], []
    nsum = {a: [] for a in range(3)}
    vsum = {a: [] for a in range(3)}
    for t in facets:
        a_, b_, c_ = (int(x) for x in b.faces[t])
        q = f"f{f}t{t}"
        for ax in AXES:
            w.decl(f"{q}n{ax}", doc=f"unit normal of facet {t}")
        w.decl(f"{q}d", unit="m", doc=f"distance of fingertip {f + 1} centre above facet {t}")
        for m in range(3):
            w.decl(f"{q}l{m}", doc="barycentric coordinate {m} of the centre's projection".format(m=m))
        w.decl(f"{q}w", doc="contact weight")
        e1 = [f"({p(b_, k)} - {p(a_, k)})" for k in range(3)]
        e2 = [f"({p(c_, k)} - {p(a_, k)})" for k in range(3)]
        r = [f"({V['c'][AXES[k]]} - {p(a_, k)})" for k in range(3)]
        cross = [f"({e1[1]}*{e2[2]} - {e1[2]}*{e2[1]})", f"({e1[2]}*{e2[0]} - {e1[0]}*{e2[2]})",
                 f"({e1[0]}*{e2[1]} - {e1[1]}*{e2[0]})"]
        norm = "sqrt(" + " + ".join(f"{c}^2" for c in cross) + ")"
        for k, ax in enumerate(AXES):
            w.eq(f"{q}n{ax}", f"{cross[k]}/{norm}")
        w.eq(f"{q}d", " + ".join(f"{q}n{AXES[k]}*{r[k]}" for k in range(3)))
        d00 = " + ".join(f"{e1[k]}^2" for k in range(3))
        d11 = " + ".join(f"{e2[k]}^2" for k in range(3))
        d01 = " + ".join(f"{e1[k]}*{e2[k]}" for k in range(3))
        d20 = " + ".join(f"{r[k]}*{e1[k]}" for k in range(3))
        d21 = " + ".join(f"{r[k]}*{e2[k]}" for k in range(3))
        den = f"(({d00})*({d11}) - ({d01})^2)"
        w.eq(f"{q}l1", f"(({d11})*({d20}) - ({d01})*({d21}))/{den}")
        w.eq(f"{q}l2", f"(({d00})*({d21}) - ({d01})*({d20}))/{den}")
        w.eq(f"{q}l0", f"1 - {q}l1 - {q}l2")
        # closest point of the facet to the centre: barycentric coordinates clamped to the facet
        # (exact inside the facet and along its edges' normals; close to it near obtuse corners),
        # so edges and vertices push as well as faces
        lam = [f"max(0, {q}l{m})" for m in range(3)]
        lsum = f"({' + '.join(lam)})"
        for k, ax in enumerate(AXES):
            w.decl(f"{q}r{ax}", unit="m", doc=f"centre minus closest point of facet {t}")
            qk = " + ".join(f"{lam[m]}*{p(node, k)}" for m, node in enumerate((a_, b_, c_)))
            w.eq(f"{q}r{ax}", f"{V['c'][ax]} - ({qk})/{lsum}")
        w.decl(f"{q}s", doc="1 when the centre is outside the facet plane, else -1")
        w.decl(f"{q}p", unit="m", doc=f"penetration of fingertip {f + 1} through facet {t}")
        w.eq(f"{q}s", f"noEvent(if {q}d >= 0 then 1 else -1)")
        dist = f"sqrt({q}rx^2 + {q}ry^2 + {q}rz^2)"
        w.eq(f"{q}p", f"R - {q}s*{dist}")
        # soft maximum over the facets: weight (p/deltaRamp)^4 for a penetrating facet. A centre
        # behind the facet's plane counts only over the facet itself: beside it (a neighbouring
        # facet of a concave region, the far side of a convex edge) the plane says nothing about
        # the body, and R + distance would be a false, huge penetration.
        # A shared body (far_side_guard) also lists facets near other grasps' paths, on any side of the body:
        # a centre more than R behind such a facet's plane is on the far side of the body (its penetration
        # would be R + the body's thickness), never a contact. The guard is written only into shared bodies,
        # so the text (and the hash) of every single-grasp body stays as it was.
        behind = f"min({q}l0, min({q}l1, {q}l2)) >= 0"
        if b.spec.far_side_guard:
            behind = f"({behind} and {q}d > -R)"
        w.eq(f"{q}w", f"noEvent(if {q}p > 0 and ({q}d >= 0 or {behind}) then ({q}p/deltaRamp)^4 else 0)")
        wsum.append(f"{q}w")
        dsum.append(f"{q}w*{q}p")
        for k in range(3):
            nsum[k].append(f"{q}w*{q}s*{q}r{AXES[k]}/max({dist}, 1e-12)")
            vsum[k].append(f"{q}w*(" + " + ".join(f"{lam[m]}*{v(node, k)}" for m, node in enumerate((a_, b_, c_)))
                           + f")/{lsum}")
    w.decl(f"{g}W", doc=f"sum of facet weights of contact {f + 1}")
    for ax in AXES:
        _output(w, "n", f, ax)
        w.decl(f"vs{f}{ax}", unit="m/s", doc=f"surface velocity under fingertip {f + 1}")
        w.decl(f"vt{f}{ax}", unit="m/s", doc=f"tangential sliding velocity of fingertip {f + 1}")
        w.decl(f"tr{f}{ax}", unit="N", doc=f"stick force on fingertip {f + 1}")
        _output(w, "f", f, ax)
    for stem in ("delta", "deltaDot", "fn", "ftTrial", "ft", "slipping", "nContact", "slipRate"):
        _output(w, stem, f)
    w.decl(f"wn{f}", unit="m", doc=f"magnitude of w{f}")
    w.eq(f"{g}W", " + ".join(wsum) if wsum else "0")
    on = f"{g}W > 1e-12"
    nraw = [f"({' + '.join(nsum[k]) if nsum[k] else '0'})" for k in range(3)]
    nnorm = "max(1e-12, sqrt(" + " + ".join(f"{x}^2" for x in nraw) + "))"
    for k, ax in enumerate(AXES):
        w.eq(f"{V['n'][ax]}", f"noEvent(if {on} then {nraw[k]}/{nnorm} else 0)")
        w.eq(f"vs{f}{ax}", f"noEvent(if {on} then ({' + '.join(vsum[k]) if vsum[k] else '0'})/{g}W else 0)")
    w.eq(f"{P['delta']}", f"noEvent(if {on} then ({' + '.join(dsum) if dsum else '0'})/{g}W else 0)")
    rel = [f"(cv{f}{AXES[k]} - vs{f}{AXES[k]})" for k in range(3)]
    vn = " + ".join(f"{V['n'][AXES[k]]}*{rel[k]}" for k in range(3))
    w.eq(f"{P['deltaDot']}", f"-({vn})")
    for k, ax in enumerate(AXES):
        w.eq(f"vt{f}{ax}", f"{rel[k]} - ({vn})*{V['n'][ax]}")
    w.eq(f"{P['fn']}", f"Functions.normalForce({P['delta']}, {P['deltaDot']}, K, C, n)")
    wv = [f"w{f}{ax}" for ax in AXES]
    w.eq(f"wn{f}", "sqrt(" + " + ".join(f"{x}^2" for x in wv) + ")")
    wdotv = " + ".join(f"{wv[k]}*vt{f}{AXES[k]}" for k in range(3))
    at_limit = f"kt*wn{f} >= mu*{P['fn']}*(1 - 1e-4)"
    # slip rate: the part of the sliding that would stretch w beyond mu*fn/kt, plus a return term
    w.eq(f"{P['slipRate']}", f"noEvent(if {at_limit} and wn{f} > 0 then max(0, ({wdotv})/wn{f}) + max(0, kt*wn{f} - "
                         f"mu*{P['fn']})/(kt*tauRelax) else 0)")
    wn = " + ".join(f"{wv[k]}*{V['n'][AXES[k]]}" for k in range(3))
    for k, ax in enumerate(AXES):
        w.der(f"w{f}{ax}", f"wr{f}{ax}")
        w.eq(f"wr{f}{ax}", f"noEvent(if {P['fn']} > 0 then vt{f}{ax} - {P['slipRate']}*w{f}{ax}/max(wn{f}, 1e-15) - "
                           f"({wn})*{V['n'][ax]}/tauRelax else -w{f}{ax}/tauReset)")
        w.eq(f"tr{f}{ax}", f"-(kt*w{f}{ax} + ct*wr{f}{ax})")
    w.eq(f"{P['ftTrial']}", "sqrt(" + " + ".join(f"tr{f}{ax}^2" for ax in AXES) + ")")
    w.eq(f"{P['ft']}", f"min({P['ftTrial']}, mu*{P['fn']})")
    w.eq(f"{P['slipping']}", f"noEvent(if {P['fn']} > 0 and {at_limit} and sqrt(" + " + ".join(f"vt{f}{ax}^2" for ax in AXES)
         + ") > vSlip then 1 else 0)")
    w.eq(f"{P['nContact']}", " + ".join(f"noEvent(if {q}w > 0 then 1 else 0)" for q in (f'f{f}t{t}' for t in facets)) or "0")
    scale = f"noEvent(if {P['ftTrial']} > mu*{P['fn']} then mu*{P['fn']}/{P['ftTrial']} else 1)"
    for k, ax in enumerate(AXES):
        # force of the finger on the object: -(normal push on the finger + friction on the finger)
        w.eq(f"{V['f'][ax]}", f"-({P['fn']}*{V['n'][ax]} + tr{f}{ax}*{scale})")
    for t in facets:
        q = f"f{f}t{t}"
        lam = [f"max(0, {q}l{m})" for m in range(3)]
        lsum = " + ".join(lam)
        for m, node in enumerate(int(x) for x in b.faces[t]):
            for k, ax in enumerate(AXES):
                b.add_ext(node, k, f"noEvent(if {on} then {V['f'][ax]}*{q}w/{g}W*{lam[m]}/({lsum}) else 0)")


def _emit_table(b: _Body) -> None:
    """Penalty contact (eq. 4's law with the table's constants) and regularised Coulomb friction on
    the nodes that may touch the table."""
    w, p, v = b.w, b.p, b.v
    for ax in AXES:
        _output(w, "fTable", None, ax)
    tab_terms = {k: [] for k in range(3)}
    for i in b.spec.table_nodes:
        w.decl(f"tp{i}", unit="m", doc=f"penetration of node {i} into the table")
        w.decl(f"tpr{i}", unit="m/s")
        w.decl(f"tn{i}", unit="N")
        w.eq(f"tp{i}", f"zTable - {p(i, 2)}")
        w.eq(f"tpr{i}", f"-{v(i, 2)}")
        w.eq(f"tn{i}", f"Functions.normalForce(tp{i}, tpr{i}, kTable, cTable, nTable)")
        speed = f"sqrt({v(i, 0)}^2 + {v(i, 1)}^2 + vTable^2)"
        for k in range(2):
            term = f"(-muTable*tn{i}*{v(i, k)}/{speed})"
            b.add_ext(i, k, term)
            tab_terms[k].append(term)
        b.add_ext(i, 2, f"tn{i}")
        tab_terms[2].append(f"tn{i}")
    for k, ax in enumerate(AXES):
        w.eq(f"fTable{ax}", " + ".join(tab_terms[k]) if tab_terms[k] else "0")


def _emit_node_dynamics(b: _Body) -> None:
    """Newton's law per node: the body law's and the external forces, scaled inertia, gravity on the
    true mass."""
    w, vol = b.w, b.vol
    b.ext_nodes = sorted({i for (i, _a) in b.ext})
    for i in b.ext_nodes:
        for ax in AXES:
            w.decl(f"fe{ax}{i}", unit="N", doc=f"external force on node {i}")
    for i in b.ext_nodes:
        for a, ax in enumerate(AXES):
            w.eq(f"fe{ax}{i}", sum_of(b.ext[(i, a)]) if b.ext.get((i, a)) else "0")
    for i in range(len(b.X)):
        for a, ax in enumerate(AXES):
            w.decl(f"fs{ax}{i}", unit="N", doc=f"force of the body law on node {i}")
    for i in range(len(b.X)):
        for a, ax in enumerate(AXES):
            w.eq(f"fs{ax}{i}", sum_of(b.node_terms[(i, a)]))
    for i in range(len(b.X)):
        for a, ax in enumerate(AXES):
            ext = f" + fe{ax}{i}" if i in b.ext_nodes else ""
            grav = " - g/massScale" if ax == "z" else ""
            w.der(f"u{ax}{i}", f"v{ax}{i}")
            w.der(f"v{ax}{i}", f"(fs{ax}{i}{ext})/(massScale*rho*{lit(vol[i])}){grav}")


def _emit_object_outputs(b: _Body) -> None:
    """Centre of mass and its velocity, net external force and torque, kinetic energy."""
    w, p, vol = b.w, b.p, b.vol
    N = len(b.X)
    mass_total = portable.total(vol)
    for ax in AXES:
        for stem in ("com", "vcom", "fNet", "tNet"):
            _output(w, stem, None, ax)
    _output(w, "kineticEnergy")
    for a, ax in enumerate(AXES):
        w.eq(f"com{ax}", "(" + " + ".join(f"{lit(vol[i])}*{p(i, a)}" for i in range(N)) + f")/{lit(mass_total)}")
        w.eq(f"vcom{ax}", "(" + " + ".join(f"{lit(vol[i])}*{b.v(i, a)}" for i in range(N)) + f")/{lit(mass_total)}")
        fsum = [f"fe{ax}{i}" for i in b.ext_nodes]
        grav = " - mass*g" if ax == "z" else ""
        w.eq(f"fNet{ax}", f"{' + '.join(fsum) if fsum else '0'}{grav}")
    for a, ax in enumerate(AXES):
        bb, c = (a + 1) % 3, (a + 2) % 3
        terms = [f"({p(i, bb)} - com{AXES[bb]})*fe{AXES[c]}{i} - ({p(i, c)} - com{AXES[c]})*fe{AXES[bb]}{i}"
                 for i in b.ext_nodes]
        w.eq(f"tNet{ax}", " + ".join(terms) if terms else "0")
    w.eq("kineticEnergy", "0.5*massScale*rho*(" + " + ".join(f"{lit(vol[i])}*(vx{i}^2 + vy{i}^2 + vz{i}^2)"
                                                               for i in range(N)) + ")")
