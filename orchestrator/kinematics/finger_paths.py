"""Fingertip paths for the closing: the motors of the real hand driving the FMU's fingertips.

From the open hand, each finger's motor turns (counts q_Mk, the paper's closing) through the TorqueSwitch
model (:mod:`.torque_switch`): engaged, the finger moves its inner joint by dq/125 deg and its outer
joint by dq/375 deg per count (eq. 3); broken away, the inner joint holds (self-locking worm) and the
outer joint moves alone at the distal ratio (1/93.75 deg per count). ``clutch`` says when the clutch
slips (:data:`CLUTCH_MODES`):

- ``"torque"`` (default): as the real clutch, only under its breakaway torque (0.5 N m: 3-4 N at the
  fingertip). Free motion never slips it, so every motor closes its finger 1:3 from the open hand; a
  finger whose pregrasp relies on a breakaway (its outer joint ahead of the coupling) then does not pass
  through its contact: its reference is where its tip centre crosses the contact's tangent plane, off the
  contact by the pregrasp's coupled joint error (4-7 mm on the paper grasps, :meth:`_FingerMotor.miss`).
  The closing's forces (0.2-1.4 N on the paper objects) stay far below the breakaway (the summary checks
  the clutch torque at the thresholds).
- ``"pregrasp"``: the fingers keep the pregrasp's breakaway state, as if the clutch had slipped on the way
  there: a broken-away finger closes with its outer joint alone from the contact (backing off below the
  breakaway counts re-engages it). On the paper grasps these tips move 45-80 deg off the contact normal.

Fingers without a motor state (the "independent" finger model: its outer joint may lag the coupling)
close at 1:3 from their joints (``driven`` False).

The counts run linearly in time from an opened start, where the tip centre is ``start_gap`` farther
out along the contact normal than at the reference, to the closing end, ``depth`` past the reference
along the inward normal (so a tip on its contact there penetrates the undeformed surface by ``depth``);
:func:`finger_reach` says how far a finger can go (a finger closing with its outer joint alone stalls on
the outer stop after a few mm). The path is oblique to the normal in general: fingers 1 and 2 close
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
    counts are then inner-joint counts); ``miss`` (3,) m, how far each finger's reference tip centre (on
    its contact's tangent plane) is from its target (0 where the finger reaches its contact)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    inner: np.ndarray
    outer: np.ndarray
    counts: np.ndarray
    breakaway: tuple = (False, False, False)
    driven: tuple = (True, True, True)
    miss: tuple = (0.0, 0.0, 0.0)     # m per finger: its reference tip centre from its contact's target


#: how the TorqueSwitch acts in the closing (module doc): "torque", the clutch slips only under the
#: breakaway torque, so from the open hand every motor closes its finger 1:3; "pregrasp", the fingers keep
#: the pregrasp's breakaway state (a finger relying on one closes with its outer joint alone)
CLUTCH_MODES = ("torque", "pregrasp")


class _FingerMotor:
    """Finger k's joints and tip centre (TCP frame) as functions of the motor counts; ``q0``: the counts of
    the closing's reference, where the tip centre is on the contact's tangent plane (the pregrasp's counts
    when the finger reaches its contact there)."""

    def __init__(self, k: int, g: HandPregrasp, clutch: str = "torque"):
        if clutch not in CLUTCH_MODES:
            raise InputError(f"clutch {clutch!r} is not one of {', '.join(CLUTCH_MODES)}", field="clutch")
        self.k, self.g = k, g
        drives = g.details.get("finger_drive") if g.details else None
        independent = bool(g.details) and g.details.get("finger_model") == "independent"
        self.drive = None if drives is None or independent else drives[k]
        i0, o0 = g.joints.inner[k], g.joints.outer[k]
        self.i0, self.o0 = i0, o0
        self.spread = hand.spread_angles(g.joints.spread)[k]
        self.b, self.u = hand.finger_base(k), hand.finger_direction(k, self.spread)
        self.n_in = -(g.tcp.rotation.T @ g.normals[k])      # inward contact normal, TCP frame
        self.target = g.tcp.actInv(np.asarray(g.targets[k], float))  # the tip centre's goal, TCP frame
        if self.drive is None:  # no motor state: 1:3 from the joints (counts = inner-joint counts)
            self.q0 = i0 / ts.INNER_RAD_PER_COUNT
        elif clutch == "torque" and self.drive.broke_away:
            # from the open hand the clutch stays engaged (no torque slips it in free motion): 1:3 all the way;
            # the reference is where that tip crosses the contact's tangent plane, off the contact by the
            # coupled joint error of the pregrasp
            self.drive = ts.coupled_drive(0.0, rate_after=self.drive.rate_after)
            self.q0 = self._plane_crossing()
        else:
            self.q0 = self.drive.counts
        self.p0 = self.tip(np.array(self.q0))[0]

    def _plane_crossing(self) -> float:
        """Counts at which the engaged finger's tip centre first crosses the contact's tangent plane (the
        plane through the target normal to the contact normal), closing from the open hand."""
        grid = np.linspace(0.0, ts.COUNTS_MAX, 17501)
        h = (self.tip(grid)[0] - self.target) @ self.n_in
        cross = np.nonzero((h[:-1] < 0) & (h[1:] >= 0))[0]
        if len(cross) == 0:
            raise InputError(f"finger {self.k + 1}: closing with the clutch engaged, its tip never reaches its "
                             "contact's tangent plane", field="clutch")
        i = int(cross[0])
        return float(brentq(lambda q: float((self.tip(np.array(q))[0] - self.target) @ self.n_in), grid[i], grid[i + 1],
                            xtol=1e-9))

    def miss(self) -> float:
        """Distance (m) between the tip centre at the reference counts and the contact's target."""
        return float(np.linalg.norm(self.p0 - self.target))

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

    def _range(self) -> tuple[float, float]:
        """The counts the finger can take (the motor's encoder range; the joints' own ranges for 1:3 motion)."""
        if self.drive is not None:
            return 0.0, ts.COUNTS_MAX
        lo = max(self.q0 + (coupling.INNER_RANGE[0] - self.i0) / ts.INNER_RAD_PER_COUNT, 0.0)
        hi = self.q0 + min(coupling.INNER_RANGE[1] - self.i0, 3.0 * (hand.OUTER_LIMIT - self.o0)) / ts.INNER_RAD_PER_COUNT
        return lo, hi

    def _along(self, q) -> np.ndarray:
        """The tip's advance (m) along the inward contact normal from the reference ``q0`` at counts q (array)."""
        p, _ = self.tip(np.asarray(q, float))
        return (p - self.p0) @ self.n_in

    def reach(self) -> float:
        """The largest advance (m) along the inward contact normal past the pregrasp that closing the motor
        gives within the ranges: where the outer joint reaches its stop (the motor stalls) or the tip's
        path turns away from the object."""
        grid = np.linspace(self.q0, self._range()[1], 2001)
        along = self._along(grid)
        i = int(np.argmax(along))
        if 0 < i < len(grid) - 1:  # an interior maximum: refine it
            from scipy.optimize import minimize_scalar
            res = minimize_scalar(lambda q: -float(self._along(np.array(q))), bounds=(grid[i - 1], grid[i + 1]),
                                  method="bounded", options={"xatol": 1e-6})
            return float(max(-res.fun, along[i]))
        return float(along[i])

    def counts_for(self, along: float) -> float:
        """Motor counts at which the tip has moved ``along`` (m) along the inward contact normal from the
        reference ``q0`` (negative: opened)."""
        if along == 0.0:
            return float(self.q0)
        k = self.k

        def f(q):
            return float(self._along(np.asarray(q, float))) - along

        lo, hi = self._range()
        grid = np.linspace(self.q0, hi if along > 0 else lo, 2001)
        vals = self._along(grid) - along   # the bracket only: brentq refines on f
        cross = np.nonzero(np.sign(vals[1:]) != np.sign(vals[:-1]))[0]
        if len(cross) == 0:
            reach = float(np.max(vals + along) if along > 0 else np.min(vals + along))
            word = "closing" if along > 0 else "opening"
            raise InputError(f"finger {k + 1}: {word} moves its tip at most {abs(reach) * 1000:.1f} mm along the "
                             f"contact normal within the motor and joint ranges, not {abs(along) * 1000:.1f} mm",
                             field="depth")
        i = int(cross[0])
        return brentq(f, grid[i], grid[i + 1], xtol=1e-9)


def finger_reach(pregrasp: HandPregrasp, clutch: str = "torque") -> np.ndarray:
    """Per hand finger (3,), the largest advance (m) along its inward contact normal past the reference that
    closing its motor gives (:meth:`_FingerMotor.reach`: the outer joint on its stop or the path turning
    away from the object). A finger that closes with its outer joint alone reaches a few mm at most."""
    return np.array([_FingerMotor(k, pregrasp, clutch).reach() for k in range(3)])


def closing_motion(pregrasp: HandPregrasp, times, depth, *, start_gap: float = 0.0,
                   frame: pin.SE3 | None = None, clutch: str = "torque") -> ClosingMotion:
    """Tip centre paths and velocities while the motors close the fingers from the pregrasp (module doc).
    ``depth``: m past the pregrasp, one for every finger or one per hand finger (3,)."""
    t = np.asarray(times, float).reshape(-1)
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise InputError("times must be at least 2 increasing values (s)", field="times")
    depths = np.broadcast_to(np.asarray(depth, float), (3,))
    if np.any(depths < 0) or start_gap < 0:
        raise InputError("depth and start_gap are distances (m), not negative", field="depth")
    frame = pin.SE3.Identity() if frame is None else frame
    world_tcp = frame * pregrasp.tcp
    tau = (t - t[0]) / (t[-1] - t[0])
    pos = np.empty((len(t), 3, 3))
    vel = np.empty_like(pos)
    inner = np.empty((len(t), 3))
    outer = np.empty_like(inner)
    counts = np.empty_like(inner)
    fingers = [_FingerMotor(k, pregrasp, clutch) for k in range(3)]
    for k, m in enumerate(fingers):
        q0, q1 = m.counts_for(-start_gap), m.counts_for(float(depths[k]))
        q = q0 + tau * (q1 - q0)
        rate = (q1 - q0) / (t[-1] - t[0])
        inner[:, k], outer[:, k], _, _ = m.joints(q)
        counts[:, k] = q
        p, dp = m.tip(q)
        pos[:, k] = transform_points(world_tcp, p)
        vel[:, k] = (dp @ world_tcp.rotation.T) * rate
    return ClosingMotion(times=t, positions=pos, velocities=vel, inner=inner, outer=outer, counts=counts,
                         breakaway=tuple(m.broke_away for m in fingers),
                         driven=tuple(m.drive is not None for m in fingers),
                         miss=tuple(m.miss() for m in fingers))


def finger_closing_paths(pregrasp: HandPregrasp, times, depth, *, start_gap: float = 0.0,
                         frame: pin.SE3 | None = None, clutch: str = "torque") -> np.ndarray:
    """Tip hemisphere centre positions (T, 3, 3) m over ``times``; see :func:`closing_motion` for velocities."""
    return closing_motion(pregrasp, times, depth, start_gap=start_gap, frame=frame, clutch=clutch).positions
