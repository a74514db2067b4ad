// ---------------------------------------------------------------------------------------
// Ambient + resolve (Engel 2008): radiance = A a + L_rgb a + spec s. With
// SPECULAR_RGB the specular sum was accumulated exactly; otherwise its colour is rebuilt
// from the diffuse chromaticity: spec = L_rgb / (lum(L_rgb) + eps) * L_a  (Engel, "Light
// Pre-Pass: More Blood", 2008), eps = 1e-4 as DESIGN.md fixes it.
// ---------------------------------------------------------------------------------------
#include "common.glsl"

uniform sampler2D s_albedo;
uniform sampler2D s_specular;
uniform sampler2D s_depth;
#if HAS_LIGHT
uniform sampler2D s_light;
#endif
#if HAS_LIGHT && SPECULAR_RGB
uniform sampler2D s_light_specular;
#endif
uniform vec3 u_ambient;
uniform vec3 u_background;

const float CHROMA_EPS = 1e-4;

out vec4 o_color;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    if (!(texelFetch(s_depth, texel, 0).r > 0.0)) {
        o_color = vec4(u_background, 1.0);
        return;
    }
    vec3 albedo = texelFetch(s_albedo, texel, 0).rgb;
    vec3 radiance = u_ambient * albedo;
#if HAS_LIGHT
    vec3 s = texelFetch(s_specular, texel, 0).rgb;
    vec4 light = texelFetch(s_light, texel, 0);
#if SPECULAR_RGB
    vec3 spec = texelFetch(s_light_specular, texel, 0).rgb;
#else
    vec3 spec = light.rgb / (lum(light.rgb) + CHROMA_EPS) * light.a;
#endif
    radiance += light.rgb * albedo + spec * s;
#endif
    o_color = vec4(radiance, 1.0);
}
