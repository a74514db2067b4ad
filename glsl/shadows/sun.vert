// A cascade of a directional light's shadow map (rawk/stages/sun.py): an orthographic
// projection along the light; the depth along it over the scene's range, in [0, 1].
// MASK: a cut-out passes its texture coordinates on (sun.frag discards its holes).
uniform mat4 u_model;
uniform mat4 u_cascade;   // world -> the cascade's clip space
in vec3 in_position;
out float v_depth;
#ifndef MASK
#define MASK 0
#endif
#if MASK
uniform mat3x2 u_uv_base;     // the base colour texture's uv transform
in vec2 in_texcoord_0;
out vec2 v_uv;
#endif
void main() {
    gl_Position = u_cascade * (u_model * vec4(in_position, 1.0));
    v_depth = gl_Position.z * 0.5 + 0.5;
#if MASK
    v_uv = u_uv_base * vec3(in_texcoord_0, 1.0);
#endif
}
