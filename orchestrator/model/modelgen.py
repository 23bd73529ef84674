"""Generate Modelica models of mass-spring bodies from tetrahedral meshes.

rumoca 0.9.20 cannot index through arrays (``x[edges[e, 1]]``), slice in equations, apply
per-element modifiers or run connect-based networks of this size, so the generator writes what it
compiles well: one scalar equation per node coordinate and per edge, with literal indices and
literal ``start`` values, calling the library's constitutive functions. The output is standard
Modelica (OpenModelica and Dymola read it too). Never edit generated files: change this module and
regenerate (``softgrasp build-fmus``); a test fails when a committed file is stale.

Kinematics are written as displacements ``u`` from the rest positions ``X0`` (parameters), so start
values are literal zeros and the rest geometry may depend on parameters (specimen dimensions).
Parameter declarations come from :mod:`orchestrator.model.interface`; the text is assembled by
:class:`orchestrator.model.modelica.ModelWriter`, one emitter per section of the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .interface import (AXES, COMPRESSION_PARAMETER, GRASP_BODY_OUTPUTS, GRASP_BODY_PARAMETERS, TABLE_HEIGHT,
                        fingertip_command, fingertip_start, out)
from .modelica import ModelWriter, lit, num, sum_of
from .network import Network, calibrate_alpha, lattice_box, square_to_disk

GENERATOR_VERSION = "3"
PI = "3.14159265358979323846"
#: the ``experiment`` annotations of the generated models (they become the FMUs' DefaultExperiment)
COMPRESSION_EXPERIMENT = "StartTime = 0, StopTime = 0.2, Interval = 0.001"
GRASP_BODY_EXPERIMENT = "StartTime = 0, StopTime = 1, Interval = 0.001"


@dataclass(frozen=True)
class Specimen:
    """A compression specimen: a unit-size lattice scaled by parameters (sx, sy, sz)."""

    model_name: str
    shape: str                   # "cube" or "cylinder"
    cells: tuple[int, int, int]
    network: Network             # unit specimen: width 1 (x, y in [-1/2, 1/2]), height 1 (z in [0, 1])
    alpha: float                 # calibration at the default dimensions


def compression_specimen(shape: str, cells: int = 3, width: float = 0.04, height: float = 0.04) -> Specimen:
    """Unit lattice of a cube (Kuhn tetrahedra) or a cylinder (the same lattice mapped onto a disk)."""
    nodes, tets = lattice_box((cells, cells, cells), (1.0, 1.0, 1.0))
    if shape == "cylinder":
        nodes[:, :2] = square_to_disk(2 * nodes[:, :2]) / 2
    elif shape != "cube":
        raise ValueError(f"unknown specimen shape {shape!r}")
    unit = Network.from_tets(nodes, tets)
    scaled = Network.from_tets(nodes * np.array([width, width, height]), tets)
    name = "CompressionTest" + shape.capitalize()
    alpha = calibrate_alpha(scaled, axes=(2,))  # loaded along z only
    if shape == "cylinder":
        # the mapped lattice is a polygonal prism a few % smaller than the cylinder: calibrate so the
        # platen force is that of a true cylinder of the given diameter with modulus E
        alpha *= (np.pi / 4) / unit.node_volume.sum()
    return Specimen(name, shape, (cells, cells, cells), unit, alpha)


def compression_test_model(spec: Specimen, width: float = 0.04, height: float = 0.04) -> str:
    """Modelica text of a frictionless-platen compression test on ``spec``.

    Bottom nodes (z = 0) rest on a fixed platen (z fixed, x and y free), top nodes (z = h) move with
    the upper platen, whose displacement ``dRef`` (positive compresses) is an input smoothed by a
    critically damped filter. Every other node is a point mass under its springs, mass-proportional
    damping and gravity. Outputs: platen force (positive in compression), displacement, nominal
    strain and stress, and the lateral strain (best-fit uniform radial expansion of all nodes).
    """
    net = spec.network
    X = net.nodes
    N, E = len(X), len(net.edges)
    bottom = set(np.flatnonzero(X[:, 2] < 1e-9).tolist())
    top = set(np.flatnonzero(X[:, 2] > 1 - 1e-9).tolist())
    area = "w^2" if spec.shape == "cube" else f"{PI}*w^2/4"
    dims = "side" if spec.shape == "cube" else "diameter"
    w = ModelWriter(spec.model_name, f"Rigid frictionless platen compressing a {spec.shape} specimen of the mass-spring "
                    f"foam ({N} nodes, {E} springs)", GENERATOR_VERSION)
    P = COMPRESSION_PARAMETER
    w.param(P["w"], width, doc=f"Specimen {dims}")
    w.param(P["h"], height)
    for name in ("E", "beta"):
        w.param(P[name])
    w.param(P["alpha"], spec.alpha)
    for name in ("rho", "d", "g", "fCrit"):
        w.param(P[name])
    w.decl("dRef", prefix="input", unit="m", start="0", doc="Prescribed platen displacement, positive compresses")
    w.decl("platen", unit="m", start="0", fixed=True, doc="Platen displacement (state)")
    w.decl("platenRate", unit="m/s", start="0", fixed=True, doc="Platen velocity (state)")
    for name, unit, doc in (("displacement", "m", "Platen displacement"), ("velocity", "m/s", "Platen velocity"),
                            ("force", "N", "Platen force, positive in compression"),
                            ("strain", "1", "Nominal strain displacement/h"), ("stress", "Pa", "Nominal stress force/area"),
                            ("lateralStrain", "1", "Best-fit uniform lateral strain of the specimen")):
        w.decl(name, prefix="output", unit=unit, doc=doc)
    # Derived quantities are variables, not parameters: rumoca 0.9.20 evaluates a parameter bound
    # to other parameters once, at their defaults, so setting w, h, E or rho would not reach it.
    w.decl("area", unit="m2", binding=area, doc="Cross-section")
    w.decl("vs", unit="m3", binding="w*w*h", doc="Volume scale of the unit lattice")
    w.decl("ms", unit="kg", binding="rho*vs", doc="Mass scale of the unit lattice")
    moving = {}
    for i in range(N):
        for a, ax in enumerate(AXES):
            if ax == "z" and i in bottom:
                moving[(i, a)] = None  # fixed: u = 0
            elif ax == "z" and i in top:
                moving[(i, a)] = "top"
            else:
                moving[(i, a)] = "free"
                w.state(f"u{ax}{i}", "m")
                w.state(f"v{ax}{i}", "m/s")
    for e in range(E):
        w.decl(f"L0_{e}", unit="m", doc=f"Rest length of spring {e}")
        w.decl(f"k{e}", unit="N/m", doc=f"Stiffness of spring {e}")
        w.decl(f"L{e}", unit="m", doc=f"Length of spring {e}")
        w.decl(f"t{e}", unit="N/m", doc=f"Tension per length of spring {e}")
    w.decl("fTop", unit="N", doc="Sum of spring forces on the top nodes along z")

    def rest(i: int, a: int) -> str:
        return f"{num(X[i, a])}*{'h' if a == 2 else 'w'}"

    def pos(i: int, a: int) -> str:
        kind = moving[(i, a)]
        if kind is None:
            return rest(i, a)
        if kind == "top":
            return f"({rest(i, a)} - platen)"
        return f"({rest(i, a)} + u{AXES[a]}{i})"

    w.der("platen", "platenRate")
    w.der("platenRate", f"(2*{PI}*fCrit)^2*(dRef - platen) - 2*(2*{PI}*fCrit)*platenRate")
    w.eq("displacement", "platen")
    w.eq("velocity", "platenRate")
    node_terms: dict[tuple[int, int], list[str]] = {(i, a): [] for i in range(N) for a in range(3)}
    for e, (i, j) in enumerate(net.edges):
        d0 = X[j] - X[i]
        w.eq(f"L0_{e}", f"sqrt(({num(d0[0])}*w)^2 + ({num(d0[1])}*w)^2 + ({num(d0[2])}*h)^2)")
        w.eq(f"k{e}", f"alpha*E*{lit(net.edge_volume[e])}*vs/L0_{e}^2")
        dx = [f"({pos(j, a)} - {pos(i, a)})" for a in range(3)]
        w.eq(f"L{e}", "sqrt(" + " + ".join(f"{d}^2" for d in dx) + ")")
        w.eq(f"t{e}", f"Functions.edgeSpringForce(L{e}, L0_{e}, k{e}, beta)/L{e}")
        for a in range(3):
            node_terms[(i, a)].append(f"t{e}*{dx[a]}")
            node_terms[(j, a)].append(f"-t{e}*{dx[a]}")
    for i in range(N):
        for a, ax in enumerate(AXES):
            if moving[(i, a)] != "free":
                continue
            grav = " - g" if ax == "z" else ""
            w.der(f"u{ax}{i}", f"v{ax}{i}")
            w.der(f"v{ax}{i}", f"({sum_of(node_terms[(i, a)])})/(ms*{lit(net.node_volume[i])}) - d*v{ax}{i}{grav}")
    w.eq("fTop", sum_of([t for i in sorted(top) for t in node_terms[(i, 2)]]))
    w.eq("force", "fTop")
    w.eq("strain", "displacement/h")
    w.eq("stress", "force/area")
    # lateral strain: least-squares uniform expansion of x, y about the axis, over all nodes with free x, y
    terms = [f"{num(X[i, 0])}*ux{i} + {num(X[i, 1])}*uy{i}" for i in range(N) if np.hypot(X[i, 0], X[i, 1]) > 1e-12]
    den = sum(X[i, 0] ** 2 + X[i, 1] ** 2 for i in range(N))
    w.eq("lateralStrain", f"({' + '.join(terms)})/({lit(den)}*w)")
    return w.text(experiment=COMPRESSION_EXPERIMENT, info=(
        f"<p>A {spec.shape} specimen of the mass-spring foam ({N} nodes, {E} edge springs on a {spec.cells[0]}x"
        f"{spec.cells[1]}x{spec.cells[2]} lattice of Kuhn tetrahedra{', mapped onto a disk' if spec.shape == 'cylinder' else ''}) "
        "between rigid frictionless platens. The bottom nodes rest on the fixed platen (z fixed, x and y free), the top "
        "nodes follow the upper platen, whose displacement <code>dRef</code> (positive compresses) passes a critically "
        "damped filter of cut-off <code>fCrit</code>. Edge law: <code>Functions.edgeSpringForce</code> with "
        "k<sub>e</sub> = &alpha; E V<sub>e</sub>/L<sub>0</sub><sup>2</sup>. Outputs: the platen force, the nominal "
        "strain and stress, and the best-fit uniform lateral strain.</p>\n<p>Generated by orchestrator/model/modelgen.py; "
        "regenerate with <code>softgrasp build-fmus</code>, never edit.</p>"))


# ----------------------------------------------------------------------------- grasp body

@dataclass(frozen=True)
class GraspBodySpec:
    """What a grasp-body model is generated from (SI units).

    ``contact_facets[f]`` lists the surface facets (rows of ``surface_faces``) that fingertip f may
    touch: the facets near its closing path (see :func:`orchestrator.sim.body.contact_candidates`).
    Restricting the candidates keeps the generated code lean (rumoca's cost grows quickly with the
    equation count); the closing checks that no contact reaches the border of its candidate set.
    ``table_nodes`` are the nodes that may touch the table (near the bottom at rest). ``network``
    is the mass-spring network of ``nodes`` and ``tets`` (built once, by the caller).
    """

    model_name: str
    network: Network             # rest positions (object frame with the table at z = z_table), edges, volumes
    tets: np.ndarray             # (M, 4)
    surface_faces: np.ndarray    # (F, 3) outward
    contact_facets: tuple[tuple[int, ...], ...]  # per finger
    table_nodes: tuple[int, ...]
    alpha: float                 # network calibration (network.calibrate_alpha)
    finger_starts: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 3  # default initial centres
    z_table: float = 0.0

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
        self.node_terms: dict[tuple[int, int], list[str]] = {}  # spring force terms
        self.ext_nodes: list[int] = []
        self.w = ModelWriter(spec.model_name, f"Mass-spring body ({len(self.X)} nodes, {len(self.net.edges)} springs) "
                             "grasped by three hemispherical fingertips on a table", GENERATOR_VERSION)

    def p(self, i: int, a: int) -> str:
        """Position of node i along axis a: rest literal plus displacement state."""
        return f"({lit(self.X[i, a])} + u{AXES[a]}{i})"

    @staticmethod
    def v(i: int, a: int) -> str:
        return f"v{AXES[a]}{i}"

    def add_ext(self, i: int, a: int, term: str) -> None:
        self.ext.setdefault((i, a), []).append(term)


def grasp_body_model(spec: GraspBodySpec) -> str:
    """Modelica text of a tetrahedral mass-spring body held by three hemispherical fingertips on a table.

    Physics (SI): node masses lumped from density and tetrahedron volumes, inertia scaled by
    ``massScale`` for quasi-static relaxation while gravity acts on the true mass; nonlinear edge
    springs (``Functions.edgeSpringForce``) with Kelvin-Voigt edge dampers of damping ratio
    ``zetaEdge`` (relative motion only, so a falling body is not slowed); a rigid table at height
    ``zTable`` (input) with penalty contact and regularised Coulomb friction on the bottom nodes;
    three rigid hemispherical fingertips whose centres follow the inputs ``c{f}{x,y,z}Ref`` through a
    critically damped filter. Each fingertip contacts the surface facets of its candidate set: per
    facet the closest point to the sphere's centre (barycentric coordinates clamped to the facet, so
    edges and vertices push too) and the penetration R - distance; a soft maximum over the facets
    (weights (p/deltaRamp)^4) gives the penetration and normal that feed the contact law of eq. 4
    once per finger (a point contact, as in the paper),
    with stick/slip friction (eqs. 9-10) in rate form on a tangential deformation state ``w{f}``.
    The finger's force is spread on the facet nodes by the same weights times the barycentric
    coordinates.

    rumoca 0.9.20 constraints honoured here: parameters bound to other parameters are frozen at
    their defaults (so derived quantities are variables, or factored out of per-edge literals: the
    spring law is linear in its stiffness, k_e = alpha*E*(V_e/L0^2)); function arguments are plain
    variables, parameters or literals; der() appears only in its own equation (rates are variables);
    no arrays. The sections are written by one emitter each, in this order.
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
    _emit_springs(b)
    _emit_node_dynamics(b)
    _emit_object_outputs(b)
    return b.w.text(experiment=GRASP_BODY_EXPERIMENT, info=(
        f"<p>A tetrahedral mass-spring body ({len(b.X)} nodes, {len(b.net.edges)} edge springs) on a table, grasped by three "
        "rigid hemispherical fingertips whose centres follow the inputs <code>c{f}{x,y,z}Ref</code> through a critically "
        "damped filter. Each fingertip contacts the surface facets near its closing path; the facet penetrations feed the "
        "contact law of Zaidi et al. 2020 (eqs. 4-8, <code>Functions.normalForce</code>) once per finger, with "
        "stick/slip friction in rate form (eqs. 9-10). Inertia is scaled by <code>massScale</code> for quasi-static "
        "relaxation; gravity acts on the true mass. Outputs per finger: force, normal and tangential force, "
        "penetration, slip; for the object: centre of mass, net force and torque, kinetic energy.</p>\n<p>Generated by "
        "orchestrator/model/modelgen.py for one mesh and grasp; never edit.</p>"))


def _output(w: ModelWriter, stem: str, f: int | None = None, ax: str | None = None, binding: str | None = None) -> None:
    """Declare one output of the grasp-body interface (name, unit and description from it)."""
    port = GRASP_BODY_OUTPUTS[stem]
    w.decl(port.name(f, ax), prefix="output", unit=port.unit, doc=port.doc(f, ax), binding=binding)


def _emit_parameters(b: _Body) -> None:
    group = None
    for v in GRASP_BODY_PARAMETERS:
        if v.group != group:
            group = v.group
            b.w.comment(_GROUP_HEADINGS[group])
        b.w.param(v, b.spec.alpha if v.name == "alpha" else None)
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
    w.decl("kScale", unit="Pa", binding="alpha*E", doc="edge stiffness k_e = kScale*V_e/L0_e^2")
    w.decl("cScale", binding="2*zetaEdge*sqrt(alpha*E*rho*massScale)",
           doc="edge damping c_e = cScale*sqrt(V_e/L0_e^2*(V_i + V_j)/4)")
    _output(w, "mass", binding=f"rho*{lit(float(b.vol.sum()))}")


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
    for e in range(len(b.net.edges)):
        b.w.decl(f"L{e}", unit="m")
        b.w.decl(f"t{e}", unit="N/m")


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
        w.eq(f"{q}w", f"noEvent(if {q}p > 0 and ({q}d >= 0 or min({q}l0, min({q}l1, {q}l2)) >= 0) then "
                      f"({q}p/deltaRamp)^4 else 0)")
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


def _emit_springs(b: _Body) -> None:
    """Edge tensions: the nonlinear spring law plus a Kelvin-Voigt damper on the edge's stretch rate."""
    w, p, v, net, vol = b.w, b.p, b.v, b.net, b.vol
    L0 = net.rest_lengths
    kunit = net.edge_volume / L0**2
    b.node_terms = {(i, a): [] for i in range(len(b.X)) for a in range(3)}
    for e, (i, j) in enumerate(net.edges):
        dx = [f"({p(j, a)} - {p(i, a)})" for a in range(3)]
        dv = [f"({v(j, a)} - {v(i, a)})" for a in range(3)]
        w.eq(f"L{e}", "sqrt(" + " + ".join(f"{d}^2" for d in dx) + ")")
        rate = " + ".join(f"{dx[a]}*{dv[a]}" for a in range(3))
        cfac = math.sqrt(kunit[e] * (vol[i] + vol[j]) / 4)
        w.eq(f"t{e}", f"(kScale*Functions.edgeSpringForce(L{e}, {lit(L0[e])}, {lit(kunit[e])}, beta) + "
                      f"cScale*{lit(cfac)}*({rate})/L{e})/L{e}")
        for a in range(3):
            b.node_terms[(i, a)].append(f"t{e}*{dx[a]}")
            b.node_terms[(j, a)].append(f"-t{e}*{dx[a]}")


def _emit_node_dynamics(b: _Body) -> None:
    """Newton's law per node: springs + external forces, scaled inertia, gravity on the true mass."""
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
            terms = list(b.node_terms[(i, a)])
            if i in b.ext_nodes:
                terms.append(f"fe{ax}{i}")
            grav = " - g/massScale" if ax == "z" else ""
            w.der(f"u{ax}{i}", f"v{ax}{i}")
            w.der(f"v{ax}{i}", f"({sum_of(terms)})/(massScale*rho*{lit(vol[i])}){grav}")


def _emit_object_outputs(b: _Body) -> None:
    """Centre of mass and its velocity, net external force and torque, kinetic energy."""
    w, p, vol = b.w, b.p, b.vol
    N = len(b.X)
    mass_total = float(vol.sum())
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
