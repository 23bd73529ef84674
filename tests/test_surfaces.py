"""Tests of user surfaces: orchestrator.geometry.surfaces (read, repair, refuse, decimate),
geometry.tetra (fTetWild) and meshing.mesh_file that joins them, on the generated surfaces of
tests/data/surfaces/ (tests/data/make_test_surfaces.py; the 200k-face scan is made here on the fly),
through the API, through `softgrasp synth --mesh`, and two of them through `softgrasp run`.

The issue's set (issue 14): a noisy scan-like sphere (noisy_sphere.ply), a thin-walled shape
(thin_cup.stl), a concave shape (star_prism.stl), a genus-2 shape (double_torus.stl), a 200k-face
dense surface (made on the fly), a surface with a small hole (sphere_small_hole.stl), duplicated seam
vertices (seams.obj), a multi-body file (decomposition.obj); also the lumpy bunny gmsh cannot
reparametrise, a large hole and a non-manifold edge (both refused).

Each surface either meshes, with the quality bounds below, or is refused with a one-line MeshError
whose text names the defect and where it is. Bounds, and why:
- every tet positive and its smallest dihedral angle above meshing.MIN_DIHEDRAL_DEG (TetMesh checks;
  fTetWild's meshes measure 10-30 deg, we also assert 5 deg so a regression shows);
- volume within 3 % of the repaired surface's (mesh_file matches the volume of the surface it
  meshes; the decimated scan may differ from its dense input by its decimation's -0.05..-0.4 %);
- node count within 15 % of the target (the API's promise; the search usually ends within 8 %).
About 75 s on 2 cores (each mesh is one fTetWild process of 1-4 runs of about 1 s) without the slow
test: two of the set through `softgrasp run` (object.mesh) to a stable lift check, the noisy
scan-like sphere (13 g, settled from one node onto three) and the concave star prism (3 g, straight
paths), as the bundled scenarios scenarios/noisy_sphere.yaml and scenarios/star_prism.yaml, whose bodies are
committed (a build of 4-8 min of CPU each where the generated text differs).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
SURFACES = DATA / "surfaces"
for p in (str(ROOT), str(DATA)):
    if p not in sys.path:
        sys.path.insert(0, p)

import make_test_surfaces  # noqa: E402
from orchestrator.geometry.surfaces import decimate, faces_for_nodes, load_surface, repair_surface  # noqa: E402
from orchestrator.geometry.tetra import tetrahedralize  # noqa: E402
from orchestrator import cli  # noqa: E402
from orchestrator.geometry.meshing import MIN_DIHEDRAL_DEG, MeshError, MeshWarning, TetMesh, mesh_file  # noqa: E402

#: file -> (target nodes, union, words the repair report must contain)
MESHED = {
    "noisy_sphere.ply": (250, False, []),
    "thin_cup.stl": (250, False, []),
    "star_prism.stl": (200, False, []),
    "double_torus.stl": (300, False, []),
    "sphere_small_hole.stl": (200, False, ["closed a hole of 6 edges"]),
    "seams.obj": (200, False, ["merged 28 duplicated vertices", "merged 49 near-coincident vertices"]),
    "lumpy_bunny.obj": (300, False, []),
    "decomposition.obj": (200, True, ["united 15 bodies into one"]),
}
#: file (or tests/data file), union -> words the one-line refusal must contain
REFUSED = {
    ("surfaces/sphere_large_hole.stl", False): ["surface is open", "a hole of 41 edges", "33.1 mm across",
                                                "around (0.08066, -0.08183, 37.68) mm", "next to face"],
    ("surfaces/bowtie.stl", False): ["non-manifold edge", "from (0, 0, 15) mm to (0, 0, -15) mm",
                                     "in faces 0, 1, 21, 23"],
    ("surfaces/decomposition.obj", False): ["15 separate bodies", "--union", "object.union: true"],
    ("two_bodies.stl", True): ["union of the 2 bodies still has 2 separate parts"],
}

_meshes: dict = {}


def meshed(name: str):
    """(repaired surface in m, as mesh_file gives it to fTetWild: decimated; repairs; TetMesh from
    mesh_file; mesh_file's info), made once per session."""
    if name not in _meshes:
        target, union, _ = MESHED[name]
        info: dict = {}
        mesh = mesh_file(SURFACES / name, target_nodes=target, union=union, info=info)
        surf, _ = load_surface(SURFACES / name, union=union, target_nodes=target)
        _meshes[name] = (surf, info["repairs"], mesh, info)
    return _meshes[name]


def check_quality(mesh: TetMesh, target: int, volume: float) -> None:
    q = mesh.quality()
    assert q.min_dihedral_deg > MIN_DIHEDRAL_DEG
    assert q.min_dihedral_deg > 5.0, q.summary()
    assert q.min_tet_volume > 0
    assert abs(q.volume / volume - 1.0) < 0.03, q.summary()
    assert abs(q.n_nodes - target) <= 0.15 * target, (q.n_nodes, target)


def post_process(nodes, tets, name, exact) -> TetMesh:
    """What mesh_file does with tetrahedralize's arrays: centre of mass at the origin, canonical order."""
    mesh = TetMesh.from_tets(nodes, tets, name=name, exact_volume=exact, canonical=False)
    return TetMesh.from_tets(mesh.nodes - mesh.center_of_mass(), mesh.tets, name=name, exact_volume=exact)


@pytest.fixture(scope="module")
def dense_file(tmp_path_factory):
    """The 200k-face scan-like surface as a binary PLY (mm), made on the fly."""
    path = tmp_path_factory.mktemp("dense") / "dense_scan.ply"
    make_test_surfaces.dense_scan(200_000).export(path)
    return path


# ---- surfaces that mesh -------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(MESHED))
def test_surface_meshes(name):
    surf, repairs, mesh, info = meshed(name)
    target, _, words = MESHED[name]
    assert surf.is_watertight and surf.is_winding_consistent and surf.body_count == 1 and surf.volume > 0
    text = " | ".join(repairs)
    for w in words:
        assert w in text, (w, repairs)
    check_quality(mesh, target, mesh.exact_volume)
    assert abs(mesh.exact_volume / surf.volume - 1.0) < 0.005  # exact: the repaired surface's volume
    # metres, the file's axes, centre of mass at the origin
    assert np.allclose(mesh.center_of_mass(), 0.0, atol=1e-12)
    assert np.allclose(np.ptp(mesh.nodes, axis=0), np.ptp(surf.vertices, axis=0), rtol=0.05)


def test_textured_seams_are_merged_not_split():
    surf, _, mesh, _ = meshed("seams.obj")
    assert len(surf.vertices) == 482  # 32 x 15 + 2 poles: every seam twin merged, nothing else
    assert abs(surf.volume / 263.8e-6 - 1.0) < 1e-3


def test_union_of_decomposition_is_the_torus():
    surf, _, mesh, _ = meshed("decomposition.obj")
    assert surf.euler_number == 0  # a torus: genus 1
    assert abs(surf.volume / 59.16e-6 - 1.0) < 0.01  # 2 pi^2 R r^2 = 59.2 cm^3 for R 30 mm, r 10 mm


def test_genus_two_is_kept():
    surf, _, mesh, _ = meshed("double_torus.stl")
    assert surf.euler_number == -2
    m = mesh.surface_trimesh()
    assert m.euler_number == -2


def test_thin_walls_are_meshed_through():
    surf, _, mesh, _ = meshed("thin_cup.stl")
    # 4 mm walls: the mesh's surface follows the inner side too (it is not filled to a solid cylinder)
    assert mesh.volume() < 0.5 * np.pi * 0.035**2 * 0.080


def test_gmsh_cannot_reparametrise_the_bunny_but_fTetWild_meshes_it():
    """The gmsh route of meshing.mesh_file (classify at 40 deg, reparametrise) fails on this 453-vertex
    lumpy surface as on the scanned bunny of issue 14; run in a child process (gmsh may loop)."""
    code = (
        "import math, sys, trimesh, gmsh\n"
        "m = trimesh.load(sys.argv[1], force='mesh')\n"
        "gmsh.initialize(readConfigFiles=False, interruptible=False)\n"
        "gmsh.option.setNumber('General.Terminal', 0)\n"
        "s = gmsh.model.addDiscreteEntity(2)\n"
        "gmsh.model.mesh.addNodes(2, s, list(range(1, len(m.vertices) + 1)), (m.vertices * 1e-3).ravel().tolist())\n"
        "gmsh.model.mesh.addElementsByType(s, 2, [], (m.faces + 1).ravel().tolist())\n"
        "gmsh.model.mesh.classifySurfaces(math.radians(40.0), True, True, math.pi)\n"
        "try:\n"
        "    gmsh.model.mesh.createGeometry()\n"
        "except Exception as exc:\n"
        "    print('FAILED', exc)\n"
        "else:\n"
        "    print('OK')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(SURFACES / "lumpy_bunny.obj")], capture_output=True,
                          text=True, timeout=60)
    assert "FAILED Wrong topology of boundary mesh for parametrization" in proc.stdout, proc.stdout + proc.stderr
    surf, _, mesh, _ = meshed("lumpy_bunny.obj")
    assert len(surf.vertices) == 453
    check_quality(mesh, 300, mesh.exact_volume)


# ---- surfaces that are refused ------------------------------------------------------------------


@pytest.mark.parametrize("path,union", list(REFUSED))
def test_surface_refused(path, union):
    with pytest.raises(MeshError) as err:
        mesh_file(DATA / path, union=union)
    text = str(err.value)
    assert "\n" not in text
    assert str(DATA / path) in text  # names the file
    for w in REFUSED[(path, union)]:
        assert w in text, (w, text)


def run_cli(argv, capsys) -> tuple[int, list[str], str]:
    """``softgrasp ARGV`` in this process: (exit code, stderr lines, stdout)."""
    shown = warnings.showwarning
    capsys.readouterr()
    try:
        code = cli.main([str(a) for a in argv])
    finally:
        warnings.showwarning = shown
    out, err = capsys.readouterr()
    return code, [ln for ln in err.splitlines() if ln.strip()], out


#: every surface of the set, through the command line: (file, union, nodes) -> None (it works) or the
#: words of its one-line refusal
CLI_CASES = {**{(f"surfaces/{n}", u, t): None for n, (t, u, _) in MESHED.items()},
             **{(p, u, 200): words for (p, u), words in REFUSED.items()}}


@pytest.mark.parametrize("path,union,nodes", list(CLI_CASES))
def test_synth_command_meshes_or_refuses_in_one_line(path, union, nodes, capsys):
    """`softgrasp synth --mesh FILE` either synthesises a grasp on the mesh (exit 0) or exits 2 with
    one line naming the file and the defect."""
    argv = ["synth", "--mesh", DATA / path, "--nodes", nodes, "--no-plot"] + (["--union"] if union else [])
    code, err, out = run_cli(argv, capsys)
    words = CLI_CASES[(path, union, nodes)]
    if words is None:
        assert code == 0, err
        assert "tetrahedral mesh" in out and "|Gamma|" in out, out
        n = int(out.split("tetrahedral mesh, ")[1].split(" nodes")[0])
        assert abs(n - nodes) <= 0.15 * nodes
    else:
        assert code == 2, (code, err)
        errors = [ln for ln in err if not ln.startswith("softgrasp: warning")]
        assert len(errors) == 1 and errors[0].startswith("softgrasp synth: error: "), err
        assert str(DATA / path) in errors[0]
        for w in words:
            assert w in errors[0], (w, errors[0])


def test_synth_union_needs_a_mesh(capsys):
    code, err, _ = run_cli(["synth", "--shape", "cube", "--union", "--no-plot"], capsys)
    assert code == 2 and len(err) == 1 and "--union: applies to a --mesh file only" in err[0], err


def test_dense_scan_through_the_command_line(dense_file, capsys):
    code, err, out = run_cli(["synth", "--mesh", dense_file, "--nodes", 250, "--no-plot"], capsys)
    assert code == 0, err
    assert "tetrahedral mesh, " in out


def test_meshing_leaves_the_working_directory_alone(tmp_path, monkeypatch):
    """fTetWild writes __tracked_surface.stl into its current directory: the child runs in its own
    scratch folder, removed afterwards; nothing appears in the caller's folder or in the checkout."""
    monkeypatch.chdir(tmp_path)
    before = set(os.listdir(ROOT))
    scratch_before = set(Path(tempfile.gettempdir()).glob(f"softgrasp-tetra-{os.getpid()}-*"))
    mesh_file(SURFACES / "star_prism.stl", target_nodes=100)
    assert list(tmp_path.iterdir()) == []
    assert set(os.listdir(ROOT)) - before <= {".cache"}  # the cache may be made (the preload library)
    assert not (ROOT / "__tracked_surface.stl").exists()
    assert set(Path(tempfile.gettempdir()).glob(f"softgrasp-tetra-{os.getpid()}-*")) == scratch_before


def test_edge_length_mode():
    surf, _, _, _ = meshed("seams.obj")
    info: dict = {}
    nodes, tets = tetrahedralize(surf.vertices, surf.faces, edge_length=0.012, info=info)
    assert len(info["runs"]) == 1 and info["edge_length"] == pytest.approx(0.012, rel=1e-6)
    mesh = TetMesh.from_tets(nodes, tets, exact_volume=float(surf.volume))
    assert 150 < len(mesh.nodes) < 600 and abs(mesh.quality().volume_error) < 0.01
    assert -0.06 < info["inscribed_volume_error"] < 0
    with pytest.raises(MeshError, match="give target_nodes or edge_length"):
        tetrahedralize(surf.vertices, surf.faces, target_nodes=100, edge_length=0.01)


def test_tetrahedralize_refuses_open_surface_and_bad_target():
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    with pytest.raises(MeshError, match="surface not closed: 3 open"):
        tetrahedralize(box.vertices, box.faces[1:], target_nodes=100, source="box")
    with pytest.raises(MeshError, match="target_nodes must be an integer >= 8"):
        tetrahedralize(box.vertices, box.faces, target_nodes=3, source="box")


def test_units_warning():
    for scale, size, hint in ((1.0, "83.3 m", "scale=0.001 would make it 83.3 mm"),
                              (1e-6, "83.3 um", "scale=0.001 would make it 83.3 mm")):
        with pytest.warns(MeshWarning) as rec:
            surf, _ = load_surface(SURFACES / "noisy_sphere.ply", scale=scale)
        text = str(rec[0].message)
        assert f"{size} across" in text and "are the file's units right?" in text and hint in text, text
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        load_surface(SURFACES / "noisy_sphere.ply")  # 83 mm: no warning


# ---- repairs on small cases ---------------------------------------------------------------------


def _box(offset=(0.0, 0.0, 0.0), size=10.0):
    b = trimesh.creation.box(extents=(size, size, size))
    b.apply_translation(offset)
    return np.asarray(b.vertices), np.asarray(b.faces)


def test_repairs_winding_inside_out_and_duplicates():
    v, f = _box()
    f = f.copy()
    f[3] = f[3][[0, 2, 1]]  # one face flipped
    f = np.concatenate([f, f[:2]])  # two faces repeated
    surf, repairs = repair_surface(v, f, units="mm")
    assert surf.is_watertight and surf.is_winding_consistent and abs(surf.volume - 1000.0) < 1e-9
    assert repairs == ["removed 2 duplicated face(s)", "made the winding of 1 face(s) consistent with their neighbours"]
    surf, repairs = repair_surface(v, f[:12][:, [0, 2, 1]], units="mm")  # all inside out
    assert abs(surf.volume - 1000.0) < 1e-9 and repairs[-1].startswith("turned 1 inside-out shell")


def test_repairs_glued_parts_and_cavities():
    a, fa = _box()
    # its mirror image about x = 5: two cubes sharing a face, triangulated alike (as an exporter
    # writes two parts glued along a face): that face twice, opposite: cancelled, one 20 x 10 x 10 body
    b, fb = a * [-1.0, 1.0, 1.0] + [10.0, 0.0, 0.0], fa[:, [0, 2, 1]]
    surf, repairs = repair_surface(np.concatenate([a, b]), np.concatenate([fa, fb + 8]), units="mm")
    assert surf.body_count == 1 and abs(surf.volume - 2000.0) < 1e-9
    assert "removed 2 pair(s) of coincident opposite faces" in repairs[-1]
    # a hollow box: an inner shell (cavity) written outward is turned inward, the solid is one body
    c, fc = _box(size=4.0)
    surf, repairs = repair_surface(np.concatenate([a, c]), np.concatenate([fa, fc + 8]), units="mm")
    assert abs(surf.volume - (1000.0 - 64.0)) < 1e-9
    assert repairs == ["turned 1 inside-out shell(s) the right way (outward; a shell inside another as a cavity)"]


# ---- dense scans, determinism -------------------------------------------------------------------


def test_dense_scan_is_decimated_and_meshed(dense_file):
    dense = make_test_surfaces.dense_scan(200_000)
    assert len(dense.faces) >= 199_000
    surf, repairs = repair_surface(dense.vertices * 1e-3, dense.faces, units="m")
    assert repairs == []
    small, note = decimate(surf, 250)
    assert note.startswith("decimated 200194 -> ")
    assert len(small.faces) <= 1.25 * faces_for_nodes(250)
    assert small.is_watertight and small.body_count == 1
    assert abs(small.volume / surf.volume - 1.0) < 0.005
    again, _ = decimate(surf, 250)
    assert np.array_equal(again.vertices, small.vertices) and np.array_equal(again.faces, small.faces)
    # the file, through mesh_file: decimated, then meshed within the bounds
    info: dict = {}
    mesh = mesh_file(dense_file, target_nodes=250, info=info)  # about 5 s (bench/meshing.py times it)
    assert any(r.startswith("decimated 200194 -> ") for r in info["repairs"]), info["repairs"]
    check_quality(mesh, 250, float(surf.volume))


def test_deterministic():
    """The same input gives bit-identical output: fTetWild alone is not deterministic (it seeds its
    triangle shuffle from std::random_device), tetrahedralize makes it so (tetra.py docstring)."""
    surf, _, mesh, _ = meshed("star_prism.stl")
    # the surface mesh_file gave fTetWild, with its vertices in another order: the same mesh, bit for
    # bit (another fresh child process)
    perm = np.random.default_rng(1).permutation(len(surf.vertices))
    inv = np.argsort(perm)
    nodes, tets = tetrahedralize(np.asarray(surf.vertices)[perm], inv[np.asarray(surf.faces)][:, [1, 2, 0]],
                                 target_nodes=200, source="again")
    again = post_process(nodes, tets, mesh.name, mesh.exact_volume)
    assert np.array_equal(again.nodes, mesh.nodes) and np.array_equal(again.tets, mesh.tets)
    assert again.content_hash() == mesh.content_hash()


#: two of the set through `softgrasp run`, as the bundled scenarios of the same files (scenarios/<stem>.yaml:
#: scenarios/meshes/ holds copies of these surfaces; modest node counts, each is a body, committed in fmus/ by
#: orchestrator/run/committed.py). The star at 150 nodes: the hand reaches Algorithm 1's grasp on the points a
#: fingertip fits (the inner corners are out); straight paths: on the motors' oblique paths two of its fingers
#: slide at the friction limit and the quasi-static path finds no equilibrium for the 3 g star (issue 15).
RUNS = ["noisy_sphere.ply", "star_prism.stl"]


def test_bundled_surface_scenarios_mesh_these_files():
    """The bundled scenarios of RUNS read byte-identical copies of the test surfaces, with the settings the
    test runs below describe (paper foam, density 50 kg/m^3, on the table at (700, 0) mm, 150 nodes)."""
    from orchestrator.run.scenario import load_scenario

    for name in RUNS:
        stem = Path(name).stem
        scn = load_scenario(ROOT / "scenarios" / f"{stem}.yaml")
        assert (ROOT / "scenarios" / "meshes" / name).read_bytes() == (SURFACES / name).read_bytes()
        assert Path(scn.object.mesh).name == name and scn.object.nodes == 150
        assert scn.material.E == pytest.approx(4.928e6) and scn.object.density == pytest.approx(50.0)


@pytest.fixture(scope="session")
def surface_run(tmp_path_factory):
    """surface_run(file) -> (exit code, result folder) of `softgrasp run scenarios/<stem>.yaml`, run once per
    session. The bodies are committed (fmus/GraspBodyNoisySphere.fmu, fmus/GraspBodyStarPrism.fmu); where
    the generated text differs, the first run builds them into the cache (4-8 min of CPU each)."""
    done: dict = {}
    root = tmp_path_factory.mktemp("surface_runs")

    def run(name: str):
        if name not in done:
            stem = Path(name).stem
            code = cli.main(["run", str(ROOT / "scenarios" / f"{stem}.yaml"), "--out", str(root / "results"), "--quiet"])
            done[name] = (code, root / "results" / stem)
        return done[name]

    return run


@pytest.mark.slow
@pytest.mark.parametrize("name", RUNS)
def test_surface_runs_to_a_stable_lift_check(surface_run, name):
    """Issue 14: two test surfaces through `softgrasp run` to a stable lift check. The quasi-static
    closing reaches static equilibrium (largest node force imbalance below 1e-6 of the weight) without
    the dynamic fallback, and the object hangs from the fingers without the table. The noisy sphere
    lies on one node 7.8 mm from below its centre of mass as meshed: the run turns it onto three."""
    import json

    code, folder = surface_run(name)
    s = json.loads((folder / "summary.json").read_text())
    c = s["closing"]
    assert code == 0 and s["status"] == "complete", c.get("reason")
    assert c["method"] == "quasistatic" and c["fallback_reason"] is None
    assert c["equilibrium"] and c["stable"], c["reason"]
    weight = s["object"]["mass_kg"] * 9.81
    assert c["residuals"]["node_force_max_N"] < 1e-6 * weight
    assert min(c["thresholds_N"]) > 0
    assert max(c["lift_slip_mm"]) < 2.0 and c["com_drop_mm"] < 2.0
    if name == "noisy_sphere.ply":
        rest = s["object"]["resting"]
        assert rest["turned"] and len(rest["support_nodes"]) >= 3


def test_fingertip_fits_convex_bodies_everywhere_and_not_concave_corners():
    """grasp.liftable.fingertip_fits: on a convex body the sphere tangent at any surface point clears
    the surface (the paper's objects: every point fits, so their grasps are unchanged). At the star's
    inner corners, whose sides open at beta = 113.7 deg, a 10 mm fingertip tangent along the corner's
    normal cuts the sides by at least R (1 - sin(beta/2)) = 1.63 mm (the least, along the bisector):
    those points are out. TetMesh.surface_distance agrees with the scalar point-triangle distance."""
    import math

    from orchestrator.geometry.meshing import paper_object
    from orchestrator.grasp.liftable import fingertip_fits
    from orchestrator.sim.body import point_triangle_distance

    R = 0.01
    for name in ("sphere", "cube", "cylinder"):
        mesh = paper_object(name)
        assert fingertip_fits(mesh, mesh.surface_points(), mesh.surface_normals(), R).all(), name
    _surf, _, mesh, _ = meshed("star_prism.stl")
    pts, nrm = mesh.surface_points(), mesh.surface_normals()
    probe = pts[:5] + 0.013 * nrm[:5]
    brute = [min(point_triangle_distance(p, mesh.nodes[f]) for f in mesh.surface_faces) for p in probe]
    assert np.allclose(mesh.surface_distance(probe), brute, rtol=0, atol=1e-15)
    fits = fingertip_fits(mesh, pts, nrm, R)
    inner = (np.hypot(pts[:, 0], pts[:, 1]) < 17.2e-3) & (np.abs(nrm[:, 2]) < 0.3)   # inner corners (r = 17 mm)
    assert inner.sum() >= 5 and not fits[inner].any()
    i_c = 17 * np.array([math.cos(math.radians(36)), math.sin(math.radians(36))])
    a, b = np.array([40.0, 0.0]) - i_c, 40 * np.array([math.cos(math.radians(72)), math.sin(math.radians(72))]) - i_c
    beta = math.acos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
    overlap = R - mesh.surface_distance(pts[inner] + R * nrm[inner])
    assert overlap.min() >= 0.8 * R * (1 - math.sin(beta / 2))
    assert fits.mean() > 0.5      # the flanks and the caps' interiors fit
