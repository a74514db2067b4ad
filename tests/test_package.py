"""The wheel carries glsl/ and renders from a fresh environment in another folder."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(out), str(ROOT)], check=True)
    (path,) = out.glob("rawk_render-*.whl")
    return path


def test_wheel_carries_every_shader(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    shaders = {p.relative_to(ROOT / "glsl").as_posix() for p in (ROOT / "glsl").rglob("*")
               if p.suffix in {".vert", ".frag", ".geom", ".glsl"}}
    assert shaders and {f"rawk/glsl/{s}" for s in shaders} <= names
    assert "rawk/py.typed" in names


def test_wheel_renders_the_demo_from_another_folder(wheel, tmp_path):
    """A fresh venv holding only the wheel; its dependencies come from where this
    interpreter finds them, by a .pth line (a .pth in an added path is not executed, so an
    editable install of the checkout cannot leak in), and PYTHONPATH is not passed on."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    deps = {Path(importlib.import_module(m).__file__).resolve().parents[1]
            for m in ("numpy", "moderngl", "glcontext", "glfw", "trimesh", "PIL", "tqdm", "pyrr")}
    (site / "_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps) if d != ROOT))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(py), "-c", "import rawk; print(rawk.__file__)"], cwd=work,
                           capture_output=True, text=True, check=True, env=env).stdout.strip()
    assert Path(where).is_relative_to(site)
    subprocess.run([str(py), "-m", "rawk", "render", "-o", "demo.png", "--width", "64", "--height", "36"],
                   cwd=work, check=True, env=env)
    img = np.asarray(Image.open(work / "demo.png"))
    assert img.shape == (36, 64, 3)
    assert img.std() > 10            # a lit scene, not a flat fill
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 100
