// ---------------------------------------------------------------------------------------
// Specular radiance from the light pre-pass light buffer, shared by the resolve pass and
// the skin composite (which adds it after the subsurface blur). With SPECULAR_RGB the sum
// was accumulated exactly in its own target; otherwise its colour is rebuilt from the
// diffuse chromaticity: spec = L_rgb / (lum(L_rgb) + eps) * L_a (Engel, "Light Pre-Pass:
// More Blood", 2008), eps = 1e-4 (docs/scene-format.md, "Shading model").
// ---------------------------------------------------------------------------------------
#include "common.glsl"
#include "light_buffer.glsl"

const float CHROMA_EPS = 1e-4;

#if SPECULAR_RGB
uniform sampler2D s_light_specular;
#endif

// light: the light buffer texel at `texel` (light_buffer.glsl's light_texel).
vec3 light_specular(vec4 light, ivec2 texel) {
#if SPECULAR_RGB
    return light_texel(s_light_specular, texel).rgb;
#else
    return light.rgb / (lum(light.rgb) + CHROMA_EPS) * light.a;
#endif
}
