// HDR radiance -> display: exposure, tone map, exact sRGB encoding.
#include "common.glsl"

uniform sampler2D s_hdr;
uniform float u_exposure;

out vec4 o_color;

// TONEMAP: 0 linear (clamp), 1 Reinhard x/(1+x), 2 ACES filmic fit (K. Narkowicz, "ACES
// Filmic Tone Mapping Curve", 2016: constants a=2.51 b=0.03 c=2.43 d=0.59 e=0.14).
vec3 tonemap(vec3 x) {
#if TONEMAP == 1
    return x / (1.0 + x);
#elif TONEMAP == 2
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
#else
    return x;
#endif
}

void main() {
    vec3 c = texelFetch(s_hdr, ivec2(gl_FragCoord.xy), 0).rgb * u_exposure;
    o_color = vec4(srgb_encode(tonemap(max(c, vec3(0.0)))), 1.0);
}
