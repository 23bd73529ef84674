"""Write URDF text from DH tables. The committed files in ``orchestrator/robots/`` are the output of
:func:`bh8_280_urdf` and :func:`viper_s1700d_urdf`; a test checks they have not drifted.

A revolute joint of a DH table becomes a URDF joint whose fixed origin carries the constant part of
the DH transform and whose axis is +z (or -z for a mirrored joint):
- Craig's modified DH, T = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i):
  origin = Rx(alpha) Tx(a) Tz(d) Rz(offset), then Rz(sign * q);
- standard DH, T = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i): joint i sits at the frame left by the
  constant block of row i-1, C = Rz(offset) Tz(d) Tx(a) Rx(alpha).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def _rx(a):
    return pin.SE3(pin.utils.rotate("x", a), np.zeros(3))


def _rz(a):
    return pin.SE3(pin.utils.rotate("z", a), np.zeros(3))


def _t(x=0.0, y=0.0, z=0.0):
    return pin.SE3(np.eye(3), np.array([x, y, z]))


def mdh_origin(a: float, alpha: float, d: float, offset: float) -> pin.SE3:
    return _rx(alpha) * _t(x=a) * _t(z=d) * _rz(offset)


def sdh_block(a: float, alpha: float, d: float, offset: float) -> pin.SE3:
    return _rz(offset) * _t(z=d) * _t(x=a) * _rx(alpha)


def _fmt(v: float) -> str:
    v = 0.0 if abs(v) < 1e-12 else v
    return f"{v:.9g}"


def _origin(M: pin.SE3) -> str:
    xyz = " ".join(_fmt(v) for v in M.translation)
    rpy = " ".join(_fmt(v) for v in pin.rpy.matrixToRpy(M.rotation))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _link(name: str) -> str:
    return f'  <link name="{name}"/>\n'


def _joint(name, parent, child, M, *, axis=None, lower=None, upper=None, velocity=None, effort=10.0) -> str:
    if axis is None:
        return (f'  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n'
                f'    <child link="{child}"/>\n    {_origin(M)}\n  </joint>\n')
    return (f'  <joint name="{name}" type="revolute">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    {_origin(M)}\n    <axis xyz="0 0 {_fmt(axis)}"/>\n'
            f'    <limit lower="{_fmt(lower)}" upper="{_fmt(upper)}" velocity="{_fmt(velocity)}" effort="{_fmt(effort)}"/>\n'
            f'  </joint>\n')


def bh8_280_urdf(*, aw, a1, a2, a3, dw, d3, phi2, phi3, spread_max, inner_max, outer_max, header: str) -> str:
    """The BH8-280 hand from Craig's DH table of the BH8 manual (lengths m, angles rad).

    Links: ``bh_base`` (frame W at the wrist), ``bh_tcp`` (palm centre, on the finger base plane),
    per finger k: ``f{k}_spread`` (frame k1), ``f{k}_inner`` (k2), ``f{k}_outer`` (k3), ``f{k}_tip`` (kT).
    Finger 3 does not spread: its spread joint is fixed. Joint order in q: f1 spread, inner, outer,
    f2 spread, inner, outer, f3 inner, outer.
    """
    r, j = (-1, 1, 0), (1, 1, -1)
    out = [f'<?xml version="1.0"?>\n<!-- {header} -->\n<robot name="bh8_280">\n', _link("bh_base"), _link("bh_tcp"),
           _joint("bh_tcp_joint", "bh_base", "bh_tcp", _t(z=dw))]
    vel = math.radians(140.0)  # about 1 s to close (BH8 top finger speed; not used by the planner)
    for k in range(3):
        f = f"f{k + 1}"
        out += [_link(f"{f}_spread"), _link(f"{f}_inner"), _link(f"{f}_outer"), _link(f"{f}_tip")]
        m1 = mdh_origin(r[k] * aw, 0.0, dw, -(math.pi / 2) * j[k])
        if r[k] == 0:
            out.append(_joint(f"{f}_spread_joint", "bh_base", f"{f}_spread", m1))
        else:
            out.append(_joint(f"{f}_spread_joint", "bh_base", f"{f}_spread", m1, axis=r[k], lower=0.0,
                              upper=spread_max, velocity=vel))
        out.append(_joint(f"{f}_inner_joint", f"{f}_spread", f"{f}_inner", mdh_origin(a1, math.pi / 2, 0.0, phi2),
                          axis=1, lower=0.0, upper=inner_max, velocity=vel))
        out.append(_joint(f"{f}_outer_joint", f"{f}_inner", f"{f}_outer", mdh_origin(a2, 0.0, 0.0, phi3),
                          axis=1, lower=0.0, upper=outer_max, velocity=vel / 3))
        out.append(_joint(f"{f}_tip_joint", f"{f}_outer", f"{f}_tip", mdh_origin(a3, -math.pi / 2, d3, 0.0)))
    out.append("</robot>\n")
    return "".join(out)


def viper_s1700d_urdf(*, d, a, alpha, offset, lower, upper, velocity, header: str) -> str:
    """The 6-DOF arm from its standard DH table (m, rad). Links ``base_link``, ``link1``..``link6``, ``flange``."""
    out = [f'<?xml version="1.0"?>\n<!-- {header} -->\n<robot name="viper_s1700d">\n', _link("base_link")]
    parent, M = "base_link", pin.SE3.Identity()
    for i in range(6):
        out.append(_link(f"link{i + 1}"))
        out.append(_joint(f"joint{i + 1}", parent, f"link{i + 1}", M, axis=1, lower=lower[i], upper=upper[i],
                          velocity=velocity[i], effort=100.0))
        parent, M = f"link{i + 1}", sdh_block(a[i], alpha[i], d[i], offset[i])
    out.append(_link("flange"))
    out.append(_joint("flange_joint", parent, "flange", M))
    out.append("</robot>\n")
    return "".join(out)
