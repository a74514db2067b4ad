"""``rawk bench``: GPU time per stage and error against the exact reference, per setting.

For the three presets and for one-knob sweeps around ``balanced``, the same scene and camera
are rendered on the GPU and compared with ``rawk.reference`` (float64, ray-cast visibility):
RMSE, max error and PSNR of the linear radiance (``frame.hdr``), and ``shadow_mismatch``, the
fraction of pixels whose shadowing (radiance lowered by shadows) differs from the exact
visibility's.

Times are medians over ``frames`` timed frames per configuration, after ``warmup`` untimed
ones. Every configuration keeps its own renderer (on one shared context) and the timed
frames go round the configurations one frame at a time, so a burst of load from elsewhere
(on llvmpipe the GPU is the CPU) slows all configurations alike instead of one.

A configuration that renders exactly what ``balanced`` renders on this scene is marked
``no_effect`` and left out of the Pareto front: it runs the same stages, and what it changes
is only settings those stages never read (traced over a frame of ``balanced``).
"""
from __future__ import annotations

import dataclasses
import math
import statistics
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

import numpy as np
from tqdm import tqdm

from .context import create_headless
from .errors import RawkError, install_hint
from .model import LUMINANCE
from .renderer import Renderer
from .scene import Scene
from .settings import Settings, options

WARMUP = 2      # untimed frames per configuration after its first (programs, maps, caches)
FRAMES = 25     # timed frames per configuration: on a shared 2-core llvmpipe machine single
                # frames scatter by ~40 %, their medians over 25 interleaved frames by a few %
BASE = {"preset": "balanced"}   # what the sweeps vary and what "no effect" compares with

SWEEPS: dict[str, list[Any]] = {
    "shadow.resolution": [64, 128, 256, 512, 1024, 2048],
    "shadow.bits": [16, 32],
    "shadow.esm_k": [10.0, 40.0, 80.0, 160.0, 500.0],
    "shadow.path": ["gs", "vs", "sixpass"],
    "sun.cascades": [1, 2, 3, 4],
    "sun.split": [0.0, 0.5, 0.75, 1.0],
    "sun.resolution": [512, 1024, 2048],
    "sun.bias": [0.5, 1.5, 4.0],
    "specular": ["luminance", "rgb"],
    "light_buffer": ["rgba8", "rgba16f", "rgba32f"],
    "light_bounds": ["gs", "fullscreen", "tiled", "compute"],
    "gbuffer": ["full", "compact"],
    "pipeline": ["prepass", "forward"],
    "sss.mode": ["jittered", "separable", "off"],
    "sss.samples": [7, 13, 25],
    "transparency": ["sorted", "wboit"],
}
SHADOW_EPS = 1e-3     # relative drop of radiance that counts as "in shadow"


def configurations(sweeps: dict[str, list[Any]] = SWEEPS) -> list[dict[str, Any]]:
    """The presets, then each knob's values over ``balanced`` (its default value skipped,
    since it is the balanced preset itself)."""
    known = dict(options())
    configs = [{"preset": p} for p in ("fast", "balanced", "reference")]
    base = Settings(preset="balanced")
    for key, values in sweeps.items():
        if key not in known:
            continue
        for v in values:
            if base.get(key) != v:
                configs.append({"preset": "balanced", key: v})
    return configs


@dataclass
class Truth:
    """The reference frame and its shadowing mask, computed once per bench."""
    hdr: np.ndarray
    shadowed: np.ndarray | None
    cpu_ms: float


def _without_shadows(scene: Scene):
    """Context: the scene's shadowed lights temporarily unshadowed (to find shadowed pixels)."""
    class _Ctx:
        def __enter__(self):
            self.lights = [l for l in scene.lights if l.shadows]
            for l in self.lights:
                l.shadows = False

        def __exit__(self, *exc):
            for l in self.lights:
                l.shadows = True
    return _Ctx()


def shadow_mask(shadowed: np.ndarray, unshadowed: np.ndarray) -> np.ndarray:
    lum = lambda c: c @ np.array(LUMINANCE)
    return lum(shadowed) < (1 - SHADOW_EPS) * lum(unshadowed)


def reference_truth(scene: Scene, width: int, height: int) -> Truth:
    from .reference import render_reference
    t0 = time.perf_counter()
    exact = render_reference(scene, width, height).hdr.astype(np.float64)
    mask = None
    if any(l.shadows for l in scene.lights):
        with _without_shadows(scene):
            unshadowed = render_reference(scene, width, height).hdr
        mask = shadow_mask(exact, unshadowed)
    return Truth(exact, mask, (time.perf_counter() - t0) * 1e3)


def errors(hdr: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """RMSE, max |error| and PSNR of linear radiance (peak = the reference's maximum)."""
    finite = np.isfinite(truth).all(axis=-1)
    d = np.where(finite[..., None], hdr - np.where(finite[..., None], truth, 0.0), 0.0)
    rmse = float(np.sqrt(np.mean(d[finite] ** 2))) if finite.any() else 0.0
    peak = float(truth[finite].max()) if finite.any() else 1.0
    psnr = math.inf if rmse == 0 else 20 * math.log10(max(peak, 1e-12) / rmse)
    return {"rmse": rmse, "max_err": float(np.abs(d).max()), "psnr": psnr}


# -- what a frame depends on ------------------------------------------------------------
_KEYS = frozenset(key for key, _ in options())   # every dotted key, and "preset"
# group attribute -> {field: dotted key}: how a stage's ``settings.shadow.bits`` is named (the
# key under the group's name, or the field's own name for lighting's and display's knobs).
_GROUPS = {g.name: getattr(Settings(), g.name) for g in dataclasses.fields(Settings)}
_FIELDS = {name: {f.name: f"{name}.{f.name}" if f"{name}.{f.name}" in _KEYS else f.name
                  for f in dataclasses.fields(group)}
           for name, group in _GROUPS.items() if dataclasses.is_dataclass(group)}


class _Group:
    """One settings group as a stage sees it, recording the fields read."""
    __slots__ = ("_group", "_keys", "_seen")

    def __init__(self, group: Any, keys: dict[str, str], seen: set[str]) -> None:
        self._group, self._keys, self._seen = group, keys, seen

    def __getattr__(self, name: str) -> Any:
        if name in self._keys:
            self._seen.add(self._keys[name])
        return getattr(self._group, name)


class _Recording:
    """Settings that record every key read; anything but a plain read (``as_dict``, a
    whole group handed on) counts as reading every key."""
    __slots__ = ("_settings", "_seen")

    def __init__(self, settings: Settings, seen: set[str]) -> None:
        self._settings, self._seen = settings, seen

    def get(self, key: str) -> Any:
        self._seen.add(key)
        return self._settings.get(key)

    def __getattr__(self, name: str) -> Any:
        if name in _FIELDS:
            return _Group(getattr(self._settings, name), _FIELDS[name], self._seen)
        if name in _KEYS:
            self._seen.add(name)
            return self._settings.get(name)
        self._seen.update(k for k, _ in options())
        return getattr(self._settings, name)


def _invalidate_shadows(scene: Scene) -> None:
    # The shadow cache would make later frames free: every frame does a first frame's work.
    for l in scene.lights:
        if l.shadows:
            l.intensity = l.intensity


def _needed(renderer: Renderer, scene: Scene, settings: Settings) -> tuple[str, ...]:
    return tuple(st.name for st in renderer.stages if st.needed(scene, settings))


@dataclass(frozen=True)
class Dependence:
    """What a frame of one scene under one set of settings depends on."""
    stages: tuple[str, ...]     # the stages the scene needs
    reads: frozenset[str]       # the settings those stages read while rendering it
    as_run: dict[str, Any]      # the same, ``auto`` choices as the frame resolved them

    def resolve(self, values: dict[str, Any]) -> dict[str, Any]:
        """``values`` with ``shadow.path=auto`` as this GPU runs it (calibrated once per GPU)."""
        if values.get("shadow.path") == "auto":
            values = {**values, "shadow.path": self.as_run["shadow.path"]}
        return values


def dependence(renderer: Renderer, scene: Scene) -> Dependence:
    """Trace two frames of ``scene`` (the first allocates and calibrates, the second
    reuses), drawn with ``Renderer.draw_with`` under settings that record what the stages
    read: which stages run and which settings they read. ``needed`` is asked with the
    plain settings (each stage's, for the two frames): which stages run is compared as a
    whole, so what it reads is not a read."""
    settings = renderer.effective_settings(scene)
    stages = _needed(renderer, scene, settings)
    seen: set[str] = set()
    recording = _Recording(settings, seen)
    try:
        for st in renderer.stages:
            st.needed = (lambda st: lambda scene, _settings: type(st).needed(st, scene, settings))(st)
        for _ in range(2):
            _invalidate_shadows(scene)
            stats = renderer.draw_with(scene, recording)
    finally:
        for st in renderer.stages:
            vars(st).pop("needed", None)     # the class's method again
    as_run = settings.as_dict()
    as_run["shadow.path"] = stats.get("shadow_path", as_run["shadow.path"])
    return Dependence(stages, frozenset(seen), as_run)


def no_effect(renderer: Renderer, scene: Scene, base: Dependence, config: dict[str, Any]) -> bool:
    """Whether ``config`` renders what ``base``'s settings render: the same stages, and
    changes only to settings they never read."""
    settings = Settings.from_dict(config).layered(scene.settings or {})
    if _needed(renderer, scene, settings) != base.stages:
        return False
    values = base.resolve(settings.as_dict())
    changed = {k for k, v in values.items() if v != base.as_run[k]}
    return not changed & base.reads


# -- timing ------------------------------------------------------------------------------
Timer = Callable[[Renderer, Scene], dict[str, float]]


def gpu_stage_ms(renderer: Renderer, scene: Scene) -> dict[str, float]:
    """One frame's GPU milliseconds per stage (read back, so they are this frame's)."""
    _invalidate_shadows(scene)
    return renderer.render(scene, outputs=("color",)).stats["gpu_ms"]


def _accuracy(renderer: Renderer, scene: Scene, truth: Truth | None) -> dict[str, Any]:
    """The first frame: its stats, and its errors against ``truth``."""
    frame = renderer.render(scene)
    row: dict[str, Any] = {"renderer": frame.stats["renderer"]}
    if truth is not None:
        row.update(errors(frame.hdr.astype(np.float64), truth.hdr))
        row["shadow_mismatch"] = 0.0
        if truth.shadowed is not None:
            with _without_shadows(scene):
                plain = renderer.render(scene).hdr
            row["shadow_mismatch"] = float((shadow_mask(frame.hdr, plain) != truth.shadowed).mean())
    return row


def run(scene: Scene, width: int = 320, height: int = 180, frames: int = FRAMES,
        configs: Iterable[dict[str, Any]] | None = None, reference: bool = True,
        gpu: int | None = None, progress: bool = True, warmup: int = WARMUP,
        timer: Timer = gpu_stage_ms) -> Iterator[dict[str, Any]]:
    """One row per configuration, once all are measured. ``progress``: a tqdm bar on
    stderr when it is a terminal. ``timer(renderer, scene)`` renders one frame and returns
    its ``{stage: ms}``."""
    if frames < 1 or warmup < 0:
        raise RawkError(f"bench: expected frames >= 1 and warmup >= 0, got {frames} and {warmup}")
    configs = list(configs or configurations())
    truth = reference_truth(scene, width, height) if reference else None
    ctx = create_headless(gpu)
    renderers: list[Renderer] = []
    bar = tqdm(total=len(configs) * (warmup + frames), desc="rawk bench", unit="frame",
               disable=None if progress else True, leave=False)
    try:
        with Renderer(width, height, settings=Settings.from_dict(BASE), ctx=ctx) as probe:
            base = dependence(probe, scene)
            # balanced itself is the comparison, never "no effect"
            idle = [c != BASE and no_effect(probe, scene, base, c) for c in configs]
        rows = []
        for config in configs:
            r = Renderer(width, height, settings=Settings.from_dict(config), ctx=ctx)
            renderers.append(r)
            rows.append(_accuracy(r, scene, truth))
            for _ in range(warmup):
                timer(r, scene)
                bar.update()
        times: list[list[dict[str, float]]] = [[] for _ in configs]
        for _ in range(frames):      # round the configurations, a frame each
            for r, t in zip(renderers, times):
                t.append(timer(r, scene))
                bar.update()
    finally:
        bar.close()
        for r in renderers:
            r.close()
        ctx.release()
    for config, row, t, r, idle_here in zip(configs, rows, times, renderers, idle):
        stages = sorted({k for frame in t for k in frame})
        stage_ms = {k: round(statistics.median(f.get(k, 0.0) for f in t), 4) for k in stages}
        totals = [sum(f.values()) for f in t]
        row.update(config=config, settings=r.settings.as_dict(), frames=len(t),
                   gpu_ms=round(statistics.median(totals), 4),
                   # how much the frames scattered: the quartiles of their totals
                   gpu_ms_quartiles=[round(float(q), 4) for q in np.percentile(totals, [25, 75])],
                   stage_ms=stage_ms, no_effect=idle_here)
        yield row


def label(config: dict[str, Any]) -> str:
    """``shadow.bits=32`` for a sweep, ``preset=fast`` for a preset."""
    return ", ".join(f"{k}={v}" for k, v in config.items() if k != "preset" or len(config) == 1)


def pareto(rows: list[dict[str, Any]], error: str = "rmse") -> list[bool]:
    """Rows no other row beats in both GPU time and error (rows of no effect take no part)."""
    ranked = [r for r in rows if not r.get("no_effect")]
    out = []
    for r in rows:
        out.append(not r.get("no_effect") and not any(
            o is not r and o["gpu_ms"] <= r["gpu_ms"] and o[error] <= r[error]
            and (o["gpu_ms"] < r["gpu_ms"] or o[error] < r[error]) for o in ranked))
    return out


NO_EFFECT = "no effect here"


def table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table: configuration, total and per-stage GPU ms (medians), errors when
    measured; the Pareto front marked, configurations that change nothing here said so."""
    stages = sorted({k for r in rows for k in r["stage_ms"]}, key=lambda k: -max(r["stage_ms"].get(k, 0) for r in rows))
    measured = bool(rows) and all("rmse" in r for r in rows)
    front = pareto(rows) if measured else [False] * len(rows)
    head = ["configuration", "GPU ms"] + [f"{s} ms" for s in stages]
    head += ["RMSE", "max err", "PSNR dB", "shadow mismatch", "Pareto"] if measured else ["note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, best in zip(rows, front):
        cells = [label(r["config"]), f"{r['gpu_ms']:.2f}"] + [f"{r['stage_ms'].get(s, 0):.2f}" for s in stages]
        if measured:
            cells += [f"{r['rmse']:.2e}", f"{r['max_err']:.3f}", f"{r['psnr']:.1f}", f"{r['shadow_mismatch']:.2%}"]
        cells.append(NO_EFFECT if r.get("no_effect") else "*" if best else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def require_plot(path: str) -> None:
    """Fail before any rendering if ``path`` cannot be written as a plot."""
    from pathlib import Path
    if Path(path).suffix.lower() != ".png":
        raise RawkError(f"--plot {path}: expected a .png file")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise RawkError(f"--plot needs matplotlib: {install_hint('plot')}") from None


def plot(rows: list[dict[str, Any]], path: str) -> None:
    """Error against GPU time with the Pareto front joined; without errors (no reference),
    GPU time per configuration. Configurations of no effect are grey (needs matplotlib)."""
    require_plot(path)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colour = lambda r, best=False: "0.6" if r.get("no_effect") else "C3" if best else "C0"
    if all("rmse" in r for r in rows):
        front = pareto(rows)
        fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
        xs, ys = [r["gpu_ms"] for r in rows], [max(r["rmse"], 1e-9) for r in rows]
        ax.scatter(xs, ys, c=[colour(r, f) for r, f in zip(rows, front)], s=18, zorder=3)
        for r, x, y in zip(rows, xs, ys):
            name = label(r["config"]) + (f" ({NO_EFFECT})" if r.get("no_effect") else "")
            ax.annotate(name, (x, y), fontsize=6, xytext=(3, 2), textcoords="offset points")
        pts = sorted((x, y) for x, y, f in zip(xs, ys, front) if f)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "C3-", lw=1, label="Pareto front")
        ax.set_xlabel("GPU ms per frame (median)")
        ax.set_ylabel("RMSE of linear radiance against the exact reference")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    else:
        fig, ax = plt.subplots(figsize=(7, 1.2 + 0.22 * len(rows)), dpi=110)
        names = [label(r["config"]) + (f" ({NO_EFFECT})" if r.get("no_effect") else "") for r in rows]
        ax.barh(range(len(rows)), [r["gpu_ms"] for r in rows], color=[colour(r) for r in rows])
        ax.set_yticks(range(len(rows)), names, fontsize=6)
        ax.invert_yaxis()
        ax.set_xlabel("GPU ms per frame (median)")
    what = "speed/accuracy trade" if all("rmse" in r for r in rows) else "GPU time per configuration"
    ax.set_title(f"rawk {what} ({rows[0]['renderer']})", fontsize=8)
    fig.tight_layout()
    from io import BytesIO
    from pathlib import Path

    from .outputs import write_bytes
    buf = BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    write_bytes(Path(path), buf.getvalue())
