"""Every speed/accuracy knob of rawk, in one place.

One frozen dataclass per concern; each field's metadata holds its documentation, its valid
values and its value in each preset. The CLI's ``--set``, the scene file's ``"settings"``
object and the README's settings table are all generated from this metadata, so a knob is
written exactly once.

A field left as ``None`` takes its value from the preset; ``Settings.explicit`` remembers
which keys the user set, so a scene file's settings can sit between the preset and the
user's own choices (see :meth:`Settings.layered`).
"""
from __future__ import annotations

import dataclasses
import functools
import difflib
import math
from dataclasses import dataclass, field, fields
from typing import Any, Iterator, Mapping

from .errors import SettingsError
from .model import TONEMAPS

PRESETS = ("fast", "balanced", "reference")


def option(doc: str, *, presets: Any, choices: tuple | None = None,
           lo: float | None = None, hi: float | None = None, type: type = str) -> Any:
    """A setting: ``presets`` is one value for every preset or a dict preset -> value."""
    if not isinstance(presets, dict):
        presets = {p: presets for p in PRESETS}
    return field(default=None, metadata=dict(doc=doc, presets=presets, choices=choices,
                                             lo=lo, hi=hi, type=type))


def _describe(meta: Mapping) -> str:
    if meta["choices"] is not None:
        return " | ".join(str(c) for c in meta["choices"])
    kind = "integer" if meta["type"] is int else "number"
    return f"{kind} in [{meta['lo']:g}, {meta['hi']:g}]"


def _shown(value: Any) -> str:
    text = repr(value) if not isinstance(value, int) or value.bit_length() < 200 else "a huge integer"
    return text if len(text) <= 80 else text[:60] + "..." + text[-17:]


def _coerce(key: str, meta: Mapping, value: Any) -> Any:
    """Parse (strings from the CLI) and validate one value; raise with the valid range."""
    kind = meta["type"]
    try:
        if isinstance(value, str) and kind is not str:
            value = kind(float(value)) if kind is int and float(value).is_integer() else kind(value)
        if isinstance(value, bool) or (kind is str) != isinstance(value, str):
            raise TypeError
        if kind is int:
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int):
                raise TypeError
        elif kind is float:
            value = float(value)
            if not math.isfinite(value):
                raise ValueError
    except (TypeError, ValueError, OverflowError):   # OverflowError: an int past float's range
        raise SettingsError(f"setting {key!r}: expected {_describe(meta)}, got {_shown(value)}") from None
    if meta["choices"] is not None and value not in meta["choices"]:
        raise SettingsError(f"setting {key!r}: expected {_describe(meta)}, got {_shown(value)}")
    if meta["lo"] is not None and not (meta["lo"] <= value <= meta["hi"]):
        raise SettingsError(f"setting {key!r}: expected {_describe(meta)}, got {_shown(value)}")
    return value


class _Group:
    """Preset filling shared by every settings dataclass."""

    def _resolve(self, preset: str) -> None:
        for f in fields(self):
            if getattr(self, f.name) is None:   # explicit values were validated already
                object.__setattr__(self, f.name, f.metadata["presets"][preset])


@dataclass(frozen=True)
class LightingSettings(_Group):
    """Light pre-pass accumulation (Engel 2008/2009)."""
    specular: str = option(
        "Specular in the light buffer: `luminance` keeps one channel and rebuilds its colour "
        "from the diffuse chromaticity (RawK); `rgb` accumulates RGB specular in a second "
        "target (the exact model).", presets={"fast": "luminance", "balanced": "luminance",
                                              "reference": "rgb"}, choices=("luminance", "rgb"))
    light_buffer: str = option(
        "Light-buffer format. `rgba8` clamps to [0,1] and rounds every blend; `rgba16f` "
        "stalls once a pixel's sum exceeds ~2048x a light's contribution; `rgba32f` is exact "
        "to fp32.", presets={"fast": "rgba16f", "balanced": "rgba16f", "reference": "rgba32f"},
        choices=("rgba8", "rgba16f", "rgba32f"))
    pipeline: str = option(
        "`prepass` is RawK's light pre-pass (G-buffer, light buffer, resolve); `forward` is "
        "the baseline it is measured against: each object shaded in one pass looping over "
        "every light whose volume touches it (exact RGB specular; no screen-space skin).",
        presets="prepass", choices=("prepass", "forward"))
    gbuffer: str = option(
        "G-buffer layout (`pipeline=prepass`): `full` stores the view normal, specular power, "
        "albedo and specular colour in fp16 (28 bytes of colour a pixel with the linear depth); "
        "`compact` stores the normal octahedrally in RG16, albedo and specular colour in 8 bits "
        "of their square root (clamped to [0, 1]) and the specular power in 8 bits (log2(1 + "
        "power), clamped to 4095): 16 bytes, for GPUs where the G-buffer pass is bound by its writes "
        "(docs/NUMERICS.md gives each encoding's error).",
        presets="full", choices=("full", "compact"))
    light_bounds: str = option(
        "How a light is rasterised: `gs` is the screen box of its ellipsoid built in a geometry "
        "shader (full screen when the camera is inside), held for a spot to its cone's box; `fullscreen` shades every pixel for "
        "every light (the unbounded comparison); `tiled` bins the same boxes into "
        "`light_tile`-pixel tiles on the CPU and shades each pixel once, looping over its "
        "tile's lights (no per-light blending; shadowed lights keep `gs` boxes); `compute` "
        "does the same in a GL 4.3 compute shader with the lists built on the GPU (16-pixel "
        "tiles culled against their depth range, a spot by the sphere round its cone, shadowed "
        "lights included), and runs `gs` "
        "where the context has no GL 4.3; `auto` the one of `gs`, `tiled` and `compute` "
        "measured fastest on this GPU (on the first frame of at least 256x256 with 4 "
        "unshadowed lights; `gs` until then), remembered like `shadow.path`.",
        presets="gs", choices=("gs", "fullscreen", "tiled", "compute", "auto"))
    light_tile: int = option("Tile size in pixels of `light_bounds=tiled`.", presets=16,
                             lo=4, hi=256, type=int)
    screen_path: str = option(
        "How the full-screen passes after lighting run (resolve, display, the screen-space "
        "materials, bloom, AA): `fragment` as a triangle over the viewport; `compute` the "
        "same shader code as a GL 4.3 compute shader, one invocation a pixel (the screen-"
        "space materials select their pixels by material id instead of the stencil), and "
        "`fragment` where the context has no GL 4.3; `auto` each stage's passes the way "
        "measured faster for that stage on this GPU (on the first frame of at least 256x256; "
        "`fragment` until then), remembered like `shadow.path`.",
        presets="fragment", choices=("fragment", "compute", "auto"))
    transparency: str = option(
        "Blended (`kind: transparent`) objects, lit forward by the exact model: `sorted` draws "
        "them back to front by distance to the camera; `wboit` is weighted blended "
        "order-independent transparency (McGuire & Bavoil 2013), for scenes sorting fails.",
        presets="sorted", choices=("sorted", "wboit"))


@dataclass(frozen=True)
class ShadowSettings(_Group):
    """Cube shadow maps of shadowed lights, exponential shadow maps, the shadow cache
    (Engel FMX 2011; Annen et al. 2008 / Salvi 2008 ESM)."""
    path: str = option(
        "How cube maps are rendered: `gs` one pass, a geometry shader culls and emits each "
        "triangle per face; `vs` one pass, the vertex shader projects onto the three axes and "
        "the geometry shader only unpacks faces; `sixpass` one draw per face; `auto` the path "
        "measured fastest on this GPU.", presets="auto", choices=("gs", "vs", "sixpass", "auto"))
    resolution: int = option("Cube face size in texels.", presets={"fast": 256, "balanced": 512,
                             "reference": 1024}, lo=16, hi=4096, type=int)
    bits: int = option("Stored distance precision: 16 (UNORM16 linear distance) or 32 (float); "
                       "cascaded sun maps store their depths the same way.",
                       presets={"fast": 16, "balanced": 16, "reference": 32}, choices=(16, 32), type=int)
    esm_k: float = option(
        "ESM sharpness k in clamp(2 - exp(k (z - d)), 0, 1), z and d in units of the light's "
        "extent (of the cascade's width for a sun): fully dark ln(2)/k behind the occluder. "
        "Evaluated on the difference, so no k overflows.", presets={"fast": 40.0, "balanced": 80.0, "reference": 160.0}, lo=1.0, hi=500.0,
        type=float)
    bias: float = option("Receiver offset along its normal, in shadow-map texels at its distance.",
                         presets=1.5, lo=0.0, hi=16.0, type=float)
    cache_mb: float = option("Byte budget of the cube-map pool, in MiB (75: about 100 cubes of "
                             "256^2 x 6 at 16 bits); the pool always holds at least one cube, whatever this "
                             "says.", presets=75.0, lo=1.0, hi=65536.0, type=float)
    updates_per_frame: int = option(
        "Re-renders of existing maps allowed per frame (maps never rendered are always "
        "rendered).", presets={"fast": 4, "balanced": 8, "reference": 4096}, lo=0, hi=4096, type=int)


@dataclass(frozen=True)
class SunSettings(_Group):
    """Cascaded shadow maps of shadowed directional lights (practical splits, Zhang et al.
    2006; bounding-sphere cascades snapped to their texels, Valient 2008), filtered by ESM
    as the cube maps are (`shadow.esm_k`, `shadow.bits`)."""
    cascades: int = option(
        "Cascades per shadowed directional light: the view depths from the near plane to the "
        "scene's far side are split into this many slices, each in its own square map.",
        presets={"fast": 2, "balanced": 3, "reference": 4}, lo=1, hi=4, type=int)
    split: float = option(
        "Split scheme λ: slice i of N ends at λ n (f/n)^(i/N) + (1 − λ)(n + (f − n) i/N), "
        "1 logarithmic, 0 uniform.", presets=0.75, lo=0.0, hi=1.0, type=float)
    resolution: int = option("Side of each cascade's map in texels.", presets={
        "fast": 512, "balanced": 1024, "reference": 2048}, lo=64, hi=4096, type=int)
    bias: float = option("Receiver offset along its normal, in texels of its cascade.",
                         presets=1.5, lo=0.0, hi=16.0, type=float)


@dataclass(frozen=True)
class SkinSettings(_Group):
    """Screen-space subsurface scattering of skin (Hable et al. 2009; Jimenez et al. 2009;
    d'Eon & Luebke 2007)."""
    mode: str = option(
        "`jittered`: one pass of jittered disc taps with Hable's per-channel weights (RawK); "
        "`separable`: d'Eon's six-Gaussian profile as separable blurs (the accurate path); "
        "`off`: skin is shaded as opaque.", presets={"fast": "jittered", "balanced": "jittered",
                                                     "reference": "separable"},
        choices=("jittered", "separable", "off"))
    samples: int = option("Taps of the SSS kernel. jittered: 7 = centre + two 3-tap rings, 13 = "
                          "Hable's table, 25 = Hable's + point reflections; separable: taps per 1-D "
                          "pass over +-3 sigma.", presets={"fast": 7, "balanced": 13, "reference": 25},
                          choices=(7, 13, 25), type=int)
    width: float = option("Radius of the scattering kernel in world units: 3 sigma of d'Eon's widest "
                          "Gaussian (8.2 mm in real skin, so about 0.008 for a life-size head in "
                          "metres).", presets=0.01, lo=1e-5, hi=1.0, type=float)


@dataclass(frozen=True)
class BloomSettings(_Group):
    """Bloom: bright-pass, a downsample/upsample chain, added to the HDR image."""
    strength: float = option("Amount of bloom added; 0 turns the stage off.",
                             presets={"fast": 0.0, "balanced": 0.04, "reference": 0.04},
                             lo=0.0, hi=10.0, type=float)
    threshold: float = option("Radiance above which pixels bloom.", presets=1.0, lo=0.0,
                              hi=1e4, type=float)


@dataclass(frozen=True)
class DisplaySettings(_Group):
    """HDR to display: exposure, tone map, sRGB, anti-aliasing."""
    tonemap: str = option(
        "Tone map applied to `frame.color` (never to `frame.hdr`): `linear` clamps, `reinhard` "
        "is x/(1+x), `aces` is Narkowicz's fit of the ACES filmic curve.", presets="aces",
        choices=tuple(TONEMAPS))
    exposure: float = option("Linear scale applied before the tone map.", presets=1.0,
                             lo=1e-6, hi=1e6, type=float)
    aa: str = option("Anti-aliasing of `frame.color`: `fxaa`, `mlaa` (edge detection, blend "
                     "weights from edge shapes, neighbourhood blend) or `none`.",
                     presets={"fast": "fxaa", "balanced": "fxaa", "reference": "mlaa"},
                     choices=("none", "fxaa", "mlaa"))


# group attribute -> (class, key prefix). Lighting and display knobs are top-level keys
# (`specular`, `tonemap`, `aa`), as scene files and --set spell them (docs/scene-format.md).
_GROUPS = {"lighting": LightingSettings, "shadow": ShadowSettings, "sun": SunSettings,
           "sss": SkinSettings, "bloom": BloomSettings, "display": DisplaySettings}
_PREFIX = {"lighting": "", "shadow": "shadow.", "sun": "sun.", "sss": "sss.", "bloom": "bloom.",
           "display": ""}
# Dotted user-facing key -> (group attribute, field name).
_KEYS: dict[str, tuple[str, str]] = {}
for _group, _cls in _GROUPS.items():
    for _f in fields(_cls):
        _KEYS[_PREFIX[_group] + _f.name] = (_group, _f.name)


@dataclass(frozen=True)
class Settings:
    """All settings of a render. ``Settings(preset="fast", specular="rgb")``.

    Keyword arguments are the dotted keys with dots as-is where Python allows (pass others
    through :meth:`from_dict`). Unknown keys and out-of-range values raise SettingsError.
    """
    preset: str = "balanced"
    lighting: LightingSettings = field(default_factory=LightingSettings)
    shadow: ShadowSettings = field(default_factory=ShadowSettings)
    sun: SunSettings = field(default_factory=SunSettings)
    sss: SkinSettings = field(default_factory=SkinSettings)
    bloom: BloomSettings = field(default_factory=BloomSettings)
    display: DisplaySettings = field(default_factory=DisplaySettings)
    explicit: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __init__(self, preset: str | None = None, **overrides: Any) -> None:
        values = dict(overrides) if preset is None else {"preset": preset, **overrides}
        explicit = validate_overrides(values, "Settings")
        preset = explicit.get("preset", "balanced")
        groups = {name: cls() for name, cls in _GROUPS.items()}
        for key, value in explicit.items():
            if key != "preset":
                group, name = _KEYS[key]
                object.__setattr__(groups[group], name, value)
        for g in groups.values():
            g._resolve(preset)
        object.__setattr__(self, "preset", preset)
        for name, g in groups.items():
            object.__setattr__(self, name, g)
        object.__setattr__(self, "explicit", dict(explicit))

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> "Settings":
        return cls(**dict(mapping))

    def replace(self, overrides: Mapping[str, Any]) -> "Settings":
        """A copy with more explicit settings (a new ``preset`` re-bases every other key)."""
        return Settings(**{**self.explicit, **dict(overrides)})

    def layered(self, scene_settings: Mapping[str, Any]) -> "Settings":
        """Scene-file settings over the preset, under the user's explicit choices."""
        if not scene_settings:
            return self
        return Settings(**{**dict(scene_settings), **self.explicit})

    def get(self, key: str) -> Any:
        if key == "preset":
            return self.preset
        if key not in _KEYS:
            raise SettingsError(_unknown(key, "Settings"))
        group, name = _KEYS[key]
        return getattr(getattr(self, group), name)

    def as_dict(self) -> dict[str, Any]:
        """Every resolved setting, by dotted key (a new dict; computed once per Settings)."""
        cached = self.__dict__.get("_as_dict")
        if cached is None:
            cached = {key: self.get(key) for key, _ in options()}
            object.__setattr__(self, "_as_dict", cached)
        return dict(cached)

    # Shorthands used by the stages.
    def __getattr__(self, name: str) -> Any:
        if name in _KEYS:
            return self.get(name)
        raise AttributeError(name)


def options() -> Iterator[tuple[str, Mapping]]:
    """(dotted key, metadata) of every setting: the single source for CLI, docs and viewer."""
    return iter(_options())


@functools.lru_cache(maxsize=None)
def _options() -> tuple[tuple[str, Mapping], ...]:
    out = [("preset", dict(doc="Sets every other key at once.", choices=PRESETS, type=str,
                           presets={p: p for p in PRESETS}, lo=None, hi=None))]
    for key, (group, name) in _KEYS.items():
        out.append((key, next(f.metadata for f in fields(_GROUPS[group]) if f.name == name)))
    return tuple(out)


def _unknown(key: str, where: str) -> str:
    known = [k for k, _ in options()]
    near = difflib.get_close_matches(key, known, n=1)
    hint = f"; did you mean {near[0]!r}?" if near else f"; known settings: {', '.join(known)}"
    return f"{where}: unknown setting {key!r}{hint}"


def validate_overrides(mapping: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check a dotted-key mapping (scene file, CLI, API); return it with parsed values.

    Nested objects (``{"shadow": {"resolution": 512}}``) are flattened to dotted keys.
    """
    if not isinstance(mapping, Mapping):
        raise SettingsError(f"{where}: expected an object of settings, got {type(mapping).__name__}")
    flat: dict[str, Any] = {}

    def flatten(m: Mapping, prefix: str) -> None:
        for key, value in m.items():
            if isinstance(value, Mapping):
                flatten(value, f"{prefix}{key}.")
            else:
                flat[f"{prefix}{key}"] = value

    flatten(mapping, "")
    meta = dict(options())
    out = {}
    for key, value in flat.items():
        if key not in meta:
            raise SettingsError(_unknown(key, where))
        try:
            out[key] = _coerce(key, meta[key], value)
        except SettingsError as e:
            raise SettingsError(f"{where}: {e}") from None
    return out


def parse_assignments(pairs: list[str]) -> dict[str, Any]:
    """``["shadow.bits=32", ...]`` from the command line -> validated overrides."""
    out = {}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq:
            raise SettingsError(f"--set {pair!r}: expected key=value")
        out[key.strip()] = value.strip()
    return validate_overrides(out, "--set")


def settings_table() -> str:
    """The README's settings table (Markdown), generated from the metadata."""
    rows = ["| key | values | fast | balanced | reference | what it does |",
            "|---|---|---|---|---|---|"]
    for key, meta in options():
        if key == "preset":
            continue
        p = meta["presets"]
        rows.append(f"| `{key}` | {_describe(meta).replace(' | ', ', ')} | {p['fast']} | {p['balanced']} | "
                    f"{p['reference']} | {meta['doc']} |")
    return "\n".join(rows)


__all__ = ["Settings", "SettingsError", "options", "validate_overrides", "parse_assignments",
           "settings_table", "PRESETS"]
del dataclasses
