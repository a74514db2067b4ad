// ---------------------------------------------------------------------------------------
// Separable screen-space subsurface scattering, the accurate path: d'Eon & Luebke's skin
// diffusion profile, a sum of six Gaussians (GPU Gems 3 ch. 14, 2007), each one blurred
// as a horizontal then a vertical 1-D pass (a 2-D Gaussian is the product of two 1-D ones)
// and the six results summed with their per-channel weights. The taps of a pass are the
// standard normal integrated over equal bins spanning +-3 sigma (d'Eon's 7-tap kernel for
// 7 taps). Depth scaling and the per-tap guard are Jimenez et al.'s (include/sss.glsl);
// taps that do not count are renormalised away, so each pass is a weighted average.
// Horizontal passes write the blur with alpha 1 (the skin mask of the next pass's input);
// vertical passes add weight * blur into the sum.
// ---------------------------------------------------------------------------------------
#include "sss.glsl"

uniform sampler2D s_input;        // rgb premultiplied by the skin mask in a
uniform vec2 u_dir;               // (1, 0) or (0, 1)
uniform float u_sigma;            // the Gaussian's standard deviation, metres on the skin
uniform float u_taps[TAPS];       // tap offsets in units of sigma
uniform float u_tap_weights[TAPS];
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
            vec4 c = texture(s_input, pos / size);
            sum += u_tap_weights[i] * guard * c.rgb;
            weight += u_tap_weights[i] * guard * c.a;
        }
    }
    // The centre tap (offset 0) always counts, so weight > 0.
    o_color = vec4(u_weight * (sum / weight), u_alpha);
}
