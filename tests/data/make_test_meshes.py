"""Regenerate the mesh files used by the tests and the shipped example user mesh.

    .venv/bin/python tests/data/make_test_meshes.py

Writes (deterministically, from trimesh primitives; file units are mm):
- scenarios/meshes/peanut.stl: a smooth "peanut" (two lobes and a waist), a surface of revolution
  about the x axis: length 120 mm, lobe diameter ~50 mm, waist diameter ~36 mm, 600 faces, closed;
- tests/data/capsule.obj, tests/data/peanut.ply: valid closed surfaces in other formats;
- tests/data/torus.stl: a torus (R 40 mm, r 15 mm, genus 1);
- tests/data/tetra.stl: a 4-triangle tetrahedron, 30 mm legs (coarse input: gmsh loops on it
  unless it is subdivided first);
- tests/data/open_box.stl: a 40 mm cube with one face removed (not watertight);
- tests/data/two_bodies.stl: two disjoint 20 mm cubes;
- tests/data/garbage.stl: text that is not an STL;
- tests/data/empty.obj: an OBJ with no faces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
SCENARIO_MESHES = ROOT / "scenarios" / "meshes"


def peanut_surface(length_mm: float = 120.0, radius_mm: float = 30.0, waist: float = 0.4,
                   rings: int = 17, sections: int = 20) -> trimesh.Trimesh:
    """Closed peanut surface in mm, axis along x, centred at the origin."""
    t = np.linspace(0.0, np.pi, rings)
    x = 0.5 * length_mm * np.cos(t)
    r = radius_mm * np.sin(t) * (1.0 - waist * np.exp(-(x / (0.175 * length_mm)) ** 2))
    r[0] = r[-1] = 0.0
    m = trimesh.creation.revolve(np.c_[r, x][::-1], sections=sections)  # about z
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # z -> x
    m.vertices[np.abs(m.vertices) < 1e-12] = 0.0
    return trimesh.Trimesh(np.round(m.vertices, 9), m.faces, process=True)


def main() -> None:
    DATA.mkdir(parents=True, exist_ok=True)
    SCENARIO_MESHES.mkdir(parents=True, exist_ok=True)
    peanut = peanut_surface()
    assert peanut.is_watertight and peanut.volume > 0
    peanut.export(SCENARIO_MESHES / "peanut.stl")
    peanut.export(DATA / "peanut.ply", encoding="ascii")
    trimesh.creation.capsule(height=60.0, radius=20.0, count=[12, 12]).export(DATA / "capsule.obj")
    trimesh.creation.torus(major_radius=40.0, minor_radius=15.0, major_sections=32,
                           minor_sections=16).export(DATA / "torus.stl")
    trimesh.Trimesh([[0, 0, 0], [30, 0, 0], [0, 30, 0], [0, 0, 30]],
                     [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]).export(DATA / "tetra.stl")
    box = trimesh.creation.box(extents=(40.0, 40.0, 40.0))
    keep = np.ones(len(box.faces), dtype=bool)
    keep[np.flatnonzero(box.face_normals[:, 2] > 0.5)] = False  # drop the top face (2 triangles)
    trimesh.Trimesh(box.vertices, box.faces[keep], process=False).export(DATA / "open_box.stl")
    a = trimesh.creation.box(extents=(20.0, 20.0, 20.0))
    b = a.copy()
    b.apply_translation((50.0, 0.0, 0.0))
    trimesh.util.concatenate([a, b]).export(DATA / "two_bodies.stl")
    (DATA / "garbage.stl").write_text("this is not an STL file\nsolid? no.\n")
    (DATA / "empty.obj").write_text("# no geometry\nv 0 0 0\nv 1 0 0\n")
    print("wrote", SCENARIO_MESHES / "peanut.stl", "and test files in", DATA)


if __name__ == "__main__":
    main()
