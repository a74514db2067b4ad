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

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import glfw
import moderngl
import numpy as np

from .context import GL_REQUIRED, RawGL
from .errors import ContextError, RawkError
from .outputs import write_all
from .overlay import Line, Overlay
from .renderer import Renderer
from .scene import Camera, Scene
from .settings import PRESETS, Settings, options
from .shaders import ProgramCache

FIXED_STEP = 1.0 / 60.0     # animation seconds per frame of a scripted run
LOOK_DEG_PER_PIXEL = 0.25   # mouse sensitivity of orbiting and looking
MAX_PITCH = 89.0            # degrees: the view never points straight up or down (look-at up)
DOLLY = 0.9                 # one scroll step scales the orbit distance by this
SHIFT_SPEED = 4.0           # Shift multiplies the fly speed
ZERO_BELOW = 1.0 / 8.0      # of a setting's smallest positive preset value: stepping a
                            # decimal below it lands on 0 (a geometric ladder never would)

Animate = Callable[[Scene, float], None]

# Overlay text colours: values, headings, the selected setting, messages.
WHITE, DIM = (0.92, 0.92, 0.92, 1.0), (0.6, 0.7, 0.8, 1.0)
ACCENT, NOTE = (1.0, 0.8, 0.3, 1.0), (0.5, 1.0, 0.5, 1.0)


# --------------------------------------------------------------------------- settings


def step_value(meta: Mapping[str, Any], value: Any, direction: int) -> Any:
    """The next (``direction`` +1) or previous (-1) value of one setting, from its metadata:
    the neighbouring choice (wrapping around), or a geometric step of a number (x2 for
    integers, x sqrt(2) for decimals, kept to 4 significant digits) clamped to [lo, hi].
    From 0 a step up goes to the smallest positive preset value."""
    choices = meta["choices"]
    if choices is not None:
        return choices[(choices.index(value) + direction) % len(choices)]
    lo, hi, kind = meta["lo"], meta["hi"], meta["type"]
    seed = min((v for v in meta["presets"].values() if v > 0), default=1)
    factor = 2.0 if kind is int else math.sqrt(2.0)
    if direction > 0:
        new = value * factor if value > 0 else seed
    else:
        new = value / factor
        if lo == 0 and new < seed * ZERO_BELOW:
            new = 0
    if kind is int:
        new = int(round(new))
        if new == value:
            new = value + direction
    else:
        new = float(f"{new:.4g}")
    return min(max(new, lo), hi)


def _show(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


class SettingsMenu:
    """Every setting of ``options()`` in one list, one of them selected."""

    def __init__(self) -> None:
        self.items = list(options())
        self.selected = 0

    @property
    def key(self) -> str:
        return self.items[self.selected][0]

    def move(self, direction: int) -> None:
        self.selected = (self.selected + direction) % len(self.items)

    def step(self, settings: Settings, effective: Settings, direction: int) -> Settings:
        """``settings`` with the selected key stepped from its ``effective`` value."""
        key, meta = self.items[self.selected]
        return settings.replace({key: step_value(meta, effective.get(key), direction)})

    def reset(self, settings: Settings) -> Settings:
        """``settings`` without the selected key: it takes its preset's (or scene's) value."""
        return Settings(**{k: v for k, v in settings.explicit.items() if k != self.key})

    def lines(self, effective: Settings, explicit: Mapping[str, Any]) -> list[Line]:
        """One overlay line per setting: marker, key, effective value, "*" if set explicitly."""
        return [(f"{'>' if i == self.selected else ' '}\t{key}\t{_show(effective.get(key))}"
                 f"{' *' if key in explicit else ''}", ACCENT if i == self.selected else WHITE)
                for i, (key, _) in enumerate(self.items)]


# --------------------------------------------------------------------------- camera


def _turn(v: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """``v`` turned ``yaw`` degrees about world y and ``pitch`` degrees up, its elevation
    kept within MAX_PITCH."""
    r = float(np.linalg.norm(v))
    az = math.atan2(v[0], v[2]) + math.radians(yaw)
    el = math.asin(max(-1.0, min(1.0, v[1] / r))) + math.radians(pitch)
    el = max(-math.radians(MAX_PITCH), min(math.radians(MAX_PITCH), el))
    return r * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])


class CameraRig:
    """An orbit camera (around ``target``) or a fly camera (from ``position``), kept as the
    look-at pair of a :class:`Camera`; lens and clip planes stay the home camera's."""

    def __init__(self, home: Camera, speed: float) -> None:
        self.home, self.speed = home, speed   # speed: metres per second of the fly camera
        self.fly = False
        self.reset()

    def reset(self) -> None:
        self.position = np.array(self.home.position)
        self.target = np.array(self.home.target)

    def camera(self) -> Camera:
        h = self.home
        return Camera(self.position, self.target, up=h.up, fov_y=h.fov_y, near=h.near, far=h.far,
                      projection=h.projection, K=h.K, view_height=h.view_height)

    def drag(self, dx: float, dy: float) -> None:
        """Left drag: orbit around the target, or look around in fly mode."""
        if self.fly:
            self.look(dx, dy)
        else:
            k = LOOK_DEG_PER_PIXEL
            self.position = self.target + _turn(self.position - self.target, -dx * k, dy * k)

    def look(self, dx: float, dy: float) -> None:
        """Turn the view about the eye (the target moves)."""
        k = LOOK_DEG_PER_PIXEL
        self.target = self.position + _turn(self.target - self.position, -dx * k, -dy * k)

    def move(self, forward: float, right: float, up: float, seconds: float) -> None:
        """Fly (or, in orbit mode, carry the target along): along the view, to its right, and
        along world up."""
        f = self.target - self.position
        f /= np.linalg.norm(f)
        r = np.cross(f, self.home.up)
        r /= np.linalg.norm(r)
        delta = (forward * f + right * r + up * np.array([0.0, 1.0, 0.0])) * self.speed * seconds
        self.position = self.position + delta
        self.target = self.target + delta

    def zoom(self, steps: float) -> None:
        """Scroll: dolly towards the target (never reaching it), or fly forward."""
        if self.fly:
            self.move(steps, 0.0, 0.0, 0.25)
        else:
            self.position = self.target + (self.position - self.target) * DOLLY ** steps


# --------------------------------------------------------------------------- keys


@dataclass(frozen=True)
class Binding:
    keys: tuple[str, ...]   # GLFW key names without "KEY_"
    action: str             # the Viewer method it calls
    help: str
    repeat: bool = False    # also on key repeat (held key)


KEYMAP: tuple[Binding, ...] = (
    Binding(("UP",), "select_previous", "select the setting above", True),
    Binding(("DOWN",), "select_next", "select the setting below", True),
    Binding(("RIGHT", "RIGHT_BRACKET"), "step_up", "next choice, or the number x2 (x1.41)", True),
    Binding(("LEFT", "LEFT_BRACKET"), "step_down", "previous choice, or the number /2 (/1.41)",
            True),
    Binding(("BACKSPACE",), "reset_setting", "the selected setting back to its preset value"),
    Binding(("P",), "next_preset", "next preset: " + " > ".join(PRESETS)),
    Binding(("C",), "toggle_fly", "orbit / fly camera"),
    Binding(("HOME",), "reset_camera", "camera back to the start"),
    Binding(("SPACE",), "toggle_pause", "pause / run the animation"),
    Binding(("O",), "toggle_overlay", "hide / show this overlay"),
    Binding(("H", "F1"), "toggle_help", "this help / the settings list"),
    Binding(("K", "F12"), "screenshot", "screenshot of the window (PNG)"),
    Binding(("ESCAPE",), "quit", "close the window"),
)
# Held keys: (forward, right, up) directions of the camera's motion.
MOVE_KEYS = {"W": (1, 0, 0), "S": (-1, 0, 0), "D": (0, 1, 0), "A": (0, -1, 0),
             "E": (0, 0, 1), "Q": (0, 0, -1)}
MOUSE_HELP = (("left drag", "orbit around the target (fly: look around)"),
              ("right drag", "look around"),
              ("scroll", "dolly to the target (fly: move forward)"),
              ("W A S D Q E", f"move (E/Q: up/down); Shift x{SHIFT_SPEED:g}"))


_LABELS = {"LEFT_BRACKET": "[", "RIGHT_BRACKET": "]", "ESCAPE": "Esc"}


def key_label(name: str) -> str:
    """How the help shows a GLFW key name: "W", "F12", "Up", "Backspace", "[", "Esc"."""
    if name in _LABELS:
        return _LABELS[name]
    return name if len(name) == 1 or (name[0] == "F" and name[1:].isdigit()) else name.title()


def help_lines() -> list[Line]:
    """The help panel, generated from KEYMAP and MOUSE_HELP."""
    rows = [(" / ".join(key_label(k) for k in b.keys), b.help) for b in KEYMAP] + list(MOUSE_HELP)
    return [("keys", DIM)] + [(f"  {k}\t{h}", WHITE) for k, h in rows]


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


def lights_text(scene: Scene) -> str:
    """The overlay's light count: every light of the scene. (The frame stats' ``lights``
    counts only those the light buffer packs, without the shadowed ones.)"""
    n, shadowed = len(scene.lights), sum(1 for l in scene.lights if l.shadows)
    return f"{n} light{'' if n == 1 else 's'}" + (f", {shadowed} shadowed" if shadowed else "")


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
            self.present = self.programs.get("fullscreen.vert", "overlay/present.frag")
            self.present_vao = self.ctx.vertex_array(self.present, [])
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
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.renderer.pipeline.textures["color"].use(0)
        self.present["s_color"].value = 0
        self.present_vao.render(moderngl.TRIANGLES, vertices=3)
        if self.show_overlay:
            ww = glfw.get_window_size(self.window)[0]
            self.overlay.draw(self._status_lines(), self._menu_lines(), (w, h),
                              scale=max(1, round(w / max(ww, 1))))
        last = self.frames is not None and self.frame == self.frames - 1
        if self._shot_wanted or (last and self.screenshot_path is not None):
            self._save_screenshot(w, h)
        glfw.swap_buffers(self.window)

    def _draw(self) -> dict[str, Any]:
        """Render the scene; settings that fail to render are taken back (and shown)."""
        try:
            stats = self.renderer.draw(self.scene, self.rig.camera())
        except RawkError as e:
            if self.renderer.settings is self.good_settings:
                raise
            self.renderer.settings = self.good_settings
            self.say(f"not applied: {str(e).splitlines()[0]}")
            stats = self.renderer.draw(self.scene, self.rig.camera())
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
        for name in ("overlay", "present_vao", "programs"):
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
