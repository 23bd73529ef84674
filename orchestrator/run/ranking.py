"""Deformation-aware grasp selection (issue 16): rank Algorithm 1's best candidates by their closing.

Algorithm 1 picks the grasp from geometry alone. With ``synthesis.rank_by: closing`` a run takes the
``synthesis.candidates`` (K) best triangles that pass the synthesis constraints and that the hand
(Algorithm 2) and the arm (IK and approach) reach, closes each of them to its thresholds and runs
the lift check, and picks by the criterion :data:`CRITERION`, lexicographically:

1. stable in the lift check (a closing without static equilibrium is not stable);
2. with ``synthesis.rank_robustness``: the most perturbed cases (E and mu each -+20 %, one at a
   time) also stable;
3. the smallest total threshold force (sum of the three normal forces, N);
4. the largest holding margin: the holding capacity of the threshold forces
   (:func:`orchestrator.grasp.quality.holding_capacity`, forces and torques balanced, each normal
   force at most its threshold) over the object's weight;
5. the smallest peak penetration of a fingertip over the closing and the lift check (m: the
   damage to the object);
6. the Algorithm-1 rank (ties are broken deterministically: the better triangle wins).

Robustness comes second and not last: as a last key after float-valued forces it would never
decide anything.

**One body FMU for all.** The candidates share one mesh, and their body FMU is built once: every
candidate's contacts are put in the finger order that matches the first candidate's
(:func:`orchestrator.sim.body.finger_order`), and finger f's facet candidates are the union of the
facets near every candidate's finger-f path (:func:`orchestrator.sim.body.body_spec`). Such a
shared body carries the far-side guard (a fingertip centre more than R behind a facet's plane does
not touch it), without which a facet of the body's far side would count as a huge penetration.
E and mu are FMU parameters: the perturbed closings need no build either.

The closings run in parallel on the batch executors (:func:`orchestrator.run.batch.map_tasks`,
``synthesis.rank_workers`` processes), or one after the other in this process with one worker.
The chosen candidate's closing is the run's closing (its traces, thresholds and plots);
``candidates.csv``, ``candidates.md`` and ``candidates.png`` describe them all.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, SoftGraspError

__all__ = ["CRITERION", "PERTURBATION", "CandidateRun", "Ranking", "prepare_candidates", "shared_body", "closing_jobs",
           "close_job", "evaluate", "choose", "rank_candidates", "write_ranking", "CANDIDATE_FILES", "plan_candidate",
           "worker_pool"]

#: the selection criterion, lexicographic (module docstring)
CRITERION = ("stable in the lift check",
             "stable in the most perturbed cases (E and mu -+20 %; with rank_robustness only)",
             "smallest total threshold force",
             "largest holding margin (holding capacity at the thresholds / weight)",
             "smallest peak penetration",
             "Algorithm-1 rank")
#: relative perturbation of E and mu of the robustness cases
PERTURBATION = 0.2
#: the files a ranked run adds to its result
CANDIDATE_FILES = ("candidates.csv", "candidates.md", "candidates.png")
#: Algorithm-1 candidates looked at per candidate wanted before giving up on finding K reachable ones
_LOOK_AHEAD = 4


@dataclass
class CandidateRun:
    """One candidate grasp: ``rank`` among the reachable candidates (0: the geometric choice),
    ``synthesis_rank`` in Algorithm 1's order, ``grasp`` (its contacts in the shared body's finger
    order: contact j is the sorted triangle's vertex ``order[j]``), the hand pregrasp, the arm plan,
    the hand's closing paths; after the closing its ``result`` (or ``error``), the perturbed closings
    and the metrics of :func:`evaluate`."""

    rank: int
    synthesis_rank: int
    grasp: object
    order: tuple
    hand: object
    arm: object
    paths: object = None
    path_depth: float | None = None
    result: object = None
    error: str | None = None
    perturbed: dict = field(default_factory=dict)   # case -> ClosingResult or an error string
    wall_s: float = float("nan")
    metrics: dict = field(default_factory=dict)
    verdict: str = ""

    @property
    def contacts(self):
        from ..grasp.liftable import GraspContacts

        return GraspContacts(self.grasp.points, self.grasp.normals)


@dataclass
class Ranking:
    """The ranked candidates (``candidates``, rank order), the Algorithm-1 candidates left out
    (``skipped``: synthesis rank and reason), the shared body FMU, the index of the chosen one and
    why, and the stage timings (s)."""

    candidates: list
    skipped: list
    fmu: object
    chosen: int
    why: str
    robustness: bool
    workers: int
    executor: str
    timings: dict = field(default_factory=dict)
    requested: int = 0

    @property
    def best(self) -> CandidateRun:
        return self.candidates[self.chosen]

    def summary(self) -> dict:
        """The ``ranking`` section of summary.json (mm at this boundary)."""
        fmu = self.fmu
        return {
            "rank_by": "closing", "candidates_requested": self.requested,
            "candidates_ranked": len(self.candidates), "criterion": list(CRITERION if self.robustness
                                                                          else CRITERION[:1] + CRITERION[2:]),
            "robustness": self.robustness, "perturbation": PERTURBATION if self.robustness else None,
            "chosen_rank": self.best.rank, "chosen_synthesis_rank": self.best.synthesis_rank,
            "chosen_is_geometric_choice": self.best.rank == 0, "why": self.why,
            "workers": self.workers, "executor": self.executor,
            "shared_fmu": {"file": fmu.path.name, "grasps": fmu.grasps, "far_side_guard": fmu.far_side_guard,
                           "facets_per_finger": [len(c) for c in fmu.candidates], "reused": bool(fmu.cached),
                           "codegen_s": fmu.codegen_s, "compile_s": fmu.compile_s},
            "table": [row(c) for c in self.candidates],
            "skipped": self.skipped,
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
            "files": list(CANDIDATE_FILES),
        }


# ------------------------------------------------------------------------------------- candidates

def prepare_candidates(run, obj, k: int, *, progress=None, pool=None) -> tuple[list[CandidateRun], list[dict]]:
    """Algorithm 1's best triangles in order, each put in the first reachable one's finger order, with
    its hand pregrasp and arm plan, until ``k`` are reachable (or Algorithm 1 has no more within
    ``_LOOK_AHEAD * k``): (candidates, skipped ones with the reason). With ``pool`` (an open
    :class:`orchestrator.run.batch.LocalPool`) the hands and arms after the first reachable candidate
    are planned on its workers; the candidates taken are the same (those in Algorithm 1's order)."""
    from .pipeline import candidate_grasps

    out: list[CandidateRun] = []
    skipped: list[dict] = []
    grasps: list = []
    want = k
    while True:  # Algorithm 1's next best, as many as are still missing (up to _LOOK_AHEAD * k in all)
        more = candidate_grasps(run, obj, want, mapper=None if pool is None else pool.map)
        fresh = list(enumerate(more))[len(grasps):]
        grasps = more
        if _take(run, obj, fresh, k, out, skipped, reference_of(out), progress, pool) or len(more) < want \
                or want >= _LOOK_AHEAD * k:
            break
        want = min(_LOOK_AHEAD * k, want + 2 * (k - len(out)))
    if not out:
        raise run.error(f"no grasp to rank: none of Algorithm 1's {len(grasps)} best triangles is reachable by the "
                        f"hand and the arm ({skipped[0]['reason'] if skipped else 'none found'})", "synthesis")
    return out, skipped


def reference_of(cands: list[CandidateRun]):
    """The contacts every candidate's finger order follows: the first candidate's (None before it)."""
    return cands[0].contacts if cands else None


def _take(run, obj, grasps, k, out, skipped, reference, progress, pool=None) -> bool:
    """Plan the hand and the arm for each (synthesis rank, Grasp) in order until ``k`` are reachable;
    True then. One by one until the first reachable one fixes the finger order, then the rest at once
    on ``pool``'s workers (when given), taken in order."""
    from ..sim.body import finger_order

    grasps = list(grasps)
    while grasps and len(out) < k:
        if reference is not None and pool is not None:   # as many at once as are still missing
            chunk, grasps = grasps[:k - len(out)], grasps[k - len(out):]
            todo = []
            for n, g in chunk:
                order = finger_order(reference, _contacts(g))
                todo.append((n, _reordered(g, order) if order != (0, 1, 2) else g, order))
            plans = pool.map(plan_candidate, [(run, obj, g) for _n, g, _o in todo])
            for (n, g, order), plan in zip(todo, plans):
                _add(out, skipped, n, g, order, plan, k, progress)
            continue
        n, g = grasps.pop(0)
        order = (0, 1, 2) if reference is None else finger_order(reference, _contacts(g))
        if order != (0, 1, 2):
            g = _reordered(g, order)
        _add(out, skipped, n, g, order, plan_candidate(run, obj, g), k, progress)
        if out:
            reference = reference_of(out)
    return len(out) >= k


def plan_candidate(run, obj, g) -> tuple:
    """The hand pregrasp and arm plan of one candidate: (HandPregrasp, ArmPlan, None), or (None, None,
    the reason) when the hand or the arm cannot reach it. Runs in this process or in a worker."""
    from .pipeline import plan_arm, plan_hand

    try:
        hand = plan_hand(run, obj, g)
        return hand, plan_arm(run, obj, hand), None
    except InputError as exc:
        return None, None, exc.message


def _add(out, skipped, n, g, order, plan, k, progress) -> None:
    hand, arm, reason = plan
    if reason is not None:
        skipped.append({"synthesis_rank": n, "indices": list(g.indices), "reason": reason})
        return
    out.append(CandidateRun(len(out), n, g, order, hand, arm))
    if progress:
        progress(f"candidate {len(out)}/{k}")


def _contacts(g):
    from ..grasp.liftable import GraspContacts

    return GraspContacts(np.asarray(g.points), np.asarray(g.normals))


def _reordered(g, order):
    """The Grasp ``g`` with its contacts in ``order`` (contact j = old contact order[j])."""
    import dataclasses

    o = list(order)
    syn = dataclasses.replace(g.synthesis, indices=tuple(g.synthesis.indices[i] for i in o),
                              points=np.asarray(g.synthesis.points)[o].copy())
    return dataclasses.replace(g, synthesis=syn, indices=tuple(g.indices[i] for i in o), points=g.points[o].copy(),
                               normals=g.normals[o].copy())


def shared_body(run, obj, cands: list[CandidateRun]):
    """The one body FMU of every candidate (built, cached or committed: one candidate alone gives its
    own single-grasp body)."""
    from ..sim.body import BodyMeshError, body_fmu

    try:
        return body_fmu(obj.mesh, [c.contacts for c in cands], R=run.fingertip_radius, options=run.closing, law=run.law)
    except BodyMeshError as exc:
        raise run.error(str(exc), "object.mesh" if run.object.mesh_file else "object") from None


def check_shared_body(run, obj, cands: list[CandidateRun]) -> None:
    """The compiler check of :func:`orchestrator.run.pipeline.check_body_fmu` for the shared body."""
    from ..errors import BuildError
    from ..fmu.build import compiler_problem
    from ..sim.body import needs_build

    problem = compiler_problem()
    if problem is None:
        return
    if needs_build(obj.mesh, [c.contacts for c in cands], R=run.fingertip_radius, options=run.closing, law=run.law):
        where = f"{run.source}: " if run.source else ""
        raise BuildError(f"{where}the shared grasp body of these {len(cands)} candidates is not in the build cache, "
                         f"so the ranking needs a build, and {problem}; nothing was written")


# ---------------------------------------------------------------------------------------- closings

def perturbed_parameters(parameters: dict) -> dict[str, dict]:
    """The robustness cases: E and mu each times 1 -+ PERTURBATION (SI, FMU names)."""
    out = {}
    for name in ("E", "mu"):
        for sign, tag in ((1, "+"), (-1, "-")):
            out[f"{name}{tag}"] = {**parameters, name: float(parameters[name]) * (1 + sign * PERTURBATION)}
    return out


def closing_jobs(run, obj, cands: list[CandidateRun], fmu, *, robustness: bool = False) -> list[tuple]:
    """One task per closing for :func:`close_job` (the nominal one of every candidate first, then the
    perturbed ones): (candidate index, case, fmu, contacts, parameters, closing options, quasi-static
    options (without the dynamic fallback when ``synthesis.rank_fallback`` is false), method, mesh,
    paths, keep snapshots)."""
    import dataclasses

    from .pipeline import _hand_paths

    qs = run.quasistatic if run.synthesis.rank_fallback else dataclasses.replace(run.quasistatic, fallback=False)
    for c in cands:
        c.paths, c.path_depth = _hand_paths(run, c.hand) if run.paths == "hand" else (None, None)
    cases = {"nominal": dict(run.body_parameters)}
    if robustness:
        cases.update(perturbed_parameters(run.body_parameters))
    return [(i, case, fmu, c.contacts, params, run.closing, qs, run.method, obj.mesh, c.paths,
             bool(run.animation and case == "nominal"))
            for case, params in cases.items() for i, c in enumerate(cands)]


def close_job(index, case, fmu, contacts, parameters, closing, quasistatic, method, mesh, paths, snapshots):
    """One closing with its lift check (the pipeline's closing stage without the build): (index, case,
    ClosingResult or None, error or None, wall s). Runs in a batch worker or in this process."""
    from ..sim.closing import close_grasp
    from ..sim.quasistatic import close_quasistatic

    t0 = time.perf_counter()
    try:
        if method == "quasistatic":
            result = close_quasistatic(fmu, contacts, parameters, closing, quasistatic, mesh=mesh, paths=paths)
            if not snapshots:
                result.snapshots = []
        else:
            result = close_grasp(fmu, contacts, parameters, closing, paths=paths,
                                 snapshots=len(mesh.nodes) if snapshots else 0)
        return index, case, result, None, time.perf_counter() - t0
    except SoftGraspError as exc:  # a closing that fails is a rejected candidate, not a failed run
        return index, case, None, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0


def run_closings(jobs: list[tuple], *, workers: int, executor: str = "local", pool=None) -> list[tuple]:
    """Every job of :func:`closing_jobs` through :func:`close_job`: on ``pool`` (an open
    :class:`orchestrator.run.batch.LocalPool`), on the batch executors with ``workers`` processes, or in
    this process with one."""
    if workers <= 1 and pool is None:
        return [close_job(*job) for job in jobs]
    from .batch import map_tasks

    return map_tasks(close_job, jobs, jobs=workers, executor=executor, pool=pool)


def warm_worker() -> None:
    """A ranking worker's start: import what planning and closing need, while the parent runs Algorithm 1."""
    import fmpy.fmi3  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.sparse.linalg  # noqa: F401

    from ..kinematics import hand_pregrasp, trajectory  # noqa: F401
    from ..sim import closing, quasistatic  # noqa: F401
    from . import pipeline  # noqa: F401


def worker_pool(synthesis):
    """The ranking's workers: a started :class:`orchestrator.run.batch.LocalPool` of
    ``synthesis.rank_workers`` processes for the local executor with more than one worker, else None
    (one worker closes in this process; dask brings its own)."""
    import contextlib

    if synthesis.rank_workers <= 1 or synthesis.rank_executor != "local":
        return contextlib.nullcontext(None)
    from .batch import LocalPool

    pool = LocalPool(synthesis.rank_workers)
    pool.start(warm_worker)
    return pool


# --------------------------------------------------------------------------------------- criterion

def evaluate(result, parameters: dict, fmu) -> dict:
    """The criterion's quantities of one closing: ``equilibrium``, ``stable``, ``total_N`` (inf without
    equilibrium), ``margin`` (holding capacity of the threshold forces over the weight; -inf without
    equilibrium), ``peak_penetration_m`` (largest fingertip penetration over the closing and the lift
    check)."""
    from ..grasp.quality import holding_capacity
    from ..model.interface import AXES, FINGERS, default, out
    from ..sim.closing import G

    if result is None:
        return {"equilibrium": False, "stable": False, "total_N": math.inf, "margin": -math.inf,
                "peak_penetration_m": math.inf}
    tr = result.trace
    delta = [out("delta", f) for f in range(FINGERS) if out("delta", f) in tr]
    peak = float(np.nanmax(tr[delta].to_numpy())) if delta and len(tr) else math.nan
    if not result.equilibrium:
        return {"equilibrium": False, "stable": False, "total_N": math.inf, "margin": -math.inf,
                "peak_penetration_m": peak}
    close = tr[tr.phase == "close"] if "phase" in tr else tr
    row = close.iloc[-1]
    vec = lambda stem, f: np.array([float(row[out(stem, f, ax)]) for ax in AXES])  # noqa: E731
    normals = np.array([vec("n", f) for f in range(FINGERS)])
    tips = np.array([vec("c", f) for f in range(FINGERS)])
    com = np.array([float(row[out("com", None, ax)]) for ax in AXES])
    mu, R, rho = (float(parameters.get(k, default(k))) for k in ("mu", "R", "rho"))
    weight = rho * fmu.mass_per_density * G
    capacity = holding_capacity(np.asarray(result.thresholds, float), normals, mu, points=tips - R * normals, com=com,
                                at_most=True)
    return {"equilibrium": True, "stable": bool(result.stable), "total_N": float(np.sum(result.thresholds)),
            "margin": float(capacity / weight), "peak_penetration_m": peak}


def sort_key(c: CandidateRun, robustness: bool) -> tuple:
    """The lexicographic key of :data:`CRITERION` (smaller is better)."""
    m = c.metrics
    robust = -m.get("perturbed_stable", 0) if robustness else 0
    peak = m["peak_penetration_m"] if math.isfinite(m["peak_penetration_m"]) else math.inf
    return (0 if m["stable"] else 1, robust, m["total_N"], -m["margin"], peak, c.rank)


_KEY_NAMES = ("stable in the lift check", "stable in more perturbed cases", "smaller total threshold force",
              "larger holding margin", "smaller peak penetration", "better Algorithm-1 rank")


def choose(cands: list[CandidateRun], robustness: bool) -> tuple[int, str]:
    """The index of the best candidate by :data:`CRITERION`, and why; sets every candidate's
    ``verdict`` (chosen, or the first key on which the chosen one beats it)."""
    keys = [sort_key(c, robustness) for c in cands]
    best = min(range(len(cands)), key=lambda i: keys[i])
    b = cands[best]
    for i, c in enumerate(cands):
        if i == best:
            continue
        k = next(j for j in range(len(keys[i])) if keys[i][j] != keys[best][j])
        c.verdict = "rejected: " + _rejection(c, b, k)
    others = [c for i, c in enumerate(cands) if i != best]
    if not b.metrics["stable"]:
        why = "no candidate is stable in the lift check; the best of the unstable ones by the other keys"
    elif not others:
        why = "the only candidate"
    else:
        beaten = sorted({c.verdict.split(": ", 1)[1].split(" (")[0] for c in others})
        why = (f"stable in the lift check with a total threshold force of {b.metrics['total_N']:.4g} N; "
               f"the others: " + "; ".join(beaten))
    b.verdict = "chosen: " + why
    return best, why


def _rejection(c: CandidateRun, b: CandidateRun, key: int) -> str:
    m, mb = c.metrics, b.metrics
    if key == 0:
        what = c.error or (c.result.reason if c.result is not None else "no closing")
        return f"not stable in the lift check ({what})" if m["equilibrium"] or c.error else f"no static equilibrium ({what})"
    if key == 1:
        return f"stable in fewer perturbed cases ({m.get('perturbed_stable', 0)} of {m.get('perturbed_cases', 0)})"
    if key == 2:
        return f"larger total threshold force ({m['total_N']:.4g} N against {mb['total_N']:.4g} N)"
    if key == 3:
        return f"smaller holding margin ({m['margin']:.4g} against {mb['margin']:.4g})"
    if key == 4:
        return (f"larger peak penetration ({m['peak_penetration_m'] * 1e3:.4g} mm against "
                f"{mb['peak_penetration_m'] * 1e3:.4g} mm)")
    return f"the same on every key; Algorithm-1 rank {c.rank} after {b.rank}"


def collect(cands: list[CandidateRun], outcomes: list[tuple], parameters: dict, fmu, robustness: bool) -> None:
    """Put the closings' outcomes (:func:`close_job`) on the candidates and evaluate them."""
    cases = perturbed_parameters(parameters) if robustness else {}
    for index, case, result, error, wall in outcomes:
        c = cands[index]
        if case == "nominal":
            c.result, c.error, c.wall_s = result, error, wall
        else:
            c.perturbed[case] = result if result is not None else error
    for c in cands:
        c.metrics = evaluate(c.result, parameters, fmu)
        if robustness:
            ok = [case for case, r in c.perturbed.items() if not isinstance(r, str) and r is not None and r.stable]
            c.metrics.update(perturbed_stable=len(ok), perturbed_cases=len(cases),
                             perturbed_unstable=sorted(set(cases) - set(ok)))


def rank_candidates(run, obj, *, progress=None, timings: dict | None = None) -> Ranking:
    """The whole ranking: candidates, the shared body, every closing, the choice."""
    s = run.synthesis
    say = progress or (lambda stage: None)
    t = {} if timings is None else timings

    def tick(name, t0):
        now = time.perf_counter()
        t[name] = round(now - t0, 3)
        return now

    t0 = time.perf_counter()
    with worker_pool(s) as pool:   # one set of workers plans the candidates and closes them
        say("candidates")
        cands, skipped = prepare_candidates(run, obj, s.candidates, pool=pool)
        t0 = tick("candidates", t0)
        check_shared_body(run, obj, cands)
        say("fmu")
        fmu = shared_body(run, obj, cands)
        t0 = tick("fmu", t0)
        say("closing")
        jobs = closing_jobs(run, obj, cands, fmu, robustness=s.rank_robustness)
        outcomes = run_closings(jobs, workers=s.rank_workers, executor=s.rank_executor, pool=pool)
        t0 = tick("closings", t0)
    collect(cands, outcomes, run.body_parameters, fmu, s.rank_robustness)
    chosen, why = choose(cands, s.rank_robustness)
    rk = Ranking(cands, skipped, fmu, chosen, why, s.rank_robustness, s.rank_workers, s.rank_executor, dict(t))
    rk.requested = s.candidates
    return rk


# ----------------------------------------------------------------------------------------- outputs

COLUMNS = ("rank", "synthesis_rank", "chosen", "indices", "contacts_mm", "Q1", "Q2_mm", "epsilon", "f1_N", "f2_N",
           "f3_N", "total_N", "equilibrium", "stable", "margin", "peak_penetration_mm", "perturbed_stable", "method",
           "increments", "closing_wall_s", "verdict")


def row(c: CandidateRun) -> dict:
    """One candidate as a table row (mm at this boundary; thresholds in the shared body's finger order)."""
    syn = c.grasp.synthesis
    m = c.metrics
    r = c.result
    th = [None] * 3 if r is None or not r.equilibrium else [float(v) for v in r.thresholds]
    fin = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
    return {"rank": c.rank, "synthesis_rank": c.synthesis_rank, "chosen": c.verdict.startswith("chosen"),
            "indices": [int(i) for i in c.grasp.indices],
            "contacts_mm": [[round(float(x) * 1e3, 3) for x in p] for p in c.grasp.points],
            "Q1": float(syn.q1), "Q2_mm": float(syn.q2) * 1e3,
            "epsilon": None if syn.quality is None else fin(syn.quality.epsilon),
            "f1_N": th[0], "f2_N": th[1], "f3_N": th[2], "total_N": fin(m.get("total_N")),
            "equilibrium": bool(m.get("equilibrium")), "stable": bool(m.get("stable")), "margin": fin(m.get("margin")),
            "peak_penetration_mm": None if fin(m.get("peak_penetration_m")) is None else m["peak_penetration_m"] * 1e3,
            "perturbed_stable": (f"{m['perturbed_stable']}/{m['perturbed_cases']}" if "perturbed_stable" in m else ""),
            "method": "" if r is None else r.method + (" (fallback)" if r.fallback_reason else ""),
            "increments": None if r is None else int(r.increments), "closing_wall_s": fin(c.wall_s),
            "verdict": c.verdict}


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return " ".join(_cell(x) if not isinstance(x, list) else "(" + " ".join(_cell(y) for y in x) + ")" for x in v)
    return str(v)


def write_ranking(folder: Path, rk: Ranking, obj, label: str, *, plots: bool = True) -> list[str]:
    """candidates.csv, candidates.md and (with plots) candidates.png in ``folder``; the names written."""
    import csv
    import io

    rows = [row(c) for c in rk.candidates]
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r[k]) for k in COLUMNS})
    (folder / "candidates.csv").write_text(buf.getvalue())
    md = [f"# Grasp candidates ranked by their closing: {label}", "",
          f"{len(rows)} Algorithm-1 candidates reachable by the hand and the arm, closed on one shared body FMU "
          f"(`{rk.fmu.path.name}`, facet candidates per finger {', '.join(str(len(c)) for c in rk.fmu.candidates)}) "
          f"by {rk.workers} worker{'s' if rk.workers > 1 else ''} ({rk.executor}).", "",
          "Criterion, lexicographic: " + "; ".join(f"{i + 1}. {k}" for i, k in enumerate(
              CRITERION if rk.robustness else CRITERION[:1] + CRITERION[2:])) + ".", "",
          f"**Chosen: rank {rk.best.rank}** (Algorithm-1 rank {rk.best.synthesis_rank}): {rk.why}.", "",
          "Thresholds f1..f3 in the shared body's finger order (each candidate's contacts put in the order nearest "
          "the first candidate's).", "",
          "| rank | Q1 | Q2 mm | epsilon | f1 N | f2 N | f3 N | total N | stable | margin | peak pen. mm |"
          + (" perturbed stable |" if rk.robustness else "") + " verdict |",
          "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if rk.robustness else "") + "---|"]
    f = lambda v, p=4: "-" if v is None else f"{v:.{p}g}"  # noqa: E731
    for r in rows:
        md.append(f"| {'**' + str(r['rank']) + '**' if r['chosen'] else r['rank']} | {f(r['Q1'], 3)} | {f(r['Q2_mm'], 3)} "
                  f"| {f(r['epsilon'], 3)} | {f(r['f1_N'])} | {f(r['f2_N'])} | {f(r['f3_N'])} | {f(r['total_N'])} "
                  f"| {'yes' if r['stable'] else 'no'} | {f(r['margin'])} | {f(r['peak_penetration_mm'])} |"
                  + (f" {r['perturbed_stable']} |" if rk.robustness else "") + f" {r['verdict']} |")
    md += ["", "Contacts (mm, object frame):", ""]
    md += [f"- rank {r['rank']}: surface points {r['indices']}, " + ", ".join(
        "(" + ", ".join(f"{x:.1f}" for x in p) + ")" for p in r["contacts_mm"]) for r in rows]
    if rk.skipped:
        md += ["", "Left out (not reachable):", ""]
        md += [f"- Algorithm-1 rank {s['synthesis_rank']}: {s['reason']}" for s in rk.skipped]
    (folder / "candidates.md").write_text("\n".join(md) + "\n")
    written = ["candidates.csv", "candidates.md"]
    if plots:
        plot_candidates(folder / "candidates.png", obj.points, rk, label)
        written.append("candidates.png")
    return written


def plot_candidates(path: Path, points: np.ndarray, rk: Ranking, label: str, *, dpi: int = 120) -> None:
    """The candidates' triangles on the object's surface points, coloured by total threshold force;
    unstable ones dashed, without equilibrium grey; the chosen one thick (as grasp/plot.py)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors

    from ..plots import equal_axes_3d

    p = np.asarray(points) * 1e3
    totals = [c.metrics["total_N"] for c in rk.candidates if math.isfinite(c.metrics["total_N"])]
    norm = colors.Normalize(min(totals), max(totals) if max(totals) > min(totals) else min(totals) + 1e-9) \
        if totals else colors.Normalize(0, 1)
    cmap = plt.get_cmap("viridis")
    fig = plt.figure(figsize=(7.2, 6.2))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*p.T, s=3, c="0.7", depthshade=False)
    for c in rk.candidates:
        t = np.asarray(c.grasp.points) * 1e3
        tot = c.metrics["total_N"]
        col = cmap(norm(tot)) if math.isfinite(tot) else "0.5"
        chosen = c is rk.best
        style = "-" if c.metrics["stable"] else "--"
        lab = (f"rank {c.rank}: " + (f"{tot:.3g} N" if math.isfinite(tot) else "no equilibrium")
               + ("" if c.metrics["stable"] else ", unstable") + (" (chosen)" if chosen else ""))
        ax.plot(*np.vstack([t, t[:1]]).T, ls=style, c=col, lw=3.5 if chosen else 1.3, label=lab)
        ax.scatter(*t.T, s=40 if chosen else 14, c=[col], depthshade=False)
    ax.scatter(*(np.asarray(rk.best.grasp.synthesis.com) * 1e3), s=40, c="k", marker="x", depthshade=False)
    lo, hi = p.min(axis=0), p.max(axis=0)
    equal_axes_3d(ax, (lo + hi) / 2, (hi - lo).max() / 2, unit="mm")
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.6, label="total threshold force (N)")
    ax.set_title(f"Candidates by their closing: {label}")
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
