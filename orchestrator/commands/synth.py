"""`softgrasp synth`: initial grasp synthesis (Algorithm 1) on a primitive or a mesh file.

The object's surface points, outward normals and centre of mass come from the tetrahedral mesh of
:mod:`orchestrator.geometry.meshing` (``--points-from mesh``, default; ``--nodes`` is the mesh's node count) or,
for quick large point sets, from an even sampling of the exact surface with trimesh (``--points-from
surface``; ``--nodes`` is the number of surface points). Millimetres and degrees on the command line and
in the JSON; SI inside. Output in ``--out``: synth.json and synth.png (points, triangle, centroid, COM).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

#: largest --nodes: a tet mesh for a body model, an even sampling of the surface (50,000 take ~11 s)
MAX_MESH_NODES = 2000
MAX_SURFACE_POINTS = 200_000
_PAPER_DIMS_MM = {"sphere": {"diameter": 80.0}, "cube": {"edge": 80.0}, "cylinder": {"radius": 35.0, "length": 140.0}}


def add_arguments(parser) -> None:
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--shape", choices=["sphere", "cube", "cylinder", "box"], help="primitive object (default sphere)")
    src.add_argument("--mesh", metavar="FILE", help="closed surface file (STL, OBJ, PLY), units set by --scale")
    parser.add_argument("--diameter", type=float, metavar="MM", help="sphere/cylinder diameter, mm (sphere default 80)")
    parser.add_argument("--radius", type=float, metavar="MM", help="sphere/cylinder radius, mm (cylinder default 35)")
    parser.add_argument("--edge", type=float, metavar="MM", help="cube edge, mm (default 80)")
    parser.add_argument("--length", type=float, metavar="MM", help="cylinder length, mm (default 140)")
    parser.add_argument("--size", type=float, nargs=3, metavar="MM", help="box x y z, mm")
    parser.add_argument("--axis", choices=["x", "y", "z"], default="x", help="cylinder axis (default x)")
    parser.add_argument("--scale", type=float, default=1e-3, help="metres per mesh-file unit (default 1e-3: mm)")
    parser.add_argument("--union", action="store_true", help="mesh a --mesh file of several bodies (e.g. a convex "
                        "decomposition) as their boolean union (default: such a file is refused)")
    parser.add_argument("--nodes", type=int, help="mesh node count (default: the paper's 182/162/226) or, with "
                        "--points-from surface, surface points (default 2000)")
    parser.add_argument("--points-from", choices=["mesh", "surface"], default="mesh",
                        help="surface nodes of the tet mesh (default) or an even sampling of the exact surface")
    parser.add_argument("--q1-max", type=float, default=0.3, help="largest shape quality Q1 kept, in [0, 2] (default 0.3)")
    parser.add_argument("--criterion", choices=["paper", "weighted"], default="paper",
                        help="paper: min Q2 among Q1 <= q1-max; weighted: min w_q1*Q1 + w_q2*Q2/R - w_eps*eps")
    parser.add_argument("--w-q1", type=float, default=1.0, help="weight of Q1 (weighted criterion, default 1)")
    parser.add_argument("--w-q2", type=float, default=1.0, help="weight of Q2/R, R the object's max radius (default 1)")
    parser.add_argument("--w-eps", type=float, default=0.0, help="weight of the Ferrari-Canny epsilon (default 0)")
    parser.add_argument("--mu", type=float, default=0.5, help="friction coefficient for the quality metrics (default 0.5)")
    parser.add_argument("--cone-edges", type=int, default=8, help="friction-pyramid edges (default 8)")
    parser.add_argument("--table-z", type=float, metavar="MM", help="table plane height in the object frame, mm: "
                        "contacts need z > table + margin (default: no table)")
    parser.add_argument("--on-table", action="store_true",
                        help="the object rests on a table at its lowest point: same as --table-z <min z>")
    parser.add_argument("--table-margin", type=float, default=0.0, metavar="MM", help="clearance above the table, mm")
    parser.add_argument("--max-side", type=float, metavar="MM", help="longest allowed triangle side, mm")
    parser.add_argument("--max-normal-dev", type=float, metavar="DEG",
                        help="largest angle between a contact normal and the triangle plane, deg")
    parser.add_argument("--hand-reach", action="store_true",
                        help="keep only triangles the Barrett hand can reach (kinematics.reach_predicate; "
                             "tens of ms per candidate examined)")
    parser.add_argument("--runners-up", type=int, default=5, help="alternatives listed (default 5)")
    parser.add_argument("--brute-force", action="store_true", help="enumerate all C(N,3) triangles (N <= ~300)")
    parser.add_argument("--out", metavar="DIR", help="write synth.json and synth.png here")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")


@dataclass(frozen=True, eq=False)
class ObjectPoints:
    """Surface points (K, 3) m, outward unit normals (K, 3), centre of mass (3,) m, and a label."""

    points: np.ndarray
    normals: np.ndarray
    com: np.ndarray
    label: str
    source: str


def _dims_m(args) -> tuple[str, dict]:
    shape = args.shape or "sphere"
    mm = {k: v for k, v in (("diameter", args.diameter), ("radius", args.radius), ("edge", args.edge),
                            ("length", args.length)) if v is not None}
    for k, v in mm.items():
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"must be a positive number of mm, got {v}", field=f"--{k}")
    if shape == "sphere":
        d = {"diameter": mm["diameter"]} if "diameter" in mm else (
            {"radius": mm["radius"]} if "radius" in mm else _PAPER_DIMS_MM["sphere"])
    elif shape == "cube":
        d = {"edge": mm.get("edge", _PAPER_DIMS_MM["cube"]["edge"])}
    elif shape == "cylinder":
        r = mm["radius"] if "radius" in mm else (mm["diameter"] / 2 if "diameter" in mm else 35.0)
        d = {"radius": r, "length": mm.get("length", 140.0)}
    else:
        if not args.size:
            raise InputError("a box needs --size X Y Z (mm)", field="--size")
        d = dict(zip("xyz", args.size))
    dims = {k: v / 1000.0 for k, v in d.items()}
    if shape == "cylinder":
        dims["axis"] = args.axis
    return shape, dims


def _object_points(args) -> ObjectPoints:
    """The object's surface point set, normals and COM (SI), from orchestrator.geometry.meshing or trimesh."""
    if args.nodes is not None and args.nodes < 3:
        raise InputError(f"need at least 3, got {args.nodes}", field="--nodes")
    if args.union and not args.mesh:
        raise InputError("applies to a --mesh file only", field="--union")
    most = MAX_MESH_NODES if args.points_from == "mesh" else MAX_SURFACE_POINTS
    if args.nodes is not None and args.nodes > most:
        raise InputError(f"at most {most:,} with --points-from {args.points_from}, got {args.nodes:,}", field="--nodes")
    if args.points_from == "mesh":
        from ..geometry import meshing

        if args.mesh:
            mesh = meshing.mesh_file(args.mesh, scale=args.scale, target_nodes=args.nodes, union=args.union)
        else:
            shape, dims = _dims_m(args)
            mesh = meshing.mesh_primitive(shape, dims, target_nodes=args.nodes)
        return ObjectPoints(np.asarray(mesh.surface_points()), np.asarray(mesh.surface_normals()),
                            np.asarray(mesh.center_of_mass()), mesh.name or "object",
                            f"tetrahedral mesh, {len(mesh.nodes)} nodes ({len(mesh.surface_nodes())} on the surface)")
    import trimesh

    if args.mesh:
        from ..geometry.meshing import load_surface

        surf = load_surface(args.mesh, scale=args.scale, union=args.union)
        label = Path(args.mesh).stem
    else:
        shape, dims = _dims_m(args)
        if shape == "sphere":
            r = dims.get("radius", dims.get("diameter", 0) / 2)
            surf = trimesh.creation.icosphere(subdivisions=5, radius=r)
        elif shape in ("cube", "box"):
            ext = [dims["edge"]] * 3 if shape == "cube" else [dims["x"], dims["y"], dims["z"]]
            surf = trimesh.creation.box(extents=ext)
        else:
            surf = trimesh.creation.cylinder(radius=dims["radius"], height=dims["length"], sections=256)
            if dims["axis"] != "z":
                surf.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], {"x": [1, 0, 0], "y": [0, 1, 0]}[dims["axis"]]))
        label = shape
    n = args.nodes or 2000
    pts, face = trimesh.sample.sample_surface_even(surf, n, seed=0)
    com = np.asarray(surf.center_mass, dtype=float)
    return ObjectPoints(np.asarray(pts, float) - com, np.asarray(surf.face_normals[face], float), np.zeros(3),
                        label, f"even sampling of the exact surface, {len(pts)} points (trimesh)")


def _quality_json(q):
    if q is None:
        return None
    return {"epsilon": q.epsilon, "gws_volume": q.gws_volume, "force_closure": q.force_closure, "mu": q.mu,
            "cone_edges": q.n_edges, "torque_length_mm": q.torque_length_m * 1e3}


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from ..grasp.synthesis import SynthesisConstraints, Weights, brute_force_synthesis, synthesize

    if args.out:
        from ..files import check_output_dir

        check_output_dir(args.out, field="--out")  # before any work: nothing is written on a refusal
    if args.runners_up < 0:
        raise InputError(f"must be >= 0, got {args.runners_up}", field="--runners-up")
    if not (0.0 <= args.q1_max <= 2.0):            # fail before meshing; synthesize checks it too
        raise InputError(f"must be in [0, 2] (0 equilateral, 2 degenerate), got {args.q1_max}", field="q1_max")
    obj = _object_points(args)
    mm = 1e-3
    if args.on_table and args.table_z is not None:
        raise InputError("give --on-table or --table-z, not both", field="--on-table")
    table_z = float(obj.points[:, 2].min()) / mm if args.on_table else args.table_z
    reach = None
    if args.hand_reach:
        from ..kinematics import reach_predicate

        reach = reach_predicate(obj.points, obj.normals, object_points=obj.points)
    cons = SynthesisConstraints(
        z_table=None if table_z is None else table_z * mm, reach=reach,
        table_margin=args.table_margin * mm,
        max_side=None if args.max_side is None else args.max_side * mm,
        max_normal_deviation=None if args.max_normal_dev is None else math.radians(args.max_normal_dev))
    weights = Weights(w_q1=args.w_q1, w_q2=args.w_q2, w_eps=args.w_eps)
    kw = dict(normals=obj.normals, q1_max=args.q1_max, criterion=args.criterion, weights=weights,
              constraints=cons, n_runner_up=args.runners_up, mu=args.mu, n_edges=args.cone_edges)
    t0 = time.perf_counter()
    if args.brute_force:
        if len(obj.points) > 400:
            raise InputError(f"{len(obj.points)} points is too many for the brute force (C(N,3) triangles); "
                             "drop --brute-force", field="--brute-force")
        res = brute_force_synthesis(obj.points, obj.com, **kw)
    else:
        res = synthesize(obj.points, obj.com, **kw)
    dt = time.perf_counter() - t0

    console = Console()
    n_psi = "-" if res.n_psi is None else (f"{res.n_psi}" if res.n_psi_method == "exact"
                                            else f"~{res.n_psi} +/- {res.n_psi_stderr:.0f} (Monte Carlo)")
    console.print(f"[bold]{obj.label}[/]: {len(obj.points)} surface points ({obj.source}); "
                  f"COM {np.round(obj.com * 1e3, 3).tolist()} mm")
    console.print(f"|Gamma| = {res.n_gamma}, |Psi| (Q1 <= {res.q1_max:g} and constraints) = {n_psi}; "
                  f"{res.stats.method}, {dt:.3f} s, " + ("exact" if res.exact else
                  f"NOT certified exact (an unexamined triangle could score at most {res.stats.gap_bound:.4g} lower)"))
    table = Table(show_header=True, header_style="bold")
    for col in ("rank", "nodes", "Q1", "Q2 (mm)", "score", "epsilon"):
        table.add_column(col, justify="right")
    score_unit = 1e3 if res.criterion == "paper" else 1.0
    for rank, c in enumerate(res.candidates[:1 + args.runners_up], 1):
        table.add_row(str(rank), " ".join(map(str, c.indices)), f"{c.q1:.4f}", f"{c.q2 * 1e3:.4f}",
                      f"{c.score * score_unit:.4f}", "-" if c.epsilon is None else f"{c.epsilon:.4f}")
    console.print(table)
    q = res.quality
    if q is not None:
        console.print(f"chosen grasp: force closure {'yes' if q.force_closure else 'no'} (mu = {q.mu:g}, "
                      f"{q.n_edges}-edge cones), epsilon = {q.epsilon:.4f}, GWS volume = {q.gws_volume:.3g} "
                      f"(torques / {q.torque_length_m * 1e3:.1f} mm)")

    if args.out:
        idx = list(res.indices)

        def cand(c):
            return {"indices": list(c.indices), "q1": c.q1, "q2_mm": c.q2 * 1e3,
                    "score": c.score * score_unit, "epsilon": c.epsilon}

        doc = {
            "object": {"label": obj.label, "source": obj.source, "n_points": len(obj.points),
                       "com_mm": (obj.com * 1e3).tolist()},
            "criterion": res.criterion, "score_unit": "mm" if res.criterion == "paper" else "dimensionless",
            "q1_max": res.q1_max,
            "constraints": {"table_z_mm": table_z, "table_margin_mm": args.table_margin,
                            "max_side_mm": args.max_side, "max_normal_dev_deg": args.max_normal_dev,
                            "hand_reach": bool(args.hand_reach)},
            "weights": {"w_q1": args.w_q1, "w_q2": args.w_q2, "w_eps": args.w_eps} if res.criterion == "weighted" else None,
            "indices": idx,
            "points_mm": (res.points * 1e3).tolist(),
            "normals": obj.normals[idx].tolist(),
            "centroid_mm": (res.centroid * 1e3).tolist(),
            "q1": res.q1, "q2_mm": res.q2 * 1e3, "score": res.score * score_unit,
            "n_gamma": res.n_gamma, "n_psi": res.n_psi, "n_psi_method": res.n_psi_method,
            "n_psi_stderr": res.n_psi_stderr,
            "runners_up": [cand(c) for c in res.runners_up],
            "quality": _quality_json(res.quality),
            "exact": res.exact,
            "search": {"method": res.stats.method, "radius_mm": res.stats.radius_m * 1e3
                       if math.isfinite(res.stats.radius_m) else None,
                       "passes": res.stats.passes, "triangles_evaluated": res.stats.triangles_evaluated,
                       "eps_evaluations": res.stats.eps_evaluations, "gap_bound": res.stats.gap_bound,
                       "seconds": dt},
            "object_points_mm": (obj.points * 1e3).tolist(),
        }
        from ..files import atomic_directory

        out = Path(args.out)
        wrote = [str(out / "synth.json")]
        with atomic_directory(out, field="--out", command="synth") as tmp:
            (tmp / "synth.json").write_text(json.dumps(doc, indent=1))
            if not args.no_plot:
                from ..grasp.plot import plot_grasp

                plot_grasp(tmp / "synth.png", obj.points, res, obj.label)
                wrote.append(str(out / "synth.png"))
        console.print("wrote " + ", ".join(wrote))
    return 0
