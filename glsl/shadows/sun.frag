// Cascade texel: depth along the light over the scene's range; the nearest occluder wins by
// MIN blending, as in the cube maps (distance.frag). MASK: a cut-out (glTF alphaMode MASK)
// casts no shadow where its base colour's alpha is below the cut-off, as in distance.frag.
in float v_depth;
out float o_distance;
#ifndef MASK
#define MASK 0
#endif
#if MASK
uniform sampler2D s_texture;
uniform float u_alpha;
uniform float u_alpha_cutoff;
in vec2 v_uv;
#endif
void main() {
#if MASK
    if (u_alpha * texture(s_texture, v_uv).a < u_alpha_cutoff) discard;
#endif
    o_distance = clamp(v_depth, 0.0, 1.0);
}
