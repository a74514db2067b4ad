// ---------------------------------------------------------------------------------------
// Bloom bright pass and first halving: each half-resolution pixel averages the bright part
// of its 2x2 block of radiance (a viewport of odd size drops its last column or row, which
// bloom, a low-frequency glow, does not miss). The bright part keeps the colour and scales
// it by how far the luminance exceeds the threshold: c * max(lum(c) - t, 0) / lum(c).
// ---------------------------------------------------------------------------------------
#include "common.glsl"

uniform sampler2D s_hdr;
uniform float u_threshold;

out vec4 o_color;

vec3 bright(vec3 c) {
    float l = lum(c);
    // 1e-4: below it nothing can exceed a threshold >= 0 by a visible amount; avoids 0/0.
    return c * (max(l - u_threshold, 0.0) / max(l, 1e-4));
}

void main() {
    ivec2 p = 2 * ivec2(gl_FragCoord.xy);
    vec3 sum = bright(texelFetch(s_hdr, p, 0).rgb) + bright(texelFetch(s_hdr, p + ivec2(1, 0), 0).rgb)
             + bright(texelFetch(s_hdr, p + ivec2(0, 1), 0).rgb) + bright(texelFetch(s_hdr, p + ivec2(1, 1), 0).rgb);
    o_color = vec4(0.25 * sum, 1.0);
}
