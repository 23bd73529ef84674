"""Benchmark the closing stage against a peer simulator: MuJoCo's flex FEM on the same mesh (issue 18, item 5).

In one process, per object (default: the paper's cube):

1. **softgrasp**: the whole closing stage with the committed grasp-body FMU (``fmus/GraspBody*.fmu``;
   ``body_fmu`` reuses it without a build) with the paper's foam and the default ``ClosingOptions``, on
   softgrasp's default path ``close_quasistatic`` (``--closing dynamic``: ``close_grasp``, dynamic
   relaxation in co-simulation). Wall time to static equilibrium and with the lift check; the thresholds.
2. **MuJoCo**: ``flexcomp type="direct" dim="3"`` of the *same* tetrahedral mesh (Saint Venant-Kirchhoff
   linear tets, young/poisson of the foam, lumped node masses rho * V_tet / 4 as in the FMU) on a table
   (lowest node at z = 0, as the closing places it); three rigid spheres R = 10 mm on slide joints along
   the inward contact normals at the project's contacts, 1 mm off the surface, driven by motors whose
   forces ramp to the project's thresholds (part 1) in 0.1 s and are then held until static equilibrium;
   then the same lift check. dt 1 ms, friction 0.5 with elliptic cones.
3. A table of both wall times and their ratio (softgrasp / MuJoCo), printed and written to
   ``bench/results/peer_mujoco.md`` with the machine, the versions and the date.
4. **Indentation at the threshold forces**, per finger, against Hertz
   delta_H = (3 F / (4 E* sqrt(R)))^(2/3), E* = 1/((1 - nu1^2)/E1 + (1 - nu2^2)/E2) (the foam against a
   steel fingertip, 210 GPa, 0.3), F the normal force at equilibrium.
   "Travel past touch": the fingertip-centre advance along the inward normal past the touching point
   (first step in contact, less that step's penetration). "Approach": R - (c - p)·n, the fingertip
   centre c against the *undeformed* surface (contact point p, outward normal n of the mesh on the
   table) carried with the object's rigid motion: translated with its centre of mass ("COM", both
   simulators), or moved by a mass-weighted rigid fit of all nodes ("rigid fit", MuJoCo, whose nodes
   are all visible). The approach is what Hertz predicts (contact penetration + body deformation); the
   travel also holds the object's deformation by the other fingers between the touches. Plus the
   contact penetration: the contact-law ``delta{f}`` (softgrasp, trace) and MuJoCo's deepest contact.
   Plus, on the first object, the peer's sensitivity to its contact and friction settings.

**Static equilibrium**, the closing's definition in both (``orchestrator.sim.closing``, README): over a
50 ms window the net external force on the object (fingers + table + gravity) stays below 5 % of its
weight, the net torque about its centre of mass below 5 % of weight x radius, the kinetic energy below
1e-4 of weight x radius, every finger sticks, and every normal force stays within 1 %. MuJoCo: net force
and torque from the constraint forces on the flex nodes plus gravity; kinetic energy of the nodes with
their true masses; "sticks" = tangential force below 0.99 mu f_n (MuJoCo has no stick flag); tested
after the force ramp. softgrasp's FMU reports the kinetic energy with the inertia scaled x1000 in
numerical time, which for an elastic transient equals the physical kinetic energy, so the same
threshold applies. Each window is 50 ms of its simulator's clock (softgrasp's numerical clock runs
31.6x slower than physical time, so MuJoCo's window is the stricter one).

**Lift check**, both: the table goes down 10 mm in 0.3 s, then 0.5 s hold (numerical time in softgrasp,
physical time in MuJoCo); softgrasp holds the fingertip positions, MuJoCo the motor forces. Held when the object has left the table, its centre of mass dropped less
than 2 mm relative to the fingertips, no finger slipped more than 2 mm and at the end it creeps
relative to the fingertips slower than the closing's ``creep_tol`` (2e-5 m/s numerical; MuJoCo: the
same times sqrt(1000), physical). MuJoCo's slip per finger: the tangential motion, relative to the
sphere centre, of the flex node nearest the contact.

**Times**: wall (``time.perf_counter``) and process CPU (``time.process_time``, less sensitive to other
load on a shared machine), s. "setup": loading the FMU (fmpy validation, unzip,
instantiation) / compiling the MJCF. "to equilibrium": from the start of the stage (setup included) to
the step at which equilibrium is detected; "with lift": to the end of the lift check. Mesh and grasp
synthesis are shared preparation, timed in neither. ``--repeat N`` runs both N times and reports
medians. Ratios are softgrasp over MuJoCo in this run and process, so they compare across machines.

Run: ``.venv/bin/python bench/peer_mujoco.py [--objects cube sphere cylinder] [--repeat N]``
Needs ``mujoco`` >= 4.0 (the ``discrete`` integrator), which is not a runtime dependency of softgrasp.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# project code, in one block (module names may change in a restructure)
from orchestrator.paths import FMU_DIR
from orchestrator.sim.closing import G, close_grasp
from orchestrator.sim.options import ClosingOptions
from orchestrator.sim.body import body_fmu, on_table
from orchestrator.grasp.liftable import paper_grasp
from orchestrator.fmu.cosim import CoSimulation  # noqa: E402

import fmpy  # noqa: E402
import mujoco  # noqa: E402  (the peer; not a softgrasp dependency)

MATERIAL = {"E": 4.928e6, "nu": 0.39, "rho": 50.0, "mu": 0.5}   # Pa, 1, kg/m^3, 1: the paper's foam
R_TIP = 0.01                                                       # m, fingertip radius
STEEL = (210e9, 0.3)                                               # Pa, 1: fingertip (Hertz only)
RESULTS = ROOT / "bench" / "results" / "peer_mujoco.md"
INDENTATION_KEYS = {  # StageRun.indentation keys, by simulator, with their table headings
    "softgrasp": [("advance", "advance past touch"), ("approach_com", "approach (COM)"), ("delta", "contact-law delta")],
    "MuJoCo": [("travel", "travel past touch"), ("approach_com", "approach (COM)"), ("approach_rigid", "approach (rigid fit)"),
               ("penetration", "contact penetration")],
}


# ----------------------------------------------------------------------------- Hertz

def effective_modulus(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """E* = 1/((1 - nu1^2)/E1 + (1 - nu2^2)/E2), Pa."""
    return 1.0 / ((1 - nu1**2) / E1 + (1 - nu2**2) / E2)


def hertz_indentation(F, R: float = R_TIP, E: float = MATERIAL["E"], nu: float = MATERIAL["nu"]) -> np.ndarray:
    """Hertz indentation of a sphere of radius R (m) pressed with F (N) on a half-space: m."""
    e_star = effective_modulus(E, nu, *STEEL)
    return (3 * np.asarray(F, dtype=float) / (4 * e_star * math.sqrt(R))) ** (2 / 3)


# ----------------------------------------------------------------------------- results of one stage

@dataclass
class StageRun:
    """One closing stage (closing + lift check) of one simulator. Seconds, newtons, metres."""

    simulator: str
    setup_s: float                   # FMU load + instantiation, or MJCF compile
    to_equilibrium_s: float | None   # wall time from the stage start to the detection of equilibrium
    with_lift_s: float               # wall time of the whole stage
    sim_equilibrium_s: float | None  # simulator clock at equilibrium (numerical time for softgrasp)
    sim_total_s: float
    steps: int                       # simulator steps of the whole stage (1 ms each)
    steps_to_equilibrium: int | None
    normal_forces: np.ndarray        # (3,) at equilibrium
    held: bool
    verdict: str
    indentation: dict = field(default_factory=dict)  # name -> (3,) m, see INDENTATION_KEYS
    cpu_to_equilibrium_s: float | None = None        # process CPU time, same intervals as the wall times
    cpu_with_lift_s: float | None = None
    extra: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- part 1: softgrasp

@contextmanager
def step_clock():
    """Record the end time (``time.perf_counter()``), the process CPU time at the end and the wall duration
    of every ``CoSimulation.step`` (fmpy doStep, inputs, outputs, log): entry k-1 closes trace row k."""
    ends: list[float] = []
    cpu_ends: list[float] = []
    durations: list[float] = []
    original = CoSimulation.step

    def timed(self, *args, **kwargs):
        start = time.perf_counter()
        out = original(self, *args, **kwargs)
        ends.append(time.perf_counter())
        cpu_ends.append(time.process_time())
        durations.append(ends[-1] - start)
        return out

    CoSimulation.step = timed
    try:
        yield ends, cpu_ends, durations
    finally:
        CoSimulation.step = original


def run_softgrasp(mesh, contacts) -> StageRun:
    """The closing stage of softgrasp: ``close_grasp`` on the committed body FMU (no build)."""
    fmu = body_fmu(mesh, contacts, R=R_TIP)
    if fmu.path.parent.resolve() != FMU_DIR.resolve():
        print(f"note: not a committed FMU: {fmu.path} (built in {fmu.codegen_s + fmu.compile_s:.0f} s)", flush=True)
    t0, cpu0 = time.perf_counter(), time.process_time()
    with step_clock() as (stamps, cpu_stamps, durations):
        res = close_grasp(fmu, contacts, MATERIAL, ClosingOptions())
    t_end, cpu_end = time.perf_counter(), time.process_time()
    tr = res.trace
    times = tr.time.to_numpy()
    setup = stamps[0] - durations[0] - t0          # everything before the first step
    to_eq, cpu_to_eq, k = None, None, None
    if res.equilibrium_time is not None:
        k = int(np.argmin(np.abs(times - res.equilibrium_time)))  # steps to equilibrium
        to_eq, cpu_to_eq = stamps[k - 1] - t0, cpu_stamps[k - 1] - cpu0
    in_step = {"closing": float(np.sum(durations[:k])), "lift": float(np.sum(durations[k:]))} if k else {}
    return StageRun("softgrasp", setup, to_eq, t_end - t0, res.equilibrium_time, float(times[-1]), len(stamps), k,
                    np.asarray(res.thresholds, dtype=float), bool(res.stable), res.reason,
                    softgrasp_indentation(tr[tr.phase == "close"], mesh, contacts), cpu_to_eq, cpu_end - cpu0,
                    {"fmu": fmu.path.name, "tangential": np.asarray(res.tangential, dtype=float), "in_step_s": in_step})


def run_softgrasp_quasistatic(mesh, contacts) -> StageRun:
    """The closing stage of softgrasp on its default path: ``close_quasistatic`` (Newton on the body
    FMU's static residual through Model Exchange) on the committed body FMU. To equilibrium: from the
    call to the start of the lift check (FMU load, settle, touch, iterative closing, the holding
    capacity); with lift: the whole call (the lift check by continuation, and the final check that
    both static states are static states of the dynamic model). No time steps: ``steps`` counts the
    solved static states; ``sim_*`` are None (the path has no clock)."""
    from orchestrator.sim import quasistatic as qs_module

    fmu = body_fmu(mesh, contacts, R=R_TIP)
    if fmu.path.parent.resolve() != FMU_DIR.resolve():
        print(f"note: not a committed FMU: {fmu.path} (built in {fmu.codegen_s + fmu.compile_s:.0f} s)", flush=True)
    marks: dict = {}
    original = qs_module._QuasiStaticClosing.lift_check

    def lift_check(self, *args, **kwargs):   # the moment the thresholds are known
        marks["wall"], marks["cpu"] = time.perf_counter(), time.process_time()
        return original(self, *args, **kwargs)

    qs_module._QuasiStaticClosing.lift_check = lift_check
    try:
        t0, cpu0 = time.perf_counter(), time.process_time()
        res = qs_module.close_quasistatic(fmu, contacts, MATERIAL, ClosingOptions(), mesh=mesh)
        t_end, cpu_end = time.perf_counter(), time.process_time()
    finally:
        qs_module._QuasiStaticClosing.lift_check = original
    if res.method != "quasistatic":
        print(f"note: the quasi-static path fell back to the dynamic one: {res.fallback_reason}", flush=True)
    st = res.stats
    setup = (marks["wall"] - t0) - sum(st.get(f"wall_{k}_s", 0.0) for k in ("settle", "approach", "closing")) if marks else 0.0
    tr = res.trace
    n_close = int((tr.phase == "close").sum())
    try:
        ind = softgrasp_indentation(tr[tr.phase == "close"], mesh, contacts)
    except KeyError:
        ind = {k: np.full(3, np.nan) for k, _ in INDENTATION_KEYS["softgrasp"]}
    return StageRun("softgrasp", setup, marks["wall"] - t0 if marks else None, t_end - t0, None, None, len(tr), n_close,
                    np.asarray(res.thresholds, dtype=float), bool(res.stable), res.reason, ind,
                    marks["cpu"] - cpu0 if marks else None, cpu_end - cpu0,
                    {"fmu": fmu.path.name, "tangential": np.asarray(res.tangential, dtype=float), "quasistatic": True,
                     "method": res.method, "fallback": res.fallback_reason, "increments": res.increments,
                     "rhs": st.get("rhs_evaluations"), "rhs_seconds": st.get("rhs_seconds"),
                     "closing_duration_s": res.closing_duration})


def softgrasp_indentation(close, mesh, contacts) -> dict:
    """Per finger from the closing trace (rows up to equilibrium), m: the fingertip-centre advance along the
    inward normal past the touching point (first row with f_n > 0, less that row's penetration); the
    approach R - (c - p)·n of the centre c to the undeformed surface (contact point p, outward normal n)
    translated with the object's centre of mass; the contact-law penetration at equilibrium."""
    nodes, shift = on_table(np.asarray(mesh.nodes))
    masses = np.asarray(mesh.node_masses(MATERIAL["rho"]), dtype=float)
    com_ref = masses @ nodes / masses.sum()
    com = close[[f"com{ax}" for ax in "xyz"]].to_numpy()
    out = {k: np.full(3, np.nan) for k, _ in INDENTATION_KEYS["softgrasp"]}
    for f in range(3):
        n = np.asarray(contacts.normals[f])
        p = contacts.points[f] + np.array([0.0, 0.0, shift])
        centre = close[[f"c{f}{ax}" for ax in "xyz"]].to_numpy()
        delta = close[f"delta{f}"].to_numpy()
        out["delta"][f] = delta[-1]
        out["approach_com"][f] = R_TIP - (centre[-1] - p - (com[-1] - com_ref)) @ n
        touched = np.flatnonzero(close[f"fn{f}"].to_numpy() > 0)
        if len(touched):
            i = touched[0]
            out["advance"][f] = (centre[-1] - centre[i]) @ -n + delta[i]
    return out


# ----------------------------------------------------------------------------- part 2: MuJoCo

@dataclass(frozen=True)
class MujocoOptions:
    """The peer's model and closing settings (SI). The report says why each non-default one is needed."""

    dt: float = 1e-3                 # s
    integrator: str = "discrete"     # MuJoCo 4 integrates 3D flex elasticity only under `discrete`
    solver: str = "CG"
    iterations: int = 1000           # also caps the flex's M + h^2 K smooth solve (under-converged at 100)
    impratio: float = 100.0          # elliptic cones: friction rows 100x stiffer than the normal (less creep)
    solref: tuple = (0.002, 1.0)     # contact time constant (s, 2 dt) and damping ratio (MuJoCo: 0.02 1)
    solimp: tuple = (0.99, 0.9999, 0.001, 0.5, 2.0)  # contact impedance (MuJoCo: 0.9 0.95 0.001 0.5 2)
    gap: float = 1e-3                # m, initial clearance between sphere and surface
    ramp: float = 0.1                # s, motor force ramp 0 -> threshold
    tip_damping: float = 20.0        # N s/m, slide-joint damping of each fingertip
    flex_damping: float = 0.0        # s, Rayleigh damping of the FEM
    t_max: float = 3.0               # s, give up the closing after this
    window: float = 0.05             # s
    force_tol: float = 0.05          # of the weight
    energy_tol: float = 1e-4         # of weight x radius
    band_tol: float = 0.01
    stick_ratio: float = 0.99        # "sticks": tangential force below this x mu x normal force
    lift_drop: float = 0.01          # m
    lift_time: float = 0.3           # s
    lift_hold: float = 0.5           # s
    slip_tol: float = 2e-3           # m
    creep_tol: float = 2e-5 * math.sqrt(1000.0)  # m/s: the closing's creep_tol in physical time


def _fmt(a) -> str:
    return " ".join(f"{x:.9g}" for x in np.ravel(a))


def mujoco_xml(nodes: np.ndarray, tets: np.ndarray, centres: np.ndarray, axes: np.ndarray, mass: float,
               o: MujocoOptions) -> str:
    """MJCF of the grasp (SI): a mocap table box (top at z = 0), three spheres on slide joints along
    ``axes`` starting at ``centres``, each with a motor, and the flex of ``nodes``/``tets``."""
    mu = MATERIAL["mu"]
    sol = f'solref="{_fmt(o.solref)}" solimp="{_fmt(o.solimp)}"'
    tips = "\n".join(f'''    <body name="tip{f}" pos="{_fmt(centres[f])}" gravcomp="1">
      <joint name="slide{f}" type="slide" axis="{_fmt(axes[f])}" damping="{o.tip_damping:g}"/>
      <geom name="tip{f}" type="sphere" size="{R_TIP:g}" density="7850" friction="{mu:g}" {sol}/>
    </body>''' for f in range(3))
    motors = "\n".join(f'    <motor name="m{f}" joint="slide{f}"/>' for f in range(3))
    return f'''<mujoco model="peer_grasp">
  <option timestep="{o.dt:g}" integrator="{o.integrator}" solver="{o.solver}" iterations="{o.iterations}"
          cone="elliptic" impratio="{o.impratio:g}"/>
  <worldbody>
    <body name="table" mocap="true" pos="0 0 -0.05">
      <geom name="table" type="box" size="0.3 0.3 0.05" friction="{mu:g}" {sol}/>
    </body>
{tips}
    <flexcomp name="obj" type="direct" dim="3" radius="0" mass="{mass:.9g}" point="{_fmt(nodes)}" element="{_fmt(tets)}">
      <contact condim="3" friction="{mu:g}" selfcollide="none" {sol}/>
      <elasticity young="{MATERIAL['E']:g}" poisson="{MATERIAL['nu']:g}" damping="{o.flex_damping:g}"/>
    </flexcomp>
  </worldbody>
  <actuator>
{motors}
  </actuator>
</mujoco>'''


class MujocoGrasp:
    """The compiled peer model and vectorised read-outs for the equilibrium test (SI)."""

    def __init__(self, mesh, contacts, o: MujocoOptions):
        nodes, shift = on_table(np.asarray(mesh.nodes))
        self.masses = np.asarray(mesh.node_masses(MATERIAL["rho"]), dtype=float)  # kg, rho * V_tet / 4 lumped
        self.mass = float(self.masses.sum())
        self.weight = self.mass * G
        self.axes = -np.asarray(contacts.normals, dtype=float)                      # inward
        points = contacts.points + np.array([0.0, 0.0, shift])
        xml = mujoco_xml(nodes, np.asarray(mesh.tets), points - (R_TIP + o.gap) * self.axes, self.axes, self.mass, o)
        spec = mujoco.MjSpec.from_string(xml)
        for i, m_i in enumerate(self.masses):                                       # flexcomp splits mass evenly
            spec.body(f"obj_{i}").mass = float(m_i)
        with warnings.catch_warnings():  # MuJoCo 4.0.1 warns "no equality constraints or passive forces" for
            warnings.filterwarnings("ignore", message=".*no equality constraints or passive forces")  # elastic 3D flexes
            self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.node_bodies = np.array([m.body(f"obj_{i}").id for i in range(len(nodes))])
        self.dofs = (m.body_dofadr[self.node_bodies][:, None] + np.arange(3)).ravel()  # x, y, z slides per node
        self.tip_geoms = np.array([m.geom(f"tip{f}").id for f in range(3)])
        self.tip_bodies = np.array([m.geom_bodyid[i] for i in self.tip_geoms])
        self.tip_qpos = np.array([m.jnt_qposadr[m.joint(f"slide{f}").id] for f in range(3)])
        self.table_geom = m.geom("table").id
        self.nodes_ref = nodes                                                      # undeformed, on the table
        self.points_ref, self.normals_ref = points, np.asarray(contacts.normals, dtype=float)
        com0 = self.masses @ nodes / self.mass
        self.com_ref = com0
        self.radius = float(np.linalg.norm(nodes - com0, axis=1).max())  # as BodyFMU.radius
        self.gravity = np.asarray(m.opt.gravity, dtype=float)

    def nodes(self) -> np.ndarray:
        return self.data.xpos[self.node_bodies].copy()

    def tips(self) -> np.ndarray:
        return self.data.xpos[self.tip_bodies].copy()

    def com(self) -> np.ndarray:
        return self.masses @ self.data.xpos[self.node_bodies] / self.mass

    def finger_forces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per finger: normal force on the object (N), tangential force (N), contact count, deepest
        penetration (m)."""
        d = self.data
        n = d.ncon
        fn, ft, count, pen = np.zeros(3), np.zeros(3), np.zeros(3, int), np.zeros(3)
        if n == 0:
            return fn, ft, count, pen
        con = d.contact
        geom = np.asarray(con.geom[:n])
        adr = np.asarray(con.efc_address[:n])
        dist = np.asarray(con.dist[:n])
        frame = np.asarray(con.frame[:n]).reshape(n, 3, 3)
        ok = adr >= 0
        f_loc = np.zeros((n, 3))
        for k in range(3):                               # elliptic cones: normal, then the two frictions
            f_loc[ok, k] = d.efc_force[adr[ok] + k]
        f_world = np.einsum("ni,nij->nj", f_loc, frame)  # force on geom[1] from geom[0]
        for f in range(3):
            for side, sign in ((0, 1.0), (1, -1.0)):     # on the flex: + when the sphere is geom[0]
                mask = geom[:, side] == self.tip_geoms[f]
                if not mask.any():
                    continue
                vec = sign * f_world[mask].sum(axis=0)
                fn[f] += vec @ self.axes[f]
                ft[f] = float(np.linalg.norm(vec - (vec @ self.axes[f]) * self.axes[f]))
                count[f] += int(mask.sum())
                pen[f] = max(pen[f], float(-dist[mask].min()))
        return fn, ft, count, pen

    def table_contacts(self) -> int:
        d = self.data
        return int((np.asarray(d.contact.geom[:d.ncon]) == self.table_geom).any(axis=1).sum()) if d.ncon else 0

    def residuals(self) -> tuple[float, float, float]:
        """Net external force / weight, net torque about the COM / (weight x radius), kinetic energy /
        (weight x radius)."""
        d = self.data
        x = d.xpos[self.node_bodies]
        com = self.masses @ x / self.mass
        f = d.qfrc_constraint[self.dofs].reshape(-1, 3) + self.masses[:, None] * self.gravity
        v = d.qvel[self.dofs].reshape(-1, 3)
        wr = self.weight * self.radius
        return (float(np.linalg.norm(f.sum(axis=0)) / self.weight), float(np.linalg.norm(np.cross(x - com, f).sum(axis=0)) / wr),
                0.5 * float(self.masses @ (v * v).sum(axis=1)) / wr)


def rigid_fit(x0: np.ndarray, x1: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation (Kabsch, weights ``w``) that best map points ``x0`` onto ``x1``."""
    c0, c1 = w @ x0 / w.sum(), w @ x1 / w.sum()
    u, _, vt = np.linalg.svd(((x0 - c0) * w[:, None]).T @ (x1 - c1))
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rot = vt.T @ s @ u.T
    return rot, c1 - rot @ c0


def run_mujoco(mesh, contacts, thresholds: np.ndarray, o: MujocoOptions = MujocoOptions(), lift: bool = True) -> StageRun:
    """The peer's closing stage: motor forces ramped to ``thresholds`` (N) and held to equilibrium, then
    the lift check (skipped with ``lift=False``)."""
    mu = MATERIAL["mu"]
    t0, cpu0 = time.perf_counter(), time.process_time()
    g = MujocoGrasp(mesh, contacts, o)
    m, d = g.model, g.data
    setup = time.perf_counter() - t0
    window_n = max(2, int(round(o.window / o.dt)))
    n_ramp = int(round(o.ramp / o.dt))
    n_max = int(round(o.t_max / o.dt))
    hist = {k: [] for k in ("fnet", "tnet", "ke", "fn", "stick")}
    touch: list[float | None] = [None, None, None]  # slide position at the touching point
    eq_step, step = None, 0
    while step < n_max:
        d.ctrl[:] = thresholds * min(1.0, (step + 1) / n_ramp)
        mujoco.mj_step(m, d)
        step += 1
        fn, ft, count, pen = g.finger_forces()
        for f in range(3):
            if touch[f] is None and count[f] > 0:  # the touching point: this position less this penetration
                touch[f] = float(d.qpos[g.tip_qpos[f]]) - pen[f]
        fnet, tnet, ke = g.residuals()
        for k, v in (("fnet", fnet), ("tnet", tnet), ("ke", ke), ("fn", fn)):
            hist[k].append(v)
        hist["stick"].append(bool(np.all(ft < o.stick_ratio * mu * np.maximum(fn, 1e-12))))
        if step >= n_ramp + window_n:
            w = slice(-window_n, None)
            fns = np.array(hist["fn"][w])
            band = float(((fns.max(0) - fns.min(0)) / np.maximum(np.abs(fns).max(0), 1e-9)).max())
            if (max(hist["fnet"][w]) < o.force_tol and max(hist["tnet"][w]) < o.force_tol
                    and max(hist["ke"][w]) < o.energy_tol and band < o.band_tol and all(hist["stick"][w])
                    and np.all(fns[-1] > 0)):
                eq_step = step
                break
    t_eq = time.perf_counter() - t0 if eq_step is not None else None
    cpu_eq = time.process_time() - cpu0 if eq_step is not None else None
    fn_eq, ft_eq, _, pen_eq = g.finger_forces()
    extra = {"tangential": ft_eq, "residuals": g.residuals(), "solver_iters": int(d.solver_niter[0]),
             "warnings": {i: int(w.number) for i, w in enumerate(d.warning) if w.number}}
    indentation = mujoco_indentation(g, touch, pen_eq)
    if eq_step is None:
        return StageRun("MuJoCo", setup, None, time.perf_counter() - t0, None, d.time, step, None, fn_eq, False,
                        f"no static equilibrium within {o.t_max:g} s (residuals {np.round(extra['residuals'], 4)})",
                        indentation, None, time.process_time() - cpu0, extra)
    held, verdict, steps = False, "lift check not run", 0
    if lift:
        held, verdict, info = lift_check(g, o)
        extra.update(info)
        steps = info["steps"]
    return StageRun("MuJoCo", setup, t_eq, time.perf_counter() - t0, eq_step * o.dt, d.time, step + steps, eq_step,
                    fn_eq, held, verdict, indentation, cpu_eq, time.process_time() - cpu0, extra)


def mujoco_indentation(g: MujocoGrasp, touch: list, penetration: np.ndarray) -> dict:
    """Per finger in the current state, m: the sphere-centre travel past the touching point (``touch``:
    slide position at first contact less that step's penetration); the approach R - (c - p)·n of the
    centre c to the undeformed surface (contact point p, outward normal n) translated with the centre
    of mass, and moved by the mass-weighted rigid fit of all nodes (penetration + body deformation);
    the deepest contact penetration."""
    q, tips, com, nodes = g.data.qpos[g.tip_qpos], g.tips(), g.com(), g.nodes()
    rot, shift = rigid_fit(g.nodes_ref, nodes, g.masses)
    out = {k: np.full(3, np.nan) for k, _ in INDENTATION_KEYS["MuJoCo"]}
    out["penetration"] = np.asarray(penetration, dtype=float).copy()
    for f in range(3):
        p, n = g.points_ref[f], g.normals_ref[f]
        out["approach_com"][f] = R_TIP - (tips[f] - p - (com - g.com_ref)) @ n
        out["approach_rigid"][f] = R_TIP - (tips[f] - (rot @ p + shift)) @ (rot @ n)
        if touch[f] is not None:
            out["travel"][f] = q[f] - touch[f]
    return out


def lift_check(g: MujocoGrasp, o: MujocoOptions) -> tuple[bool, str, dict]:
    """Lower the table by ``lift_drop`` in ``lift_time`` and hold ``lift_hold``, motor forces held (SI)."""
    m, d = g.model, g.data
    z0 = float(d.mocap_pos[0, 2])
    n_lower, n_hold = int(round(o.lift_time / o.dt)), int(round(o.lift_hold / o.dt))
    window_n = max(2, int(round(o.window / o.dt)))
    x, tips = g.nodes(), g.tips()
    # the object's material point at each fingertip: the node nearest the contact
    anchor = [int(np.argmin(np.linalg.norm(x - (c + R_TIP * a), axis=1))) for c, a in zip(tips, g.axes)]
    rel0 = x[anchor] - tips
    com0, tips0 = g.com(), tips.mean(axis=0)
    rel_z = []
    for i in range(n_lower + n_hold):
        d.mocap_pos[0, 2] = z0 - o.lift_drop * min(1.0, (i + 1) / n_lower)
        mujoco.mj_step(m, d)
        rel_z.append(g.com()[2] - g.tips()[:, 2].mean())
    x, tips = g.nodes(), g.tips()
    rel = x[anchor] - tips - rel0
    slip = np.array([np.linalg.norm(r - (r @ a) * a) for r, a in zip(rel, g.axes)])
    drop = float(-((g.com() - tips.mean(axis=0)) - (com0 - tips0))[2])
    creep = float(-(rel_z[-1] - rel_z[-window_n]) / ((window_n - 1) * o.dt))
    left = g.table_contacts() == 0
    worst = int(np.argmax(slip))
    info = {"steps": n_lower + n_hold, "com_drop": drop, "slip": slip, "creep": creep}
    if not left:
        return False, "the object still rests on the lowered table", info
    if creep > o.creep_tol:
        return False, f"creeps out: {creep * 1e3:.3f} mm/s at the end, COM drop {drop * 1e3:.2f} mm", info
    if drop > o.slip_tol or slip.max() > o.slip_tol:
        return False, f"slipped: COM drop {drop * 1e3:.2f} mm, finger {worst + 1} {slip[worst] * 1e3:.2f} mm", info
    return True, (f"held without the table: COM drop {drop * 1e3:.2f} mm, largest finger slip {slip.max() * 1e3:.3f} mm, "
                  f"final creep {creep * 1e3:.4f} mm/s"), info


# ----------------------------------------------------------------------------- the peer's settings

SENSITIVITY = [  # (label, changes to MujocoOptions): each changes one setting of the benchmark's peer model
    ("MuJoCo default contact (solref 0.02 1, solimp 0.9 0.95)", {"solref": (0.02, 1.0), "solimp": (0.9, 0.95, 0.001, 0.5, 2.0)}),
    ("default solimp (0.9 0.95), solref 0.002 1", {"solimp": (0.9, 0.95, 0.001, 0.5, 2.0)}),
    ("default solref (0.02 1), solimp 0.99 0.9999", {"solref": (0.02, 1.0)}),
    ("impratio 1", {"impratio": 1.0}),
    ("impratio 10", {"impratio": 10.0}),
]


def sensitivity(mesh, contacts, thresholds: np.ndarray) -> list[tuple[str, StageRun]]:
    """The peer's closing stage with one setting changed at a time (``t_max`` 1 s: a failing variant is
    not worth 3 s of simulation)."""
    rows = []
    for label, change in SENSITIVITY:
        o = dataclasses.replace(MujocoOptions(), t_max=1.0, **change)
        run = run_mujoco(mesh, contacts, thresholds, o)
        print(f"  sensitivity: {label}: {describe(run)}", flush=True)
        rows.append((label, run))
    return rows


# ----------------------------------------------------------------------------- part 3: report

def machine() -> str:
    """'N cores, <lscpu model name>'."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        model = next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        model = platform.processor() or "unknown CPU"
    return f"{os.cpu_count()} cores, {model}"


def versions() -> str:
    return (f"mujoco {mujoco.__version__}, fmpy {fmpy.__version__}, numpy {np.__version__}, "
            f"Python {platform.python_version()}")


def describe(run: StageRun) -> str:
    eq = f"{run.to_equilibrium_s:.2f} s" if run.to_equilibrium_s is not None else "none"
    return (f"{run.simulator}: to equilibrium {eq}, with lift {run.with_lift_s:.2f} s, forces "
            f"{_forces(run.normal_forces)} N, {'held' if run.held else 'NOT held'} ({run.verdict})")


def _forces(f) -> str:
    return " / ".join(f"{x:.3f}" for x in f)


def _s(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None or b <= 0 else f"{a / b:.1f}"


def median(values: list) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if len(vals) == len(values) and vals else None


def spread(values: list) -> str:
    vals = [v for v in values if v is not None]
    return f" ({min(vals):.2f}-{max(vals):.2f})" if len(vals) > 1 else ""


def _per_step_closing(r: StageRun) -> float | None:
    if r.extra.get("quasistatic"):
        return None
    return None if r.to_equilibrium_s is None else 1e3 * (r.to_equilibrium_s - r.setup_s) / r.steps_to_equilibrium


def _per_step_lift(r: StageRun) -> float | None:
    if r.extra.get("quasistatic"):
        return None
    n = r.steps - (r.steps_to_equilibrium or 0)
    return None if r.to_equilibrium_s is None or n <= 0 else 1e3 * (r.with_lift_s - r.to_equilibrium_s) / n


WALL_METRICS = [  # (label, value of a StageRun, digits)
    ("setup (FMU load / MJCF compile), s", lambda r: r.setup_s, 3),
    ("to static equilibrium, s", lambda r: r.to_equilibrium_s, 2),
    ("with the lift check, s", lambda r: r.with_lift_s, 2),
    ("CPU time to static equilibrium, s", lambda r: r.cpu_to_equilibrium_s, 2),
    ("CPU time with the lift check, s", lambda r: r.cpu_with_lift_s, 2),
    ("per 1 ms step while closing, ms", _per_step_closing, 2),
    ("per 1 ms step in the lift check, ms", _per_step_lift, 2),
]


def wall_table(results: dict) -> list[str]:
    """Markdown rows: per object and measure, the medians of both simulators and their ratio."""
    lines = ["| object | time | softgrasp | MuJoCo | softgrasp / MuJoCo |", "|---|---|---|---|---|"]
    for name, (sg_runs, mj_runs) in results.items():
        for label, value, digits in WALL_METRICS:
            a, b = [value(r) for r in sg_runs], [value(r) for r in mj_runs]
            lines.append(f"| {name} | {label} | {_s(median(a), digits)}{spread(a)} | {_s(median(b), digits)}{spread(b)} | "
                         f"{_ratio(median(a), median(b))} |")
    return lines


def wall_notes(results: dict) -> list[str]:
    """What the wall times contain: softgrasp's share inside ``CoSimulation.step``, MuJoCo's earliest
    possible equilibrium."""
    o = MujocoOptions()
    lines = []
    for name, (sg_runs, mj_runs) in results.items():
        sg, mj = sg_runs[0], mj_runs[0]
        if sg.to_equilibrium_s is not None and sg.extra.get("in_step_s"):
            inside = sg.extra["in_step_s"]
            lines.append(f"- {name}, softgrasp: {100 * inside['closing'] / (sg.to_equilibrium_s - sg.setup_s):.0f} % of the "
                         f"closing's wall time and {100 * inside['lift'] / (sg.with_lift_s - sg.to_equilibrium_s):.0f} % of the "
                         "lift check's is inside `CoSimulation.step` (fmpy doStep, inputs, outputs, log); the rest is the "
                         "closing's own Python (equilibrium window, holding capacity).")
        if mj.sim_equilibrium_s is not None:
            lines.append(f"- {name}, MuJoCo: equilibrium at {mj.sim_equilibrium_s:.3f} s of physical time; the earliest "
                         f"possible is the force ramp + one window = {o.ramp + o.window:.3f} s. MuJoCo is given the "
                         "thresholds; softgrasp searches them (iterative closing: settle, check the holding capacity, "
                         "close by one increment), so the two closings do different work on the same grasp. MuJoCo "
                         f"warnings in the closing: {mj.extra.get('warnings') or 'none'}.")
    return lines


def outcome_table(results: dict) -> list[str]:
    lines = ["| object | simulator | simulated time to equilibrium s | steps to equilibrium + lift | normal forces at equilibrium N | lift check |",
             "|---|---|---|---|---|---|"]
    for name, runs in results.items():
        for run in (runs[0][0], runs[1][0]):
            clock = ("no clock: static states" if run.extra.get("quasistatic") else
                     "numerical" if run.simulator == "softgrasp" else "physical")
            lift_steps = run.steps - (run.steps_to_equilibrium or 0)
            lines.append(f"| {name} | {run.simulator} | {_s(run.sim_equilibrium_s, 3)} ({clock}) | "
                         f"{run.steps_to_equilibrium} + {lift_steps} | "
                         f"{_forces(run.normal_forces)} | {'held' if run.held else 'NOT held'}: {run.verdict} |")
    return lines


def indentation_table(name: str, sg: StageRun, mj: StageRun, header: bool = True) -> list[str]:
    """Markdown rows per finger: force, Hertz, each indentation measure in mm with its ratio to Hertz, and
    the body deformation (approach (COM) less the contact penetration) of both body models."""
    cols = [("softgrasp", k, h) for k, h in INDENTATION_KEYS["softgrasp"]] + [("MuJoCo", k, h) for k, h in INDENTATION_KEYS["MuJoCo"]]
    head = ("| object | finger | F N (softgrasp / MuJoCo) | Hertz delta_H mm | " + " | ".join(f"{s} {h} mm (/H)" for s, _, h in cols)
            + " | body deformation mm, softgrasp / MuJoCo |")
    lines = [head, "|" + "---|" * (5 + len(cols))] if header else []
    h_sg, h_mj = hertz_indentation(sg.normal_forces), hertz_indentation(mj.normal_forces)
    body_sg = sg.indentation["approach_com"] - sg.indentation["delta"]
    body_mj = mj.indentation["approach_com"] - mj.indentation["penetration"]
    for f in range(3):
        cells = []
        for sim, key, _ in cols:
            run, h = (sg, h_sg) if sim == "softgrasp" else (mj, h_mj)
            v = run.indentation[key][f]
            cells.append("-" if not np.isfinite(v) else f"{v * 1e3:.4f} ({v / h[f]:.2f})")
        lines.append(f"| {name} | {f + 1} | {sg.normal_forces[f]:.3f} / {mj.normal_forces[f]:.3f} | {h_sg[f] * 1e3:.4f} | "
                     + " | ".join(cells) + f" | {body_sg[f] * 1e3:.4f} / {body_mj[f] * 1e3:.4f} |")
    return lines


def sensitivity_table(name: str, base: StageRun, rows: list) -> list[str]:
    lines = ["| MuJoCo variant | to equilibrium s | stage total s | normal forces N | contact penetration mm (/H) | "
             "approach (rigid fit) mm (/H) | lift check |", "|---|---|---|---|---|---|---|"]
    for label, run in [(f"this benchmark's settings ({name})", base)] + rows:
        h = hertz_indentation(run.normal_forces)
        settled = run.to_equilibrium_s is not None  # no Hertz ratio of a state that is not an equilibrium

        def cells(values):
            return " / ".join("-" if not np.isfinite(v) else f"{v * 1e3:.3f}" + (f" ({v / hh:.1f})" if settled else "")
                              for v, hh in zip(values, h))
        lines.append(f"| {label} | {_s(run.to_equilibrium_s)} | {_s(run.with_lift_s)} | {_forces(run.normal_forces)} | "
                     f"{cells(run.indentation['penetration'])} | {cells(run.indentation['approach_rigid'])} | "
                     f"{'held' if run.held else 'NOT held'}: {run.verdict} |")
    return lines


def write_report(results: dict, sens: tuple | None, repeat: int, path: Path = RESULTS) -> str:
    """The Markdown report (returned and written to ``path``)."""
    o = MujocoOptions()
    lines = [
        "# Peer benchmark: softgrasp closing against MuJoCo flex FEM (`bench/peer_mujoco.py`)", "",
        f"Machine: {machine()}; {versions()}; {time.strftime('%Y-%m-%d')}. Shared machine: absolute seconds are "
        "noisy, the ratios (softgrasp / MuJoCo, same process, run back to back) are the result; the process CPU times "
        "(`time.process_time`, both single-threaded) are less sensitive to other load than the wall times. "
        f"{'Medians of ' + str(repeat) + ' runs (range in brackets).' if repeat > 1 else 'One run.'}", "",
        (("softgrasp: `close_quasistatic` (its default path: Newton on the body FMU's static residual through Model "
          "Exchange, no time steps; to equilibrium = up to the start of its lift check, with the FMU load) on the committed "
          "body FMU, paper foam (E 4.928 MPa, nu 0.39, rho 50 kg/m^3, mu 0.5), default `ClosingOptions`; it searches the "
          "thresholds (touch, iterative closing, holding capacity) and then runs the same lift check by continuation. ")
         if any(r[0][0].extra.get("quasistatic") for r in results.values()) else
         "softgrasp: `close_grasp` on the committed body FMU, paper foam (E 4.928 MPa, nu 0.39, rho 50 kg/m^3, mu 0.5), "
         "default `ClosingOptions` (dt 1 ms, inertia x1000). ") + "MuJoCo: the same tet mesh as `flexcomp type=\"direct\" dim=\"3\"` "
        "(lumped node masses), spheres R 10 mm on slide joints at the same contacts, motor forces ramped in "
        f"{o.ramp:g} s to softgrasp's thresholds and held; dt {o.dt * 1e3:g} ms, integrator `{o.integrator}`, solver "
        f"{o.solver} with {o.iterations} iterations, elliptic cones, impratio {o.impratio:g}, friction 0.5, contact solref "
        f"{_fmt(o.solref)}, solimp {_fmt(o.solimp)}, sphere joint damping {o.tip_damping:g} N s/m. Static equilibrium and "
        "the lift check as in the closing (see the script's docstring: 50 ms window of each simulator's clock; net force < 5 % "
        "of the weight, net torque < 5 % of weight x radius, kinetic energy < 1e-4 weight x radius, sticking, normal forces "
        "within 1 %).", "",
        "## Times", "", *wall_table(results), "", *wall_notes(results), "",
        "## Outcome", "", *outcome_table(results), "",
        "## Indentation at the threshold forces", "",
        "Hertz delta_H = (3F / (4 E* sqrt(R)))^(2/3), E* of the foam against steel (210 GPa, 0.3), F each simulator's "
        "normal force at equilibrium; ratios to Hertz in brackets. Travel past touch: fingertip-centre advance along the "
        "inward normal past the touching point. Approach: R - (c - p)·n, fingertip centre c against the undeformed surface "
        "(contact point p, outward normal n) carried with the object's rigid motion, by its centre of mass (COM) or by a "
        "mass-weighted rigid fit of all nodes (MuJoCo): contact penetration + body deformation, the quantity Hertz predicts. "
        "softgrasp's contact-law delta alone is (2/3)^(2/3) = 0.763 of Hertz at any force (its K = 2 E* sqrt(R) is 1.5x "
        "Hertz's 4/3 E* sqrt(R)); MuJoCo's contact penetration is that of its soft-constraint contact.", "",
    ]
    for i, (name, (sg_runs, mj_runs)) in enumerate(results.items()):
        lines += indentation_table(name, sg_runs[0], mj_runs[0], header=i == 0)
    if sens is not None:
        name, base, rows = sens
        lines += ["", f"## The peer's settings ({name}; one setting changed per row, closing capped at 1 s)", "",
                  *sensitivity_table(name, base, rows)]
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


# ----------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", nargs="+", default=["cube"], choices=["cube", "sphere", "cylinder"],
                    help="the paper's objects to run (default: cube; sphere and cylinder take longer)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of both simulators per object (medians reported)")
    ap.add_argument("--no-sensitivity", action="store_true", help="skip the peer's settings table")
    ap.add_argument("--out", type=Path, default=RESULTS, help=f"report path (default {RESULTS.relative_to(ROOT)})")
    ap.add_argument("--closing", choices=["quasistatic", "dynamic"], default="quasistatic",
                    help="softgrasp's closing path (default: quasistatic, softgrasp's default)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    results, sens = {}, None
    for name in args.objects:
        mesh, contacts = paper_grasp(name)
        sg_runs, mj_runs = [], []
        for i in range(args.repeat):
            sg = run_softgrasp_quasistatic(mesh, contacts) if args.closing == "quasistatic" else run_softgrasp(mesh, contacts)
            print(f"{name} [{i + 1}/{args.repeat}] {describe(sg)}", flush=True)
            mj = run_mujoco(mesh, contacts, sg.normal_forces)
            print(f"{name} [{i + 1}/{args.repeat}] {describe(mj)}", flush=True)
            sg_runs.append(sg), mj_runs.append(mj)
        results[name] = (sg_runs, mj_runs)
        if sens is None and not args.no_sensitivity:
            sens = (name, mj_runs[0], sensitivity(mesh, contacts, sg_runs[0].normal_forces))
    text = write_report(results, sens, args.repeat, args.out)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
