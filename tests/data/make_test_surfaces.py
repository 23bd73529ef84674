"""Generate the surfaces that test orchestrator.geometry (surfaces.py, tetra.py) and its benchmark.

    .venv/bin/python tests/data/make_test_surfaces.py

Writes tests/data/surfaces/*.{ply,stl,obj} (file units mm; every file is made here, deterministically,
from numpy, trimesh and manifold3d: no download; see tests/data/surfaces/README.md). The functions
are also imported by tests/test_surfaces.py and bench/meshing.py, which make the large surfaces
(200k to 1.3M faces) on the fly instead of committing them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parent / "surfaces"

#: Every surface made here, with what it tests (the README's table is made from this).
SURFACES: dict[str, str] = {
    "noisy_sphere.ply": "scan-like sphere, 80 mm: low-frequency bumps and 0.25 mm per-vertex noise, 5120 faces",
    "thin_cup.stl": "thin-walled cup, outer diameter 70 mm, height 80 mm, 4 mm wall and bottom",
    "star_prism.stl": "concave: a five-pointed star prism, 80 mm across, 30 mm thick, sharp re-entrant edges",
    "double_torus.stl": "genus 2: union of two overlapping tori (R 25 mm, r 9 mm)",
    "sphere_small_hole.stl": "noisy sphere with one vertex fan removed: a hole about 7 mm across",
    "sphere_large_hole.stl": "noisy sphere with a 30 mm cap removed: too large to close safely",
    "seams.obj": "textured UV sphere, 80 mm: vertices duplicated along the UV seam and at the poles (unmerged)",
    "decomposition.obj": "15-body convex decomposition of a torus (R 30 mm, r 10 mm), overlapping hulls",
    "bowtie.stl": "two 30 mm cubes sharing one edge: non-manifold edge",
    "lumpy_bunny.obj": "bunny-like lumpy closed surface of ~450 vertices that gmsh cannot reparametrise",
}


# --------------------------------------------------------------------------------------------------
# shapes (mm)
# --------------------------------------------------------------------------------------------------


def _bumps(directions: np.ndarray) -> np.ndarray:
    """Smooth radial offset (mm) as a function of the unit direction: a few low-order harmonics."""
    x, y, z = directions.T
    return (1.6 * x * y + 1.2 * (z**2 - 1.0 / 3.0) + 0.9 * np.sin(3.0 * x + 1.0) * np.cos(2.0 * y)
            + 0.5 * np.sin(5.0 * z + 2.0 * x))


def noisy_sphere(subdivisions: int = 4, *, radius: float = 40.0, noise: float = 0.25,
                 seed: int = 14) -> trimesh.Trimesh:
    """A scan-like sphere: icosphere with smooth bumps and Gaussian per-vertex radial noise (mm)."""
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    d = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    r = radius + _bumps(d) + noise * rng.standard_normal(len(d))
    return trimesh.Trimesh(d * r[:, None], s.faces, process=False)


def subdivided_sphere(n_faces: int, *, jitter: float = 0.02, seed: int = 8) -> trimesh.Trimesh:
    """The bench's input: the 1280-face noisy sphere, midpoint-subdivided until it has >= n_faces faces
    (1280, 5120, 20480, 81920, 327680, 1310720), every new vertex then moved radially by a Gaussian
    of ``jitter`` x the edge length (a scanner's jitter: no face stays exactly coplanar with its
    neighbours). The same solid at every face count (volumes within 0.05 %)."""
    m = noisy_sphere(subdivisions=3)
    n_base = len(m.vertices)
    while len(m.faces) < n_faces:
        m = m.subdivide()
    if len(m.vertices) > n_base and jitter > 0:
        rng = np.random.default_rng(seed)
        edge = float(m.edges_unique_length.mean())
        v = np.array(m.vertices)
        r = np.linalg.norm(v[n_base:], axis=1, keepdims=True)
        v[n_base:] *= 1.0 + jitter * edge * rng.standard_normal((len(v) - n_base, 1)) / r
        m = trimesh.Trimesh(v, m.faces, process=False)
    return m


def _latlong(n_lon: int, n_lat: int, radius_fn):
    """Vertices, faces and UVs of a latitude-longitude sphere whose texture seams are split, as a
    texture-mapped export writes it: the u = 0 and u = 1 columns are distinct vertices with the same
    position, and each pole is one vertex per longitude segment."""
    u = np.linspace(0.0, 1.0, n_lon + 1)  # n_lon + 1 columns: the seam column is duplicated
    v = np.linspace(0.0, 1.0, n_lat + 1)  # row 0 south pole, row n_lat north pole
    uu, vv = np.meshgrid(u, v)
    phi, theta = 2 * np.pi * uu, np.pi * (vv - 0.5)
    d = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], axis=-1)
    d[0] = (0.0, 0.0, -1.0)
    d[-1] = (0.0, 0.0, 1.0)
    d = d.reshape(-1, 3)
    verts = d * radius_fn(d)[:, None]
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    idx = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    faces = []
    for i in range(n_lat):
        a, b = idx[i, :-1], idx[i, 1:]
        c, e = idx[i + 1, :-1], idx[i + 1, 1:]
        if i > 0:  # no triangle with two vertices on the south pole
            faces.append(np.stack([a, b, e], axis=1))
        if i < n_lat - 1:
            faces.append(np.stack([a, e, c], axis=1))
    return verts, np.concatenate(faces), uv


def dense_scan(n_faces: int = 200_000, *, seed: int = 5) -> trimesh.Trimesh:
    """A dense scan-like surface (~n_faces faces, one vertex per pole, merged seam): the noisy
    sphere's bumps on a latitude-longitude grid plus 0.1 mm noise. Made on the fly (not committed)."""
    n_lat = max(8, int(round(np.sqrt(n_faces / 5.0))))
    n_lon = max(8, int(round(n_faces / (2.0 * (n_lat - 1)))))
    rng = np.random.default_rng(seed)
    verts, faces, _ = _latlong(n_lon, n_lat, lambda d: 40.0 + _bumps(d))
    m = trimesh.Trimesh(verts, faces, process=True)  # merges the seam and the poles
    m.vertices += 0.1 * rng.standard_normal(m.vertices.shape) * (m.vertex_normals)
    return m


def thin_cup(wall: float = 4.0, radius: float = 35.0, height: float = 80.0, sections: int = 40) -> trimesh.Trimesh:
    """A cup (a solid of revolution about z): the outer side, the rim, the inner side, the inside of
    the bottom; points every ~4 mm along the profile."""
    def seg(p, q):
        n = max(1, int(np.ceil(np.linalg.norm(np.subtract(q, p)) / 4.0)))
        return np.linspace(p, q, n + 1)[:-1]

    corners = [(0.0, 0.0), (radius, 0.0), (radius, height), (radius - wall, height), (radius - wall, wall), (0.0, wall)]
    profile = np.concatenate([seg(corners[k], corners[k + 1]) for k in range(len(corners) - 1)] + [[corners[-1]]])
    m = trimesh.creation.revolve(profile[::-1], sections=sections)
    m.vertices[np.abs(m.vertices) < 1e-9] = 0.0
    m = trimesh.Trimesh(np.round(m.vertices, 9), m.faces, process=True)
    if m.volume < 0:
        m.invert()
    return m


def star_prism(points: int = 5, outer: float = 40.0, inner: float = 17.0, thickness: float = 30.0,
               layers: int = 6) -> trimesh.Trimesh:
    """A star polygon extruded along z: fans from the centre on top and bottom, side walls in layers."""
    k = 2 * points
    ang = np.pi / 2 + np.arange(k) * np.pi / points
    rad = np.where(np.arange(k) % 2 == 0, outer, inner)
    ring = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    zs = np.linspace(-thickness / 2, thickness / 2, layers + 1)
    verts = [np.c_[ring, np.full(k, z)] for z in zs]
    verts.append([[0.0, 0.0, zs[0]], [0.0, 0.0, zs[-1]]])
    verts = np.concatenate(verts)
    bottom_c, top_c = len(verts) - 2, len(verts) - 1
    faces = []
    for j in range(layers):
        for i in range(k):
            a, b = j * k + i, j * k + (i + 1) % k
            c, d = a + k, b + k
            faces += [[a, b, d], [a, d, c]]
    for i in range(k):
        faces.append([bottom_c, (i + 1) % k, i])
        faces.append([top_c, layers * k + i, layers * k + (i + 1) % k])
    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    if m.volume < 0:
        m.invert()
    return m


def double_torus() -> trimesh.Trimesh:
    """Genus 2: the boolean union (manifold3d) of two tori whose rings overlap."""
    a = trimesh.creation.torus(major_radius=25.0, minor_radius=9.0, major_sections=48, minor_sections=16)
    b = a.copy()
    a.apply_translation((-21.0, 0.0, 0.0))
    b.apply_translation((21.0, 0.0, 0.0))
    return trimesh.boolean.union([a, b], engine="manifold")


def sphere_with_hole(cap_mm: float) -> trimesh.Trimesh:
    """The noisy sphere with the faces near its north pole removed: with ``cap_mm`` 0 only the fan of
    the top vertex (a hole one ring across), else every face whose centroid is within cap_mm / 2 of
    the z axis on the top."""
    m = noisy_sphere(subdivisions=4)
    c = m.triangles_center
    if cap_mm <= 0:
        top = int(np.argmax(m.vertices[:, 2]))
        drop = np.any(m.faces == top, axis=1)
    else:
        drop = (np.hypot(c[:, 0], c[:, 1]) < cap_mm / 2) & (c[:, 2] > 0)
    return trimesh.Trimesh(m.vertices, m.faces[~drop], process=False)


def decomposition(pieces: int = 15, major: float = 30.0, minor: float = 10.0, overlap_deg: float = 3.0):
    """A convex decomposition as V-HACD-like tools write it: the convex hulls of ``pieces`` sectors of
    a torus, each sector widened by ``overlap_deg`` on both sides so neighbours overlap."""
    hulls = []
    for i in range(pieces):
        a0 = 2 * np.pi * i / pieces - np.radians(overlap_deg)
        a1 = 2 * np.pi * (i + 1) / pieces + np.radians(overlap_deg)
        t = np.linspace(a0, a1, 5)
        p = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        tt, pp = np.meshgrid(t, p)
        pts = np.stack([(major + minor * np.cos(pp)) * np.cos(tt), (major + minor * np.cos(pp)) * np.sin(tt),
                        minor * np.sin(pp)], axis=-1).reshape(-1, 3)
        hulls.append(trimesh.convex.convex_hull(pts))
    return hulls


def bowtie() -> trimesh.Trimesh:
    """Two cubes that share exactly one edge (the line x = y = 0): that edge has four faces."""
    a = trimesh.creation.box(extents=(30.0, 30.0, 30.0))
    b = a.copy()
    a.apply_translation((15.0, 15.0, 0.0))
    b.apply_translation((-15.0, -15.0, 0.0))
    return trimesh.Trimesh(np.concatenate([a.vertices, b.vertices]), np.concatenate([a.faces, b.faces + 8]),
                           process=True)


def lumpy_bunny() -> trimesh.Trimesh:
    """A bunny-like lumpy closed surface of about 450 vertices: the union of ellipsoids (body, head,
    ears, tail, feet), decimated by quadric error to ~900 faces like the small scanned bunny."""
    def ellipsoid(centre, axes, rot=None, sub=3):
        e = trimesh.creation.icosphere(subdivisions=sub, radius=1.0)
        e.apply_scale(axes)
        if rot is not None:
            e.apply_transform(trimesh.transformations.rotation_matrix(np.radians(rot[0]), rot[1]))
        e.apply_translation(centre)
        return e

    parts = [
        ellipsoid((0, 0, 0), (30, 22, 22)),  # body
        ellipsoid((26, 0, 18), (14, 13, 13)),  # head
        ellipsoid((26, -6, 38), (4, 3, 14), (-15, (1, 0, 0))),  # ears
        ellipsoid((26, 6, 38), (4, 3, 14), (15, (1, 0, 0))),
        ellipsoid((-30, 0, 4), (6, 6, 6)),  # tail
        ellipsoid((16, -10, -18), (10, 5, 5)),  # front feet
        ellipsoid((16, 10, -18), (10, 5, 5)),
        ellipsoid((-12, -14, -14), (14, 7, 9)),  # haunches
        ellipsoid((-12, 14, -14), (14, 7, 9)),
    ]
    m = trimesh.boolean.union(parts, engine="manifold")
    rng = np.random.default_rng(0)
    m.vertices += 0.4 * rng.standard_normal(m.vertices.shape)
    m = m.simplify_quadric_decimation(face_count=902)
    return trimesh.Trimesh(m.vertices, m.faces, process=True)


# --------------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------------


def write_seams_obj(path: Path) -> None:
    """A textured OBJ whose vertices are split at the UV seam and the poles: ``v``/``vt`` lines in
    pairs, faces ``f v/vt``; the duplicated positions are written as float32 would round them (some
    differ from their twin by ~4e-6 mm)."""
    verts, faces, uv = _latlong(32, 16, lambda d: np.full(len(d), 40.0))
    rng = np.random.default_rng(3)
    seam = np.isclose(uv[:, 0], 1.0) | np.isclose(uv[:, 1], 0.0) | np.isclose(uv[:, 1], 1.0)
    jitter = seam & (rng.random(len(verts)) < 0.5)
    verts = verts.copy()
    verts[jitter] += rng.choice([-4e-6, 4e-6], size=(int(jitter.sum()), 3))
    lines = ["# textured UV sphere, r = 40 mm, vertices split along the texture seam (generated, CC0)"]
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in verts]
    lines += [f"vt {a:.6f} {b:.6f}" for a, b in uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in faces + 1]
    path.write_text("\n".join(lines) + "\n")


def write_multi_obj(path: Path, bodies) -> None:
    """One OBJ with one ``o`` object per body."""
    lines = ["# convex decomposition of a torus into overlapping hulls (generated, CC0)"]
    offset = 1
    for k, b in enumerate(bodies):
        lines.append(f"o hull_{k:02d}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in b.vertices]
        lines += [f"f {a} {b_} {c}" for a, b_, c in b.faces + offset]
        offset += len(b.vertices)
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    noisy_sphere().export(OUT / "noisy_sphere.ply")
    thin_cup().export(OUT / "thin_cup.stl")
    star_prism().export(OUT / "star_prism.stl")
    double_torus().export(OUT / "double_torus.stl")
    sphere_with_hole(0.0).export(OUT / "sphere_small_hole.stl")
    sphere_with_hole(30.0).export(OUT / "sphere_large_hole.stl")
    write_seams_obj(OUT / "seams.obj")
    write_multi_obj(OUT / "decomposition.obj", decomposition())
    bowtie().export(OUT / "bowtie.stl")
    b = lumpy_bunny()
    b.export(OUT / "lumpy_bunny.obj")
    for name in SURFACES:
        size = (OUT / name).stat().st_size
        assert size < 1_000_000, (name, size)
        print(f"{name:24s} {size / 1e3:7.1f} kB")


if __name__ == "__main__":
    main()
