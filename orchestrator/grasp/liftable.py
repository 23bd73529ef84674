"""Grasps that can lift the object off a table: the paper's Algorithm 1 on pre-selected points.

A finger pressing on a face that looks up or down pushes the object into or off the table instead
of holding it by friction, so only surface points with near-horizontal normals are candidates
(:func:`liftable_points`, a pre-selection of the paper's point set Omega); contacts must clear the
table, normals must lie near the grasp plane, and the triangle must be able to hold some weight per
newton of normal force (``min_holding``, :func:`orchestrator.grasp.quality.holding_capacity`), and
a fingertip must fit the point: the sphere of the fingertip's radius tangent there must not cut the
surface elsewhere (:func:`fingertip_fits`: a concave corner narrower than the fingertip is touched on
its sides first, the contact point never). These are the defaults of a scenario's ``synthesis.constraints`` and the grasps of the paper
objects' committed body FMUs (:func:`paper_grasp`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.meshing import paper_object
from .defaults import ABOVE_TABLE_MM, MAX_NORMAL_DEVIATION_DEG, MAX_NORMAL_TILT_DEG, MIN_HOLDING
from .synthesis import SynthesisConstraints, synthesize

ABOVE_TABLE = ABOVE_TABLE_MM * 1e-3                        # m
MAX_NORMAL_TILT = math.radians(MAX_NORMAL_TILT_DEG)        # rad
MAX_NORMAL_DEVIATION = math.radians(MAX_NORMAL_DEVIATION_DEG)
#: a fingertip fits a surface point when the sphere tangent there cuts the surface elsewhere by at most
#: this fraction of its radius (0.1 mm for the 10 mm fingertip: the scale of the closing's indentations)
FINGERTIP_OVERLAP = 0.01
TIP_RADIUS = 0.01                                          # m, the BH8's fingertip hemisphere


@dataclass(frozen=True)
class GraspContacts:
    """Three initial contact points and outward unit normals (object frame, m)."""

    points: np.ndarray   # (3, 3)
    normals: np.ndarray  # (3, 3)


def liftable_points(points: np.ndarray, normals: np.ndarray, max_tilt: float = MAX_NORMAL_TILT) -> np.ndarray:
    """Indices of the surface points (K, 3) whose outward normal is within ``max_tilt`` of horizontal."""
    return np.flatnonzero(np.abs(normals[:, 2]) <= math.sin(max_tilt))


def fingertip_fits(mesh, points: np.ndarray, normals: np.ndarray, radius: float,
                   overlap: float = FINGERTIP_OVERLAP) -> np.ndarray:
    """(K,) bool: whether a fingertip sphere of ``radius`` (m) touching the surface of ``mesh`` at
    ``points`` (K, 3) from outside, along their outward ``normals``, clears the rest of the surface:
    the sphere centred at p + radius n is at least (1 - ``overlap``) radius from every surface
    triangle (:meth:`TetMesh.surface_distance`). Always true on a convex body; false in a concave
    corner or groove narrower than the fingertip, whose sides it touches first."""
    centres = np.asarray(points, float) + radius * np.asarray(normals, float)
    return mesh.surface_distance(centres) >= (1.0 - overlap) * radius


def liftable_grasp(mesh, *, q1_max: float = 0.3, mu: float = 0.5, min_holding: float = MIN_HOLDING,
                   tip_radius: float = TIP_RADIUS) -> GraspContacts:
    """Algorithm 1 (paper criterion) on the liftable surface points of ``mesh`` that a fingertip of
    ``tip_radius`` fits (:func:`fingertip_fits`), contacts at least 12 mm above the table, normals
    within 30 deg of the grasp plane, and a triangle that can hold ``min_holding`` times its largest
    normal force as weight (friction ``mu``, torques balanced)."""
    points, normals = mesh.surface_points(), mesh.surface_normals()
    idx = liftable_points(points, normals)
    idx = idx[fingertip_fits(mesh, points[idx], normals[idx], tip_radius)]
    constraints = SynthesisConstraints(z_table=float(points[:, 2].min()), table_margin=ABOVE_TABLE,
                                       max_normal_deviation=MAX_NORMAL_DEVIATION, min_holding=min_holding)
    syn = synthesize(points[idx], mesh.center_of_mass(), normals=normals[idx], q1_max=q1_max,
                     constraints=constraints, mu=mu)
    chosen = idx[list(syn.indices)]
    return GraspContacts(points[chosen], normals[chosen])


def paper_grasp(name: str, *, q1_max: float = 0.3) -> tuple[object, GraspContacts]:
    """The paper's object ``name`` at the paper's resolution and its Algorithm-1 contacts
    (paper criterion, with the table and normal constraints above)."""
    mesh = paper_object(name)
    return mesh, liftable_grasp(mesh, q1_max=q1_max)
