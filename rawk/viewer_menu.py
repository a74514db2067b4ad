"""What the viewer's overlay shows and the keys it lists: the settings menu (every setting
of :func:`rawk.settings.options`, one selected, its value stepped), the key map and its help
panel, and the light count of the status panel."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from .overlay import Line
from .scene import Scene
from .settings import PRESETS, Settings, options
from .viewer_camera import SHIFT_SPEED

ZERO_BELOW = 1.0 / 8.0      # of a setting's smallest positive preset value: stepping a
                            # decimal below it lands on 0 (a geometric ladder never would)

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


def lights_text(scene: Scene) -> str:
    """The overlay's light count: every light of the scene. (The frame stats' ``lights``
    counts only those the light buffer packs, without the shadowed ones.)"""
    n, shadowed = len(scene.lights), sum(1 for l in scene.lights if l.shadows)
    return f"{n} light{'' if n == 1 else 's'}" + (f", {shadowed} shadowed" if shadowed else "")


__all__ = ["step_value", "SettingsMenu", "Binding", "KEYMAP", "MOVE_KEYS", "MOUSE_HELP", "key_label",
           "help_lines", "lights_text", "WHITE", "DIM", "ACCENT", "NOTE", "ZERO_BELOW"]
