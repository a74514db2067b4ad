"""``rawk view``: under Xvfb its window shows exactly what ``Renderer.render`` returns (blit
orientation and colour path), the overlay draws text, and every setting has keys."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import glfw
import numpy as np
import pytest
from PIL import Image

from rawk.demo import animate, demo_scene
from rawk.overlay import MARGIN, PANEL
from rawk.scene import PointLight, Scene
from rawk.settings import Settings, options
from rawk.viewer import (FIXED_STEP, KEYMAP, MOVE_KEYS, SettingsMenu, Viewer, help_lines, lights_text,
                         step_value)

ROOT = Path(__file__).resolve().parent.parent
W, H, FRAMES = 160, 90, 5


def rawk_env(**extra: str) -> dict[str, str]:
    """The environment for a ``python -m rawk`` child: this checkout first on the path."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path, **extra}


def xvfb(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """Run a command on a fresh virtual X display (skips where xvfb-run is missing)."""
    if shutil.which("xvfb-run") is None:
        pytest.skip("xvfb-run is missing (Debian: apt-get install xvfb xauth)")
    return subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x720x24", *args], cwd=cwd,
                          env=rawk_env(), capture_output=True, text=True, timeout=300)


def view_screenshot(tmp_path: Path, *flags: str) -> np.ndarray:
    out = tmp_path / "out.png"
    run = xvfb([sys.executable, "-m", "rawk", "view", "--frames", str(FRAMES), "--screenshot",
                str(out), "--width", str(W), "--height", str(H), *flags], cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    return np.asarray(Image.open(out).convert("RGB")).astype(np.int16)


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> dict[str, np.ndarray]:
    return {name: view_screenshot(tmp_path_factory.mktemp(name), *flags)
            for name, flags in (("plain", ("--no-overlay",)), ("overlay", ()))}


def test_window_shows_what_render_returns(shots, render):
    shot = shots["plain"]
    assert shot.shape == (H, W, 3)
    lum = shot @ np.array([0.2126, 0.7152, 0.0722])
    assert lum.mean() > 20 and lum.std() > 10, "the demo should be lit and not flat"
    # A scripted run shows frame i at animation time i * FIXED_STEP.
    expected = render(demo_scene(time=(FRAMES - 1) * FIXED_STEP), W, H).color.astype(np.int16)
    diff = np.abs(shot - expected).max(axis=2)
    assert (diff > 2).mean() < 1e-3, f"{(diff > 2).mean():.2%} of pixels differ by more than 2/255"
    # The comparison sees orientation: the image upside down is far off.
    assert (np.abs(shot[::-1] - expected).max(axis=2) > 2).mean() > 0.3


def test_overlay_draws_text_over_the_picture(shots):
    plain, shown = shots["plain"], shots["overlay"]
    corner = (slice(MARGIN + 1, 40), slice(MARGIN + 1, 80))   # inside the status panel
    under = plain[corner] * (1 - PANEL[3])   # the picture under the panel's translucent black
    lift = (shown[corner] - under).max(axis=2)
    assert (np.abs(lift) <= 2).mean() > 0.5, "the panel should darken the picture around the text"
    assert (lift > 60).sum() > 100, "the panel should hold light text"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs X11/Wayland: elsewhere "
                    "a window opens without DISPLAY")
def test_no_display_is_one_clear_error(tmp_path):
    env = {k: v for k, v in rawk_env().items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run = subprocess.run([sys.executable, "-m", "rawk", "view", "--frames", "1"], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 4
    assert run.stderr.startswith("rawk: error: no display: run under a desktop or xvfb-run")
    assert len(run.stderr.strip().splitlines()) == 1


def test_every_setting_is_on_the_keys():
    menu = SettingsMenu()
    assert [key for key, _ in menu.items] == [key for key, _ in options()]
    actions = {b.action for b in KEYMAP}
    assert {"select_next", "select_previous", "step_up", "step_down", "next_preset"} <= actions
    base = Settings()
    for key, _ in options():
        for direction in (1, -1):
            stepped = menu.step(base, base, direction)   # validated by Settings
            assert stepped.get(menu.key) != base.get(menu.key), (menu.key, direction)
        assert menu.reset(menu.step(base, base, 1)).get(menu.key) == base.get(menu.key)
        assert menu.key == key
        menu.move(1)
    assert menu.selected == 0, "moving past the last setting wraps to the first"


def test_keymap_is_consistent():
    names = [k for b in KEYMAP for k in b.keys] + list(MOVE_KEYS)
    assert len(names) == len(set(names)), "a key is bound twice"
    assert all(isinstance(getattr(glfw, f"KEY_{k}"), int) for k in names)
    assert all(callable(getattr(Viewer, b.action, None)) for b in KEYMAP)
    text = "\n".join(line for line, _ in help_lines())
    assert all(b.help in text for b in KEYMAP)


def test_numbers_step_geometrically_within_their_range():
    meta = dict(options())
    assert step_value(meta["shadow.resolution"], 512, 1) == 1024
    assert step_value(meta["shadow.resolution"], 4096, 1) == 4096     # clamped to hi
    assert step_value(meta["shadow.resolution"], 16, -1) == 16         # and to lo
    assert step_value(meta["shadow.esm_k"], 80.0, 1) == pytest.approx(80 * 2 ** 0.5, rel=1e-3)
    assert step_value(meta["bloom.strength"], 0.0, 1) == 0.04          # from 0: the preset value
    assert step_value(meta["bloom.strength"], 0.004, -1) == 0.0        # the ladder reaches 0
    assert step_value(meta["shadow.updates_per_frame"], 1, -1) == 0
    assert step_value(meta["aa"], "mlaa", 1) == "none"                 # choices wrap


def test_animate_moves_the_demo_lights_like_a_rebuild():
    scene = demo_scene()
    animate(scene, 2.5)
    assert [l.position for l in scene.lights] == [l.position for l in demo_scene(time=2.5).lights]


def test_overlay_counts_every_light_of_the_scene(render):
    scene = demo_scene()
    shadowed = sum(1 for l in scene.lights if l.shadows)
    assert len(scene.lights) == 406 and shadowed == 5
    # The frame stats count only the lights the light buffer packs (not the shadowed ones).
    assert render(scene, 16, 16).stats["lights"] == 401
    assert lights_text(scene) == "406 lights, 5 shadowed"
    # The status panel's text, from a stand-in for a viewer (no window needed).
    shown = SimpleNamespace(scene=scene, stats={"lights": 401, "gpu_ms": {}}, frame_ms=0.0,
                            rig=SimpleNamespace(fly=False), paused=False, message="",
                            renderer=SimpleNamespace(width=16, height=16))
    text = "\n".join(line for line, _ in Viewer._status_lines(shown))
    assert "406 lights, 5 shadowed" in text and "401" not in text
    one = Scene()
    one.add_light(PointLight((0.0, 1.0, 0.0)))
    assert lights_text(one) == "1 light"
