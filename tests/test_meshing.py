"""Tests of orchestrator.geometry.meshing (tetrahedral meshes of the objects) and orchestrator.geometry.quality.

Tolerances used below, and why:
- node count: within 15 % of the request (the API's promise; the size search usually lands within 3 %);
- volume: the cube is meshed exactly (1e-9 relative); curved solids are inscribed polyhedra whose
  volume falls short of the exact solid by about (h/R)^2, so at the paper's ~200 nodes we allow 6 %
  and check that refining reduces the deficit;
- divergence theorem sum(A n.p)/3 = V: exact for face normals (1e-9), 5 % for the area-weighted node
  normals on ~200-node smooth meshes (sphere, peanut; at a cube's edges a node normal is the average
  of the faces' and the node sum is not a volume).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # the package may not be pip-installed in the venv
    sys.path.insert(0, str(ROOT))

from orchestrator.errors import InputError
from orchestrator.geometry.quality import MIN_DIHEDRAL_DEG, aspect_ratios, dihedral_angles, signed_volumes
from orchestrator.geometry.meshing import (
    PAPER_OBJECTS,
    MeshError,
    TetMesh,
    exact_volume,
    mesh_file,
    mesh_primitive,
    paper_object,
)

DATA = ROOT / "tests" / "data"
PEANUT = ROOT / "scenarios" / "meshes" / "peanut.stl"


@pytest.fixture(scope="module")
def paper_meshes() -> dict[str, TetMesh]:
    return {name: paper_object(name) for name in PAPER_OBJECTS}


@pytest.fixture(scope="module")
def peanut_and_info() -> tuple[TetMesh, dict]:
    info: dict = {}
    return mesh_file(PEANUT, info=info), info


@pytest.fixture(scope="module")
def peanut(peanut_and_info) -> TetMesh:
    return peanut_and_info[0]


def all_meshes(paper_meshes, peanut):
    return [*paper_meshes.values(), peanut]


# ---- node counts ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(PAPER_OBJECTS))
def test_paper_node_counts(paper_meshes, name):
    target = PAPER_OBJECTS[name][2]
    n = len(paper_meshes[name].nodes)
    assert abs(n - target) <= 0.15 * target, (name, n, target)


@pytest.mark.parametrize("shape,dims,target", [
    ("sphere", {"diameter": 0.08}, 400),
    ("cylinder", {"radius": 0.035, "length": 0.14}, 100),
    ("box", {"x": 0.1, "y": 0.06, "z": 0.04}, 120),
])
def test_other_node_counts(shape, dims, target):
    m = mesh_primitive(shape, dims, target_nodes=target)
    assert abs(len(m.nodes) - target) <= 0.15 * target


def test_file_node_count(peanut):
    assert abs(len(peanut.nodes) - 200) <= 0.15 * 200  # the default for files
    m = mesh_file(PEANUT, target_nodes=120)
    assert abs(len(m.nodes) - 120) <= 0.15 * 120


def test_edge_length_resolution():
    h = 0.01
    m = mesh_primitive("cube", {"edge": 0.08}, edge_length=h)
    mean = m.quality().mean_edge
    assert 0.7 * h < mean < 1.4 * h
    coarse = mesh_primitive("cube", {"edge": 0.08}, edge_length=0.02)
    assert len(coarse.nodes) < len(m.nodes)


# ---- geometry ------------------------------------------------------------------------------------


def test_positive_volumes_and_quality(paper_meshes, peanut):
    for m in all_meshes(paper_meshes, peanut):
        assert np.all(m.volumes() > 0), m.name
        assert np.all(signed_volumes(m.nodes, m.tets) > 0)
        q = m.quality()
        assert q.min_dihedral_deg > 10.0, (m.name, q)
        assert q.max_aspect_ratio < 5.0, (m.name, q)
        assert q.n_edges == len(m.edges())
        assert q.min_edge > 0 and q.min_edge <= q.mean_edge <= q.max_edge


def test_volume_vs_exact(paper_meshes):
    cube = paper_meshes["cube"]
    assert cube.volume() == pytest.approx(0.08**3, rel=1e-9)
    for name in ("sphere", "cylinder"):
        q = paper_meshes[name].quality()
        assert q.exact_volume == pytest.approx(exact_volume(*PAPER_OBJECTS[name][:2]))
        assert -0.06 < q.volume_error < 0.0, (name, q.volume_error)  # inscribed: short, by < 6 %
    fine = mesh_primitive("sphere", {"diameter": 0.08}, target_nodes=800).quality()
    assert abs(fine.volume_error) < abs(paper_meshes["sphere"].quality().volume_error)
    assert abs(fine.volume_error) < 0.03


def test_peanut_volume(peanut_and_info):
    """A user surface's mesh has the surface's volume (its surface nodes on the input, then offset
    together along their normals, geometry/tetra.py); inscribed it would be a few % short."""
    peanut, info = peanut_and_info
    assert peanut.exact_volume is not None
    assert abs(peanut.quality().volume_error) < 1e-3
    assert -0.07 < info["inscribed_volume_error"] < 0.0
    assert info["repairs"] == []  # a clean surface: nothing repaired


def test_object_frame(paper_meshes, peanut):
    for m in all_meshes(paper_meshes, peanut):
        assert np.allclose(m.center_of_mass(), 0.0, atol=1e-12), m.name
    lo, hi = paper_meshes["cylinder"].bounds()
    ext = hi - lo
    assert ext[0] == pytest.approx(0.14, abs=1e-4)  # axis along x: lying on the table
    assert ext[1] == pytest.approx(0.07, abs=1e-3) and ext[2] == pytest.approx(0.07, abs=1e-3)
    lo, hi = mesh_primitive("cylinder", {"radius": 0.035, "length": 0.14}, axis="z", target_nodes=120).bounds()
    assert (hi - lo)[2] == pytest.approx(0.14, abs=1e-4)
    r = np.linalg.norm(paper_meshes["sphere"].surface_points(), axis=1)
    assert np.allclose(r, 0.04, atol=1e-3)  # surface nodes on the sphere (COM shift < 1 mm)
    assert np.all(np.abs(paper_meshes["cube"].nodes) <= 0.04 + 1e-12)


def test_surface_normals_outward_convex(paper_meshes):
    for m in paper_meshes.values():
        p = m.surface_points()
        c = m.center_of_mass()
        assert np.all(np.einsum("ij,ij->i", m.surface_normals(), p - c) > 0), m.name
        faces = m.nodes[m.surface_faces].mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", m.surface_face_normals(), faces - c) > 0), m.name
        assert np.allclose(np.linalg.norm(m.surface_normals(), axis=1), 1.0)


def test_divergence_theorem(paper_meshes, peanut):
    for m in all_meshes(paper_meshes, peanut):
        centroids = m.nodes[m.surface_faces].mean(axis=1)
        flux = np.sum(m.surface_face_areas() * np.einsum("ij,ij->i", m.surface_face_normals(), centroids)) / 3
        assert flux == pytest.approx(m.volume(), rel=1e-9), m.name
    for m in (paper_meshes["sphere"], peanut):  # smooth surfaces (node normals average across sharp edges)
        node_flux = np.sum(m.surface_node_areas() * np.einsum("ij,ij->i", m.surface_normals(), m.surface_points())) / 3
        assert node_flux == pytest.approx(m.volume(), rel=0.05), m.name


def test_surface_closed_and_boundary(paper_meshes, peanut):
    for m in all_meshes(paper_meshes, peanut):
        f = m.surface_faces
        directed = f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
        _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
        assert np.all(counts == 2), m.name  # each surface edge in exactly two faces
        _, counts = np.unique(directed, axis=0, return_counts=True)
        assert np.all(counts == 1), m.name  # ... once in each direction
        ns, ne = len(m.surface_nodes()), len(counts) // 2
        assert ns - ne + len(f) == 2, m.name  # a sphere-like closed surface
        # Euler characteristic of a solid ball: V - E + F - T = 1 (F counts all triangles)
        tri = np.unique(np.sort(m.tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]].reshape(-1, 3), axis=1), axis=0)
        assert len(m.nodes) - len(m.edges()) + len(tri) - len(m.tets) == 1, m.name


def test_canonical_numbering(paper_meshes):
    for m in paper_meshes.values():
        k = len(m.surface_nodes())
        assert np.array_equal(m.surface_nodes(), np.arange(k))
        e = m.edges()
        assert np.all(e[:, 0] < e[:, 1])
        assert len(np.unique(e, axis=0)) == len(e)


def test_masses_and_areas(paper_meshes):
    rho = 30.0
    for m in paper_meshes.values():
        masses = m.node_masses(rho)
        assert masses.shape == (len(m.nodes),) and np.all(masses > 0)
        assert masses.sum() == pytest.approx(rho * m.volume(), rel=1e-12)
        areas = m.surface_node_areas()
        assert areas.shape == (len(m.surface_nodes()),) and np.all(areas > 0)
        assert areas.sum() == pytest.approx(m.surface_area(), rel=1e-12)
    sphere = paper_meshes["sphere"]
    assert sphere.surface_area() == pytest.approx(4 * math.pi * 0.04**2, rel=0.05)
    with pytest.raises(InputError):
        sphere.node_masses(-1.0)


# ---- determinism and hashing ---------------------------------------------------------------------


def test_deterministic_and_hash_stable(paper_meshes):
    again = paper_object("sphere")
    first = paper_meshes["sphere"]
    assert np.array_equal(first.nodes, again.nodes) and np.array_equal(first.tets, again.tets)
    assert np.array_equal(first.surface_faces, again.surface_faces)
    assert first.content_hash() == again.content_hash() and first == again
    code = "from orchestrator.geometry.meshing import paper_object; print(paper_object('sphere').content_hash())"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.stdout.strip() == first.content_hash()  # the same in a fresh interpreter


def test_hash_sensitive_to_node_change(paper_meshes):
    m = paper_meshes["cube"]
    nodes = m.nodes.copy()
    nodes[len(nodes) - 1, 0] += 1e-9  # an interior node moved by a nanometre
    moved = TetMesh(nodes, m.tets, m.surface_faces, name=m.name)
    assert moved.content_hash() != m.content_hash()
    renamed = TetMesh(m.nodes, m.tets, m.surface_faces, name="other")
    assert renamed.content_hash() == m.content_hash()  # the name is not content


def test_hash_function_golden():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 0.01
    m = TetMesh.from_tets(nodes, [[0, 1, 2, 3]])
    assert m.content_hash() == TetMesh.from_tets(nodes, [[0, 2, 1, 3]]).content_hash()
    assert len(m.content_hash()) == 64
    assert m.content_hash() == GOLDEN_SINGLE_TET_HASH


GOLDEN_SINGLE_TET_HASH = "9a99d8e0091b9d6703c3e9f279d4b598e7cca7fbf5896e7e5558389c4c360b13"


def test_npz_round_trip(tmp_path, paper_meshes):
    m = paper_meshes["cylinder"]
    path = tmp_path / "cyl.npz"
    m.save_npz(path)
    back = TetMesh.load_npz(path)
    assert back == m and back.name == m.name and back.exact_volume == m.exact_volume


# ---- bad inputs ----------------------------------------------------------------------------------


@pytest.mark.parametrize("filename,phrase", [
    ("does_not_exist.stl", "not found"),
    ("open_box.stl", "surface is open: a hole of 4 edges"),
    ("garbage.stl", "cannot parse"),
    ("empty.obj", "cannot parse"),
    ("two_bodies.stl", "2 separate bodies"),
    ("make_test_meshes.py", "unsupported mesh format"),
])
def test_bad_files_rejected(filename, phrase):
    path = DATA / filename
    with pytest.raises(MeshError) as info:
        mesh_file(path)
    msg = str(info.value)
    assert str(path) in msg and phrase in msg, msg
    assert isinstance(info.value, InputError)


def test_wrong_scale_warns():
    from orchestrator.geometry.meshing import MeshWarning

    with pytest.warns(MeshWarning, match="are the file's units right"):
        mesh_file(PEANUT, scale=1.0, target_nodes=120)  # mm file read as metres: 120 m long


def test_other_formats():
    ply = mesh_file(DATA / "peanut.ply", target_nodes=120)
    stl = mesh_file(PEANUT, target_nodes=120)
    assert ply.content_hash() == stl.content_hash()  # the same surface in two formats
    capsule = mesh_file(DATA / "capsule.obj", target_nodes=150)
    assert capsule.quality().volume_error > -0.07


@pytest.mark.parametrize("shape,dims,kw,phrase", [
    ("torus", {"radius": 0.1}, {}, "unknown shape"),
    ("sphere", {"diameter": 80}, {}, "metres"),
    ("sphere", {"diameter": -0.08}, {}, "positive"),
    ("sphere", {"diam": 0.08}, {}, "unknown dimension"),
    ("cylinder", {"radius": 0.035}, {}, "length"),
    ("cylinder", {"radius": 0.035, "length": 0.14, "axis": "w"}, {}, "axis"),
    ("cube", {"edge": 0.08}, {"target_nodes": 100, "edge_length": 0.01}, "not both"),
    ("cube", {"edge": 0.08}, {"target_nodes": 3}, "target_nodes"),
    ("cube", {"edge": 0.08}, {"edge_length": 1e-4}, "far too many"),
])
def test_bad_primitive_arguments(shape, dims, kw, phrase):
    with pytest.raises(MeshError, match=phrase):
        mesh_primitive(shape, dims, **kw)


def _unit_tet():
    return np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 0.01


def test_degenerate_tets_refused():
    flat = _unit_tet()
    flat[3] = [0.003, 0.003, 0.0]  # in the plane of the other three
    with pytest.raises(MeshError, match="zero or negative volume"):
        TetMesh.from_tets(flat, [[0, 1, 2, 3]])
    sliver = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.005]]) * 0.01  # positive but ~0.3 deg
    assert signed_volumes(sliver, np.array([[0, 1, 2, 3]]))[0] > 0
    with pytest.raises(MeshError, match="dihedral angle under"):
        TetMesh.from_tets(sliver, [[0, 1, 2, 3]])
    ok = TetMesh.from_tets(_unit_tet(), [[0, 2, 1, 3]])  # negatively given: oriented by from_tets
    assert ok.volumes()[0] == pytest.approx(1e-6 / 6)
    neg = ok.tets[:, [0, 1, 3, 2]]
    with pytest.raises(MeshError, match="zero or negative volume"):
        TetMesh(ok.nodes, neg, ok.surface_faces)


def test_constructor_checks():
    m = TetMesh.from_tets(_unit_tet(), [[0, 1, 2, 3]])
    with pytest.raises(MeshError, match="not the outward boundary"):
        TetMesh(m.nodes, m.tets, m.surface_faces[:, ::-1])
    with pytest.raises(MeshError, match="belong to no tet"):
        TetMesh(np.vstack([m.nodes, [[1.0, 1.0, 1.0]]]), m.tets, m.surface_faces)
    with pytest.raises(MeshError, match="out of range"):
        TetMesh(m.nodes, m.tets + 1, m.surface_faces)
    assert not m.nodes.flags.writeable  # the hash cannot go stale


# ---- quality measures ----------------------------------------------------------------------------


def test_regular_tet_quality():
    nodes = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float) * 0.01
    tets = np.array([[0, 1, 2, 3]])
    assert aspect_ratios(nodes, tets)[0] == pytest.approx(1.0)
    assert np.allclose(np.degrees(dihedral_angles(nodes, tets)), math.degrees(math.acos(1 / 3)))
    assert MIN_DIHEDRAL_DEG == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=12, max_size=12),
       st.floats(1e-3, 10.0), st.floats(0, 2 * math.pi))
def test_quality_invariant_under_similarity(coords, scale, angle):
    nodes = np.array(coords).reshape(4, 3)
    tets = np.array([[0, 1, 2, 3]])
    vol = signed_volumes(nodes, tets)[0]
    if abs(vol) < 1e-3:
        return
    rho = aspect_ratios(nodes, tets)[0]
    assert rho >= 1 - 1e-9
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = scale * nodes @ rot.T + 0.3
    assert aspect_ratios(moved, tets)[0] == pytest.approx(rho, rel=1e-6)
    assert np.allclose(np.sort(dihedral_angles(moved, tets)[0]), np.sort(dihedral_angles(nodes, tets)[0]), atol=1e-7)
    assert signed_volumes(moved, tets)[0] == pytest.approx(scale**3 * vol, rel=1e-9)


# ---- other topologies, coarse warning, total mass ------------------------------------------------


def test_torus_genus_one_and_coarse_warning():
    from orchestrator.geometry.meshing import MeshWarning

    torus = DATA / "torus.stl"
    with pytest.warns(MeshWarning, match="too coarse"):
        mesh_file(torus, target_nodes=100)  # ~ -24 % volume: the tube is barely 2 tets thick
    m = mesh_file(torus, target_nodes=300)
    assert abs(m.quality().volume_error) < 0.10
    f = m.surface_faces
    n_surface_edges = len(np.unique(np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1), axis=0))
    assert len(m.surface_nodes()) - n_surface_edges + len(f) == 0  # closed surface of genus 1
    centroids = m.nodes[f].mean(axis=1)
    flux = np.sum(m.surface_face_areas() * np.einsum("ij,ij->i", m.surface_face_normals(), centroids)) / 3
    assert flux == pytest.approx(m.volume(), rel=1e-9)


def test_total_mass_option(paper_meshes):
    sphere = paper_meshes["sphere"]
    rho = 30.0
    exact_mass = rho * sphere.exact_volume
    masses = sphere.node_masses(rho, total_mass=exact_mass)
    assert masses.sum() == pytest.approx(exact_mass, rel=1e-12)
    assert np.allclose(masses / sphere.node_masses(rho), exact_mass / (rho * sphere.volume()))


def test_report_cli(capsys):
    from orchestrator.geometry.meshing import _main

    assert _main(["cube", "--nodes", "60"]) == 0
    out = capsys.readouterr().out
    assert "cube-80mm" in out and "edges (springs)" in out
    assert _main([str(DATA / "open_box.stl")]) == 2
    assert "surface is open: a hole of 4 edges" in capsys.readouterr().out


def test_coarse_input_surface_and_timeout():
    info: dict = {}
    m = mesh_file(DATA / "tetra.stl", target_nodes=60, info=info)  # 4 triangles: gmsh looped on it
    assert abs(len(m.nodes) - 60) <= 9
    # fTetWild cuts the corners a little (inscribed: -2 %); the common offset of the surface brings
    # the volume back within 0.1 % (its moves are limited so that no tet degrades)
    assert -0.05 < info["inscribed_volume_error"] < 0
    assert m.volume() == pytest.approx(30e-3**3 / 6, rel=1e-3)
    with pytest.raises(MeshError, match="fTetWild did not finish within") as info:
        mesh_file(PEANUT, timeout=0.01)  # fTetWild runs in a child process, stopped at the timeout
    assert str(PEANUT) in str(info.value)
