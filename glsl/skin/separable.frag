// ---------------------------------------------------------------------------------------
// Separable screen-space subsurface scattering, the accurate path: a kind's diffusion
// profile as a sum of Gaussians (rawk/materials.py; for skin d'Eon & Luebke's six, GPU Gems
// 3 ch. 14, 2007), each one blurred as a horizontal then a vertical 1-D pass (a 2-D
// Gaussian is the product of two 1-D ones) and the results summed with their per-channel
// weights. The taps of a pass are
// evenly spaced over +-3 sigma; each reads its nearest pixel, weighted by the Gaussian at
// that pixel's distance. Depth scaling and the per-tap guard are Jimenez et al.'s (include/sss.glsl);
// taps that do not count are renormalised away, so each pass is a weighted average.
// Horizontal passes write the blur with alpha 1 (the kind's mask of the next pass's input);
// vertical passes add weight * blur into the sum.
// ---------------------------------------------------------------------------------------
#include "sss.glsl"

uniform sampler2D s_input;        // rgb premultiplied by the kind's mask in a
uniform vec2 u_dir;               // (1, 0) or (0, 1)
uniform float u_sigma;            // the Gaussian's standard deviation, metres on the surface
uniform float u_taps[TAPS];       // tap offsets in units of sigma
uniform vec3 u_weight;            // the Gaussian's per-channel weight in the profile
uniform float u_alpha;

out vec4 o_color;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
#if MASK_DISCARD
    if (texelFetch(s_input, texel, 0).a == 0.0) discard;
#endif
    float d = texelFetch(s_depth, texel, 0).r;
    vec2 g = sss_slope(texel, d);
    vec2 step = u_dir * (u_sigma * dot(sss_pixels_per_metre(d, g), u_dir));   // pixels per sigma
    vec2 size = vec2(textureSize(s_input, 0));
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    for (int i = 0; i < TAPS; ++i) {
        vec2 o = u_taps[i] * step;
        vec2 pos = gl_FragCoord.xy + o;
        float guard = sss_guard(pos, o, d, g);
        if (guard > 0.0) {
            // The nearest pixel, weighted by the Gaussian at its own distance: the profile
            // sampled on the pixel grid, as the reference does. (Bilinear taps with the
            // bins' weights blur every Gaussian by a pixel's tent, and one narrower than a
            // pixel must leave it as it is.) Taps are evenly spaced, so pixels hit by several
            // taps are counted in proportion and the normalisation below removes it.
            ivec2 k = clamp(ivec2(floor(pos)), ivec2(0), ivec2(size) - 1);
            float r = length(vec2(k - texel)) / max(length(step), 1e-6);   // in sigmas
            float w = exp(-0.5 * r * r) * guard;
            vec4 c = texelFetch(s_input, k, 0);
            sum += w * c.rgb;
            weight += w * c.a;
        }
    }
    // The centre tap (offset 0) always counts, so weight > 0.
    o_color = vec4(u_weight * (sum / weight), u_alpha);
}
