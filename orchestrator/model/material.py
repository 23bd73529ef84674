"""Isotropic compressible hyperelastic laws W(I1, I2, J) for the tetrahedral body (numpy reference, SI).

Every law is an energy density W (J/m^3 = Pa) of the invariants of the right Cauchy-Green tensor
C = F^T F of a linear tetrahedron: I1 = tr C, I2 = (I1^2 - tr C^2)/2, and the signed volume ratio
J = det F (I3 = det C = J^2). The body (:mod:`orchestrator.model.tet_network`) only needs the three
partial derivatives W_1 = dW/dI1, W_2 = dW/dI2, W_J = dW/dJ: edge tensions come from W_1 and W_2, the
volume force from W_J. The laws are written with + - * /, pow with a real exponent and log only, with
no branch on a value, so that the same arithmetic can be emitted as scalar Modelica equations; the
few Python ``for`` loops run over literal indices (the recurrence of Newton's identities) and are
unrolled by a generator. The arithmetic helpers accept numpy arrays (any shape, broadcast), floats,
and the two traced scalars of this module: :class:`OpCounter` (counts the operations of the generated
code and refuses value branches) and ``_Dual`` (forward-mode derivative, for the exact Hessian of W).

The family ("E plus one or two shape parameters"):

- :class:`NeoHookean` (E, nu): W = mu/2 (I1 - 3) - mu ln J + lam/2 (ln J)^2, the compressible
  neo-Hookean of Bonet & Wood (2008, "Nonlinear continuum mechanics for finite element analysis",
  2nd ed., ch. 6) and Ogden (1984, "Non-linear elastic deformations"), FEBio's "neo-Hookean"; mu,
  lam the Lame constants of (E, nu). ln J makes J -> 0 cost infinite energy. No closed-form uniaxial stress:
  the lateral stretch is a 1-D root.
- :class:`Hyperfoam` (E, nu, alpha; optionally alpha2, frac2): Storakers (1986, J. Mech. Phys. Solids
  34:125) / Ogden-Hill, Abaqus HYPERFOAM (Abaqus Analysis User's Guide, "Hyperelastic behavior in
  elastomeric foams"):
  W = sum_k 2 mu_k/alpha_k^2 [tr C^(alpha_k/2) - 3 + (J^(-alpha_k beta) - 1)/beta],
  beta = nu/(1 - 2 nu) for every term, mu_1 = (1 - frac2) mu0, mu_2 = frac2 mu0, mu0 = E/(2(1 + nu)).
  alpha_k are even integers so tr C^(alpha_k/2) is a polynomial of (I1, I2, I3) (Newton's
  identities; negative alpha through C^-1, whose invariants are I2/I3, I1/I3, 1/I3). The first
  exponent is >= 2 and carries at least 1 % of mu0; a negative exponent is allowed for the second
  term only: a lone negative-alpha term softens in tension (alpha = -2, nu = 0.3: P peaks at
  lambda = 2.17), and a meshed specimen then folds locally (seen at 57 % compression). alpha = 2 with
  nu is a compressible neo-Hookean (Blatz-Ko type); (2, -2) with nu -> 0.5 is Mooney-Rivlin; large
  alpha with small nu is a foam: linear, a knee at about 1/alpha strain, a soft plateau, then
  densification. Uniaxial stress in closed form: lateral stretch lambda^-nu, J = lambda^(1 - 2 nu),
  P = sum_k 2 mu_k/alpha_k (lambda^(alpha_k - 1) - J^(-alpha_k beta)/lambda).
- :class:`Yeoh` (E, nu, c2, c3): W = C10 [(Ib - 3) + c2 (Ib - 3)^2 + c3 (Ib - 3)^3] + K/4 (J^2 - 1 -
  2 ln J), Ib = J^(-2/3) I1 the isochoric invariant (Yeoh 1993, Rubber Chem. Technol. 66:754),
  C10 = mu/2, volumetric term of Simo & Taylor (1982) / Doll & Schweizerhof (2000, J. Appl. Mech.
  67:17), K = E/(3(1 - 2 nu)). It earns its place because Yeoh coefficients are the form in which
  most silicone and rubber data are published (e.g. Marechal et al. 2021, Soft Robotics 8:284;
  Polygerinos et al. 2015, IEEE T-RO 31:778): they are taken as they are, in tension as in
  compression, where a hyperfoam refit matches the compression branch (R^2 0.99999 for Elastosil
  M4601 to 60 %) but misses tension by 9-25 % at stretch 1.25-3; and it is cheap (one pow).

Small-strain limit: every law linearises exactly to isotropic linear elasticity with (E, nu) (tested
by differentiating the first Piola stress at F = I). Parameter ranges keep J -> 0 at infinite energy
(nu >= 0) and the bulk modulus finite (nu <= 0.495).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from .interface import PAPER_FOAM

__all__ = [
    "LAWS",
    "Hyperfoam",
    "Law",
    "NeoHookean",
    "OpCounter",
    "ParameterSpec",
    "Yeoh",
    "fit_hyperfoam",
    "flop_total",
    "log",
    "make_law",
    "law_document",
    "law_from_document",
    "shape_parameters",
    "DEFAULT_LAW",
    "parameter",
    "r_squared",
    "trace_power",
    "trace_powers",
]


# --------------------------------------------------------------------------------------------------
# Arithmetic that works on arrays, floats and traced scalars
# --------------------------------------------------------------------------------------------------


def log(x):
    """Natural logarithm of an array, a float or a traced scalar."""
    return x.log() if hasattr(x, "log") else np.log(x)


def _is_literal(x, value: float) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and x == value


def _lin(plus=(), minus=()):
    """sum(a*b for (a, b) in plus) - sum(a*b for (a, b) in minus), folding literal 0 and 1 factors
    (as a code generator does), so that traced operation counts are those of the emitted code."""
    terms = []
    for sign, pairs in ((1, plus), (-1, minus)):
        for a, b in pairs:
            if _is_literal(a, 0.0) or _is_literal(b, 0.0):
                continue
            if _is_literal(a, 1.0):
                terms.append((sign, b))
            elif _is_literal(b, 1.0):
                terms.append((sign, a))
            else:
                terms.append((sign, a * b))
    if not terms:
        return 0.0
    # start from a positive term when there is one, to avoid a negation
    terms.sort(key=lambda t: -t[0])
    sign, out = terms[0]
    if sign < 0:
        out = -out
    for sign, t in terms[1:]:
        out = out + t if sign > 0 else out - t
    return out


class OpCounter:
    """A traced scalar: carries a float value and counts every operation applied to it.

    ``tally`` is shared by every value derived from the same seeds: keys ``add`` (+ and -), ``mul``,
    ``div``, ``pow``, ``log``, ``sqrt``, ``neg``. Operations between plain floats (parameters,
    per-tet literals) are not counted: a generator folds them into literals or computes them once
    per model. Comparisons and ``bool()`` raise: the traced code may not branch on a value.
    """

    __array_ufunc__ = None  # numpy arrays defer to our reflected operators
    __slots__ = ("value", "tally")

    def __init__(self, value: float, tally: Counter | None = None):
        self.value = float(value)
        self.tally = Counter() if tally is None else tally

    def _new(self, value, op):
        self.tally[op] += 1
        return OpCounter(value, self.tally)

    @staticmethod
    def _v(o):
        return o.value if isinstance(o, OpCounter) else float(o)

    def __add__(self, o):
        return self._new(self.value + self._v(o), "add")

    __radd__ = __add__

    def __sub__(self, o):
        return self._new(self.value - self._v(o), "add")

    def __rsub__(self, o):
        return self._new(self._v(o) - self.value, "add")

    def __mul__(self, o):
        return self._new(self.value * self._v(o), "mul")

    __rmul__ = __mul__

    def __truediv__(self, o):
        return self._new(self.value / self._v(o), "div")

    def __rtruediv__(self, o):
        return self._new(self._v(o) / self.value, "div")

    def __neg__(self):
        return self._new(-self.value, "neg")

    def __pow__(self, p):
        if isinstance(p, OpCounter):
            raise TypeError("traced exponent: exponents must be parameters")
        return self._new(self.value ** float(p), "pow")

    def log(self):
        return self._new(math.log(self.value), "log")

    def sqrt(self):
        return self._new(math.sqrt(self.value), "sqrt")

    def _branch(self, *_):
        raise TypeError("the traced code branches on a value: not expressible as literal equations")

    __bool__ = __lt__ = __le__ = __gt__ = __ge__ = _branch

    def __repr__(self) -> str:
        return f"OpCounter({self.value!r})"


def flop_total(tally: Counter) -> int:
    """Operations of a tally counted as floating-point operations (everything but negations)."""
    return int(sum(v for k, v in tally.items() if k != "neg"))


class _Dual:
    """Forward-mode dual number over numpy arrays: value v and derivative d (one direction)."""

    __array_ufunc__ = None
    __slots__ = ("v", "d")

    def __init__(self, v, d):
        self.v, self.d = v, d

    @staticmethod
    def _parts(o):
        return (o.v, o.d) if isinstance(o, _Dual) else (o, 0.0)

    def __add__(self, o):
        v, d = self._parts(o)
        return _Dual(self.v + v, self.d + d)

    __radd__ = __add__

    def __sub__(self, o):
        v, d = self._parts(o)
        return _Dual(self.v - v, self.d - d)

    def __rsub__(self, o):
        v, d = self._parts(o)
        return _Dual(v - self.v, d - self.d)

    def __mul__(self, o):
        v, d = self._parts(o)
        return _Dual(self.v * v, self.d * v + self.v * d)

    __rmul__ = __mul__

    def __truediv__(self, o):
        v, d = self._parts(o)
        return _Dual(self.v / v, (self.d * v - self.v * d) / (v * v))

    def __rtruediv__(self, o):
        v, d = self._parts(o)
        return _Dual(v / self.v, (d * self.v - v * self.d) / (self.v * self.v))

    def __neg__(self):
        return _Dual(-self.v, -self.d)

    def __pow__(self, p):
        p = float(p)
        return _Dual(self.v ** p, p * self.v ** (p - 1.0) * self.d)

    def log(self):
        return _Dual(np.log(self.v), self.d / self.v)


# --------------------------------------------------------------------------------------------------
# tr C^m from the invariants (Newton's identities)
# --------------------------------------------------------------------------------------------------


def _power_sums(m: int, e1, e2, e3):
    """p_m = tr A^m of a symmetric 3x3 A from its invariants (e1, e2, e3) = (tr A, (tr^2 A - tr A^2)/2,
    det A), m >= 1, and its partial derivatives: returns (p_m, dp/de1, dp/de2, dp/de3)."""
    return _all_power_sums(m, e1, e2, e3)[m]


def _all_power_sums(m: int, e1, e2, e3) -> dict:
    """{k: (p_k, dp_k/de1, dp_k/de2, dp_k/de3)} for k = 1..m (see ``_power_sums``).

    Newton's identities: p1 = e1, p2 = e1 p1 - 2 e2, p3 = e1 p2 - e2 p1 + 3 e3,
    p_k = e1 p_{k-1} - e2 p_{k-2} + e3 p_{k-3} (k >= 4); the partials follow by the product rule
    (forward mode, unrolled: m is a literal).
    """
    if m < 1:
        raise ValueError("m must be >= 1")
    # each entry: (value, d/de1, d/de2, d/de3)
    p = {1: (e1, 1.0, 0.0, 0.0)}
    if m >= 2:
        p[2] = (_lin([(e1, e1)], [(2.0, e2)]), _lin([(2.0, e1)]), -2.0, 0.0)
    if m >= 3:
        p2 = p[2][0]
        p[3] = (
            _lin([(e1, p2), (3.0, e3)], [(e2, e1)]),
            _lin([(1.0, p2), (2.0, e1 * e1)], [(1.0, e2)]),
            _lin(minus=[(3.0, e1)]),
            3.0,
        )
    for k in range(4, m + 1):
        a, b, c = p[k - 1], p[k - 2], p[k - 3]
        value = _lin([(e1, a[0]), (e3, c[0])], [(e2, b[0])])
        d1 = _lin([(1.0, a[0]), (e1, a[1]), (e3, c[1])], [(e2, b[1])])
        d2 = _lin([(e1, a[2]), (e3, c[2])], [(1.0, b[0]), (e2, b[2])])
        d3 = _lin([(e1, a[3]), (1.0, c[0]), (e3, c[3])], [(e2, b[3])])
        p[k] = (value, d1, d2, d3)
    return p


def trace_power(m: int, I1, I2, I3):
    """tr C^m for an integer m != 0 from (I1, I2, I3), with its partials (value, d/dI1, d/dI2, d/dI3).

    Negative m uses C^-1, whose invariants are (I2/I3, I1/I3, 1/I3) (tr C^-1 = I2/I3,
    tr C^-2 = (I2^2 - 2 I1 I3)/I3^2, ...), and the chain rule back to (I1, I2, I3).
    """
    return trace_powers((m,), I1, I2, I3)[m]


def trace_powers(ms, I1, I2, I3) -> dict:
    """{m: trace_power(m, ...)} for several non-zero integers m, sharing one recurrence per sign
    (tr C^11 is on the way to tr C^12)."""
    if any(m == 0 for m in ms):
        raise ValueError("m must be a non-zero integer")
    out = {}
    pos = [m for m in ms if m > 0]
    if pos:
        p = _all_power_sums(max(pos), I1, I2, I3)
        out.update({m: p[m] for m in pos})
    neg = [-m for m in ms if m < 0]
    if neg:
        r = 1.0 / I3
        f1, f2, f3 = I2 * r, I1 * r, r
        p = _all_power_sums(max(neg), f1, f2, f3)
        for m in neg:
            value, q1, q2, q3 = p[m]
            out[-m] = (value, _lin([(q2, r)]), _lin([(q1, r)]), -(_lin([(q1, f1), (q2, f2), (q3, f3)]) * r))
    return out


# --------------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ParameterSpec:
    """One row of a law's parameter table."""

    name: str
    unit: str
    default: float
    low: float
    high: float
    doc: str
    even_integer: bool = False  # structural: a literal of the generated code (alpha)


def parameter(default, unit: str, low: float, high: float, doc: str, *, even_integer: bool = False):
    """Declare a law parameter once: its default, unit, closed range [low, high] and meaning."""
    return field(default=default, metadata={"unit": unit, "low": low, "high": high, "doc": doc,
                                            "even_integer": even_integer})


def _broadcast(value, like):
    return np.broadcast_to(np.asarray(value, dtype=float), np.shape(like))


@dataclass(frozen=True)
class Law:
    """Base of the laws: parameter table, validation, derived moduli, stresses, uniaxial solutions.

    A law implements ``energy(I1, I2, J)`` and ``derivatives(I1, I2, J) -> (W_1, W_2, W_J)``;
    inputs are arrays of one shape (or floats / traced scalars), outputs the same shape (a constant
    derivative may be returned as a float). Laws with ``uses_I2`` False ignore I2 (may be None).
    """

    name: ClassVar[str] = ""

    E: float = parameter(PAPER_FOAM.E, "Pa", 1.0, 1e11, "Young's modulus at small strain")
    nu: float = parameter(PAPER_FOAM.nu, "1", 0.0, 0.495, "Poisson's ratio at small strain")

    def __post_init__(self):
        for f in fields(self):
            meta = f.metadata
            if not meta:
                continue
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{self.name}.{f.name} must be a finite number, got {value!r}")
            if not meta["low"] <= value <= meta["high"]:
                raise ValueError(f"{self.name}.{f.name} = {value!r} is outside [{meta['low']}, {meta['high']}] "
                                 f"{meta['unit']}")
            if meta["even_integer"] and (value != int(value) or int(value) % 2):
                raise ValueError(f"{self.name}.{f.name} must be an even integer, got {value!r}")

    # ---- table ---------------------------------------------------------------------------------
    @classmethod
    def parameter_table(cls) -> tuple[ParameterSpec, ...]:
        """The declared parameters: name, unit, default, range, doc."""
        return tuple(ParameterSpec(f.name, f.metadata["unit"], f.default, f.metadata["low"],
                                   f.metadata["high"], f.metadata["doc"], f.metadata["even_integer"])
                     for f in fields(cls) if f.metadata)

    def parameters(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.metadata}

    # ---- small-strain moduli ---------------------------------------------------------------------
    @property
    def mu(self) -> float:
        """Initial shear modulus, Pa."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def lame(self) -> float:
        """Initial Lame constant lambda, Pa."""
        return self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))

    @property
    def bulk(self) -> float:
        """Initial bulk modulus K, Pa."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu))

    uses_I2: ClassVar[bool] = True

    # ---- to implement ----------------------------------------------------------------------------
    def energy(self, I1, I2, J):  # pragma: no cover - abstract
        raise NotImplementedError

    def derivatives(self, I1, I2, J):  # pragma: no cover - abstract
        raise NotImplementedError

    # ---- derived -------------------------------------------------------------------------------
    def hessian(self, I1, I2, J) -> np.ndarray:
        """(..., 3, 3) second derivatives of W in (I1, I2, J), exact (forward mode over
        ``derivatives``). Rows/columns without I2 dependence are zero."""
        I1, I2, J = np.broadcast_arrays(np.asarray(I1, float), np.asarray(I2 if I2 is not None else 3.0, float),
                                        np.asarray(J, float))
        H = np.zeros(I1.shape + (3, 3))
        for k in range(3):
            args = [_Dual(v, 1.0 if i == k else 0.0) for i, v in enumerate((I1, I2, J))]
            out = self.derivatives(*args)
            for i, o in enumerate(out):
                H[..., i, k] = o.d if isinstance(o, _Dual) else 0.0
        return 0.5 * (H + np.swapaxes(H, -1, -2))

    def first_piola(self, F) -> np.ndarray:
        """(..., 3, 3) first Piola-Kirchhoff stress P = dW/dF, Pa, for deformation gradients F (..., 3, 3):
        P = 2 F (W_1 I + W_2 (I1 I - C)) + W_J J F^-T."""
        F = np.asarray(F, float)
        C = np.swapaxes(F, -1, -2) @ F
        I1 = np.trace(C, axis1=-2, axis2=-1)
        I2 = 0.5 * (I1**2 - np.einsum("...ij,...ji->...", C, C))
        J = np.linalg.det(F)
        W1, W2, WJ = (_broadcast(w, I1) for w in self.derivatives(I1, I2, J))
        eye = np.eye(3)
        S = 2.0 * (W1[..., None, None] * eye + W2[..., None, None] * (I1[..., None, None] * eye - C))
        return F @ S + (WJ * J)[..., None, None] * np.swapaxes(np.linalg.inv(F), -1, -2)

    def principal_kirchhoff(self, l1, l2, l3):
        """Principal Kirchhoff stresses (tau_1, tau_2, tau_3), Pa, for principal stretches (arrays):
        tau_i = 2 W_1 l_i^2 + 2 W_2 (I1 l_i^2 - l_i^4) + J W_J."""
        b = [np.asarray(l, float) ** 2 for l in (l1, l2, l3)]
        I1 = b[0] + b[1] + b[2]
        I2 = b[0] * b[1] + b[1] * b[2] + b[0] * b[2]
        J = np.asarray(l1, float) * l2 * l3
        W1, W2, WJ = (_broadcast(w, I1) for w in self.derivatives(I1, I2, J))
        return tuple(2.0 * W1 * bi + 2.0 * W2 * (I1 * bi - bi * bi) + J * WJ for bi in b)

    def uniaxial(self, stretch) -> tuple[np.ndarray, np.ndarray]:
        """Homogeneous uniaxial stress at axial stretches ``stretch`` (array, > 0): returns the nominal
        stress P (force / rest area, Pa, negative in compression) and the lateral stretch.

        Generic: the lateral stretch t solves tau_2(lambda, t, t) = 0 (bisection on ln t, to machine
        precision; tau_2 increases with t for a stable law); P = tau_1 / lambda."""
        lam = np.asarray(stretch, float)
        if np.any(lam <= 0):
            raise ValueError("stretches must be positive")

        def lateral(u):
            t = np.exp(u)
            return self.principal_kirchhoff(lam, t, t)[1]

        span = np.abs(np.log(lam)) + 0.1
        lo, hi = -span, span.copy()
        for _ in range(8):  # widen until bracketed
            bad_lo, bad_hi = lateral(lo) > 0, lateral(hi) < 0
            if not (bad_lo.any() or bad_hi.any()):
                break
            lo = np.where(bad_lo, 2 * lo, lo)
            hi = np.where(bad_hi, 2 * hi, hi)
        else:
            raise RuntimeError(f"{self.name}: no lateral stretch with zero lateral stress was bracketed")
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            pos = lateral(mid) > 0
            hi = np.where(pos, mid, hi)
            lo = np.where(pos, lo, mid)
        t = np.exp(0.5 * (lo + hi))
        tau1 = self.principal_kirchhoff(lam, t, t)[0]
        return tau1 / lam, t

    def nominal_stress(self, strain) -> np.ndarray:
        """Uniaxial nominal stress (Pa) at nominal strains ``strain`` = lambda - 1 (negative: compression)."""
        return self.uniaxial(1.0 + np.asarray(strain, float))[0]

    def derivative_flops(self) -> Counter:
        """Operations of ``derivatives`` per tetrahedron (the law's share of the generated code)."""
        tally = Counter()
        I1, I2, J = (OpCounter(v, tally) for v in (3.1, 3.05, 0.97))
        self.derivatives(I1, I2 if self.uses_I2 else None, J)
        return tally


# --------------------------------------------------------------------------------------------------
# The laws
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NeoHookean(Law):
    """Compressible neo-Hookean: W = mu/2 (I1 - 3) - mu ln J + lam/2 (ln J)^2 (Bonet & Wood 2008, ch. 6).

    W_1 = mu/2 (a constant: the I1 part of the body is a network of zero-rest-length linear springs),
    W_2 = 0, W_J = (lam ln J - mu)/J. 4 operations per tetrahedron (a log)."""

    name: ClassVar[str] = "neo_hookean"
    uses_I2: ClassVar[bool] = False

    def energy(self, I1, I2, J):
        lnJ = log(J)
        return 0.5 * self.mu * (I1 - 3.0) - self.mu * lnJ + 0.5 * self.lame * lnJ * lnJ

    def derivatives(self, I1, I2, J):
        return 0.5 * self.mu, 0.0, (self.lame * log(J) - self.mu) / J


@dataclass(frozen=True)
class Hyperfoam(Law):
    """Storakers / Ogden-Hill foam (Abaqus HYPERFOAM) with even-integer exponents, one or two terms.

    W = sum_k 2 mu_k/alpha_k^2 [tr C^(alpha_k/2) - 3 + (J^(-alpha_k beta) - 1)/beta], beta = nu/(1-2nu)
    (beta = 0: the bracket's last term is -alpha_k ln J). Terms: (alpha, (1 - frac2) mu0) and, when
    alpha2 != 0, (alpha2, frac2 mu0); mu0 = E/(2(1+nu)) = sum mu_k. alpha >= 2 (tension stiffens);
    alpha2 may be negative (compression stiffening, Mooney-Rivlin's I2). alpha and alpha2 are structural
    (literals of the generated code: they set the length of the Newton-identity recurrence); E, nu,
    frac2 can be run-time parameters. W_J has no 1/beta, so the generated forces are branch-free for
    every nu in [0, 0.495]; only the energy value needs the beta = 0 limit.
    """

    name: ClassVar[str] = "hyperfoam"

    alpha: float = parameter(2, "1", 2, 32, "exponent of the first term (even integer >= 2: it makes tension "
                             "stiffen)", even_integer=True)
    alpha2: float = parameter(0, "1", -32, 32, "exponent of the second term (even integer; 0: no second term)",
                              even_integer=True)
    frac2: float = parameter(0.0, "1", 0.0, 0.99, "fraction of the initial shear modulus carried by the second "
                             "term (the first term keeps at least 1 %)")

    def __post_init__(self):
        super().__post_init__()
        if self.alpha2 == 0 and self.frac2 != 0:
            raise ValueError("hyperfoam.frac2 > 0 needs a second term (alpha2 != 0)")

    @property
    def beta(self) -> float:
        return self.nu / (1.0 - 2.0 * self.nu)

    def terms(self) -> list[tuple[int, float]]:
        """[(alpha_k, mu_k)] of the non-empty terms."""
        out = [(int(self.alpha), (1.0 - self.frac2) * self.mu)]
        if self.alpha2 != 0 and self.frac2 > 0.0:
            out.append((int(self.alpha2), self.frac2 * self.mu))
        return out

    @property
    def uses_I2(self) -> bool:  # type: ignore[override]
        return any(a != 2 for a, _ in self.terms())

    def energy(self, I1, I2, J):
        beta, W = self.beta, 0.0
        lnJ = np.log(J)
        for alpha, mu in self.terms():
            p = trace_power(alpha // 2, I1, I2, J * J)[0]
            vol = np.expm1(-alpha * beta * lnJ) / beta if beta > 0 else -alpha * lnJ
            W = W + 2.0 * mu / alpha**2 * (p - 3.0 + vol)
        return W

    def derivatives(self, I1, I2, J):
        beta = self.beta
        I3 = J * J
        W1, W2, WJ3, WJv = [], [], [], []
        traces = trace_powers([alpha // 2 for alpha, _ in self.terms()], I1, I2, I3)
        for alpha, mu in self.terms():
            c = 2.0 * mu / alpha**2
            _, d1, d2, d3 = traces[alpha // 2]
            W1.append((c, d1))
            W2.append((c, d2))
            WJ3.append((c, d3))
            # d/dJ of c (J^(-alpha beta) - 1)/beta = -c alpha J^(-alpha beta) / J (no 1/beta)
            WJv.append((-c * alpha, J ** (-alpha * beta - 1.0)))
        W1, W2 = _lin(W1), _lin(W2)
        dI3 = _lin(WJ3)  # dW/dI3
        WJ = _lin(WJv + ([(2.0 * J, dI3)] if not _is_literal(dI3, 0.0) else []))
        return W1, W2, WJ

    def uniaxial(self, stretch):
        """Closed form: lateral stretch lambda^-nu, J = lambda^(1-2nu),
        P = sum_k 2 mu_k/alpha_k (lambda^(alpha_k - 1) - J^(-alpha_k beta)/lambda)."""
        lam = np.asarray(stretch, float)
        if np.any(lam <= 0):
            raise ValueError("stretches must be positive")
        J = lam ** (1.0 - 2.0 * self.nu)
        P = 0.0
        for alpha, mu in self.terms():
            P = P + 2.0 * mu / alpha * (lam ** (alpha - 1.0) - J ** (-alpha * self.beta) / lam)
        return np.asarray(P + 0.0 * lam), lam ** (-self.nu)


@dataclass(frozen=True)
class Yeoh(Law):
    """Yeoh in the isochoric invariant with a Simo-Taylor volumetric term:
    W = C10 [x + c2 x^2 + c3 x^3] + K/4 (J^2 - 1 - 2 ln J), x = J^(-2/3) I1 - 3, C10 = mu/2.

    (c2, c3) = (C20/C10, C30/C10) of a published Yeoh set; mu = 2 C10 gives E = 2 mu (1 + nu).
    W_1 = C10 (1 + 2 c2 x + 3 c3 x^2) J^(-2/3), W_2 = 0,
    W_J = -2/3 C10 (1 + 2 c2 x + 3 c3 x^2) (x + 3)/J + K/2 (J - 1/J)."""

    name: ClassVar[str] = "yeoh"
    uses_I2: ClassVar[bool] = False

    c2: float = parameter(0.0, "1", -1.0, 100.0, "C20/C10, second Yeoh coefficient relative to the first")
    c3: float = parameter(0.0, "1", 0.0, 100.0, "C30/C10, third Yeoh coefficient relative to the first")

    @classmethod
    def from_coefficients(cls, C10: float, C20: float = 0.0, C30: float = 0.0, nu: float = 0.49) -> "Yeoh":
        """The law of a published Yeoh set (C10, C20, C30 in Pa) with Poisson's ratio nu."""
        mu = 2.0 * C10
        return cls(E=2.0 * mu * (1.0 + nu), nu=nu, c2=C20 / C10, c3=C30 / C10)

    def energy(self, I1, I2, J):
        C10 = 0.5 * self.mu
        x = J ** (-2.0 / 3.0) * I1 - 3.0
        return C10 * x * (1.0 + x * (self.c2 + self.c3 * x)) + 0.25 * self.bulk * (J * J - 1.0 - 2.0 * log(J))

    def derivatives(self, I1, I2, J):
        C10 = 0.5 * self.mu
        Jm = J ** (-2.0 / 3.0)
        Ib = I1 * Jm
        x = Ib - 3.0
        Wb = C10 + x * (2.0 * C10 * self.c2 + (3.0 * C10 * self.c3) * x)  # dW/dIb, Horner
        W1 = Wb * Jm
        WJ = (-2.0 / 3.0) * Wb * Ib / J + (0.5 * self.bulk) * (J - 1.0 / J)
        return W1, 0.0, WJ


LAWS: dict[str, type[Law]] = {cls.name: cls for cls in (NeoHookean, Hyperfoam, Yeoh)}


DEFAULT_LAW = "neo_hookean"


def make_law(name: str, **params) -> Law:
    """The law ``name`` ('neo_hookean', 'hyperfoam', 'yeoh') with the given parameters (SI).
    ValueError naming the parameter when one is unknown to the law or out of its range."""
    try:
        cls = LAWS[name]
    except KeyError:
        raise ValueError(f"unknown law {name!r}; known: {', '.join(LAWS)}") from None
    known = {p.name for p in cls.parameter_table()}
    for key in params:
        if key not in known:
            raise ValueError(f"{key} is not a parameter of the {name} law (it has {', '.join(sorted(known))})")
    return cls(**params)


def shape_parameters() -> dict[str, ParameterSpec]:
    """Every law's parameters besides E and nu (name -> spec; a name means the same in every law)."""
    out: dict[str, ParameterSpec] = {}
    base = {p.name for p in Law.parameter_table()}
    for cls in LAWS.values():
        for p in cls.parameter_table():
            if p.name not in base:
                out.setdefault(p.name, p)
    return out


#: how a law is written in a material.yaml (``softgrasp identify`` writes it, scenarios read it):
#: ``law`` (its name), ``E_Pa``, ``nu`` and the law's shape parameters by name
MATERIAL_KEYS = {"law": "law", "E": "E_Pa", "nu": "nu"}


def law_document(law: Law) -> dict:
    """The material-file entries of ``law`` (plain floats, exponents as integers)."""
    doc = {"law": law.name, "E_Pa": float(law.E), "nu": float(law.nu)}
    for p in law.parameter_table():
        if p.name not in ("E", "nu"):
            value = getattr(law, p.name)
            doc[p.name] = int(value) if p.even_integer else float(value)
    return doc


def law_from_document(doc: dict) -> Law:
    """The law of a material-file mapping (see :func:`law_document`); a file without ``law`` is the
    default law. ValueError with the key when an entry is missing, unknown or out of range."""
    if "beta" in doc and "law" not in doc:
        raise ValueError("beta is the cubic edge hardening of the old mass-spring body, which this version no longer "
                         "has: identify the material again (softgrasp identify writes law, E_Pa, nu and the law's "
                         "shape parameters)")
    name = doc.get("law", DEFAULT_LAW)
    if name not in LAWS:
        raise ValueError(f"law: unknown law {name!r}; known: {', '.join(LAWS)}")
    if "E_Pa" not in doc:
        raise ValueError("E_Pa is missing")
    params = {"E": doc["E_Pa"]}
    if "nu" in doc:
        params["nu"] = doc["nu"]
    for p in LAWS[name].parameter_table():
        if p.name not in ("E", "nu") and p.name in doc:
            params[p.name] = doc[p.name]
    return make_law(name, **{k: _number(v) for k, v in params.items()})


def _number(value):
    """YAML 1.1 reads ``3.5e6`` (no dot before the exponent sign) as a string: take it as the number it is."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


# --------------------------------------------------------------------------------------------------
# Fitting the family to a uniaxial curve
# --------------------------------------------------------------------------------------------------


def r_squared(model, data) -> float:
    data = np.asarray(data, float)
    return float(1.0 - np.sum((np.asarray(model) - data) ** 2) / np.sum((data - data.mean()) ** 2))


def fit_hyperfoam(stretch, stress, *, alphas=tuple(range(2, 34, 2)),
                  second=(0, -2, -4, -6, -8, -12, -16, 4, 8, 12, 16, 20, 24, 28, 32),
                  nu_bounds: tuple[float, float] = (0.0, 0.495), n_nu: int = 34):
    """Least-squares fit of the hyperfoam family to a uniaxial nominal-stress curve.

    ``stretch`` (n,) axial stretches, ``stress`` (n,) nominal stresses (Pa). For every pair of
    exponents (alpha, alpha2) (alpha2 = 0: one term) and a Poisson's ratio nu, the closed-form P is
    linear in the term moduli (mu_1, mu_2), which scipy.optimize.nnls fits (non-negative); nu is
    searched on a grid over ``nu_bounds`` and refined with scipy.optimize.minimize_scalar (variable
    projection). A compression curve alone barely determines nu: give near-incompressible bounds
    for rubbers (their data are incompressible), measured lateral strains otherwise.
    Returns (law, R^2) of the best fit; candidates outside the law's ranges are skipped.
    """
    from scipy.optimize import minimize_scalar, nnls

    lam = np.asarray(stretch, float)
    P = np.asarray(stress, float)

    def basis(alpha, nu):
        J = lam ** (1.0 - 2.0 * nu)
        return 2.0 / alpha * (lam ** (alpha - 1.0) - J ** (-alpha * nu / (1.0 - 2.0 * nu)) / lam)

    def solve(a1, a2, nu):
        A = np.stack([basis(a1, nu)] + ([basis(a2, nu)] if a2 else []), axis=1)
        if not np.all(np.isfinite(A)):
            return np.inf, None
        mus, rnorm = nnls(A, P)
        return rnorm**2, mus

    nus = np.linspace(nu_bounds[0], nu_bounds[1], n_nu)
    best = (None, -np.inf)
    for a1 in alphas:
        for a2 in second:
            if a2 == a1 or 0 < a2 < a1:
                continue
            with np.errstate(over="ignore", invalid="ignore"):
                rss = np.array([solve(a1, a2, nu)[0] for nu in nus])
                i = int(np.argmin(rss))
                nu = float(nus[i])
                ref = minimize_scalar(lambda v: solve(a1, a2, v)[0], method="bounded",
                                      bounds=(float(nus[max(i - 1, 0)]), float(nus[min(i + 1, n_nu - 1)])),
                                      options={"xatol": 1e-7})
                if ref.success and ref.fun < rss[i]:
                    nu = float(ref.x)
                _, mus = solve(a1, a2, nu)
            if mus is None or mus.sum() <= 0:
                continue
            frac = float(mus[1] / mus.sum()) if a2 else 0.0
            try:
                law = Hyperfoam(E=2.0 * (1.0 + nu) * float(mus.sum()), nu=nu, alpha=a1,
                                alpha2=a2 if frac > 0 else 0, frac2=frac)
            except ValueError:
                continue
            r2 = r_squared(law.uniaxial(lam)[0], P)
            if r2 > best[1]:
                best = (law, r2)
    return best
