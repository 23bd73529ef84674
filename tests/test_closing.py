"""Grasp closing in co-simulation on the paper's cube: equilibrium, lift check, physical trends.

Each closing takes about half a minute of wall time; runs are shared through module fixtures.
"""

from pathlib import Path

import numpy as np
import pytest

from orchestrator.sim.closing import G, close_grasp
from orchestrator.sim.options import ClosingOptions
from orchestrator.sim.body import body_fmu
from orchestrator.grasp.liftable import paper_grasp
from orchestrator.run.committed import SCENARIO_BODIES

OPTIONS = ClosingOptions(end_time=5.0)
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def cube():
    mesh, contacts = paper_grasp("cube")
    fmu = body_fmu(mesh, contacts, R=0.01)
    return mesh, contacts, fmu


@pytest.fixture(scope="module")
def nominal(cube):
    _mesh, contacts, fmu = cube
    return close_grasp(fmu, contacts, {"rho": 50.0, "mu": 0.5}, OPTIONS)


def test_committed_fmu_is_reused_without_a_build(cube):
    _mesh, _contacts, fmu = cube
    assert fmu.cached and fmu.codegen_s == 0 and fmu.compile_s == 0
    assert fmu.path.parent.name == "fmus"


@pytest.mark.parametrize("name", sorted(SCENARIO_BODIES))
def test_committed_scenario_bodies_match_their_scenarios(name):
    """fmus/<name>.fmu (orchestrator/run/committed.py) was built from the Modelica text that its bundled
    scenario's run generates now, so the run finds it (no build) and reads its candidates."""
    import hashlib

    from orchestrator.fmu.build import build_info
    from orchestrator.run.committed import scenario_body_inputs
    from orchestrator.sim.body import body_modelica, body_spec

    run, mesh, contacts = scenario_body_inputs(name)
    spec, _shift = body_spec(mesh, contacts, R=run.fingertip_radius, gap=run.closing.approach_gap,
                             max_depth=run.closing.max_depth, law=run.law)
    committed = REPO / "fmus" / f"{name}.fmu"
    assert build_info(committed)["source_sha256"] == hashlib.sha256(body_modelica(spec).encode()).hexdigest()
    fmu = body_fmu(mesh, contacts, R=run.fingertip_radius, options=run.closing, law=run.law)
    assert fmu.path == committed and fmu.cached and fmu.candidates == spec.contact_facets


def test_equilibrium_balances_fingers_table_and_gravity(cube, nominal):
    _mesh, _contacts, fmu = cube
    r = nominal
    assert r.equilibrium, r.reason
    assert 0 < r.equilibrium_time < OPTIONS.end_time
    weight = 50.0 * fmu.mass_per_density * G
    at = r.trace[r.trace.time <= r.equilibrium_time + 1e-12].iloc[-1]
    net = np.sqrt(at.fNetx**2 + at.fNety**2 + at.fNetz**2)
    assert net < OPTIONS.force_tol * weight
    # the three finger forces, the table and gravity: summed here from their own outputs
    total = np.array([sum(at[f"f{f}{ax}"] for f in range(3)) + at[f"fTable{ax}"] for ax in "xyz"])
    total[2] -= at.mass * G
    assert np.linalg.norm(total - np.array([at.fNetx, at.fNety, at.fNetz])) < 1e-6 * weight + 1e-9
    assert np.all(r.thresholds > 0)
    # the thresholds hold the weight with the safety factor, through friction
    assert 0.5 * r.thresholds.sum() >= OPTIONS.safety * weight * 0.99
    for f in range(3):  # inside the friction cone
        assert r.tangential[f] <= 0.5 * r.thresholds[f] + 1e-9


def test_no_finger_force_before_touch(nominal):
    tr = nominal.trace
    for f in range(3):
        t_touch = nominal.touch_times[f]
        assert t_touch is not None
        before = tr[tr.time < t_touch - 1e-9]
        assert (before[f"fn{f}"] == 0).all()
        # the fingertip touched after travelling about the initial clearance (2 mm)
        start = tr.iloc[0][[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy(float)
        at = tr[tr.time >= t_touch].iloc[0][[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy(float)
        assert np.linalg.norm(at - start) == pytest.approx(OPTIONS.approach_gap, abs=0.5e-3)


def test_lift_check_holds_the_object(nominal):
    assert nominal.stable, nominal.reason
    assert nominal.lift_slip.max() < OPTIONS.slip_tol
    assert (nominal.trace.phase == "lift").any()


def test_heavier_object_needs_higher_thresholds(cube, nominal):
    _mesh, contacts, fmu = cube
    heavy = close_grasp(fmu, contacts, {"rho": 100.0, "mu": 0.5}, OPTIONS)
    assert heavy.equilibrium, heavy.reason
    assert heavy.thresholds.sum() > nominal.thresholds.sum()


def test_more_friction_needs_no_higher_thresholds(cube, nominal):
    _mesh, contacts, fmu = cube
    grippy = close_grasp(fmu, contacts, {"rho": 50.0, "mu": 0.9}, OPTIONS)
    assert grippy.equilibrium, grippy.reason
    assert grippy.thresholds.sum() <= nominal.thresholds.sum() * 1.001


@pytest.mark.parametrize("change", [{"parameters": {"massScale": 500.0}}, {"options": {"step": 2e-3}}],
                         ids=["mass-scaling-x500", "communication-step-2ms"])
def test_thresholds_do_not_depend_on_numerical_choices(cube, nominal, change):
    """Inertia scaled x500 instead of x1000, or 2 ms communication steps instead of 1 ms, give the same
    static forces within 15 % (each finger) and 5 % (their sum)."""
    import dataclasses

    _mesh, contacts, fmu = cube
    options = dataclasses.replace(OPTIONS, **change.get("options", {}))
    other = close_grasp(fmu, contacts, {"rho": 50.0, "mu": 0.5, **change.get("parameters", {})}, options)
    assert other.equilibrium, other.reason
    np.testing.assert_allclose(other.thresholds, nominal.thresholds, rtol=0.15)
    assert other.thresholds.sum() == pytest.approx(nominal.thresholds.sum(), rel=0.05)


def test_holding_capacity_against_hand_computed_cases():
    from orchestrator.grasp.quality import holding_capacity

    side = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    # two opposed horizontal contacts of 1 N, mu = 0.5: friction holds 2 * 0.5 * 1 N
    assert holding_capacity(np.array([1.0, 1.0, 0.0]), side, 0.5) == pytest.approx(1.0, rel=1e-6)
    # frictionless contacts hold nothing against gravity
    assert holding_capacity(np.array([1.0, 1.0, 1.0]), side, 0.0) == pytest.approx(0.0, abs=1e-9)
    # a contact on the top face pushes the object down by its normal force
    top = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0]])
    assert holding_capacity(np.array([1.0, 1.0, 0.2]), top, 0.5) == pytest.approx(0.8, rel=1e-6)
    # unbalanced horizontal forces cannot be held with too little friction
    assert holding_capacity(np.array([1.0, 0.0, 0.0]), side, 0.5) == 0.0
    # 1 N on the top face cancels what the side pair holds; when forces may redistribute (at most
    # 1 N each) the top contact lets go and the pair holds 1 N
    assert holding_capacity(np.ones(3), top, 0.5) == pytest.approx(0.0, abs=1e-9)
    assert holding_capacity(np.ones(3), top, 0.5, at_most=True) == pytest.approx(1.0, rel=1e-6)
    # torques: two opposed contacts 20 mm above the centre of mass hold the weight the same (the
    # friction forces' torque about the COM is balanced by the pair), a single side does not
    pts = np.array([[0.04, 0, 0.02], [-0.04, 0, 0.02], [0, 0.04, 0.0]])
    assert holding_capacity(np.array([1.0, 1.0, 0.0]), side, 0.5, points=pts, com=np.zeros(3)) == pytest.approx(1.0, rel=1e-6)


def test_liftable_points_keep_near_horizontal_normals():
    from orchestrator.grasp.liftable import liftable_points

    normals = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, np.cos(0.4), np.sin(0.4)], [0, np.cos(0.6), -np.sin(0.6)]])
    assert liftable_points(np.zeros((4, 3)), normals).tolist() == [0, 2]


@pytest.mark.parametrize("name", ["sphere", "cylinder"])
def test_rounded_paper_objects_close_and_hold(name, request):
    """The paper's sphere and lying cylinder (their committed body FMUs): static equilibrium with
    fingers + table + gravity balanced, contacts inside their friction cones, thresholds that hold
    the weight with the safety factor once forces redistribute, and a lift check that holds. About
    1-2 min each (the session fixtures of tests/conftest.py, {"rho": 50, "mu": 0.5}, shared with
    tests/test_quasistatic.py). (Session 1's platen calibration gave the cylinder negative springs:
    it stalled.)"""
    from orchestrator.grasp.quality import holding_capacity

    _mesh, _contacts, fmu = request.getfixturevalue(f"{name}_body")
    assert fmu.cached and fmu.path.parent.name == "fmus"
    r = request.getfixturevalue(f"{name}_closing")
    assert r.equilibrium, r.reason
    weight = 50.0 * fmu.mass_per_density * G
    at = r.trace[r.trace.time <= r.equilibrium_time + 1e-12].iloc[-1]
    assert np.sqrt(at.fNetx**2 + at.fNety**2 + at.fNetz**2) < ClosingOptions().force_tol * weight
    assert np.all(r.thresholds > 0) and np.all(r.tangential <= 0.5 * r.thresholds + 1e-9)
    normals = np.array([[at[f"n{f}{ax}"] for ax in "xyz"] for f in range(3)])
    tips = np.array([[at[f"c{f}{ax}"] for ax in "xyz"] for f in range(3)])
    com = np.array([at[f"com{ax}"] for ax in "xyz"])
    cap = holding_capacity(r.thresholds, normals, 0.5, points=tips - 0.01 * normals, com=com, at_most=True)
    assert cap >= ClosingOptions().safety * weight * 0.99
    assert r.stable, r.reason
    assert r.lift_slip.max() < ClosingOptions().slip_tol


@pytest.mark.slow
def test_concave_user_mesh_touches_after_the_clearance(peanut_run):
    """The peanut (a saddle-shaped waist): every fingertip touches after travelling the 2 mm
    clearance, not before, on the dynamic path. Generator version 1 counted a facet whose plane the
    centre was behind, beside the facet, as a penetration of R + distance: on concave regions fingers
    'touched' 0.7 mm early and the closing never ended. The peanut's body FMU is the run's (built on
    the first run: conftest.peanut_run)."""
    from dataclasses import replace

    clo = peanut_run.stages["closing"]
    options = replace(ClosingOptions(), end_time=1.0)
    r = close_grasp(clo.fmu, clo.contacts, {"rho": 50.0, "mu": 0.5}, options)
    tr = r.trace
    for f in range(3):
        assert r.touch_times[f] is not None
        assert (tr[tr.time < r.touch_times[f] - 1e-9][f"fn{f}"] == 0).all()
        start = tr.iloc[0][[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy(float)
        at = tr[tr.time >= r.touch_times[f]].iloc[0][[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy(float)
        assert np.linalg.norm(at - start) == pytest.approx(options.approach_gap, abs=0.5e-3)


@pytest.mark.slow
def test_peanut_reaches_equilibrium_and_is_held(peanut_run):
    """Issue 14, items 3-4: scenarios/peanut.yaml runs to the end. Turned onto its resting pose (it
    lay on one node 22.8 mm from below its centre of mass; now on one node of each lobe), the
    quasi-static closing reaches static equilibrium without falling back to the dynamic path (its
    largest node force imbalance below 1e-6 of the 0.076 N weight), the thresholds hold twice the
    weight and the lift check holds it without the table."""
    s = peanut_run.summary
    assert peanut_run.status == "complete", s["closing"].get("reason")
    rest = s["object"]["resting"]
    assert rest["turned"] and len(rest["support_nodes"]) == 2 and rest["com_offset_mm"] == pytest.approx(22.8, abs=0.1)
    c = s["closing"]
    assert c["method"] == "quasistatic" and c["fallback_reason"] is None
    assert c["equilibrium"] and c["stable"], c["reason"]
    weight = s["object"]["mass_kg"] * G
    assert c["residuals"]["node_force_max_N"] < 1e-6 * weight
    assert np.all(np.array(c["thresholds_N"]) > 0)
    assert max(c["lift_slip_mm"]) < ClosingOptions().slip_tol * 1e3 and c["com_drop_mm"] < ClosingOptions().slip_tol * 1e3


@pytest.mark.slow
def test_peanut_dynamic_closing_reaches_equilibrium_on_averages(peanut_run):
    """The dynamic path on the same settled peanut: the equilibrium judged on the window's time-averaged
    net force and torque (the momenta) is reached, below the tolerance, and the grasp is held. The
    sampled net force is reported beside it. Its thresholds sum within 5 % of the quasi-static path's
    (per finger they differ more: the dynamic path's inertial transients slip the contacts by a few
    micrometres, which the quasi-static path, sticking throughout, does not)."""
    clo = peanut_run.stages["closing"]
    r = close_grasp(clo.fmu, clo.contacts, {"rho": 50.0, "mu": 0.5}, ClosingOptions())
    assert r.equilibrium and r.stable, r.reason
    res = r.residuals
    assert res["averages_from_momenta"] == 1.0
    assert res["net_force_rel"] < ClosingOptions().force_tol and res["net_torque_rel"] < ClosingOptions().force_tol
    assert res["net_force_sampled_max_rel"] >= res["net_force_rel"] - 1e-12
    qs = np.array(peanut_run.summary["closing"]["thresholds_N"])
    assert r.thresholds.sum() == pytest.approx(qs.sum(), rel=0.05)


def test_momenta_give_the_time_averaged_net_force_and_torque(cube):
    """The equilibrium's net force and torque are the changes of the body's momentum and angular
    momentum (about the COM) over the window divided by its duration (sim.closing._Momenta): they
    equal the time averages of the FMU's own fNet and tNet outputs, integrated here on 0.1 ms
    samples while the cube settles on the table and a fingertip is pushed into it off its centre."""
    from orchestrator.sim.body import GraspBody
    from orchestrator.sim.closing import TRACE_OUTPUTS, _Momenta, closing_parameters, finger_track

    _mesh, contacts, fmu = cube
    params = closing_parameters({"rho": 50.0, "mu": 0.5}, OPTIONS)
    track = finger_track(contacts, fmu, 0.01, OPTIONS.approach_gap, None)
    dt, n = 1e-4, 300
    with GraspBody(fmu, params, track.starts, list(TRACE_OUTPUTS)) as body:
        mom = _Momenta(body, fmu, params)
        p0 = mom.read()
        for i in range(n):
            s = np.array([min(3e-3, 3e-3 * (i + 1) / n), 0.0, 0.0])
            body.step(dt, track.centres(s))
        p1 = mom.read()
        tr = body.trace()
    f = tr[["fNetx", "fNety", "fNetz"]].to_numpy()
    t = tr[["tNetx", "tNety", "tNetz"]].to_numpy()
    f_avg = np.trapezoid(f, dx=dt, axis=0) / (n * dt)
    t_avg = np.trapezoid(t, dx=dt, axis=0) / (n * dt)
    rate = (p1 - p0) / (n * dt)
    assert np.abs(f).max() > 0.01 and np.abs(t).max() > 1e-4   # forces and torques that vary
    assert np.linalg.norm(rate[:3] - f_avg) < 0.02 * np.linalg.norm(f_avg)
    assert np.linalg.norm(rate[3:] - t_avg) < 0.02 * np.linalg.norm(t_avg)


def test_equilibrium_is_judged_on_averages_not_on_aliased_samples():
    """A vibration at 912 Hz of pseudo-time (the peanut's fastest lightly damped mode: its lightest
    surface nodes on their tetrahedra) sampled every 1 ms shows a net force of 6 % of the weight in
    the samples, aliased to 88 Hz; its time average is nil and the momentum does not change: at
    equilibrium. A steady net force of the same size changes the momentum: not at equilibrium."""
    import pandas as pd

    from orchestrator.sim.closing import _equilibrium

    o, weight, radius = ClosingOptions(), 0.0757, 0.06
    t = np.arange(51) * 1e-3
    tr = pd.DataFrame({"time": t})
    vib = 0.06 * weight * np.sin(2 * np.pi * 912.0 * t + 0.3)
    for ax, v in zip("xyz", (vib, 0.5 * vib, 0 * t)):
        tr[f"fNet{ax}"] = v
        tr[f"tNet{ax}"] = 0.0
    tr["kineticEnergy"] = 1e-12
    for f in range(3):
        tr[f"fn{f}"], tr[f"slipping{f}"] = 0.3, 0.0
    rest = np.zeros(6)
    ok, res = _equilibrium(tr, weight, radius, o, rest, rest)
    assert ok and res["net_force_rel"] == 0 and res["net_force_sampled_max_rel"] > 0.05
    pushed = rest + np.array([0.06 * weight * 0.05, 0, 0, 0, 0, 0])
    ok, res = _equilibrium(tr, weight, radius, o, rest, pushed)
    assert not ok and res["net_force_rel"] == pytest.approx(0.06, rel=1e-9)
