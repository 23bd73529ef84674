"""The whole pipeline of one scenario (the paper's Figure 1, simulation side), stage by stage.

Each stage is a function a Python user can call on its own::

    run = resolve(load_scenario("scenarios/cube.yaml"))   # the scenario in SI options, once
    obj = prepare_object(run)                 # mesh, frames, table
    syn = synthesize_grasp(run, obj)          # Algorithm 1: 3 contacts, Q1, Q2, epsilon
    hand = plan_hand(run, obj, syn)           # Algorithm 2: q_M1..q_M4, TCP pose
    arm = plan_arm(run, obj, hand)            # arm IK, approach trajectory, collision check
    clo = run_closing(run, obj, syn, hand)    # closing (quasi-static or dynamic) + lift check (the body FMU)
    exe = run_execution_stage(run, clo)       # with an `execution` section: force control, carry, robustness
    report = run_scenario(run, "results")     # all of it, written to results/<name>/

With ``synthesis.rank_by: closing`` run_scenario replaces synthesis -> hand -> arm -> closing by the
ranking of :mod:`orchestrator.run.ranking` (K candidates, each through these same stages, closed on one
shared body FMU); the chosen candidate's stages are the run's.

Frames: the mesh is in the object frame WobjO (centre of mass at the origin, z up); the object pose
is WobjO in the user frame WobjU; the arm base pose is WobjU in the arm base. The closing FMU rests
the mesh on the table in its own frame, so rotations of the object are about z only (the schema
checks) and the user frame's z must be vertical.

Finger order: the body FMU's finger f takes the synthesis contact f (the order of
``GraspSynthesis.indices``, so the paper objects' committed FMUs are reused); the hand's finger k
takes synthesis contact ``hand.assignment[k]``. ``summary.json`` gives thresholds in both orders.

Errors a user can act on raise :class:`~orchestrator.errors.InputError` naming the scenario file
and field, before any result directory exists. A closing without static equilibrium is a result:
the directory is written (best state, traces so far) with ``status: no_equilibrium``; the command
line exits 1. Results are written into a temporary directory next to the target and renamed, so
a result directory is never half-written.

The execution stage (scenario section ``execution``) runs after a closing that reached static
equilibrium, with the closing's body FMU as the plant, its contacts and its thresholds. Its settings
are checked before any stage runs (the controller design does not depend on the thresholds). A
failure of the execution itself is a result too: the closing's results are written, the summary's
``execution`` section says what failed (``status: error``), ``status`` is ``execution_error`` and the
command line exits 1.
"""


from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import BuildError, InputError, SoftGraspError
from .resolve import RunOptions, resolve
from .scenario import STAGES, Scenario, load_scenario

__all__ = ["ObjectModel", "Grasp", "ArmPlan", "ClosingStage", "RunReport", "prepare_object", "synthesize_grasp",
           "candidate_grasps",
           "plan_hand", "plan_arm", "check_body_fmu", "run_closing", "run_execution_stage", "run_scenario", "run_file", "check_execution",
           "RESULT_FILES", "EXECUTION_FILES", "ROBUSTNESS_FILES"]

#: Files of a complete result (closing runs); partial runs (stop_after) write the first ones only.
RESULT_FILES = ("summary.json", "scenario.yaml", "synthesis.png", "pregrasp.png", "trajectory.csv",
                "closing_trace.csv", "closing_trace.parquet", "closing.png")
#: Added by the execution stage (closed-loop traces, controller report, plots) ...
EXECUTION_FILES = ("execution_trace.csv", "execution_trace.parquet", "execution_report.json", "execution_forces.png",
                   "controller_design.png")
#: ... and by its robustness table (threshold_margin.csv with execution.robustness.margin_scales).
ROBUSTNESS_FILES = ("robustness.csv", "robustness.md")

Progress = Callable[[str], None]


def _options(run: RunOptions | Scenario) -> RunOptions:
    return run if isinstance(run, RunOptions) else resolve(run)


# ------------------------------------------------------------------------------------------ object

@dataclass
class ObjectModel:
    """The meshed object in its frames. Lengths m; ``table_z_obj`` the table plane in the object frame."""

    mesh: object
    label: str
    points: np.ndarray
    normals: np.ndarray
    com: np.ndarray
    base_T_user: object
    user_T_obj: object
    base_T_obj: object
    table_z_obj: float
    table_z_base: float
    mass: float
    resting: object = None    # geometry.resting.RestingPose (object.settle), None: the mesh as given


def prepare_object(run: RunOptions | Scenario) -> ObjectModel:
    """Mesh the object (primitive or file) at the scenario's resolution, turn it onto its resting pose
    (``object.settle``: a body that would tip, e.g. a rounded one on a single lowest node, settles as a
    real one does before the robot sees it) and place it on the table."""
    from ..geometry.meshing import MeshError, mesh_file, mesh_primitive
    from ..kinematics import frames

    run = _options(run)
    o = run.object
    try:
        if o.shape is not None:
            mesh = mesh_primitive(o.shape, dict(o.dims), target_nodes=o.nodes)
            label = mesh.name or o.shape
        else:
            mesh = mesh_file(o.mesh_file, scale=o.mesh_scale, target_nodes=o.nodes, union=o.union)
            label = o.mesh_file.name
    except MeshError as exc:
        raise run.error(str(exc), "object.mesh" if o.mesh_file else "object") from None
    resting = None
    if o.settle:
        mesh, resting = _settle(mesh, o.density, run.body_parameters)
    base_T_user = frames.pose_from_user(o.base_pose_xyz_mm, o.base_pose_zyz_deg, source=run.source, field="arm.base_pose")
    if abs(base_T_user.rotation[2, 2] - 1.0) > 1e-9:
        raise run.error("the user frame's z must stay vertical (B = 0): the table is parallel to the arm base's XY "
                        "plane", "arm.base_pose.zyz_deg")
    user_T_obj = frames.pose_from_user(o.pose_xyz_mm, o.pose_zyz_deg, source=run.source, field="object.pose")
    base_T_obj = base_T_user * user_T_obj
    nodes = np.asarray(mesh.nodes)
    low_obj = float(nodes[:, 2].min())
    lowest_user = float((user_T_obj.translation[2] + low_obj) * 1e3)
    if o.table_z_mm is not None and abs(o.table_z_mm - lowest_user) > 0.5:
        raise run.error(f"the object rests on the table: its lowest point is at z = {lowest_user:.2f} mm in the user "
                        f"frame (object.pose), not {o.table_z_mm:g} mm; move the object or leave table.z out", "table.z")
    return ObjectModel(mesh=mesh, label=label, points=np.asarray(mesh.surface_points()),
                       normals=np.asarray(mesh.surface_normals()), com=np.asarray(mesh.center_of_mass()),
                       base_T_user=base_T_user, user_T_obj=user_T_obj, base_T_obj=base_T_obj, table_z_obj=low_obj,
                       table_z_base=float(base_T_obj.translation[2] + low_obj), mass=float(mesh.volume() * o.density),
                       resting=resting)


def _settle(mesh, density: float, body: dict):
    """The mesh turned onto its resting pose on the table (:func:`orchestrator.geometry.resting.resting_pose`):
    support points within the Hertz indentation of its weight, centre of mass within the patch radius
    (the body's largest radius as the sphere's, E and nu of the body law). Returns (mesh, RestingPose)."""
    from ..geometry.resting import contact_patch, resting_pose
    from ..model.interface import default

    nodes = np.asarray(mesh.nodes)
    com = np.asarray(mesh.center_of_mass())
    radius = float(np.linalg.norm(nodes - com, axis=1).max())
    a, sink = contact_patch(mesh.volume() * density * float(body.get("g", default("g"))), radius, float(body["E"]), float(body["nu"]))
    rest = resting_pose(nodes, com, patch_radius=a, sink=sink)
    return (mesh.rotated(rest.rotation) if rest.moved else mesh), rest


# --------------------------------------------------------------------------------------- synthesis

@dataclass
class Grasp:
    """The synthesised grasp: ``synthesis`` (GraspSynthesis on the pre-selected points), ``indices`` into
    the object's surface points (synthesis order), ``points`` (3, 3) m and ``normals`` (3, 3)."""

    synthesis: object
    indices: tuple[int, int, int]
    points: np.ndarray
    normals: np.ndarray
    n_candidates: int


def synthesize_grasp(run: RunOptions | Scenario, obj: ObjectModel) -> Grasp:
    """Algorithm 1 on the mesh's (pre-selected) surface points."""
    run = _options(run)
    syn, sel = _synthesis(run, obj)
    idx = tuple(int(sel[i]) for i in syn.indices)
    return Grasp(syn, idx, obj.points[list(idx)], obj.normals[list(idx)], int(len(sel)))


def candidate_grasps(run: RunOptions | Scenario, obj: ObjectModel, n: int, *, mapper=None) -> list[Grasp]:
    """Algorithm 1's ``n`` best triangles (fewer when fewer pass the constraints), best first, each as
    the Grasp :func:`synthesize_grasp` would give if it were the best (the first one is that grasp).
    ``mapper``: evaluates the hand-reach constraint of several triangles at once (a worker pool's map)."""
    import dataclasses

    from ..grasp.quality import grasp_quality

    run = _options(run)
    syn, sel = _synthesis(run, obj, n_runner_up=max(0, n - 1), mapper=mapper)
    pts = obj.points[sel]
    length = syn.quality.torque_length_m if syn.quality is not None else None
    out = []
    for k, cand in enumerate(syn.candidates[:n]):
        idx = tuple(int(sel[i]) for i in cand.indices)
        if k == 0:
            one = syn
        else:
            p = pts[list(cand.indices)].copy()
            quality = None if syn.quality is None else grasp_quality(
                p, -obj.normals[list(idx)], mu=syn.quality.mu, n_edges=syn.quality.n_edges, center=obj.com,
                torque_length=length)
            one = dataclasses.replace(syn, indices=cand.indices, points=p, centroid=p.mean(axis=0), q1=cand.q1,
                                      q2=cand.q2, score=cand.score, runners_up=(), quality=quality)
        out.append(Grasp(one, idx, obj.points[list(idx)], obj.normals[list(idx)], int(len(sel))))
    return out


def _synthesis(run: RunOptions, obj: ObjectModel, n_runner_up: int = 5, mapper=None):
    """Algorithm 1 on the pre-selected surface points: (GraspSynthesis, indices of those points);
    ``mapper``: see :func:`candidate_grasps`."""
    from ..grasp.synthesis import SynthesisConstraints, Weights, synthesize

    s = run.synthesis
    if s.max_normal_tilt is None:
        sel = np.arange(len(obj.points))
    else:
        sel = np.flatnonzero(np.abs(obj.normals[:, 2]) <= math.sin(s.max_normal_tilt))
        if len(sel) < 3:
            raise run.error(f"only {len(sel)} surface points have normals within {math.degrees(s.max_normal_tilt):g} deg "
                            "of horizontal", "synthesis.constraints.max_normal_tilt")
    if s.fingertip_fits:
        from ..grasp.liftable import fingertip_fits

        fits = fingertip_fits(obj.mesh, obj.points[sel], obj.normals[sel], run.fingertip_radius)
        if fits.sum() < 3:
            raise run.error(f"only {int(fits.sum())} of the {len(sel)} pre-selected surface points fit a fingertip of "
                            f"{run.fingertip_radius * 1e3:g} mm radius", "synthesis.constraints.fingertip_fits")
        sel = sel[fits]
    pts, nrm = obj.points[sel], obj.normals[sel]
    reach = None
    if s.hand_reach:
        from ..kinematics.hand_pregrasp import reach_predicate

        reach = reach_predicate(pts, nrm, tip_radius=run.fingertip_radius, object_points=obj.points,
                                finger_model=run.finger_model, mapper=mapper)
    cons = SynthesisConstraints(
        z_table=None if s.above_table is None else obj.table_z_obj,
        table_margin=0.0 if s.above_table is None else s.above_table,
        max_side=s.max_side, max_normal_deviation=s.max_normal_deviation, min_holding=s.min_holding, reach=reach)
    try:
        syn = synthesize(pts, obj.com, normals=nrm, q1_max=s.q1_max, criterion=s.criterion,
                         weights=Weights(**s.weights), constraints=cons, mu=s.mu, n_runner_up=n_runner_up)
    except InputError as exc:
        raise run.error(f"no grasp: {exc}", "synthesis") from None
    return syn, sel


# ------------------------------------------------------------------------------------------ hand

def plan_hand(run: RunOptions | Scenario, obj: ObjectModel, syn):
    """Algorithm 2 for the synthesis contacts -> HandPregrasp; unreachable: InputError."""
    from ..kinematics.hand_pregrasp import solve_hand_pregrasp

    run = _options(run)
    up = obj.base_T_obj.rotation.T @ obj.base_T_user.rotation[:, 2]
    grasp = solve_hand_pregrasp(syn.points, syn.normals, tip_radius=run.fingertip_radius,
                                object_points=obj.points, center=obj.com, up=up, finger_model=run.finger_model)
    if not grasp.ok:
        raise run.error(f"unreachable grasp: the hand cannot take the synthesised contacts ({grasp.reason}); "
                        "try other synthesis constraints (hand_reach: true) or another object", "synthesis")
    return grasp


# ------------------------------------------------------------------------------------------- arm

@dataclass
class ArmPlan:
    trajectory: object
    collision: object
    tcp_base: object
    tcp_user: object


def plan_arm(run: RunOptions | Scenario, obj: ObjectModel, grasp) -> ArmPlan:
    """Arm IK and the approach trajectory (Figure 9) with the collision check; unreachable: InputError."""
    from ..kinematics import arm, trajectory

    run = _options(run)
    q_start = np.array(run.q_start) if run.q_start is not None else arm.HOME
    try:
        traj = trajectory.plan_approach(grasp, obj.base_T_obj, q_start, object_points=obj.points, center=obj.com)
    except InputError as exc:
        raise run.error(f"unreachable grasp for the arm: {exc.message}", "object.pose") from None
    col = trajectory.check_collisions(traj, obj.base_T_obj, obj.points, table_z=obj.table_z_base,
                                      tip_radius=grasp.tip_radius, tip_tolerance=max(grasp.tip_error))
    # a collision is reported, not fatal: the paper's own cube grasp has a contact on the bottom edge,
    # so a fingertip comes within the check's 1 mm margin of the table
    tcp_base = obj.base_T_obj * grasp.tcp
    return ArmPlan(traj, col, tcp_base, obj.base_T_user.inverse() * tcp_base)


# --------------------------------------------------------------------------------------- closing

@dataclass
class ClosingStage:
    fmu: object
    contacts: object
    result: object
    paths: object | None             # HandPaths (hand) or None (straight)
    build_s: float
    path_depth: np.ndarray | None = None  # (3,) m per FMU finger: how far past the pregrasp its hand path goes
    touched: object | None = None    # GraspContacts where the hand paths meet the surface (None: straight paths)


def _hand_paths(run: RunOptions, grasp, mesh=None):
    """The motors' closing paths (TorqueSwitch model, ``hand.closing_clutch``) in FMU finger order, each
    finger ``max_depth`` past its reference or as far as its own motor and joint ranges allow (a finger
    that closes with its outer joint alone reaches its stop after a few mm: its path ends there, it
    stalls, the others close on); with the object's ``mesh``, where each tip is expected to meet its
    undeformed surface (the approach slows down before it). (HandPaths, depths (3,) m), FMU finger order."""
    from ..kinematics.finger_paths import closing_motion, finger_reach
    from ..sim.body import first_touch
    from ..sim.closing import HandPaths

    opts = run.closing
    reach = finger_reach(grasp, run.closing_clutch)
    if np.any(reach <= 1e-6):
        k = int(np.argmin(reach))
        raise run.error(f"the hand cannot close: closing finger {k + 1}'s motor moves its tip away from its contact "
                        f"(at most {max(reach[k], 0.0) * 1e6:.1f} um along the contact normal)", "simulation.max_depth")
    depth = np.minimum(opts.max_depth, reach - 1e-6)  # per hand finger, 1 um short of where its motor stalls
    try:
        m = closing_motion(grasp, np.linspace(0.0, 1.0, 401), depth, start_gap=opts.approach_gap,
                           clutch=run.closing_clutch)
    except InputError as exc:
        raise run.error(f"the hand cannot close: {exc.message}", "simulation.max_depth") from None
    tips, counts, depths, miss = np.empty_like(m.positions), np.empty_like(m.counts), np.empty(3), np.empty(3)
    for k, f in enumerate(grasp.assignment):  # hand finger k takes synthesis contact f = FMU finger f
        tips[:, f], counts[:, f], depths[f], miss[f] = m.positions[:, k], m.counts[:, k], depth[k], m.miss[k]
    touch = first = None
    if mesh is not None:
        touch = np.full(3, opts.approach_gap)
        first = tuple(first_touch(mesh, tips[:, f], run.fingertip_radius) for f in range(3))
        for f, i in enumerate(first):
            if i is not None:  # the waypoint before it: the approach slows down no later than there
                touch[f] = float((tips[max(i - 1, 0), f] - tips[0, f]) @ -np.asarray(grasp_normals(grasp, f)))
    return HandPaths(tips, counts, miss, touch, first), depths


def grasp_normals(grasp, f: int) -> np.ndarray:
    """The outward normal (3,) of synthesis contact f (FMU finger f) in the pregrasp (object frame)."""
    return grasp.normals[list(grasp.assignment).index(f)]


def traversed(paths, advance: np.ndarray, beyond: float = 1e-3) -> list[np.ndarray]:
    """Per FMU finger, the waypoints (P, 3) of its hand path (:class:`~orchestrator.sim.closing.HandPaths`,
    object frame) up to ``beyond`` (m of arc) past the advance ``advance[f]`` (m) the closing reached."""
    out = []
    for f in range(3):
        wp = paths.positions[:, f]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
        a = float(advance[f]) if np.isfinite(advance[f]) else arc[-1]
        out.append(wp[arc <= a + beyond])
    return out


def run_closing(run: RunOptions | Scenario, obj: ObjectModel, syn, grasp, *, progress: Progress | None = None) -> ClosingStage:
    """Body FMU (committed, cached or built: ~90 s) and the closing with the lift check, on the path of
    ``simulation.method``: quasi-static (static equilibria by Newton; the dynamic path when it finds
    none, with the reason in the result) or dynamic (dynamic relaxation in co-simulation).

    On hand paths the body's contact candidates (the facets near the straight paths) are checked against
    the facets the fingertips passed (:func:`~orchestrator.sim.body.uncovered_facets` along the path up to
    1 mm past where each finger stopped): if a fingertip came near a facet the FMU does not know, the body
    is generated again with the hand paths' facets as candidates too (a build of minutes, or the cache)
    and the closing runs again on it (``result.stats['rebuilt_for_hand_paths']``)."""
    from ..grasp.liftable import GraspContacts
    from ..sim.body import BodyMeshError, body_fmu, hand_touches, uncovered_facets
    from ..sim.closing import close_grasp
    from ..sim.quasistatic import close_quasistatic

    run = _options(run)
    contacts = GraspContacts(syn.points, syn.normals)
    t0 = time.perf_counter()
    try:
        fmu = body_fmu(obj.mesh, contacts, R=run.fingertip_radius, options=run.closing, law=run.law)
    except BodyMeshError as exc:  # refused before a build
        raise run.error(str(exc), "object.mesh" if run.object.mesh_file else "object") from None
    build_s = time.perf_counter() - t0
    paths, path_depth = _hand_paths(run, grasp, obj.mesh) if run.paths == "hand" else (None, None)
    if progress:
        progress("closing")

    def close(fmu):
        if run.method == "quasistatic":
            result = close_quasistatic(fmu, contacts, run.body_parameters, run.closing, run.quasistatic,
                                       mesh=obj.mesh, paths=paths)
            if not run.animation:
                result.snapshots = []
            return result
        return close_grasp(fmu, contacts, run.body_parameters, run.closing, paths=paths,
                           snapshots=len(obj.mesh.nodes) if run.animation else 0)

    result = close(fmu)
    touched = None
    if paths is not None:
        touched = hand_touches(obj.mesh, paths.positions, run.fingertip_radius, contacts, paths.first_touch)
        missing = uncovered_facets(fmu, obj.mesh, traversed(paths, result.finger_advance), run.fingertip_radius)
        if any(missing):
            t0 = time.perf_counter()
            fmu = body_fmu(obj.mesh, contacts, R=run.fingertip_radius, options=run.closing, law=run.law,
                           paths=[paths.positions[:, f] for f in range(3)])
            build_s += time.perf_counter() - t0
            result = close(fmu)
            # the facets (rows of the mesh's surface faces) the first body did not know, per FMU finger
            result.stats["rebuilt_for_hand_paths"] = "; ".join(f"finger {f + 1}: facets {', '.join(map(str, m))}"
                                                               for f, m in enumerate(missing) if m)
    return ClosingStage(fmu, contacts, result, paths, build_s, path_depth, touched)



def check_body_fmu(run: RunOptions | Scenario, obj: ObjectModel, syn) -> None:
    """Refuse, right after the synthesis (the body depends on the mesh and the contacts) and before the
    other stages, a closing whose body FMU needs a build on a machine that cannot build: a one-line
    :class:`BuildError` saying how to install the compiler. Committed and cached FMUs need none; the
    check builds nothing (about a second) and runs only when the compiler is missing."""
    from ..fmu.build import compiler_problem

    problem = compiler_problem()
    if problem is None:
        return
    from ..grasp.liftable import GraspContacts
    from ..sim.body import BodyMeshError, needs_build

    run = _options(run)
    try:
        missing = needs_build(obj.mesh, GraspContacts(syn.points, syn.normals), R=run.fingertip_radius, options=run.closing,
                              law=run.law)
    except BodyMeshError as exc:
        raise run.error(str(exc), "object.mesh" if run.object.mesh_file else "object") from None
    if missing:
        where = f"{run.source}: " if run.source else ""
        raise BuildError(f"{where}the grasp body of this object and grasp is not a committed FMU (fmus/) nor in "
                         f"the build cache, so the closing needs a build, and {problem}; nothing was written")


# -------------------------------------------------------------------------------------- execution

def check_execution(run: RunOptions | Scenario) -> None:
    """Refuse, before any stage runs, an execution section whose controller cannot be designed or misses
    its margin minimums (the design normalised by the contact stiffness does not depend on the thresholds)."""
    run = _options(run)
    plan = run.execution
    if plan is None:
        return
    from ..sim.execution.design import design_controller

    try:
        d = design_controller(np.ones(3), run.body_parameters, plan.drive, plan.sensor, plan.spec)
    except InputError as exc:
        raise run.error(exc.message, "execution.controller") from None
    if not d.ok():
        spec = d.spec
        bad = [f"{name}: GM {b['gain_margin_db']:.1f} dB, PM {b['phase_margin_deg']:.0f} deg" for name, b in d.bounds.items()
               if not (b["stable"] and b["gain_margin_db"] >= spec.bound_gain_margin
                       and b["phase_margin_deg"] >= spec.bound_phase_margin)]
        raise run.error("the designed force loop misses the minimums at the stiffness bounds "
                        f"(bound_gain_margin {spec.bound_gain_margin:g} dB, bound_phase_margin "
                        f"{spec.bound_phase_margin:g} deg): " + "; ".join(bad), "execution.controller")


def run_execution_stage(run: RunOptions | Scenario, clo: ClosingStage, *, progress: Progress | None = None):
    """The emulated execution of the closing's plan (its FMU, contacts, fingertip paths and thresholds)
    with the scenario's ``execution`` settings -> :class:`orchestrator.sim.execution.ExecutionRun` (exceptions propagate)."""
    from ..sim.execution.stage import run_execution

    run = _options(run)
    return run_execution(clo.fmu, clo.contacts, clo.result.thresholds, run.body_parameters, progress=progress,
                         paths=clo.paths, **run.execution.kwargs())


# ------------------------------------------------------------------------------------------- run

@dataclass
class RunReport:
    """What :func:`run_scenario` did: ``status`` complete | partial | no_equilibrium | execution_error, the
    summary dict, the result directory, the stage objects (for Python users)."""

    name: str
    status: str
    summary: dict
    out_dir: Path | None
    stages: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return self.status in ("complete", "partial")


def run_scenario(scn: RunOptions | Scenario, out_root: str | Path | None = None, *, progress: Progress | None = None,
                 stop_after: str | None = None, write: bool = True) -> RunReport:
    """Run the stages up to ``stop_after`` (default the scenario's) and write ``<out_root>/<name>/``."""
    from .report import write_results
    from .summary import build_summary

    run = _options(scn)
    stop = stop_after or run.stop_after
    if stop not in STAGES:
        raise InputError(f"must be one of {', '.join(STAGES)}, got {stop!r}", field="stop_after")
    last = STAGES.index(stop)
    out_dir = None
    if write:  # the output location is checked before any stage runs (nothing is written on a refusal)
        from ..files import check_output_dir, check_output_root

        root = check_output_root(out_root if out_root is not None else run.out_dir, source=run.source,
                                 field="outputs.dir" if out_root is None else "--out")
        out_dir = check_output_dir(root / run.name, source=run.source, field="name")
    say = progress or (lambda stage: None)
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    def timed(stage, fn, *a, **kw):
        say(stage)
        t = time.perf_counter()
        out = fn(*a, **kw)
        timings[stage] = round(time.perf_counter() - t, 3)
        return out

    if run.execution is not None:
        timed("execution_check", check_execution, run)  # the controller's design, before any stage
    obj = timed("mesh", prepare_object, run)
    ranking = None
    if run.synthesis.rank_by == "closing" and last >= 3:
        # the K best reachable candidates, each closed on one shared body: the chosen one is the run's grasp
        from .ranking import rank_candidates

        rt: dict = {}
        ranking = timed("ranking", rank_candidates, run, obj, progress=say, timings=rt)
        best = ranking.best
        syn, grasp, plan = best.grasp, best.hand, best.arm
        touched = None
        if best.paths is not None:
            from ..sim.body import hand_touches

            touched = hand_touches(obj.mesh, best.paths.positions, run.fingertip_radius, best.contacts,
                                   best.paths.first_touch)
        clo = ClosingStage(ranking.fmu, best.contacts, best.result, best.paths, rt["fmu"], best.path_depth, touched)
        timings.update(synthesis=rt["candidates"], fmu=rt["fmu"], closing=rt["closings"])
        stages: dict = {"object": obj, "synthesis": syn, "pregrasp": grasp, "arm": plan, "closing": clo,
                        "ranking": ranking}
        if best.result is None:  # the best candidate's closing itself failed: nothing to report as the run's closing
            raise SoftGraspError(f"{run.source or run.name}: no candidate could be closed: {best.error}")
    else:
        syn = timed("synthesis", synthesize_grasp, run, obj)
        if last >= 3:
            check_body_fmu(run, obj, syn)  # before the other stages: a body to build needs the compiler
        stages = {"object": obj, "synthesis": syn}
        grasp = plan = clo = None
        if last >= 1:
            grasp = stages["pregrasp"] = timed("pregrasp", plan_hand, run, obj, syn)
        if last >= 2:
            plan = stages["arm"] = timed("arm", plan_arm, run, obj, grasp)
        if last >= 3:
            clo = stages["closing"] = timed("fmu", run_closing, run, obj, syn, grasp, progress=say)
            timings["closing"] = round(timings.pop("fmu") - clo.build_s, 3)
            timings["fmu"] = round(clo.build_s, 3)
    exe_info = None
    if clo is not None and run.execution is not None:
        exe_info = _execution(run, clo, stages, timings, say)
    timings["total"] = round(time.perf_counter() - t_all, 3)
    if clo is None:
        status = "partial"
    elif not clo.result.equilibrium:
        status = "no_equilibrium"
    else:
        status = "execution_error" if exe_info is not None and exe_info["status"] == "error" else "complete"
    summary = build_summary(run, obj, syn, grasp, plan, clo, timings, status, stop)
    if ranking is not None:
        summary["ranking"] = ranking.summary()
    elif run.synthesis.rank_by == "closing":
        summary["ranking"] = {"rank_by": "closing", "ranked": False,
                              "why": f"not ranked: the run stops after {stop}, before the closing; the grasp is "
                                     "Algorithm 1's best"}
        summary["warnings"].append("synthesis.rank_by closing needs the closing stage: the grasp is Algorithm 1's best")
    if exe_info is not None:
        summary["execution"] = exe_info
    if write:
        say("write")
        out_dir = write_results(run, summary, obj, syn, grasp, plan, clo, out_dir, exe=stages.get("execution"),
                                ranking=ranking)
    return RunReport(run.name, summary["status"], summary, out_dir, stages)


def _execution(run: RunOptions, clo: ClosingStage, stages: dict, timings: dict, say: Progress) -> dict:
    """Run the execution stage into ``stages['execution']``; its summary section (never raises)."""
    import traceback

    if not clo.result.equilibrium:
        return {"status": "skipped", "success": False,
                "reason": "not run: the closing reached no static equilibrium (no thresholds to execute)"}
    say("execution")
    t = time.perf_counter()
    try:
        exe = stages["execution"] = run_execution_stage(run, clo, progress=say)
    except Exception as exc:  # reported in the summary; the closing's results are kept
        timings["execution"] = round(time.perf_counter() - t, 3)
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return {"status": "error", "success": False, "reason": f"the execution failed: {type(exc).__name__}: {exc}",
                "where": f"{Path(where.filename).name}:{where.lineno}"}
    for k in ("execution", "robustness", "threshold_margin"):
        if k in exe.timings:
            timings[k] = exe.timings[k]
    return exe.summary()



def run_file(path: str | Path, out_root: str | Path | None = None, **kw) -> RunReport:
    """load_scenario + run_scenario."""
    return run_scenario(load_scenario(path), out_root, **kw)
