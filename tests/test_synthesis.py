"""Tests of orchestrator.grasp.synthesis: Algorithm 1 (Q1, Q2, Psi, min Q2), exact fast search vs brute force,
deterministic ties, constraints, weighted criterion, input errors."""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the package may not be pip-installed in the venv
    sys.path.insert(0, str(ROOT))

from orchestrator.errors import InputError  # noqa: E402
from orchestrator.grasp.synthesis import (  # noqa: E402
    SynthesisConstraints,
    Weights,
    brute_force_synthesis,
    evaluate_triangles,
    synthesize,
    triangle_q1,
    triangle_q2,
)


# ------------------------------------------------------------------------------------ point sets
def _cloud(kind: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points m, com m, outward normals) of a few kinds of clouds, deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    if kind == "gauss":
        p = rng.normal(size=(n, 3)) * 0.03
        nrm = p / np.linalg.norm(p, axis=1, keepdims=True)
        com = p.mean(axis=0) + rng.normal(size=3) * 0.003
    elif kind == "sphere":
        v = rng.normal(size=(n, 3))
        nrm = v / np.linalg.norm(v, axis=1, keepdims=True)
        p = 0.04 * nrm
        com = np.zeros(3)
    elif kind == "box":
        p = rng.uniform(-1, 1, size=(n, 3)) * np.array([0.07, 0.035, 0.035])
        ax = rng.integers(0, 3, n)
        sign = rng.choice([-1.0, 1.0], n)
        half = np.array([0.07, 0.035, 0.035])
        p[np.arange(n), ax] = sign * half[ax]
        nrm = np.zeros((n, 3))
        nrm[np.arange(n), ax] = sign
        com = np.zeros(3)
    elif kind == "grid":  # binary fractions: sums are exact, so many exactly equal Q2 (ties)
        g = rng.integers(-4, 5, size=(n, 3)) * 0.25
        p = g
        nrm = np.where(np.linalg.norm(g, axis=1, keepdims=True) > 0, g, 1.0)
        nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        com = np.zeros(3)
    else:
        raise ValueError(kind)
    return p, com, nrm


def _same(a, b):
    assert a.indices == b.indices
    assert a.q1 == b.q1 and a.q2 == b.q2
    assert [c.indices for c in a.runners_up] == [c.indices for c in b.runners_up]
    assert [c.score for c in a.runners_up] == [c.score for c in b.runners_up]


def _fast_equals_brute(p, com, **kw):
    """synthesize against brute_force_synthesis: the same result, or the same InputError (then None)."""
    try:
        brute = brute_force_synthesis(p, com, **kw)
    except InputError:
        with pytest.raises(InputError):
            synthesize(p, com, count_psi="none", **kw)
        return None
    fast = synthesize(p, com, count_psi="none", **kw)
    _same(fast, brute)
    return fast


# ------------------------------------------------------------------------------------ Q1 and Q2
def test_q1_equilateral_is_zero_and_degenerate_is_two():
    s3 = math.sqrt(3)
    assert triangle_q1([0, 0, 0], [1, 0, 0], [0.5, s3 / 2, 0]) == pytest.approx(0, abs=1e-12)
    assert triangle_q1([0, 0, 0], [1, 0, 0], [3, 0, 0]) == pytest.approx(2, abs=1e-12)   # collinear
    assert triangle_q1([0, 0, 0], [1, 0, 0], [1, 0, 0]) == 2.0                            # coincident
    assert triangle_q1([0, 0, 0], [0, 0, 0], [0, 0, 0]) == 2.0


def test_q1_hand_checked_right_isoceles():
    # angles 90, 45, 45 deg: 3/(2 pi) * (pi/6 + pi/12 + pi/12) = 1/2
    assert triangle_q1([0, 0, 0], [1, 0, 0], [0, 1, 0]) == pytest.approx(0.5, abs=1e-12)
    # angles 30, 60, 90: 3/(2 pi) * (pi/6 + 0 + pi/6) = 1/2 too
    assert triangle_q1([0, 0, 0], [math.sqrt(3), 0, 0], [0, 1, 0]) == pytest.approx(0.5, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-3, 1e3), shift=st.floats(-10, 10))
def test_q1_invariant_under_rotation_translation_scale(seed, scale, shift):
    rng = np.random.default_rng(seed)
    tri = rng.normal(size=(3, 3))
    R = Rotation.random(random_state=seed).as_matrix()
    moved = scale * tri @ R.T + shift
    assert triangle_q1(*moved) == pytest.approx(triangle_q1(*tri), abs=1e-9)
    com = rng.normal(size=3)
    q2 = triangle_q2(*tri, com)
    assert triangle_q2(*moved, scale * R @ com + shift) == pytest.approx(scale * q2, rel=1e-9, abs=1e-12)


def test_q2_hand_checked():
    # centroid of (0,0,0), (3,0,0), (0,3,0) is (1,1,0); from (1,1,1) that is 1
    assert triangle_q2([0, 0, 0], [3, 0, 0], [0, 3, 0], [1, 1, 1]) == pytest.approx(1.0, abs=1e-15)
    assert triangle_q2([0, 0, 0], [3, 0, 0], [0, 3, 0], [1, 1, 0]) == 0.0
    # 3-4-5 offset: centroid (1,1,0) from (4,5,0) -> 5
    assert triangle_q2([0, 0, 0], [3, 0, 0], [0, 3, 0], [4, 5, 0]) == pytest.approx(5.0, abs=1e-12)


def test_small_case_by_hand():
    # 4 points: an equilateral triangle around the COM and a far point; the best is the triangle
    s3 = math.sqrt(3)
    p = np.array([[0.05, 0, 0], [1, 0, 0], [-0.5, s3 / 2, 0], [-0.5, -s3 / 2, 0]])
    res = synthesize(p, [0, 0, 0], q1_max=0.3)
    assert res.indices == (1, 2, 3)
    assert res.q1 == pytest.approx(0, abs=1e-12) and res.q2 == pytest.approx(0, abs=1e-12)
    assert res.n_gamma == 4 and res.n_psi == 1 and res.n_psi_method == "exact"
    assert res.runners_up == ()          # nothing else passes Q1 <= 0.3
    np.testing.assert_allclose(res.centroid, res.points.mean(axis=0))


def test_regular_tetrahedron_tie_is_lexicographically_smallest():
    # the 4 faces of a regular tetrahedron are equilateral and equally far from its centre
    p = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    for perm in itertools.permutations(range(4)):
        res = synthesize(p[list(perm)], np.zeros(3))
        assert res.indices == (0, 1, 2)
        assert [c.indices for c in res.runners_up] == [(0, 1, 3), (0, 2, 3), (1, 2, 3)]
        _same(res, brute_force_synthesis(p[list(perm)], np.zeros(3)))


def test_ties_on_a_symmetric_grid_match_brute_force_and_an_independent_oracle():
    # surface points of a 5x5x5 grid cube (binary fractions: the many optima have exactly equal Q2)
    g = np.array(list(itertools.product(range(-2, 3), repeat=3)), dtype=float) * 0.25
    p = g[np.abs(g).max(axis=1) == 0.5]
    fast, brute = synthesize(p, np.zeros(3)), brute_force_synthesis(p, np.zeros(3))
    _same(fast, brute)
    # oracle: itertools over all triangles, min (Q2, indices) among Q1 <= 0.3
    tri = np.array(list(itertools.combinations(range(len(p)), 3)))
    q1, q2, ok = evaluate_triangles(p, np.zeros(3), tri, q1_max=0.3)
    best = min((q2[m], tuple(tri[m])) for m in np.flatnonzero(ok))
    assert fast.indices == best[1] and fast.q2 == best[0]
    assert int(np.sum(ok & (q2 == best[0]))) > 10          # really a tie among many


# ----------------------------------------------------------------------- exact vs brute force
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["gauss", "sphere", "box", "grid"]),
       n=st.one_of(st.integers(3, 40), st.integers(41, 120), st.integers(121, 300)),
       seed=st.integers(0, 10**6),
       q1_max=st.sampled_from([0.1, 0.3, 0.6, 2.0]),
       n_runner_up=st.integers(0, 5))
def test_fast_equals_brute_force(kind, n, seed, q1_max, n_runner_up):
    p, com, _ = _cloud(kind, n, seed)
    try:
        brute = brute_force_synthesis(p, com, q1_max=q1_max, n_runner_up=n_runner_up)
    except InputError:
        with pytest.raises(InputError):
            synthesize(p, com, q1_max=q1_max, n_runner_up=n_runner_up, count_psi="none")
        return
    fast = synthesize(p, com, q1_max=q1_max, n_runner_up=n_runner_up,
                      count_psi="exact" if n <= 120 else "none")
    _same(fast, brute)
    assert fast.exact
    assert fast.n_gamma == brute.n_gamma == math.comb(n, 3)
    if n <= 120:
        assert fast.n_psi == brute.n_psi


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["gauss", "sphere", "box"]), n=st.integers(3, 150), seed=st.integers(0, 10**6),
       z_table=st.one_of(st.none(), st.floats(-0.04, 0.01)),
       max_side=st.one_of(st.none(), st.floats(0.01, 0.1)),
       max_dev=st.one_of(st.none(), st.floats(0.2, 1.5)),
       reach_mod=st.one_of(st.none(), st.integers(2, 5)), batched=st.booleans())
def test_fast_equals_brute_force_with_constraints(kind, n, seed, z_table, max_side, max_dev, reach_mod, batched):
    p, com, nrm = _cloud(kind, n, seed)
    # a reach predicate that rejects triangles whose index sum is divisible by reach_mod (by position)
    lookup = {tuple(np.round(x, 15)): i for i, x in enumerate(p)}

    def reach(pts):
        return sum(lookup[tuple(np.round(x, 15))] for x in pts) % reach_mod != 0

    if batched:   # evaluated several triangles ahead (as on worker processes): the same result
        reach.batch = lambda many: [reach(x) for x in many]
    reach = None if reach_mod is None else reach
    cons = SynthesisConstraints(z_table=z_table, table_margin=0.002 if z_table is not None else 0.0,
                                max_side=max_side, max_normal_deviation=max_dev, reach=reach)
    fast = _fast_equals_brute(p, com, normals=nrm, q1_max=0.4, constraints=cons, n_runner_up=3)
    if fast is None:
        return
    if z_table is not None:
        assert np.all(fast.points[:, 2] > z_table + 0.002)
    if max_side is not None:
        assert max(np.linalg.norm(fast.points - np.roll(fast.points, 1, axis=0), axis=1)) <= max_side
    if reach is not None:
        assert reach(fast.points)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["gauss", "sphere", "box"]), n=st.integers(3, 35), seed=st.integers(0, 10**6),
       w=st.tuples(st.floats(0, 2), st.floats(0.1, 2), st.sampled_from([0.0, 0.5, 2.0])))
def test_weighted_criterion_equals_brute_force(kind, n, seed, w):
    p, com, nrm = _cloud(kind, n, seed)
    kw = dict(normals=nrm, q1_max=0.6, criterion="weighted", n_runner_up=2,
              weights=Weights(w_q1=w[0], w_q2=w[1], w_eps=w[2]))
    try:
        brute = brute_force_synthesis(p, com, **kw)
    except InputError:
        return
    fast = synthesize(p, com, count_psi="none", **kw)
    _same(fast, brute)
    assert fast.exact
    assert fast.quality is not None and fast.quality.epsilon == pytest.approx(
        fast.candidates[0].epsilon, abs=1e-12)


def _oracle_min_q2(p, com, q1_max, r):
    """Independent exactness check for large N: every pair (i, j), KD-tree ball query for k around
    3 C_O - p_i - p_j with radius 3 r; returns the best (q2, indices) among Q1 <= q1_max."""
    tree = cKDTree(p)
    best = (math.inf, None)
    n = len(p)
    for i in range(n - 2):
        j = np.arange(i + 1, n)
        targets = 3 * com - p[i] - p[j]
        dist, k = tree.query(targets, k=8, distance_upper_bound=3 * r * (1 + 1e-9) + 1e-15)
        jj, kk = np.nonzero(np.isfinite(dist))
        if not len(jj):
            continue
        tri = np.column_stack([np.full(len(jj), i), j[jj], k[jj, kk]])
        tri = tri[tri[:, 2] > tri[:, 1]]
        if not len(tri):
            continue
        _, q2, ok = evaluate_triangles(p, com, tri, q1_max=q1_max)
        for m in np.flatnonzero(ok):
            best = min(best, (q2[m], tuple(int(x) for x in tri[m])))
    return best


def test_exact_at_1500_points_against_independent_oracle():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(1500, 3))
    p = 0.04 * v / np.linalg.norm(v, axis=1, keepdims=True) * np.array([1.0, 1.0, 0.7])
    com = np.array([0.0005, -0.0003, 0.0002])
    res = synthesize(p, com, count_psi="none")
    q2, idx = _oracle_min_q2(p, com, 0.3, res.q2)
    assert (res.q2, res.indices) == (q2, idx)


def test_deterministic_and_n_psi_estimate():
    p, com, _ = _cloud("sphere", 260, 7)
    a, b = synthesize(p, com, count_psi="estimate"), synthesize(p, com, count_psi="estimate")
    _same(a, b)
    assert a.n_psi == b.n_psi and "estimate" in a.n_psi_method
    exact = synthesize(p, com, count_psi="exact").n_psi
    assert abs(a.n_psi - exact) <= 5 * a.n_psi_stderr + 1


def test_quality_of_the_chosen_grasp_on_a_sphere():
    p, com, nrm = _cloud("sphere", 200, 1)
    res = synthesize(p, com, normals=nrm, mu=0.5)
    assert res.quality is not None and res.quality.force_closure and res.quality.epsilon > 0
    assert all(c.epsilon is not None for c in res.runners_up)


# ----------------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("points, com, kwargs, field", [
    (np.zeros((2, 3)), np.zeros(3), {}, "points"),
    (np.zeros((5, 2)), np.zeros(3), {}, "points"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0], [0, 0, 1.0]]), np.zeros(3), {}, "points"),
    (np.eye(3), [0, np.nan, 0], {}, "com"),
    (np.eye(3), np.zeros(3), dict(q1_max=-0.1), "q1_max"),
    (np.eye(3), np.zeros(3), dict(q1_max=2.5), "q1_max"),
    (np.eye(3), np.zeros(3), dict(q1_max=float("nan")), "q1_max"),
    (np.eye(3), np.zeros(3), dict(normals=np.ones((2, 3))), "normals"),
    (np.eye(3), np.zeros(3), dict(criterion="best"), "criterion"),
    (np.eye(3), np.zeros(3), dict(criterion="weighted", weights=Weights(w_q2=0.0)), "weights.w_q2"),
    (np.eye(3), np.zeros(3), dict(criterion="weighted", weights=Weights(w_eps=1.0)), "weights.w_eps"),
    (np.eye(3), np.zeros(3), dict(constraints=SynthesisConstraints(max_normal_deviation=0.3)),
     "constraints.max_normal_deviation"),
    (np.eye(3), np.zeros(3), dict(constraints=SynthesisConstraints(max_side=-1.0)), "constraints.max_side"),
    (np.eye(3), np.zeros(3), dict(constraints=SynthesisConstraints(z_table=5.0)), "constraints.z_table"),
    (np.eye(3), np.zeros(3), dict(mu=-1.0), "mu"),
])
@pytest.mark.parametrize("fn", [synthesize, brute_force_synthesis])
def test_bad_inputs_name_the_field(fn, points, com, kwargs, field):
    with pytest.raises(InputError) as exc:
        fn(points, com, **kwargs)
    assert exc.value.field == field
    assert field in str(exc.value)


def test_no_feasible_triangle_is_a_clear_error():
    p = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0.0, 0]])  # collinear: Q1 = 2 everywhere
    for fn in (synthesize, brute_force_synthesis):
        with pytest.raises(InputError, match="no triangle passes Q1"):
            fn(p, np.zeros(3), q1_max=0.3)


# ------------------------------------------------------------------------------------------ CLI
def test_cli_synth_writes_json_in_mm_and_png(tmp_path, capsys):
    from orchestrator.cli import main

    rc = main(["synth", "--shape", "sphere", "--points-from", "surface", "--nodes", "300",
               "--runners-up", "2", "--out", str(tmp_path)])
    assert rc == 0
    import json

    doc = json.loads((tmp_path / "synth.json").read_text())
    pts = np.asarray(doc["points_mm"])
    assert pts.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 40.0, rtol=0.02)     # on the 80 mm sphere
    assert doc["q1"] <= 0.3 and doc["exact"] and len(doc["runners_up"]) == 2
    assert doc["n_gamma"] == math.comb(300, 3)
    assert (tmp_path / "synth.png").stat().st_size > 10_000
    assert "Q2 (mm)" in capsys.readouterr().out


def test_cli_synth_reports_bad_input_in_one_line(capsys):
    from orchestrator.cli import main

    assert main(["synth", "--q1-max", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "q1_max" in err[0]


def test_cli_synth_on_table_keeps_contacts_above_it(tmp_path):
    from orchestrator.cli import main
    import json

    rc = main(["synth", "--shape", "cube", "--points-from", "surface", "--nodes", "400", "--on-table",
               "--table-margin", "5", "--runners-up", "0", "--no-plot", "--out", str(tmp_path)])
    assert rc == 0
    doc = json.loads((tmp_path / "synth.json").read_text())
    z_min = min(p[2] for p in doc["object_points_mm"])
    assert all(p[2] > z_min + 5 for p in doc["points_mm"])
    assert doc["constraints"]["table_z_mm"] == pytest.approx(z_min)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["sphere", "box"]), n=st.integers(3, 60), seed=st.integers(0, 10**6),
       min_holding=st.sampled_from([0.1, 0.5, 1.0]))
def test_min_holding_equals_brute_force_and_holds(kind, n, seed, min_holding):
    """The lazy holding-capacity filter gives the brute-force answer, and the chosen triangle
    holds what was asked (checked again with the LP directly)."""
    from orchestrator.grasp.quality import holding_capacity

    p, com, nrm = _cloud(kind, n, seed)
    fast = _fast_equals_brute(p, com, normals=nrm, q1_max=0.4, constraints=SynthesisConstraints(min_holding=min_holding),
                              n_runner_up=2)
    if fast is None:
        return
    i = list(fast.indices)
    assert holding_capacity(np.ones(3), nrm[i], 0.5, points=p[i], com=com, at_most=True) >= min_holding


def test_min_holding_rejects_the_cylinder_triangle_that_cannot_lift():
    """On the paper's lying cylinder, Algorithm 1 alone picks contacts at different heights whose
    normal forces pitch the object (it can hold 0.026 N per N of normal force: only the table keeps
    it up); with min_holding the chosen triangle holds at least 0.25 N per N."""
    from orchestrator.grasp.liftable import liftable_grasp
    from orchestrator.grasp.quality import holding_capacity
    from orchestrator.geometry.meshing import paper_object

    mesh = paper_object("cylinder")
    com = mesh.center_of_mass()
    plain = liftable_grasp(mesh, min_holding=None)
    held = liftable_grasp(mesh)
    cap = [holding_capacity(np.ones(3), g.normals, 0.5, points=g.points, com=com, at_most=True) for g in (plain, held)]
    assert cap[0] < 0.1 <= 0.25 <= cap[1]


def test_min_holding_needs_normals_and_a_number():
    p, com, _nrm = _cloud("sphere", 20, 1)
    with pytest.raises(InputError, match="normals"):
        synthesize(p, com, constraints=SynthesisConstraints(min_holding=0.2))
    with pytest.raises(InputError) as e:
        synthesize(p, com, normals=_nrm, constraints=SynthesisConstraints(min_holding=-1.0))
    assert e.value.field == "constraints.min_holding"
