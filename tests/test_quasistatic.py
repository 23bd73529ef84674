"""The quasi-static closing (orchestrator.sim.quasistatic) against the dynamic one (close_grasp) on the
paper's three objects (their committed body FMUs), its static residuals, its fallback, its parts
(contact mirror, coloured Jacobian, colouring), and the whole pipeline on scenarios/cube.yaml with the
quasi-static default.

The quasi-static closings take 1-3 s each. The dynamic references are the session fixtures of
tests/conftest.py (``cube_closing``, ``sphere_closing``, ``cylinder_closing``: 0.5-1.5 min each on 2
shared cores), shared with tests/test_closing.py and tests/test_execution.py; the tests that need
them are marked slow.
"""

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.sparse as sp

from conftest import CUBE_PLANNING
from orchestrator.errors import SoftGraspError
from orchestrator.sim import quasistatic as qsm
from orchestrator.sim.closing import G
from orchestrator.sim.options import BH8_FINGERTIP_SPEED, ClosingOptions, QuasiStaticOptions

PLANNING = CUBE_PLANNING
OPTIONS = ClosingOptions()
QS = QuasiStaticOptions()
OBJECTS = ["cube", "sphere", "cylinder"]
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module", params=OBJECTS)
def static(request):
    """The quasi-static closing of one paper object, timed: (name, (mesh, contacts, fmu), result, wall s)."""
    body = request.getfixturevalue(f"{request.param}_body")
    mesh, contacts, fmu = body
    assert fmu.cached and fmu.path.parent.name == "fmus"   # the committed FMU, no build
    t0 = time.perf_counter()
    result = qsm.close_quasistatic(fmu, contacts, PLANNING, OPTIONS, mesh=mesh)
    return request.param, body, result, time.perf_counter() - t0


def _weight(fmu) -> float:
    return PLANNING["rho"] * fmu.mass_per_density * G


# ----------------------------------------------------------------------------- the quasi-static path itself

def test_quasistatic_path_converges_without_fallback(static):
    name, _body, r, wall = static
    assert r.method == "quasistatic" and r.fallback_reason is None
    assert r.equilibrium and r.stats["failed_solves"] == 0
    # no time on this path: increments and the physical closing duration instead
    assert r.equilibrium_time is None and r.touch_times == [None] * 3 and "time" not in r.trace
    assert r.increments >= 1 and list(r.trace.increment) == list(range(len(r.trace)))
    assert set(r.trace.phase) == {"close", "lift"}
    assert r.closing_duration == pytest.approx(max(r.finger_advance) / OPTIONS.finger_speed)
    for f in range(3):
        assert 0 < r.touch_distances[f] < r.finger_advance[f] < r.touch_distances[f] + OPTIONS.max_depth
    print(f"\n{name}: quasi-static {wall:.2f} s wall ({r.stats['cpu_total_s']:.2f} s CPU), {r.stats['rhs_evaluations']} "
          f"RHS, thresholds {np.round(r.thresholds, 4)} N, {r.increments} increments, closing "
          f"{r.closing_duration * 1e3:.1f} ms at {OPTIONS.finger_speed} m/s")


def test_thresholds_hold_the_weight_with_the_safety_factor(static):
    _name, (_mesh, _contacts, fmu), r, _wall = static
    weight = _weight(fmu)
    steps = r.trace[r.trace.step.isin(["touch", "close"])]
    assert len(steps) == r.increments
    assert steps.capacity.iloc[-1] >= OPTIONS.safety * weight
    assert (steps.capacity.iloc[:-1] < OPTIONS.safety * weight).all()   # the first equilibrium that holds it
    last = r.trace[r.trace.phase == "close"].iloc[-1]
    assert [last[f"fn{f}"] for f in range(3)] == pytest.approx(list(r.thresholds), rel=1e-12)
    assert np.all(r.tangential <= PLANNING["mu"] * r.thresholds * (1 + 1e-9))   # inside the friction cones


def test_static_residual_vanishes_at_the_reported_equilibria(static):
    """A fresh ME instance with the dynamic closing's parameters (ct restored) sees no force imbalance
    beyond the tolerance and no rate of any other state at the closing's and the lift's equilibria:
    the static states are rest states of the dynamic model."""
    _name, (mesh, contacts, fmu), r, _wall = static
    tol = QS.force_tol * _weight(fmu)
    for key in ("closing", "lift"):
        d = qsm.static_residual(fmu, mesh, contacts, PLANNING, r.states[key], OPTIONS)
        assert d["node_force_max_N"] <= tol * 1.001, (key, d)
        assert d["der_w_max"] < 1e-12 and d["der_cv_max"] == 0.0 and d["der_dc_max"] == 0.0, (key, d)
    res = r.residuals
    assert res["node_force_max_N"] <= tol
    assert res["net_force_rel"] < 1e-4 and res["net_torque_rel"] < 1e-4   # the dynamic test accepts 5e-2


def test_lift_check_holds_without_the_table(static):
    _name, _body, r, _wall = static
    assert r.stable, r.reason
    assert r.lift_slip.max() < OPTIONS.slip_tol and r.com_drop < OPTIONS.slip_tol
    lift = r.trace[r.trace.phase == "lift"]
    assert lift.zTable.iloc[-1] == pytest.approx(-OPTIONS.lift_drop)
    assert lift.fTablez.iloc[-1] == 0.0            # a free body, held by the contacts only


def test_cube_closing_stage_within_3_s(static):
    """The issue's speed goal: the cube's whole closing stage (settle, approach, closing, lift) within
    MuJoCo's ~3 s; checked on CPU time (the 2 cores are shared), wall time with a margin."""
    name, _body, r, wall = static
    if name != "cube":
        pytest.skip("timed on the cube")
    assert r.stats["cpu_total_s"] < 3.0
    assert wall < 10.0


# ----------------------------------------------------------------------------- against the dynamic path

@pytest.mark.slow
def test_thresholds_equal_the_dynamic_relaxation_within_2_percent(static, request):
    """The issue's test: quasi-static and dynamic-relaxation thresholds equal within 2 % per finger on
    the sphere, cube and cylinder (1 % in sum), with the same number of settled increments."""
    name, _body, r, _wall = static
    dyn = request.getfixturevalue(f"{name}_closing")
    assert dyn.equilibrium and dyn.method == "dynamic", dyn.reason
    np.testing.assert_allclose(r.thresholds, dyn.thresholds, rtol=0.02)
    assert r.thresholds.sum() == pytest.approx(dyn.thresholds.sum(), rel=0.01)
    assert r.increments == dyn.increments
    assert r.closing_duration == pytest.approx(dyn.closing_duration, rel=0.01)   # the same advances
    print(f"\n{name}: quasi-static {np.round(r.thresholds, 4)} N, dynamic {np.round(dyn.thresholds, 4)} N "
          f"({dyn.stats['wall_total_s']:.1f} s wall, {dyn.equilibrium_time:.3f} s of pseudo-time), differences "
          f"{np.round(100 * (r.thresholds / dyn.thresholds - 1), 2)} %")


@pytest.mark.slow
def test_lift_check_verdicts_equal(static, request):
    name, _body, r, _wall = static
    dyn = request.getfixturevalue(f"{name}_closing")
    assert r.stable == dyn.stable, (r.reason, dyn.reason)
    assert r.com_drop == pytest.approx(dyn.com_drop, abs=0.05e-3)


@pytest.mark.slow
def test_forced_fallback_runs_the_dynamic_closing_and_says_why(cube_body, cube_closing, monkeypatch):
    """Newton allowed no iteration: the dynamic path takes over (here its result is the session's
    dynamic closing of the cube, not recomputed) and the result says which path ran and why."""
    mesh, contacts, fmu = cube_body
    calls = []

    def dynamic(fmu_, contacts_, parameters, options, paths=None, **_kw):
        calls.append((fmu_, parameters, options, paths))
        return dataclasses.replace(cube_closing, stats=dict(cube_closing.stats))

    monkeypatch.setattr(qsm, "close_grasp", dynamic)
    r = qsm.close_quasistatic(fmu, contacts, PLANNING, OPTIONS, dataclasses.replace(QS, max_iterations=0), mesh=mesh)
    assert calls == [(fmu, PLANNING, OPTIONS, None)]
    assert r.method == "dynamic" and r.fallback_reason.startswith("NewtonFailure: Newton did not converge")
    np.testing.assert_array_equal(r.thresholds, cube_closing.thresholds)
    assert r.equilibrium_time == cube_closing.equilibrium_time and "time" in r.trace
    assert r.stats["wall_quasistatic_attempt_s"] > 0
    with pytest.raises(qsm.NewtonFailure):   # without the fallback the failure is raised
        qsm.close_quasistatic(fmu, contacts, PLANNING, OPTIONS,
                              dataclasses.replace(QS, max_iterations=0, fallback=False), mesh=mesh)


# ----------------------------------------------------------------------------- parts

@pytest.fixture(scope="module")
def cube_static(cube_body):
    mesh, contacts, fmu = cube_body
    return mesh, contacts, fmu, qsm.close_quasistatic(fmu, contacts, PLANNING, OPTIONS, mesh=mesh)


def _static_body(fmu, contacts, mesh, ct=None):
    from orchestrator.model.interface import fingertip_start
    from orchestrator.sim.closing import FingerPaths, closing_parameters

    track = FingerPaths(contacts, np.array([0.0, 0.0, fmu.z_shift]), 0.01, OPTIONS.approach_gap)
    params = closing_parameters(PLANNING, OPTIONS)
    if ct is not None:
        params["ct"] = ct
    params.update({fingertip_start(f, ax): float(track.starts[f][k]) for f in range(3) for k, ax in enumerate("xyz")})
    return qsm._StaticBody(fmu, mesh, params, QS, _weight(fmu))


def test_contact_mirror_matches_the_fmu_geometry_and_surface_velocity(cube_static):
    """The numpy mirror of the facet contact gives the FMU's normals and penetrations, and its
    surface-point interpolation the FMU's vs{f} (the friction increment's kinematics)."""
    mesh, contacts, fmu, r = cube_static
    body = _static_body(fmu, contacts, mesh)
    try:
        st = r.states["closing"]
        body.set_load(st["c"], st["z_table"])
        rng = np.random.default_rng(1)
        u = st["u"] + rng.normal(scale=2e-6, size=st["u"].shape)
        du = rng.normal(scale=1e-3, size=st["u"].shape)     # node velocities, m/s
        body.me.x[body.iu] = u
        body.me.x[body.iv] = du
        names = tuple(f"{c}{f}{ax}" for c in ("n", "vs") for f in range(3) for ax in "xyz") + tuple(f"delta{f}" for f in range(3))
        got = dict(zip(names, body.me.get(names)))
        geo = body.mirror.contact(body.X + u.reshape(-1, 3), st["c"])
        assert geo["on"].all()
        n_fmu = np.array([[got[f"n{f}{ax}"] for ax in "xyz"] for f in range(3)])
        vs_fmu = np.array([[got[f"vs{f}{ax}"] for ax in "xyz"] for f in range(3)])
        np.testing.assert_allclose(geo["n"], n_fmu, atol=1e-12)
        np.testing.assert_allclose(geo["delta"], [got[f"delta{f}"] for f in range(3)], rtol=1e-10)
        np.testing.assert_allclose(body.mirror.surface_shift(geo, du.reshape(-1, 3)), vs_fmu, atol=1e-15)
        # the node masses are the FMU's (checked against its kinetic energy at setup)
        assert body.stats["mass_source"] == "mesh"
    finally:
        body.close()


def test_coloured_jacobian_matches_directional_differences(cube_static):
    mesh, contacts, fmu, r = cube_static
    body = _static_body(fmu, contacts, mesh, ct=qsm.STATIC_CT)
    try:
        st = r.states["closing"]
        body.u, body.w, body.c, body.z_table, body.on = st["u"], st["w"], st["c"], st["z_table"], np.ones(3, bool)
        body.set_load(st["c"], st["z_table"])
        body.jacobian(body.u)
        J = body.J
        assert J.nnz / J.shape[0] < 60       # sparse: the tetrahedra, the table and the contact cliques
        assert body.stats["colours"][-1] < J.shape[0] / 4
        rng = np.random.default_rng(2)
        v = rng.normal(size=J.shape[0])
        h = 1e-9 / np.abs(v).max()
        r0 = body.residual(body.u, body.trial(body.u))
        up = body.u + h * v
        fd = (body.residual(up, body.trial(up)) - r0) / h
        assert np.abs(J @ v - fd).max() < 1e-3 * np.abs(fd).max()
    finally:
        body.close()


def test_greedy_colouring_separates_columns_that_share_a_row():
    """Every pair of nodes at distance 1 or 2 gets different colours (brute force on random graphs),
    and a path graph needs exactly 3 colours."""
    rng = np.random.default_rng(0)
    for n, m in ((30, 40), (80, 200), (150, 300)):
        i, j = rng.integers(0, n, m), rng.integers(0, n, m)
        A = sp.coo_matrix((np.ones(2 * m + n), (np.r_[i, j, np.arange(n)], np.r_[j, i, np.arange(n)])), shape=(n, n))
        colour = qsm.greedy_colouring(A)
        dense = A.toarray() > 0
        share = (dense.astype(int) @ dense.astype(int)) > 0
        a, b = np.nonzero(np.triu(share, 1))
        assert np.all(colour[a] != colour[b])
    path = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(10, 10))
    assert qsm.greedy_colouring(path).max() + 1 == 3


def test_no_false_stable_verdict_for_a_grasp_that_cannot_hold(cube_static):
    """Closing only to half the weight (safety 0.5): the lift must not be reported as held. The static
    path either finds the slip or finds no equilibrium (then the dynamic path would decide)."""
    mesh, contacts, fmu, _r = cube_static
    weak = dataclasses.replace(OPTIONS, safety=0.5)
    try:
        r = qsm.close_quasistatic(fmu, contacts, PLANNING, weak, dataclasses.replace(QS, fallback=False), mesh=mesh)
    except qsm.NewtonFailure:
        return
    assert not r.stable, r.reason


def test_mesh_that_does_not_match_the_fmu_is_refused(cube_static, sphere_body):
    _mesh, contacts, fmu, _r = cube_static
    other = sphere_body[0]
    with pytest.raises(SoftGraspError, match="does not match"):
        qsm.close_quasistatic(fmu, contacts, PLANNING, OPTIONS, mesh=other)


def test_finger_speed_is_the_bh8_tip_speed():
    """BH8_FINGERTIP_SPEED is the mean speed of the fingertip centre over the finger's range at the
    hand's top finger speed (inner joint FINGER_VMAX, outer coupled 1:3)."""
    from orchestrator.kinematics import hand
    from orchestrator.kinematics.trajectory import FINGER_VMAX

    inner = np.radians(np.linspace(0.0, 140.0, 1401))
    tips = np.array([hand.planar_points(q, q / 3)[-1] for q in inner])
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / np.diff(inner) * FINGER_VMAX
    assert BH8_FINGERTIP_SPEED == pytest.approx(speed.mean(), abs=0.005)
    assert 0.2 < speed.min() and speed.max() < 0.31
    assert OPTIONS.finger_speed == BH8_FINGERTIP_SPEED


# ----------------------------------------------------------------------------- the pipeline

@pytest.fixture(scope="module")
def cube_run(tmp_path_factory):
    from orchestrator.cli import main

    out = tmp_path_factory.mktemp("qs")
    code = main(["run", str(REPO / "scenarios" / "cube.yaml"), "--out", str(out), "--quiet"])
    return code, out / "cube"


def test_softgrasp_run_cube_takes_the_quasistatic_path(cube_run, cube_static):
    """`softgrasp run scenarios/cube.yaml` with the default simulation.method: the quasi-static closing
    (no fallback) gives the thresholds of close_quasistatic on the same body, the summary says which path
    ran, labels time honestly, the trace is numbered by increment, and the execution stage (dynamic, the
    body FMU in CS with these thresholds) and the lift check work after it."""
    code, res = cube_run
    assert code == 0
    s = json.loads((res / "summary.json").read_text())
    c = s["closing"]
    assert c["method"] == c["method_requested"] == "quasistatic" and c["fallback_reason"] is None
    assert c["equilibrium"] is True and c["stable"] is True, c["reason"]
    # the same closing on the run's own fingertip paths (hand paths through the motors by default)
    from orchestrator.run import pipeline as P
    from orchestrator.run.resolve import resolve
    from orchestrator.run.scenario import load_scenario

    run = resolve(load_scenario(REPO / "scenarios" / "cube.yaml"))
    obj = P.prepare_object(run)
    syn = P.synthesize_grasp(run, obj)
    paths = P._hand_paths(run, P.plan_hand(run, obj, syn), obj.mesh)[0] if run.paths == "hand" else None
    from orchestrator.grasp.liftable import GraspContacts
    from orchestrator.sim.body import body_fmu

    contacts = GraspContacts(syn.points, syn.normals)
    fmu = body_fmu(obj.mesh, contacts, R=run.fingertip_radius, options=run.closing, law=run.law)
    assert fmu.path == cube_static[2].path  # the committed cube body
    direct = qsm.close_quasistatic(fmu, contacts, run.body_parameters, run.closing, run.quasistatic, mesh=obj.mesh,
                                   paths=paths)
    np.testing.assert_allclose(c["thresholds_N"], direct.thresholds, rtol=1e-6)
    assert c["increments"] == direct.increments
    assert c["equilibrium_pseudo_time_s"] is None and c["end_pseudo_time_s"] is None and c["t_max_pseudo_s"] is None
    assert c["touch_pseudo_times_s"] == [None] * 3
    assert c["finger_speed_mm_s"] == pytest.approx(BH8_FINGERTIP_SPEED * 1e3)
    assert c["closing_duration_s"] == pytest.approx(max(c["finger_advance_mm"]) / c["finger_speed_mm_s"])
    assert c["stats"]["rhs_evaluations"] > 0 and c["residuals"]["node_force_max_N"] < 1e-6
    trace = pd.read_parquet(res / "closing_trace.parquet")
    assert "time" not in trace and list(trace.increment) == list(range(len(trace)))
    assert set(trace.phase) == {"close", "lift"} and (res / "closing.png").stat().st_size > 0
    e = s["execution"]
    assert e["status"] == "done" and e["success"] is True, e["reason"]
    from orchestrator.run.scenario import load_scenario

    scale = load_scenario(REPO / "scenarios" / "cube.yaml").execution.thresholds_scale
    np.testing.assert_allclose(e["references_N"], np.array(c["thresholds_N"]) * scale, rtol=1e-12)
    assert math.isfinite(s["timings_s"]["closing"])
