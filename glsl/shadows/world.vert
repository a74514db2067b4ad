// Object to world for the geometry-shader cube path (the GS does all six projections).
// PER_FACE: one cube face per draw (u_face), the six-pass way, for the parts drawn by
// rawk/stages/shadow_surfaces.py (cut-outs pass their texture coordinates on, MASK).
uniform mat4 u_model;
in vec3 in_position;
#ifndef PER_FACE
#define PER_FACE 0
#endif
#if PER_FACE
#include "cube_faces.glsl"
uniform vec3 u_center;
uniform float u_near;
uniform float u_extent;
uniform int u_face;
out vec3 g_l;
#if MASK
uniform mat3x2 u_uv_base;     // the base colour texture's uv transform
in vec2 in_texcoord_0;
out vec2 g_uv;
#endif
void main() {
    g_l = (u_model * vec4(in_position, 1.0)).xyz - u_center;
#if MASK
    g_uv = u_uv_base * vec3(in_texcoord_0, 1.0);
#endif
    gl_Position = face_clip(CUBE_FACE[u_face] * g_l, u_near, u_extent);
}
#else
out vec3 v_world;
void main() { v_world = (u_model * vec4(in_position, 1.0)).xyz; }
#endif
