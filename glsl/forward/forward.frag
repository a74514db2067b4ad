// ---------------------------------------------------------------------------------------
// Forward lighting of blended objects (and, with OPAQUE, of everything under
// pipeline=forward) by the exact model of docs/scene-format.md (RGB specular, every
// light of the object's list and every directional light, ESM shadows where the light has
// a map). Deferred lighting
// cannot light what is not in the depth buffer (Engel, FMX 2011: "a separate lighting path
// for blended objects, or order-independent transparency").
//   WBOIT 0: o_color = (lit, opacity), blended over what is behind in back-to-front order.
//   WBOIT 1: weighted blended OIT (McGuire & Bavoil, "Weighted Blended Order-Independent
//            Transparency", JCGT 2(2), 2013), with GL 3.3's single blend function:
//            target 0 = (sum c a w, prod (1 - a)), target 1 = (sum a w).
// ---------------------------------------------------------------------------------------
#include "lighting.glsl"
#include "shadow.glsl"
#include "ambient.glsl"
#include "depth.glsl"
#if SUN_SHADOWS
#include "cascades.glsl"
#endif

uniform mat3 u_view_rot;      // world -> view rotation (v_position is relative to the eye)
uniform vec3 u_albedo;
uniform vec3 u_specular;
uniform float u_power;
uniform float u_opacity;
uniform bool u_mirrored;
uniform sampler2D s_albedo;
uniform sampler2D s_lights;   // RGBA32F, LIGHT_TEXELS texels a light, PER_ROW lights a row (transparent.py)
uniform int u_first;
uniform int u_count;
uniform int u_sun_count;              // directional lights (lighting/sun.frag's arrays)
uniform vec3 u_sun_dir[MAX_SUNS];     // unit direction of travel, world
uniform vec3 u_sun_color[MAX_SUNS];
uniform int u_sun_shadow[MAX_SUNS];   // index among the shadowed suns, or -1
uniform int u_sun_layer[MAX_SUNS];

in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_color;

layout(location = 0) out vec4 o_color;
#if WBOIT
layout(location = 1) out vec4 o_weight;
#endif
#if OPAQUE
layout(location = 1) out float o_depth;   // pipeline=forward: linear view depth, as gbuffer.frag
#endif

void main() {
    // The depth and varyings at the pixel centre, as gbuffer.frag has them (depth.glsl).
    float depth = surface_depth(u_view_rot * v_position);
    vec3 p = transpose(u_view_rot) * pixel_point(depth);
    vec3 n = at_centre(v_normal, plane_steps(v_position, p));
    float len = length(n);
    n = len > 1e-12 ? n / len : normalize(cross(dFdx(v_position), dFdy(v_position)));
    if (gl_FrontFacing == u_mirrored) n = -n;
    vec3 albedo = u_albedo * v_color * texture(s_albedo, v_uv).rgb;
    vec3 lit = ambient_light(n) * albedo;
    for (int i = u_first; i < u_first + u_count; ++i) {
        ivec2 at = ivec2((i % PER_ROW) * LIGHT_TEXELS, i / PER_ROW);
        vec4 t0 = texelFetch(s_lights, at, 0);                 // centre (eye-relative), extent
        vec4 t1 = texelFetch(s_lights, at + ivec2(1, 0), 0);   // unit-sphere map rows, the cone in w
        vec4 t2 = texelFetch(s_lights, at + ivec2(2, 0), 0);
        mat3 to_unit = mat3(t1.xyz, t2.xyz, texelFetch(s_lights, at + ivec2(3, 0), 0).xyz);
        vec4 t4 = texelFetch(s_lights, at + ivec2(4, 0), 0);   // colour * intensity, first layer or -1
        LightTerms t;
        if (!light_terms(p, n, u_power, t0.xyz, to_unit, vec2(t1.w, t2.w), t)) continue;
        float vis = 1.0;
        if (t4.w >= 0.0) {
            vec3 l = shadow_offset(p - t0.xyz, n);
            vis = shadow_visibility(l, length(l) / t0.w, int(t4.w));
        }
        lit += vis * t.diffuse * t4.rgb * (albedo + t.specular * u_specular);
    }
    for (int i = 0; i < u_sun_count; ++i) {
        LightTerms t;
        if (!sun_terms(p, n, u_power, u_sun_dir[i], t)) continue;
        float vis = 1.0;
#if SUN_SHADOWS
        if (u_sun_shadow[i] >= 0) vis = cascade_visibility(p, n, depth, u_sun_shadow[i], u_sun_layer[i]);
#endif
        lit += vis * t.diffuse * u_sun_color[i] * (albedo + t.specular * u_specular);
    }
#if WBOIT
    float a = u_opacity;
    // Weight (McGuire & Bavoil 2013, eq. 7 family): nearer and more opaque surfaces count
    // more; the clamp keeps the fp16 sums finite.
    float w = a * clamp(0.03 / (1e-5 + pow(depth / 200.0, 4.0)), 1e-2, 3e3);
    o_color = vec4(lit * a * w, a);
    o_weight = vec4(a * w, 0.0, 0.0, a);
#else
    o_color = vec4(lit, u_opacity);
#endif
#if OPAQUE
    o_depth = depth;
#endif
}
