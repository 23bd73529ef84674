"""Fingertip paths for the closing: the motors of the real hand driving the FMU's fingertips.

From the pregrasp, each finger's motor turns (counts q_Mk, the paper's closing): through the
TorqueSwitch model (:mod:`.torque_switch`) an engaged finger moves its inner joint by dq/125 deg and
its outer joint by dq/375 deg per count (eq. 3), a finger whose pregrasp relies on a breakaway keeps
its inner joint at the breakaway angle (self-locking worm) and moves its outer joint alone at the
distal ratio (1/93.75 deg per count; backing off below the breakaway counts re-engages the inner
joint). Fingers without a motor state (the "independent" finger model: its outer joint may lag the
coupling) close at 1:3 from their joints, as before the TorqueSwitch was modelled (``driven`` False).

The counts run linearly in time from an opened start, where the tip centre is ``start_gap`` farther
out along the contact normal than at the pregrasp, to the closing end, where it has gone ``depth``
past the pregrasp along the inward normal (so a tip that touched at the pregrasp penetrates the
undeformed surface by ``depth``). The path is oblique to the normal in general: fingers 1 and 2 close
in planes that do not pass through the object's centre. Positions are tip hemisphere centres in the
object frame (or ``frame`` @ object frame), m; velocities analytic, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from ..errors import InputError
from . import coupling, hand
from . import torque_switch as ts
from .frames import transform_points
from .hand_pregrasp import HandPregrasp


@dataclass(frozen=True)
class ClosingMotion:
    """``times`` (T,) s; ``positions``, ``velocities`` (T, 3, 3) [time, finger, xyz] in m and m/s;
    ``inner``, ``outer`` (T, 3) joint angles (rad); ``counts`` (T, 3) motor counts q_M1..q_M3 (floats);
    ``breakaway`` (3,) whether the finger closes with its outer joint alone (TorqueSwitch broken away);
    ``driven`` (3,) whether the counts come from the motor model (False: 1:3 from independent joints,
    counts are then inner-joint counts)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    inner: np.ndarray
    outer: np.ndarray
    counts: np.ndarray
    breakaway: tuple = (False, False, False)
    driven: tuple = (True, True, True)


class _FingerMotor:
    """Finger k's joints and tip centre (TCP frame) as functions of the motor counts."""

    def __init__(self, k: int, g: HandPregrasp):
        self.k, self.g = k, g
        drives = g.details.get("finger_drive") if g.details else None
        independent = bool(g.details) and g.details.get("finger_model") == "independent"
        self.drive = None if drives is None or independent else drives[k]
        i0, o0 = g.joints.inner[k], g.joints.outer[k]
        if self.drive is None:  # no motor state: 1:3 from the joints (counts = inner-joint counts)
            self.q0 = i0 / ts.INNER_RAD_PER_COUNT
        else:
            self.q0 = self.drive.counts
        self.i0, self.o0 = i0, o0
        self.spread = hand.spread_angles(g.joints.spread)[k]
        self.b, self.u = hand.finger_base(k), hand.finger_direction(k, self.spread)

    @property
    def broke_away(self) -> bool:
        return self.drive is not None and self.drive.broke_away

    def joints(self, q):
        """(inner, outer) rad arrays at motor counts q, and their rates d/dq (rad per count)."""
        q = np.asarray(q, float)
        if self.drive is None:
            dq = q - self.q0
            inner, outer = self.i0 + dq * ts.INNER_RAD_PER_COUNT, self.o0 + dq * ts.OUTER_RAD_PER_COUNT
            return inner, outer, np.full_like(q, ts.INNER_RAD_PER_COUNT), np.full_like(q, ts.OUTER_RAD_PER_COUNT)
        qb = self.drive.breakaway_counts if self.broke_away else None
        inner, outer = ts.finger_joints(np.clip(q, 0.0, ts.COUNTS_MAX), qb, rate_after=self.drive.rate_after)
        inner, outer = np.asarray(inner, float), np.asarray(outer, float)
        engaged = np.ones_like(q, dtype=bool) if qb is None else q <= qb
        d_in = np.where(engaged, ts.INNER_RAD_PER_COUNT, 0.0)
        d_out = np.where(engaged, ts.OUTER_RAD_PER_COUNT, self.drive.rate_after)
        d_out = np.where(outer >= ts.OUTER_MAX - 1e-12, 0.0, d_out)  # the outer joint on its stop: stalled
        return inner, outer, d_in, d_out

    def tip(self, q):
        """Tip centres (..., 3) in the TCP frame and d tip / dq (..., 3) (m per count)."""
        inner, outer, d_in, d_out = self.joints(q)
        beta = inner + outer + hand.PHI3
        pts = hand.planar_points(inner, outer)[..., 2, :]
        rho, h = pts[..., 0], pts[..., 1]
        # d(rho, h)/d(inner) and d/d(outer) of the planar tip
        drho_do = -(hand.A3 * np.sin(beta) + hand.D3 * np.cos(beta))
        dh_do = hand.A3 * np.cos(beta) - hand.D3 * np.sin(beta)
        drho = (-hand.A2 * np.sin(inner) + drho_do) * d_in + drho_do * d_out
        dh = (hand.A2 * np.cos(inner) + dh_do) * d_in + dh_do * d_out
        z = np.array([0.0, 0.0, 1.0])
        p = self.b + rho[..., None] * self.u + h[..., None] * z
        dp = drho[..., None] * self.u + dh[..., None] * z
        return p, dp

    def counts_for(self, along: float) -> float:
        """Motor counts at which the tip has moved ``along`` (m) along the inward contact normal from the
        pregrasp (negative: opened)."""
        if along == 0.0:
            return float(self.q0)
        g, k = self.g, self.k
        n_in = -(g.tcp.rotation.T @ g.normals[k])  # TCP frame
        p0, _ = self.tip(np.array(self.q0))

        def f(q):
            p, _ = self.tip(np.asarray(q, float))
            return float(np.dot(p - p0, n_in)) - along

        lo, hi = 0.0, ts.COUNTS_MAX
        if self.drive is None:  # the joints' own ranges bound the 1:3 motion
            lo = max(self.q0 + (coupling.INNER_RANGE[0] - self.i0) / ts.INNER_RAD_PER_COUNT, 0.0)
            hi = self.q0 + min(coupling.INNER_RANGE[1] - self.i0, 3.0 * (hand.OUTER_LIMIT - self.o0)) / ts.INNER_RAD_PER_COUNT
        grid = np.linspace(self.q0, hi if along > 0 else lo, 400)
        vals = np.array([f(q) for q in grid])
        cross = np.nonzero(np.sign(vals[1:]) != np.sign(vals[:-1]))[0]
        if len(cross) == 0:
            reach = float(np.max(vals + along) if along > 0 else np.min(vals + along))
            word = "closing" if along > 0 else "opening"
            raise InputError(f"finger {k + 1}: {word} moves its tip at most {abs(reach) * 1000:.1f} mm along the "
                             f"contact normal within the motor and joint ranges, not {abs(along) * 1000:.1f} mm",
                             field="depth")
        i = int(cross[0])
        return brentq(f, grid[i], grid[i + 1], xtol=1e-9)


def closing_motion(pregrasp: HandPregrasp, times, depth: float, *, start_gap: float = 0.0,
                   frame: pin.SE3 | None = None) -> ClosingMotion:
    """Tip centre paths and velocities while the motors close the fingers from the pregrasp (module doc)."""
    t = np.asarray(times, float).reshape(-1)
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise InputError("times must be at least 2 increasing values (s)", field="times")
    if depth < 0 or start_gap < 0:
        raise InputError("depth and start_gap are distances (m), not negative", field="depth")
    frame = pin.SE3.Identity() if frame is None else frame
    world_tcp = frame * pregrasp.tcp
    tau = (t - t[0]) / (t[-1] - t[0])
    pos = np.empty((len(t), 3, 3))
    vel = np.empty_like(pos)
    inner = np.empty((len(t), 3))
    outer = np.empty_like(inner)
    counts = np.empty_like(inner)
    fingers = [_FingerMotor(k, pregrasp) for k in range(3)]
    for k, m in enumerate(fingers):
        q0, q1 = m.counts_for(-start_gap), m.counts_for(depth)
        q = q0 + tau * (q1 - q0)
        rate = (q1 - q0) / (t[-1] - t[0])
        inner[:, k], outer[:, k], _, _ = m.joints(q)
        counts[:, k] = q
        p, dp = m.tip(q)
        pos[:, k] = transform_points(world_tcp, p)
        vel[:, k] = (dp @ world_tcp.rotation.T) * rate
    return ClosingMotion(times=t, positions=pos, velocities=vel, inner=inner, outer=outer, counts=counts,
                         breakaway=tuple(m.broke_away for m in fingers),
                         driven=tuple(m.drive is not None for m in fingers))


def finger_closing_paths(pregrasp: HandPregrasp, times, depth: float, *, start_gap: float = 0.0,
                         frame: pin.SE3 | None = None) -> np.ndarray:
    """Tip hemisphere centre positions (T, 3, 3) m over ``times``; see :func:`closing_motion` for velocities."""
    return closing_motion(pregrasp, times, depth, start_gap=start_gap, frame=frame).positions
