"""Initial grasp synthesis: Algorithm 1 of Zaidi et al. (Appl. Sci. 2020, 10, 8736), exact and fast.

Every triangle ``(i, j, k)`` of the surface point set Omega (the set Gamma, ``C(N, 3)`` triangles) gets

* ``Q1 = 3/(2 pi) (|alpha - pi/3| + |beta - pi/3| + |gamma - pi/3|)`` (0 equilateral, 2 degenerate);
* ``Q2 = |C_O - C_T|`` (m), ``C_T`` the triangle centroid and ``C_O`` the object's centre of mass.

The paper keeps the triangles with ``Q1 <= Q1_max`` (0.3; the set Psi) and picks the smallest ``Q2``.
Ties are broken by the lexicographically smallest sorted index triple, so the answer is a function of
the input arrays only. Optional constraints (table plane, maximum side, normal deviation from the
triangle plane, a reach predicate) filter the candidates; a weighted criterion mixes Q1, Q2 and the
Ferrari-Canny epsilon of :mod:`orchestrator.grasp.quality`.

The search is exact (same optimum as :func:`brute_force_synthesis`) without enumerating Gamma:
``|C_T - C_O| <= r`` iff ``|d_i + d_j + d_k| <= 3 r`` with ``d = p - C_O``. Points are sorted along a
Morton (Z-order) curve, which gives a hierarchy of cells (octree levels); pairs of cells ``(A, B)`` are
refined level by level and a pair is discarded when no point lies within ``3 r + rho_A + rho_B`` of
``-(c_A + c_B)`` (``c`` the cell centroid, ``rho`` its radius; KD-tree query). Surviving leaf pairs give
point pairs, whose third vertices are found by KD-tree ball queries of radius ``3 r``. The radius ``r``
starts from a sampled upper bound and grows until the ``1 + n_runner_up`` best candidates are
certified (their Q2, or score, is below the bound that the enumeration covers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from .quality import (GraspQuality, epsilon_bound_for_surface, epsilon_quality, epsilon_upper_bound,
                            grasp_quality, holding_capacity, primitive_wrenches)

__all__ = [
    "SynthesisConstraints", "Weights", "Candidate", "GraspSynthesis", "SearchStats",
    "triangle_q1", "triangle_q2", "evaluate_triangles", "synthesize", "brute_force_synthesis",
]

_SIDE_EPS = 1e-12      # m: a side shorter than this makes the triangle degenerate (Q1 = 2)
_BITS = 10             # Morton bits per axis (levels 0..10)


# ----------------------------------------------------------------------------------------- types
@dataclass(frozen=True)
class SynthesisConstraints:
    """Filters on candidate triangles (SI). ``z_table`` (m): contacts need ``z > z_table + table_margin``;
    ``max_side`` (m): longest triangle side; ``max_normal_deviation`` (rad): largest angle between each
    contact's normal and the triangle plane (needs normals); ``reach``: ``reach(points (3, 3) m) -> bool``,
    evaluated lazily on ranked candidates only (it is not counted in ``n_psi``); when it has a
    ``batch(list of points) -> list of bool`` attribute (the same predicate on several triangles at once,
    e.g. on worker processes), the next triangles in rank order are evaluated together, as many as
    candidates are still missing (the result is the same); ``min_holding``
    (dimensionless, needs normals): the largest weight the three contacts can hold against gravity,
    with normal forces of at most 1 each, friction ``mu`` and torques balanced about the centre of
    mass (:func:`orchestrator.grasp.quality.holding_capacity`), must reach this; lazy like ``reach``.
    Algorithm 1 looks at geometry only: a triangle on a cylinder with contacts at different heights
    can be near-equilateral and centred yet unable to hold the object off the table."""

    z_table: float | None = None
    table_margin: float = 0.0
    max_side: float | None = None
    max_normal_deviation: float | None = None
    reach: Callable[[np.ndarray], bool] | None = None
    min_holding: float | None = None


@dataclass(frozen=True)
class Weights:
    """Weighted criterion ``score = w_q1*Q1 + w_q2*Q2/length - w_eps*epsilon`` (dimensionless, smaller is
    better). ``length`` (m) defaults to the object's maximum radius from the COM; epsilon uses friction
    ``mu`` with ``n_edges``-edge pyramids and the same length for torques. ``max_eps_evaluations`` caps
    the convex hulls computed; if hit, the result is flagged ``exact=False``."""

    w_q1: float = 1.0
    w_q2: float = 1.0
    w_eps: float = 0.0
    length: float | None = None
    max_eps_evaluations: int = 2000


@dataclass(frozen=True)
class Candidate:
    """A ranked triangle: sorted ``indices``, ``q1``, ``q2`` (m), ``score`` (``q2`` in m for the paper
    criterion, dimensionless for the weighted one), ``epsilon`` (None without normals)."""

    indices: tuple[int, int, int]
    q1: float
    q2: float
    score: float
    epsilon: float | None = None


@dataclass(frozen=True)
class SearchStats:
    """How the optimum was found: ``method``, ``radius_m`` (final enumeration radius on Q2),
    ``passes``, ``triangles_evaluated`` (Q1/Q2 computed), ``eps_evaluations`` (convex hulls), and
    ``gap_bound``: 0 when exact, else an upper bound on how much lower (better) the best score of an
    unexamined triangle could be (score units)."""

    method: str
    radius_m: float
    passes: int
    triangles_evaluated: int
    eps_evaluations: int = 0
    gap_bound: float = 0.0


@dataclass(frozen=True, eq=False)
class GraspSynthesis:
    """Result of Algorithm 1: the chosen triangle (``indices`` sorted, ``points`` (3, 3) m, ``centroid``
    (3,) m, ``q1``, ``q2`` m, ``score``), ``n_gamma = C(N, 3)``, ``n_psi`` (triangles passing Q1 and the
    vectorised constraints; ``n_psi_method`` says whether it is exact or a Monte Carlo estimate with
    ``n_psi_stderr``), ``runners_up`` (next best candidates), ``quality`` (rigid-grasp metrics of the
    chosen contacts, None without normals), ``exact`` (True when the optimum is certified)."""

    indices: tuple[int, int, int]
    points: np.ndarray
    centroid: np.ndarray
    com: np.ndarray
    q1: float
    q2: float
    score: float
    criterion: str
    q1_max: float
    n_gamma: int
    n_psi: int | None
    n_psi_method: str
    n_psi_stderr: float | None
    runners_up: tuple[Candidate, ...]
    quality: GraspQuality | None
    exact: bool
    stats: SearchStats
    candidates: tuple[Candidate, ...] = field(default=(), repr=False)


# ------------------------------------------------------------------------------------ validation
@dataclass(frozen=True)
class _Problem:
    P: np.ndarray                 # (N, 3) points, m
    com: np.ndarray               # (3,) m
    normals: np.ndarray | None    # (N, 3) outward unit
    q1_max: float
    criterion: str
    weights: Weights
    constraints: SynthesisConstraints
    mu: float
    n_edges: int
    length: float                 # m, object max radius from the COM
    active: np.ndarray            # indices passing the point-wise constraints
    eps_global: float             # upper bound on the epsilon of any grasp (weighted criterion)


def _validate(points, com, normals, q1_max, criterion, weights, constraints, mu, n_edges) -> _Problem:
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(f"expected an (N, 3) array of surface points in m, got shape {P.shape}", field="points")
    if P.shape[0] < 3:
        raise InputError(f"need at least 3 surface points to form a triangle, got {P.shape[0]}", field="points")
    if not np.isfinite(P).all():
        bad = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
        raise InputError(f"point {bad} has a NaN or infinite coordinate", field="points")
    c = np.asarray(com, dtype=float).reshape(-1)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise InputError(f"centre of mass must be 3 finite coordinates in m, got {np.asarray(com).tolist()}", field="com")
    N = None
    if normals is not None:
        N = np.asarray(normals, dtype=float)
        if N.shape != P.shape:
            raise InputError(f"shape {N.shape} differs from the points' {P.shape}", field="normals")
        if not np.isfinite(N).all():
            raise InputError("contains NaN or infinite values", field="normals")
        nn = np.linalg.norm(N, axis=1)
        if np.any(nn < 1e-12):
            raise InputError(f"normal {int(np.argmin(nn))} has zero length", field="normals")
        N = N / nn[:, None]
    try:
        q1m = float(q1_max)
    except (TypeError, ValueError):
        raise InputError(f"must be a number in [0, 2], got {q1_max!r}", field="q1_max") from None
    if not (0.0 <= q1m <= 2.0):
        raise InputError(f"must be in [0, 2] (0 equilateral, 2 degenerate), got {q1_max}", field="q1_max")
    if criterion not in ("paper", "weighted"):
        raise InputError(f"must be 'paper' or 'weighted', got {criterion!r}", field="criterion")
    w = weights
    if criterion == "weighted":
        for name in ("w_q1", "w_q2", "w_eps"):
            v = getattr(w, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"must be a finite number >= 0, got {v}", field=f"weights.{name}")
        if w.w_q2 <= 0:
            raise InputError("must be > 0: Q2 bounds the exact search", field="weights.w_q2")
        if w.w_eps > 0 and N is None:
            raise InputError("epsilon needs surface normals", field="weights.w_eps")
        if w.length is not None and not (np.isfinite(w.length) and w.length > 0):
            raise InputError(f"must be > 0 m, got {w.length}", field="weights.length")
    k = constraints
    if k.z_table is not None and not np.isfinite(k.z_table):
        raise InputError(f"must be finite, got {k.z_table}", field="constraints.z_table")
    if not (np.isfinite(k.table_margin) and k.table_margin >= 0):
        raise InputError(f"must be >= 0 m, got {k.table_margin}", field="constraints.table_margin")
    if k.max_side is not None and not (np.isfinite(k.max_side) and k.max_side > 0):
        raise InputError(f"must be > 0 m, got {k.max_side}", field="constraints.max_side")
    if k.max_normal_deviation is not None:
        if not (0 <= k.max_normal_deviation <= math.pi / 2):
            raise InputError(f"must be in [0, pi/2] rad, got {k.max_normal_deviation}",
                             field="constraints.max_normal_deviation")
        if N is None:
            raise InputError("needs surface normals", field="constraints.max_normal_deviation")
    if k.reach is not None and not callable(k.reach):
        raise InputError("must be a callable reach(points) -> bool", field="constraints.reach")
    if k.min_holding is not None:
        if not (np.isfinite(k.min_holding) and k.min_holding >= 0):
            raise InputError(f"must be a number >= 0, got {k.min_holding}", field="constraints.min_holding")
        if N is None:
            raise InputError("needs surface normals", field="constraints.min_holding")
    if not (np.isfinite(mu) and mu >= 0):
        raise InputError(f"must be >= 0, got {mu}", field="mu")
    if int(n_edges) < 3:
        raise InputError(f"need at least 3 friction-cone edges, got {n_edges}", field="n_edges")
    length = float(np.max(np.linalg.norm(P - c, axis=1)))
    if length <= 0:
        raise InputError("all points coincide with the centre of mass", field="points")
    active = np.arange(P.shape[0])
    if k.z_table is not None:
        active = np.flatnonzero(P[:, 2] > k.z_table + k.table_margin)
        if len(active) < 3:
            raise InputError(f"only {len(active)} points lie above the table plane z > "
                             f"{k.z_table + k.table_margin:g} m", field="constraints.z_table")
    eps_global = math.inf
    if criterion == "weighted" and w.w_eps > 0:
        eps_global = epsilon_bound_for_surface(P[active], -N[active], mu=float(mu), center=c,
                                               torque_length=w.length or length)
    return _Problem(P, c, N, q1m, criterion, w, k, float(mu), int(n_edges), length, active, eps_global)


# ------------------------------------------------------------------------------------ metrics
def _angles(P: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, ...]:
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    ab, ac, bc = b - a, c - a, c - b
    cr = np.cross(ab, ac)
    area2 = np.sqrt(np.einsum("ij,ij->i", cr, cr))
    alpha = np.arctan2(area2, np.einsum("ij,ij->i", ab, ac))
    beta = np.arctan2(area2, -np.einsum("ij,ij->i", ab, bc))
    gamma = np.arctan2(area2, np.einsum("ij,ij->i", ac, bc))
    sides = np.stack([np.linalg.norm(bc, axis=1), np.linalg.norm(ac, axis=1), np.linalg.norm(ab, axis=1)], axis=1)
    return alpha, beta, gamma, sides, cr, area2


def triangle_q1(a, b, c) -> float:
    """Q1 (dimensionless, 0 equilateral .. 2 degenerate) of the triangle with vertices ``a, b, c`` (m)."""
    P = np.array([a, b, c], dtype=float)
    return float(evaluate_triangles(P, np.zeros(3), np.array([[0, 1, 2]]))[0][0])


def triangle_q2(a, b, c, com) -> float:
    """Q2 = |C_O - C_T| (m) of the triangle ``a, b, c`` (m) for the centre of mass ``com`` (m)."""
    P = np.array([a, b, c], dtype=float)
    return float(evaluate_triangles(P, np.asarray(com, float), np.array([[0, 1, 2]]))[1][0])


def evaluate_triangles(P: np.ndarray, com: np.ndarray, tri: np.ndarray, *, q1_max: float = 2.0,
                       normals: np.ndarray | None = None,
                       constraints: SynthesisConstraints = SynthesisConstraints()):
    """(q1, q2 m, feasible mask) of the triangles ``tri`` (M, 3) of sorted indices into ``P`` (N, 3) m.
    The one place Q1 and Q2 are computed, so every search path gets bitwise-identical values."""
    tri = np.asarray(tri, dtype=np.intp)
    alpha, beta, gamma, sides, cr, area2 = _angles(P, tri)
    third = math.pi / 3.0
    q1 = (3.0 / (2.0 * math.pi)) * (np.abs(alpha - third) + np.abs(beta - third) + np.abs(gamma - third))
    q1 = np.where(sides.min(axis=1) < _SIDE_EPS, 2.0, q1)
    g = (P[tri[:, 0]] + P[tri[:, 1]] + P[tri[:, 2]]) / 3.0 - com
    q2 = np.sqrt(g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2])
    ok = q1 <= q1_max
    k = constraints
    if k.z_table is not None:
        ok &= (P[tri, 2] > k.z_table + k.table_margin).all(axis=1)
    if k.max_side is not None:
        ok &= sides.max(axis=1) <= k.max_side
    if k.max_normal_deviation is not None and normals is not None:
        nt = cr / np.where(area2 > 0, area2, 1.0)[:, None]
        s = np.abs(np.einsum("mkj,mj->mk", normals[tri], nt))          # sin(deviation) per contact
        ok &= (s <= math.sin(k.max_normal_deviation) + 1e-12).all(axis=1) & (area2 > 0)
    return q1, q2, ok


# ----------------------------------------------------------------------------- fast enumeration
class _TooMany(Exception):
    """The enumeration would exceed its triangle budget."""


def _part1by2(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint64) & np.uint64(0x3FF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x09249249)
    return x


@dataclass(frozen=True, eq=False)
class _Hierarchy:
    d: np.ndarray                  # (n, 3) sorted points relative to the COM, m
    order: np.ndarray              # sorted position -> original index
    tree: cKDTree
    levels: tuple                  # per level: (start, end, centroid, rho, child_lo, child_hi)
    block_start: np.ndarray        # sorted positions where the level-1 Morton blocks start
    suffix_trees: tuple            # KD-tree of the points from each block start to the end


def _build_hierarchy(d: np.ndarray, order0: np.ndarray, leaf_size: int = 4) -> _Hierarchy:
    lo, hi = d.min(axis=0), d.max(axis=0)
    span = float(np.max(hi - lo)) or 1.0
    q = np.clip(((d - lo) / span * (1 << _BITS)).astype(np.int64), 0, (1 << _BITS) - 1)
    code = _part1by2(q[:, 0]) | (_part1by2(q[:, 1]) << np.uint64(1)) | (_part1by2(q[:, 2]) << np.uint64(2))
    perm = np.argsort(code, kind="stable")
    code, ds, order = code[perm], d[perm], order0[perm]
    n = len(ds)
    levels = []
    for L in range(_BITS + 1):
        key = code >> np.uint64(3 * (_BITS - L))
        start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        end = np.r_[start[1:], n]
        cnt = (end - start).astype(float)
        cen = np.add.reduceat(ds, start, axis=0) / cnt[:, None]
        cell = np.repeat(np.arange(len(start)), end - start)
        rho = np.maximum.reduceat(np.linalg.norm(ds - cen[cell], axis=1), start)
        levels.append([start, end, cen, rho])
        if len(start) * leaf_size >= n or L == _BITS:
            break
    for L in range(len(levels) - 1):
        nxt = levels[L + 1][0]
        levels[L] += [np.searchsorted(nxt, levels[L][0]), np.searchsorted(nxt, levels[L][1])]
    levels[-1] += [None, None]
    bl = levels[min(1, len(levels) - 1)][0]
    suffix = tuple(cKDTree(ds[s:]) for s in bl)
    return _Hierarchy(ds, order, cKDTree(ds), tuple(tuple(x) for x in levels), bl, suffix)


def _near_after(h: _Hierarchy, t: np.ndarray, after: np.ndarray, bound: float, k: int = 1):
    """KD-tree query (dist, sorted position) of targets ``t`` restricted to points in the Morton
    blocks that contain or follow the positions ``after`` (a superset of the points after them)."""
    blk = np.searchsorted(h.block_start, after, side="right") - 1
    dist = np.full((len(t), k), np.inf)
    idx = np.full((len(t), k), len(h.d), dtype=np.intp)
    for b in np.unique(blk):
        m = np.flatnonzero(blk == b)
        dd, ii = h.suffix_trees[b].query(t[m], k=k, distance_upper_bound=bound)
        dd, ii = dd.reshape(len(m), k), ii.reshape(len(m), k)
        dist[m] = dd
        idx[m] = np.where(np.isfinite(dd), ii + h.block_start[b], len(h.d))
    return dist, idx


def _expand(a_lo, a_hi, b_lo, b_hi, same, strict=False):
    """All (a, b) with a in [a_lo, a_hi), b in [b_lo, b_hi) per row; where the parents coincide only
    a <= b (a < b if ``strict``), so that each unordered pair appears once."""
    na, nb = a_hi - a_lo, b_hi - b_lo
    tot = na * nb
    row = np.repeat(np.arange(len(na)), tot)
    local = np.arange(int(tot.sum())) - np.repeat(np.cumsum(tot) - tot, tot)
    a = a_lo[row] + local // nb[row]
    b = b_lo[row] + local % nb[row]
    keep = ~same[row] | ((a < b) if strict else (a <= b))
    return a[keep], b[keep]


def _enumerate(h: _Hierarchy, r: float, max_side: float | None, slack: float,
               chunk: int = 400_000, trace: list | None = None, limit: int | None = None) -> np.ndarray:
    """Sorted original-index triples (M, 3) containing every triangle with |sum of d| <= 3 r.
    ``trace`` (optional list) receives (level, pairs tested, pairs kept) per level; more than
    ``limit`` triples raise _TooMany (memory guard)."""
    levels = h.levels
    # pairs of cells at level 0 (the root with itself), refined down to the leaves
    A = np.zeros(1, dtype=np.intp)
    B = np.zeros(1, dtype=np.intp)
    for L in range(len(levels) - 1):
        _s, _e, _c, _r, clo, chi = levels[L]
        A2, B2 = _expand(clo[A], chi[A], clo[B], chi[B], A == B)
        cen, rho = levels[L + 1][2], levels[L + 1][3]
        bound = 3.0 * r + rho[A2] + rho[B2] + slack
        keep = np.ones(len(A2), dtype=bool)
        if max_side is not None:
            keep &= np.linalg.norm(cen[A2] - cen[B2], axis=1) - rho[A2] - rho[B2] <= max_side + slack
        A2, B2, bound = A2[keep], B2[keep], bound[keep]
        if L + 1 >= 2 and len(A2):       # coarse levels: everything survives; skip the queries
            dist = np.empty(len(A2))
            first_b = levels[L + 1][0][B2]
            for s in range(0, len(A2), chunk):
                sl = slice(s, s + chunk)
                dist[sl] = _near_after(h, -(cen[A2[sl]] + cen[B2[sl]]), first_b[sl], float(bound[sl].max()))[0][:, 0]
            keep = dist <= bound
            if trace is not None:
                trace.append((L + 1, len(A2), int(keep.sum())))
            A2, B2 = A2[keep], B2[keep]
        A, B = A2, B2
    start, end = levels[-1][0], levels[-1][1]
    out = []
    radius = 3.0 * r + slack
    total = 0
    # leaf pairs -> point pairs, in chunks of about `chunk` point pairs
    csum = np.cumsum((end[A] - start[A]) * (end[B] - start[B]))
    edges = [0] + (np.searchsorted(csum, np.arange(chunk, csum[-1], chunk), side="right").tolist()
                   if len(csum) else []) + [len(A)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi <= lo:
            continue
        Ac, Bc = A[lo:hi], B[lo:hi]
        a, b = _expand(start[Ac], end[Ac], start[Bc], end[Bc], Ac == Bc, strict=True)
        if max_side is not None:
            m = np.linalg.norm(h.d[a] - h.d[b], axis=1) <= max_side + slack
            a, b = a[m], b[m]
        if not len(a):
            continue
        t = -(h.d[a] + h.d[b])
        kq = 4
        dist, idx = _near_after(h, t, b, radius, k=kq)
        full = np.isfinite(dist[:, -1])
        rows, cols = np.nonzero(np.isfinite(dist[~full]))
        ka = [a[~full][rows]]
        kb = [b[~full][rows]]
        kk = [idx[~full][rows, cols]]
        if full.any():                       # more than kq neighbours: ask for all of them
            if limit is not None:            # count first: the lists can be huge at large radii
                more = int(h.tree.query_ball_point(t[full], radius, return_length=True).sum())
                if total + more > limit:
                    raise _TooMany(total + more)
            lists = h.tree.query_ball_point(t[full], radius)      # all points, filtered below
            lens = np.fromiter((len(x) for x in lists), dtype=np.intp, count=len(lists))
            ka.append(np.repeat(a[full], lens))
            kb.append(np.repeat(b[full], lens))
            kk.append(np.fromiter((v for x in lists for v in x), dtype=np.intp, count=int(lens.sum())))
        ka, kb, kk = np.concatenate(ka), np.concatenate(kb), np.concatenate(kk)
        m = kk > kb                          # each triple once: a < b < k along the curve
        if m.any():
            out.append(np.sort(h.order[np.stack([ka[m], kb[m], kk[m]], axis=1)], axis=1))
            total += int(m.sum())
            if limit is not None and total > limit:
                raise _TooMany(total)
    if not out:
        return np.empty((0, 3), dtype=np.intp)
    return np.concatenate(out)


def _likely_count(prob: _Problem, r: float, samples: int = 20_000) -> float:
    """A generous (mean + 3 sigma) Monte Carlo estimate of the triangles with Q2 <= r (seeded)."""
    act = prob.active
    n = len(act)
    total = math.comb(n, 3)
    if total <= samples:
        return float(total)
    rng = np.random.default_rng(1)
    t = act[rng.integers(0, n, size=(samples, 3))]
    g = prob.P[t].sum(axis=1) / 3.0 - prob.com
    hits = int(np.sum(np.einsum("ij,ij->i", g, g) <= r * r))
    return (hits + 3.0 * math.sqrt(hits) + 3.0) / samples * total


def _sample_upper_bound(prob: _Problem, h: _Hierarchy, need: int, n_pairs: int = 20_000):
    """An upper bound on the ``need``-th best feasible Q2 (m) from random pairs completed by KD-tree
    nearest third vertices (inf if too few feasible triangles were met). Seeded: deterministic."""
    d, tree = h.d, h.tree
    n = len(d)
    rng = np.random.default_rng(0)
    a = rng.integers(0, n, n_pairs)
    b = rng.integers(0, n, n_pairs)
    m = a != b
    a, b = a[m], b[m]
    # targets far from the surface cannot give a small Q2: a bounded query skips them cheaply
    span = float(np.max(d.max(axis=0) - d.min(axis=0)))
    dist, k = tree.query(-(d[a] + d[b]), k=4, distance_upper_bound=0.05 * span)
    tri = np.stack([np.repeat(a, 4), np.repeat(b, 4), k.ravel()], axis=1)[np.isfinite(dist.ravel())]
    tri = tri[(tri[:, 2] != tri[:, 0]) & (tri[:, 2] != tri[:, 1])]
    tri = np.unique(np.sort(h.order[tri], axis=1), axis=0)
    _, q2, ok = evaluate_triangles(prob.P, prob.com, tri, q1_max=prob.q1_max, normals=prob.normals,
                                   constraints=prob.constraints)
    q2 = np.sort(q2[ok])
    return float(q2[need - 1]) if len(q2) >= need else math.inf


# ------------------------------------------------------------------------------------ selection
def _rank(prob: _Problem, tri: np.ndarray, q1: np.ndarray, q2: np.ndarray, need: int, q2_cover: float,
          eps_budget: list[int]):
    """Rank the feasible triangles ``tri``; return (best ``need`` candidates, certified, gap bound).

    ``q2_cover`` (m): every triangle with Q2 <= q2_cover is in ``tri`` (inf: all of them). Certified
    means no other triangle can rank before the returned ones; otherwise ``gap`` bounds how much an
    unseen triangle could lower the best score. With epsilon in the score, hulls are computed lazily
    in order of a lower bound on the score (cheap per-triangle epsilon upper bounds), within budget."""
    w = prob.weights
    L = w.length or prob.length
    key = q2 if prob.criterion == "paper" else w.w_q1 * q1 + w.w_q2 * q2 / L
    cover_key = q2_cover if prob.criterion == "paper" else w.w_q2 * q2_cover / L
    use_eps = prob.criterion == "weighted" and w.w_eps > 0
    reach = prob.constraints.reach
    holding = prob.constraints.min_holding
    chosen: list[Candidate] = []
    if use_eps:
        ub = epsilon_upper_bound(prob.P[tri], -prob.normals[tri], mu=prob.mu, center=prob.com,
                                 torque_length=L) if len(tri) else np.zeros(0)
        lb = key - w.w_eps * ub
        unseen = cover_key - w.w_eps * prob.eps_global                      # any triangle not in tri
    else:
        lb = key
        unseen = cover_key
    order = np.lexsort((tri[:, 2], tri[:, 1], tri[:, 0], lb))
    pool_lb = math.inf                 # lower bound on the score of candidates left unevaluated
    reached: dict[int, bool] = {}      # reach of the triangles evaluated ahead (reach.batch)
    for pos, o in enumerate(order):
        if len(chosen) >= need and lb[o] > chosen[need - 1].score:
            break
        if use_eps and eps_budget[0] <= 0:
            pool_lb = float(lb[o])
            break
        idx = tuple(int(x) for x in tri[o])
        if reach is not None and not _reaches(prob, reach, reached, order, pos, tri, max(1, need - len(chosen))):
            continue
        if holding is not None and _holding(prob, idx) < holding:
            continue
        eps = None
        score = float(key[o])
        if use_eps:
            eps = _epsilon(prob, idx)
            eps_budget[0] -= 1
            score -= w.w_eps * eps
        chosen.append(Candidate(idx, float(q1[o]), float(q2[o]), score, eps))
        if use_eps:
            chosen.sort(key=lambda c: (c.score, c.indices))
            del chosen[need:]
    if not chosen:
        return chosen, False, math.inf
    floor = min(pool_lb, unseen)
    certified = len(chosen) >= need and chosen[-1].score <= floor if math.isfinite(floor) else pool_lb == math.inf
    if math.isinf(q2_cover) and pool_lb == math.inf:
        certified = True
    gap = 0.0 if certified else max(0.0, chosen[0].score - floor)
    return chosen, certified, gap


def _reaches(prob: _Problem, reach, reached: dict, order: np.ndarray, pos: int, tri: np.ndarray, ahead: int) -> bool:
    """``reach`` of the triangle at rank position ``pos``; with ``reach.batch``, it and the next ``ahead - 1``
    triangles in rank order are evaluated together (kept in ``reached``)."""
    o = int(order[pos])
    if o not in reached:
        batch = getattr(reach, "batch", None)
        todo = [o] if batch is None else [int(x) for x in order[pos:pos + ahead] if int(x) not in reached]
        points = [prob.P[list(int(i) for i in tri[x])].copy() for x in todo]
        found = [reach(points[0])] if batch is None else batch(points)
        reached.update(zip(todo, (bool(v) for v in found)))
    return reached[o]


def _holding(prob: _Problem, idx) -> float:
    i = list(idx)
    return holding_capacity(np.ones(3), prob.normals[i], prob.mu, n_edges=prob.n_edges, points=prob.P[i], com=prob.com,
                            at_most=True)


def _epsilon(prob: _Problem, idx) -> float:
    i = list(idx)
    wr = primitive_wrenches(prob.P[i], -prob.normals[i], mu=prob.mu, n_edges=prob.n_edges,
                            center=prob.com, torque_length=prob.weights.length or prob.length)
    return epsilon_quality(wr)[0]


def _count_psi(prob: _Problem, mode: str, exact_limit: int = 2_000_000, samples: int = 100_000):
    n = len(prob.P)
    total = math.comb(n, 3)
    if mode == "none":
        return None, "not counted", None
    if mode == "exact" or (mode == "auto" and total <= exact_limit):
        cnt = 0
        for tri in _all_triangles(prob.active):
            cnt += int(evaluate_triangles(prob.P, prob.com, tri, q1_max=prob.q1_max, normals=prob.normals,
                                          constraints=prob.constraints)[2].sum())
        return cnt, "exact", 0.0
    rng = np.random.default_rng(0)
    t = rng.integers(0, n, size=(int(samples * 1.1) + 10, 3))
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 0] != t[:, 2]) & (t[:, 1] != t[:, 2])][:samples]
    t = np.sort(t, axis=1)
    ok = evaluate_triangles(prob.P, prob.com, t, q1_max=prob.q1_max, normals=prob.normals,
                            constraints=prob.constraints)[2]
    p = float(ok.mean())
    se = math.sqrt(p * (1 - p) / len(t)) * total
    return int(round(p * total)), f"estimate (Monte Carlo, {len(t)} uniform triangles, seed 0)", se


def _all_triangles(active: np.ndarray, chunk: int = 500_000):
    """All sorted triples of ``active`` indices, in lexicographic order, in chunks."""
    n = len(active)
    buf = []
    size = 0
    for i in range(n - 2):
        j, k = np.triu_indices(n - i - 1, 1)
        t = np.column_stack([np.full(len(j), i), j + i + 1, k + i + 1])
        buf.append(t)
        size += len(t)
        if size >= chunk:
            yield active[np.concatenate(buf)]
            buf, size = [], 0
    if buf:
        yield active[np.concatenate(buf)]


def _finish(prob, chosen, n_runner_up, count_psi, exact, stats, prefer_count=None) -> GraspSynthesis:
    best = chosen[0]
    i = list(best.indices)
    quality = None
    if prob.normals is not None:
        quality = grasp_quality(prob.P[i], -prob.normals[i], mu=prob.mu, n_edges=prob.n_edges,
                                center=prob.com, torque_length=prob.weights.length or prob.length)
        chosen = [c if c.epsilon is not None else
                  Candidate(c.indices, c.q1, c.q2, c.score, _epsilon(prob, c.indices)) for c in chosen]
    if prefer_count is not None:
        n_psi, how, se = prefer_count, "exact", 0.0
    else:
        n_psi, how, se = _count_psi(prob, count_psi)
    pts = prob.P[i].copy()
    return GraspSynthesis(
        indices=best.indices, points=pts, centroid=pts.mean(axis=0), com=prob.com.copy(),
        q1=best.q1, q2=best.q2, score=chosen[0].score, criterion=prob.criterion, q1_max=prob.q1_max,
        n_gamma=math.comb(len(prob.P), 3), n_psi=n_psi, n_psi_method=how, n_psi_stderr=se,
        runners_up=tuple(chosen[1:1 + n_runner_up]), quality=quality, exact=exact, stats=stats,
        candidates=tuple(chosen))


def _no_feasible(prob: _Problem, extra: str = "") -> InputError:
    return InputError(f"no triangle passes Q1 <= {prob.q1_max:g} and the constraints{extra}; "
                      "relax q1_max or the constraints", field="q1_max")


# --------------------------------------------------------------------------------------- public
def brute_force_synthesis(points, com, *, normals=None, q1_max: float = 0.3, criterion: str = "paper",
                          weights: Weights = Weights(), constraints: SynthesisConstraints = SynthesisConstraints(),
                          n_runner_up: int = 5, mu: float = 0.5, n_edges: int = 8) -> GraspSynthesis:
    """Algorithm 1 by evaluating all C(N, 3) triangles (vectorised, chunked; meant for N <= ~300).
    Same arguments and result as :func:`synthesize`; ``n_psi`` is always exact."""
    prob = _validate(points, com, normals, q1_max, criterion, weights, constraints, mu, n_edges)
    need = 1 + int(n_runner_up)
    tris, q1s, q2s = [], [], []
    cnt = evaluated = 0
    for tri in _all_triangles(np.arange(len(prob.P))):
        q1, q2, ok = evaluate_triangles(prob.P, prob.com, tri, q1_max=prob.q1_max, normals=prob.normals,
                                        constraints=prob.constraints)
        evaluated += len(tri)
        cnt += int(ok.sum())
        tris.append(tri[ok]); q1s.append(q1[ok]); q2s.append(q2[ok])
    tri, q1, q2 = np.concatenate(tris), np.concatenate(q1s), np.concatenate(q2s)
    budget = [10**12]
    chosen, certified, gap = _rank(prob, tri, q1, q2, need, math.inf, budget)
    if not chosen:
        raise _no_feasible(prob)
    stats = SearchStats("brute force", math.inf, 1, evaluated, 10**12 - budget[0], gap)
    return _finish(prob, chosen, int(n_runner_up), "none", certified, stats, prefer_count=cnt)


def synthesize(points, com, *, normals=None, q1_max: float = 0.3, criterion: str = "paper",
               weights: Weights = Weights(), constraints: SynthesisConstraints = SynthesisConstraints(),
               n_runner_up: int = 5, mu: float = 0.5, n_edges: int = 8, count_psi: str = "auto",
               max_enumerated: int = 5_000_000) -> GraspSynthesis:
    """Algorithm 1, exact, without enumerating all C(N, 3) triangles.

    ``points`` (N, 3) m surface points, ``com`` (3,) m centre of mass (from the volume mesh),
    ``normals`` (N, 3) outward unit normals (optional; needed for epsilon and the normal constraint),
    ``q1_max`` in [0, 2], ``criterion`` "paper" (min Q2 among Q1 <= q1_max) or "weighted" (see
    :class:`Weights`), ``mu``/``n_edges`` the friction model of the quality metrics, ``count_psi``
    "auto" (exact when C(N,3) <= 2e6, else a Monte Carlo estimate), "exact", "estimate" or "none".
    ``max_enumerated`` bounds the triangles enumerated (memory: about 60 bytes each); when it stops the
    search early the result is flagged ``exact=False`` with ``stats.gap_bound`` (only the weighted
    criterion with epsilon, or a very selective ``reach``, needs that many).
    Raises InputError when no triangle is feasible (or none among ``max_enumerated`` enumerated)."""
    prob = _validate(points, com, normals, q1_max, criterion, weights, constraints, mu, n_edges)
    if count_psi not in ("auto", "exact", "estimate", "none"):
        raise InputError(f"must be auto, exact, estimate or none, got {count_psi!r}", field="count_psi")
    need = 1 + int(n_runner_up)
    act = prob.active
    d = prob.P[act] - prob.com
    h = _build_hierarchy(d, act)
    scale = float(np.max(np.linalg.norm(d, axis=1)))
    slack = 1e-9 * max(scale, prob.length)
    r_all = scale * (1 + 1e-9) + slack          # |C_T - C_O| <= max |d_i|: this radius covers Gamma
    r_hint = _sample_upper_bound(prob, h, need)
    # the sampled Q2 is only a hint when Q2 alone does not rank (weighted) or a reach predicate filters
    r = min(r_hint, r_all) if math.isfinite(r_hint) else min(r_all, scale * 8.0 / len(d))
    budget = [int(prob.weights.max_eps_evaluations)]
    use_eps = prob.criterion == "weighted" and prob.weights.w_eps > 0
    passes = evaluated = 0
    chosen, certified, gap = [], False, math.inf
    while True:
        try:
            if r >= r_all:                   # everything: plain enumeration is cheaper than the tree
                if math.comb(len(act), 3) > max_enumerated - evaluated:
                    raise _TooMany(math.comb(len(act), 3))
                tri = np.concatenate(list(_all_triangles(act)))
            else:
                tri = _enumerate(h, r, prob.constraints.max_side, slack, limit=max_enumerated - evaluated)
        except _TooMany:
            if not chosen:
                raise _no_feasible(prob, f" among the triangles with Q2 <= {r * 1e3:.3g} mm "
                                   f"(more than max_enumerated={max_enumerated} to enumerate)") from None
            break                        # keep the previous pass: not certified, gap reported
        passes += 1
        r_done = r
        evaluated += len(tri)
        q1, q2, ok = evaluate_triangles(prob.P, prob.com, tri, q1_max=prob.q1_max, normals=prob.normals,
                                        constraints=prob.constraints)
        cover = math.inf if r >= r_all else r
        chosen, certified, gap = _rank(prob, tri[ok], q1[ok], q2[ok], need, cover, budget)
        if certified or r >= r_all or (use_eps and budget[0] <= 0):
            break
        r_next = 2.0 * r
        if prob.criterion == "weighted" and len(chosen) >= need:
            w = prob.weights
            L = w.length or prob.length
            kth = chosen[need - 1].score + (w.w_eps * prob.eps_global if use_eps else 0.0)
            r_next = max(r_next, kth * L / w.w_q2 * (1 + 1e-9))
        r_next = min(r_next, r_all)
        if _likely_count(prob, r_next) > max_enumerated - evaluated:
            if not chosen:
                raise _no_feasible(prob, f" among the triangles with Q2 <= {r * 1e3:.3g} mm "
                                   f"(more than max_enumerated={max_enumerated} to enumerate)")
            break                            # not certified: gap reported
        r = r_next
    if not chosen:
        raise _no_feasible(prob)
    stats = SearchStats("branch and bound", r_done, passes, evaluated,
                        int(prob.weights.max_eps_evaluations) - budget[0], gap)
    return _finish(prob, chosen, int(n_runner_up), count_psi, bool(certified), stats)
