// ---------------------------------------------------------------------------------------
// Specular radiance from the light pre-pass light buffer, shared by the resolve pass and
// the skin composite (which adds it after the subsurface blur). With SPECULAR_RGB the sum
// was accumulated exactly in its own target; otherwise its colour is rebuilt from the
// diffuse chromaticity: spec = L_rgb / (lum(L_rgb) + eps) * L_a (Engel, "Light Pre-Pass:
// More Blood", 2008), eps = 1e-4 (docs/scene-format.md, "Shading model").
// ---------------------------------------------------------------------------------------
#include "common.glsl"

const float CHROMA_EPS = 1e-4;

#if SPECULAR_RGB
uniform sampler2D s_light_specular;
#endif

// A light buffer texel, with a sum that ran past its format to inf read as HALF_MAX
// (rawk/model.py): finite for every product and ratio that follows.
vec4 light_texel(sampler2D s, ivec2 texel) {
    vec4 v = texelFetch(s, texel, 0);
    return mix(v, vec4(HALF_MAX), isinf(v));
}

// light: the light buffer texel at `texel` (light_texel).
vec3 light_specular(vec4 light, ivec2 texel) {
#if SPECULAR_RGB
    return light_texel(s_light_specular, texel).rgb;
#else
    return light.rgb / (lum(light.rgb) + CHROMA_EPS) * light.a;
#endif
}
