"""The resting pose of a body on the table (orchestrator/geometry/resting.py) and its use by the pipeline.

Against geometry that can be worked out by hand: a cube turned about one axis stands on an edge and
falls onto the nearer face (the rotation angle back to it); a cube on a vertex falls onto a face (its
centre of mass ends at half the edge); a body whose centre of mass lies within the patch radius of
its support stays; a rounded user mesh on one lowest node (the peanut) tips onto its second lobe,
the paper's objects are left as they are (their committed body FMUs still match).
"""

from __future__ import annotations

import math
from itertools import product
from pathlib import Path

import numpy as np
import pytest

from orchestrator.geometry.resting import contact_patch, resting_pose

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def cube_points(edge=0.04, n=3):
    """Points of a cube's surface grid (n per edge), centred at the origin."""
    t = np.linspace(-edge / 2, edge / 2, n)
    pts = np.array([p for p in product(t, t, t) if np.isclose(np.abs(p).max(), edge / 2)])
    return pts


def settled(points, rest):
    p = points @ rest.rotation.T
    return p - np.array([0, 0, p[:, 2].min()])


@pytest.mark.parametrize("tilt_deg", [10.0, 30.0, 44.0, 60.0, 80.0])
def test_cube_on_an_edge_falls_onto_the_nearer_face(tilt_deg):
    pts = cube_points()
    R0 = rot([1, 0, 0], math.radians(tilt_deg))
    rest = resting_pose(pts @ R0.T, np.zeros(3))
    back = tilt_deg if tilt_deg < 45 else 90 - tilt_deg
    assert rest.pivots == 1
    assert math.degrees(rest.angle) == pytest.approx(back, abs=1e-9)
    p = settled(pts @ R0.T, rest)
    assert len(rest.support) == 9 and np.allclose(p[list(rest.support), 2], 0, atol=1e-12)
    assert -p[:, 2].min() + np.mean(p[:, 2]) == pytest.approx(0.02, abs=1e-12)   # COM at half the edge


def test_cube_on_a_vertex_falls_onto_a_face():
    pts = cube_points()
    R0 = rot([1, 1, 0], math.atan(math.sqrt(2))) @ rot([0, 0, 1], math.radians(7))  # a body diagonal vertical, skewed
    rest = resting_pose(pts @ R0.T, np.zeros(3))
    assert rest.pivots >= 2          # vertex -> edge -> face
    p = settled(pts @ R0.T, rest)
    on = np.flatnonzero(p[:, 2] < 1e-12)
    assert len(on) == 9              # a whole face
    com_height = -(pts @ R0.T @ rest.rotation.T)[:, 2].min()
    assert com_height == pytest.approx(0.02, abs=1e-12)
    xy = p[on, :2]                   # the centre of mass over the face
    assert np.all(xy.min(0) < 0) and np.all(xy.max(0) > 0)


def test_within_the_patch_it_stays_and_beyond_it_tips():
    pts = cube_points()
    com = np.array([0.0, 0.0, 0.0])
    R0 = rot([1, 0, 0], math.radians(45.0) + 1e-3)   # on an edge, the COM 0.028 mm past it
    p = pts @ R0.T
    low = p[:, 2].min()
    edge_y = p[np.isclose(p[:, 2], low), 1].mean()
    offset = abs(edge_y - com[1])
    assert offset == pytest.approx(0.02 * math.sqrt(2) * math.sin(1e-3), rel=1e-3)
    stays = resting_pose(p, com, patch_radius=1.01 * offset)
    assert not stays.moved and stays.offset == pytest.approx(offset, rel=1e-9)
    tips = resting_pose(p, com, patch_radius=0.99 * offset)
    assert tips.moved and math.degrees(tips.angle) == pytest.approx(45.0 - math.degrees(1e-3), abs=1e-9)


def test_points_within_the_sink_share_the_support():
    pts = cube_points()
    p = pts @ rot([1, 0, 0], 1e-4).T       # face down, lifted at one side by 4 um over 40 mm
    assert resting_pose(p, np.zeros(3), sink=5e-6).pivots == 0
    assert resting_pose(p, np.zeros(3)).pivots == 1


def test_contact_patch_is_hertz():
    """a and the indentation a^2/R give back the weight by Hertz's F = 4/3 E* sqrt(R) delta^1.5."""
    W, R, E, nu = 0.0757, 0.06, 4.928e6, 0.39
    a, sink = contact_patch(W, R, E, nu)
    assert sink == pytest.approx(a * a / R)
    assert 4 / 3 * E / (1 - nu**2) * math.sqrt(R) * sink**1.5 == pytest.approx(W, rel=1e-12)


def test_pipeline_settles_the_peanut_and_leaves_the_paper_objects():
    """The peanut lies on one lobe's lowest node with its centre of mass 22.8 mm away: it tips onto the
    other lobe (two nodes on the table, the COM over the line between them, within its patch). The
    paper's sphere, cube and cylinder rest as meshed (sphere on one node 0.015 mm from below the COM,
    cylinder on a line 0.09 mm from it): their meshes, hence their committed FMUs, are unchanged."""
    from orchestrator.geometry.meshing import paper_object
    from orchestrator.run import pipeline as P
    from orchestrator.run.scenario import load_scenario

    obj = P.prepare_object(load_scenario(SCENARIOS / "peanut.yaml"))
    rest = obj.resting
    assert rest.moved and rest.offset == pytest.approx(22.8e-3, abs=0.1e-3)
    nodes = np.asarray(obj.mesh.nodes)
    z = nodes[:, 2] - nodes[:, 2].min()
    on = np.flatnonzero(z < 1e-9)
    assert sorted(on) == sorted(rest.support) and len(on) == 2
    a, b = nodes[on, :2]
    d = b - a
    dist = abs(d[0] * (0 - a[1]) - d[1] * (0 - a[0])) / np.linalg.norm(d)   # COM (origin) from the support line
    assert dist < 0.5e-3
    for name in ("sphere", "cube", "cylinder"):
        obj = P.prepare_object(load_scenario(SCENARIOS / f"{name}.yaml"))
        assert not obj.resting.moved
        assert obj.mesh.content_hash() == paper_object(name).content_hash()
