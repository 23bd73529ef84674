"""Identification of the body law (:mod:`orchestrator.model.material`) from compression tests.

The measured nominal stress-strain curves of one or more tests (repeats, fitted jointly) are fitted
over the whole loading branch by the laws of the family -- neo-Hookean (E, nu), Yeoh (E, nu, c2, c3),
hyperfoam (E, nu, frac2 and the structural exponents alpha, alpha2) -- with
:func:`scipy.optimize.least_squares`; the laws are compared by AIC.

What the model of a test is
    ``frictionless`` platens (default): the homogeneous uniaxial state is an exact solution of the
    meshed specimen between frictionless platens (the linear tetrahedra represent every affine
    deformation exactly), so the CompressionTest FMU's static response *is* the law's closed-form
    uniaxial nominal stress ``law.uniaxial`` (checked by the numpy mirror, tests/test_material_law.py,
    and on the generated FMUs, tests/test_body_law.py). No simulation is needed in the loop.
    ``bonded`` platens: the faces stick to the platens and the specimen barrels; the model is the
    static compression of the same gmsh mesh the FMU is built from
    (:func:`orchestrator.model.tet_network.compress`, Newton, a few hundred ms per curve). Its
    stress is sampled at the load steps as the ratio to the homogeneous stress (smooth: 1.0-2.1 from
    a squat rubber's small strain to 60 %), interpolated (PCHIP) and multiplied by the exact
    homogeneous stress at the measured strains. The hyperfoam exponents are chosen on the
    homogeneous model corrected by that ratio, the continuous parameters by least squares on the
    bonded model itself (finite differences).

What is estimated
    E always (unless fixed); nu when a lateral-strain column is given (else nu as given by --nu,
    default the law's default); the law's shape parameters (c2, c3; frac2). Every law is linear in E
    at fixed other parameters (W scales with E), so the E column of the Jacobian is analytic and
    curves are cached per the other parameters. Hyperfoam's exponents are structural even integers
    (literals of the generated FMU): every pair (alpha in 2..32, alpha2 in -32..32, 0 = one term) is
    screened by variable projection (non-negative least squares in the two term moduli, a grid in nu
    when nu is free), the best pairs refined by least squares, and the pair with the lowest AIC
    kept. Exponents counted as parameters in AIC (one per searched exponent).

Statistics (as before)
    Residuals: stress in Pa; with a lateral column the two blocks are weighted by their residual
    SDs (re-estimated after a first fit). Covariance ``s^2 (J^T J)^-1`` with ``s^2 = SSR / (n - p)``
    (pseudo-inverse, so a singular direction gives an infinite standard error), 95 % intervals with
    Student's t. They assume independent residuals; residuals of real curves are correlated (model
    error), so the intervals are optimistic there. A parameter is flagged not identifiable when its
    standard error exceeds half its scale (|estimate|, at least :data:`SCALE`) or when the
    column-normalised Jacobian has a condition number above 1e3 (parameters trade off).
    AIC = sum over blocks n_b ln(SSR_b / n_b) + 2 k, k = free parameters + searched exponents.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from ..errors import InputError, SoftGraspError
from ..model.material import LAWS, Hyperfoam, Law, make_law
from .lab_files import CompressionTest, Specimen

PLATENS = ("frictionless", "bonded")
LAW_ORDER = ("neo_hookean", "yeoh", "hyperfoam")
SMALL_STRAIN = 0.02     # E0 = slope of stress vs strain below this strain (start value and scale of E)
E_RANGE = 100.0         # E is searched in [E0 / 100, 100 E0]
#: smallest scale of a parameter's standard error for the identifiability rule (E: relative)
SCALE = {"nu": 0.05, "frac2": 0.1, "c2": 1.0, "c3": 1.0}
REL_SE_LIMIT = 0.5
KAPPA_LIMIT = 1e3
NRMSE_LIMIT = 0.03      # a worse fit is reported as a model mismatch
#: hyperfoam exponents screened (the law's ranges); alpha2 = 0 is the one-term law
ALPHAS = tuple(range(2, 34, 2))
ALPHA2S = (0,) + tuple(range(-2, -34, -2)) + tuple(range(4, 34, 2))
NU_GRID = 34            # nu grid of the hyperfoam screening when nu is free
TOP_TWO_TERM, TOP_ONE_TERM = 5, 2   # screened pairs refined by least squares
BONDED_STEPS_PER_STRAIN = 40        # load steps of the bonded model per unit strain (60 %: 24 steps)
BONDED_FD = 1e-3                    # relative finite-difference step of the bonded model
MESH_NODES = 60                     # target nodes of the specimen mesh (bonded fit)
MAX_NFEV = 100                      # residual evaluations per least-squares solve (--max-nfev)


class FitError(SoftGraspError):
    """The model could not be evaluated at parameters the fit needs (a bonded specimen that does not converge)."""


# ----------------------------------------------------------------------------- data and models


def small_strain_modulus(tests: Sequence[CompressionTest], limit: float = SMALL_STRAIN) -> tuple[float, float, int]:
    """E0, the scale and start of E: the least-squares slope through the origin of stress vs strain
    below ``limit`` strain (all tests together), when at least 5 points lie there and the slope is
    positive and determined to 30 %; else (noisy or sparse toes: a stiffening rubber's small-strain
    stress can be below the load cell's noise) the modulus of a neo-Hookean (nu 0.39) fitted to the
    whole curve. Returns (E0 Pa, strain range used, number of points)."""
    strain = np.concatenate([t.strain for t in tests])
    stress = np.concatenate([t.stress for t in tests])
    sel = (strain > 0) & (strain <= limit)
    if sel.sum() >= 5:
        x, y = strain[sel], stress[sel]
        E0 = float(np.dot(x, y) / np.dot(x, x))
        r = y - E0 * x
        se = math.sqrt(float(r @ r) / (len(x) - 1) / float(np.dot(x, x)))
        if E0 > 0 and math.isfinite(E0) and se < 0.3 * E0:
            return E0, float(x.max()), int(sel.sum())
    pos = strain > 0
    if not pos.any():
        raise InputError("no points with positive strain to estimate the small-strain modulus")
    u, _ = homogeneous(make_law("neo_hookean", E=1.0), strain[pos])
    E0 = float(np.dot(u, stress[pos]) / np.dot(u, u))
    if not (E0 > 0 and math.isfinite(E0)):
        raise InputError(f"the stress does not grow with compression (best modulus {E0:.4g} Pa, not positive): "
                         "check the force column and its sign")
    return E0, float(strain[pos].max()), int(pos.sum())


def homogeneous(law: Law, strain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The law's homogeneous uniaxial compression at nominal strains ``strain`` (compression
    positive): (nominal stress, Pa, positive in compression; lateral strain, expansion positive)."""
    P, t = law.uniaxial(1.0 - np.asarray(strain, float))
    return -P, t - 1.0


class HomogeneousModel:
    """Frictionless platens: the law's exact homogeneous uniaxial response (see the module docstring)."""

    platens = "frictionless"

    def __init__(self):
        self.evaluations = 0
        self.seconds = 0.0

    def curves(self, law: Law, tests: Sequence[CompressionTest]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per test: (stress, lateral strain) at its strains."""
        t0 = _time.perf_counter()
        strain = np.concatenate([t.strain for t in tests])
        s, lat = homogeneous(law, strain)
        self.evaluations += 1
        self.seconds += _time.perf_counter() - t0
        return _split(tests, s, lat)

    def at(self, law: Law, specimen: Specimen, strain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return homogeneous(law, strain)


class BondedModel:
    """Bonded platens: static compression of the meshed specimen (one gmsh mesh per specimen
    geometry, the CompressionTest FMU's), sampled as its ratio to the homogeneous stress."""

    platens = "bonded"

    def __init__(self, tests: Sequence[CompressionTest], mesh_nodes: int = MESH_NODES):
        from ..fmu.library import compression_specimen
        from ..model.tet_network import TetNetwork

        self.mesh_nodes = mesh_nodes
        self.nets, self.max_strain, self.meshes = {}, {}, {}
        for t in tests:
            spec = t.specimen
            if spec not in self.nets:
                mesh = compression_specimen(spec.shape, spec.width, spec.height, target_nodes=mesh_nodes, bonded=True)
                self.nets[spec] = TetNetwork.from_arrays(mesh.nodes, mesh.tets)
                self.meshes[spec] = (len(mesh.nodes), len(mesh.tets))
            self.max_strain[spec] = max(self.max_strain.get(spec, 0.0), float(np.max(t.strain)))
        self.evaluations = 0
        self.seconds = 0.0
        self._cache: dict = {}

    def samples(self, law: Law, specimen: Specimen):
        """(strain, stress ratio to homogeneous, lateral strain) at the load steps of one compression."""
        from ..model.tet_network import compress

        key = (law, specimen)
        if key not in self._cache:
            e_max = self.max_strain[specimen]
            t0 = _time.perf_counter()
            try:
                res = compress(self.nets[specimen], law, strain=e_max,
                               steps=max(8, math.ceil(BONDED_STEPS_PER_STRAIN * e_max)), bonded=True)
            except RuntimeError as exc:
                raise FitError(f"the bonded specimen ({specimen.describe()}) does not converge with {_describe(law)}: "
                               f"{exc}; fit with --platens frictionless or lower --max-strain") from None
            self.evaluations += 1
            self.seconds += _time.perf_counter() - t0
            e = 1.0 - res.stretch
            hom = -law.uniaxial(res.stretch)[0]
            self._cache[key] = (e, -res.stress / hom, res.lateral_stretch - 1.0)
            if len(self._cache) > 256:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[key]

    def at(self, law: Law, specimen: Specimen, strain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.interpolate import PchipInterpolator

        strain = np.asarray(strain, float)
        e, ratio, lat = self.samples(law, specimen)
        x = np.clip(strain, e[0], e[-1])
        s_hom, _ = homogeneous(law, strain)
        ratio_at = PchipInterpolator(e, ratio)(x) if len(e) > 1 else np.full_like(strain, ratio[0])
        lat_at = PchipInterpolator(np.r_[0.0, e], np.r_[0.0, lat])(np.clip(strain, 0.0, e[-1]))
        return s_hom * ratio_at, lat_at

    def curves(self, law: Law, tests: Sequence[CompressionTest]) -> list[tuple[np.ndarray, np.ndarray]]:
        return [self.at(law, t.specimen, t.strain) for t in tests]

    def ratio_model(self, law: Law, tests: Sequence[CompressionTest]) -> "RatioModel":
        """The homogeneous model times this model's stress ratio at ``law`` (held fixed)."""
        ratios = []
        for t in tests:
            from scipy.interpolate import PchipInterpolator

            e, ratio, lat = self.samples(law, t.specimen)
            x = np.clip(t.strain, e[0], e[-1])
            lat_hom = homogeneous(law, t.strain)[1]
            lat_b = PchipInterpolator(np.r_[0.0, e], np.r_[0.0, lat])(np.clip(t.strain, 0.0, e[-1]))
            ratios.append((PchipInterpolator(e, ratio)(x), lat_b - lat_hom))
        return RatioModel(ratios)


class RatioModel(HomogeneousModel):
    """The homogeneous model with a fixed per-point stress ratio and lateral offset (a cheap stand-in
    for the bonded model near a parameter set)."""

    platens = "bonded (ratio held)"

    def __init__(self, ratios: list[tuple[np.ndarray, np.ndarray]]):
        super().__init__()
        self.ratios = ratios

    def curves(self, law, tests):
        out = super().curves(law, tests)
        return [(s * r, lat + dl) for (s, lat), (r, dl) in zip(out, self.ratios)]


def _split(tests, s, lat):
    out, i = [], 0
    for t in tests:
        out.append((s[i:i + t.n], lat[i:i + t.n]))
        i += t.n
    return out


# ----------------------------------------------------------------------------- one law's parameter space


@dataclass
class Space:
    """A law with its structural exponents set: which continuous parameters are free, which fixed."""

    name: str
    structural: dict[str, int]
    free: list[str]                 # continuous, "E" first when free
    fixed: dict[str, float]         # continuous, SI
    searched: int = 0               # exponents chosen by the search (counted in AIC)

    def law(self, values: Mapping[str, float]) -> Law:
        return make_law(self.name, **{**self.fixed, **self.structural, **values})

    @property
    def k(self) -> int:
        return len(self.free) + self.searched

    def label(self) -> str:
        if self.name != "hyperfoam":
            return self.name
        a, a2 = self.structural["alpha"], self.structural.get("alpha2", 0)
        return f"hyperfoam ({a}, {a2})" if a2 else f"hyperfoam ({a})"


def _describe(law: Law) -> str:
    return law.name + " " + ", ".join(f"{k}={v:.6g}" for k, v in law.parameters().items())


def _table(name: str) -> dict:
    return {p.name: p for p in LAWS[name].parameter_table()}


class Problem:
    """The data of one identification (stress of every test, lateral strain of the tests that have
    it) and a model; residuals, Jacobians and the block weights."""

    def __init__(self, tests: Sequence[CompressionTest], model, E0: float, max_nfev: int | None = None):
        self.max_nfev = MAX_NFEV if max_nfev is None else int(max_nfev)
        self.tests = list(tests)
        self.model = model
        self.E0 = E0
        self.y = np.concatenate([t.stress for t in tests])
        self.lat_tests = [i for i, t in enumerate(tests) if t.lateral is not None]
        self.y_l = (np.concatenate([tests[i].lateral for i in self.lat_tests]) if self.lat_tests else np.zeros(0))
        self.n_s, self.n_l = len(self.y), len(self.y_l)
        self.sigma = (1.0, max(float(np.ptp(self.y_l)), 1e-6) / max(float(np.ptp(self.y)), 1e-300)
                      if self.n_l else 1.0)
        self._cache: dict = {}

    # unit curves: stress at E = E0 (the model is linear in E) and lateral strain
    def unit(self, space: Space, theta: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        key = (space.name, tuple(sorted(space.structural.items())), tuple(sorted(space.fixed.items()) if "E" not in space.fixed else
                                                                         sorted((k, v) for k, v in space.fixed.items() if k != "E")),
               tuple(sorted(theta.items())), id(self.model))
        if key not in self._cache:
            fixed = {k: v for k, v in space.fixed.items() if k != "E"}
            law = make_law(space.name, **{**fixed, **space.structural, **theta, "E": self.E0})
            curves = self.model.curves(law, self.tests)
            s = np.concatenate([c[0] for c in curves])
            lat = np.concatenate([curves[i][1] for i in self.lat_tests]) if self.lat_tests else np.zeros(0)
            self._cache[key] = (s, lat)
            if len(self._cache) > 512:
                self._cache.pop(next(iter(self._cache)))
        return self._cache[key]

    def split(self, space: Space, x: np.ndarray) -> tuple[float, dict[str, float]]:
        """(E, the other free values) of a parameter vector (E scaled by E0)."""
        values = dict(zip(space.free, (float(v) for v in x)))
        E = values.pop("E") * self.E0 if "E" in values else float(space.fixed["E"])
        return E, values

    def values(self, space: Space, x: np.ndarray) -> dict[str, float]:
        E, theta = self.split(space, x)
        return {"E": E, **theta}

    def predict(self, space: Space, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        E, theta = self.split(space, x)
        s, lat = self.unit(space, theta)
        return s * (E / self.E0), lat

    def residuals(self, space: Space, x: np.ndarray) -> np.ndarray:
        s, lat = self.predict(space, x)
        return np.concatenate([(s - self.y) / self.sigma[0], (lat - self.y_l) / self.sigma[1]])

    def jacobian(self, space: Space, x: np.ndarray, rel_step: float, upper: np.ndarray) -> np.ndarray:
        """E column analytic, the others forward differences (steps ``rel_step`` x the parameter's scale)."""
        E, theta = self.split(space, x)
        u_s, u_l = self.unit(space, theta)
        cols = []
        for j, name in enumerate(space.free):
            if name == "E":
                cols.append(np.concatenate([u_s / self.sigma[0], np.zeros(self.n_l)]))
                continue
            h = rel_step * max(abs(x[j]), SCALE.get(name, 1.0))
            if x[j] + h > upper[j]:
                h = -h
            q = dict(theta)
            q[name] = float(x[j] + h)
            v_s, v_l = self.unit(space, q)
            cols.append(np.concatenate([(v_s - u_s) * (E / self.E0) / self.sigma[0], (v_l - u_l) / self.sigma[1]]) / h)
        return np.column_stack(cols) if cols else np.zeros((self.n_s + self.n_l, 0))

    def bounds(self, space: Space) -> tuple[np.ndarray, np.ndarray]:
        table = _table(space.name)
        lo, hi = [], []
        for name in space.free:
            p = table[name]
            if name == "E":
                lo.append(max(p.low, self.E0 / E_RANGE) / self.E0)
                hi.append(min(p.high, self.E0 * E_RANGE) / self.E0)
            else:
                lo.append(p.low)
                hi.append(p.high)
        return np.array(lo, float), np.array(hi, float)

    def blocks(self, space: Space, x: np.ndarray) -> tuple[float, float]:
        """Unweighted SSR of the stress (Pa^2) and lateral blocks."""
        s, lat = self.predict(space, x)
        return float(np.sum((s - self.y) ** 2)), float(np.sum((lat - self.y_l) ** 2))

    def aic(self, space: Space, x: np.ndarray) -> float:
        ssr_s, ssr_l = self.blocks(space, x)
        out = self.n_s * math.log(max(ssr_s, 1e-300) / self.n_s) + 2 * space.k
        if self.n_l:
            out += self.n_l * math.log(max(ssr_l, 1e-300) / self.n_l)
        return out

    def reweight(self, space: Space, x: np.ndarray) -> None:
        """Block weights from the residual SDs of a fit (lateral block only; stress stays in Pa)."""
        if not self.n_l:
            return
        ssr_s, ssr_l = self.blocks(space, x)
        rms_s = math.sqrt(ssr_s / self.n_s) or 1e-12 * float(np.ptp(self.y))
        rms_l = math.sqrt(ssr_l / self.n_l) or 1e-12 * max(float(np.ptp(self.y_l)), 1e-6)
        # stress block in Pa (sigma 1): the lateral block's SD in the same relative units
        self.sigma = (1.0, max(rms_l, 1e-9 * max(float(np.ptp(self.y_l)), 1e-3)) / max(rms_s, 1e-300))


# ----------------------------------------------------------------------------- least squares


@dataclass
class Solution:
    space: Space
    x: np.ndarray
    jac: np.ndarray
    cost: float
    nfev: int
    status: int
    message: str
    aic: float


def solve(problem: Problem, space: Space, x0: Sequence[float], *, rel_step: float = 1e-6, max_nfev: int | None = None,
          tol: float = 1e-10, progress: Callable[[str], None] | None = None, label: str = "") -> Solution:
    """Bounded least squares (trust region reflective) of one space from ``x0``; at most
    ``max_nfev`` residual evaluations (default: the problem's, :data:`MAX_NFEV`)."""
    from scipy.optimize import least_squares

    cap = problem.max_nfev if max_nfev is None else min(max_nfev, problem.max_nfev)

    lo, hi = problem.bounds(space)
    x0 = np.clip(np.asarray(x0, float), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    if not space.free:
        r = problem.residuals(space, x0)
        return Solution(space, x0, np.zeros((len(r), 0)), 0.5 * float(r @ r), 1, 0, "nothing free", problem.aic(space, x0))
    state = {"batch": 0, "evals": problem.model.evaluations, "t": _time.perf_counter()}

    def jac(x):
        J = problem.jacobian(space, x, rel_step, hi)
        if progress:
            state["batch"] += 1
            r = problem.residuals(space, x)
            used = problem.model.evaluations - state["evals"]
            progress(f"{label}batch {state['batch']}: " + ", ".join(f"{k}={v:.6g}" for k, v in problem.values(space, x).items())
                     + f", SSR={float(r @ r):.4g} ({used} model evaluations, {_time.perf_counter() - state['t']:.1f} s)")
        return J

    sol = least_squares(lambda x: problem.residuals(space, x), x0, jac=jac, bounds=(lo, hi), method="trf",
                        x_scale="jac", ftol=tol, xtol=tol, gtol=tol, max_nfev=cap)
    return Solution(space, sol.x, sol.jac, float(sol.cost), int(sol.nfev), int(sol.status), str(sol.message),
                    problem.aic(space, sol.x))


# ----------------------------------------------------------------------------- starts


def _start(problem: Problem, space: Space, guess: Mapping[str, float]) -> np.ndarray:
    """A parameter vector from named guesses (E in Pa), with E at its closed-form best value."""
    x = []
    for name in space.free:
        x.append(guess.get(name, problem.E0) / problem.E0 if name == "E" else guess.get(name, _table(space.name)[name].default))
    x = np.array(x, float)
    if "E" in space.free:
        i = space.free.index("E")
        lo, hi = problem.bounds(space)
        x = np.clip(x, lo, hi)
        _, theta = problem.split(space, x)
        u, _ = problem.unit(space, theta)
        x[i] = float(np.clip(np.dot(u, problem.y) / max(np.dot(u, u), 1e-300), lo[i], hi[i]))
    return x


def _yeoh_start(problem: Problem, nu: float) -> dict[str, float]:
    """Incompressible Yeoh by linear least squares: P = 2 (lam - lam^-2) (C10 + 2 C20 x + 3 C30 x^2),
    x = lam^2 + 2/lam - 3; then (E, c2, c3) clipped into the law's ranges."""
    strain = np.concatenate([t.strain for t in problem.tests])
    lam = 1.0 - strain
    x = lam ** 2 + 2.0 / lam - 3.0
    g = -2.0 * (lam - lam ** -2)
    A = np.column_stack([g, 2 * g * x, 3 * g * x ** 2])
    C, *_ = np.linalg.lstsq(A, problem.y, rcond=None)
    if not C[0] > 0:
        return {"E": problem.E0, "c2": 0.0, "c3": 0.0}
    mu = 2.0 * C[0]
    return {"E": 2.0 * mu * (1.0 + nu), "c2": float(np.clip(C[1] / C[0], -1.0, 100.0)),
            "c3": float(np.clip(C[2] / C[0], 0.0, 100.0))}


# ----------------------------------------------------------------------------- hyperfoam exponents


def _pairs(structural_fixed: Mapping[str, float]) -> list[tuple[int, int]]:
    a1s = [int(structural_fixed["alpha"])] if "alpha" in structural_fixed else list(ALPHAS)
    a2s = [int(structural_fixed["alpha2"])] if "alpha2" in structural_fixed else list(ALPHA2S)
    fixed_both = "alpha" in structural_fixed and "alpha2" in structural_fixed
    out = []
    for a1 in a1s:
        for a2 in a2s:
            if not fixed_both and (a2 == a1 or 0 < a2 < a1):
                continue
            out.append((a1, a2))
    return out


def screen_hyperfoam(problem: Problem, pairs: Sequence[tuple[int, int]], nu_fixed: float | None,
                     ratio: np.ndarray | None = None, lateral_offset: np.ndarray | None = None) -> list[dict]:
    """Variable projection over the exponent pairs: for each pair (and nu on a grid when free) the
    stress is linear in the term moduli (mu_1, mu_2) >= 0, solved by NNLS. Returns one entry per
    pair, best first: {alpha, alpha2, E, nu, frac2, score} (score: the weighted SSR)."""
    from scipy.optimize import nnls

    strain = np.concatenate([t.strain for t in problem.tests])
    lam = 1.0 - strain
    y = problem.y
    nus = np.array([nu_fixed]) if nu_fixed is not None else np.linspace(0.0, 0.495, NU_GRID)
    lat_idx = np.concatenate([np.arange(sum(t.n for t in problem.tests[:i]), sum(t.n for t in problem.tests[:i + 1]))
                              for i in problem.lat_tests]) if problem.lat_tests else np.zeros(0, int)
    basis: dict = {}

    def B(a, nu):
        key = (a, nu)
        if key not in basis:
            beta = nu / (1.0 - 2.0 * nu)
            J = lam ** (1.0 - 2.0 * nu)
            with np.errstate(over="ignore", invalid="ignore"):
                b = -2.0 / a * (lam ** (a - 1.0) - J ** (-a * beta) / lam)
            basis[key] = b * ratio if ratio is not None else b
        return basis[key]

    lat_ssr = {}
    for nu in nus:
        if problem.n_l:
            lat = lam[lat_idx] ** (-nu) - 1.0 + (lateral_offset if lateral_offset is not None else 0.0)
            lat_ssr[nu] = float(np.sum((lat - problem.y_l) ** 2)) / problem.sigma[1] ** 2
        else:
            lat_ssr[nu] = 0.0
    out = []
    for a1, a2 in pairs:
        best = None
        for nu in nus:
            cols = [B(a1, nu)] + ([B(a2, nu)] if a2 else [])
            A = np.column_stack(cols)
            if not np.all(np.isfinite(A)):
                continue
            mus, rnorm = nnls(A, y)
            if mus.sum() <= 0:
                continue
            frac = float(mus[1] / mus.sum()) if a2 else 0.0
            if frac > 0.99:      # the first term keeps 1 % of mu0: refit the total at frac2 = 0.99
                u = 0.01 * A[:, 0] + 0.99 * A[:, 1]
                m = float(np.dot(u, y) / np.dot(u, u))
                rnorm = float(np.linalg.norm(m * u - y))
                mus, frac = np.array([0.01 * m, 0.99 * m]), 0.99
            score = rnorm ** 2 + lat_ssr[nu]
            if best is None or score < best["score"]:
                best = {"alpha": a1, "alpha2": a2, "E": 2.0 * (1.0 + nu) * float(mus.sum()), "nu": float(nu),
                        "frac2": frac, "score": score}
        if best is not None:
            out.append(best)
    out.sort(key=lambda c: c["score"])
    return out


# ----------------------------------------------------------------------------- results


@dataclass
class LawFit:
    """The fit of one law: estimates, uncertainty, quality, AIC."""

    name: str
    label: str
    law: Law
    space: Space
    free: list[str]
    fixed: dict[str, float]
    structural: dict[str, int]
    estimates: dict[str, float]          # every parameter of the law (SI; exponents as integers)
    se: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    correlation: np.ndarray              # over ``free``
    condition_number: float
    identifiable: dict[str, bool]
    rmse: float                          # Pa
    nrmse: float
    r2: float
    lateral_rmse: float | None
    lateral_r2: float | None
    n_points: int
    dof: int
    residual_sd: float                   # Pa
    aic: float
    k: int
    per_test: list[dict]
    warnings: list[str]
    evaluations: int
    model_seconds: float
    seconds: float
    candidates: list[dict] = field(default_factory=list)   # hyperfoam: the refined exponent pairs

    def to_dict(self) -> dict:
        return {
            "law": self.name, "label": self.label, "estimates": _plain_values(self.estimates), "free": self.free,
            "fixed": self.fixed, "structural": self.structural,
            "standard_errors": {k: _finite(v) for k, v in self.se.items()},
            "ci95": {k: [_finite(a), _finite(b)] for k, (a, b) in self.ci95.items()},
            "identifiable": self.identifiable,
            "correlation": {"parameters": self.free, "matrix": [[_finite(v) for v in row] for row in self.correlation.tolist()]},
            "jacobian_condition_number": _finite(self.condition_number),
            "rmse_Pa": self.rmse, "nrmse": self.nrmse, "r2": self.r2,
            "lateral_rmse": self.lateral_rmse, "lateral_r2": self.lateral_r2,
            "n_points": self.n_points, "dof": self.dof, "residual_sd_Pa": self.residual_sd,
            "aic": self.aic, "aic_parameters": self.k, "per_test": self.per_test, "warnings": self.warnings,
            "model_evaluations": self.evaluations, "model_seconds": self.model_seconds, "seconds": self.seconds,
            "candidates": self.candidates,
        }


@dataclass
class IdentificationResult:
    """All laws fitted, the one chosen (lowest AIC) and how."""

    fits: dict[str, LawFit]
    best: str
    platens: str
    tests: list[CompressionTest] = field(repr=False)
    model: object = field(repr=False)
    E0: float = 0.0
    E0_strain: float = 0.0
    nu_source: str = ""
    mesh: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    wall_seconds: float = 0.0
    fmu_check: object = None

    @property
    def fit(self) -> LawFit:
        return self.fits[self.best]

    @property
    def law(self) -> Law:
        return self.fit.law

    @property
    def evaluations(self) -> int:
        return sum(f.evaluations for f in self.fits.values())

    def model_stress(self, test: CompressionTest, strain: np.ndarray | None = None, law: Law | None = None) -> np.ndarray:
        """The fitted model's nominal stress (Pa, compression positive) at ``strain`` (default: the test's)."""
        return self.model.at(law or self.law, test.specimen, test.strain if strain is None else strain)[0]

    def model_lateral(self, test: CompressionTest, strain: np.ndarray | None = None, law: Law | None = None) -> np.ndarray:
        return self.model.at(law or self.law, test.specimen, test.strain if strain is None else strain)[1]

    def aic_table(self) -> list[dict]:
        """One row per law, lowest AIC first: law, k, AIC, delta AIC, R^2, NRMSE."""
        rows = sorted(self.fits.values(), key=lambda f: f.aic)
        a0 = rows[0].aic
        return [{"law": f.label, "name": f.name, "k": f.k, "aic": f.aic, "delta_aic": f.aic - a0, "r2": f.r2,
                 "nrmse": f.nrmse} for f in rows]

    def to_dict(self) -> dict:
        out = {
            "chosen_law": self.best, "selection": "lowest AIC" if len(self.fits) > 1 else "the only law fitted",
            "platens": self.platens, "aic_table": self.aic_table(),
            "fits": {k: f.to_dict() for k, f in self.fits.items()},
            "small_strain_modulus_E0_Pa": self.E0, "E0_strain_limit": self.E0_strain,
            "nu_source": self.nu_source, "warnings": self.warnings,
            "model_evaluations": self.evaluations, "wall_seconds": self.wall_seconds,
            "model": ("homogeneous uniaxial stress of the law (exact for the meshed specimen between frictionless platens)"
                      if self.platens == "frictionless" else
                      "static compression of the meshed specimen between bonded platens (orchestrator.model.tet_network)"),
        }
        if self.mesh:
            out["mesh"] = self.mesh
        if self.fmu_check is not None:
            out["fmu_check"] = self.fmu_check.to_dict()
        return out


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _plain_values(d: Mapping[str, float]) -> dict:
    return {k: (int(v) if isinstance(v, (int, np.integer)) else float(v)) for k, v in d.items()}


def _t975(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof)) if dof > 0 else math.inf


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else "infinite"


def _uncertainty(problem: Problem, sol: Solution, est: dict[str, float], warnings: list[str], label: str):
    """Standard errors, 95 % intervals, correlation, condition number, identifiability (see the module docstring)."""
    space = sol.space
    free = space.free
    se, ci, ident = {}, {}, {}
    corr = np.zeros((len(free), len(free)))
    kappa = 1.0
    r = problem.residuals(space, sol.x)
    dof = len(r) - len(free)
    s2 = float(r @ r) / dof if dof > 0 else math.inf
    if not free:
        return se, ci, corr, kappa, ident, dof, s2
    scale_cols = np.array([problem.E0 if p == "E" else 1.0 for p in free])
    J = sol.jac / scale_cols                                  # d residual / d parameter (SI)
    norms = np.linalg.norm(J, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Jn = J / np.where(norms > 0, norms, 1.0)
        sv = np.linalg.svd(Jn, compute_uv=False)
        kappa = float(sv[0] / sv[-1]) if sv[-1] > 1e-14 * sv[0] else math.inf
        U, S, Vt = np.linalg.svd(J, full_matrices=False)
        tiny = S <= 1e-12 * S[0] if S.size and S[0] > 0 else np.ones_like(S, bool)
        Sinv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, S))
        cov = (Vt.T * Sinv ** 2) @ Vt * s2
        var = np.diag(cov).copy()
        var[np.any(np.abs(Vt[tiny]) > 1e-8, axis=0) if tiny.any() else np.zeros(len(free), bool)] = math.inf
        sd = np.sqrt(var)
        corr = cov / np.outer(sd, sd)
    tq = _t975(dof)
    lo, hi = problem.bounds(space)
    for i, name in enumerate(free):
        se[name] = float(sd[i])
        ci[name] = (est[name] - tq * se[name], est[name] + tq * se[name])
        scale = abs(est[name]) if name == "E" else max(abs(est[name]), SCALE.get(name, 1.0))
        rel = se[name] / scale
        ident[name] = bool(rel <= REL_SE_LIMIT) and kappa <= KAPPA_LIMIT
        if not rel <= REL_SE_LIMIT:
            warnings.append(f"{label}: {name} is not identifiable from these data: standard error {_fmt(se[name])} "
                            f"({rel * 100 if math.isfinite(rel) else math.inf:.3g} % of {scale:.4g}); hold it fixed "
                            f"(--fix {name}=VALUE) or test to larger strains")
        if np.isclose(sol.x[i], lo[i], rtol=1e-6, atol=1e-9) or np.isclose(sol.x[i], hi[i], rtol=1e-6, atol=1e-9):
            b = (lo[i] * (problem.E0 if name == "E" else 1), hi[i] * (problem.E0 if name == "E" else 1))
            warnings.append(f"{label}: {name} = {est[name]:.6g} is at its bound [{b[0]:.6g}, {b[1]:.6g}]: its interval "
                            "is not meaningful")
    if kappa > KAPPA_LIMIT:
        warnings.append(f"{label}: the Jacobian is ill-conditioned (condition number {kappa:.3g} > {KAPPA_LIMIT:g} after "
                        f"column scaling): {', '.join(free)} trade off against each other in these data")
    return se, ci, corr, kappa, ident, dof, s2


def _per_test(problem: Problem, space: Space, x: np.ndarray) -> list[dict]:
    """Fit quality per file (RMSE, NRMSE, R^2, strain rate)."""
    s, lat = problem.predict(space, x)
    out, i, j = [], 0, 0
    for k, t in enumerate(problem.tests):
        rt = s[i:i + t.n] - t.stress
        i += t.n
        rm = float(np.sqrt(np.mean(rt ** 2)))
        sst = float(np.sum((t.stress - t.stress.mean()) ** 2))
        entry = {"file": t.source, "specimen": t.specimen.describe(), "n_points": t.n, "max_strain": float(np.max(t.strain)),
                 "rmse_Pa": rm, "nrmse": rm / float(np.ptp(t.stress)) if np.ptp(t.stress) > 0 else math.inf,
                 "r2": 1.0 - float(rt @ rt) / sst if sst > 0 else math.nan, "notes": t.notes}
        if t.input_kind == "displacement/force":
            entry["rmse_N"] = rm * t.specimen.area
        if t.time is not None and len(t.time) > 1 and np.ptp(t.time) > 0:
            entry["strain_rate_1_s"] = float(np.max(t.strain) / np.ptp(t.time))
        if k in problem.lat_tests:
            rl = lat[j:j + t.n] - t.lateral
            j += t.n
            entry["lateral_rmse"] = float(np.sqrt(np.mean(rl ** 2)))
        out.append(entry)
    return out


def _law_fit(problem: Problem, sol: Solution, seconds: float, evaluations: int, model_seconds: float,
             candidates: list[dict] | None = None) -> LawFit:
    space = sol.space
    est_cont = problem.values(space, sol.x)
    law = space.law(est_cont)
    estimates = dict(law.parameters())
    for k, v in space.structural.items():
        estimates[k] = int(v)
    label = space.label()
    warnings: list[str] = []
    se, ci, corr, kappa, ident, dof, s2 = _uncertainty(problem, sol, {**space.fixed, **est_cont}, warnings, label)
    s, lat = problem.predict(space, sol.x)
    r = s - problem.y
    ssr = float(r @ r)
    sst = float(np.sum((problem.y - problem.y.mean()) ** 2))
    rmse = math.sqrt(ssr / problem.n_s)
    ptp = float(np.ptp(problem.y))
    nrmse = rmse / ptp if ptp > 0 else math.inf
    r2 = 1.0 - ssr / sst if sst > 0 else math.nan
    lat_rmse = lat_r2 = None
    if problem.n_l:
        rl = lat - problem.y_l
        lat_rmse = float(np.sqrt(np.mean(rl ** 2)))
        sst_l = float(np.sum((problem.y_l - problem.y_l.mean()) ** 2))
        lat_r2 = 1.0 - float(rl @ rl) / sst_l if sst_l > 0 else math.nan
    if nrmse > NRMSE_LIMIT:
        warnings.append(f"{label} does not describe these data well (NRMSE {nrmse * 100:.3g} % > {NRMSE_LIMIT * 100:g} %, "
                        f"R^2 {r2:.4f}): its standard errors and intervals assume a correct model; look at fit.png "
                        "(strain range, toe region, sign, units)")
    return LawFit(space.name, label, law, space, list(space.free), dict(space.fixed), dict(space.structural), estimates,
                  se, ci, corr, kappa, ident, rmse, nrmse, r2, lat_rmse, lat_r2, problem.n_s + problem.n_l, dof,
                  math.sqrt(s2) * problem.sigma[0] if dof > 0 else math.inf, sol.aic, space.k,
                  _per_test(problem, space, sol.x), warnings, evaluations, model_seconds, seconds, candidates or [])


# ----------------------------------------------------------------------------- the identification


def check_fixed(fixed: Mapping[str, float], laws: Sequence[str]) -> dict[str, float]:
    """Validate ``fixed`` against the parameter tables of ``laws``: every name must belong to one of
    them and be in its range (even integers for exponents). InputError naming the valid names."""
    valid: dict[str, object] = {}
    for name in laws:
        for p in LAWS[name].parameter_table():
            valid.setdefault(p.name, p)
    out = {}
    for key, value in fixed.items():
        if key not in valid:
            raise InputError(f"{key!r} is not a parameter of the law{'s' if len(laws) > 1 else ''} fitted "
                             f"({', '.join(laws)}); valid names: {', '.join(valid)}", field="fixed")
        p = valid[key]
        value = float(value)
        if not (math.isfinite(value) and p.low <= value <= p.high):
            raise InputError(f"{key} must be in [{p.low:g}, {p.high:g}] {p.unit}, got {value:g}", field=f"fixed.{key}")
        if p.even_integer and (value != int(value) or int(value) % 2):
            raise InputError(f"{key} is an exponent: an even integer, got {value:g}", field=f"fixed.{key}")
        out[key] = value
    return out


def identify(tests: Sequence[CompressionTest], *, laws: Sequence[str] | None = None, platens: str = "frictionless",
             fixed: Mapping[str, float] | None = None, nu: float | None = None, nu_source: str | None = None,
             mesh_nodes: int = MESH_NODES, max_nfev: int | None = None,
             progress: Callable[[str], None] | None = None) -> IdentificationResult:
    """Fit every law of ``laws`` (default all) to ``tests`` jointly and pick the lowest AIC (see the
    module docstring). ``fixed``: parameter values held (SI, any law's names; exponents too); ``nu``:
    Poisson's ratio held when given (else fitted to a lateral column, else the law's default);
    ``max_nfev``: residual evaluations per least-squares solve (default :data:`MAX_NFEV`)."""
    wall0 = _time.perf_counter()
    tests = list(tests)
    if not tests:
        raise InputError("no compression tests to fit", field="files")
    laws = list(laws or LAW_ORDER)
    for name in laws:
        if name not in LAWS:
            raise InputError(f"unknown law {name!r}; choose {', '.join(LAW_ORDER)} or all", field="law")
    if platens not in PLATENS:
        raise InputError(f"unknown platens {platens!r}; choose {' or '.join(PLATENS)}", field="platens")
    if max_nfev is not None and not (isinstance(max_nfev, int) and max_nfev >= 1):
        raise InputError(f"must be at least 1, got {max_nfev}", field="max_nfev")
    fixed = check_fixed(dict(fixed or {}), laws)
    has_lateral = any(t.lateral is not None for t in tests)
    if nu is not None and "nu" not in fixed:
        fixed = {**fixed, "nu": float(check_fixed({"nu": nu}, laws)["nu"])}
    if "nu" in fixed:
        nu_source = nu_source or "given"
    elif has_lateral:
        nu_source = "fitted to the lateral strain"
    else:
        nu_source = (f"held at the law's default ({_table(laws[0])['nu'].default:g}, the paper's foam): no lateral "
                     "column (give --nu or a --lateral column)")
    E0, E0_strain, _ = small_strain_modulus(tests)
    n_data = sum(t.n for t in tests) + sum(t.n for t in tests if t.lateral is not None)
    warnings: list[str] = []
    fits: dict[str, LawFit] = {}
    hom = HomogeneousModel()
    bonded = BondedModel(tests, mesh_nodes) if platens == "bonded" else None
    say = progress or (lambda m: None)
    all_spaces = {name: _spaces(name, fixed, has_lateral) for name in laws}
    for name, spaces in all_spaces.items():   # before any fit: nothing is fitted on data too few for a law
        n_free = len(spaces[0][0].free) + spaces[0][0].searched
        if n_data <= n_free:
            raise InputError(f"{n_data} data point{'s' if n_data != 1 else ''} for {n_free} free parameters of {name} "
                             f"({', '.join(spaces[0][0].free + [a for a in ('alpha', 'alpha2') if name == 'hyperfoam' and a not in fixed])}): "
                             "need more points than parameters (fewer laws: --law; held values: --fix)",
                             source=", ".join(t.name for t in tests))
    for name in laws:
        t0 = _time.perf_counter()
        spaces = all_spaces[name]
        problem = Problem(tests, hom, E0, max_nfev)
        sol, candidates = _fit_law(problem, name, spaces, fixed, say)
        evals, model_s = hom.evaluations, hom.seconds
        if bonded is not None:
            sol, candidates, ev_b, s_b = _fit_bonded(tests, bonded, E0, name, sol, spaces, fixed, say, max_nfev)
            problem = Problem(tests, bonded, E0, max_nfev)
            problem.sigma = sol_sigma = getattr(sol, "sigma", problem.sigma)
            del sol_sigma
            evals, model_s = evals + ev_b, model_s + s_b
        fits[name] = _law_fit(problem, sol, _time.perf_counter() - t0, evals, model_s, candidates)
        hom.evaluations, hom.seconds = 0, 0.0
        f = fits[name]
        say(f"{f.label}: " + ", ".join(f"{k}={v:.6g}" for k, v in f.estimates.items()) +
            f"; R^2 {f.r2:.5f}, NRMSE {f.nrmse * 100:.3g} %, AIC {f.aic:.1f} ({f.evaluations} model evaluations, "
            f"{f.seconds:.1f} s)")
    best = min(fits.values(), key=lambda f: f.aic).name
    for f in fits.values():
        warnings += f.warnings if f.name == best else []
    mesh = {}
    if bonded is not None:
        mesh = {spec.describe(): {"nodes": n, "tets": m, "target_nodes": mesh_nodes} for spec, (n, m) in bonded.meshes.items()}
    model = bonded if bonded is not None else hom
    return IdentificationResult(fits, best, platens, tests, model, E0, E0_strain, nu_source, mesh, warnings,
                                _time.perf_counter() - wall0)


def _spaces(name: str, fixed: Mapping[str, float], has_lateral: bool) -> list[tuple[Space, tuple]]:
    """The law's continuous parameter space(s): [(space, pair)] (one per hyperfoam term count)."""
    table = _table(name)
    cont = [p.name for p in table.values() if not p.even_integer]
    structural_fixed = {k: int(v) for k, v in fixed.items() if k in table and table[k].even_integer}
    held = {k: float(v) for k, v in fixed.items() if k in cont}
    free = [p for p in cont if p not in held and not (p == "nu" and not has_lateral)]
    if "nu" not in held and "nu" not in free:
        held["nu"] = table["nu"].default
    if name != "hyperfoam":
        return [(Space(name, {}, free, held), ())]
    searched = sum(1 for k in ("alpha", "alpha2") if k not in structural_fixed)
    return [(Space(name, structural_fixed, free, held, searched), ())]


def _hyperfoam_space(base: Space, a1: int, a2: int) -> Space:
    free = [p for p in base.free if not (p == "frac2" and a2 == 0)]
    held = dict(base.fixed)
    if a2 == 0:
        held.pop("frac2", None)
    searched = base.searched if a2 else min(base.searched, 1)
    return Space("hyperfoam", {"alpha": a1, "alpha2": a2}, free, held, searched)


def _fit_law(problem: Problem, name: str, spaces, fixed, say, ratio=None, lateral_offset=None) -> tuple[Solution, list[dict]]:
    """Least squares of one law on a cheap (homogeneous) model; hyperfoam with its exponent search."""
    base = spaces[0][0]
    if name != "hyperfoam":
        nu0 = base.fixed.get("nu", 0.45 if name == "yeoh" else 0.3)
        guesses = [{"E": problem.E0, "nu": nu0}]
        if name == "yeoh":
            guesses = [{**_yeoh_start(problem, nu0), "nu": nu0}, {"E": problem.E0, "nu": nu0, "c2": 0.0, "c3": 0.0}]
        best = None
        for g in guesses:
            sol = solve(problem, base, _start(problem, base, g))
            if problem.n_l:
                problem.reweight(base, sol.x)
                sol = solve(problem, base, sol.x)
            if best is None or sol.cost < best.cost:
                best = sol
        say(f"{base.label()}: " + ", ".join(f"{k}={v:.6g}" for k, v in problem.values(base, best.x).items())
            + f", SSR={2 * best.cost:.4g} ({problem.model.evaluations} model evaluations)")
        return best, []
    t0 = _time.perf_counter()
    pairs = _pairs({k: v for k, v in fixed.items() if k in ("alpha", "alpha2")})
    nu_fixed = base.fixed.get("nu")
    if not problem.n_l and nu_fixed is None:
        nu_fixed = _table("hyperfoam")["nu"].default
    screened = screen_hyperfoam(problem, pairs, nu_fixed, ratio, lateral_offset)
    if not screened:
        raise InputError("no hyperfoam exponent pair fits these data (every candidate has a zero modulus)")
    two = [c for c in screened if c["alpha2"]][:TOP_TWO_TERM]
    one = [c for c in screened if not c["alpha2"]][:TOP_ONE_TERM]
    say(f"hyperfoam: screened {len(pairs)} exponent pairs in {_time.perf_counter() - t0:.2f} s; refining "
        + ", ".join(f"({c['alpha']}, {c['alpha2']})" for c in two + one))
    refined = []
    for c in two + one:
        space = _hyperfoam_space(base, c["alpha"], c["alpha2"])
        guess = {"E": c["E"], "nu": c["nu"], "frac2": min(max(c["frac2"], 0.0), 0.99)}
        try:
            sol = solve(problem, space, _start(problem, space, guess))
            if problem.n_l:
                problem.reweight(space, sol.x)
                sol = solve(problem, space, sol.x)
        except ValueError:
            continue
        refined.append(sol)
    if problem.n_l:   # one common weighting for the comparison
        best0 = min(refined, key=lambda s: s.aic)
        problem.reweight(best0.space, best0.x)
        refined = [solve(problem, s.space, s.x) for s in refined]
    refined.sort(key=lambda s: s.aic)
    candidates = [{"alpha": s.space.structural["alpha"], "alpha2": s.space.structural["alpha2"], "aic": s.aic,
                   "ssr_Pa2": problem.blocks(s.space, s.x)[0],
                   **{k: v for k, v in problem.values(s.space, s.x).items()}} for s in refined]
    best = refined[0]
    say(f"{best.space.label()}: " + ", ".join(f"{k}={v:.6g}" for k, v in problem.values(best.space, best.x).items())
        + f", SSR={2 * best.cost:.4g}, AIC {best.aic:.1f} (best of {len(refined)} refined pairs)")
    return best, candidates


def _fit_bonded(tests, bonded: BondedModel, E0: float, name: str, sol0: Solution, spaces, fixed, say, max_nfev=None):
    """The bonded fit from the frictionless one: (1) the stress ratio bonded / homogeneous at the
    frictionless estimate, (2) the cheap fit of the homogeneous model times that ratio (hyperfoam:
    the exponent search too), (3) least squares on the bonded model itself (finite differences)."""
    ev0, s0 = bonded.evaluations, bonded.seconds
    hom_problem = Problem(tests, HomogeneousModel(), E0, max_nfev)
    law0 = sol0.space.law(hom_problem.values(sol0.space, sol0.x))
    ratio_model = bonded.ratio_model(law0, tests)
    rp = Problem(tests, ratio_model, E0, max_nfev)
    rp.sigma = hom_problem.sigma
    if name == "hyperfoam":
        ratio = np.concatenate([r for r, _ in ratio_model.ratios])
        offs = [ratio_model.ratios[i][1] for i in rp.lat_tests]
        sol1, candidates = _fit_law(rp, name, spaces, fixed, say, ratio=ratio,
                                    lateral_offset=np.concatenate(offs) if offs else None)
    else:
        sol1 = solve(rp, sol0.space, sol0.x)
        candidates = []
    say(f"bonded {sol1.space.label()}: ratio-corrected start " + ", ".join(
        f"{k}={v:.6g}" for k, v in rp.values(sol1.space, sol1.x).items()))
    bp = Problem(tests, bonded, E0, max_nfev)
    bp.sigma = rp.sigma
    sol = solve(bp, sol1.space, sol1.x, rel_step=BONDED_FD, max_nfev=20, tol=1e-6, progress=say,
                label=f"bonded {sol1.space.label()} ")
    sol.sigma = bp.sigma
    if candidates:
        candidates = [dict(c, note="screened and refined on the homogeneous model x the bonded stress ratio")
                      for c in candidates]
    return sol, candidates, bonded.evaluations - ev0, bonded.seconds - s0
