// ---------------------------------------------------------------------------------------
// Cube shadow map texel: distance to the light over its extent, in [0, 1] (Engel, FMX 2011:
// linear distance in 16 bits is ~50-200x finer than a 16-bit hyperbolic depth at mid and far
// range, NUMERICS A.2). The nearest occluder wins by MIN blending, so no depth buffer is
// needed on the layered target.
// ---------------------------------------------------------------------------------------
uniform float u_extent;
in vec3 g_l;             // light-relative position
out float o_distance;

void main() {
    o_distance = clamp(length(g_l) / u_extent, 0.0, 1.0);
}
