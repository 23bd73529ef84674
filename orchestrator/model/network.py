"""Topology and rest state of a tetrahedral body: edges, node masses and the surface, in numpy.

What the generated Modelica bodies (:mod:`orchestrator.model.modelgen`) and the closing need of a mesh
besides its law: each node carries a quarter of the volume of its tetrahedra (lumped mass
``rho * node_volume``), the edges are the pairs a contact facet or a damper can use, and the boundary
is the set of nodes on faces of one tetrahedron only. The body law itself (a hyperelastic energy per
tetrahedron) is :mod:`orchestrator.model.material` and its numpy mirror :mod:`orchestrator.model.tet_network`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import portable

TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def tet_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes (m^3) of the tetrahedra, positive for positive orientation."""
    a, b, c, d = (nodes[tets[:, i]] for i in range(4))
    return portable.dot3(portable.cross3(b - a, c - a), d - a) / 6.0


@dataclass(frozen=True)
class Network:
    """Topology and rest state of a tetrahedral body (SI units)."""

    nodes: np.ndarray       # (N, 3) rest positions, m
    edges: np.ndarray       # (E, 2) node pairs, sorted, unique
    edge_volume: np.ndarray  # (E,) volume attributed to each edge, m^3
    node_volume: np.ndarray  # (N,) volume lumped on each node, m^3
    boundary: np.ndarray | None = None  # (B,) nodes on the surface (faces of one tetrahedron only)

    @classmethod
    def from_tets(cls, nodes: np.ndarray, tets: np.ndarray) -> "Network":
        vol = tet_volumes(nodes, tets)
        if np.any(vol <= 0):
            raise ValueError(f"{int(np.sum(vol <= 0))} tetrahedra have non-positive volume")
        pairs = np.sort(tets[:, TET_EDGES].reshape(-1, 2), axis=1)
        edges, inverse = np.unique(pairs, axis=0, return_inverse=True)
        edge_volume = np.bincount(inverse.ravel(), weights=np.repeat(vol / 6.0, 6), minlength=len(edges))
        node_volume = np.bincount(tets.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=len(nodes))
        faces = np.sort(tets[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
        unique, count = np.unique(faces, axis=0, return_counts=True)
        boundary = np.unique(unique[count == 1])
        return cls(np.asarray(nodes, float), edges, edge_volume, node_volume, boundary)

    @property
    def rest_lengths(self) -> np.ndarray:
        d = self.nodes[self.edges[:, 1]] - self.nodes[self.edges[:, 0]]
        return portable.norm3(d)


def lattice_box(n: tuple[int, int, int], size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Structured tetrahedral mesh of a box: (n_x, n_y, n_z) cells, each split into 6 tetrahedra
    around its main diagonal (Kuhn's subdivision, conforming across cells). Centre of the bottom
    face at the origin; z from 0 to size[2]."""
    nx, ny, nz = n
    gx = np.linspace(-size[0] / 2, size[0] / 2, nx + 1)
    gy = np.linspace(-size[1] / 2, size[1] / 2, ny + 1)
    gz = np.linspace(0.0, size[2], nz + 1)
    X, Y, Z = np.meshgrid(gx, gy, gz, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    index = np.arange(len(nodes)).reshape(nx + 1, ny + 1, nz + 1)
    # Kuhn: the 6 paths from corner 000 to 111 through the unit cube's vertices
    paths = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    tets = []
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                for p in paths:
                    c = np.array([i, j, k])
                    verts = [index[tuple(c)]]
                    for axis in p:
                        c = c.copy(); c[axis] += 1
                        verts.append(index[tuple(c)])
                    tets.append(verts)
    tets = np.array(tets)
    vol = tet_volumes(nodes, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    return nodes, tets
