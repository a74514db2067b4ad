"""``rawk view``: the renderer in a GLFW window.

An orbit and a fly camera, every setting of :func:`rawk.settings.options` on the keyboard
(a list in the overlay: select one, step its value), presets, per-stage GPU times and the
frame time in a text overlay drawn by rawk itself, and screenshots of the window as shown.

Each frame the pipeline renders into its own targets; its ``color`` slot (the display
image, exactly what ``Renderer.render`` returns as ``frame.color``) is copied pixel for
pixel into the window, then the overlay is drawn over it. A screenshot is the window's
picture, so it includes the overlay while the overlay is shown.

Scripted runs (``frames=N``) step the animation clock by :data:`FIXED_STEP` per frame,
so frame i shows animation time ``i * FIXED_STEP`` whatever the machine's speed.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import glfw
import moderngl
import numpy as np

from .context import GL_REQUIRED, RawGL
from .errors import ContextError, RawkError
from .outputs import write_all
from .overlay import Line, Overlay
from .renderer import Renderer
from .scene import Scene
from .settings import PRESETS, Settings
from .shaders import ProgramCache
# The camera, the settings menu and the key map have modules of their own; their names are
# rawk.viewer's as well.
from .viewer_camera import DOLLY, LOOK_DEG_PER_PIXEL, MAX_PITCH, SHIFT_SPEED, CameraRig  # noqa: F401
from .viewer_menu import (ACCENT, DIM, KEYMAP, MOUSE_HELP, MOVE_KEYS, NOTE, WHITE, ZERO_BELOW,  # noqa: F401
                          Binding, SettingsMenu, help_lines, key_label, lights_text, step_value)

FIXED_STEP = 1.0 / 60.0     # animation seconds per frame of a scripted run

Animate = Callable[[Scene, float], None]


# --------------------------------------------------------------------------- window


def _glfw_error() -> str:
    description = glfw.get_error()[1]
    return description.decode(errors="replace") if description else "no reason given"


def open_window(width: int, height: int, title: str):
    """A visible GLFW window with a current OpenGL 3.3 core, forward-compatible context."""
    glfw.ERROR_REPORTING = "log"   # failures become ContextErrors below; the rest is logged
    if not glfw.init():
        raise ContextError("no display: run under a desktop or xvfb-run; for headless "
                           f"rendering use rawk render (GLFW: {_glfw_error()})")
    for hint, value in ((glfw.CONTEXT_VERSION_MAJOR, GL_REQUIRED // 100),
                        (glfw.CONTEXT_VERSION_MINOR, GL_REQUIRED % 100 // 10),
                        (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE),
                        (glfw.OPENGL_FORWARD_COMPAT, True),
                        # The window shows finished images only: no depth or stencil
                        # buffer, so no state a stage leaves behind can mask the copy.
                        (glfw.DEPTH_BITS, 0), (glfw.STENCIL_BITS, 0)):
        glfw.window_hint(hint, value)
    window = glfw.create_window(width, height, title, None, None)
    if not window:
        reason = _glfw_error()
        glfw.terminate()
        raise ContextError(f"could not open a {width}x{height} window with an OpenGL 3.3 core "
                           f"context (GLFW: {reason})")
    glfw.make_context_current(window)
    return window


def _free_name(pattern: str = "rawk-{:04d}.png") -> Path:
    n = 1
    while Path(pattern.format(n)).exists():
        n += 1
    return Path(pattern.format(n))


class Viewer:
    """A window showing ``scene``; ``run()`` until it is closed (or ``frames`` are shown)."""

    def __init__(self, scene: Scene, settings: Settings, width: int, height: int, *,
                 animate: Animate | None = None, frames: int | None = None,
                 screenshot: Path | None = None, overlay: bool = True, title: str = "rawk") -> None:
        self.scene, self.animate = scene, animate
        self.frames, self.screenshot_path = frames, screenshot
        self.window = open_window(width, height, title)
        try:
            self.ctx = moderngl.create_context(require=GL_REQUIRED)
            gl = RawGL(lambda name: glfw.get_proc_address(name.decode()) or 0)
            fw, fh = glfw.get_framebuffer_size(self.window)
            self.renderer = Renderer(fw, fh, settings=settings, ctx=self.ctx, gl=gl)
            self.programs = ProgramCache(self.ctx)
            self.overlay = Overlay(self.ctx, self.programs)
        except BaseException:
            self.close()
            raise
        bounds = scene.bounds()
        size = float(np.linalg.norm(bounds[1] - bounds[0])) if bounds is not None else 8.0
        self.rig = CameraRig(scene.camera or scene.frame_camera(aspect=fw / fh), speed=size / 8)
        self.menu = SettingsMenu()
        self.good_settings = settings   # the last settings that rendered
        self.show_overlay, self.show_help, self.paused = overlay, False, False
        self.clock, self.frame, self.frame_ms = 0.0, 0, 0.0
        self.message, self.message_until = "", 0.0
        self.stats: dict[str, Any] = {}
        self._last_time = time.perf_counter()
        self._cursor: tuple[float, float] | None = None
        self._shot_wanted = False
        self._actions = {getattr(glfw, f"KEY_{k}"): b for b in KEYMAP for k in b.keys}
        glfw.swap_interval(0 if frames is not None else 1)
        glfw.set_key_callback(self.window, self._on_key)
        glfw.set_cursor_pos_callback(self.window, self._on_cursor)
        glfw.set_scroll_callback(self.window, lambda _w, _x, dy: self.rig.zoom(dy))
        # Live resizing blocks the event loop on some platforms: render from the callback.
        glfw.set_framebuffer_size_callback(self.window, lambda *_: self._present())

    # -- loop -----------------------------------------------------------------------------
    def run(self) -> None:
        while not glfw.window_should_close(self.window):
            glfw.poll_events()
            self._advance()
            self._present()
            self.frame += 1
            if self.frames is not None and self.frame >= self.frames:
                break

    def _advance(self) -> None:
        now = time.perf_counter()
        dt = FIXED_STEP if self.frames is not None else now - self._last_time
        if self.frame:   # frame time, smoothed over about ten frames
            ms = (now - self._last_time) * 1e3
            self.frame_ms = ms if self.frame == 1 else self.frame_ms + (ms - self.frame_ms) * 0.1
        self._last_time = now
        motion = np.zeros(3)
        for key, direction in MOVE_KEYS.items():
            if glfw.get_key(self.window, getattr(glfw, f"KEY_{key}")) == glfw.PRESS:
                motion += direction
        if motion.any():
            fast = any(glfw.get_key(self.window, k) == glfw.PRESS
                       for k in (glfw.KEY_LEFT_SHIFT, glfw.KEY_RIGHT_SHIFT))
            self.rig.move(*motion, dt * (SHIFT_SPEED if fast else 1.0))
        if self.animate is not None and (self.frame == 0 or not self.paused):
            self.animate(self.scene, self.clock)
        if not self.paused:
            self.clock += dt

    def _present(self) -> None:
        w, h = glfw.get_framebuffer_size(self.window)
        if w == 0 or h == 0:   # minimised
            return
        if (w, h) != (self.renderer.width, self.renderer.height):
            self.renderer.resize(w, h)
        screen = self.ctx.screen
        screen.viewport = (0, 0, w, h)
        screen.use()
        self.stats = self._draw()
        if self.show_overlay:
            ww = glfw.get_window_size(self.window)[0]
            self.overlay.draw(self._status_lines(), self._menu_lines(), (w, h),
                              scale=max(1, round(w / max(ww, 1))))
        last = self.frames is not None and self.frame == self.frames - 1
        if self._shot_wanted or (last and self.screenshot_path is not None):
            self._save_screenshot(w, h)
        glfw.swap_buffers(self.window)

    def _draw(self) -> dict[str, Any]:
        """Render the scene into the window (its ``color`` copied pixel for pixel); settings
        that fail to render are taken back (and shown)."""
        screen = self.ctx.screen
        try:
            stats = self.renderer.draw(self.scene, self.rig.camera(), target=screen)
        except RawkError as e:
            if self.renderer.settings is self.good_settings:
                raise
            self.renderer.settings = self.good_settings
            self.say(f"not applied: {str(e).splitlines()[0]}")
            stats = self.renderer.draw(self.scene, self.rig.camera(), target=screen)
        self.good_settings = self.renderer.settings
        return stats

    def _save_screenshot(self, w: int, h: int) -> None:
        self._shot_wanted = False
        pixels = np.frombuffer(self.ctx.screen.read(viewport=(0, 0, w, h), components=3), np.uint8)
        path = self.screenshot_path or _free_name()
        write_all({path: pixels.reshape(h, w, 3)[::-1]})   # GL rows are bottom-up
        self.say(f"saved {path}")

    # -- overlay --------------------------------------------------------------------------
    def say(self, text: str, seconds: float = 3.0) -> None:
        self.message, self.message_until = text, time.perf_counter() + seconds

    def _status_lines(self) -> list[Line]:
        """The left panel: renderer, camera mode, frame time and per-stage GPU times."""
        s = self.stats
        fps = 1e3 / self.frame_ms if self.frame_ms > 0 else 0.0
        gpu = s.get("gpu_ms", {})
        mode = ("fly" if self.rig.fly else "orbit") + (", paused" if self.paused else "")
        lines: list[Line] = [
            (f"rawk  {s.get('renderer', '')}  {self.renderer.width}x{self.renderer.height}", DIM),
            (f"{mode} camera  H: help  O: hide", DIM),
            (f"frame\t{self.frame_ms:.2f}\tms  {fps:.1f} fps", WHITE),
            (f"cpu\t{s.get('cpu_ms', 0.0):.2f}\tms  {lights_text(self.scene)}", WHITE),
            (f"gpu\t{sum(gpu.values()):.2f}\tms  (a few frames late)", WHITE),
        ]
        lines += [(f"  {stage}\t{ms:.2f}\tms", WHITE) for stage, ms in gpu.items()]
        if self.message and time.perf_counter() < self.message_until:
            lines.append((self.message, NOTE))
        return lines

    def _menu_lines(self) -> list[Line]:
        """The right panel: every setting (the selected one marked), or the help."""
        if self.show_help:
            return help_lines()
        effective = self.renderer.effective_settings(self.scene)
        return ([("settings: Up/Down select, Left/Right change", DIM),
                 ("Backspace: preset value  (* = set by you)", DIM)]
                + self.menu.lines(effective, self.renderer.settings.explicit))

    # -- input ----------------------------------------------------------------------------
    def _on_key(self, _window, key: int, _scancode: int, action: int, _mods: int) -> None:
        binding = self._actions.get(key)
        if binding is not None and (action == glfw.PRESS or
                                    (action == glfw.REPEAT and binding.repeat)):
            getattr(self, binding.action)()

    def _on_cursor(self, _window, x: float, y: float) -> None:
        if self._cursor is not None:
            dx, dy = x - self._cursor[0], y - self._cursor[1]
            if glfw.get_mouse_button(self.window, glfw.MOUSE_BUTTON_LEFT) == glfw.PRESS:
                self.rig.drag(dx, dy)
            elif glfw.get_mouse_button(self.window, glfw.MOUSE_BUTTON_RIGHT) == glfw.PRESS:
                self.rig.look(dx, dy)
        self._cursor = (x, y)

    # -- actions (KEYMAP) -----------------------------------------------------------------
    def select_previous(self) -> None:
        self.menu.move(-1)

    def select_next(self) -> None:
        self.menu.move(1)

    def step_up(self) -> None:
        self._step(1)

    def step_down(self) -> None:
        self._step(-1)

    def _step(self, direction: int) -> None:
        effective = self.renderer.effective_settings(self.scene)
        self.renderer.settings = self.menu.step(self.renderer.settings, effective, direction)

    def reset_setting(self) -> None:
        self.renderer.settings = self.menu.reset(self.renderer.settings)

    def next_preset(self) -> None:
        current = self.renderer.effective_settings(self.scene).preset
        preset = PRESETS[(PRESETS.index(current) + 1) % len(PRESETS)]
        self.renderer.settings = self.renderer.settings.replace({"preset": preset})
        self.say(f"preset {preset}")

    def toggle_fly(self) -> None:
        self.rig.fly = not self.rig.fly

    def reset_camera(self) -> None:
        self.rig.reset()

    def toggle_pause(self) -> None:
        self.paused = not self.paused

    def toggle_overlay(self) -> None:
        self.show_overlay = not self.show_overlay

    def toggle_help(self) -> None:
        self.show_help = not self.show_help

    def screenshot(self) -> None:
        self._shot_wanted = True

    def quit(self) -> None:
        glfw.set_window_should_close(self.window, True)

    # -- teardown -------------------------------------------------------------------------
    def close(self) -> None:
        """Free the GL objects (also of a viewer whose start failed part-way), then the window."""
        for name in ("overlay", "programs"):
            if hasattr(self, name):
                getattr(self, name).release()
        if hasattr(self, "renderer"):
            self.renderer.close()
        glfw.destroy_window(self.window)
        glfw.terminate()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def view(scene: Scene | None = None, settings: Settings | None = None, width: int = 1280,
         height: int = 720, *, animate: Animate | None = None, frames: int | None = None,
         screenshot: str | Path | None = None, overlay: bool = True) -> None:
    """Open a window on ``scene`` (default: the RawK demo, its lights moving) until it is
    closed, or for ``frames`` frames. ``animate(scene, seconds)`` is called before each frame.
    ``screenshot``: where K / F12 save (default ``rawk-NNNN.png``, numbered); a scripted
    run (``frames``) saves its last frame there."""
    if frames is not None and (not isinstance(frames, int) or frames < 1):
        raise RawkError(f"frames: expected a positive integer, got {frames!r}")
    if screenshot is not None and Path(screenshot).suffix.lower() != ".png":
        raise RawkError(f"screenshot {screenshot}: expected a .png file")
    title = "rawk"
    if scene is None:
        from . import demo
        scene, animate, title = demo.demo_scene(), demo.animate, "rawk - the RawK demo"
    with Viewer(scene, settings or Settings(), width, height, animate=animate, frames=frames,
                screenshot=None if screenshot is None else Path(screenshot), overlay=overlay,
                title=title) as v:
        v.run()


__all__ = ["view", "Viewer", "SettingsMenu", "CameraRig", "KEYMAP", "MOVE_KEYS", "FIXED_STEP",
           "step_value"]
