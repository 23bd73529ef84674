"""Linear modes of a grasp-body FMU about a static state: what rings in the dynamic closing.

At a static state of :func:`orchestrator.sim.quasistatic.close_quasistatic` (node displacements
``u``, friction states ``w``, fingertip centres ``c``, table height), with the dynamic closing's
parameters (its damping: ``gamma``, ``ct``, ``cTable``, the edge dampers' ``zetaEdge``), the FMU's
Model Exchange right-hand side is differentiated by central differences over *every* state (node
displacements and velocities, friction states, fingertip filters) and the Jacobian's eigenvalues
lambda = -zeta*omega +- i*omega*sqrt(1 - zeta^2) are the modes of the linearised closing. Times are the
dynamic path's pseudo-times (inertia scaled by ``massScale``): a mode's physical frequency is its
pseudo-frequency times sqrt(massScale).

Each :class:`Mode` says how fast it is, how damped, what the communication step turns it into when
outputs are sampled every ``step`` (its alias), how much of its mass-weighted displacement is rigid
motion of the whole body, and which nodes carry it. SI units (Hz of pseudo-time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.interface import AXES, FINGERS, default, fingertip_start
from .body import BodyFMU
from .closing import G
from .options import ClosingOptions, QuasiStaticOptions

__all__ = ["Mode", "linear_modes", "alias_frequency"]


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of the linearised body (an oscillating pair counted once).

    ``eigenvalue`` 1/s of pseudo-time; ``frequency`` Hz (0 for a real eigenvalue); ``damping`` the
    ratio zeta (1 for a real one); ``alias`` Hz, the frequency seen in samples every ``step``;
    ``rigid`` the fraction of the mass-weighted displacement that is rigid motion; ``nodes`` the
    nodes carrying most of it and ``shares`` their fractions of it."""

    eigenvalue: complex
    frequency: float
    damping: float
    alias: float
    rigid: float
    nodes: tuple[int, ...]
    shares: tuple[float, ...]


def alias_frequency(frequency: float, step: float) -> float:
    """The frequency (Hz) that a sinusoid of ``frequency`` (Hz) shows when sampled every ``step`` (s)."""
    fs = 1.0 / step
    return float(abs(frequency - fs * round(frequency / fs)))


def linear_modes(fmu: BodyFMU, mesh, parameters: dict, state: dict, *, step: float = ClosingOptions().step,
                 top: int = 4) -> list[Mode]:
    """The modes of the body FMU linearised about ``state`` (a static state of the quasi-static
    closing, ``QuasiStaticResult.states[...]``: ``u`` (3N,) m, ``w`` (3, 3) m, ``c`` (3, 3) m,
    ``z_table`` m) with every velocity zero and the fingertip filters at rest at ``c``.
    ``parameters``: the FMU parameters (SI) of the dynamic closing, e.g. ``QuasiStaticResult.parameters``
    (its damping and the fingertips' initial centres ``c{f}{ax}0``), changed as wished (``zetaEdge``...).
    ``step``: the sampling the aliases refer to. Sorted by |eigenvalue|. Every state's derivative is
    differentiated (a dense Jacobian of (6N + 27)^2 entries: 2 (6N + 27) model evaluations)."""
    from .quasistatic import _StaticBody

    missing = [fingertip_start(f, ax) for f in range(FINGERS) for ax in AXES if fingertip_start(f, ax) not in parameters]
    if missing:
        raise ValueError(f"parameters lack the fingertips' initial centres ({', '.join(missing[:3])} ...): "
                         "pass the closing result's parameters")
    weight = float(parameters.get("rho", default("rho"))) * fmu.mass_per_density * G
    body = _StaticBody(fmu, mesh, dict(parameters), QuasiStaticOptions(), weight)
    try:
        me = body.me
        body.set_load(np.asarray(state["c"], float), float(state["z_table"]))
        x0 = me.x.copy()
        x0[body.iu] = state["u"]
        x0[body.iw] = np.asarray(state["w"], float)
        velocity = np.zeros(me.nx, bool)
        velocity[body.iv] = True
        velocity[body.icv.ravel()] = True
        h = np.where(velocity, 1e-7, 1e-9)      # m/s for velocities, m for positions
        A = np.empty((me.nx, me.nx))
        for j in range(me.nx):
            me.x[:] = x0
            me.x[j] += h[j]
            fp = me.rhs().copy()
            me.x[:] = x0
            me.x[j] -= h[j]
            A[:, j] = (fp - me.rhs()) / (2 * h[j])
        me.x[:] = x0
        lam, V = np.linalg.eig(A)
        iu, X, vol = body.iu, body.X + np.asarray(state["u"]).reshape(-1, 3), body.vol
    finally:
        body.close()
    return _describe(lam, V, iu, X, vol, step, top)


def _describe(lam, V, iu, X, vol, step, top) -> list[Mode]:
    N = len(X)
    com = (vol[:, None] * X).sum(0) / vol.sum()
    r = X - com
    rig = []
    for a in range(3):
        e = np.zeros((N, 3))
        e[:, a] = 1.0
        rig.append(e.ravel())
    for a in range(3):
        rig.append(np.cross(np.eye(3)[a], r).ravel())
    Rm = np.array(rig).T
    Mw = np.repeat(vol, 3)
    G_ = Rm.T @ (Mw[:, None] * Rm)
    modes = []
    for k in np.flatnonzero(lam.imag >= 0):
        l = complex(lam[k])
        u = V[iu, k]
        total = float(np.real(np.vdot(u, Mw * u)))
        if total > 0:
            c = np.linalg.solve(G_, Rm.T @ (Mw * u))
            ur = Rm @ c
            rigid = float(np.real(np.vdot(ur, Mw * ur)) / total)
            e = (np.abs(u.reshape(N, 3)) ** 2).sum(1) * vol
            e = e / e.sum()
            order = np.argsort(-e)[:top]
        else:   # a mode of the friction states or the fingertip filters alone
            rigid, order, e = 0.0, np.array([], int), np.zeros(N)
        w = abs(l)
        freq = l.imag / (2 * np.pi)
        zeta = -l.real / w if w > 0 else 1.0
        modes.append(Mode(l, float(freq), float(zeta), alias_frequency(freq, step), rigid,
                          tuple(int(i) for i in order), tuple(float(e[i]) for i in order)))
    modes.sort(key=lambda m: abs(m.eigenvalue))
    return modes
