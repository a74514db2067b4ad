// HDR radiance -> display: exposure, tone map, exact sRGB encoding (the display stage's
// work; the resolve pass does it itself when nothing comes between them).
// Needs common.glsl (srgb_encode) and TONEMAP: 0 linear (clamp), 1 Reinhard x/(1+x),
// 2 ACES filmic fit (K. Narkowicz, "ACES Filmic Tone Mapping Curve", 2016: constants
// a=2.51 b=0.03 c=2.43 d=0.59 e=0.14).
uniform float u_exposure;

vec3 tonemap(vec3 x) {
#if TONEMAP == 1
    return x / (1.0 + x);
#elif TONEMAP == 2
    return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
#else
    return x;
#endif
}

vec4 display(vec3 radiance) {
    return vec4(srgb_encode(tonemap(max(radiance * u_exposure, vec3(0.0)))), 1.0);
}
