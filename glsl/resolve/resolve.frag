// ---------------------------------------------------------------------------------------
// Ambient + resolve (Engel 2008): radiance = A a + L_rgb a + spec s, A the ambient light at
// the pixel's normal (include/ambient.glsl), the specular term as include/specular.glsl
// rebuilds it from the light buffer. With DISPLAY, also the display stage's tone-mapped
// colour (include/display.glsl), when nothing comes between them. With HAS_EMISSION,
// radiance = A a o + e + ...: gbuffer.emission's emitted radiance e and ambient occlusion o
// (rawk/stages/geometry.py).
// ---------------------------------------------------------------------------------------
#include "common.glsl"
#include "gbuffer.glsl"
#include "ambient.glsl"
#if HAS_LIGHT
#include "specular.glsl"
#endif
#if DISPLAY
#include "display.glsl"
#endif

uniform sampler2D s_depth;
#if HAS_LIGHT
uniform sampler2D s_light;
#endif
uniform vec3 u_background;
#if HAS_EMISSION
uniform sampler2D s_emission;
#endif

// HDR 0 (only with DISPLAY): the caller keeps no hdr, so the colour is the only output.
#if HDR
layout(location = 0) out vec4 o_color;
#if DISPLAY
layout(location = 1) out vec4 o_display;
#endif
#else
vec4 o_color;
layout(location = 0) out vec4 o_display;
#endif

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    if (!(texelFetch(s_depth, texel, 0).r > 0.0)) {
        o_color = vec4(u_background, 1.0);
#if DISPLAY
        o_display = display(o_color.rgb);
#endif
        return;
    }
    vec3 albedo = gbuffer_albedo(texel);
    vec3 ambient = ambient_light(gbuffer_normal(texel));   // a colour reads no normal
#if HAS_EMISSION
    vec4 emission = texelFetch(s_emission, texel, 0);
    vec3 radiance = ambient * albedo * emission.a + emission.rgb;
#else
    vec3 radiance = ambient * albedo;
#endif
#if HAS_LIGHT
    vec3 s = gbuffer_specular(texel);
    vec4 light = light_texel(s_light, texel);
    radiance += light.rgb * albedo + light_specular(light, texel) * s;
#endif
    o_color = vec4(radiance, 1.0);
#if DISPLAY
    o_display = display(radiance);   // what the display stage reads back from the fp32 hdr
#endif
}
