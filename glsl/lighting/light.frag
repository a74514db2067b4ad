// ---------------------------------------------------------------------------------------
// Light-buffer accumulation (Engel 2008/2009), additive over all lights:
//   RGB = sum Att N.L C,  A = sum lum(Att N.L (N.H)^n C)                  (o_light)
//   with SPECULAR_RGB also RGB = sum Att N.L (N.H)^n C                     (o_specular)
//   with SHADOWS each term is weighted by the light's ESM visibility.
// ---------------------------------------------------------------------------------------
#include "lighting.glsl"
#include "view.glsl"
#include "gbuffer.glsl"
#if SHADOWS
#include "shadow.glsl"
uniform mat3 u_view_to_world;   // rotation part of the inverse view matrix
flat in vec2 g_shadow;          // (first layer, extent)
#endif

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit
uniform vec2 u_viewport;      // pixels

flat in vec3 g_center;
flat in mat3 g_to_unit;
flat in vec3 g_color;
flat in vec2 g_cone;          // a spot's (cos inner, cos outer), else NO_CONE

layout(location = 0) out vec4 o_light;
#if SPECULAR_RGB
layout(location = 1) out vec4 o_specular;
#endif

void main() {
#if COUNT_PIXELS
    // Measurement only (benchmarks/fill_floor.py): every fragment of every box counts 1.
    // .gba keep every light input alive (unused inputs would leave the program); only .r is read.
    o_light = vec4(1.0, g_center + g_to_unit * vec3(1.0) + g_color + g_cone.xyy);
#if SHADOWS
    o_light.g += g_shadow.x;
#endif
    return;
#endif
    ivec2 texel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(s_depth, texel, 0).r;
    if (!(depth > 0.0)) discard;
    vec4 np = gbuffer_normal_power(texel);   // unit normal, power
    vec2 ndc = gl_FragCoord.xy / u_viewport * 2.0 - 1.0;
    vec3 p = view_position(ndc, depth);
    LightTerms t;
    vec3 n = np.xyz;
    if (!light_terms(p, n, np.w, g_center, g_to_unit, g_cone, t)) discard;
    float vis = 1.0;
#if SHADOWS
    vec3 l_world = u_view_to_world * shadow_offset(p - g_center, n);
    vis = shadow_visibility(l_world, length(l_world) / g_shadow.y, int(g_shadow.x));
    if (vis <= 0.0) discard;
#endif
    vec3 diffuse = vis * t.diffuse * g_color;
    o_light = vec4(diffuse, lum(diffuse * t.specular));
#if SPECULAR_RGB
    o_specular = vec4(diffuse * t.specular, 0.0);
#endif
}
