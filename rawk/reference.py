"""The exact shading model (docs/scene-format.md) on the CPU: float64 numpy, ray-cast visibility.

This is the answer the GPU's approximations are measured against. It mirrors the GPU's
conventions (camera, pixel centres, near/far clipping, interpolated vertex normals, two-sided
surfaces, the edge cases of ``glsl/include/lighting.glsl``, the display tone maps), and
replaces what the GPU approximates with the exact term: RGB specular, and shadow
visibility by a ray cast from the surface to each shadowed light's centre. The rest:

* Blended parts (``kind == "transparent"``) are composited exactly, per pixel and back to
  front, over the opaque surface (up to ``MAX_LAYERS`` layers a pixel), like the GPU's
  ``transparency=sorted`` would if it sorted per pixel; as on the GPU they receive shadows
  but cast none, and write no depth.
* Skin (``kind == "skin"``) and every other screen-space kind of rawk/materials.py
  (marble): only its diffuse term scatters, convolved with its own profile (skin: d'Eon's
  six Gaussians) over its own pixels, weighted by world distance, out to 3 sigma of
  the widest Gaussian (in a window capped at reference_screen._MAX_SCATTER_PX pixels
  either way); ambient and specular do not scatter. With ``sss.mode=off`` the GPU's
  difference from it is what scattering contributes.
* Textures are sampled bilinearly at full resolution, without mipmaps; the GPU's trilinear
  mipmaps differ where a texture is minified. Model-file materials (metallic-roughness,
  normal, specular, emissive and occlusion maps, uv transforms) are evaluated per hit as
  the geometry pass does (rawk.reference_materials); a cut-out's holes are skipped by
  primary and shadow rays alike.
* Post effects (bloom, anti-aliasing) are not modelled: ``frame.color`` is only exposure,
  tone map and sRGB of ``frame.hdr``.

Ray casts use Embree (through trimesh) when ``embreex`` is importable, to find the triangle
hit; every hit is then recomputed in float64. Without it a small numpy caster does the work.

The parts, none of which needs OpenGL: rawk.reference_rays (ray casting),
rawk.reference_lighting (the scene's triangles and lights, the surface at a hit, the lighting
and shadow model), rawk.reference_screen (skin's screen-space scattering, the display
transform). This module casts the primary rays, composites blended layers and makes the
:class:`~rawk.frame.Frame`.
"""
from __future__ import annotations

import time

import numpy as np

from .errors import ContextError
from .frame import Frame, frame_meta, semantic_from_instance
from .reference_lighting import Surface, Triangles, shade
from .reference_rays import BoxCaster, Caster, CutoutCaster, NoCaster, TrimeshCaster
# DEON_*: re-exported (as numpy arrays, as before; rawk.model holds them).
from .reference_screen import DEON_VARIANCES, DEON_WEIGHTS, display, scatter_kinds, scatter_skin  # noqa: F401
from .scene import Camera, Scene
from .settings import Settings

try:
    from trimesh.ray.ray_pyembree import RayMeshIntersector as _EmbreeIntersector
except ImportError:  # embreex is optional: the numpy caster is exact, only slower
    _EmbreeIntersector = None

__all__ = ["render_reference"]

# Shadow rays start this far (× the scene's bounding-box diagonal) off the surface, along its
# shading normal, so they do not hit the triangle they start on.
SHADOW_OFFSET = 1e-4
_TILE = 32            # lights are culled per tile of _TILE × _TILE pixels
MAX_LAYERS = 16       # blended layers composited per pixel


# Embree's caster when embreex is importable (looked up here, where a test can swap it).
def _caster(v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, scale: float) -> Caster:
    if _EmbreeIntersector is not None:
        return TrimeshCaster(v0, e1, e2, _EmbreeIntersector)
    return BoxCaster(v0, e1, e2, pad=1e-9 * scale)


# --------------------------------------------------------------------------- blended layers


def _composite_blended(scene: Scene, glass: Triangles, shadows: Caster, origins: np.ndarray,
                       dirs: np.ndarray, t_opaque: np.ndarray, near: float, tiles: np.ndarray,
                       hdr: np.ndarray, offset: float) -> None:
    """Peel the blended layers in front of the opaque surface, nearest first, then composite
    them back to front: colour = opacity·lit + (1 − opacity)·behind."""
    gcaster = _caster(glass.v0, glass.e1, glass.e2, glass.scale())
    t_min = np.full(len(dirs), near)
    active = np.arange(len(dirs))
    layers = []
    for _ in range(MAX_LAYERS):
        k, t, u, v = gcaster.first_hit(origins[active], dirs[active],
                                       t_min[active], t_opaque[active])
        found = k >= 0
        if not found.any():
            break
        idx, k, t = active[found], k[found], t[found]
        surface = Surface.at(glass, k, u[found], v[found], origins[idx] + t[:, None] * dirs[idx],
                             origins[idx])
        opacity = np.array([m.opacity for m in glass.materials])[glass.material[k]]
        layers.append((idx, shade(scene, surface, tiles[idx], shadows, offset)[0], opacity))
        t_min[idx] = np.nextafter(t, np.inf) * (1 + 1e-12)     # past this layer
        active = idx
    for idx, lit, opacity in reversed(layers):                  # farthest layer first
        hdr[idx] = opacity[:, None] * lit + (1 - opacity[:, None]) * hdr[idx]


# --------------------------------------------------------------------------- frame


def _primary_rays(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(H·W, 3) world origins and directions of the rays through the pixel centres, each
    direction of unit length along the view axis and each origin on the plane through the
    camera's position across it, so a hit's ray parameter is its linear view depth. The
    origins are the eye (perspective) or spread over that plane (orthographic)."""
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    ndc = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -1.0, 1.0), axis=-1).reshape(-1, 4)
    view = ndc @ np.linalg.inv(camera.projection_matrix(width / height, (width, height))).T
    view = view[:, :3] / view[:, 3:]            # points on the near plane
    to_world = np.linalg.inv(camera.view_matrix())
    if camera.projection == "orthographic":
        origins = view * np.array([1.0, 1.0, 0.0])
        dirs = np.broadcast_to(np.array([0.0, 0.0, -1.0]), view.shape)
    else:
        origins = np.zeros_like(view)
        dirs = view / -view[:, 2:]              # the camera looks down −z
    return origins @ to_world[:3, :3].T + to_world[:3, 3], dirs @ to_world[:3, :3].T


def render_reference(scene: Scene, width: int, height: int, camera: Camera | None = None,
                     settings: Settings | None = None) -> Frame:
    """Render ``scene`` with the exact shading model on the CPU (float64).

    The camera defaults to ``scene.camera`` or ``scene.frame_camera()``; ``settings``
    (default ``Settings()``, with the scene's settings layered under its explicit keys)
    supply ``exposure`` and ``tonemap`` for ``frame.color`` and ``sss.width`` for skin; none
    of the GPU's approximations they choose (shadow maps, light-buffer formats, ``sss.mode``,
    post effects) applies here. Blended parts are composited per pixel; skin scatters with
    d'Eon's profile (see the module docstring). ``frame.hdr`` is the radiance, ``frame.depth`` the linear view depth
    (inf where no surface lies within [near, far]); ``normal``, ``albedo``, ``instance`` and
    ``semantic`` are those of the nearest opaque or skin surface, as on the GPU, and ``meta``
    the frame's camera and tables.
    """
    start = time.perf_counter()
    for name, value in (("width", width), ("height", height)):   # as Renderer checks them
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ContextError(f"{name}: expected a positive integer, got {value!r}")
    camera = camera or scene.camera or scene.frame_camera()
    settings = (settings or Settings()).layered(scene.settings or {})
    origins, dirs = _primary_rays(camera, width, height)
    hdr = np.tile(np.asarray(scene.background, np.float64), (width * height, 1))
    depth = np.full(width * height, np.inf)
    normal, albedo = np.zeros((width * height, 3)), np.zeros((width * height, 3))
    instance = np.full(width * height, -1, np.int32)

    tris, glass = Triangles.of(scene), Triangles.of(scene, blended=True)
    caster = None
    row, col = np.divmod(np.arange(width * height), width)
    tiles = row // _TILE * (width // _TILE + 1) + col // _TILE
    scale = max(t.scale() for t in (tris, glass) if t is not None) if (tris or glass) else 1.0
    if tris is not None:
        caster = _caster(tris.v0, tris.e1, tris.e2, scale)
        if tris.cut_out:   # holes let primary and shadow rays through
            caster = CutoutCaster(caster, tris.holes)
        k, t, u, v = caster.first_hit(origins, dirs, camera.near, camera.far)
        hit = np.flatnonzero(k >= 0)
        surface = Surface.at(tris, k[hit], u[hit], v[hit], origins[hit] + t[hit, None] * dirs[hit],
                             origins[hit])
        hdr[hit], diffuse = shade(scene, surface, tiles[hit], caster, SHADOW_OFFSET * scale)
        depth[hit] = t[hit]
        normal[hit], albedo[hit], instance[hit] = surface.normals, surface.albedo, tris.instance[k[hit]]
        kinds = np.array([m.kind for m in tris.materials])[tris.material[k[hit]]]
        scatter_kinds(hdr, diffuse, surface.points, hit, kinds, depth, camera, width, height,
                      settings.sss.width)
    if glass is not None:
        _composite_blended(scene, glass, caster or NoCaster(), origins, dirs, np.minimum(depth, camera.far),
                           camera.near, tiles, hdr, SHADOW_OFFSET * scale)

    assert np.isfinite(hdr).all(), "rawk.reference produced a non-finite radiance (a bug)"
    hdr = hdr.reshape(height, width, 3)
    stats = {"stages": ["reference"], "cpu_ms": (time.perf_counter() - start) * 1e3,
             "renderer": "rawk.reference (numpy float64)",
             "ray_caster": "embree" if isinstance(caster, TrimeshCaster) else "numpy"}
    meta = frame_meta(scene, camera, width, height)
    instance = instance.reshape(height, width)
    return Frame(display(hdr, settings), hdr.astype(np.float32),
                 depth.reshape(height, width).astype(np.float32), stats,
                 normal.reshape(height, width, 3).astype(np.float32),
                 albedo.reshape(height, width, 3).astype(np.float32), instance,
                 semantic_from_instance(instance, meta), meta)
