"""The ``summary.json`` of a run: contacts, pregrasp, arm, closing, timings and versions (mm and
degrees at this boundary)."""

from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..fmu.build import file_sha256
from ..model.interface import out
from .resolve import RunOptions


def package_versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("softgrasp", "numpy", "scipy", "pandas", "pyarrow", "fmpy", "pin", "gmsh", "trimesh", "pydantic",
                 "PyYAML", "matplotlib", "rumoca"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    import platform

    out["python"] = platform.python_version()
    return out


def _pose(M) -> dict:
    from ..kinematics import frames

    return dict(zip(("xyz_mm", "zyz_deg"), frames.pose_to_user(M)))


def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def lift_force_change(r) -> list[float] | None:
    """(3,) the normal forces of the closing's last lift-check state over the thresholds, less 1 (None:
    no equilibrium or no lift state in the trace)."""
    if not r.equilibrium or "phase" not in r.trace or not (r.trace.phase == "lift").any():
        return None
    last = r.trace[r.trace.phase == "lift"].iloc[-1]
    return [float(last[out("fn", f)] / r.thresholds[f] - 1.0) for f in range(3)]


def threshold_report(clo, grasp) -> list[dict]:
    """Per hand finger at the threshold state: the threshold force, the motor counts q_Mk (from the motor
    paths on hand paths; else from the tip's joints through the TorqueSwitch model) and the strain-gauge
    torques tau = J^T f about the inner and outer joints (N m; f the finger's whole force on the object at
    its contact point, J the distal link's Jacobian), lever arms, the clutch torque and whether it slips."""
    from ..kinematics import torque_switch as ts
    from ..model.interface import out

    r = clo.result
    tr = r.trace[r.trace.phase == "close"] if "phase" in r.trace else r.trace
    row = tr.iloc[-1]
    shift = np.array([0.0, 0.0, clo.fmu.z_shift])
    vec = lambda stem, f: np.array([float(row[out(stem, f, ax)]) for ax in "xyz"])  # noqa: E731
    order = list(grasp.assignment)
    forces = np.array([vec("f", f) for f in order])
    tips = np.array([vec("c", f) for f in order]) - shift
    normals = np.array([vec("n", f) for f in order])
    loads = ts.threshold_loads(grasp, forces, tips=tips, normals=normals,
                               breakaway_torque=grasp.details.get("breakaway_torque", ts.BREAKAWAY_TORQUE))
    out_rows = []
    for k, (f, ld) in enumerate(zip(order, loads)):
        d = ld.as_dict()
        counts = None if r.threshold_counts is None else float(r.threshold_counts[f])
        out_rows.append({"hand_finger": k + 1, "fmu_finger": f, "threshold_N": float(r.thresholds[f]),
                         "force_norm_N": float(np.linalg.norm(forces[k])),
                         "counts": counts if counts is not None else d["counts"],
                         "counts_from": "motor path" if counts is not None else "tip joints",
                         "touch_counts": None if r.touch_counts is None else float(r.touch_counts[f]),
                         "tau_inner_Nm": _finite(d["tau_inner_Nm"]), "tau_outer_Nm": _finite(d["tau_outer_Nm"]),
                         "lever_inner_mm": _finite(d["lever_inner_mm"]), "lever_outer_mm": _finite(d["lever_outer_mm"]),
                         "inner_deg": _finite(d["inner_deg"]), "outer_deg": _finite(d["outer_deg"]),
                         "breakaway": d["breakaway"], "clutch_torque_Nm": _finite(d["clutch_torque_Nm"]),
                         "clutch_slips": bool(d["clutch_slips"]), "plane_error_mm": _finite(d["plane_error_mm"])})
    return out_rows


def _resting(rest) -> dict | None:
    """How the mesh was turned onto its resting pose (object.settle; None: the mesh as given)."""
    if rest is None:
        return None
    return {"turned": bool(rest.moved), "angle_deg": math.degrees(rest.angle), "pivots": int(rest.pivots),
            "com_offset_mm": rest.offset * 1e3, "support_nodes": list(rest.support),
            "rotation": np.asarray(rest.rotation).tolist()}


def build_summary(run: RunOptions, obj, syn, grasp, plan, clo, timings, status, stop) -> dict:
    scn = run.scenario
    g, syn = syn, syn.synthesis
    idx = list(g.indices)
    s: dict = {
        "scenario": scn.name,
        "status": status,
        "stop_after": stop,
        "inputs_sha256": run.inputs_sha256,
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "source": scn.source,
        "object": {"label": obj.label, "nodes": int(len(obj.mesh.nodes)), "tets": int(len(obj.mesh.tets)),
                   "surface_points": int(len(obj.points)), "mesh_sha256": obj.mesh.content_hash(),
                   "mass_kg": obj.mass, "com_mm": (obj.com * 1e3).tolist(),
                   "pose_user": {"xyz_mm": list(scn.object.pose.xyz_mm), "zyz_deg": list(scn.object.pose.zyz_deg)},
                   "table_z_user_mm": float((obj.user_T_obj.translation[2] + obj.table_z_obj) * 1e3),
                   "resting": _resting(obj.resting)},
        "synthesis": {"indices": idx, "points_mm": (g.points * 1e3).tolist(),
                      "normals": g.normals.tolist(), "candidate_points": g.n_candidates, "Q1": syn.q1, "Q2_mm": syn.q2 * 1e3,
                      "epsilon": None if syn.quality is None else _finite(syn.quality.epsilon),
                      "criterion": syn.criterion, "q1_max": syn.q1_max, "exact": bool(syn.exact),
                      "n_psi": syn.n_psi},
    }
    if grasp is not None:
        s["pregrasp"] = {
            "q_M": [round(v) for v in grasp.q_m], "q_M_exact": [float(v) for v in grasp.q_m],
            "assignment": [int(i) + 1 for i in grasp.assignment],
            "finger_model": grasp.details.get("finger_model"),
            "coupled": bool(grasp.details.get("coupled")),
            # the TorqueSwitch state the pregrasp relies on, per hand finger (breakaway: the inner joint held
            # at breakaway_inner_deg, the outer joint ahead of the 1:3 coupling)
            "breakaway": [bool(v) for v in grasp.details.get("breakaway", (False,) * 3)],
            "breakaway_counts": [_finite(v) for v in grasp.details.get("breakaway_counts", (None,) * 3)],
            "breakaway_inner_deg": [None if v is None else math.degrees(v)
                                    for v in grasp.details.get("breakaway_inner", (None,) * 3)],
            "breakaway_force_N": [_finite(v) for v in grasp.details.get("breakaway_force", (None,) * 3)],
            "breakaway_torque_Nm": grasp.details.get("breakaway_torque"),
            "coupling_offset_deg": [math.degrees(v) for v in grasp.details.get("coupling_offset", (0, 0, 0))],
            "joint_error_deg": [math.degrees(v) for v in grasp.joint_error],
            "tip_error_mm": [v * 1e3 for v in grasp.tip_error],
            "tcp_object": _pose(grasp.tcp)}
    if plan is not None:
        traj = plan.trajectory
        s["arm"] = {"tcp_user": _pose(plan.tcp_user), "tcp_base": _pose(plan.tcp_base),
                    "joints_deg": np.degrees(traj.waypoints["pregrasp"][:6]).tolist(),
                    "standoff_joints_deg": np.degrees(traj.waypoints["standoff"][:6]).tolist(),
                    "duration_s": float(traj.t[-1]),
                    "collision": {"ok": plan.collision.ok, "reason": plan.collision.reason, "min_table_clearance_mm": plan.collision.min_table_clearance * 1e3,
                                  "min_object_clearance_mm": plan.collision.min_object_clearance * 1e3}}
    if clo is not None:
        r = clo.result
        by_finger = [float(r.thresholds[f]) for f in grasp.assignment]
        s["closing"] = {
            "fmu": {"file": clo.fmu.path.name, "sha256": file_sha256(clo.fmu.path), "model": clo.fmu.model_name,
                    "source_key": clo.fmu.key, "reused": bool(clo.fmu.cached)},
            # every parameter the closing set on the FMU (material, numerics, the fingertips' initial centres)
            "parameters_SI": dict(r.parameters) or dict(run.body_parameters),
            "paths": scn.simulation.paths,
            # per synthesis contact (FMU finger): how far past the pregrasp its hand path goes (max_depth, or
            # where its motor stalls on the outer joint's stop / its tip's path turns away)
            "hand_path_depth_mm": None if clo.path_depth is None else [float(v) * 1e3 for v in clo.path_depth],
            # the TorqueSwitch along hand paths (hand.closing_clutch) and, per synthesis contact, how far the hand
            # path's reference tip centre (on the contact's tangent plane) is from the planned one
            "hand_path_clutch": scn.hand.closing_clutch if scn.simulation.paths == "hand" else None,
            "hand_path_miss_mm": (None if clo.paths is None or getattr(clo.paths, "miss", None) is None
                                  else [float(v) * 1e3 for v in clo.paths.miss]),
            # per synthesis contact: where the hand path meets the surface (object frame), the contact the
            # thresholds belong to and the execution force-controls (None: straight paths, the planned ones)
            "touched_points_mm": None if clo.touched is None else (np.asarray(clo.touched.points) * 1e3).tolist(),
            "touched_normals": None if clo.touched is None else np.asarray(clo.touched.normals).tolist(),
            "touched_offset_mm": None if clo.touched is None else
            [float(v) * 1e3 for v in np.linalg.norm(np.asarray(clo.touched.points) - np.asarray(clo.contacts.points), axis=1)],
            "thresholds_N": [float(v) for v in r.thresholds],
            "thresholds_by_hand_finger_N": by_finger,
            "tangential_N": [float(v) for v in r.tangential],
            "equilibrium": bool(r.equilibrium),
            # the path that ran (simulation.method, or the dynamic fallback: then the reason)
            "method": r.method,
            "method_requested": run.method,
            "fallback_reason": r.fallback_reason,
            "increments": int(r.increments),
            "touch_distances_mm": [_finite(None if d is None else d * 1e3) for d in r.touch_distances],
            "finger_advance_mm": [_finite(v * 1e3) for v in r.finger_advance],
            # physical: the largest fingertip advance at the hand's fingertip speed
            "closing_duration_s": _finite(r.closing_duration),
            "finger_speed_mm_s": run.closing.finger_speed * 1e3,
            # the dynamic path's times are pseudo-times (inertia scaled by massScale); None on the quasi-static path
            "equilibrium_pseudo_time_s": _finite(r.equilibrium_time),
            "end_pseudo_time_s": float(r.trace.time.iloc[-1]) if "time" in r.trace else None,
            "t_max_pseudo_s": scn.simulation.end_time if r.method == "dynamic" else None,
            "touch_pseudo_times_s": [_finite(t) for t in r.touch_times],
            "stats": {k: v for k, v in r.stats.items() if isinstance(v, (bool, int, float, str))},
            "residuals": {k: _finite(v) for k, v in r.residuals.items()},
            "stable": bool(r.stable),
            "reason": r.reason,
            "lift_slip_mm": [_finite(v * 1e3) for v in r.lift_slip],
            "com_drop_mm": _finite(r.com_drop * 1e3),
            "order": "thresholds_N[f] is synthesis contact f (FMU finger f); thresholds_by_hand_finger_N[k] and "
                     "thresholds_hand[k] are hand finger k+1 (pregrasp.assignment)",
        }
        # the lift check's last state against the thresholds, per synthesis contact: how the normal forces
        # redistribute when the weight comes onto the fingers (fingertips held; None: no lift state)
        s["closing"]["lift_force_change_rel"] = lift_force_change(r)
        if grasp is not None and r.equilibrium:
            s["closing"]["thresholds_hand"] = threshold_report(clo, grasp)
        s["stable"] = bool(r.stable)
        s["reason"] = r.reason
    warnings = []
    if clo is not None and clo.path_depth is not None:
        for f, d in enumerate(clo.path_depth):
            if d < scn.simulation.max_depth * 1e-3 * (1 - 1e-5):
                warnings.append(f"finger {f + 1}'s closing path ends {d * 1e3:.2f} mm past the pregrasp (its motor "
                                f"stalls there: joint ranges), not simulation.max_depth = {scn.simulation.max_depth:g} mm")
    rows = s.get("closing", {}).get("thresholds_hand") or []
    if scn.simulation.paths == "hand" and scn.hand.closing_clutch == "torque":
        for row in rows:
            if row["clutch_slips"]:
                warnings.append(f"hand finger {row['hand_finger']}'s clutch torque at the thresholds "
                                f"({row['clutch_torque_Nm']:.3f} N m) passes the breakaway torque: the TorqueSwitch "
                                "would slip, which the closing along hand paths (clutch engaged) does not model")
    change = s.get("closing", {}).get("lift_force_change_rel")
    if change is not None and scn.execution is not None:
        band = scn.execution.success.carry_band
        f = int(np.argmax(np.abs(change)))
        if abs(change[f]) > band:
            warnings.append(f"in the lift check finger {f + 1}'s normal force changes {change[f] * 100:+.1f} % from its "
                            f"threshold as the weight comes onto the fingers (fingertips held), beyond the execution's "
                            f"carry band of {band * 100:g} %: the force control must make that up during the carry")
    if plan is not None and not plan.collision.ok:
        warnings.append(f"approach collision check: {plan.collision.reason}")
    if grasp is not None and grasp.details.get("finger_model") == "independent" and max(abs(v) for v in s["pregrasp"]["coupling_offset_deg"]) > 2:
        warnings.append("the independent-joint pregrasp has an outer joint more than 2 deg off the 1:3 coupling "
                        "(reached on the real hand only through a TorqueSwitch breakaway)")
    s["warnings"] = warnings
    s["timings_s"] = timings
    s["versions"] = package_versions()
    return s
