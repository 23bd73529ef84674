"""Machine-independent arithmetic for the numbers the generator writes into Modelica text.

The generated models carry their rest geometry as literals (volumes, inverse rest shapes, the law's
per-tet coefficients, lumped node volumes), and the FMUs are cached and committed by the content hash
of that text. numpy's BLAS/LAPACK calls (``np.linalg.det``/``inv``, ``@``, ``np.dot``,
``einsum(optimize=True)``) and its vectorised reductions (``einsum``, ``sum``) pick kernels by CPU
(OpenBLAS's Haswell, SkylakeX or Zen kernels; AVX2 or AVX-512 lanes), so their last bits, and so the
text and its hash, changed from one x86-64 machine to another: a committed FMU was not recognised and
was rebuilt. Everything here is elementwise IEEE-754 arithmetic (+, -, *, /, sqrt, correctly rounded
on every CPU; numpy never fuses them) in a fixed order, or ``math.fsum`` (exact), so the same mesh
gives the same bits everywhere. Shapes as in the docstrings; ``...`` is any leading batch shape.
"""

from __future__ import annotations

import math

import numpy as np


def dot3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(...,) u . v of (..., 3) vectors, summed x + y + z."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def cross3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 3) u x v of (..., 3) vectors."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def norm3(u: np.ndarray) -> np.ndarray:
    """(...,) Euclidean length of (..., 3) vectors."""
    return np.sqrt(dot3(u, u))


def det3(m: np.ndarray) -> np.ndarray:
    """(...,) determinant of (..., 3, 3) matrices (expansion along the first row)."""
    return (m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
            - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
            + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0]))


def inv3(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) inverses of (..., 3, 3) matrices: the adjugate over the determinant."""
    adj = np.empty_like(m, dtype=np.float64)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            # cofactor C_ji (cyclic indices carry the sign) lands at adj[i, j]
            adj[..., i, j] = m[..., j1, i1] * m[..., j2, i2] - m[..., j1, i2] * m[..., j2, i1]
    return adj / det3(m)[..., None, None]


def total(x) -> float:
    """The exactly rounded sum of all entries (``math.fsum``)."""
    return math.fsum(np.asarray(x, dtype=np.float64).ravel().tolist())
