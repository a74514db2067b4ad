// ---------------------------------------------------------------------------------------
// Directional lights into the light buffer (rawk/stages/lighting.py): one full-screen pass,
// added by blending onto the local lights' sums, with light.frag's convention
//   RGB = sum N.L C,  A = sum lum(N.L (N.H)^n C)   (with SPECULAR_RGB also the RGB sum)
// over every sun of the pass (Att = 1, L = -direction), each shadowed one weighted by its
// cascaded shadow map's ESM visibility (SHADOWS).
// ---------------------------------------------------------------------------------------
#include "lighting.glsl"
#include "view.glsl"
#include "gbuffer.glsl"
#if SHADOWS
#include "cascades.glsl"
#endif

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit
uniform vec2 u_viewport;      // pixels
uniform int u_sun_count;
uniform vec3 u_sun_dir[MAX_SUNS];     // unit direction of travel, view space
uniform vec3 u_sun_color[MAX_SUNS];   // colour * intensity
uniform int u_sun_shadow[MAX_SUNS];   // index among the shadowed suns, or -1
uniform int u_sun_layer[MAX_SUNS];    // first cascade's layer

layout(location = 0) out vec4 o_light;
#if SPECULAR_RGB
layout(location = 1) out vec4 o_specular;
#endif

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(s_depth, texel, 0).r;
    if (!(depth > 0.0)) discard;
    vec4 np = gbuffer_normal_power(texel);   // unit normal, power
    vec2 ndc = gl_FragCoord.xy / u_viewport * 2.0 - 1.0;
    vec3 p = view_position(ndc, depth);
    vec3 n = np.xyz;
    vec4 sum = vec4(0.0);
    vec3 spec = vec3(0.0);
    for (int i = 0; i < u_sun_count; ++i) {
        LightTerms t;
        if (!sun_terms(p, n, np.w, u_sun_dir[i], t)) continue;
        float vis = 1.0;
#if SHADOWS
        if (u_sun_shadow[i] >= 0) vis = cascade_visibility(p, n, depth, u_sun_shadow[i], u_sun_layer[i]);
#endif
        vec3 diffuse = vis * t.diffuse * u_sun_color[i];
        sum += vec4(diffuse, lum(diffuse * t.specular));
        spec += diffuse * t.specular;
    }
    o_light = sum;
#if SPECULAR_RGB
    o_specular = vec4(spec, 0.0);
#endif
}
