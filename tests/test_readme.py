"""Every fenced code block of README.md runs as written, at a small size: the scene file is
the one the Python blocks load, each Python block runs in a fresh interpreter in one folder,
and the dataset block's jobs are rendered by the `rawk batch` line that follows it."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README.read_text(), re.S)
PYTHON = [code for lang, code in BLOCKS if lang == "python"]
# What makes a block small: frame sizes and frame counts, nothing else.
SMALL = [(r"width=\d+, height=\d+", "width=48, height=27"),
         (r'"width": \d+, "height": \d+', '"width": 24, "height": 24'),
         (r"range\(360\)", "range(0, 360, 60)")]


def small(code: str) -> str:
    for pattern, repl in SMALL:
        code = re.sub(pattern, repl, code)
    return code


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A user's folder holding README's scene file as scene.json."""
    path = tmp_path_factory.mktemp("readme")
    (scene,) = [code for lang, code in BLOCKS if lang == "json"]
    (path / "scene.json").write_text(scene)
    return path


def run(code: str, folder: Path, check: str) -> None:
    """Run a README block, then `check` in the same interpreter (its asserts)."""
    script = folder / "block.py"
    script.write_text(small(code) + "\n" + check)
    out = subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stderr == "", out.stderr[-3000:]


def test_readme_blocks_are_the_ones_tested():
    assert [lang for lang, _ in BLOCKS] == ["python", "python", "python", "python", "json", "python"]
    # The intrinsics block keeps its size: K is in the pixels of that frame.
    for code in PYTHON[:3]:
        assert small(code) != code, "a README block has no size this test can shrink"


def test_api_block_renders_the_scene_file(folder):
    run(PYTHON[0], folder, """
import numpy as np
assert frame.color.shape == (27, 48, 3) and frame.color.dtype == np.uint8
assert frame.color.std() > 5 and np.isfinite(frame.hdr).all()
assert len(scene.lights) == 3 and np.isinf(frame.depth).any() and np.isfinite(frame.depth).any()
""")


def test_build_in_code_block_renders_and_changes(folder):
    run(PYTHON[1], folder, """
import numpy as np
assert first.color.shape == second.color.shape == (27, 48, 3)
# The ball stood in the middle of the view: removed, the floor behind it shows; the lamp at
# double intensity brightens the floor everywhere it reaches.
assert first.color.std() > 5 and not np.array_equal(first.color, second.color)
with np.errstate(invalid="ignore"):      # inf - inf where both missed
    floor = np.isfinite(first.depth) & np.isfinite(second.depth) & (np.abs(first.depth - second.depth) < 1e-4)
assert floor.sum() > 200
assert (second.hdr[floor].sum(axis=-1) >= first.hdr[floor].sum(axis=-1) - 1e-6).all()
assert (second.hdr[floor].sum() > 1.5 * first.hdr[floor].sum())
""")


def test_dataset_block_and_batch_line(folder):
    run(PYTHON[2], folder, "")
    jobs = [json.loads(line) for line in (folder / "jobs.jsonl").read_text().splitlines()]
    assert len(jobs) == 6
    line = [ln.strip() for ln in README.read_text().splitlines() if ln.strip().startswith("rawk batch jobs.jsonl")][0]
    command = line.split("#")[0].split()
    assert command == ["rawk", "batch", "jobs.jsonl", "--out", "dataset"]
    out = subprocess.run([sys.executable, "-m", "rawk", *command[1:]], cwd=folder, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    frames = [np.asarray(Image.open(folder / "dataset" / job["out"])) for job in jobs]
    depths = [np.load(folder / "dataset" / job["depth"]) for job in jobs]
    assert all(f.shape == (24, 24, 3) and f.std() > 5 for f in frames)
    assert all(d.shape == (24, 24) and np.isfinite(d).any() for d in depths)
    # An orbit: every camera sees the scene from elsewhere.
    assert len({f.tobytes() for f in frames}) == len(frames)


def test_intrinsics_block_reads_back_every_output(folder):
    run(PYTHON[3], folder, """
import numpy as np
assert f.color.shape == (480, 640, 3)
ball = f.instance == 7
assert set(np.unique(f.instance)) == {-1, 7} and 1000 < ball.sum() < 0.5 * ball.size
assert (f.semantic[ball] == 1).all() and (f.semantic[~ball] == -1).all()
np.testing.assert_allclose(np.linalg.norm(f.normal[ball], axis=-1), 1.0, atol=1e-3)
assert (f.normal[~ball] == 0).all() and (f.albedo[~ball] == 0).all()
np.testing.assert_allclose(f.meta["camera"]["K"], K)
# The sphere's centre, 1 m below the optical axis at 5 m, projects to (u, v) = (cx, cy + fy / 5)
# = (322.5, 355): the ray there meets the sphere at depth 5 (1 - 0.5 / sqrt(26)), and its 40
# facets lie up to r (1 - cos(pi / 40)) = 1.5 mm inside it.
depth = f.depth[355, 322:324].mean()
assert 0 <= depth - 5 * (1 - 0.5 / np.sqrt(26)) < 2e-3, depth
assert ball[355, 322] and ball[355, 323]
""")


def test_root_block_confines_what_a_scene_reads(folder):
    (folder / "elsewhere").mkdir(exist_ok=True)
    (folder / "elsewhere" / "scene.json").write_text(json.dumps(
        {"rawk_scene": 1, "meshes": [{"path": "../ball.stl"}]}))
    (folder / "ball.stl").write_text("solid x\nendsolid x\n")
    run(PYTHON[4], folder, """
import pytest
assert len(scene.meshes) == 2 and len(scene.lights) == 2
with pytest.raises(rawk.SceneError, match="expected a path inside the root folder"):
    rawk.Scene.load("elsewhere/scene.json", root="elsewhere")
""")
