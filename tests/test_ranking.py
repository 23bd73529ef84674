"""Deformation-aware grasp selection (orchestrator.run.ranking, issue 16): Algorithm 1's best candidates
ranked by their closing on one shared body FMU.

The test case is the issue's: the paper cylinder with ``min_holding: 0``, whose Algorithm-1 choice is
unstable in the lift check. The ranked run (``ranked_cylinder``, module scope) builds the shared body
once (4-10 min the first time, then the build cache) and closes 8 candidates on 2 workers; the brute
force closes the same candidates one by one in this process. The schema, the shared body's facet
union and the far-side guard are checked without a simulation.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.errors import InputError
from orchestrator.grasp.liftable import GraspContacts
from orchestrator.grasp.quality import holding_capacity
from orchestrator.model.interface import AXES, out
from orchestrator.run.scenario import ScenarioError, load_scenario, validate
from orchestrator.sim.closing import G

REPO = Path(__file__).resolve().parent.parent
K = 8
#: the bundled ranked cylinder: cylinder.yaml with min_holding 0 on straight paths, rank_by closing, K
#: candidates (its shared body is committed, fmus/GraspBodyCylinderRanked.fmu)
RANKED = REPO / "scenarios" / "cylinder_ranked.yaml"


def cylinder_doc(**synthesis) -> dict:
    """scenarios/cylinder.yaml as a mapping, with ``min_holding: 0``, straight paths (the fingers press at
    the planned contacts) and the given synthesis fields."""
    import yaml

    doc = yaml.safe_load((REPO / "scenarios" / "cylinder.yaml").read_text())
    doc.setdefault("simulation", {})["paths"] = "straight"
    syn = doc.setdefault("synthesis", {})
    syn.setdefault("constraints", {})["min_holding"] = 0
    syn.update(synthesis)
    doc["name"] = "cylinder_ranked"
    return doc


def _cache_fmus() -> set:
    from orchestrator.paths import cache_dir

    return {p.name for p in (cache_dir() / "fmus").rglob("*.fmu")}


@pytest.fixture(scope="module")
def ranked_cylinder(tmp_path_factory):
    """The ranked run of the cylinder with min_holding 0 (K = 8, 2 workers), written to a temporary
    folder: (RunReport, FMU files the run added to the build cache)."""
    from orchestrator.run.pipeline import run_scenario

    scn = load_scenario(RANKED)
    before = _cache_fmus()
    report = run_scenario(scn, tmp_path_factory.mktemp("ranked"))
    return report, _cache_fmus() - before


@pytest.fixture(scope="module")
def brute_force(ranked_cylinder):
    """The same candidates closed one by one, sequentially, in this process, on the same shared body."""
    from orchestrator.sim.quasistatic import close_quasistatic

    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    run = _run_options()
    return [close_quasistatic(rk.fmu, c.contacts, run.body_parameters, run.closing, run.quasistatic,
                              mesh=report.stages["object"].mesh, paths=c.paths) for c in rk.candidates]


def _run_options():
    from orchestrator.run.resolve import resolve

    return resolve(load_scenario(RANKED))


def test_the_bundled_ranked_scenario_is_the_issue_case():
    """scenarios/cylinder_ranked.yaml is cylinder.yaml with min_holding 0 on straight paths, ranked by the
    closing of K candidates: the case of the slow tests below."""
    a, b = load_scenario(RANKED), validate(cylinder_doc(rank_by="closing", candidates=K), source="cylinder.yaml")
    assert a.model_dump(exclude={"name", "description", "source"}) == b.model_dump(exclude={"name", "description", "source"})


# ------------------------------------------------------------------------------------------- schema

def test_default_is_the_geometric_choice():
    for name in ("cube", "sphere", "cylinder"):
        s = load_scenario(REPO / "scenarios" / f"{name}.yaml").synthesis
        assert s.rank_by == "geometry" and s.candidates == 8 and s.rank_workers == 2 and not s.rank_robustness


@pytest.mark.parametrize("fields, field, words", [
    ({"rank_by": "closin"}, "synthesis.rank_by", "'geometry' or 'closing'"),
    ({"rank_by": 3}, "synthesis.rank_by", "'geometry' or 'closing'"),
    ({"candidates": 0}, "synthesis.candidates", "greater than or equal to 1"),
    ({"candidates": 65}, "synthesis.candidates", "less than or equal to 64"),
    ({"candidates": 2.5}, "synthesis.candidates", "integer"),
    ({"candidates": "many"}, "synthesis.candidates", "integer"),
    ({"candidates": True}, "synthesis.candidates", "YAML boolean"),
    ({"rank_workers": 0}, "synthesis.rank_workers", "greater than or equal to 1"),
    ({"rank_executor": "ray"}, "synthesis.rank_executor", "'local' or 'dask'"),
    ({"rank_robustness": "maybe"}, "synthesis.rank_robustness", "boolean"),
    ({"rank_bye": "closing"}, "synthesis.rank_bye", "did you mean 'synthesis.rank_by'"),
])
def test_bad_ranking_fields_name_the_file_and_the_field(tmp_path, fields, field, words):
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cylinder_doc(**fields)))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert isinstance(err, InputError) and err.source == str(path) and err.field == field, str(err)
    assert words in str(err) and str(path) in str(err)


def test_bad_ranking_fields_on_the_command_line(tmp_path, capsys):
    import yaml

    from orchestrator.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cylinder_doc(rank_by="closing", candidates=-2)))
    code = main(["run", str(path), "--out", str(tmp_path / "res"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and f"{path}: synthesis.candidates: " in err, err
    assert not (tmp_path / "res").exists()


# ---------------------------------------------------------------------------------- the shared body

@pytest.fixture(scope="module")
def cylinder_candidates():
    """The ranked cylinder's candidates (synthesis, hand, arm; no closing): (run options, object, candidates)."""
    from orchestrator.run.pipeline import prepare_object
    from orchestrator.run.ranking import prepare_candidates

    run = _run_options()
    obj = prepare_object(run)
    cands, _skipped = prepare_candidates(run, obj, K)
    return run, obj, cands


def test_candidates_are_algorithm_1_order_and_reachable(cylinder_candidates):
    from orchestrator.run.pipeline import candidate_grasps, synthesize_grasp

    run, obj, cands = cylinder_candidates
    assert len(cands) == K
    assert [c.rank for c in cands] == list(range(K))
    assert all(b.synthesis_rank > a.synthesis_rank for a, b in zip(cands, cands[1:]))
    # the first is the geometric choice itself, in its own order
    geo = synthesize_grasp(run, obj)
    assert cands[0].grasp.indices == geo.indices and cands[0].order == (0, 1, 2)
    # each candidate is an Algorithm-1 triangle (Q1, Q2 ascending) whose hand and arm plans succeeded
    allc = candidate_grasps(run, obj, 4 * K)
    for c in cands:
        g = allc[c.synthesis_rank]
        assert sorted(c.grasp.indices) == sorted(g.indices)
        assert c.grasp.synthesis.q1 <= run.synthesis.q1_max
        assert c.hand.ok and c.arm.trajectory is not None
    q2 = [c.grasp.synthesis.q2 for c in cands]
    assert q2 == sorted(q2)


def test_candidates_planned_on_the_workers_are_the_ones_planned_here(cylinder_candidates):
    """The ranking plans the hands and arms after the first candidate on its worker pool: the same
    candidates, in the same finger order, with the same pregrasps and arm plans as one by one here."""
    from orchestrator.run.ranking import prepare_candidates, warm_worker
    from orchestrator.run.batch import LocalPool

    run, obj, here = cylinder_candidates
    with LocalPool(2) as pool:
        pool.start(warm_worker)
        there, _skipped = prepare_candidates(run, obj, K, pool=pool)
    assert [(c.synthesis_rank, c.order) for c in there] == [(c.synthesis_rank, c.order) for c in here]
    for a, b in zip(here, there):
        assert a.grasp.indices == b.grasp.indices and a.hand.q_m == b.hand.q_m
        np.testing.assert_array_equal(a.hand.tcp.homogeneous, b.hand.tcp.homogeneous)
        np.testing.assert_array_equal(a.arm.trajectory.q_arm, b.arm.trajectory.q_arm)
        np.testing.assert_array_equal(a.arm.trajectory.q_hand, b.arm.trajectory.q_hand)


def test_a_local_pool_keeps_its_workers_across_maps():
    import os

    from orchestrator.run.batch import LocalPool

    with LocalPool(2) as pool:
        pool.start()
        first = set(pool.map(os.getpid, [()] * 6))
        second = set(pool.map(os.getpid, [()] * 6))
        assert pool.map(math.hypot, [(3.0, 4.0), (5.0, 12.0)]) == [5.0, 13.0]
        with pytest.raises(ValueError, match="math domain error"):
            pool.map(math.sqrt, [(4.0,), (-1.0,)])
        third = set(pool.map(os.getpid, [()] * 6))
    # kept: the three maps ran on at most the pool's two processes (a pool per map would show up to six);
    # which of them took a map's tasks depends on scheduling (one may still be starting)
    pids = first | second | third
    assert 1 <= len(pids) <= 2 and os.getpid() not in pids


def test_shared_body_facets_are_the_union_of_the_candidates(cylinder_candidates):
    """One spec for all: per finger the union of every candidate's own facet candidates (in its
    finger order), the far-side guard on; one candidate alone gives exactly the single-grasp text."""
    from orchestrator.sim.body import body_modelica, body_spec

    run, obj, cands = cylinder_candidates
    kw = dict(R=run.fingertip_radius, gap=run.closing.approach_gap, max_depth=run.closing.max_depth, law=run.law)
    union, _ = body_spec(obj.mesh, [c.contacts for c in cands], **kw)
    assert union.far_side_guard
    own = [body_spec(obj.mesh, c.contacts, **kw)[0] for c in cands]
    for f in range(3):
        assert set(union.contact_facets[f]) == set().union(*(set(o.contact_facets[f]) for o in own))
    single, _ = body_spec(obj.mesh, cands[0].contacts, **kw)
    assert not single.far_side_guard
    assert body_modelica(single) == body_modelica(body_spec(obj.mesh, [cands[0].contacts], **kw)[0])
    text = body_modelica(union)
    assert "d > -R)" in text and "d > -R)" not in body_modelica(single)


def test_far_side_guard_keeps_far_facets_out():
    """The contact mirror (the model's facet geometry): a fingertip touching the +x face of a cube with
    the -x face's facets among its candidates sees a false penetration of R + the cube's width without
    the guard, and with it exactly what it sees on its own facets."""
    from orchestrator.geometry.meshing import mesh_primitive
    from orchestrator.sim.body import on_table
    from orchestrator.sim.quasistatic import _ContactMirror

    mesh = mesh_primitive("cube", {"edge": 0.04}, target_nodes=40)
    nodes, _ = on_table(np.asarray(mesh.nodes))
    faces = np.asarray(mesh.surface_faces)
    cen = nodes[faces].mean(axis=1)
    n = np.cross(nodes[faces[:, 1]] - nodes[faces[:, 0]], nodes[faces[:, 2]] - nodes[faces[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    plus = tuple(np.flatnonzero(n[:, 0] > 0.99))
    minus = tuple(np.flatnonzero(n[:, 0] < -0.99))
    R = 0.01
    c = np.array([[0.02 + R - 2e-4, 0.0, 0.02], [1, 1, 1], [2, 2, 2]])   # 0.2 mm into the +x face
    own = _ContactMirror(faces, (plus, (), ()), R, 1e-4).contact(nodes, c)
    assert own["on"][0] and own["delta"][0] == pytest.approx(2e-4, rel=1e-6)
    both = (tuple(sorted(plus + minus)), (), ())
    bad = _ContactMirror(faces, both, R, 1e-4).contact(nodes, c)
    assert bad["delta"][0] > 0.03            # R + ~0.04 m through the body, from the far face
    guarded = _ContactMirror(faces, both, R, 1e-4, far_side_guard=True).contact(nodes, c)
    assert guarded["delta"][0] == pytest.approx(own["delta"][0], rel=1e-12)
    np.testing.assert_allclose(guarded["n"][0], own["n"][0], atol=1e-12)


# ------------------------------------------------------------------------------------ the ranked run

@pytest.mark.slow
def test_rigid_choice_is_unstable_and_the_ranking_picks_a_stable_grasp(ranked_cylinder):
    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    geo = rk.candidates[0]
    assert geo.rank == 0 and geo.order == (0, 1, 2)
    assert not geo.metrics["stable"], geo.result.reason
    assert geo.verdict.startswith("rejected: ")
    best = rk.best
    assert best.metrics["stable"] and best.rank != 0 and best.verdict.startswith("chosen")
    # the run is the chosen candidate's: its grasp, thresholds and verdict
    s = report.summary
    assert s["stable"] is True and s["status"] == "complete"
    assert s["ranking"]["chosen_rank"] == best.rank and not s["ranking"]["chosen_is_geometric_choice"]
    assert s["synthesis"]["indices"] == list(best.grasp.indices)
    np.testing.assert_array_equal(s["closing"]["thresholds_N"], best.result.thresholds)
    assert s["closing"]["fmu"]["file"] == rk.fmu.path.name


@pytest.mark.slow
def test_ranking_equals_a_brute_force_loop(ranked_cylinder, brute_force):
    """The parallel ranking (2 workers) and the candidates closed one by one with the criterion applied
    by hand: the same closings and the same choice."""
    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    run = _run_options()
    weight = run.body_parameters["rho"] * rk.fmu.mass_per_density * G
    keys = []
    for c, r in zip(rk.candidates, brute_force):
        assert r.equilibrium == c.result.equilibrium and r.stable == c.result.stable
        np.testing.assert_array_equal(r.thresholds, c.result.thresholds)   # deterministic: bit for bit
        if not r.equilibrium:
            keys.append((1, math.inf, 0.0, math.inf, c.rank))
            continue
        last = r.trace[r.trace.phase == "close"].iloc[-1]
        nrm = np.array([[last[out("n", f, ax)] for ax in AXES] for f in range(3)])
        tip = np.array([[last[out("c", f, ax)] for ax in AXES] for f in range(3)])
        com = np.array([last[out("com", None, ax)] for ax in AXES])
        cap = holding_capacity(r.thresholds, nrm, run.body_parameters["mu"], points=tip - run.fingertip_radius * nrm,
                               com=com, at_most=True)
        peak = max(r.trace[out("delta", f)].max() for f in range(3))
        keys.append((0 if r.stable else 1, float(sum(r.thresholds)), -cap / weight, peak, c.rank))
        assert c.metrics["total_N"] == pytest.approx(sum(r.thresholds), rel=1e-12)
        assert c.metrics["margin"] == pytest.approx(cap / weight, rel=1e-12)
        assert c.metrics["peak_penetration_m"] == pytest.approx(peak, rel=1e-12)
    by_hand = min(range(len(keys)), key=lambda i: keys[i])
    assert rk.chosen == by_hand


@pytest.mark.slow
def test_ranking_is_deterministic(ranked_cylinder):
    """The closings of the quasi-static candidates again (the one of minutes, the geometric choice's dynamic
    fallback, is compared bit for bit by the brute force), on 2 workers in the reverse order of the tasks:
    the same thresholds, and the same choice among them."""
    from orchestrator.run import ranking as rkm

    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    run = _run_options()
    quick = [c for c in rk.candidates if c.result.fallback_reason is None]
    assert rk.best in quick and len(quick) >= 2
    jobs = rkm.closing_jobs(run, report.stages["object"], quick, rk.fmu)
    again = rkm.run_closings(jobs[::-1], workers=2)
    for index, _case, result, error, _wall in again:
        assert error is None
        np.testing.assert_array_equal(result.thresholds, quick[index].result.thresholds)
    copies = [rkm.CandidateRun(c.rank, c.synthesis_rank, c.grasp, c.order, c.hand, c.arm, c.paths) for c in quick]
    rkm.collect(copies, again, run.body_parameters, rk.fmu, False)
    assert quick[rkm.choose(copies, False)[0]] is rk.best


@pytest.mark.slow
def test_one_body_fmu_per_mesh(ranked_cylinder):
    report, new = ranked_cylinder
    rk = report.stages["ranking"]
    assert len(new) <= 1, new   # the shared body, or nothing when an earlier run left it in the cache
    assert rk.fmu.grasps == K and report.summary["ranking"]["shared_fmu"]["grasps"] == K
    from orchestrator.run.ranking import closing_jobs

    jobs = closing_jobs(_run_options(), report.stages["object"], rk.candidates, rk.fmu)
    assert {job[2].path for job in jobs} == {rk.fmu.path}


@pytest.mark.slow
def test_the_result_lists_every_candidate(ranked_cylinder):
    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    d = report.out_dir
    s = json.loads((d / "summary.json").read_text())
    for f in ("candidates.csv", "candidates.md", "candidates.png", "closing_trace.csv", "closing.png"):
        assert (d / f).exists() and f in s["files"], f
    rows = list(csv.DictReader((d / "candidates.csv").open()))
    assert len(rows) == K
    assert [r["chosen"] for r in rows].count("yes") == 1 and rows[rk.chosen]["chosen"] == "yes"
    for r, c in zip(rows, rk.candidates):
        assert r["verdict"] == c.verdict and r["stable"] == ("yes" if c.metrics["stable"] else "no")
        assert int(r["rank"]) == c.rank and float(r["Q1"]) == pytest.approx(c.grasp.synthesis.q1, rel=1e-5)
    md = (d / "candidates.md").read_text()
    assert f"**Chosen: rank {rk.best.rank}**" in md and md.count("rejected: ") == K - 1
    assert s["ranking"]["why"] == rk.why and s["ranking"]["table"][rk.chosen]["chosen"]


@pytest.mark.slow
def test_a_grasp_closes_the_same_on_the_shared_body_as_on_its_own(ranked_cylinder):
    """Extra facets a finger never touches change nothing: the scenario cylinder's grasp (its choice with
    min_holding 0.25, one of the ranked candidates) on the shared body and on its own single-grasp body
    (fmus/GraspBodyCylinder.fmu, or its build in the cache)."""
    from orchestrator.sim.body import body_fmu
    from orchestrator.sim.quasistatic import close_quasistatic

    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    obj = report.stages["object"]
    run = _run_options()
    own = load_scenario(REPO / "scenarios" / "cylinder.yaml")
    from orchestrator.run.pipeline import synthesize_grasp
    from orchestrator.run.resolve import resolve

    geo = synthesize_grasp(resolve(own), obj)
    match = [c for c in rk.candidates if sorted(c.grasp.indices) == sorted(geo.indices)]
    assert match, "the scenario's grasp is not among the ranked candidates"
    c = match[0]
    fmu_own = body_fmu(obj.mesh, GraspContacts(geo.points, geo.normals), R=run.fingertip_radius, options=run.closing,
                       law=run.law)
    assert fmu_own.grasps == 1 and not fmu_own.far_side_guard and fmu_own.path != rk.fmu.path
    r_own = close_quasistatic(fmu_own, GraspContacts(geo.points, geo.normals), run.body_parameters, run.closing,
                              run.quasistatic, mesh=obj.mesh)
    r_shared = close_quasistatic(rk.fmu, c.contacts, run.body_parameters, run.closing, run.quasistatic, mesh=obj.mesh)
    order = [list(geo.indices).index(i) for i in c.grasp.indices]   # shared finger j = own finger order[j]
    assert r_own.increments == r_shared.increments and r_own.stable == r_shared.stable
    np.testing.assert_allclose(r_shared.thresholds, r_own.thresholds[order], rtol=1e-6, atol=0)


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_map_tasks_runs_on_both_batch_executors(executor):
    from orchestrator.run.batch import map_tasks

    assert map_tasks(math.hypot, [(3.0, 4.0), (5.0, 12.0), (8.0, 15.0)], jobs=2, executor=executor) == [5.0, 13.0, 17.0]
    with pytest.raises(ValueError, match="math domain error"):
        map_tasks(math.sqrt, [(4.0,), (-1.0,)], jobs=2, executor=executor)


@pytest.mark.slow
def test_robustness_closes_at_the_perturbed_parameters_on_the_same_body(ranked_cylinder):
    """rank_robustness: each candidate also closes at E and mu -+20 % (FMU parameters of the same shared
    body, no build), and the criterion counts the perturbed cases it survives."""
    from orchestrator.run import ranking as rkm

    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    run = _run_options()
    # two stable candidates (quasi-static closings of seconds; the geometric choice's fall back to minutes)
    other = next(c for c in rk.candidates if c.metrics["stable"] and c is not rk.best)
    two = [rkm.CandidateRun(c.rank, c.synthesis_rank, c.grasp, c.order, c.hand, c.arm) for c in (other, rk.best)]
    jobs = rkm.closing_jobs(run, report.stages["object"], two, rk.fmu, robustness=True)
    assert len(jobs) == 2 * 5 and {j[2].path for j in jobs} == {rk.fmu.path}
    outcomes = rkm.run_closings(jobs, workers=2)
    rkm.collect(two, outcomes, run.body_parameters, rk.fmu, True)
    E, mu = run.body_parameters["E"], run.body_parameters["mu"]
    for c in two:
        assert set(c.perturbed) == {"E+", "E-", "mu+", "mu-"}
        assert c.metrics["perturbed_cases"] == 4 and 0 <= c.metrics["perturbed_stable"] <= 4
        for case, r in c.perturbed.items():
            assert not isinstance(r, str), r
            name, sign = case[:-1], 1 if case[-1] == "+" else -1
            assert r.parameters[name] == pytest.approx((E if name == "E" else mu) * (1 + 0.2 * sign), rel=1e-12)
    # a softer body needs more indentation for the same force: E - closes deeper than E +
    best = two[1]
    assert (rkm.evaluate(best.perturbed["E-"], run.body_parameters, rk.fmu)["peak_penetration_m"]
            > rkm.evaluate(best.perturbed["E+"], run.body_parameters, rk.fmu)["peak_penetration_m"])
    chosen, _why = rkm.choose(two, True)
    keys = [rkm.sort_key(c, True) for c in two]
    assert chosen == min(range(2), key=lambda i: keys[i])


@pytest.mark.slow
def test_without_the_fallback_a_failed_quasistatic_closing_is_a_rejection(ranked_cylinder):
    """rank_fallback false: a candidate whose quasi-static Newton fails is rejected as not stable at once
    (the geometric choice here, whose closing falls back to the dynamic path by default)."""
    import dataclasses

    from orchestrator.run import ranking as rkm
    from orchestrator.run.resolve import resolve

    report, _new = ranked_cylinder
    rk = report.stages["ranking"]
    geo = rk.candidates[0]
    if geo.result.fallback_reason is None:
        pytest.skip("the geometric choice closed on the quasi-static path here")
    run = resolve(validate(cylinder_doc(rank_by="closing", candidates=K, rank_fallback=False), source="cylinder.yaml"))
    job = rkm.closing_jobs(run, report.stages["object"], [dataclasses.replace(geo)], rk.fmu)[0]
    assert job[6].fallback is False
    index, case, result, error, _wall = rkm.close_job(*job)
    assert result is None and error.startswith("NewtonFailure")
    c = dataclasses.replace(geo, result=None, error=error)
    c.metrics = rkm.evaluate(None, run.body_parameters, rk.fmu)
    assert not c.metrics["stable"] and c.metrics["total_N"] == math.inf
