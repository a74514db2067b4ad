"""The broken files shipped in Debian's assimp-testmodels: each one renders a sane picture
(bad normals repaired, bad vertices dropped) or fails with a SceneError naming the file --
never another exception, never a NaN pixel. And broken meshes are never taken for closed
ones (whose back faces the geometry pass culls)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

import rawk
from rawk.geometry import _is_closed

MODELS = Path("/usr/share/assimp/models")
BROKEN = ["glTF2/BoxWithInfinites-glTF-Binary/*.glb", "glTF2/IndexOutOfRange/*.gltf",
          "glTF2/wrongTypes/*.gltf", "glTF2/MissingBin/*.gltf", "glTF2/BoxBadNormals-glTF-Binary/*.glb",
          "invalid/*"]
FILES = sorted(p for pattern in BROKEN for p in MODELS.glob(pattern)) if MODELS.is_dir() else []


@pytest.mark.skipif(not FILES, reason="assimp-testmodels is not installed (.ci/run installs it)")
@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(MODELS)))
def test_broken_file_renders_sanely_or_fails_cleanly(render, path):
    try:
        scene = rawk.Scene.for_model(path)
    except rawk.SceneError as e:
        assert path.name in str(e)
        return
    frame = render(scene, 32, 18)
    assert np.isfinite(frame.hdr).all()
    hit = np.isfinite(frame.depth)
    assert hit.any(), "loaded but nothing visible"
    assert frame.hdr[hit].max() > 0.01, "visible but unlit (normals not repaired?)"


def test_the_expected_files_are_covered():
    if not MODELS.is_dir():
        pytest.skip("assimp-testmodels is not installed")
    names = {p.name for p in FILES}
    assert {"BoxWithInfinites.glb", "BoxBadNormals.glb", "BoxTextured.gltf"} <= names
    assert any(p.parent.name == "invalid" for p in FILES)


# --------------------------------------------------------------------------- closed meshes


def reference_closed(positions: np.ndarray, indices: np.ndarray) -> bool:
    """Geometry.closed spelled out one vertex, edge and face at a time: vertices merged on
    a grid of 1e-6 of the mesh's size; no triangle with two corners merged; every directed
    edge once and its reverse once; every connected piece of positive signed volume."""
    pos = positions.astype(np.float64)
    lo = pos.min(axis=0)
    step = 1e-6 * max(float((pos.max(axis=0) - lo).max()), 1e-30)
    ids: dict = {}
    vertex = [ids.setdefault(tuple(np.round((p - lo) / step).astype(np.int64)), len(ids))
              for p in pos]
    faces = [tuple(vertex[i] for i in f) for f in indices.tolist()]
    if any(len(set(f)) < 3 for f in faces):
        return False
    edges = [(f[k], f[(k + 1) % 3]) for f in faces for k in range(3)]
    if len(set(edges)) < len(edges) or any((b, a) not in set(edges) for a, b in edges):
        return False
    root = list(range(len(ids)))

    def find(v):
        while root[v] != v:
            v = root[v]
        return v

    for a, b in edges:
        root[find(a)] = find(b)
    volume: dict = {}
    corners = pos.tolist()
    for f, (i, j, k) in zip(faces, indices.tolist()):
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = corners[i], corners[j], corners[k]
        piece = find(f[0])
        volume[piece] = volume.get(piece, 0.0) + (
            x0 * (y1 * z2 - z1 * y2) + y0 * (z1 * x2 - x1 * z2) + z0 * (x1 * y2 - y1 * x2))
    return all(v > 0 for v in volume.values())


def closed_meshes():
    """Small closed, outward-wound meshes: positions (float32) and triangles."""
    sphere = trimesh.creation.icosphere(subdivisions=1)
    box = trimesh.creation.box(extents=(1.0, 2.0, 0.5))
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=8,
                                   minor_sections=6)
    tetra = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
             np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    shapes = [(m.vertices, m.faces) for m in (sphere, box, torus)] + [tetra]
    apart = (np.r_[sphere.vertices, box.vertices + 5.0], np.r_[sphere.faces, box.faces + 42])
    return shapes + [apart]


def perturbed(rng, positions, faces):
    """One random change that may or may not keep a mesh closed, with a label."""
    p, f = np.array(positions, np.float64), np.array(faces)
    kind = rng.integers(9)
    if kind == 0:      # turned and moved: still closed
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        p = p @ (q * np.sign(np.linalg.det(q))).T + rng.normal(size=3)
    elif kind == 1:    # mirrored: inside out
        p = p * [-1.0, 1.0, 1.0]
    elif kind == 2:    # one triangle turned over
        i = rng.integers(len(f))
        f[i] = f[i, ::-1]
    elif kind == 3:    # one triangle missing
        f = np.delete(f, rng.integers(len(f)), axis=0)
    elif kind == 4:    # one triangle twice
        f = np.r_[f, f[rng.integers(len(f))][None]]
    elif kind == 5:    # corners unshared (as STL stores them): merged again, still closed
        p, f = p[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
        p = p + rng.uniform(-1e-9, 1e-9, p.shape) * np.ptp(p, axis=0).max()
    elif kind == 6:    # a copy inside, inside out: positive in total, not closed
        f = np.r_[f, f[:, ::-1] + len(p)]
        p = np.r_[p, 0.3 * p + 0.7 * p.mean(axis=0)]
    elif kind == 7:    # a vertex moved onto another one: triangles collapse
        i, j = rng.choice(len(p), 2, replace=False)
        p[i] = p[j]
    else:              # corners shuffled within each triangle (keeping the winding)
        f = np.roll(f, rng.integers(3), axis=1)
        f = f[rng.permutation(len(f))]
    return p.astype(np.float32), f


def test_closed_agrees_with_the_reference_on_broken_meshes():
    rng = np.random.default_rng(7)
    verdicts = []
    for positions, faces in closed_meshes():
        p = np.asarray(positions, np.float32)
        assert _is_closed(p, faces) and reference_closed(p, faces)
        assert not _is_closed(p, faces[:, ::-1]) and not reference_closed(p, faces[:, ::-1])
        for _ in range(40):
            p2, f2 = perturbed(rng, positions, faces)
            if rng.random() < 0.3:  # and perturbed again
                p2, f2 = perturbed(rng, p2, f2)
            expected = reference_closed(p2, f2)
            assert _is_closed(p2, f2) == expected
            verdicts.append(expected)
    assert 50 < sum(verdicts) < len(verdicts) - 50   # both answers well represented


def test_closed_agrees_with_the_reference_on_random_triangles():
    """Faces of one or two tetrahedra on a few shared points, each face kept or dropped,
    turned over or doubled at random: closed now and then, mostly not."""
    rng = np.random.default_rng(8)
    tetra = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    verdicts = []
    for _ in range(300):
        p = rng.integers(0, 4, size=(8, 3)).astype(np.float32)
        faces = []
        for _ in range(rng.integers(1, 3)):
            for face in rng.choice(8, 4, replace=False)[tetra]:
                if rng.random() < 0.97:
                    faces.append(face[::-1] if rng.random() < 0.05 else face)
                if rng.random() < 0.03:
                    faces.append(face)
        if not faces:
            continue
        f = np.array(faces)
        expected = reference_closed(p, f)
        assert _is_closed(p, f) == expected
        verdicts.append(expected)
    assert 20 < sum(verdicts) < len(verdicts) - 20
