"""Quasi-static grasp closing: the paper's iterative closing on static equilibria found by Newton.

The thresholds of :func:`orchestrator.sim.closing.close_grasp` are static equilibria: the paper's
closing advances the fingers by an increment, lets the object settle and checks whether the grasp
holds the weight. The dynamic path settles each increment by integrating the mass-scaled body
(dynamic relaxation: the CS FMU's explicit RK45 against stiff springs, in pseudo-time). This module
settles each increment directly: it solves the body's static force balance with Newton's method on
the *same* FMU, through its Model Exchange interface, and runs the same closing logic on the static
states. It has no time; its trace is numbered by static equilibrium. SI units throughout (m, N).

**Static problem.** The ME state vector is ordered as the ModelStructure's
ContinuousStateDerivative elements; the states are recognised by name: fingertip filters ``dc``/``cv``
(``dc{f}{ax}``, ``cv{f}{ax}``), tangential deformations ``w{f}{ax}``, node displacements
``u{ax}{i}`` and velocities ``v{ax}{i}``. A static state has ``v = 0``, ``cv = 0`` and the filter at
its command (``dc = cRef - c0``, so ``der(cv) = 0``). The unknowns are the node displacements ``u``
(3N); the residual is the node force balance ``r_i = der(v_i) * m_i`` (N: internal forces of the
material law, contacts, table and gravity), with ``m_i`` the FMU's node masses (``massScale * rho *
V_i`` from the mesh's lumped volumes, checked against the FMU's kinetic energy, else identified from
it). Nothing of the material law is written here: the residual is whatever the FMU computes, so a
change of the law (springs, a tetrahedral hyperelastic law) needs no change of this module as long as
these states keep their names and the law couples only nodes of a common tetrahedron (the
Jacobian's pattern). With ``v = 0`` the dampers, the contact damping ``C*deltaDot``, the table
damping and the table's regularised friction all vanish, as in a settled dynamic state: the table
carries no tangential force at rest. ``massScale`` cancels exactly.

**Friction** is incremental (backward Euler on the model's rate law: a return mapping). Over one
load step from the last equilibrium (u0, w0, c0) to new fingertip centres c, a contact's tangential
deformation follows the relative tangential motion of fingertip and surface::

    w_trial(u) = P_n(u) [ w0 + (c - c0) - (x_s(u) - x_s(u0)) ]

with ``n(u)`` the contact normal, ``x_s`` the surface point under the fingertip (the facet-weighted
barycentric interpolation that defines the model's ``vs{f}``) and ``P_n`` the projection on the
tangent plane (the model's ``(w.n) n / tauRelax`` term keeps ``w`` tangent); a contact that starts
in the step counts the surface's motion only. The FMU evaluates the stick force ``-kt*w_trial`` and
saturates it at ``mu*fn`` itself (its ``scale`` factor), so the residual is the return-mapped force
for any trial: stick or slip is decided per contact by the model's own test. The static instance
sets ``ct`` to :data:`STATIC_CT` (1e-12 N s/m, effectively 0: the FMU refuses ct <= 0, the interface's
convention for a coefficient with a unit): at ``v = 0`` the damper ``ct*wr`` only acts on inconsistent
trial states, and 1e-12 N s/m of it is far below the residual tolerance. After
convergence the stored state is ``w = w_trial`` when ``kt|w_trial| <= mu*fn`` (stick), else ``w`` on
the cone along ``w_trial`` (slip, slip length ``|w_trial| - |w|``); out of contact ``w = 0`` (the
model's reset). Such a state has ``der(w) = 0`` in the dynamic model too (checked with the dynamic
``ct`` restored, and by :func:`static_residual` on a fresh instance). The trial needs the contact
geometry as a function of ``u``: :class:`_ContactMirror` mirrors the model's facet contact geometry
(not its force law) in numpy, checked against the FMU's ``n{f}`` and ``delta{f}`` at every
equilibrium (a mismatch raises, and the dynamic path takes over).

**Newton.** The Jacobian dr/du comes from forward differences with column colouring: a greedy
distance-2 colouring (:func:`greedy_colouring`) of the node graph (nodes of a common tetrahedron,
plus a clique over the nodes of the facets near contact of each finger; a table node couples with
itself only). It is factorised by sparse LU and reused across iterations and load steps (chord
steps) until the residual falls by less than ``jacobian_rate`` per iteration or the contact
configuration changes; a backtracking line search, a cap on the node displacement per iteration, a
tiny Levenberg term, and sub-stepping of a load step whose Newton fails. Before the fingers touch
nothing resists the body's horizontal translations and its rotations (the table's friction
vanishes at rest, and the sphere and the lying cylinder rest on one or two nodes, an unstable
equilibrium): a fixture holds these five rigid modes (bordered system) until all fingers touch; its
reaction is reported.

**Phases** (close_grasp's logic, one function each): :meth:`_QuasiStaticClosing.settle` (the body
on the table), :meth:`~_QuasiStaticClosing.approach` (each finger's touching distance by bisection
on the FMU's ``fn{f} > 0``, the fingertips to just short of it, then to the dynamic closing's first
hold position: its overshoot, the fingertip filter's lag while approaching at ``touch_speed``,
emulated exactly; the fixture is released), :meth:`~_QuasiStaticClosing.iterative_closing` (the
same increments, a damped Newton step on the penetration clipped to [min_increment, max_increment],
until ``holding_capacity >= safety * weight``) and :meth:`~_QuasiStaticClosing.lift_check` (the
table lowered by continuation to ``-lift_drop``; the object, now a free body held by three sticking
contacts, must hang in static equilibrium with a slip and a COM drop below ``slip_tol``; when no
static equilibrium exists, Newton fails).

When Newton fails (after sub-stepping, or once ``max_failures`` solves have failed) or the FMU does
not fit the static path, :func:`close_quasistatic` falls back to the dynamic closing and says why
(``ClosingResult.fallback_reason``).
"""

from __future__ import annotations

import ctypes
import functools
import logging
import math
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import FMUError, SoftGraspError
from ..files import scratch_dir
from ..grasp.liftable import GraspContacts
from ..grasp.quality import holding_capacity
from ..model.interface import AXES, FINGERS, TABLE_HEIGHT, default, fingertip_command, fingertip_start, out
from ..model.network import Network
from .body import BodyFMU, on_table
from .closing import (G, TRACE_OUTPUTS, ClosingResult, FingerPaths, close_grasp, closing_duration, finger_track,
                      closing_parameters)
from .closing import at_max_depth as closing_at_max_depth
from .options import ClosingOptions, QuasiStaticOptions

__all__ = ["NewtonFailure", "QuasiStaticResult", "close_quasistatic", "static_residual", "greedy_colouring"]

log = logging.getLogger(__name__)



#: stick damping of the static instance, N s/m: effectively zero (the FMU's bound ct > 0 refuses 0)
STATIC_CT = 1e-12

class NewtonFailure(SoftGraspError):
    """No static equilibrium was found for a load step (after sub-stepping the load)."""


@dataclass
class QuasiStaticResult(ClosingResult):
    """:class:`ClosingResult` of the quasi-static path (``method`` "quasistatic"), plus the static
    states: ``states["closing"]`` and ``states["lift"]`` are the equilibria of the thresholds and
    of the end of the lift check (``u`` (3N,) m, ``w`` (3, 3) m, ``c`` (3, 3) m, ``z_table`` m), for
    :func:`static_residual`."""

    states: dict = field(default_factory=dict, repr=False)


# ----------------------------------------------------------------------------- Model Exchange access

@functools.lru_cache(maxsize=8)
def _description(path: str, mtime_ns: int, size: int):
    from fmpy import read_model_description

    return read_model_description(path)


def _model_description(path: Path):
    """fmpy's model description of ``path``, parsed once per file version (a grasp body's XML has
    ~4000 variables: parsing it costs about 0.2 s)."""
    st = Path(path).stat()
    return _description(str(path), st.st_mtime_ns, st.st_size)


class _ModelExchange:
    """One Model Exchange instance of a body FMU in continuous-time mode: the state vector ``x``
    (ordered as the ModelStructure's ContinuousStateDerivative elements, names in ``states``), its
    derivatives, and variables by name. Every evaluation after a state change is counted
    (``n_rhs``): rumoca recomputes the whole model on the first read."""

    def __init__(self, path: Path, parameters: dict[str, float]):
        from fmpy import extract
        from fmpy.fmi3 import FMU3Model

        md = _model_description(path)
        if md.modelExchange is None:
            raise FMUError(f"{path.name}: no Model Exchange interface")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.start: dict[str, float] = {}
        for v in md.modelVariables:
            try:
                self.start[v.name] = float(v.start)
            except (TypeError, ValueError):
                pass
        self.states = [d.variable.derivative.name for d in md.derivatives]
        self.index = {name: i for i, name in enumerate(self.states)}
        self.nx = len(self.states)
        self._tmp = scratch_dir("quasistatic")
        self.fmu = None
        try:
            unzip = extract(str(path), unzipdir=str(self._tmp))
            self.fmu = FMU3Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier,
                                 instanceName="quasistatic")
            self.fmu.instantiate()
            self.fmu.enterInitializationMode()
            self.set(parameters)
            self.fmu.exitInitializationMode()
            self.fmu.updateDiscreteStates()
            self.fmu.enterContinuousTimeMode()
        except Exception as exc:
            self.close()
            raise FMUError(f"{path.name}: Model Exchange initialisation failed: {exc}") from None
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        dbl = ctypes.POINTER(ctypes.c_double)
        self._px, self._pdx = self.x.ctypes.data_as(dbl), self.dx.ctypes.data_as(dbl)
        self.fmu.getContinuousStates(self._px, self.nx)
        self.n_rhs = 0
        self.rhs_seconds = 0.0
        self._reads: dict[tuple, tuple] = {}

    def set(self, values: dict[str, float]) -> None:
        """Set parameters (initialisation mode) or inputs (continuous-time mode) by name."""
        if values:
            self.fmu.setFloat64([self.vr[n] for n in values], [float(v) for v in values.values()])

    def set_tunable(self, values: dict[str, float]) -> None:
        """Change tunable parameters (FMI 3.0 ME: in event mode)."""
        self.fmu.enterEventMode()
        self.set(values)
        self.fmu.updateDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def rhs(self) -> np.ndarray:
        """Derivatives at the state in ``x`` (one model evaluation); the returned array is reused."""
        t0 = time.perf_counter()
        try:
            self.fmu.fmi3SetContinuousStates(self.fmu.component, self._px, self.nx)
            self.fmu.fmi3GetContinuousStateDerivatives(self.fmu.component, self._pdx, self.nx)
        except Exception as exc:   # fmpy raises on an error status (a non-finite value in the model)
            raise FMUError(f"model evaluation failed: {exc}") from None
        finally:
            self.rhs_seconds += time.perf_counter() - t0
            self.n_rhs += 1
        return self.dx

    def get(self, names: tuple[str, ...]) -> np.ndarray:
        """Values of variables at the state in ``x`` (one model evaluation, counted with the RHS)."""
        if names not in self._reads:
            vr = (ctypes.c_uint32 * len(names))(*[self.vr[n] for n in names])
            self._reads[names] = (vr, (ctypes.c_double * len(names))())
        vr, buf = self._reads[names]
        t0 = time.perf_counter()
        try:
            self.fmu.fmi3SetContinuousStates(self.fmu.component, self._px, self.nx)
            self.fmu.fmi3GetFloat64(self.fmu.component, vr, len(names), buf, len(names))
        except Exception as exc:
            raise FMUError(f"model evaluation failed: {exc}") from None
        finally:
            self.rhs_seconds += time.perf_counter() - t0
            self.n_rhs += 1
        return np.frombuffer(buf, dtype=float).copy()

    def close(self) -> None:
        if self.fmu is not None:
            for call in (self.fmu.terminate, self.fmu.freeInstance):
                try:
                    call()
                except Exception:
                    pass
            self.fmu = None
        shutil.rmtree(self._tmp, ignore_errors=True)


# ----------------------------------------------------------------------------- contact geometry mirror

class _ContactMirror:
    """numpy mirror of the model's fingertip-facet contact *geometry*
    (:func:`orchestrator.model.modelgen._emit_contact`), all fingers in one vectorised pass: per
    candidate facet the clamped-barycentric closest point to the fingertip centre, the penetration
    ``R - s*dist`` (m), the soft-maximum weight ``(p/deltaRamp)^4`` (valid facets only); per finger
    the contact switch (weights above 1e-12), the normal, the penetration and the coefficients of
    the surface point under the fingertip (the interpolation that defines the model's ``vs{f}``).
    The contact force law is not mirrored: the FMU evaluates it."""

    def __init__(self, faces: np.ndarray, candidates, R: float, ramp: float, far_side_guard: bool = False):
        self.far_side_guard = bool(far_side_guard)
        faces = np.asarray(faces)
        self.tri = np.concatenate([faces[list(c)].astype(int).reshape(-1, 3) for c in candidates])
        self.finger = np.concatenate([np.full(len(c), f) for f, c in enumerate(candidates)]).astype(int)
        self.count = np.array([len(c) for c in candidates])
        self.offsets = np.concatenate([[0], np.cumsum(self.count)[:-1]])
        self.R, self.ramp = float(R), float(ramp)

    def _sum(self, x: np.ndarray) -> np.ndarray:
        """Per-finger sums of per-facet rows of ``x`` (T, ...) -> (3, ...)."""
        total = np.zeros((FINGERS,) + x.shape[1:])
        for f in range(FINGERS):
            if self.count[f]:
                total[f] = x[self.offsets[f]:self.offsets[f] + self.count[f]].sum(axis=0)
        return total

    def contact(self, pos: np.ndarray, c: np.ndarray) -> dict:
        """The contact geometry for node positions ``pos`` (N, 3) and fingertip centres ``c`` (3, 3), m:
        ``on`` (3,), ``n`` (3, 3) outward normals, ``delta`` (3,) m, ``coef`` (T, 3) surface-point
        weights per facet corner, ``p`` (T,) facet penetrations, m."""
        P = pos[self.tri]                              # (T, 3 corners, 3)
        a = P[:, 0]
        e1, e2, r = P[:, 1] - a, P[:, 2] - a, c[self.finger] - a
        cr = np.cross(e1, e2)
        d = (cr * r).sum(1) / np.sqrt((cr * cr).sum(1))
        d00, d11, d01 = (e1 * e1).sum(1), (e2 * e2).sum(1), (e1 * e2).sum(1)
        d20, d21 = (r * e1).sum(1), (r * e2).sum(1)
        den = d00 * d11 - d01 * d01
        l1 = (d11 * d20 - d01 * d21) / den
        l2 = (d00 * d21 - d01 * d20) / den
        L = np.stack([1.0 - l1 - l2, l1, l2], axis=1)
        lam = np.maximum(L, 0.0)
        lam /= lam.sum(axis=1)[:, None]
        rv = c[self.finger] - (lam[:, :, None] * P).sum(1)
        dist = np.sqrt((rv * rv).sum(1))
        s = np.where(d >= 0, 1.0, -1.0)
        p = self.R - s * dist
        behind = L.min(axis=1) >= 0
        # a shared body: a centre more than R behind the plane is on the far side of the body
        far = d <= -self.R if self.far_side_guard else np.zeros(len(d), bool)
        valid = (p > 0) & ((d >= 0) | (behind & ~far))
        wt = np.where(valid, (np.maximum(p, 0.0) / self.ramp) ** 4, 0.0)
        W = self._sum(wt)
        on = W > 1e-12
        Wsafe = np.where(on, W, 1.0)
        nraw = self._sum((wt * s / np.maximum(dist, 1e-12))[:, None] * rv)
        n = nraw / np.maximum(1e-12, np.sqrt((nraw * nraw).sum(1)))[:, None]
        n[~on] = 0.0
        delta = np.where(on, self._sum(wt * p) / Wsafe, 0.0)
        coef = (wt / Wsafe[self.finger])[:, None] * lam
        return {"on": on, "n": n, "delta": delta, "coef": coef, "p": np.where(far, -np.inf, p)}

    def surface_shift(self, geo: dict, du: np.ndarray) -> np.ndarray:
        """Displacement (3, 3), m, of the surface point under each fingertip for node displacements
        ``du`` (N, 3), m, with the weights of ``geo`` (:meth:`contact`)."""
        return self._sum((geo["coef"][:, :, None] * du[self.tri]).sum(1))

    def near_nodes(self, pos: np.ndarray, c: np.ndarray, margin: float) -> list[np.ndarray]:
        """Per finger, the nodes of its facets whose penetration is above ``-margin`` (m)."""
        p = self.contact(pos, c)["p"]
        return [np.unique(self.tri[(self.finger == f) & (p > -margin)]) for f in range(FINGERS)]


# ----------------------------------------------------------------------------- colouring

def greedy_colouring(pattern: sp.spmatrix, orders: list[np.ndarray] | None = None) -> np.ndarray:
    """A distance-2 colouring of the symmetric node graph ``pattern`` (N, N; its diagonal set):
    two nodes get different colours when they are neighbours or share a neighbour, so the
    Jacobian's columns of one colour touch disjoint rows and one perturbation per colour (and
    component) gives them all. Greedy: each node in turn takes the smallest colour its distance-2
    neighbours leave free; the best of ``orders`` (default: natural, largest degree first and four
    seeded random orders). Returns the colour (N,) of every node, 0-based."""
    A = sp.csr_matrix(pattern, dtype=bool)
    n = A.shape[0]
    A2 = (A.astype(np.int32) @ A.astype(np.int32)).tocsr()
    if orders is None:
        degree = np.diff(A2.indptr)
        orders = [np.arange(n), np.argsort(-degree, kind="stable")]
        orders += [np.random.default_rng(seed).permutation(n) for seed in range(4)]
    best = None
    for order in orders:
        colour = np.full(n, -1)
        for i in order:
            taken = colour[A2.indices[A2.indptr[i]:A2.indptr[i + 1]]]
            used = np.zeros(len(taken) + 1, bool)
            used[taken[(taken >= 0) & (taken <= len(taken))]] = True
            colour[i] = int(np.argmin(used))
        if best is None or colour.max() < best.max():
            best = colour
    return best


# ----------------------------------------------------------------------------- the static body

_NODE_STATE = re.compile(r"^([uv])([xyz])(\d+)$")


class _StaticBody:
    """Static residual, friction increments, Jacobian and Newton solves on one ME instance of the
    body FMU, for the body's ``mesh``. Holds the *committed* static state (``u``, ``w``, fingertip
    centres ``c``, ``z_table``) from which each load step starts."""

    def __init__(self, fmu: BodyFMU, mesh, params: dict[str, float], qs: QuasiStaticOptions, weight: float):
        nodes, shift = on_table(np.asarray(mesh.nodes, float))
        if abs(shift - fmu.z_shift) > 1e-12:
            raise SoftGraspError(f"{fmu.path.name}: the mesh does not match the FMU (table shift {shift} m, "
                                 f"FMU {fmu.z_shift} m)")
        self.X, self.N = nodes, len(nodes)
        self.tets = np.asarray(mesh.tets)
        self.vol = Network.from_tets(nodes, self.tets).node_volume
        if abs(self.vol.sum() - fmu.mass_per_density) > 1e-9 * fmu.mass_per_density:
            raise SoftGraspError(f"{fmu.path.name}: the mesh does not match the FMU (volume)")
        self.weight, self.qs = weight, qs
        self.tol = qs.force_tol * weight
        self.me = _ModelExchange(fmu.path, params)
        try:
            self._setup(fmu, mesh, params)
        except Exception:
            self.me.close()
            raise

    def _setup(self, fmu: BodyFMU, mesh, params: dict) -> None:
        me = self.me
        self.p = p = {**me.start, **params}
        self.kt, self.mu, self.R = p["kt"], p["mu"], p["R"]
        self._index_states(fmu)
        self.c0 = np.array([[p[fingertip_start(f, ax)] for ax in AXES] for f in range(FINGERS)])
        me.x[:] = 0.0
        com = me.get(tuple(out("com", None, ax) for ax in AXES))
        com_mesh = (self.vol[:, None] * self.X).sum(0) / self.vol.sum()
        if np.abs(com - com_mesh).max() > 1e-9:
            raise SoftGraspError(f"{fmu.path.name}: the mesh does not match the FMU (centre of mass)")
        self.mass3 = self._node_masses()
        self.mirror = _ContactMirror(mesh.surface_faces, fmu.candidates, self.R, p["deltaRamp"], fmu.far_side_guard)
        # the facet weights are locals a post-processed FMU does not list (issue 17): there the
        # candidates are those of the source the FMU was found by (body_fmu matches its hash)
        facet_locals = any(re.fullmatch(r"f\dt\d+w", name) for name in me.vr)
        for f, cands in enumerate(fmu.candidates):
            if facet_locals and cands and f"f{f}t{cands[0]}w" not in me.vr:
                raise SoftGraspError(f"{fmu.path.name}: the contact candidates do not match the FMU")
        self.outputs = tuple(n for n in TRACE_OUTPUTS if n in me.vr)
        # the committed static state
        self.u = np.zeros(3 * self.N)
        self.w = np.zeros((FINGERS, 3))
        self.c = self.c0.copy()
        self.on = np.zeros(FINGERS, bool)
        self.z_table = 0.0
        self.set_load(self.c, 0.0)
        self._lu = None
        self._lu_key = None
        self._lu_fix = False
        self._lu_fresh = False
        self.fixture = None
        self._colourings: dict = {}
        self.stats = {"newton_iterations": 0, "jacobians": 0, "jacobian_rhs": 0, "load_steps": 0, "bisections": 0,
                      "line_search_cuts": 0, "failed_solves": 0, "refresh_new_configuration": 0,
                      "refresh_line_search": 0, "refresh_slow_rate": 0, "jacobian_seconds": 0.0, "lu_seconds": 0.0,
                      "friction_seconds": 0.0, "colours": [], "mirror_mismatch": 0.0, "mass_source": self._mass_source}

    def _index_states(self, fmu: BodyFMU) -> None:
        """The state vector's parts, by name (module docstring); FMUError for states this static
        residual does not know (a model with more states needs more unknowns)."""
        ix = self.me.index
        nodes = {int(m.group(3)) for m in map(_NODE_STATE.match, ix) if m}
        if nodes != set(range(self.N)):
            raise SoftGraspError(f"{fmu.path.name}: the mesh does not match the FMU ({len(nodes)} nodes with states, "
                                 f"the mesh has {self.N})")
        try:
            self.iu = np.array([ix[f"u{ax}{i}"] for i in range(self.N) for ax in AXES])
            self.iv = np.array([ix[f"v{ax}{i}"] for i in range(self.N) for ax in AXES])
            self.iw, self.idc, self.icv = (np.array([[ix[f"{s}{f}{ax}"] for ax in AXES] for f in range(FINGERS)])
                                           for s in ("w", "dc", "cv"))
        except KeyError as exc:
            raise FMUError(f"{fmu.path.name}: no state {exc.args[0]} (the static residual needs the node states "
                           "u/v, the fingertip filters dc/cv and the friction states w)") from None
        known = set(self.iu) | set(self.iv) | set(self.iw.ravel()) | set(self.idc.ravel()) | set(self.icv.ravel())
        other = [s for s in self.me.states if ix[s] not in known]
        if other:
            raise FMUError(f"{fmu.path.name}: states the static residual does not know: {', '.join(other[:6])}"
                           + (" ..." if len(other) > 6 else ""))

    def _node_masses(self) -> np.ndarray:
        """(3N,) kg: the FMU's node masses (inertia scaled), per displacement component. From the
        parameters and the mesh's lumped volumes (``massScale * rho * V_i``), checked against the
        FMU's kinetic energy at random node velocities; if they differ (another lumping), identified
        node by node from the kinetic energy (N evaluations)."""
        me, p = self.me, self.p
        m = np.repeat(p["massScale"] * p["rho"] * self.vol, 3)
        self._mass_source = "mesh"
        ke_name = out("kineticEnergy")
        if ke_name not in me.vr:
            return m
        v = np.random.default_rng(0).uniform(0.5, 1.5, 3 * self.N)
        me.x[self.iv] = v
        ke = me.get((ke_name,))[0]
        if abs(ke - 0.5 * (m * v * v).sum()) <= 1e-9 * ke:
            me.x[self.iv] = 0.0
            return m
        ident = np.empty(self.N)
        for i in range(self.N):
            me.x[self.iv] = 0.0
            me.x[self.iv[3 * i]] = 1.0
            ident[i] = 2.0 * me.get((ke_name,))[0]
        me.x[self.iv] = 0.0
        self._mass_source = "kinetic energy"
        return np.repeat(ident, 3)

    # -- load: fingertip centres (filter at its command) and table height
    def set_load(self, c: np.ndarray, z_table: float) -> None:
        """Fingertip centres ``c`` (3, 3) and table height (m) of the next load step: the filter
        states at rest at the command, the node velocities zero."""
        me = self.me
        me.x[self.idc] = c - self.c0
        me.x[self.icv] = 0.0
        me.x[self.iv] = 0.0
        inputs = {fingertip_command(f, ax): float(c[f, k]) for f in range(FINGERS) for k, ax in enumerate(AXES)}
        inputs[TABLE_HEIGHT] = float(z_table)
        me.set(inputs)
        self._load = (np.array(c, float), float(z_table))

    # -- friction increment from the committed state to the load set by set_load
    def trial(self, u: np.ndarray) -> np.ndarray:
        """Trial tangential deformations (3, 3), m, at displacements ``u``: the friction increment
        from the committed state to the load of :meth:`set_load` (module docstring)."""
        t0 = time.perf_counter()
        c = self._load[0]
        geo = self.mirror.contact(self.X + u.reshape(-1, 3), c)
        shift = self.mirror.surface_shift(geo, (u - self.u).reshape(-1, 3))
        # a contact that starts in this step counts the surface's motion only (the fingertip's
        # motion before it touched is no tangential deformation)
        wt = np.where(self.on[:, None], self.w + (c - self.c) - shift, -shift)
        n = geo["n"]
        w = wt - (wt * n).sum(1)[:, None] * n
        w[~geo["on"]] = 0.0
        self.stats["friction_seconds"] += time.perf_counter() - t0
        return w

    def residual(self, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Node force balance (3N,), N: der(v) x node mass at v = 0, displacements ``u`` and
        tangential deformations ``w``."""
        me = self.me
        me.x[self.iu] = u
        me.x[self.iw] = w
        return me.rhs()[self.iv] * self.mass3

    # -- Jacobian by coloured forward differences
    def _colouring(self, near: list[np.ndarray]):
        key = tuple(tuple(n.tolist()) for n in near)
        if key in self._colourings:
            return self._colourings[key]
        N = self.N
        pairs = np.array([(a, b) for a in range(4) for b in range(4) if a != b])
        rows = [np.arange(N), self.tets[:, pairs[:, 0]].ravel()]
        cols = [np.arange(N), self.tets[:, pairs[:, 1]].ravel()]
        for nodes in near:
            if len(nodes):
                a, b = np.meshgrid(nodes, nodes)
                rows.append(a.ravel())
                cols.append(b.ravel())
        r, c = np.concatenate(rows), np.concatenate(cols)
        A = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(N, N))
        A.data[:] = 1.0
        colour = greedy_colouring(A)
        S = sp.kron(A, np.ones((3, 3)), format="coo")  # the pattern per displacement component
        groups = 3 * colour[S.col // 3] + S.col % 3    # a column's group: its node's colour x component
        ncol = int(colour.max()) + 1
        members = [np.flatnonzero(colour == k) for k in range(ncol)]
        entry = (S.row, S.col, groups, ncol, members)
        self._colourings[key] = entry
        return entry

    def _near(self, u: np.ndarray) -> list[np.ndarray]:
        return self.mirror.near_nodes(self.X + u.reshape(-1, 3), self._load[0], self.qs.pattern_margin)

    def _near_key(self, u: np.ndarray) -> tuple:
        return tuple(tuple(n.tolist()) for n in self._near(u))

    def jacobian(self, u: np.ndarray) -> None:
        """dr/du (N/m) at ``u`` by coloured forward differences, regularised, bordered with the
        fixture when it holds, and factorised (sparse LU) for the next Newton steps."""
        t0 = time.perf_counter()
        near = self._near(u)
        self._lu_key = tuple(tuple(n.tolist()) for n in near)
        rows, cols, groups, ncol, members = self._colouring(near)
        h = self.qs.fd_step
        w0 = self.trial(u)
        r0 = self.residual(u, w0)
        D = np.empty((3 * ncol, 3 * self.N))
        near_all = set(np.concatenate(near).tolist()) if near else set()
        up = u.copy()
        for k in range(ncol):
            nodes = members[k]
            touched = not near_all.isdisjoint(nodes.tolist())
            for comp in range(3):
                idx = 3 * nodes + comp
                up[idx] += h
                w = self.trial(up) if touched else w0
                D[3 * k + comp] = (self.residual(up, w) - r0) / h
                up[idx] = u[idx]
        J = sp.csc_matrix((D[groups, rows], (rows, cols)), shape=(3 * self.N, 3 * self.N))
        self.J = J   # dr/du (N/m), kept for inspection
        K = -J
        diag = np.abs(K.diagonal())
        K = K + sp.diags(self.qs.regularisation * np.maximum(diag, diag.mean()))
        self.stats["jacobians"] += 1
        self.stats["jacobian_rhs"] += 3 * ncol
        self.stats["colours"].append(3 * ncol)
        t1 = time.perf_counter()
        self.stats["jacobian_seconds"] += t1 - t0
        if self.fixture is not None:
            B = sp.csc_matrix(self.fixture)
            K = sp.bmat([[K, B], [B.T, None]])
        try:
            self._lu = spla.splu(K.tocsc())
        except RuntimeError as exc:   # SuperLU: "Factor is exactly singular"
            raise NewtonFailure(f"singular Jacobian ({exc})") from None
        self._lu_fix = self.fixture is not None
        self._lu_fresh = True
        self.stats["lu_seconds"] += time.perf_counter() - t1

    def _free(self, r: np.ndarray) -> np.ndarray:
        """The residual without the fixture's reaction (its component in the fixed modes)."""
        if self.fixture is None:
            return r
        return r - self.fixture @ (self.fixture.T @ r)

    def hold_rigid_modes(self, on: bool) -> None:
        """Fix (or release) the body's horizontal translations and its three rotations about the
        centre of mass, at their present amplitudes. Before the fingers touch nothing resists them
        at rest (the table's friction is regularised and vanishes with the velocity), and a body on
        a single node (the sphere) or a line of nodes (the lying cylinder) is in neutral or unstable
        equilibrium on the table: the static problem is singular. The dynamic closing's body barely
        moves in these modes before the touch (they are slow with the scaled inertia); the fixture
        holds them exactly. Released once all fingers touch: stick friction then holds all six."""
        if not on:
            self.fixture = None
            return
        x = self.X + self.u.reshape(-1, 3)
        d = x - (self.vol[:, None] * x).sum(0) / self.vol.sum()
        modes = []
        for a in range(2):                       # translations along x, y
            m = np.zeros_like(x)
            m[:, a] = 1.0
            modes.append(m.ravel())
        for a in range(3):                       # rotations about x, y, z
            modes.append(np.cross(np.eye(3)[a], d).ravel())
        self.fixture, _ = np.linalg.qr(np.array(modes).T)

    # -- Newton on one load step from the committed state
    def newton(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Newton (chord) iterations on the load of :meth:`set_load` from the committed state;
        returns (u, w_trial, residual, iterations) or raises :class:`NewtonFailure`."""
        qs = self.qs
        u = self.u.copy()
        w = self.trial(u)
        r = self._free(self.residual(u, w))
        # a Jacobian of another contact configuration (other facets near contact) is not reused
        refresh = (self._lu is None or self._near_key(u) != self._lu_key or self._lu_fix != (self.fixture is not None))
        if refresh:
            self.stats["refresh_new_configuration"] += 1
        jacobians = 0
        for it in range(qs.max_iterations + 1):
            if np.abs(r).max() <= self.tol:
                return u, w, r, it
            if it == qs.max_iterations:
                break
            if refresh:
                if jacobians == qs.max_jacobians:
                    break
                self.jacobian(u)
                jacobians += 1
                refresh = False
            if self.fixture is None:
                du = self._lu.solve(r)
            else:  # bordered system: K du + B lambda = r, B^T du = 0 (the fixture's modes do not move)
                du = self._lu.solve(np.concatenate([r, np.zeros(self.fixture.shape[1])]))[: len(r)]
            big = np.abs(du).max()
            alpha = min(1.0, qs.max_step / big) if big > 0 else 1.0
            norm = np.linalg.norm(r)
            accepted = False
            for _ in range(12):  # backtracking line search on |r|_2
                u_try = u + alpha * du
                w_try = self.trial(u_try)
                try:
                    r_try = self._free(self.residual(u_try, w_try))
                except FMUError:      # a trial point the model cannot evaluate: a shorter step
                    r_try = np.full_like(r, np.inf)
                if np.linalg.norm(r_try) <= (1.0 - 1e-4 * alpha) * norm:
                    accepted = True
                    break
                alpha *= 0.5
                self.stats["line_search_cuts"] += 1
            self.stats["newton_iterations"] += 1
            if not accepted:
                if self._lu_fresh:
                    break
                refresh = True
                self.stats["refresh_line_search"] += 1
                continue
            rate = np.linalg.norm(r_try) / norm
            u, w, r = u_try, w_try, r_try
            self._lu_fresh = False
            if rate > qs.jacobian_rate:
                refresh = True
                self.stats["refresh_slow_rate"] += 1
        raise NewtonFailure(f"Newton did not converge (|r| = {np.abs(r).max():.3g} N, tolerance {self.tol:.3g} N)")

    def commit(self, u: np.ndarray, w_trial: np.ndarray) -> dict:
        """Store the converged state with the return mapping of w (stick or slip per contact);
        returns the FMU's outputs at the equilibrium, its largest node force imbalance
        ``residual_max`` (N), and this step's ``slip`` (3,) m and ``sliding`` (3,) flags."""
        me = self.me
        me.x[self.iu] = u
        me.x[self.iw] = w_trial
        outputs = dict(zip(self.outputs, me.get(self.outputs)))
        fn = np.array([outputs[out("fn", f)] for f in range(FINGERS)])
        w = np.array(w_trial)
        slip = np.zeros(FINGERS)
        sliding = np.zeros(FINGERS, bool)
        for f in range(FINGERS):
            if fn[f] <= 0:
                w[f] = 0.0
                continue
            wn = float(np.linalg.norm(w[f]))
            limit = self.mu * fn[f] / self.kt
            if wn > limit:
                w[f] *= limit / wn
                slip[f] = wn - limit
                sliding[f] = True
        self._check_mirror(u, outputs, fn)
        self.u, self.w = u.copy(), w
        self.c, self.z_table = self._load[0].copy(), self._load[1]
        self.on = fn > 0
        r = self.residual(u, w)
        outputs["residual_max"] = float(np.abs(self._free(r)).max())
        outputs["fixture_reaction_max"] = float(np.abs(r - self._free(r)).max())
        outputs["slip"], outputs["sliding"] = slip, sliding
        return outputs

    def _check_mirror(self, u: np.ndarray, outputs: dict, fn: np.ndarray) -> None:
        """The mirror's normals and penetrations against the FMU's, where both see the contact (a
        contact within a hair of its switch, 0.1 um of penetration, may be on in one and off in the
        other); FMUError when they differ (the FMU's contact geometry is not the mirrored one)."""
        geo = self.mirror.contact(self.X + u.reshape(-1, 3), self._load[0])
        n_fmu = np.array([[outputs[out("n", f, ax)] for ax in AXES] for f in range(FINGERS)])
        delta_fmu = np.array([outputs[out("delta", f)] for f in range(FINGERS)])
        both = geo["on"] & (fn > 0)
        mismatch = max([float(np.abs(geo["n"][both] - n_fmu[both]).max(initial=0.0)),
                        float(np.abs(geo["delta"][both] - delta_fmu[both]).max(initial=0.0)) / self.R]
                       + [1.0 for f in range(FINGERS)
                          if geo["on"][f] != (fn[f] > 0) and max(geo["delta"][f], delta_fmu[f]) > 2e-7])
        self.stats["mirror_mismatch"] = max(self.stats["mirror_mismatch"], mismatch)
        if mismatch > 1e-8:
            raise FMUError(f"the contact geometry mirror disagrees with the FMU (normals or penetration off by "
                           f"{mismatch:.3g}): the FMU's facet contact is not the one orchestrator.sim.quasistatic mirrors")

    def solve(self, c: np.ndarray, z_table: float) -> tuple[dict, int]:
        """Static equilibrium at fingertip centres ``c`` (3, 3) and table height ``z_table`` (m),
        reached from the committed state by one friction increment, or by sub-steps of the load
        (halved after a failed Newton, doubled after a success); returns the outputs of the
        equilibrium (slip summed over the sub-steps) and the Newton iterations. Raises
        :class:`NewtonFailure` when a sub-step falls below 2^-max_bisections of the step or the
        closing's budget of failed solves (``max_failures``) is spent."""
        qs = self.qs
        c0, z0 = self.c.copy(), self.z_table
        done, step, its_total = 0.0, 1.0, 0
        slip = np.zeros(FINGERS)
        while done < 1.0:
            frac = min(1.0, done + step)
            self.set_load(c0 + frac * (c - c0), z0 + frac * (z_table - z0))
            self.stats["load_steps"] += 1
            try:
                u, w, _r, its = self.newton()
            except NewtonFailure as exc:
                self.stats["failed_solves"] += 1
                step *= 0.5
                if step < 2.0 ** -qs.max_bisections or self.stats["failed_solves"] > qs.max_failures:
                    self.set_load(self.c, self.z_table)
                    raise NewtonFailure(f"{exc} at fingertip centres {np.round(c * 1e3, 4).tolist()} mm, table height "
                                        f"{z_table * 1e3:g} mm ({self.stats['failed_solves']} failed solves)") from None
                self.stats["bisections"] += 1
                self._lu = None  # a fresh Jacobian for the shorter step
                continue
            outputs = self.commit(u, w)
            slip += outputs["slip"]
            its_total += its
            done = frac
            step = min(1.0, 2 * step)
        outputs["slip"] = slip
        return outputs, its_total

    def touching_distance(self, f: int, centre, s_max: float) -> tuple[float, float]:
        """The advance s (m) along finger f's path at which the FMU's fn{f} turns positive,
        bracketed to ~1e-13 m by bisection: (last s without contact, first s with contact), with the
        body in its committed state and the other fingers at their committed centres. (The model's
        contact switches on at 0.1 um of penetration, where its weights pass 1e-12: fn jumps there
        from 0 to K*(1e-7)^1.5, about 4e-5 N.)"""
        me = self.me
        me.x[self.iu] = self.u
        me.x[self.iw] = self.w
        name = (out("fn", f),)

        def touching(s):
            c = self.c.copy()
            c[f] = centre(f, s)
            me.x[self.idc] = c - self.c0
            return me.get(name)[0] > 0

        lo, hi, step = 0.0, None, 1e-4
        s = step
        while s <= s_max:
            if touching(s):
                hi = s
                break
            lo, s = s, s + step
        if hi is None:
            raise NewtonFailure(f"finger {f + 1} does not touch the object within {s_max * 1e3:g} mm of its path")
        for _ in range(44):
            mid = 0.5 * (lo + hi)
            if touching(mid):
                hi = mid
            else:
                lo = mid
        me.x[self.idc] = self.c - self.c0
        return lo, hi

    def state(self) -> dict:
        """The committed static state: displacements ``u`` (3N,), tangential deformations ``w``
        (3, 3), fingertip centres ``c`` (3, 3) and the table height ``z_table`` (m)."""
        return {"u": self.u.copy(), "w": self.w.copy(), "c": self.c.copy(), "z_table": self.z_table}

    def derivatives(self, state: dict) -> dict:
        """Largest state derivatives at ``state`` with this instance's parameters (v = cv = 0, the
        filter at its command): node force imbalance (N), der(w) (m/s), der(cv) (m/s^2), der(dc) (m/s)."""
        self.set_load(state["c"], state["z_table"])
        self.me.x[self.iu] = state["u"]
        self.me.x[self.iw] = state["w"]
        dx = self.me.rhs()
        found = {"node_force_max_N": float(np.abs(dx[self.iv] * self.mass3).max()),
                 "der_w_max": float(np.abs(dx[self.iw]).max()),
                 "der_cv_max": float(np.abs(dx[self.icv]).max()),
                 "der_dc_max": float(np.abs(dx[self.idc]).max())}
        self.set_load(self.c, self.z_table)
        return found

    def dynamic_derivatives(self, state: dict, ct: float) -> dict:
        """:meth:`derivatives` with the dynamic closing's stick damping ``ct`` (N s/m) restored."""
        self.me.set_tunable({"ct": float(ct)})
        try:
            return self.derivatives(state)
        finally:
            self.me.set_tunable({"ct": STATIC_CT})

    def close(self) -> None:
        self.me.close()


# ----------------------------------------------------------------------------- the closing

def _filter_overshoot(s_touch: np.ndarray, o: ClosingOptions, f_crit: float,
                      track: FingerPaths | None = None) -> np.ndarray:
    """The dynamic closing's commanded advances (m) when it sees each finger touch at ``s_touch``
    (3,) m: its approach (``approach_speed``, then ``touch_speed`` over the last ``slow_zone`` before the
    expected touch, along the contact normal: ``track.penetration``, the advance itself on straight paths;
    one command per ``step``) drives the fingertip through the critically damped filter (cut-off ``f_crit``, Hz), and
    the contact is seen after the step in which the filtered tip passes ``s_touch``. The filter is
    integrated exactly over each held command (matrix exponential), along the path: this is the
    dynamic path's first hold position (about ``s_touch + 2*touch_speed/omega``, 6-7 um at the defaults)."""
    from scipy.linalg import expm

    om = 2 * math.pi * f_crit
    A = np.array([[0.0, 1.0], [-om * om, -2 * om]])
    Ad = expm(A * o.step)
    Bd = np.linalg.solve(A, (Ad - np.eye(2)) @ np.array([0.0, om * om]))
    s_touch = np.asarray(s_touch, float)
    seen = np.full(len(s_touch), np.nan)
    x = np.zeros((len(s_touch), 2))            # filtered position and velocity per finger
    s = np.zeros(len(s_touch))                 # the commanded advances
    pen = (lambda v: v) if track is None else track.penetration
    slow_at = (o.approach_gap if track is None else track.expected_touch) - o.slow_zone
    fast = max(1, int(math.ceil(s_touch.max() / (o.approach_speed * o.step))))
    slow = int(10 * (s_touch.max() + o.max_depth) / (o.touch_speed * o.step))
    for _ in range(fast + slow + 1000):
        s = np.where(np.isnan(seen), s + np.where(pen(s) >= slow_at, o.touch_speed, o.approach_speed) * o.step, s)
        x = x @ Ad.T + np.outer(np.ones(len(s_touch)), Bd) * s[:, None]
        hit = np.isnan(seen) & (x[:, 0] >= s_touch)
        seen[hit] = s[hit]
        if not np.isnan(seen).any():
            return seen
    return np.where(np.isnan(seen), s_touch, seen)


class _QuasiStaticClosing:
    """One quasi-static closing, phase by phase: :meth:`settle`, :meth:`approach`,
    :meth:`iterative_closing`, :meth:`lift_check`; :meth:`run` chains them into the result."""

    def __init__(self, fmu: BodyFMU, contacts: GraspContacts, parameters: dict, o: ClosingOptions,
                 qs: QuasiStaticOptions, mesh, paths):
        t0 = time.perf_counter()
        self.fmu, self.o, self.qs = fmu, o, qs
        self.R, self.mu, rho = (float(parameters.get(k, default(k))) for k in ("R", "mu", "rho"))
        self.weight = rho * fmu.mass_per_density * G
        self.track = finger_track(contacts, fmu, self.R, o.approach_gap, paths)
        self.dyn_params = closing_parameters(parameters, o)
        params = {**self.dyn_params, "ct": STATIC_CT}   # the static instance: ct ~ 0 (module docstring)
        for f in range(FINGERS):
            for k, ax in enumerate(AXES):
                params[fingertip_start(f, ax)] = float(self.track.starts[f][k])
        #: what the result reports as the FMU's parameters: the dynamic model's (its ct) at these starts
        self.fmu_parameters = {**params, "ct": float(self.dyn_params["ct"])}
        self.body = _StaticBody(fmu, mesh, params, qs, self.weight)
        self.rows: list[dict] = []
        self.timing = {"setup_s": time.perf_counter() - t0}
        self.s = np.zeros(FINGERS)
        self.snapshots: list = []

    def centres(self, s: np.ndarray) -> np.ndarray:
        """Fingertip centres (3, 3), m, at advances ``s`` (3,) m along the paths."""
        return self.track.centres(s)

    def record(self, step: str, outputs: dict, its: int, **extra) -> None:
        """One trace row per solved static state: its number (``increment``), the ``step`` that
        solved it (settle, approach, touch, close, lift), ``phase`` (close or lift, as the dynamic
        trace), advances ``s{f}`` (m), table height, the FMU's outputs, Newton iterations, the RHS
        evaluations so far, the slip of this step ``slip{f}`` (m) and ``sliding{f}``."""
        b = self.body
        row = {"increment": len(self.rows), "step": step, "phase": "lift" if step == "lift" else "close",
               TABLE_HEIGHT: b.z_table}
        row.update({f"s{f}": float(self.s[f]) for f in range(FINGERS)})
        q = self.track.counts(self.s)
        if q is not None:
            row.update({f"counts{f}": float(q[f]) for f in range(FINGERS)})
        if step != "settle":
            self.snapshots.append((step, (b.u.reshape(-1, 3)).copy(), b.c.copy(), float(b.z_table)))
        row.update({k: v for k, v in outputs.items() if k in b.outputs})
        row.update(newton_iterations=its, rhs_evaluations=b.me.n_rhs, residual_max=outputs["residual_max"])
        row.update({f"slip{f}": float(outputs["slip"][f]) for f in range(FINGERS)})
        row.update({f"sliding{f}": int(outputs["sliding"][f]) for f in range(FINGERS)})
        row.update(extra)
        self.rows.append(row)

    def _tick(self, name: str, t0: float) -> float:
        now = time.perf_counter()
        self.timing[f"{name}_s"] = now - t0
        return now

    def settle(self) -> dict:
        """The body settles on the table, fingertips at their starts, the rigid modes held (a tiny
        initial sag engages the table)."""
        b = self.body
        b.u[2::3] = -1e-7
        b.hold_rigid_modes(True)
        outputs, its = b.solve(b.c0.copy(), 0.0)
        self.record("settle", outputs, its)
        return outputs

    def approach(self) -> tuple[np.ndarray, dict, int]:
        """Touching distances by bisection on fn > 0; the fingertips to the touching points (just
        short of the contact switching on: no force yet), then to the dynamic closing's first hold
        past them, where the fixture of the rigid modes is released. Returns the touching distances
        (3,) m and the first touching equilibrium's outputs and Newton iterations."""
        o, b, qs = self.o, self.body, self.qs
        centre = self.track.centre
        s_max = np.minimum(self.track.length, 10.0 * (o.approach_gap + o.max_depth))  # hand paths are oblique: longer
        brackets = np.array([b.touching_distance(f, centre, float(s_max[f])) for f in range(FINGERS)])
        s_touch = brackets[:, 1]
        self.s = brackets[:, 0].copy()
        outputs, its = b.solve(self.centres(self.s), 0.0)
        self.record("approach", outputs, its)
        b.stats["fixture_reaction"] = {
            "force_N": float(np.hypot(outputs[out("fNet", None, "x")], outputs[out("fNet", None, "y")])),
            "torque_Nm": float(np.linalg.norm([outputs[out("tNet", None, ax)] for ax in AXES]))}
        if qs.touch_advance is None:
            f_crit = float(self.dyn_params.get("fCrit", b.me.start.get("fCrit", default("fCrit"))))
            self.s = _filter_overshoot(s_touch, o, f_crit, self.track)
        else:
            self.s = s_touch + qs.touch_advance
        b.hold_rigid_modes(False)
        outputs, its = b.solve(self.centres(self.s), 0.0)
        return s_touch, outputs, its

    def iterative_closing(self, s_touch: np.ndarray, outputs: dict, its: int) -> tuple[dict, int, bool]:
        """The paper's iterative closing with close_grasp's capacity test and increment rule, from
        the first touching equilibrium; returns the threshold state's outputs, the number of settled
        increments and whether it stopped at ``max_depth``."""
        o, b = self.o, self.body
        goal = o.safety * self.weight
        increments = 0
        while True:
            fn = np.array([outputs[out("fn", f)] for f in range(FINGERS)])
            normals = np.array([[outputs[out("n", f, ax)] for ax in AXES] for f in range(FINGERS)])
            tips = np.array([[outputs[out("c", f, ax)] for ax in AXES] for f in range(FINGERS)])
            com = np.array([outputs[out("com", None, ax)] for ax in AXES])
            capacity = holding_capacity(fn, normals, self.mu, points=tips - self.R * normals, com=com, at_most=True)
            at_max_depth = closing_at_max_depth(self.track, self.s, s_touch, o)
            self.record("touch" if increments == 0 else "close", outputs, its, capacity=capacity)
            increments += 1
            if capacity >= goal or at_max_depth:
                return outputs, increments, at_max_depth
            depth = float(np.mean([outputs[out("delta", f)] for f in range(FINGERS)]))
            if capacity <= 0 or depth <= 0:
                inc = o.max_increment
            else:  # fn ~ delta^1.5: a damped Newton step on the penetration (close_grasp's rule)
                inc = 0.8 * depth * ((goal / capacity) ** (2 / 3) - 1)
            self.s = self.track.advance(self.s, float(np.clip(inc, o.min_increment, o.max_increment)))
            outputs, its = b.solve(self.centres(self.s), 0.0)

    def lift_check(self, outputs: dict) -> tuple[bool, str, np.ndarray, float]:
        """The table is lowered by continuation (first steps x4, then straight to ``-lift_drop``
        once it no longer touches); the object hangs on the contacts. Returns (stable, reason, slip
        per finger (3,) m, COM drop relative to the fingertips m)."""
        o, b, qs = self.o, self.body, self.qs

        def com_rel(outs):
            return np.array([outs[out("com", None, ax)] for ax in AXES]) - b.c.mean(axis=0)

        start = com_rel(outputs)
        slip = np.zeros(FINGERS)
        z, dz, drop = 0.0, qs.lift_first_step, 0.0
        while z > -o.lift_drop:
            z = max(-o.lift_drop, z - dz)
            outputs, its = b.solve(b.c.copy(), z)
            slip += outputs["slip"]
            self.record("lift", outputs, its)
            drop = float(-(com_rel(outputs) - start)[2])
            if slip.max() > o.slip_tol or drop > o.slip_tol:
                break  # a static verdict already: the object slips out of the grasp
            dz = o.lift_drop if outputs[out("fTable", None, "z")] == 0.0 else 4 * dz
        worst = int(np.argmax(slip))
        if abs(outputs[out("fTable", None, "z")]) > 1e-9:
            return False, "the object still rests on the lowered table", slip, drop
        if drop > o.slip_tol or slip.max() > o.slip_tol:
            return False, (f"object slipped in the lift check: COM dropped {drop * 1e3:.2f} mm relative to the "
                           f"fingertips; finger {worst + 1} slipped {slip[worst] * 1e3:.2f} mm (tolerance "
                           f"{o.slip_tol * 1e3:g} mm)"), slip, drop
        return True, (f"held without the table (static equilibrium): COM drop {drop * 1e3:.3f} mm, largest finger "
                      f"slip {slip.max() * 1e3:.4f} mm (tolerance {o.slip_tol * 1e3:g} mm)"), slip, drop

    def run(self) -> QuasiStaticResult:
        o, b = self.o, self.body
        t0 = time.perf_counter()
        self.settle()
        t0 = self._tick("settle", t0)
        s_touch, outputs, its = self.approach()
        t0 = self._tick("approach", t0)
        outputs, increments, at_max_depth = self.iterative_closing(s_touch, outputs, its)
        t0 = self._tick("closing", t0)
        advance = self.s.copy()
        closing_state = b.state()
        thresholds = np.array([outputs[out("fn", f)] for f in range(FINGERS)])
        tangential = np.array([outputs[out("ft", f)] for f in range(FINGERS)])
        fnet = np.linalg.norm([outputs[out("fNet", None, ax)] for ax in AXES])
        tnet = np.linalg.norm([outputs[out("tNet", None, ax)] for ax in AXES])
        residuals = {"net_force_rel": float(fnet / self.weight),
                     "net_torque_rel": float(tnet / (self.weight * self.fmu.radius)),
                     "kinetic_energy_rel": 0.0, "force_band_rel": 0.0, "slipping": 0.0,
                     "node_force_max_N": outputs["residual_max"], "node_force_rel": outputs["residual_max"] / self.weight,
                     "at_max_depth": float(at_max_depth)}
        stable, reason, slip, drop = self.lift_check(outputs)
        self._tick("lift", t0)
        lift_state = b.state()
        # the static states are static states of the dynamic model (ct restored): every derivative
        ct = float(self.dyn_params["ct"])
        for key, st in (("closing", closing_state), ("lift", lift_state)):
            for name, value in b.dynamic_derivatives(st, ct).items():
                residuals[f"{key}_dynamic_{name}"] = value
        stats = dict(b.stats)
        stats.update(rhs_evaluations=b.me.n_rhs, rhs_seconds=b.me.rhs_seconds, static_states=len(self.rows))
        stats.update({f"wall_{k}": v for k, v in self.timing.items()})
        return QuasiStaticResult(
            thresholds, tangential, True, None, [None] * FINGERS, stable, reason, slip, drop, pd.DataFrame(self.rows),
            residuals, method="quasistatic", increments=increments, touch_distances=[float(x) for x in s_touch],
            finger_advance=advance, closing_duration=closing_duration(advance, o), stats=stats,
            path=self.track.kind, threshold_counts=self.track.counts(advance), touch_counts=self.track.counts(s_touch),
            snapshots=self.snapshots, states={"closing": closing_state, "lift": lift_state},
            parameters=self.fmu_parameters)

    def close(self) -> None:
        self.body.close()


def close_quasistatic(fmu: BodyFMU, contacts: GraspContacts, parameters: dict, options: ClosingOptions = ClosingOptions(),
                      qs: QuasiStaticOptions = QuasiStaticOptions(), *, mesh, paths=None
                      ) -> ClosingResult:
    """The closing of :func:`orchestrator.sim.closing.close_grasp` (same inputs, same result fields)
    on static equilibria solved by Newton through the FMU's Model Exchange interface.

    ``fmu``: the body FMU (:func:`orchestrator.sim.body.body_fmu`); ``mesh``: the tetrahedral mesh
    it was generated from (checked against the FMU: table shift, volume, node states, centre of
    mass, contact candidates, and the contact geometry at every equilibrium; a mismatch raises
    :class:`~orchestrator.errors.SoftGraspError`), whose tetrahedra give the Jacobian's sparsity
    and whose facets the friction increments. ``contacts``: object frame, m. ``parameters``: FMU
    parameters (SI) as for close_grasp; ``options``: the closing logic (increments, safety, lift
    drop, tolerances), as for close_grasp; ``qs``: the numerics of the static solves; ``paths``:
    optional fingertip-centre waypoints (T, 3, 3) or :class:`~orchestrator.sim.closing.HandPaths`
    (with the motor counts), object frame, as for close_grasp. Every solved state after the settling
    is kept in ``result.snapshots`` (node displacements, for the animation).

    Returns a :class:`QuasiStaticResult` (``method`` "quasistatic", no times, ``increments`` and the
    physical ``closing_duration``; ``stats`` counts RHS evaluations, Newton iterations, Jacobians,
    wall and CPU seconds). When Newton fails or the FMU does not fit the static path (``FMUError``),
    and ``qs.fallback``: the dynamic closing's result, with ``fallback_reason`` saying why.
    """
    t_start, cpu_start = time.perf_counter(), time.process_time()
    try:
        closing = _QuasiStaticClosing(fmu, contacts, parameters, options, qs, mesh, paths)
        try:
            result = closing.run()
        finally:
            closing.close()
        result.stats["wall_total_s"] = time.perf_counter() - t_start
        result.stats["cpu_total_s"] = time.process_time() - cpu_start
        return result
    except (NewtonFailure, FMUError) as exc:
        if not qs.fallback:
            raise
        reason = f"{type(exc).__name__}: {exc}"
    log.warning("quasi-static closing failed (%s): falling back to the dynamic closing", reason)
    t_fallback = time.perf_counter()
    result = close_grasp(fmu, contacts, parameters, options, paths, snapshots=len(mesh.nodes))
    result.fallback_reason = reason
    result.stats.update(wall_quasistatic_attempt_s=t_fallback - t_start, wall_total_s=time.perf_counter() - t_start,
                        cpu_total_s=time.process_time() - cpu_start)
    return result


def static_residual(fmu: BodyFMU, mesh, contacts: GraspContacts, parameters: dict, state: dict,
                    options: ClosingOptions = ClosingOptions(), paths: np.ndarray | None = None) -> dict:
    """Derivatives of the dynamic model at a static state of :func:`close_quasistatic`
    (``result.states["closing"]`` or ``["lift"]``), on a fresh ME instance with close_grasp's
    parameters (``ct`` included): the largest node force imbalance ``node_force_max_N`` (der(v) x
    mass, N) and the largest rates of ``w`` (m/s), ``cv`` (m/s^2) and ``dc`` (m/s). All vanish at a
    static state of the dynamic model."""
    R = float(parameters.get("R", default("R")))
    track = finger_track(contacts, fmu, R, options.approach_gap, paths)
    params = closing_parameters(parameters, options)
    for f in range(FINGERS):
        for k, ax in enumerate(AXES):
            params[fingertip_start(f, ax)] = float(track.starts[f][k])
    weight = float(parameters.get("rho", default("rho"))) * fmu.mass_per_density * G
    body = _StaticBody(fmu, mesh, params, QuasiStaticOptions(), weight)
    try:
        return body.derivatives(state)
    finally:
        body.close()
