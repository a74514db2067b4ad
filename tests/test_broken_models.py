"""The broken files shipped in Debian's assimp-testmodels: each one renders a sane picture
(bad normals repaired, bad vertices dropped) or fails with a SceneError naming the file --
never another exception, never a NaN pixel."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rawk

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
