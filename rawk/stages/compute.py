"""Compute light pass (``light_bounds=compute``, GL 4.3): tiled deferred lighting with the
tile lists built on the GPU.

Every light of the frame, unshadowed and shadowed, is first turned into a view-space record
(``glsl/lighting/light_list.vert``, captured by transform feedback into one storage buffer:
the same per-light values the box path's vertex shader computes). Then one compute dispatch
(``glsl/lighting/light.comp``) writes the light buffer: each 16x16 work group reduces its
tile's depth range, tests chunks of lights' ellipsoids against the tile's frustum (a shared
bit mask, compacted into a shared list of the lights' data) and shades each pixel once,
summing its lights in fp32 registers in light order. Shadow batches after the first (more visible shadowed lights than the cube-map pool
holds) each render their maps and add one more dispatch onto the buffer.

Where the context offers no GL 4.3 the lighting stage runs ``gs`` instead (``light_path``).
"""
from __future__ import annotations

import moderngl

from .. import cache
from ..context import compute_available
from ..errors import ContextError
from ..timers import AUTO_MIN_PIXELS, best_wall_s
from .slots import gbuffer_defines, normal_samplers

# Per light, seven vec4 of the storage buffer (light_list.vert).
LIGHT_VEC4S = 7
RECORD_BYTES = 16 * LIGHT_VEC4S
LIGHT_VARYINGS = tuple(f"t_light{i}" for i in range(LIGHT_VEC4S))
# Work-group side in pixels: 256 invocations, within GL 4.3's guaranteed 1,024 and a
# common choice of tiled shading (Andersson 2011); a tile's depth range stays tight.
TILE = 16
# Lights tested per round of a work group: one per invocation of a 16x16 tile; the round's
# list of the lights that reach the tile is 16 KiB of shared memory (64 bytes a light, half
# of GL 4.3's guaranteed 32 KiB). Any number of lights is a sequence of rounds, so the list
# never overflows.
CHUNK = 256
# Storage-buffer ranges start at multiples of 16 records (1,792 bytes = 7 x 256), which
# meets any GL_SHADER_STORAGE_BUFFER_OFFSET_ALIGNMENT (at most 256 by the spec).
ALIGN_LIGHTS = 16


def bind_lights(ctx: moderngl.Context) -> int:
    """Lights one storage-buffer binding holds (GL 4.3 guarantees 16 MiB: 149,792); a frame
    with more dispatches in parts that add up."""
    return ctx.info["GL_MAX_SHADER_STORAGE_BLOCK_SIZE"] // RECORD_BYTES // ALIGN_LIGHTS * ALIGN_LIGHTS


def light_path(ctx: moderngl.Context, settings) -> str:
    """The light pass that runs for ``settings`` on ``ctx``: ``compute`` falls back to ``gs``
    where the context has no GL 4.3; ``auto`` is the remembered measurement where there is
    one (else "auto": the lighting stage measures)."""
    bounds = settings.light_bounds
    if bounds == "compute" and not compute_available(ctx):
        return "gs"
    if bounds == "auto":
        return _known(ctx).get(cache.gpu_key(ctx)) or "auto"
    return bounds


# -- light_bounds = auto ------------------------------------------------------------------
# The paths auto chooses from (fullscreen is only the unbounded comparison).
AUTO_PATHS = ("gs", "tiled", "compute")
# A frame with fewer unshadowed lights (or smaller than AUTO_MIN_PIXELS) says little about
# the paths: it is lit by gs and the measurement waits for another.
AUTO_MIN_LIGHTS = 4


# The measured choice of auto, per GPU, beside shadow.path's in rawk's cache folder.
CACHE_FILE = "light_path.json"


def _known(ctx: moderngl.Context) -> dict:
    known = cache.read(CACHE_FILE)
    paths = [p for p in AUTO_PATHS if p != "compute" or compute_available(ctx)]
    return {k: v for k, v in known.items() if v in paths}


def calibrated_light_path(io, stage) -> str | None:
    """The fastest light path on this GPU, measured once on the first frame of at least
    AUTO_MIN_PIXELS pixels with AUTO_MIN_LIGHTS unshadowed lights (each path lights that
    frame's unshadowed lights AUTO_RUNS times; wall time with the GPU drained before and
    after, which counts the CPU work of tiled's binning and the compute pass's driver time
    too, and which llvmpipe's time queries would not), remembered per GL_RENDERER and
    driver version in the user's cache. None while no frame has been measured."""
    ctx, key = io.ctx, cache.gpu_key(io.ctx)
    known = _known(ctx)
    if key in known:
        return known[key]
    if io.view.width * io.view.height < AUTO_MIN_PIXELS or io.gpu.light_count < AUTO_MIN_LIGHTS:
        return None
    candidates = [p for p in AUTO_PATHS if p != "compute" or compute_available(ctx)]
    timings = {}
    for path in candidates:
        try:   # unshadowed lights only: batches would render maps each run
            timings[path] = best_wall_s(ctx, lambda: stage.run_path(io, path, None))
        except ContextError:     # tiled's mask texture past the GPU's limit: not a candidate
            continue
    best = min(timings, key=timings.get)
    stored = cache.read(CACHE_FILE)
    stored[key] = best
    cache.write(CACHE_FILE, stored)
    io.stats["light_path_ms"] = {p: round(t * 1e3, 3) for p, t in timings.items()}
    return best


class ComputeLights:
    """The per-frame light records of the compute pass and their dispatches."""

    def __init__(self) -> None:
        self.buffer: moderngl.Buffer | None = None   # RECORD_BYTES a light

    @property
    def nbytes(self) -> int:
        return self.buffer.size if self.buffer is not None else 0

    def release(self) -> None:
        if self.buffer is not None:
            self.buffer.release()
            self.buffer = None

    def _reserve(self, ctx: moderngl.Context, lights: int) -> None:
        size = max(RECORD_BYTES, lights * RECORD_BYTES)
        if self.buffer is not None and self.buffer.size >= size:
            return
        old = self.buffer.size if self.buffer is not None else 0
        self.release()
        # Geometric growth: a scene that keeps adding lights reallocates rarely.
        self.buffer = ctx.buffer(reserve=max(size, 2 * old))

    def run(self, io, shadows) -> None:
        """Light every light into ``light`` (and ``light.specular``); ``shadows``: the
        ShadowMaps of the shadowed lights, or None."""
        view, ctx, gpu = io.view, io.ctx, io.gpu
        batches = shadows.batches if shadows is not None else []
        self._reserve(ctx, gpu.light_count + sum(b.count for b in batches))
        # The records: unshadowed lights first, then each shadow batch, as gs draws them.
        ranges = []                                  # (first record, count, batch or None)
        first = 0
        if gpu.light_count:
            prog = self._list_program(io, shadows=False)
            io.uniforms(prog, u_view=view.view)
            gpu.light_vao(prog).transform(self.buffer, moderngl.POINTS, vertices=gpu.light_count)
            ranges.append((0, gpu.light_count, None))
            first = gpu.light_count
        if batches:
            prog = self._list_program(io, shadows=True)
            io.uniforms(prog, u_view=view.view)
            for batch in batches:
                batch.vao(prog).transform(self.buffer, moderngl.POINTS, vertices=batch.count,
                                          buffer_offset=first * RECORD_BYTES)
                ranges.append((first, batch.count, batch))
                first += batch.count
        ctx.memory_barrier()
        # The unshadowed lights and the first batch (its maps are rendered) in one dispatch;
        # each later batch renders its maps into the pool, then adds its own.
        dispatches = []                              # (first, count, prepare)
        for start, count, batch in ranges:
            if dispatches and (batch is None or batch.prepare is None):
                f, c, p = dispatches[-1]
                dispatches[-1] = (f, c + count, p)
            else:
                dispatches.append((start, count, batch.prepare if batch is not None else None))
        if not dispatches:
            dispatches.append((0, 0, None))          # no light on screen: write zeros
        accumulate = False
        per_bind = bind_lights(ctx)
        for start, count, prepare in dispatches:
            if prepare is not None:                  # renders this batch's maps: state is theirs
                prepare()
            end = start + count
            while True:                              # more lights than one binding holds: in parts
                base = start - start % ALIGN_LIGHTS
                n = min(end - start, per_bind - (start - base))
                self._dispatch(io, base, start - base, n, accumulate, shadows if batches else None)
                accumulate = True
                start += n
                if start >= end:
                    break

    def _list_program(self, io, shadows: bool) -> moderngl.Program:
        return io.programs.get("lighting/light_list.vert", defines={"SHADOWS": shadows},
                               varyings=LIGHT_VARYINGS)

    def _dispatch(self, io, base: int, first: int, count: int, accumulate: bool, shadows) -> None:
        s, view, ctx = io.settings, io.view, io.ctx
        rgb = s.specular == "rgb"
        # The shader clears a chunk's mask with one word an invocation.
        assert CHUNK % 32 == 0 and CHUNK // 32 <= TILE * TILE <= 1024, (TILE, CHUNK)
        cs = io.programs.compute("lighting/light.comp", defines={
            "TILE": TILE, "CHUNK": CHUNK, "SPECULAR_RGB": rgb, "SHADOWS": shadows is not None,
            "ACCUMULATE": accumulate, "IMAGE_FORMAT": s.light_buffer, **gbuffer_defines(s)})
        io.bind(cs, s_depth="depth", **normal_samplers(s))
        if shadows is not None:
            shadows.uniforms(io, cs, s)
        io.uniforms(cs, u_first=first, u_count=count, u_size=(view.width, view.height),
                    u_viewport=(float(view.width), float(view.height)), **view.view_uniforms())
        self.buffer.bind_to_storage_buffer(0, offset=base * RECORD_BYTES,
                                           size=(first + count) * RECORD_BYTES or RECORD_BYTES)
        io.texture("light").bind_to_image(0, read=accumulate, write=True)
        if rgb:
            io.texture("light.specular").bind_to_image(1, read=accumulate, write=True)
        cs.run(-(-view.width // TILE), -(-view.height // TILE))
        # Image stores reach later texture fetches (and the next dispatch) only past a barrier.
        ctx.memory_barrier()
