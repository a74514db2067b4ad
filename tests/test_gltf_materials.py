"""glTF 2.0 (and OBJ/MTL) materials on rawk's shading model (docs/scene-format.md,
"Model-file materials"): the metallic-roughness mapping, normal maps, emission, ambient
occlusion, cut-outs in the picture and in shadows, texture transforms, the MTL keys; each
against a closed form or the exact CPU reference.

glTF files are written here as GLB from numpy (JSON + one binary buffer, PNG images in it).
Textures are magnified wherever the GPU is compared with the reference, whose bilinear
full-resolution sampling matches the GPU's trilinear mipmaps only there.
"""
from __future__ import annotations

import importlib.util
import io
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import light_sums, pixel_rays, plane_hits
from PIL import Image

import rawk
from rawk.errors import RawkWarning
from rawk.geometry import uv_tangents
from rawk.gpu_surface import describe
from rawk.meshes import Geometry, Part, load_mesh_file, primitive
from rawk.reference import render_reference
from rawk.scene import transform_matrix
from rawk.scene.material import MAPS, metal_rough, roughness_power

ROOT = Path(__file__).resolve().parent.parent
MODELS = Path("/usr/share/assimp/models")
TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=30.0)
# Exact comparisons with the reference: RGB specular, nothing after the radiance.
EXACT = dict(specular="rgb", aa="none", bloom__strength=0.0)


# --------------------------------------------------------------------------- GLB writer


def png(rgba: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.asarray(rgba, np.uint8)).save(out, format="PNG")
    return out.getvalue()


def write_glb(path: Path, prims: list[dict], materials: list[dict], images=(),
              used=(), textures=None, samplers=None) -> Path:
    """A GLB of one node per primitive. A primitive: positions, normals, texcoords (rawk's
    v-up convention: written as glTF's 1 - v), indices, optional tangents, material index,
    optional node matrix (4x4, column-vector maths). ``textures`` (default: one per image,
    no sampler) and ``samplers`` are written as given."""
    blob, views, accessors = bytearray(), [], []

    def view(data: bytes) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        return len(views) - 1

    def accessor(a: np.ndarray, kind: str, component: int) -> int:
        entry = {"bufferView": view(a.tobytes()), "componentType": component,
                 "count": len(a), "type": kind}
        if kind == "VEC3" and component == 5126:
            entry.update(min=a.min(axis=0).tolist(), max=a.max(axis=0).tolist())
        accessors.append(entry)
        return len(accessors) - 1

    meshes, nodes = [], []
    for prim in prims:
        uv = np.asarray(prim["texcoords"], np.float32).copy()
        uv[:, 1] = 1.0 - uv[:, 1]
        attributes = {"POSITION": accessor(np.asarray(prim["positions"], np.float32), "VEC3", 5126),
                      "NORMAL": accessor(np.asarray(prim["normals"], np.float32), "VEC3", 5126),
                      "TEXCOORD_0": accessor(uv, "VEC2", 5126)}
        if prim.get("tangents") is not None:
            attributes["TANGENT"] = accessor(np.asarray(prim["tangents"], np.float32), "VEC4", 5126)
        indices = accessor(np.asarray(prim["indices"], np.uint32).reshape(-1), "SCALAR", 5125)
        meshes.append({"primitives": [{"attributes": attributes, "indices": indices,
                                       "material": prim.get("material", 0)}]})
        node = {"mesh": len(meshes) - 1}
        if prim.get("matrix") is not None:
            node["matrix"] = np.asarray(prim["matrix"], np.float64).T.reshape(-1).tolist()
        nodes.append(node)
    tree = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}],
            "nodes": nodes, "meshes": meshes, "materials": materials, "accessors": accessors}
    if images:
        tree["images"] = [{"bufferView": view(png(im)), "mimeType": "image/png"} for im in images]
        tree["textures"] = textures or [{"source": i} for i in range(len(images))]
    if samplers is not None:
        tree["samplers"] = samplers
    if used:
        tree["extensionsUsed"] = list(used)
    blob.extend(b"\0" * (-len(blob) % 4))
    tree["buffers"] = [{"byteLength": len(blob)}]
    tree["bufferViews"] = views
    text = json.dumps(tree).encode()
    text += b" " * (-len(text) % 4)
    body = (len(text).to_bytes(4, "little") + b"JSON" + text
            + len(blob).to_bytes(4, "little") + b"BIN\0" + bytes(blob))
    path.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (12 + len(body)).to_bytes(4, "little") + body)
    return path


def prim_of(geometry: Geometry, material: int = 0, matrix=None, tangents=None) -> dict:
    return {"positions": geometry.positions, "normals": geometry.normals,
            "texcoords": geometry.texcoords, "indices": geometry.indices, "material": material,
            "matrix": matrix, "tangents": tangents}


def solid(rgba, size=2) -> np.ndarray:
    return np.tile(np.asarray(rgba, np.uint8), (size, size, 1))


def lit_plane(material: rawk.Material, lights, ambient=(0.0, 0.0, 0.0), transform=None,
              geometry=None) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(near=0.5, far=10.0, **TOP), ambient=ambient)
    scene.add_mesh(geometry or primitive("plane", size=[2.0, 2.0]), material=material,
                   transform=transform)
    for light in lights:
        scene.add_light(light)
    return scene


def plane_points(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    p, _ = plane_hits(TOP["position"], rays)
    inside = (np.abs(p[..., 0]) < 1.0) & (np.abs(p[..., 2]) < 1.0)
    return p, inside


LIGHTS = [rawk.PointLight(position=(0.4, 1.2, 0.3), radius=4.0, color=(1.0, 0.9, 0.8), intensity=2.0),
          rawk.PointLight(position=(-0.7, 0.8, -0.5), radius=3.0, color=(0.3, 0.5, 1.0))]


def renderer(gl_ctx, w: int, h: int, **settings) -> rawk.Renderer:
    overrides = {k.replace("__", "."): v for k, v in settings.items()}
    return rawk.Renderer(w, h, ctx=gl_ctx, strict_gl=True, settings=rawk.Settings.from_dict(overrides))


def against_reference(gl_ctx, scene: rawk.Scene, w: int, h: int, **settings):
    """(GPU frame, reference frame, |difference| (max over rgb) where both hit, the share of
    pixels where one hits and the other does not)."""
    with renderer(gl_ctx, w, h, **{**EXACT, **settings}) as r:
        gpu = r.render(scene)
    ref = render_reference(scene, w, h)
    both = np.isfinite(gpu.depth) & np.isfinite(ref.depth)
    differ = float((np.isfinite(gpu.depth) != np.isfinite(ref.depth)).mean())
    return gpu, ref, np.abs(gpu.hdr - ref.hdr).max(axis=-1)[both], differ


# --------------------------------------------------------------------------- mapping


@pytest.mark.parametrize("base, metallic, roughness", [((0.8, 0.5, 0.2), 1.0, 0.5),
                                                       ((0.3, 0.6, 0.9), 0.0, 0.25),
                                                       ((0.9, 0.9, 0.1), 0.4, 0.8)])
def test_a_metallic_roughness_pair_maps_to_the_documented_specular_colour_and_power(
        tmp_path, gl_ctx, base, metallic, roughness):
    material = {"pbrMetallicRoughness": {"baseColorFactor": [*base, 1.0], "metallicFactor": metallic,
                                         "roughnessFactor": roughness}}
    path = write_glb(tmp_path / "m.glb", [prim_of(primitive("plane", size=[2.0, 2.0]))], [material])
    (part,) = load_mesh_file(path)
    m = part.material
    assert (m.metallic, m.roughness) == (metallic, roughness)
    albedo, specular, power = m.constants()
    # The documented formulas, written out: albedo b (1 - m), specular mix(0.04, b, m),
    # power 2 / alpha^2 - 2 with alpha = r^2.
    np.testing.assert_allclose(albedo, np.multiply(base, 1 - metallic), rtol=1e-12)
    np.testing.assert_allclose(specular, 0.04 * (1 - metallic) + np.multiply(base, metallic), rtol=1e-12)
    assert power == pytest.approx(2.0 / roughness ** 4 - 2.0, rel=1e-12)
    # What the G-buffer (full layout: fp16, 1e-3) holds at every pixel of the plane.
    with renderer(gl_ctx, 16, 16) as r:
        frame = r.render(lit_plane(m, LIGHTS), outputs=("gbuffer.specular", "gbuffer.normal",
                                                       "albedo", "depth"))
    hit = np.isfinite(frame.depth)
    assert hit.mean() > 0.5
    np.testing.assert_allclose(frame.slots["gbuffer.specular"][hit][:, :3],
                               np.tile(specular, (hit.sum(), 1)), rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(frame.slots["gbuffer.normal"][hit][:, 3], power, rtol=1e-3)
    np.testing.assert_allclose(frame.albedo[hit], np.tile(albedo, (hit.sum(), 1)), rtol=1e-3, atol=1e-4)


def test_the_metallic_roughness_texture_sets_specular_colour_and_power_per_texel(gl_ctx):
    """A 2 x 2 pattern (blue metal, green roughness) over a base colour pattern, each block
    4 x 4 texels (so bilinear filtering leaves its middle alone), magnified: in each block's
    middle the G-buffer holds the mapping of that block's values."""
    base = np.array([[[230, 40, 40, 255], [40, 230, 40, 255]],
                     [[40, 40, 230, 255], [200, 200, 200, 255]]], np.uint8)
    mr = np.array([[[0, 64, 255, 255], [0, 255, 0, 255]],
                   [[0, 128, 128, 255], [0, 200, 40, 255]]], np.uint8)
    blocks = np.ones((4, 4, 1), np.uint8)
    material = rawk.Material(albedo=(0.9, 0.8, 0.7), texture=np.kron(base, blocks), metallic=0.9,
                             roughness=0.8, metallic_roughness_map=np.kron(mr, blocks))
    w = 48
    with renderer(gl_ctx, w, w) as r:
        frame = r.render(lit_plane(material, LIGHTS), outputs=("gbuffer.specular", "gbuffer.normal",
                                                              "albedo", "depth"))
    p, inside = plane_points(w, w)
    u, v = (p[..., 0] + 1.0) / 2.0, (1.0 - p[..., 2]) / 2.0           # the plane's texcoords
    checked = 0
    for row in range(2):          # image row 0 is the top: v in [0.5, 1]
        for col in range(2):
            centre = (np.abs(u - (col + 0.5) / 2) < 0.1) & (np.abs(v - (1.5 - row) / 2) < 0.1) & inside
            srgb = base[row, col, :3] / 255.0
            b = np.asarray(material.albedo) * np.where(srgb <= 0.04045, srgb / 12.92,
                                                       ((srgb + 0.055) / 1.055) ** 2.4)
            albedo, specular, power = metal_rough(b, 0.9 * mr[row, col, 2] / 255.0,
                                                  0.8 * mr[row, col, 1] / 255.0)
            np.testing.assert_allclose(frame.slots["gbuffer.specular"][centre][:, :3],
                                       np.tile(specular, (centre.sum(), 1)), rtol=2e-3, atol=2e-4)
            np.testing.assert_allclose(frame.albedo[centre], np.tile(albedo, (centre.sum(), 1)),
                                       rtol=2e-3, atol=2e-4)
            np.testing.assert_allclose(frame.slots["gbuffer.normal"][centre][:, 3], power, rtol=2e-3)
            checked += centre.sum()
    assert checked > 40


def test_roughness_power_is_clamped_to_the_compact_layouts_range():
    assert roughness_power(1.0) == 0.0
    assert roughness_power(0.0) == roughness_power(0.1) == 4095.0
    assert roughness_power(0.5) == pytest.approx(30.0)
    r = np.linspace(0.0, 1.0, 101)
    assert np.all(np.diff(roughness_power(r)) <= 0)


def test_the_documented_lobe_errors_are_what_the_benchmark_measures():
    spec = importlib.util.spec_from_file_location("gltf_lobes", ROOT / "benchmarks" / "gltf_lobes.py")
    lobes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lobes)
    rows = lobes.lobe_errors()
    for row in rows:      # both lobes normalised: each integrates to 1 against cos(theta_h)
        assert row["ggx_total"] == pytest.approx(1.0, abs=1e-3)
        assert row["bp_total"] == pytest.approx(1.0, abs=1e-3)
    doc = (ROOT / "docs" / "scene-format.md").read_text()
    block = re.search(r"<!-- lobe-errors:begin -->\n(.*?)\n<!-- lobe-errors:end -->", doc, re.S)
    assert block is not None and block.group(1) == lobes.table(rows), \
        "docs/scene-format.md's lobe table: paste `python benchmarks/gltf_lobes.py`'s output"
    assert rows[-1]["l1"] == pytest.approx(0.0, abs=1e-6)      # roughness 1: both flat


# --------------------------------------------------------------------------- normal maps


@pytest.mark.parametrize("mirrored", [False, True], ids=["plain", "mirrored"])
def test_a_constant_tilted_normal_map_shades_as_the_tilted_normal(gl_ctx, mirrored):
    """On the plane (u along +x, v along -z: tangent +x, bitangent -z) the map's texel
    (200, 90, 230) is the normal normalize(x T + y B + z N), (x, y, z) = 2 c / 255 - 1; a
    mirroring transform mirrors it with the surface."""
    texel = np.array([200, 90, 230])
    t = 2.0 * texel / 255.0 - 1.0
    sign = -1.0 if mirrored else 1.0
    expected = np.array([sign * t[0], t[2], -t[1]])
    expected /= np.linalg.norm(expected)
    material = rawk.Material(albedo=(0.7, 0.6, 0.5), specular=0.4, specular_power=12.0,
                             normal_map=solid([*texel, 255]))
    transform = np.diag([sign, 1.0, 1.0, 1.0])
    w = 32

    def render(scene):
        with renderer(gl_ctx, w, w, **EXACT) as r:
            return r.render(scene, outputs=("hdr", "normal", "depth"))

    frame = render(lit_plane(material, LIGHTS, ambient=(0.05, 0.05, 0.05), transform=transform))
    p, inside = plane_points(w, w)
    assert np.isfinite(frame.depth[inside]).all()
    np.testing.assert_allclose(frame.normal[inside], np.tile(expected, (inside.sum(), 1)), atol=2e-3)
    diffuse, spec, _ = light_sums(p, expected, TOP["position"], LIGHTS, 12.0)
    closed = 0.05 * np.array([0.7, 0.6, 0.5]) + diffuse * (0.7, 0.6, 0.5) + 0.4 * spec
    np.testing.assert_allclose(frame.hdr[inside], closed[inside], rtol=2e-3, atol=2e-4)
    flat = render(lit_plane(rawk.Material(albedo=(0.7, 0.6, 0.5), specular=0.4, specular_power=12.0),
                            LIGHTS, ambient=(0.05, 0.05, 0.05), transform=transform))
    assert np.abs(flat.hdr - frame.hdr)[inside].max() > 0.05            # the map matters


def test_file_tangents_are_used_and_generated_ones_follow_the_texcoords(tmp_path):
    plane = primitive("plane", size=[2.0, 2.0])
    frames = uv_tangents(plane.positions, plane.normals, plane.texcoords, plane.indices)
    np.testing.assert_allclose(frames, np.tile([1.0, 0.0, 0.0, 1.0], (4, 1)), atol=1e-12)
    # Mirrored u: the tangent turns round and the handedness says so (B = w N x T stays -z).
    flipped = plane.texcoords * [-1.0, 1.0] + [1.0, 0.0]
    frames = uv_tangents(plane.positions, plane.normals, flipped, plane.indices)
    np.testing.assert_allclose(frames, np.tile([-1.0, 0.0, 0.0, -1.0], (4, 1)), atol=1e-12)
    # A file's TANGENT attribute wins over the texcoords.
    given = np.tile([0.0, 0.0, 1.0, -1.0], (4, 1))
    path = write_glb(tmp_path / "t.glb", [prim_of(plane, tangents=given)],
                     [{"normalTexture": {"index": 0, "scale": 0.5}}], images=[solid([128, 128, 255, 255])])
    (part,) = load_mesh_file(path)
    np.testing.assert_allclose(part.geometry.tangent_frames(), given, atol=1e-6)
    assert part.material.normal_scale == 0.5 and part.material.normal_map is not None


# --------------------------------------------------------------------------- emission, occlusion


def test_emissive_adds_exactly_its_radiance(render):
    """Emission exact in fp16 (gbuffer.emission) adds itself to the radiance: the frames
    with and without it differ by it to float32 rounding, and the reference agrees."""
    emissive = (0.25, 0.5, 1.5)
    lights = [rawk.PointLight(position=(0.3, 1.0, 0.2), radius=3.0, intensity=1.5, shadows=True)]
    plain = rawk.Material(albedo=(0.5, 0.4, 0.3), specular=0.3)
    frames = [render(lit_plane(rawk.Material(albedo=(0.5, 0.4, 0.3), specular=0.3, emissive=e),
                               lights, ambient=(0.1, 0.1, 0.1)), 24, 24, **EXACT)
              for e in ((0.0, 0.0, 0.0), emissive)]
    assert plain.emits is False
    hit = np.isfinite(frames[0].depth)
    assert hit.mean() > 0.5
    difference = frames[1].hdr - frames[0].hdr
    np.testing.assert_allclose(difference[hit], np.tile(emissive, (hit.sum(), 1)),
                               atol=4e-7 * max(1.0, float(frames[1].hdr.max())))
    assert np.array_equal(difference[~hit], np.zeros_like(difference[~hit]))
    ref = render_reference(lit_plane(rawk.Material(albedo=(0.5, 0.4, 0.3), specular=0.3,
                                                   emissive=emissive), lights, ambient=(0.1, 0.1, 0.1)), 24, 24)
    ref0 = render_reference(lit_plane(plain, lights, ambient=(0.1, 0.1, 0.1)), 24, 24)
    np.testing.assert_allclose((ref.hdr - ref0.hdr)[hit], np.tile(emissive, (hit.sum(), 1)), atol=1e-6)


def test_the_emissive_map_multiplies_the_emissive_factor(render):
    code = 188          # sRGB: decoded on fetch
    texel = code / 255.0
    linear = ((texel + 0.055) / 1.055) ** 2.4
    material = rawk.Material(albedo=(0.0, 0.0, 0.0), emissive=(2.0, 1.0, 0.5),
                             emissive_map=solid([code, code, code, 255]))
    frame = render(lit_plane(material, []), 16, 16, **EXACT)
    hit = np.isfinite(frame.depth)
    # The hardware's sRGB decoding (GL allows it some error) and fp16 storage: 3e-3.
    np.testing.assert_allclose(frame.hdr[hit], np.tile(np.multiply((2.0, 1.0, 0.5), linear),
                                                       (hit.sum(), 1)), rtol=3e-3)


def test_occlusion_scales_only_the_ambient_term(render):
    code, strength = 128, 0.75
    occlusion = 1.0 + strength * (code / 255.0 - 1.0)
    albedo = (0.6, 0.5, 0.4)
    occluded = rawk.Material(albedo=albedo, specular=0.5, occlusion_map=solid([code, 0, 0, 255]),
                             occlusion_strength=strength)
    plain = rawk.Material(albedo=albedo, specular=0.5)
    ambient = (0.3, 0.3, 0.3)
    # Ambient only: the ambient term times the occlusion (its fp16 storage: 1e-3).
    a, b = (render(lit_plane(m, [], ambient=ambient), 16, 16, **EXACT) for m in (occluded, plain))
    hit = np.isfinite(b.depth)
    np.testing.assert_allclose(a.hdr[hit], b.hdr[hit] * occlusion, rtol=1e-3)
    # Lights only: not a bit of difference.
    a, b = (render(lit_plane(m, LIGHTS), 16, 16, **EXACT) for m in (occluded, plain))
    assert np.array_equal(a.hdr, b.hdr)
    # Both: the difference is the ambient term's, and the reference says the same.
    a, b = (render(lit_plane(m, LIGHTS, ambient=ambient), 16, 16, **EXACT) for m in (occluded, plain))
    expected = np.multiply(ambient, albedo) * (occlusion - 1.0)
    np.testing.assert_allclose((a.hdr - b.hdr)[hit], np.tile(expected, (hit.sum(), 1)), atol=2e-4)
    ref = render_reference(lit_plane(occluded, LIGHTS, ambient=ambient), 16, 16)
    np.testing.assert_allclose(ref.hdr[hit], a.hdr[hit], rtol=2e-3, atol=2e-4)


def test_materials_without_the_new_features_take_the_plain_path(gl_ctx):
    """No Surface, no gbuffer.emission target: such frames are drawn as before."""
    plane = primitive("plane")
    for material in (rawk.Material(), rawk.Material(texture=solid([9, 9, 9, 255])),
                     rawk.Material(kind="skin"), rawk.Material(kind="transparent", opacity=0.5,
                                                               metallic=1.0, normal_map=solid([1, 2, 3, 4]))):
        assert describe(material, plane) is None
    scene = lit_plane(rawk.Material(albedo=(0.5, 0.5, 0.5)), LIGHTS)
    with renderer(gl_ctx, 8, 8) as r:
        r.render(scene)
        assert "gbuffer.emission" not in r.pipeline.textures
        scene.meshes[0].material = rawk.Material(emissive=(1.0, 0.0, 0.0))
        r.render(scene)
        assert "gbuffer.emission" in r.pipeline.textures


# --------------------------------------------------------------------------- cut-outs

CHECKER = np.array([[[220, 30, 30, 255], [220, 30, 30, 0]],
                    [[220, 30, 30, 0], [220, 30, 30, 255]]], np.uint8)   # alpha: solid, hole
SUN = rawk.PointLight(position=(2.5, 3.0, 0.0), radius=8.0, shadows=True)
OVER = dict(position=(0.0, 6.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)


def cutout_scene(material: rawk.Material, flip: bool = False) -> rawk.Scene:
    """A 6 x 6 floor; a 1 x 1 quad at y = 1 (facing up, or down with ``flip``) between it
    and a light off to +x, so the quad's shadow falls on the floor beside the quad."""
    scene = rawk.Scene(camera=rawk.Camera(near=1.0, far=10.0, **OVER), ambient=(0.1, 0.1, 0.1))
    scene.add_mesh(primitive("plane", size=[6.0, 6.0]), material=rawk.Material(albedo=(0.8, 0.8, 0.8)))
    scene.add_mesh(primitive("plane", size=[1.0, 1.0]), material=material,
                   transform=transform_matrix((0.0, 1.0, 0.0), (180.0 if flip else 0.0, 0.0, 0.0)))
    scene.add_light(SUN)
    return scene


def quad_texel(x: np.ndarray, z: np.ndarray, margin: float):
    """On the quad's plane: inside (with a margin off its edges), and for those the checker's
    alpha at (x, z) (texcoords u = x + 1/2, v = 1/2 - z; image row 0 at v = 1), and whether
    the point is at least ``margin`` (uv) from every texel edge."""
    u, v = x + 0.5, 0.5 - z
    inside = (u > margin) & (u < 1 - margin) & (v > margin) & (v < 1 - margin)
    clear = (np.abs(u - 0.5) > margin) & (np.abs(v - 0.5) > margin)
    col = np.clip((u * 2).astype(int), 0, 1)
    row = np.clip(1 - (v * 2).astype(int), 0, 1)
    outside = (u < -margin) | (u > 1 + margin) | (v < -margin) | (v > 1 + margin)
    return inside & clear, CHECKER[row, col, 3] > 0, outside


def test_a_mask_textures_holes_are_holes_in_the_frame_and_in_the_shadow(gl_ctx):
    material = rawk.Material(albedo=(1.0, 1.0, 1.0), texture=CHECKER, alpha_cutoff=0.5)
    scene = cutout_scene(material)
    w = 96
    rays = pixel_rays(OVER["position"], OVER["target"], OVER["up"], OVER["fov_y"], w, w)
    quad = OVER["position"] + (1.0 - 6.0) / rays[..., 1:2] * rays           # the quad's plane
    on_quad, solid, off_quad = quad_texel(quad[..., 0], quad[..., 2], 0.08)
    floor = OVER["position"] + (0.0 - 6.0) / rays[..., 1:2] * rays
    light = np.asarray(SUN.position)
    cast = light + (floor - light) * (2.0 / 3.0)     # where the floor point's light ray meets y = 1
    in_shadow_plane, blocking, missing = quad_texel(cast[..., 0], cast[..., 2], 0.06)
    diffuse, _, _ = light_sums(floor, (0.0, 1.0, 0.0), OVER["position"], [SUN], 16.0)
    lit = 0.8 * (0.1 + diffuse)
    dark = np.full_like(lit, 0.08)
    on_floor = (np.abs(floor[..., 0]) < 2.95) & (np.abs(floor[..., 2]) < 2.95)
    floor_seen = (off_quad | (on_quad & ~solid)) & on_floor
    shadowed = floor_seen & in_shadow_plane & blocking
    unshadowed = floor_seen & ((in_shadow_plane & ~blocking) | missing)
    assert shadowed.sum() > 80 and unshadowed.sum() > 2000 and (on_quad & ~solid).sum() > 50

    with renderer(gl_ctx, w, w, **EXACT) as r:
        gpu = r.render(scene)
    ref = render_reference(scene, w, w)
    # Tolerances: the reference is exact (float32 output); the GPU's depth is float32 from
    # fp32 maths, its lit floor within 0.3 % (ESM darkens a receiver a little near occluders).
    for frame, atol, rtol in ((ref, 1e-5, 1e-6), (gpu, 2e-3, 3e-3)):
        # The picture: the quad's solid texels at depth 5, the floor (6) through its holes.
        np.testing.assert_allclose(frame.depth[on_quad & solid], 5.0, atol=atol)
        np.testing.assert_allclose(frame.depth[on_quad & ~solid], 6.0, atol=atol)
        np.testing.assert_allclose(frame.hdr[on_quad & ~solid], lit[on_quad & ~solid], rtol=rtol)
        # The shadow: dark behind the solid texels only, lit through the holes and beside.
        np.testing.assert_allclose(frame.hdr[unshadowed], lit[unshadowed], rtol=rtol, atol=1e-4)
    np.testing.assert_allclose(ref.hdr[shadowed], dark[shadowed], atol=1e-6)
    # ESM leaves a little light in the umbra: at most 5 % of what the light gives.
    assert (gpu.hdr[shadowed] - dark[shadowed] <= 0.05 * (lit - dark)[shadowed]).all()


@pytest.mark.parametrize("path", ["gs", "vs", "sixpass"])
def test_a_double_sided_quad_facing_away_from_the_light_casts_its_shadow(render, path):
    """Single-sided, a quad facing away from the light is culled from its shadow map (as
    rawk always culls); double-sided, its back faces cast the shadow the reference casts."""
    lit = []
    for double in (False, True):
        material = rawk.Material(albedo=(0.5, 0.5, 0.5), double_sided=double)
        lit.append(render(cutout_scene(material, flip=True), 48, 48, shadow__path=path, **EXACT))
    ref = render_reference(cutout_scene(rawk.Material(double_sided=True), flip=True), 48, 48)
    umbra = (ref.hdr.max(axis=-1) < 0.081) & (np.abs(ref.depth - 6.0) < 0.05)   # on the floor
    # a pixel off the umbra's edge (the shadow map's filtering spreads it)
    umbra[1:-1, 1:-1] &= umbra[:-2, 1:-1] & umbra[2:, 1:-1] & umbra[1:-1, :-2] & umbra[1:-1, 2:]
    umbra[[0, -1]] = umbra[:, [0, -1]] = False
    assert umbra.sum() > 20
    assert lit[0].hdr[umbra].min() > 0.15                          # not shadowed
    np.testing.assert_allclose(lit[1].hdr[umbra], 0.08, atol=0.02)   # shadowed


# --------------------------------------------------------------------------- whole models


def bumps(size: int = 16) -> np.ndarray:
    """A smooth tangent-space normal map: the normals of h = 0.15 sin(2 pi x) cos(2 pi y)."""
    x, y = np.meshgrid((np.arange(size) + 0.5) / size, (np.arange(size) + 0.5) / size)
    dx = 0.15 * 2 * np.pi * np.cos(2 * np.pi * x) * np.cos(2 * np.pi * y)
    dy = -0.15 * 2 * np.pi * np.sin(2 * np.pi * x) * np.sin(2 * np.pi * y)
    n = np.stack([-dx, dy, np.ones_like(x)], axis=-1)     # image y runs down
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.concatenate([np.round((n + 1) * 127.5), np.full(x.shape + (1,), 255)], -1).astype(np.uint8)


def smooth(size: int, seed: int, lo: int = 40, hi: int = 255) -> np.ndarray:
    """A smooth RGBA image: random values on a 4 x 4 grid, bilinearly upsampled."""
    grid = np.random.default_rng(seed).integers(lo, hi, (4, 4, 4)).astype(np.uint8)
    grid[..., 3] = 255
    return np.asarray(Image.fromarray(grid).resize((size, size), Image.BILINEAR))


def model_file(tmp_path: Path) -> Path:
    """A GLB with a normal-mapped, metallic-roughness-mapped, occluded floor (its file's
    tangents), a metal sphere with an emissive map (generated tangents, a normal map), and a
    cut-out quad, textures magnified at the test's resolution."""
    floor = primitive("plane", size=[4.0, 4.0])
    sphere = primitive("sphere", radius=0.6, segments=24)
    quad = primitive("plane", size=[1.2, 1.2])
    checker = np.kron(CHECKER, np.ones((4, 4, 1), np.uint8))
    tangents = np.tile([1.0, 0.0, 0.0, 1.0], (len(floor.positions), 1))
    prims = [prim_of(floor, 0, tangents=tangents),
             prim_of(sphere, 1, matrix=transform_matrix((-0.6, 0.6, 0.2))),
             prim_of(quad, 2, matrix=transform_matrix((0.9, 0.8, -0.3), (60.0, 0.0, 30.0)))]
    images = [bumps(), smooth(16, 1), smooth(16, 2, 120), smooth(8, 3), checker, smooth(8, 4)]
    materials = [
        {"name": "floor",
         "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.75, 0.7, 1.0], "metallicFactor": 0.6,
                                  "roughnessFactor": 0.9, "baseColorTexture": {"index": 5},
                                  "metallicRoughnessTexture": {"index": 1}},
         "normalTexture": {"index": 0, "scale": 0.8}, "occlusionTexture": {"index": 2, "strength": 0.7}},
        {"name": "sphere",
         "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.6, 0.3, 1.0], "metallicFactor": 1.0,
                                  "roughnessFactor": 0.45},
         "normalTexture": {"index": 0}, "emissiveFactor": [0.3, 0.2, 0.1],
         "emissiveTexture": {"index": 3},
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}}},
        {"name": "quad",
         "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
                                  "roughnessFactor": 0.6, "baseColorTexture": {"index": 4}},
         "alphaMode": "MASK", "alphaCutoff": 0.4, "doubleSided": True},
    ]
    return write_glb(tmp_path / "model.glb", prims, materials, images,
                     used=["KHR_materials_emissive_strength"])


def model_scene(path: Path) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(position=(0.5, 3.2, 3.0), target=(0.0, 0.3, 0.0), fov_y=50.0),
                       ambient=(0.15, 0.15, 0.2))
    scene.add_mesh(load_mesh_file(path))
    scene.add_light(rawk.PointLight(position=(1.0, 2.2, 1.2), radius=6.0, color=(1.0, 0.9, 0.8), intensity=1.5))
    scene.add_light(rawk.PointLight(position=(-1.5, 1.0, -0.5), radius=4.0, color=(0.4, 0.6, 1.0)))
    return scene


def test_a_generated_model_with_every_map_loads_as_written(tmp_path):
    by_name = {p.material.name: p.material for p in load_mesh_file(model_file(tmp_path))}
    floor, sphere, quad = by_name["floor"], by_name["sphere"], by_name["quad"]
    assert floor.metallic == pytest.approx(0.6) and floor.normal_scale == pytest.approx(0.8)
    assert floor.occlusion_strength == pytest.approx(0.7)
    assert all(getattr(floor, k) is not None for k in ("normal_map", "metallic_roughness_map",
                                                       "occlusion_map", "texture"))
    np.testing.assert_allclose(sphere.emissive, (0.6, 0.4, 0.2), rtol=1e-6)   # x strength 2
    assert sphere.emissive_map is not None and sphere.normal_map is not None
    assert quad.alpha_cutoff == pytest.approx(0.4) and quad.double_sided and quad.kind == "opaque"


@pytest.mark.parametrize("layout", ["full", "compact"])
def test_a_generated_model_with_every_map_renders_as_the_reference(tmp_path, gl_ctx, layout):
    """Normal, metallic-roughness, occlusion, emissive and mask maps on the GPU against the
    exact reference (no shadows: ESM's filtering is measured elsewhere). Tolerances (the
    radiance is ~0.1-1): mean |difference| 0.003 (full) / 0.004 (compact: 8-bit colours,
    log-coded power; measured 0.0010 / 0.0015), 99 % of the pixels within 0.01 (measured
    0.0035 / 0.0044); under 1 % of the pixels hit by one and not the other."""
    scene = model_scene(model_file(tmp_path))
    gpu, ref, error, differ = against_reference(gl_ctx, scene, 80, 64, gbuffer=layout)
    assert np.isfinite(ref.depth).mean() > 0.5
    assert differ < 0.01
    assert error.mean() < (0.003 if layout == "full" else 0.004), error.mean()
    assert np.percentile(error, 99) < 0.01, np.percentile(error, 99)


def reduced(scene: rawk.Scene, size: int = 8) -> rawk.Scene:
    """Every map box-filtered to size x size: magnified at small renders, so the GPU's
    mipmaps and the reference's bilinear full-resolution sampling agree."""
    for instance in scene.meshes:
        for part in instance.parts:
            m = part.material
            m.update(**{k: np.asarray(Image.fromarray(getattr(m, k)).resize((size, size), Image.BOX))
                        for k in MAPS if getattr(m, k) is not None})
    return scene


def assimp(rel: str) -> Path:
    path = MODELS / rel
    if not path.is_file():
        pytest.skip(f"{path} not found: install Debian's assimp-testmodels (CI does)")
    return path


@pytest.mark.parametrize("layout", ["full", "compact"])
def test_an_assimp_gltf_with_every_kind_of_map_renders_as_the_reference(gl_ctx, layout):
    """ClearCoatTest.gltf: normal, metallic-roughness and emissive textures, roughness and
    metal factors, blended parts (its clearcoat extension is not read), maps reduced to
    8 x 8. Tolerances: mean |difference| 0.0015 (measured 0.0003 full, 0.0008 compact),
    99 % within 0.005 (0.0016, 0.0028), under 0.5 % of the pixels hit by only one."""
    scene = reduced(rawk.Scene.for_model(assimp("glTF2/ClearCoat-glTF/ClearCoatTest.gltf")))
    materials = [p.material for m in scene.meshes for p in m.parts]
    for key in ("normal_map", "metallic_roughness_map", "emissive_map"):
        assert any(getattr(m, key) is not None for m in materials), key
    assert any(m.kind == "transparent" for m in materials)
    gpu, ref, error, differ = against_reference(gl_ctx, scene, 96, 96, gbuffer=layout)
    assert differ < 0.005
    assert error.mean() < 0.0015, error.mean()
    assert np.percentile(error, 99) < 0.005, np.percentile(error, 99)


# --------------------------------------------------------------------------- texture transforms


def test_texture_transforms_follow_the_test_models_markers():
    """TextureTransformTest.gltf: where the transformed texcoords of each quad's "correct"
    marker read the texture is where its arrow's tip lies (the tip of the untransformed
    arrow is at the "not supported" marker)."""
    parts = {p.material.name: p for p in load_mesh_file(assimp("glTF2/textureTransform/TextureTransformTest.gltf"))}
    tip = np.array([0.5 + 0.2778174593052023, 0.5 - 0.2778174593052023])     # rawk uv (v up)
    for name, marker in (("Rotation", (-0.07904822439840126, -0.5162674857624154)),
                         ("Scale", (0.018544972870134853, -0.018544972870134853)),
                         ("All", (-0.07, -0.25))):
        m = parts[name].material.uv_transform("texture")
        uv = np.array([marker[0] + 0.5, marker[1] + 0.5])                      # u = x + 1/2, v = y + 1/2
        np.testing.assert_allclose(m[:, :2] @ uv + m[:, 2], tip, atol=0.03, err_msg=name)


def test_a_texture_transform_renders_as_the_reference(gl_ctx):
    texture = np.kron(np.random.default_rng(5).integers(0, 256, (4, 4, 4), dtype=np.uint8),
                      np.ones((2, 2, 1), np.uint8))
    material = rawk.Material(albedo=(0.9, 0.9, 0.9), texture=texture, normal_map=bumps(8),
                             uv_transforms={"texture": (0.8, 0.3, 0.1, -0.3, 0.8, 0.25),
                                            "normal_map": (1.0, 0.0, 0.5, 0.0, 1.0, 0.0)})
    scene = lit_plane(material, LIGHTS, ambient=(0.1, 0.1, 0.1))
    plain = lit_plane(rawk.Material(albedo=(0.9, 0.9, 0.9), texture=texture), LIGHTS, ambient=(0.1, 0.1, 0.1))
    gpu, ref, error, differ = against_reference(gl_ctx, scene, 48, 48)
    assert differ == 0 and error.mean() < 0.003 and np.percentile(error, 99) < 0.02
    assert np.abs(render_reference(plain, 48, 48).hdr - ref.hdr).mean() > 0.02     # it moved


def test_a_texture_read_through_another_texcoord_set_warns_once_naming_the_file(tmp_path):
    plane = primitive("plane")
    path = write_glb(tmp_path / "sets.glb", [prim_of(plane)],
                     [{"normalTexture": {"index": 0, "texCoord": 1},
                       "occlusionTexture": {"index": 0, "extensions": {"KHR_texture_transform": {"texCoord": 1}}}}],
                     images=[solid([128, 128, 255, 255])], used=["KHR_texture_transform"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (part,) = load_mesh_file(path)
    mine = [w for w in caught if issubclass(w.category, RawkWarning)]
    assert len(mine) == 1 and "sets.glb" in str(mine[0].message) and "TEXCOORD_0" in str(mine[0].message)
    assert part.material.normal_map is not None


def test_a_blended_material_warns_once_naming_the_file_what_it_does_not_apply(tmp_path):
    plane = primitive("plane")
    blended = {"alphaMode": "BLEND", "normalTexture": {"index": 0}, "emissiveFactor": [1, 0, 0],
               "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 0.5]}, "name": "glass"}
    path = write_glb(tmp_path / "glass.glb", [prim_of(plane, 0), prim_of(plane, 1)],
                     [blended, {**blended, "name": "glass2"}], images=[solid([128, 128, 255, 255])])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parts = load_mesh_file(path)
    mine = [str(w.message) for w in caught if issubclass(w.category, RawkWarning)]
    assert len(mine) == 1 and "glass.glb" in mine[0] and "material 'glass" in mine[0]   # one of the two
    assert "normal map, emission are not applied" in mine[0]
    assert all(p.material.kind == "transparent" for p in parts)
    opaque = write_glb(tmp_path / "opaque.glb", [prim_of(plane)], [{**blended, "alphaMode": "OPAQUE"}],
                       images=[solid([128, 128, 255, 255])])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_mesh_file(opaque)
    assert not [w for w in caught if issubclass(w.category, RawkWarning)]


# --------------------------------------------------------------------------- OBJ / MTL


def test_mtl_specular_maps_and_dissolve(tmp_path):
    Image.fromarray(solid([30, 60, 90, 255], 4)).save(tmp_path / "spec.png")
    Image.fromarray(solid([128, 128, 255, 255], 4)).save(tmp_path / "normal.png")
    ramp = np.tile(np.arange(0, 256, 32, dtype=np.uint8)[None, :, None], (8, 1, 3))
    Image.fromarray(ramp).save(tmp_path / "height.png")          # grey: a height map
    (tmp_path / "m.mtl").write_text(
        "newmtl shiny\nKd 0.5 0.4 0.3\nKs 0.6 0.5 0.4\nNs 48\nmap_Ks spec.png\nnorm normal.png\n"
        "newmtl bumpy\nKd 0.5 0.5 0.5\nmap_Bump -bm 2.0 height.png\nd 0.25\n"
        "newmtl clear\nKd 0.5 0.5 0.5\nTr 0.75\n")
    faces = "".join(f"usemtl {name}\nf {3 * i + 1}/{3 * i + 1} {3 * i + 2}/{3 * i + 2} {3 * i + 3}/{3 * i + 3}\n"
                    for i, name in enumerate(("shiny", "bumpy", "clear")))
    verts = "".join(f"v {i} 0 0\nv {i + 1} 0 0\nv {i} 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n" for i in range(3))
    (tmp_path / "m.obj").write_text(f"mtllib m.mtl\n{verts}{faces}")
    with pytest.warns(RawkWarning, match=r"m\.obj: material 'bumpy' is blended: its normal map is not"):
        by_name = {p.material.name: p.material for p in load_mesh_file(tmp_path / "m.obj")}
    shiny, bumpy, clear = by_name["shiny"], by_name["bumpy"], by_name["clear"]
    assert shiny.specular_rgb == pytest.approx((0.6, 0.5, 0.4)) and shiny.specular_power == 48.0
    assert shiny.specular_map is not None and shiny.normal_map is not None and shiny.kind == "opaque"
    assert (bumpy.kind, bumpy.opacity) == ("transparent", 0.25)
    assert (clear.kind, clear.opacity) == ("transparent", pytest.approx(0.25))
    # The height map as normals: h rises 32/255 x 2 a texel to the right, so n leans -x.
    n = bumpy.normal_map[4, 3, :3] / 127.5 - 1.0
    slope = 2.0 * 32 / 255
    np.testing.assert_allclose(n, np.array([-slope, 0.0, 1.0]) / np.hypot(slope, 1.0), atol=0.01)


def test_scene_files_take_the_model_file_factors_and_refuse_the_maps(tmp_path):
    scene = rawk.Scene.from_dict({"rawk_scene": 1, "materials": {"gold": {
        "albedo": [1.0, 0.78, 0.34], "metallic": 1, "roughness": 0.3, "emissive": [0.1, 0, 0],
        "alpha_cutoff": 0.5, "double_sided": True, "occlusion_strength": 0.5, "normal_scale": 2}},
        "meshes": [{"primitive": "sphere", "material": "gold"}]})
    gold = scene.meshes[0].material
    assert (gold.metallic, gold.roughness, gold.alpha_cutoff, gold.double_sided) == (1.0, 0.3, 0.5, True)
    assert gold.constants()[1] == pytest.approx((1.0, 0.78, 0.34))
    with pytest.raises(rawk.SceneError, match="normal_map"):
        rawk.Scene.from_dict({"rawk_scene": 1, "materials": {"m": {"normal_map": "n.png"}}})


def test_a_mask_textures_holes_let_a_suns_light_through_its_cascades(gl_ctx):
    """The cut-out quad under a shadowed sun slanting towards -x: its shadow on the floor is
    the checker's solid texels only, in the cascaded maps as in the reference's rays."""
    material = rawk.Material(albedo=(1.0, 1.0, 1.0), texture=CHECKER, alpha_cutoff=0.5)
    scene = rawk.Scene(camera=rawk.Camera(near=1.0, far=10.0, **OVER), ambient=(0.1, 0.1, 0.1))
    scene.add_mesh(primitive("plane", size=[6.0, 6.0]), material=rawk.Material(albedo=(0.8, 0.8, 0.8)))
    scene.add_mesh(primitive("plane", size=[1.0, 1.0]), material=material,
                   transform=transform_matrix((0.0, 1.0, 0.0)))
    direction = np.array([-2.0, -1.0, 0.0]) / np.sqrt(5.0)   # the shadow 2 m off the quad
    scene.add_light(rawk.DirectionalLight(direction=tuple(direction), shadows=True))
    w = 160
    rays = pixel_rays(OVER["position"], OVER["target"], OVER["up"], OVER["fov_y"], w, w)
    quad = OVER["position"] + (1.0 - 6.0) / rays[..., 1:2] * rays
    on_quad, solid, off_quad = quad_texel(quad[..., 0], quad[..., 2], 0.08)
    floor = OVER["position"] + (0.0 - 6.0) / rays[..., 1:2] * rays
    cast = floor - direction * (1.0 / -direction[1])   # back along the light to y = 1
    # 0.12 m off the texels' edges: ~7 texels of the floor's cascade (1.7 cm), where ESM
    # (k per unit of the cascade's width, four taps) has let the edge's light back (seen: 3 %
    # darker at 0.088 m, the cube maps' test needs 0.06).
    in_shadow_plane, blocking, missing = quad_texel(cast[..., 0], cast[..., 2], 0.12)
    on_floor = (np.abs(floor[..., 0]) < 2.95) & (np.abs(floor[..., 2]) < 2.95)
    floor_seen = (off_quad | (on_quad & ~solid)) & on_floor
    shadowed = floor_seen & in_shadow_plane & blocking
    unshadowed = floor_seen & ((in_shadow_plane & ~blocking) | missing)
    assert shadowed.sum() > 60 and unshadowed.sum() > 5000
    lit = 0.8 * (0.1 + float(-direction @ np.array([0.0, 1.0, 0.0])))   # N·L = 1/sqrt(5)
    with renderer(gl_ctx, w, w, **EXACT) as r:
        gpu = r.render(scene, outputs=("hdr",))
    ref = render_reference(scene, w, w)
    for frame in (ref, gpu):
        # Lit through the holes and beside the quad (ESM: within 2 %), dark behind its
        # solid texels (ESM leaves at most 5 % of the light there).
        np.testing.assert_allclose(frame.hdr[unshadowed], lit, rtol=0.02)
        assert (frame.hdr[shadowed] - 0.08 <= 0.05 * (lit - 0.08)).all()
