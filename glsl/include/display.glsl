// HDR radiance -> display: exposure, tone map, exact sRGB encoding (the display stage's
// work; the resolve pass does it itself when nothing comes between them).
// Needs common.glsl (srgb_encode) and TONEMAP, one of the codes of rawk/model.py TONEMAPS:
// TONEMAP_LINEAR (clamp), TONEMAP_REINHARD x/(1+x), TONEMAP_ACES the ACES filmic fit
// (K. Narkowicz, "ACES Filmic Tone Mapping Curve", 2016: constants ACES_A ... ACES_E).
uniform float u_exposure;

vec3 tonemap(vec3 x) {
#if TONEMAP == TONEMAP_REINHARD
    return x / (1.0 + x);
#elif TONEMAP == TONEMAP_ACES
    return clamp((x * (ACES_A * x + ACES_B)) / (x * (ACES_C * x + ACES_D) + ACES_E), 0.0, 1.0);
#else
    return x;
#endif
}

vec4 display(vec3 radiance) {
    return vec4(srgb_encode(tonemap(max(radiance * u_exposure, vec3(0.0)))), 1.0);
}
