"""Topology and lumped masses of a tetrahedral body (model/network.py) against exact volumes."""

import numpy as np
import pytest

from orchestrator.geometry.meshing import mesh_primitive
from orchestrator.model.network import Network, lattice_box, tet_volumes


def test_lumped_volumes_add_up_to_the_box_and_the_surface_is_found():
    """On a 3x3x4 Kuhn lattice of a 40 x 40 x 60 mm box: node and edge volumes each sum to the box's
    volume, every tetrahedron is positive, and the boundary nodes are exactly the nodes on the faces."""
    nodes, tets = lattice_box((3, 3, 4), (0.04, 0.04, 0.06))
    net = Network.from_tets(nodes, tets)
    assert np.all(tet_volumes(nodes, tets) > 0)
    assert net.node_volume.sum() == pytest.approx(0.04 * 0.04 * 0.06, rel=1e-12)
    assert net.edge_volume.sum() == pytest.approx(0.04 * 0.04 * 0.06, rel=1e-12)
    on_face = (np.isclose(np.abs(nodes[:, 0]), 0.02) | np.isclose(np.abs(nodes[:, 1]), 0.02)
               | np.isclose(nodes[:, 2], 0.0) | np.isclose(nodes[:, 2], 0.06))
    assert set(net.boundary.tolist()) == set(np.flatnonzero(on_face).tolist())
    assert len(net.edges) == len(np.unique(net.edges, axis=0))


def test_a_gmsh_cube_lumps_its_volume_and_refuses_an_inverted_tetrahedron():
    mesh = mesh_primitive("cube", {"edge": 0.08}, target_nodes=162)
    nodes, tets = np.asarray(mesh.nodes), np.asarray(mesh.tets)
    net = Network.from_tets(nodes, tets)
    assert net.node_volume.sum() == pytest.approx(0.08**3, rel=1e-3)
    flipped = tets.copy()
    flipped[0] = flipped[0][[0, 2, 1, 3]]
    with pytest.raises(ValueError, match="1 tetrahedra have non-positive volume"):
        Network.from_tets(nodes, flipped)
