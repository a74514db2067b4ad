"""``rawk bench``: GPU time per stage and error against the exact reference, per setting.

For the three presets and for one-knob sweeps around ``balanced``, the same scene and camera
are rendered on the GPU (median stage times over a few frames) and compared with
``rawk.reference`` (float64, ray-cast visibility): RMSE, max error and PSNR of the linear
radiance (``frame.hdr``), and ``shadow_mismatch``, the fraction of pixels whose shadowing
(radiance lowered by shadows) differs from the exact visibility's.
"""
from __future__ import annotations

import math
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any, Iterable, Iterator

import numpy as np

from .renderer import Renderer
from .scene import Scene
from .settings import Settings, options

SWEEPS: dict[str, list[Any]] = {
    "shadow.resolution": [64, 128, 256, 512, 1024, 2048],
    "shadow.bits": [16, 32],
    "shadow.esm_k": [10.0, 40.0, 80.0, 160.0, 500.0],
    "shadow.path": ["gs", "vs", "sixpass"],
    "specular": ["luminance", "rgb"],
    "light_buffer": ["rgba8", "rgba16f", "rgba32f"],
    "light_bounds": ["gs", "fullscreen", "tiled"],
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
    lum = lambda c: c @ np.array([0.2126, 0.7152, 0.0722])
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


def measure(scene: Scene, config: dict[str, Any], width: int, height: int, frames: int,
            truth: Truth | None, gpu: int | None = None) -> dict[str, Any]:
    settings = Settings.from_dict(config)
    with Renderer(width, height, settings=settings, gpu=gpu) as r:
        frame = r.render(scene)                       # warm-up: programs, maps, calibration
        stage_times: dict[str, list[float]] = {}
        for _ in range(frames):
            # The shadow cache would make later frames free: time the work of a first frame.
            for l in scene.lights:
                if l.shadows:
                    l.intensity = l.intensity
            stats = r.render(scene).stats
            for k, v in stats["gpu_ms"].items():
                stage_times.setdefault(k, []).append(v)
        stage_ms = {k: round(statistics.median(v), 4) for k, v in stage_times.items()}
        row = {"settings": settings.as_dict(), "gpu_ms": round(sum(stage_ms.values()), 4),
               "stage_ms": stage_ms, "renderer": stats["renderer"]}
        if truth is not None:
            row.update(errors(frame.hdr.astype(np.float64), truth.hdr))
            row["shadow_mismatch"] = 0.0
            if truth.shadowed is not None:
                with _without_shadows(scene):
                    plain = r.render(scene).hdr
                row["shadow_mismatch"] = float((shadow_mask(frame.hdr, plain) != truth.shadowed).mean())
    return row


def run(scene: Scene, width: int = 320, height: int = 180, frames: int = 5,
        configs: Iterable[dict[str, Any]] | None = None, reference: bool = True,
        gpu: int | None = None, progress=sys.stderr) -> Iterator[dict[str, Any]]:
    configs = list(configs or configurations())
    truth = reference_truth(scene, width, height) if reference else None
    t0 = time.perf_counter()
    for i, config in enumerate(configs):
        row = measure(scene, config, width, height, frames, truth, gpu)
        row["config"] = config
        if progress is not None:
            done = (i + 1) / len(configs)
            eta = (time.perf_counter() - t0) / (i + 1) * (len(configs) - i - 1)
            bar = "#" * int(30 * done)
            progress.write(f"\rbench [{bar:<30}] {i + 1}/{len(configs)}  eta {eta:5.0f} s")
            progress.flush()
        yield row
    if progress is not None:
        progress.write("\n")


def pareto(rows: list[dict[str, Any]], error: str = "rmse") -> list[bool]:
    """Rows no other row beats in both GPU time and error."""
    out = []
    for r in rows:
        out.append(not any(o is not r and o["gpu_ms"] <= r["gpu_ms"] and o[error] <= r[error]
                           and (o["gpu_ms"] < r["gpu_ms"] or o[error] < r[error]) for o in rows))
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table: configuration, total and per-stage GPU ms, errors; Pareto marked."""
    stages = sorted({k for r in rows for k in r["stage_ms"]}, key=lambda k: -max(r["stage_ms"].get(k, 0) for r in rows))
    front = pareto(rows) if rows and "rmse" in rows[0] else [False] * len(rows)
    head = ["configuration", "GPU ms"] + [f"{s} ms" for s in stages] + ["RMSE", "max err", "PSNR dB", "shadow mismatch", "Pareto"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, best in zip(rows, front):
        name = ", ".join(f"{k}={v}" for k, v in r["config"].items() if k != "preset" or len(r["config"]) == 1)
        cells = [name, f"{r['gpu_ms']:.2f}"] + [f"{r['stage_ms'].get(s, 0):.2f}" for s in stages]
        if "rmse" in r:
            cells += [f"{r['rmse']:.2e}", f"{r['max_err']:.3f}", f"{r['psnr']:.1f}", f"{r['shadow_mismatch']:.2%}"]
        else:
            cells += ["", "", "", ""]
        cells.append("*" if best else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: str) -> None:
    """Error against GPU time, the Pareto front joined (needs matplotlib)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        from .errors import RawkError, install_hint
        raise RawkError(f"--plot needs matplotlib: {install_hint('plot')}") from None
    front = pareto(rows)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    xs, ys = [r["gpu_ms"] for r in rows], [max(r["rmse"], 1e-9) for r in rows]
    ax.scatter(xs, ys, c=["C3" if f else "C0" for f in front], s=18, zorder=3)
    for r, x, y in zip(rows, xs, ys):
        label = ", ".join(f"{k}={v}" for k, v in r["config"].items() if k != "preset" or len(r["config"]) == 1)
        ax.annotate(label, (x, y), fontsize=6, xytext=(3, 2), textcoords="offset points")
    pts = sorted((x, y) for x, y, f in zip(xs, ys, front) if f)
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "C3-", lw=1, label="Pareto front")
    ax.set_xlabel("GPU ms per frame (sum of stages)")
    ax.set_ylabel("RMSE of linear radiance against the exact reference")
    ax.set_yscale("log")
    ax.set_title(f"rawk speed/accuracy trade ({rows[0]['renderer']})", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    from io import BytesIO
    from pathlib import Path

    from .outputs import write_bytes
    buf = BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    write_bytes(Path(path), buf.getvalue())
