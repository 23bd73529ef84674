"""The body as a network of tetrahedra whose edge tensions are coupled by a hyperelastic law (numpy mirror).

A linear tetrahedron's right Cauchy-Green tensor is fixed by its 6 squared edge lengths s_k = l_k^2
(local edges (0,1), (0,2), (0,3), (1,2), (1,3), (2,3)): with d_a = x_a - x_0, the Gram matrix
G_ab = d_a . d_b has G_aa = s_0a and G_ab = (s_0a + s_0b - s_ab)/2, and C = Dm^-T G Dm^-1 (Dm the
rest edge matrix). So, per tet, with literal coefficients computed once from the rest shape:

- C (Voigt 11, 22, 33, 23, 13, 12) = L s, L a 6x6 matrix (``cauchy_green_map``);
- I1 = a . s (a = the trace rows of L, ``i1_coeff``), I2 = s^T M s with M = (a a^T - Q)/2,
  Q_kf = tr(A_k A_f) (stored as ``i2_coeff`` = 2M, so dI2/ds = 2 M s and I2 = s . (2M s) / 2);
- J = det F = 6 V(x) / (6 V0) signed, from the node positions (an inverted tet has J < 0).

The energy is sum_tets V0 W(I1, I2, J). Its gradient is a sum of central edge forces plus the volume
force of Teschner et al. (2004): edge k = (i, j) of a tet carries the tension
t_k = 2 V0 (W_1 a_k + W_2 (2 M s)_k) and pulls node i by t_k (x_j - x_i), node j by -t_k (x_j - x_i);
the volume term gives -V0 W_J dJ/dx_a = -(W_J / 6) (cofactor row a) (V0 cancels). Nothing is
calibrated: the law's E and nu are the network's small-strain constants (the linear tetrahedron
reproduces every affine deformation exactly, so the energy is the continuum energy of the
piecewise-linear field).

:func:`tet_kernel` is the per-tet arithmetic written as scalar operations on literal indices (what a
generator emits; it is also run on :class:`~orchestrator.model.material.OpCounter` values to count the
operations), :class:`TetNetwork` the vectorised body (energy, forces, analytic sparse tangent), and
:func:`compress` a static platen compression of a meshed specimen by load stepping + Newton.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from orchestrator.model import portable
from orchestrator.model.material import Law, OpCounter, _lin

__all__ = [
    "TET_EDGES",
    "CompressionResult",
    "TetNetwork",
    "compress",
    "kernel_flops",
    "tet_kernel",
]

#: Local edges of a tet (node pairs), in the order of the squared-length vector s.
TET_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_EI = np.array([i for i, _ in TET_EDGES])
_EJ = np.array([j for _, j in TET_EDGES])
#: Voigt order of the C entries produced by ``cauchy_green_map``.
VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def _gram_basis() -> np.ndarray:
    """(6, 3, 3) B_k with G = sum_k s_k B_k (G the Gram matrix of d_1, d_2, d_3)."""
    B = np.zeros((6, 3, 3))
    for a in range(3):
        B[a, a, a] = 1.0
    # G_ab = (s_0a + s_0b - s_ab)/2, s_ab the edge between nodes a+1 and b+1
    for (a, b), k in (((0, 1), 3), ((0, 2), 4), ((1, 2), 5)):
        for e, sign in ((a, 0.5), (b, 0.5), (k, -0.5)):
            B[e, a, b] += sign
            B[e, b, a] += sign
    return B


def _cauchy_green_basis(Dinv: np.ndarray) -> np.ndarray:
    """(M, 6, 3, 3) A_k = Dm^-T B_k Dm^-1 from Dinv (M, 3, 3): C = sum_k s_k A_k, summed in a fixed
    order over the non-zero entries of B_k (no einsum: its SIMD kernels differ between CPUs)."""
    B = _gram_basis()
    A = np.zeros((len(Dinv), 6, 3, 3))
    for k in range(6):
        for a, b in zip(*np.nonzero(B[k])):
            A[:, k] += B[k, a, b] * (Dinv[:, a, :, None] * Dinv[:, b, None, :])
    return A


_LEVI = np.zeros((3, 3, 3))
for _p, _q, _r in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI[_p, _q, _r], _LEVI[_p, _r, _q] = 1.0, -1.0

# d_a = x_{a+1} - x_0 as a (9, 12) map from the tet's node dofs
_T = np.zeros((9, 12))
for _a in range(3):
    for _c in range(3):
        _T[3 * _a + _c, 3 * (_a + 1) + _c] = 1.0
        _T[3 * _a + _c, _c] = -1.0


def _cross(u, v):
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def tet_kernel(law: Law, X, a, A2, M2, V2, w):
    """Node forces of one tetrahedron (or of many, vectorised), as scalar arithmetic.

    X: positions, X[node][component] for the 4 nodes; per-tet literals: a[k] (I1 = a . s),
    A2[k] = 2 V0 a_k, M2[k][f] = 2 M_kf (dI2/ds_k = sum_f M2[k][f] s_f), V2 = 2 V0, w = 1/(6 V0).
    Every entry may be a float, an array (one value per tet: shapes broadcast) or a traced scalar.
    Returns (forces[node][component], (I1, I2, J)); I2 is None when the law does not use it.
    """
    d = [[X[j][c] - X[i][c] for c in range(3)] for i, j in TET_EDGES]
    s = [d[k][0] * d[k][0] + d[k][1] * d[k][1] + d[k][2] * d[k][2] for k in range(6)]
    I1 = _lin([(a[k], s[k]) for k in range(6)])
    if law.uses_I2:
        g = [_lin([(M2[k][f], s[f]) for f in range(6)]) for k in range(6)]
        I2 = 0.5 * _lin([(s[k], g[k]) for k in range(6)])
    else:
        g, I2 = None, None
    c0, c1, c2 = _cross(d[1], d[2]), _cross(d[2], d[0]), _cross(d[0], d[1])
    J = _lin([(d[0][i], c0[i]) for i in range(3)]) * w
    W1, W2, WJ = law.derivatives(I1, I2, J)
    if g is not None:
        q = W2 * V2
        t = [_lin([(W1, A2[k]), (q, g[k])]) for k in range(6)]
    else:
        t = [W1 * A2[k] for k in range(6)]
    r = WJ * (1.0 / 6.0)
    plus = [[[] for _ in range(3)] for _ in range(4)]
    minus = [[[] for _ in range(3)] for _ in range(4)]
    for k, (i, j) in enumerate(TET_EDGES):
        for c in range(3):
            f = t[k] * d[k][c]
            plus[i][c].append(f)
            minus[j][c].append(f)
    for node, cof in ((1, c0), (2, c1), (3, c2)):
        for c in range(3):
            f = r * cof[c]
            minus[node][c].append(f)
            plus[0][c].append(f)
    forces = [[_lin([(1.0, p) for p in plus[n][c]], [(1.0, m) for m in minus[n][c]]) for c in range(3)]
              for n in range(4)]
    return forces, (I1, I2, J)


@dataclass(frozen=True, eq=False)
class TetNetwork:
    """Rest geometry of the body and its per-tet literal coefficients (SI units).

    nodes (N, 3) m; tets (M, 4) positively oriented; volume (M,) V0 m^3; rest_inverse (M, 3, 3)
    Dm^-1; cauchy_green_map (M, 6, 6) C_voigt = L s (1/m^2); i1_coeff (M, 6) a; i2_coeff (M, 6, 6)
    2M (1/m^4); surface_faces (F, 3) or None.
    """

    nodes: np.ndarray
    tets: np.ndarray
    volume: np.ndarray
    rest_inverse: np.ndarray
    cauchy_green_map: np.ndarray
    i1_coeff: np.ndarray
    i2_coeff: np.ndarray
    surface_faces: np.ndarray | None = None

    @classmethod
    def from_arrays(cls, nodes, tets, surface_faces=None) -> "TetNetwork":
        nodes = np.asarray(nodes, float)
        tets = np.asarray(tets, np.int64)
        X = nodes[tets]
        Dm = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=2)  # columns
        # the generator writes these as literals: machine-independent arithmetic (model/portable.py)
        V0 = portable.det3(Dm) / 6.0
        if np.any(V0 <= 0):
            raise ValueError(f"{int(np.sum(V0 <= 0))} tetrahedra have non-positive rest volume")
        Dinv = portable.inv3(Dm)
        A = _cauchy_green_basis(Dinv)  # (M, 6, 3, 3): C = sum s_k A_k
        L = np.stack([A[:, :, i, j] for i, j in VOIGT], axis=1)  # (M, 6 voigt, 6 edges)
        a = A[:, :, 0, 0] + A[:, :, 1, 1] + A[:, :, 2, 2]
        Q = np.zeros((len(tets), 6, 6))
        for i in range(3):
            for j in range(3):
                Q += A[:, :, None, i, j] * A[:, None, :, j, i]
        M2 = a[:, :, None] * a[:, None, :] - Q
        return cls(nodes, tets, V0, Dinv, L, a, M2, None if surface_faces is None else np.asarray(surface_faces))

    @classmethod
    def from_mesh(cls, mesh) -> "TetNetwork":
        """From an :class:`orchestrator.geometry.meshing.TetMesh` (or anything with nodes, tets, surface_faces)."""
        return cls.from_arrays(mesh.nodes, mesh.tets, getattr(mesh, "surface_faces", None))

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) unique node pairs of the tets (i < j)."""
        return np.unique(np.sort(self.tets[:, np.array(TET_EDGES)].reshape(-1, 2), axis=1), axis=0)

    # ---- kinematics ----------------------------------------------------------------------------
    def edge_vectors(self, x) -> np.ndarray:
        """(M, 6, 3) x_j - x_i for the local edges of every tet."""
        X = np.asarray(x, float)[self.tets]
        return X[:, _EJ] - X[:, _EI]

    def squared_edges(self, x) -> np.ndarray:
        """(M, 6) squared edge lengths s, m^2."""
        D = self.edge_vectors(x)
        return np.einsum("tkc,tkc->tk", D, D)

    def deformation_gradient(self, x) -> np.ndarray:
        """(M, 3, 3) F = Ds Dm^-1 from the node positions."""
        X = np.asarray(x, float)[self.tets]
        Ds = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=2)
        return Ds @ self.rest_inverse

    def cauchy_green(self, x) -> np.ndarray:
        """(M, 3, 3) C from the squared edge lengths alone (C_voigt = L s)."""
        cv = np.einsum("tvk,tk->tv", self.cauchy_green_map, self.squared_edges(x))
        C = np.empty((len(cv), 3, 3))
        for v, (i, j) in enumerate(VOIGT):
            C[:, i, j] = C[:, j, i] = cv[:, v]
        return C

    def invariants(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(I1, I2, J), each (M,): I1, I2 from the squared edge lengths, J signed from the positions."""
        D = self.edge_vectors(x)
        s = np.einsum("tkc,tkc->tk", D, D)
        I1 = np.einsum("tk,tk->t", self.i1_coeff, s)
        I2 = 0.5 * np.einsum("tk,tkf,tf->t", s, self.i2_coeff, s)
        J = np.einsum("tc,tc->t", D[:, 0], np.cross(D[:, 1], D[:, 2])) / (6.0 * self.volume)
        return I1, I2, J

    # ---- energy, forces, tangent -------------------------------------------------------------------
    def energy(self, x, law: Law) -> float:
        """Stored energy sum V0 W, J; +inf when a tet is inverted or degenerate (J <= 0)."""
        I1, I2, J = self.invariants(x)
        if np.any(J <= 0):
            return float("inf")
        with np.errstate(all="ignore"):
            W = law.energy(I1, I2, J)
        e = float(np.dot(self.volume, W))
        return e if np.isfinite(e) else float("inf")

    def _literals(self):
        V2 = 2.0 * self.volume
        a = [self.i1_coeff[:, k] for k in range(6)]
        A2 = [V2 * self.i1_coeff[:, k] for k in range(6)]
        M2 = [[self.i2_coeff[:, k, f] for f in range(6)] for k in range(6)]
        return a, A2, M2, V2, 1.0 / (6.0 * self.volume)

    def forces(self, x, law: Law) -> np.ndarray:
        """(N, 3) node forces -dE/dx, N (vectorised :func:`tet_kernel`)."""
        x = np.asarray(x, float)
        X = [[x[self.tets[:, n], c] for c in range(3)] for n in range(4)]
        a, A2, M2, V2, w = self._literals()
        with np.errstate(invalid="ignore", divide="ignore"):
            F, _ = tet_kernel(law, X, a, A2, M2, V2, w)
        out = np.zeros((self.n_nodes, 3))
        for n in range(4):
            for c in range(3):
                out[:, c] += np.bincount(self.tets[:, n], weights=np.broadcast_to(F[n][c], (len(self.tets),)),
                                         minlength=self.n_nodes)
        return out

    def tangent(self, x, law: Law) -> sp.csr_matrix:
        """(3N, 3N) analytic tangent stiffness d^2 E / dx^2 (N/m), sparse with the mesh's pattern.

        H = V0 [B W'' B^T + W_2 S^T (2M) S + sum_k tau_k d^2 s_k + W_J d^2 J] per tet, with S = ds/dx,
        B = [dI1/dx, dI2/dx, dJ/dx], W'' the Hessian of W in (I1, I2, J), tau_k = W_1 a_k + W_2 (2Ms)_k.
        """
        x = np.asarray(x, float)
        nT = len(self.tets)
        D = self.edge_vectors(x)
        s = np.einsum("tkc,tkc->tk", D, D)
        a, M2, V0 = self.i1_coeff, self.i2_coeff, self.volume
        g = np.einsum("tkf,tf->tk", M2, s)
        I1 = np.einsum("tk,tk->t", a, s)
        I2 = 0.5 * np.einsum("tk,tk->t", s, g)
        d0, d1, d2 = D[:, 0], D[:, 1], D[:, 2]
        c0, c1, c2 = np.cross(d1, d2), np.cross(d2, d0), np.cross(d0, d1)
        w = 1.0 / (6.0 * V0)
        J = np.einsum("tc,tc->t", d0, c0) * w
        W1, W2, WJ = (np.broadcast_to(np.asarray(v, float), (nT,)) for v in law.derivatives(I1, I2, J))
        Hw = law.hessian(I1, I2, J)
        S = np.zeros((nT, 6, 4, 3))
        for k, (i, j) in enumerate(TET_EDGES):
            S[:, k, i] = -2.0 * D[:, k]
            S[:, k, j] = 2.0 * D[:, k]
        S = S.reshape(nT, 6, 12)
        gJ = np.stack([-(c0 + c1 + c2), c0, c1, c2], axis=1).reshape(nT, 12) * w[:, None]
        B = np.stack([np.einsum("tk,tkm->tm", a, S), np.einsum("tk,tkm->tm", g, S), gJ], axis=2)
        H = np.einsum("tmi,tij,tnj->tmn", B, Hw, B, optimize=True)
        if law.uses_I2:
            H += W2[:, None, None] * np.einsum("tkm,tkf,tfn->tmn", S, M2, S, optimize=True)
        tau = W1[:, None] * a + W2[:, None] * g
        lap = np.zeros((nT, 4, 4))
        for k, (i, j) in enumerate(TET_EDGES):
            lap[:, i, i] += 2.0 * tau[:, k]
            lap[:, j, j] += 2.0 * tau[:, k]
            lap[:, i, j] -= 2.0 * tau[:, k]
            lap[:, j, i] -= 2.0 * tau[:, k]
        H += np.einsum("tab,cd->tacbd", lap, np.eye(3)).reshape(nT, 12, 12)
        # Hessian of det(d0, d1, d2) = eps_pqr d0_p d1_q d2_r in the d's, then to the node dofs
        Hd = np.zeros((nT, 3, 3, 3, 3))
        H01 = np.einsum("pqr,tr->tpq", _LEVI, d2)
        H02 = np.einsum("pqr,tq->tpr", _LEVI, d1)
        H12 = np.einsum("pqr,tp->tqr", _LEVI, d0)
        Hd[:, 0, :, 1, :], Hd[:, 1, :, 0, :] = H01, np.swapaxes(H01, 1, 2)
        Hd[:, 0, :, 2, :], Hd[:, 2, :, 0, :] = H02, np.swapaxes(H02, 1, 2)
        Hd[:, 1, :, 2, :], Hd[:, 2, :, 1, :] = H12, np.swapaxes(H12, 1, 2)
        H += (WJ * w)[:, None, None] * np.einsum("im,tij,jn->tmn", _T, Hd.reshape(nT, 9, 9), _T, optimize=True)
        H *= V0[:, None, None]
        indptr, indices, position = self._pattern()
        data = np.bincount(position, weights=H.ravel(), minlength=len(indices))
        n = 3 * self.n_nodes
        return sp.csr_matrix((data, indices, indptr), shape=(n, n))

    def _pattern(self):
        """CSR pattern of the tangent and, for every per-tet entry (M*144), its place in the data."""
        cache = self.__dict__.setdefault("_cache", {})
        if "pattern" not in cache:
            nT, n = len(self.tets), 3 * self.n_nodes
            dof = (3 * self.tets[:, :, None] + np.arange(3)).reshape(nT, 12)
            rows = np.repeat(dof, 12, axis=1).ravel()
            cols = np.tile(dof, (1, 12)).ravel()
            pattern = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
            pattern.sort_indices()
            row_of = np.repeat(np.arange(n), np.diff(pattern.indptr))
            keys = row_of.astype(np.int64) * n + pattern.indices
            position = np.searchsorted(keys, rows.astype(np.int64) * n + cols)
            cache["pattern"] = (pattern.indptr, pattern.indices, position)
        return cache["pattern"]


def kernel_flops(law: Law, *, seed: int = 0) -> tuple[Counter, float]:
    """Operations per tetrahedron of the generated force code for ``law`` (tally by kind) and the
    largest difference between the traced forces and the vectorised ones (a consistency check).

    Runs :func:`tet_kernel` on a generic tetrahedron with :class:`OpCounter` positions and float
    literals; operations on literals only are not counted. Global assembly (summing each node's
    contributions over its tets, 12 additions per tet) is not included.
    """
    rng = np.random.default_rng(seed)
    rest = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) * 0.01 + rng.normal(0, 1e-3, (4, 3))
    net = TetNetwork.from_arrays(rest, np.array([[0, 1, 2, 3]]))
    x = rest + rng.normal(0, 5e-4, (4, 3))
    tally = Counter()
    X = [[OpCounter(x[n, c], tally) for c in range(3)] for n in range(4)]
    lit = net._literals()
    a, A2, M2, V2, w = ([float(v[0]) for v in lit[0]], [float(v[0]) for v in lit[1]],
                        [[float(v[0]) for v in row] for row in lit[2]], float(lit[3][0]), float(lit[4][0]))
    F, _ = tet_kernel(law, X, a, A2, M2, V2, w)
    traced = np.array([[F[n][c].value if isinstance(F[n][c], OpCounter) else float(F[n][c]) for c in range(3)]
                       for n in range(4)])
    diff = float(np.max(np.abs(traced - net.forces(x, law))))
    return tally, diff


# --------------------------------------------------------------------------------------------------
# Static compression between rigid platens
# --------------------------------------------------------------------------------------------------


@dataclass
class CompressionResult:
    """Converged load steps of a platen compression (z axis). SI units.

    stretch (S,) platen gap / rest height; stress (S,) nominal stress = platen force / rest area,
    Pa, negative in compression (the sign of the law's uniaxial P), with ``area`` = volume / height
    the mean rest cross-section (``platen_area`` is the top face's); lateral_stretch (S,);
    min_J (S,) smallest tet volume ratio; iterations (S,) Newton iterations per step; positions
    (N, 3) at the last step; free_dofs the unconstrained dofs (the tangent restricted to them is
    positive definite at a stable state, rigid motions being pinned). The lateral stretch is the
    rms ratio of the x, y distances to the centroid, deformed over rest (rotation invariant; for a
    homogeneous state it is the lateral principal stretch).
    """

    stretch: np.ndarray
    stress: np.ndarray
    lateral_stretch: np.ndarray
    min_J: np.ndarray
    iterations: np.ndarray
    positions: np.ndarray
    area: float
    platen_area: float
    height: float
    bonded: bool
    free_dofs: np.ndarray  # (F,) indices of the unconstrained dofs (3 * node + component)

    @property
    def strain(self) -> np.ndarray:
        """Nominal axial strain lambda - 1 (negative in compression)."""
        return self.stretch - 1.0


def _platen_area(net: TetNetwork, top: np.ndarray, fallback: float) -> float:
    if net.surface_faces is None:
        return fallback
    on_top = np.zeros(net.n_nodes, bool)
    on_top[top] = True
    faces = net.surface_faces[np.all(on_top[net.surface_faces], axis=1)]
    p = net.nodes[faces]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def _solve(K: sp.csc_matrix, r: np.ndarray) -> np.ndarray:
    """K du = r for the symmetric tangent: SuperLU in symmetric mode (minimum degree on K + K^T, no
    off-diagonal pivoting), about 5x faster than the default; the general solver if it fails."""
    try:
        return spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True}).solve(r)
    except RuntimeError:
        return spla.spsolve(K, r)


def compress(net: TetNetwork, law: Law, *, strain: float = 0.6, steps: int = 30, bonded: bool = False,
             tol: float = 1e-9, max_iter: int = 30) -> CompressionResult:
    """Compress the specimen between rigid platens normal to z, to nominal strain ``strain`` (> 0).

    The bottom platen (nodes at z_min) holds z, the top one (nodes at z_max) is lowered by
    strain * H in ``steps`` equal load steps (halved when a step fails, grown back after easy ones).
    Frictionless: x, y free on the platens (one bottom node pinned in x, y and a second one in one
    direction remove the rigid motion); bonded: x, y fixed on both platens. Each step: a secant
    predictor (or an affine z scaling when that inverts a tet), then Newton on the free dofs with the
    analytic tangent and a backtracking line search on the energy (inverted tets have infinite
    energy, so no step accepts one). Converged when the largest free force is below
    tol * mu0 * (rest area V/H).
    """
    x0 = net.nodes
    z = x0[:, 2]
    zmin, zmax = float(z.min()), float(z.max())
    H = zmax - zmin
    eps = 1e-7 * H
    bottom, top = np.flatnonzero(z < zmin + eps), np.flatnonzero(z > zmax - eps)
    # rest area: the mean cross-section V/H (a faceted cylinder's end polygons are ~1 % smaller
    # than its mid sections); the platen contact area is reported too
    area = float(net.volume.sum() / H)
    platen_area = _platen_area(net, top, area)
    ndof = 3 * net.n_nodes
    fixed = np.zeros(ndof, bool)
    fixed[3 * bottom + 2] = fixed[3 * top + 2] = True
    if bonded:
        for c in (0, 1):
            fixed[3 * bottom + c] = fixed[3 * top + c] = True
    else:
        centre = x0[bottom, :2].mean(axis=0)
        pin = bottom[np.argmin(np.linalg.norm(x0[bottom, :2] - centre, axis=1))]
        fixed[3 * pin] = fixed[3 * pin + 1] = True
        # a second bottom node, far along x and near the pin's y, held in y: stops the rotation about z
        # (the homogeneous expansion then turns the body by a tiny rigid rotation only)
        dxy = x0[bottom, :2] - x0[pin, :2]
        far = int(np.argmax(np.abs(dxy[:, 0]) - 2.0 * np.abs(dxy[:, 1])))
        fixed[3 * bottom[far] + 1] = True
    free = np.flatnonzero(~fixed)
    ftol = tol * law.mu * area

    def set_platens(x, lam):
        x[bottom, 2] = zmin
        x[top, 2] = zmin + lam * H
        if bonded:
            x[bottom, :2] = x0[bottom, :2]
            x[top, :2] = x0[top, :2]
        return x

    def newton(x):
        f = net.forces(x, law).ravel()
        E0 = net.energy(x, law)
        for it in range(max_iter):
            r = f[free]
            rnorm = float(np.max(np.abs(r)))
            if rnorm <= ftol:
                return x, it
            K = net.tangent(x, law)[free][:, free].tocsc()
            du = _solve(K, r)
            slope = float(r @ du)
            shift = 1e-6 * float(np.mean(K.diagonal()))
            while not (np.all(np.isfinite(du)) and slope > 0) and shift < 1e3 * float(np.mean(K.diagonal())):
                du = spla.spsolve((K + shift * sp.identity(K.shape[0], format="csc")).tocsc(), r)
                slope = float(r @ du)
                shift *= 10.0
            step, accepted = 1.0, False
            while step > 1e-8:
                xn = x.copy().ravel()
                xn[free] += step * du
                xn = xn.reshape(-1, 3)
                En = net.energy(xn, law)
                if np.isfinite(En):
                    if En <= E0 - 1e-4 * step * slope:
                        accepted = True
                    else:
                        fn = net.forces(xn, law).ravel()
                        accepted = float(np.max(np.abs(fn[free]))) < rnorm and En <= E0 + 1e-12 * abs(E0)
                    if accepted:
                        break
                step *= 0.5
            if not accepted:
                return None, it
            x, E0 = xn, En
            f = net.forces(x, law).ravel()
        return (x, max_iter) if float(np.max(np.abs(f[free]))) <= ftol else (None, max_iter)

    records = {k: [] for k in ("stretch", "stress", "lateral", "minJ", "its")}
    rel0 = x0[:, :2] - x0[:, :2].mean(axis=0)
    x, x_prev, lam, lam_prev = x0.copy(), None, 1.0, None
    lam_end, dlam_max = 1.0 - strain, strain / steps
    dlam = dlam_max
    while lam > lam_end + 1e-12:
        lam_new = max(lam - dlam, lam_end)
        guess = None
        if x_prev is not None:
            guess = set_platens(x + (x - x_prev) * ((lam - lam_new) / (lam_prev - lam)), lam_new)
            if not np.isfinite(net.energy(guess, law)):
                guess = None
        if guess is None:
            guess = x.copy()
            guess[:, 2] = zmin + (x[:, 2] - zmin) * (lam_new / lam)
            guess = set_platens(guess, lam_new)
        xn, its = newton(guess)
        if xn is None:
            dlam *= 0.5
            if dlam < 1e-4 * strain:
                raise RuntimeError(f"compression did not converge at stretch {lam:.4f} ({law.name})")
            continue
        x_prev, lam_prev, x, lam = x, lam, xn, lam_new
        f = net.forces(x, law)
        records["stretch"].append(lam)
        records["stress"].append(float(-f[top, 2].sum()) / area)
        rel = x[:, :2] - x[:, :2].mean(axis=0)
        records["lateral"].append(float(np.sqrt(np.sum(rel * rel) / np.sum(rel0 * rel0))))
        records["minJ"].append(float(net.invariants(x)[2].min()))
        records["its"].append(its)
        if its <= 4:
            dlam = min(1.5 * dlam, dlam_max)
    return CompressionResult(np.array(records["stretch"]), np.array(records["stress"]),
                             np.array(records["lateral"]), np.array(records["minJ"]),
                             np.array(records["its"]), x, area, platen_area, H, bonded, free)
