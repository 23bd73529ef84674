"""The ``summary.json`` of a run: contacts, pregrasp, arm, closing, timings and versions (mm and
degrees at this boundary)."""

from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..fmu.build import file_sha256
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
                   "table_z_user_mm": float((obj.user_T_obj.translation[2] + obj.table_z_obj) * 1e3)},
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
            "finger_model": "coupled 1:3" if grasp.details.get("coupled") else "independent inner/outer",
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
            "hand_path_depth_mm": None if clo.path_depth is None else clo.path_depth * 1e3,
            "thresholds_N": [float(v) for v in r.thresholds],
            "thresholds_by_hand_finger_N": by_finger,
            "tangential_N": [float(v) for v in r.tangential],
            "equilibrium": bool(r.equilibrium),
            "equilibrium_time_s": _finite(r.equilibrium_time),
            "end_time_s": float(r.trace.time.iloc[-1]),
            "t_max_s": scn.simulation.end_time,
            "touch_times_s": [_finite(t) for t in r.touch_times],
            "residuals": {k: _finite(v) for k, v in r.residuals.items()},
            "stable": bool(r.stable),
            "reason": r.reason,
            "lift_slip_mm": [_finite(v * 1e3) for v in r.lift_slip],
            "com_drop_mm": _finite(r.com_drop * 1e3),
            "order": "thresholds_N[f] is synthesis contact f (FMU finger f); thresholds_by_hand_finger_N[k] is hand "
                     "finger k+1 (pregrasp.assignment)",
        }
        s["stable"] = bool(r.stable)
        s["reason"] = r.reason
    warnings = []
    if clo is not None and clo.path_depth is not None and clo.path_depth < scn.simulation.max_depth * 1e-3 - 1e-12:
        warnings.append(f"the hand's closing paths end {clo.path_depth * 1e3:.1f} mm past the pregrasp (joint ranges), "
                        f"not simulation.max_depth = {scn.simulation.max_depth:g} mm")
    if plan is not None and not plan.collision.ok:
        warnings.append(f"approach collision check: {plan.collision.reason}")
    if grasp is not None and not grasp.details.get("coupled") and max(abs(v) for v in s["pregrasp"]["coupling_offset_deg"]) > 2:
        warnings.append("the independent-joint pregrasp has an outer joint more than 2 deg off the 1:3 coupling "
                        "(reached on the real hand only through a TorqueSwitch breakaway)")
    s["warnings"] = warnings
    s["timings_s"] = timings
    s["versions"] = package_versions()
    return s
