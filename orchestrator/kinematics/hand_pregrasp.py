"""Hand pregrasp (the paper's Algorithm 2): palm placement and finger joints reaching 3 contacts.

Geometry: the TCP axis (palm Z) passes through the contact triangle's centroid C_T, normal to the
triangle, the palm on the outside; TCP = C_T + L * n_out. Each finger must put its tip hemisphere
centre at contact + R * outward normal. Unknowns: which finger takes which contact (finger 3
opposes fingers 1 and 2: 6 assignments), the rotation psi of the hand about its axis, the distance
L, the spread q_M4 and the three finger counts q_M1..q_M3 (inner = q/125 deg, outer = q/375 deg).

Joint error of a finger: its exact inverse kinematics (own spread, independent inner and outer
joints) against the joints the hand can take (shared spread, finger 3 unspread, and the finger model:
see below); the largest of the three differences. A solution is accepted when every finger's error is
under 2 degrees (the paper's criterion).

Finger models (``finger_model``): ``"coupled"``, outer = inner/3 as one motor drives both in free motion
(eq. 3; each fingertip moves on one curve); ``"breakaway"``, the BH8-280 TorqueSwitch
(:mod:`.torque_switch`): coupled until the inner link is stopped, then the outer joint alone, so a finger
reaches every pair with outer >= inner/3. The breakaway search first solves the coupled problem and keeps
it when it is accepted; otherwise it searches with the breakaway set, preferring the pose with the least
total breakaway offset (outer - inner/3), and a finger whose coupled error at that pose is under the
tolerance stays coupled; the others break away at their inner angle. ``"independent"``: inner and outer
solved separately (a per-joint IK; the outer may even lag the coupling, which the motor cannot do).

The spread errors depend on psi only; for each assignment psi is searched on a 1-degree grid, then L
on a 1 mm grid, then both are refined together (Nelder-Mead) from the three best starts. The palm
side: the preferred one (see :func:`grasp_axis`), else the other.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from ..errors import InputError
from . import coupling, hand, torque_switch
from .frames import frame_from_z, inverse_transform_points, transform_points

ACCEPT_ERROR = math.radians(2.0)
FINGER_MODELS = ("coupled", "breakaway", "independent")
#: the model used when neither ``finger_model`` nor ``coupled`` is given. "coupled" keeps the behaviour
#: the existing callers and tests were written for; the pipeline and the CLI should pass
#: finger_model="breakaway" (flipping this constant changes the default of every function here)
DEFAULT_FINGER_MODEL = "coupled"
_TIE_WEIGHT = 0.05  # weight of the coupling offsets in the search cost (only breaks near-ties)
PALM_CLEARANCE = 0.005  # m between the palm plane and the object when object points are given
L_RANGE = (0.0, 0.20)  # m, TCP to triangle centroid
_TIP_REACH = hand.AW + hand.A1 + hand.A2 + math.hypot(hand.A3, hand.D3)  # farthest tip from the palm axis


@dataclass(frozen=True)
class HandPregrasp:
    """Result of :func:`solve_hand_pregrasp`; frames and lengths in the object frame, m and rad.

    ``q_m``: motor counts q_M1..q_M4 (floats; round for the controller); for the "independent" finger
    model q_M1..q_M3 are inner-joint counts (inner / (1/125 deg)), the motor counts are in
    ``details['motor_counts']``. ``joints``: the joint angles the counts command (through the
    TorqueSwitch model for fingers that break away: the inner joint held at its breakaway angle).
    ``tcp``: TCP pose (palm centre on the finger base plane, Z toward the object). ``assignment[k]``:
    index of the input contact taken by finger k+1. ``contacts``, ``normals``, ``targets`` (tip centre
    goals) are ordered by finger. ``joint_error`` (rad) and ``tip_error`` (m)
    per finger. ``reason`` says why not when ``ok`` is False (the fields then hold the best attempt).
    ``details``: ``finger_model``, ``search`` (the finger set of the returned solution), ``coupled`` (no
    finger off the 1:3 coupling), ``coupling_offset`` (outer - inner/3, rad), ``finger_drive``
    (:class:`.torque_switch.FingerDrive` per finger, None if the motor cannot reach it),
    ``motor_counts``, ``motor_reachable``, ``breakaway`` (bool per finger), ``breakaway_inner`` (rad),
    ``breakaway_counts``, ``breakaway_force`` (N along the inward normal that slips the clutch at the
    pregrasp), ``breakaway_torque`` (N m), ``L_min``.
    """

    ok: bool
    q_m: tuple[float, float, float, float]
    joints: coupling.HandJoints
    tcp: pin.SE3
    distance: float
    psi: float
    assignment: tuple[int, int, int]
    contacts: np.ndarray
    normals: np.ndarray
    targets: np.ndarray
    joint_error: tuple[float, float, float]
    tip_error: tuple[float, float, float]
    tip_radius: float
    reason: str = ""
    details: dict = field(default_factory=dict, compare=False)

    def tips(self) -> np.ndarray:
        """Tip hemisphere centres reached by the commanded joints, object frame (3, 3) m."""
        return transform_points(self.tcp, hand.tips_tcp(self.joints))


def check_contacts(points, normals, *, source: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate 3 contact points (m) and outward normals; returns arrays with unit normals."""
    try:
        p = np.asarray(points, dtype=float).reshape(3, 3)
        n = np.asarray(normals, dtype=float).reshape(3, 3)
    except (TypeError, ValueError):
        raise InputError("expected 3 contact points and 3 normals of 3 numbers each", source=source,
                         field="points/normals") from None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise InputError("contact points and normals must be finite", source=source, field="points/normals")
    norms = np.linalg.norm(n, axis=1)
    if np.any(norms < 1e-9):
        raise InputError(f"normal {int(np.argmin(norms)) + 1} has zero length", source=source, field="normals")
    area2 = np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
    if area2 < 1e-8:  # twice the area, m^2: about 0.1 mm wide triangles of 10 cm sides
        raise InputError("the 3 contact points are (nearly) collinear: no grasp plane", source=source, field="points")
    return p, n / norms[:, None]


def grasp_axis(points: np.ndarray, normals: np.ndarray, *, center=None, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(C_T, n_out): the centroid and the triangle normal on the side the palm comes from.

    The side is the one the contact normals lean to; if they do not (contacts around an equator),
    the side of C_T away from ``center`` (the object's centre); if C_T is at the centre, ``up``.
    """
    c_t = points.mean(axis=0)
    n = np.cross(points[1] - points[0], points[2] - points[0])
    n /= np.linalg.norm(n)
    for cue in (normals.sum(axis=0), None if center is None else c_t - np.asarray(center, float), np.asarray(up, float)):
        if cue is not None and abs(float(np.dot(cue, n))) > 1e-6:
            return c_t, n * math.copysign(1.0, float(np.dot(cue, n)))
    return c_t, n


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _finger_exact(k: int, t: np.ndarray):
    """Exact spread, signed rho, h of finger k for targets t (..., 3) in the TCP frame."""
    b = hand.finger_base(k)
    dx, dy = t[..., 0] - b[0], t[..., 1] - b[1]
    phi = np.arctan2(dy, dx)
    r = np.hypot(dx, dy)
    # phi = r_k*Theta - (pi/2)*j_k; finger 3 (r = 0) has no spread: its "spread" is the plane error.
    if hand.R_SIGN[k] == 0:
        theta = _wrap(phi - math.pi / 2)
    else:
        theta = _wrap(hand.R_SIGN[k] * (phi + (math.pi / 2) * hand.J_SIGN[k]))
    # the target may also be reached across the spread axis (rho < 0) with the opposite direction
    theta_back = _wrap(theta + math.pi)
    use_back = np.abs(theta_back - np.clip(theta_back, 0, math.pi)) < np.abs(theta - np.clip(theta, 0, math.pi)) \
        if hand.R_SIGN[k] != 0 else np.abs(theta_back) < np.abs(theta)
    theta = np.where(use_back, theta_back, theta)
    rho = np.where(use_back, -r, r)
    return theta, rho, t[..., 2]


def resolve_finger_model(finger_model: str | None = None, coupled: bool | None = None) -> str:
    """The finger model from the new ``finger_model`` keyword or the older ``coupled`` flag
    (True: "coupled", False: "independent"); neither: :data:`DEFAULT_FINGER_MODEL`."""
    if finger_model is None:
        if coupled is None:
            return DEFAULT_FINGER_MODEL
        return "coupled" if coupled else "independent"
    if finger_model not in FINGER_MODELS:
        raise InputError(f"finger model {finger_model!r} is not one of {', '.join(FINGER_MODELS)}", field="finger_model")
    if coupled is not None and bool(coupled) != (finger_model == "coupled"):
        raise InputError(f"coupled={coupled} contradicts finger_model={finger_model!r}: give one of them",
                         field="finger_model")
    return finger_model


def _commands(inner, outer, model: str):
    """Joint angles the hand takes for the exact IK (inner, outer) under a finger model (arrays, rad)."""
    if model == "independent":
        return np.clip(inner, *coupling.INNER_RANGE), np.clip(outer, 0.0, hand.OUTER_LIMIT)
    if model == "breakaway":
        return torque_switch.project_reachable(inner, outer)
    # coupled: the minimax compromise between inner and 3 * outer (both errors equal)
    cmd_inner = np.clip(0.75 * (inner + outer), *coupling.INNER_RANGE)
    return cmd_inner, cmd_inner / 3.0


def _errors(targets_tcp0: np.ndarray, psi, L, model="coupled"):
    """Per-finger error breakdown for hand rotations psi and distances L (broadcast arrays).

    ``targets_tcp0``: (3, 3) tip goals, finger-ordered, in the psi = 0, L = 0 TCP frame. ``model``: a
    finger model (True/False: "coupled"/"independent", as before).
    Returns dict of arrays (..., 3): spread, inner, outer errors (rad), commanded inner and outer (rad),
    common spread (rad), reach gap (m); and the search cost (...).
    """
    if isinstance(model, bool):
        model = "coupled" if model else "independent"
    psi = np.asarray(psi, float)[..., None]
    L = np.asarray(L, float)[..., None]
    c, s = np.cos(psi), np.sin(psi)
    x0, y0, z0 = targets_tcp0[:, 0], targets_tcp0[:, 1], targets_tcp0[:, 2]
    t = np.stack(np.broadcast_arrays(c * x0 + s * y0, -s * x0 + c * y0, z0 + L), -1)  # R_z(psi)^T, shifted
    thetas, rhos, hs = zip(*(_finger_exact(k, t[..., k, :]) for k in range(3)))
    theta = np.stack(thetas, -1)
    common = np.clip(0.5 * (theta[..., 0] + theta[..., 1]), *coupling.SPREAD_RANGE)
    cmd_spread = np.stack([common, common, np.zeros_like(common)], -1)
    e_spread = np.abs(theta - cmd_spread)
    inner, outer, gap = hand.planar_ik(np.stack(rhos, -1), np.stack(hs, -1))
    cmd_inner, cmd_outer = _commands(inner, outer, model)
    e_inner = np.abs(inner - cmd_inner)
    e_outer = np.abs(outer - cmd_outer)
    total = np.fmax(e_spread, np.fmax(e_inner, e_outer))
    total = np.where(np.isnan(inner), np.inf, total)
    # the search minimises the worst finger; with independent joints or the breakaway many L are exact,
    # so it also prefers the one closest to the free-motion coupling (the weight only breaks near-ties)
    cost = np.max(total, axis=-1)
    if model == "independent":
        cost = cost + _TIE_WEIGHT * np.nan_to_num(np.max(np.abs(cmd_outer - cmd_inner / 3.0), axis=-1))
    elif model == "breakaway":
        cost = cost + _TIE_WEIGHT * np.nan_to_num(np.sum(np.maximum(cmd_outer - cmd_inner / 3.0, 0.0), axis=-1))
    return {"total": total, "cost": cost, "spread": e_spread, "inner": e_inner, "outer": e_outer, "cmd_inner": cmd_inner,
            "cmd_outer": cmd_outer, "common": common, "gap": gap, "exact_inner": inner, "exact_outer": outer}


def _l_min(c_t, n_out, object_points) -> float:
    """Smallest L keeping every object point at least PALM_CLEARANCE in front of the palm plane."""
    if object_points is None:
        return L_RANGE[0]
    ext = float(np.max((np.asarray(object_points, float) - c_t) @ n_out))
    return max(L_RANGE[0], ext + PALM_CLEARANCE)


def solve_hand_pregrasp(points, normals, *, tip_radius: float = hand.TIP_RADIUS, object_points=None,
                        center=None, up=(0.0, 0.0, 1.0), accept: float = ACCEPT_ERROR,
                        coupled: bool | None = None, finger_model: str | None = None,
                        breakaway_torque: float = torque_switch.BREAKAWAY_TORQUE,
                        rate_after: float = torque_switch.RATE_AFTER_BREAKAWAY) -> HandPregrasp:
    """Algorithm 2 for 3 contacts (m) and outward normals in the object frame.

    ``object_points``: optional (N, 3) points of the object (mesh nodes, m) the palm must stay clear of;
    without them the palm may be placed inside the object. ``center``/``up`` pick the palm side when
    the normals do not (see :func:`grasp_axis`); if that side fails (or is under the object, against
    ``up``), the other side is solved too and the better kept, a palm under the object only when
    nothing else works; ``up=None``: no such preference.

    ``finger_model`` (module doc): "coupled" holds every outer joint at a third of its inner joint, as the
    counts command in free motion, so ``q_m`` reproduces ``joints``; "breakaway" (the TorqueSwitch) takes
    the coupled solution when it is accepted, else lets fingers break away (their outer joint ahead of
    the coupling); ``q_m`` are then the motor counts through :mod:`.torque_switch`, and
    ``details['finger_drive']`` / ``details['breakaway']`` say which fingers rely on a breakaway, at which
    inner angle and counts; ``details['breakaway_force']`` is the tip force along the inward normal that
    slips the clutch (``breakaway_torque``, N m) at the pregrasp; "independent" solves inner and outer
    independently (``q_m`` are then inner-joint counts, as before; the outer joint is ahead of or behind
    the coupling by ``details['coupling_offset']``). The older ``coupled`` flag still works (True:
    "coupled", False: "independent"); neither given: :data:`DEFAULT_FINGER_MODEL`. Never raises for an
    unreachable grasp: look at ``ok``.
    """
    model = resolve_finger_model(finger_model, coupled)
    if not (0.0 < tip_radius < 0.05):
        raise InputError(f"tip radius {tip_radius * 1000:g} mm is outside (0, 50) mm", field="tip_radius")
    if not breakaway_torque > 0 or not rate_after > 0:
        raise InputError("the breakaway torque and the outer rate after a breakaway must be positive",
                         field="breakaway_torque")
    p, n = check_contacts(points, normals)
    if center is None and object_points is not None:
        center = np.asarray(object_points, float).mean(axis=0)
    c_t, n_out = grasp_axis(p, n, center=center, up=up)
    # both sides of the triangle are outside the object; try the preferred one, then the other, and keep
    # the best: never from under the object (against ``up``) if avoidable, then solved, then least error
    up_v = None if up is None else np.asarray(up, float)

    def rank(r):
        below = up_v is not None and float(np.dot(-r.tcp.rotation[:, 2], up_v)) < -0.1
        return (below, not r.ok, max(r.joint_error))

    opts = _Options(tip_radius, object_points, accept, model, breakaway_torque, rate_after)
    first = _solve_side(p, n, c_t, n_out, opts)
    if rank(first)[:2] == (False, False):  # solved from the preferred side
        return first
    return min([first, _solve_side(p, n, c_t, -n_out, opts)], key=rank)


@dataclass(frozen=True)
class _Options:
    tip_radius: float
    object_points: object
    accept: float
    model: str
    breakaway_torque: float
    rate_after: float


def _solve_side(p, n, c_t, n_out, opts: _Options) -> HandPregrasp:
    """Algorithm 2 with the palm on the ``n_out`` side of the triangle; the breakaway model prefers the
    coupled solution."""
    if opts.model != "breakaway":
        return _search_side(p, n, c_t, n_out, opts, opts.model)
    coupled = _search_side(p, n, c_t, n_out, opts, "coupled")
    if coupled.ok:
        return coupled
    broken = _search_side(p, n, c_t, n_out, opts, "breakaway")
    return broken if broken.ok or max(broken.joint_error) <= max(coupled.joint_error) else coupled


def _search_side(p, n, c_t, n_out, opts: _Options, search: str) -> HandPregrasp:
    """Algorithm 2 on one side with the ``search`` finger set ("coupled", "breakaway", "independent");
    the result is labelled with ``opts.model``."""
    tip_radius, object_points, accept = opts.tip_radius, opts.object_points, opts.accept
    base = frame_from_z(c_t, -n_out)  # psi = 0 palm frame at C_T (L = 0)
    targets = p + tip_radius * n
    t0_all = inverse_transform_points(base, targets)  # (3, 3), rows: input contacts
    l_lo = _l_min(c_t, n_out, object_points)
    if l_lo > L_RANGE[1]:
        raise_far = (f"the object extends {l_lo * 1000:.0f} mm from the grasp plane toward the palm; the fingers "
                     f"reach at most {L_RANGE[1] * 1000:.0f} mm")
        res = _result((0, 1, 2), 0.0, L_RANGE[1], p, n, base, targets, t0_all, l_lo, opts, search)
        return dataclasses.replace(res, ok=False, reason=raise_far)
    psi_grid = np.radians(np.arange(0.0, 360.0, 1.0))
    l_grid = np.arange(l_lo, L_RANGE[1] + 1e-9, 0.001)

    # coarse: per assignment, the best local minima of the spread error over psi (independent of L;
    # the grid is periodic), then the best L on the grid for each
    starts = []
    for perm in itertools.permutations(range(3)):
        t0 = t0_all[list(perm)]
        spread_err = np.max(_errors(t0, psi_grid, 0.1, search)["spread"], axis=-1)
        minima = np.nonzero((spread_err <= np.roll(spread_err, 1)) & (spread_err <= np.roll(spread_err, -1)))[0]
        for i in minima[np.argsort(spread_err[minima])][:3]:
            if spread_err[i] > max(4 * accept, math.radians(10)):
                continue
            cost_l = _errors(t0, psi_grid[i], l_grid, search)["cost"]
            j = int(np.argmin(cost_l))
            starts.append((float(cost_l[j]), perm, np.array([psi_grid[i], l_grid[j]])))
    # fine: refine psi and L together from the three best starts
    best = None
    for _, perm, x0 in sorted(starts, key=lambda s: s[0])[:3]:
        t0 = t0_all[list(perm)]

        def cost(x, t0=t0):
            if not (l_lo <= x[1] <= L_RANGE[1]):
                return 1e3 + abs(x[1])
            v = float(_errors(t0, x[0], x[1], search)["cost"])
            return v if math.isfinite(v) else 1e3
        res = minimize(cost, x0, method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-7, "initial_simplex": [x0, x0 + [0.01, 0], x0 + [0, 0.002]]})
        x = res.x if res.fun <= cost(x0) else x0
        score = cost(x)
        if best is None or score < best[0]:
            best = (score, perm, float(x[0]), float(x[1]))
    if best is None:  # no assignment even gets the spreads within 10 deg
        return _unreachable_plane(p, n, base, targets, t0_all, psi_grid, opts, search)
    return _result(best[1], best[2], best[3], p, n, base, targets, t0_all, l_lo, opts, search)


def _finger_drives(e: dict, coupled_e: dict | None, opts: _Options, search: str):
    """Per finger: the commanded (inner, outer), the motor state (None if the motor cannot get there) and
    the joint error. In a breakaway search a finger stays coupled when its coupled error is accepted."""
    out = []
    for k in range(3):
        inner, outer, err = float(e["cmd_inner"][k]), float(e["cmd_outer"][k]), float(e["total"][k])
        if search == "breakaway" and coupled_e is not None and float(coupled_e["total"][k]) < opts.accept:
            inner, outer, err = float(coupled_e["cmd_inner"][k]), float(coupled_e["cmd_outer"][k]), float(coupled_e["total"][k])
        if not (math.isfinite(inner) and math.isfinite(outer)):
            inner, outer = 0.0, 0.0
        if search == "coupled" or (search == "breakaway" and abs(outer - inner / 3.0) <= torque_switch.COUPLING_TOL):
            drive = torque_switch.coupled_drive(inner, rate_after=opts.rate_after)
            outer = drive.outer
        else:
            try:
                drive = torque_switch.drive_for_joints(inner, outer, rate_after=opts.rate_after)
            except InputError:
                drive = None  # independent joints behind the coupling (or beyond the counts)
        out.append((inner, outer, drive, err))
    return out


def _result(perm, psi, L, p, n, base, targets, t0_all, l_lo, opts: _Options, search: str) -> HandPregrasp:
    tip_radius, accept, model = opts.tip_radius, opts.accept, opts.model
    perm = tuple(int(i) for i in perm)
    t0 = t0_all[list(perm)]
    e = _errors(t0, psi, L, search)
    coupled_e = _errors(t0, psi, L, "coupled") if search == "breakaway" else None
    fingers = _finger_drives(e, coupled_e, opts, search)
    joints = coupling.HandJoints(spread=float(e["common"]), inner=tuple(f[0] for f in fingers),
                                 outer=tuple(f[1] for f in fingers))
    if model == "independent":  # as before: inner-joint counts
        q_f = tuple(coupling.inner_to_counts(v) for v in joints.inner)
    else:
        q_f = tuple(f[2].counts for f in fingers)
    q_m = q_f + (coupling.spread_to_counts(joints.spread),)
    tcp = base * pin.SE3(pin.utils.rotate("z", psi), np.array([0.0, 0.0, -L]))
    tips = transform_points(tcp, hand.tips_tcp(joints))
    tip_err = tuple(float(v) for v in np.linalg.norm(tips - targets[list(perm)], axis=1))
    jerr = tuple(f[3] for f in fingers)
    ok = all(v < accept for v in jerr)
    reason = ""
    if not ok:
        k = int(np.argmax(jerr))
        if not math.isfinite(jerr[k]):
            reason = (f"finger {k + 1} cannot reach its contact (point {perm[k] + 1}): tip target "
                      f"{float(e['gap'][k]) * 1000:.1f} mm outside its workspace")
        else:
            src = coupled_e if coupled_e is not None and float(coupled_e["total"][k]) == jerr[k] else e
            reason = (f"finger {k + 1} (contact {perm[k] + 1}) misses by {math.degrees(jerr[k]):.2f} deg "
                      f"> {math.degrees(accept):g} deg (spread {math.degrees(float(src['spread'][k])):.2f}, "
                      f"inner {math.degrees(float(src['inner'][k])):.2f}, outer {math.degrees(float(src['outer'][k])):.2f} deg; "
                      f"tip centre {tip_err[k] * 1000:.1f} mm from its target)")
        if abs(L - l_lo) < 1e-4 and l_lo > L_RANGE[0]:
            reason += f"; the palm is as close as the object allows (L = {L * 1000:.1f} mm)"
    order = list(perm)
    drives = tuple(f[2] for f in fingers)
    broke = tuple(d is not None and d.broke_away for d in drives)
    # the tip force along the inward normal that slips the clutch at the pregrasp (breakaway fingers)
    b_force = []
    for k in range(3):
        if not broke[k]:
            b_force.append(None)
            continue
        n_tcp = tcp.rotation.T @ n[order[k]]
        t_tcp = tcp.actInv(targets[order[k]])
        b_force.append(torque_switch.breakaway_force(k, joints, t_tcp - tip_radius * n_tcp, -n_tcp,
                                                     breakaway_torque=opts.breakaway_torque))
    details = {"L_min": l_lo, "finger_model": model, "search": search,
               # every outer joint at a third of its inner joint, as the motor counts command in free motion
               "coupled": model != "independent" and not any(broke),
               "coupling_offset": tuple(float(o - i / 3.0) for i, o in zip(joints.inner, joints.outer)),
               "finger_drive": drives,
               "motor_reachable": tuple(d is not None for d in drives),
               "breakaway": broke,
               "breakaway_inner": tuple(d.inner if b else None for d, b in zip(drives, broke)),
               "breakaway_counts": tuple(d.breakaway_counts if b else None for d, b in zip(drives, broke)),
               "breakaway_force": tuple(b_force),
               "breakaway_torque": opts.breakaway_torque,
               "motor_counts": tuple(None if d is None else d.counts for d in drives)}
    return HandPregrasp(ok=ok, q_m=q_m, joints=joints, tcp=tcp, distance=float(L), psi=float(psi) % (2 * math.pi),
                        assignment=perm, contacts=p[order], normals=n[order], targets=targets[order],
                        joint_error=jerr, tip_error=tip_err, tip_radius=tip_radius, reason=reason,
                        details=details)


def _unreachable_plane(p, n, base, targets, t0_all, psi_grid, opts: _Options, search: str) -> HandPregrasp:
    best = None
    for perm in itertools.permutations(range(3)):
        e = _errors(t0_all[list(perm)], psi_grid, 0.1)
        s = np.max(e["spread"], axis=-1)
        i = int(np.argmin(s))
        if best is None or s[i] < best[0]:
            best = (s[i], perm, psi_grid[i], np.argmax(e["spread"][i]))
    res = _result(best[1], best[2], 0.1, p, n, base, targets, t0_all, 0.0,
                  dataclasses.replace(opts, accept=ACCEPT_ERROR), search)
    reason = (f"no hand rotation puts the contacts in the finger planes: finger {int(best[3]) + 1} is off its "
              f"plane (or the spread of fingers 1 and 2 is asymmetric) by {math.degrees(best[0]):.1f} deg")
    return dataclasses.replace(res, ok=False, reason=reason)


def hand_can_reach(points, normals, *, tip_radius: float = hand.TIP_RADIUS, object_points=None,
                   coupled: bool | None = None, finger_model: str | None = None) -> bool:
    """Conservative reach predicate for filtering grasp triangles: True only if the full solver accepts.

    Cheap necessary checks (tip goals within the hand's reach of the palm axis) reject most triangles
    in a fraction of a millisecond; the others run :func:`solve_hand_pregrasp` (tens of ms)."""
    model = resolve_finger_model(finger_model, coupled)
    try:
        p, n = check_contacts(points, normals)
    except InputError:
        return False
    c_t, n_out = grasp_axis(p, n)
    t = p + tip_radius * n - c_t
    radial = np.linalg.norm(t - np.outer(t @ n_out, n_out), axis=1)
    if np.any(radial > _TIP_REACH):
        return False
    return solve_hand_pregrasp(p, n, tip_radius=tip_radius, object_points=object_points, finger_model=model).ok


def radial_normals(points, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Outward normals estimated as directions from ``center`` (exact on a sphere; a fallback elsewhere)."""
    d = np.asarray(points, float) - np.asarray(center, float)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def reach_predicate(surface_points, surface_normals, *, tip_radius: float = hand.TIP_RADIUS,
                    object_points=None, coupled: bool | None = None, finger_model: str | None = None, mapper=None):
    """``reach(points (3, 3) m) -> bool`` for grasp synthesis: looks each contact's normal up among the
    surface points (nearest neighbour) and calls :func:`hand_can_reach`. With ``mapper`` (``mapper(fn,
    tasks) -> results in task order``, e.g. a worker pool's map) the predicate also has ``batch(list of
    points) -> list of bool``, which evaluates several triangles through it."""
    from scipy.spatial import cKDTree

    model = resolve_finger_model(finger_model, coupled)
    pts = np.asarray(surface_points, float)
    nrm = np.asarray(surface_normals, float)
    tree = cKDTree(pts)
    obj = pts if object_points is None else object_points

    def task(points) -> tuple:
        points = np.asarray(points, float)
        return points, nrm[tree.query(points)[1]], tip_radius, obj, model

    def reach(points) -> bool:
        return reach_task(*task(points))

    if mapper is not None:
        reach.batch = lambda many: mapper(reach_task, [task(p) for p in many])
    return reach


def reach_task(points, normals, tip_radius: float, object_points, finger_model: str) -> bool:
    """:func:`hand_can_reach` with positional arguments: one task of a reach predicate's ``batch``."""
    return hand_can_reach(points, normals, tip_radius=tip_radius, object_points=object_points, finger_model=finger_model)
