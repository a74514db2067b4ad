"""rawk's cube shadow maps in a moderngl program of your own: a GLFW window whose forward
shader is its own, lit by one shadowed point light whose maps rawk's shadow stage renders.

    python examples/shadows_in_your_shader.py [--width 640 --height 360]
                                              [--frames N --screenshot shot.png] [--no-shadows]

A Renderer on the window's context runs only the shadow stage (``draw(keep=("shadows",))``);
the program samples ``Renderer.value("shadows")`` through rawk's lookup,
``glsl/include/shadow_lookup.glsl`` (its text from ``rawk.shaders.source``). The light
circles the scene, so the cached maps are rendered again every frame.
"""
from __future__ import annotations

import argparse

import glfw
import moderngl
import numpy as np
from PIL import Image

import rawk
from rawk.context import RawGL
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.shaders import source
from rawk.stages import ShadowStage

VERTEX = """#version 330 core
uniform mat4 u_model, u_view_proj;
in vec3 in_position, in_normal;
out vec3 v_world, v_normal;
void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    v_world = world.xyz;
    v_normal = mat3(transpose(inverse(u_model))) * in_normal;
    gl_Position = u_view_proj * world;
}
"""
# Lambert with rawk's falloff, (1 - d^2 / r^2)^2, and rawk's shadow lookup.
FRAGMENT = "#version 330 core\n" + source("include/shadow_lookup.glsl") + """
uniform vec3 u_albedo, u_ambient, u_light_pos, u_light_color;
uniform float u_radius;
uniform int u_first_layer;   // -1: unshadowed
in vec3 v_world, v_normal;
out vec4 o_color;
void main() {
    vec3 n = normalize(v_normal), to_light = u_light_pos - v_world;
    float d2 = dot(to_light, to_light) / (u_radius * u_radius);
    float lit = pow(max(1.0 - d2, 0.0), 2.0) * max(dot(n, normalize(to_light)), 0.0);
    if (u_first_layer >= 0) lit *= rawk_shadow(v_world, n, u_light_pos, u_radius, u_first_layer);
    o_color = vec4(u_albedo * (u_ambient + lit * u_light_color), 1.0);
}
"""
STEP = 0.05   # radians the light moves a frame


def build() -> tuple[rawk.Scene, rawk.PointLight]:
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 4, 6), target=(0, 0.5, 0)), ambient=(0.05,) * 3)
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material(albedo=(0.8, 0.8, 0.8)))
    scene.add_mesh(primitive("box", extents=[1, 1, 1]), material=rawk.Material(albedo=(0.2, 0.4, 0.8)),
                   transform=transform_matrix((-1.0, 0.5, 0), rotation=(0, 25, 0)))
    scene.add_mesh(primitive("sphere", radius=0.6), material=rawk.Material(albedo=(0.8, 0.3, 0.2)),
                   transform=transform_matrix((1.2, 0.9, 0.3)))
    light = scene.add_light(rawk.PointLight(position=orbit(0), radius=10, shadows=True))
    return scene, light


def orbit(frame: int) -> tuple[float, float, float]:
    return (1.5 * np.sin(frame * STEP), 3.0, 1.5 * np.cos(frame * STEP))


def set_uniforms(prog: moderngl.Program, **values) -> None:
    """Matrices are numpy arrays in maths order (row = output); GL wants them column-major."""
    for name, value in values.items():
        if name not in prog:
            continue      # optimised out (u_first_layer < 0 leaves the maps unread)
        if isinstance(value, np.ndarray):
            prog[name].write(np.ascontiguousarray(value.T, "f4").tobytes())
        else:
            prog[name].value = value


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--frames", type=int, help="close after this many frames")
    p.add_argument("--screenshot", help="save the last frame here (PNG)")
    p.add_argument("--no-shadows", action="store_true", help="draw with visibility 1")
    args = p.parse_args()

    if not glfw.init():
        raise SystemExit("no display: run under a desktop or xvfb-run -a")
    for hint, value in ((glfw.CONTEXT_VERSION_MAJOR, 3), (glfw.CONTEXT_VERSION_MINOR, 3),
                        (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE), (glfw.OPENGL_FORWARD_COMPAT, True)):
        glfw.window_hint(hint, value)
    window = glfw.create_window(args.width, args.height, "rawk shadows, your shader", None, None)
    if not window:
        raise SystemExit(f"no OpenGL 3.3 core window: {glfw.get_error()[1]}")
    glfw.make_context_current(window)
    ctx = moderngl.create_context(require=330)
    w, h = glfw.get_framebuffer_size(window)

    scene, light = build()
    # Only the shadow stage, on this window's context; RawGL loads GL entry points through GLFW.
    renderer = rawk.Renderer(w, h, ctx=ctx, gl=RawGL(lambda name: glfw.get_proc_address(name.decode()) or 0),
                             stages=[ShadowStage()])
    settings = renderer.effective_settings(scene)
    prog = ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
    draws = []   # (vertex array, model matrix, albedo) per part
    for mesh in scene.meshes:
        for part, material in zip(mesh.parts, mesh.part_materials()):
            g = part.geometry
            vbo = ctx.buffer(np.hstack([g.positions, g.normals]).astype("f4").tobytes())
            vao = ctx.vertex_array(prog, [(vbo, "3f 3f", "in_position", "in_normal")],
                                   ctx.buffer(g.indices.astype("u4").tobytes()))
            draws.append((vao, mesh.transform @ part.transform, material.albedo))
    camera = scene.camera
    view_proj = camera.projection_matrix(w / h, (w, h)) @ camera.view_matrix()   # GL's y, bottom row first

    frame = 0
    while not glfw.window_should_close(window):
        light.position = orbit(frame)
        renderer.draw(scene, keep=("shadows",))          # renders the maps that changed
        maps = renderer.value("shadows")                  # a rawk.stages.ShadowMaps
        maps.texture.use(0)
        set_uniforms(prog, s_shadow=0, u_shadow_res=float(maps.resolution), u_esm_k=settings.shadow.esm_k,
                     u_bias=settings.shadow.bias, u_first_layer=-1 if args.no_shadows else maps.layers[id(light)],
                     u_radius=float(max(light.radii)), u_light_pos=light.position,
                     u_light_color=tuple(light.intensity * np.asarray(light.color)),
                     u_ambient=scene.ambient, u_view_proj=view_proj)
        ctx.screen.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.clear(0.0, 0.0, 0.0, depth=1.0)
        for vao, model, albedo in draws:
            set_uniforms(prog, u_model=model, u_albedo=albedo)
            vao.render(moderngl.TRIANGLES)
        frame += 1
        if args.frames is not None and frame >= args.frames:
            if args.screenshot:   # top row first, as image files are
                pixels = np.frombuffer(ctx.screen.read(components=3), np.uint8).reshape(h, w, 3)
                Image.fromarray(pixels[::-1]).save(args.screenshot)
            glfw.set_window_should_close(window, True)
        glfw.swap_buffers(window)
        glfw.poll_events()
    renderer.close()
    glfw.terminate()


if __name__ == "__main__":
    main()
