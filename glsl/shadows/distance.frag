// ---------------------------------------------------------------------------------------
// Cube shadow map texel: distance to the light over its extent, in [0, 1] (Engel, FMX 2011:
// linear distance in 16 bits is ~50-200x finer than a 16-bit hyperbolic depth at mid and far
// range, NUMERICS A.2). The nearest occluder wins by MIN blending, so no depth buffer is
// needed on the layered target. MASK: a cut-out (glTF alphaMode MASK) casts no shadow where
// its base colour's alpha (Material.opacity x the texture's) is below the cut-off.
// ---------------------------------------------------------------------------------------
uniform float u_extent;
in vec3 g_l;             // light-relative position
out float o_distance;
#ifndef MASK
#define MASK 0
#endif
#if MASK
uniform sampler2D s_texture;
uniform float u_alpha;
uniform float u_alpha_cutoff;
in vec2 g_uv;
#endif

void main() {
#if MASK
    if (u_alpha * texture(s_texture, g_uv).a < u_alpha_cutoff) discard;
#endif
    o_distance = clamp(length(g_l) / u_extent, 0.0, 1.0);
}
