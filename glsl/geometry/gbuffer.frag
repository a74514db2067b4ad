// ---------------------------------------------------------------------------------------
// Light pre-pass G-buffer (Engel 2008): normal + specular power, linear depth, and the
// material colours the resolve pass needs (albedo for ambient + diffuse, specular colour),
// and the material id (geometry.py MATERIAL_ID) for passes that select pixels by material,
// in the layout of include/gbuffer.glsl (setting `gbuffer`). The variants of model-file
// materials (rawk/gpu_surface.py; docs/scene-format.md, "Model-file materials"):
//   METAL_ROUGH   albedo = base (1 - m), specular = mix(DIELECTRIC_F0, base, m), power from
//                 the roughness; MR_MAP: m and the roughness times the map's blue and green
//   SPECULAR_MAP  the specular colour times a colour map
//   NORMAL_MAP    the tangent-space normal map on the interpolated frame
//   EMISSION      gbuffer.emission: emitted radiance (EMISSIVE_MAP) and ambient occlusion
//                 (OCCLUSION_MAP)
//   ALPHA_CUTOFF  a hole where the base colour's alpha is below the cut-off
//   UV_TRANSFORM  each texture's 2x3 transform of the texture coordinates
// ---------------------------------------------------------------------------------------
#include "depth.glsl"
#include "gbuffer.glsl"

uniform float u_material;     // material id, exact in either layout
uniform sampler2D s_texture;  // the material's sRGB8_ALPHA8 texture: the hardware decodes to linear

in vec3 v_position;
in vec3 v_normal;
#if UV
in vec2 v_uv;
#endif
#if UV_TRANSFORM
uniform mat3x2 u_uv_base, u_uv_mr, u_uv_specular, u_uv_normal, u_uv_emissive, u_uv_occlusion;
#define UV_OF(m) ((m) * vec3(v_uv, 1.0))
#else
#define UV_OF(m) v_uv
#endif
#if METAL_ROUGH
uniform vec3 u_base;           // base colour factor
uniform vec2 u_metal_rough;    // metallic and roughness factors
#if MR_MAP
uniform sampler2D s_metal_rough;
#endif
#endif
#if SPECULAR_MAP
uniform sampler2D s_specular_map;
#endif
#if NORMAL_MAP
uniform sampler2D s_normal_map;
uniform float u_normal_scale;
in vec3 v_tangent;
in vec3 v_bitangent;
#endif
#if EMISSION
uniform vec3 u_emissive;
uniform float u_occlusion_strength;
#if EMISSIVE_MAP
uniform sampler2D s_emissive_map;
#endif
#if OCCLUSION_MAP
uniform sampler2D s_occlusion_map;
#endif
#endif
#if ALPHA_CUTOFF
uniform float u_alpha;         // Material.opacity, times the texture's alpha
uniform float u_alpha_cutoff;
#endif
#if VERTEX_COLOR
in vec3 v_color;
#endif
flat in vec3 v_albedo;
flat in vec4 v_specular;      // rgb specular colour, a power
flat in int v_mirrored;

layout(location = 0) out vec4 o_normal;    // gbuffer.normal, ...albedo, ...specular:
layout(location = 1) out vec4 o_albedo;    // as gbuffer_encode() packs them
layout(location = 2) out vec4 o_specular;
layout(location = 3) out float o_depth;    // linear view depth (> 0; 0 = nothing hit)
#if IDS
flat in int v_instance;
layout(location = 4) out int o_instance;   // the MeshInstance id (-1 where nothing was hit)
#endif
#if EMISSION && IDS
layout(location = 5) out vec4 o_emission;   // rgb emitted radiance, a ambient occlusion
#elif EMISSION
layout(location = 4) out vec4 o_emission;
#endif

#if METAL_ROUGH
// Blinn-Phong power for perceptual roughness r: alpha = r^2, n = 2 / alpha^2 - 2, within
// [0, ROUGH_POWER_MAX] (rawk/scene/material.py roughness_power).
float roughness_power(float r) {
    float a2 = r * r * r * r;
    return clamp(2.0 / max(a2, 2.0 / (ROUGH_POWER_MAX + 2.0)) - 2.0, 0.0, ROUGH_POWER_MAX);
}
#endif

void main() {
    // The pixel centre's ray against the triangle's plane, not an interpolated value, and
    // the normal there.
    float depth = surface_depth(v_position);
    vec3 n = at_centre(v_normal, plane_steps(v_position, pixel_point(depth)));
    float len = length(n);
    // Opposite vertex normals can interpolate to zero: fall back to the face normal.
    n = len > 1e-12 ? n / len : normalize(cross(dFdx(v_position), dFdy(v_position)));
#if ALPHA_CUTOFF
    float alpha = u_alpha;
#if TEXTURED
    alpha *= texture(s_texture, UV_OF(u_uv_base)).a;
#endif
    if (alpha < u_alpha_cutoff) discard;
#endif
#if NORMAL_MAP
    // (2 c - 1) with x, y scaled, on the unit tangent, bitangent and normal (glTF 2.0).
    vec3 tn = texture(s_normal_map, UV_OF(u_uv_normal)).rgb * 2.0 - 1.0;
    float lt = length(v_tangent), lb = length(v_bitangent);
    vec3 mapped = (lt > 0.0 ? v_tangent / lt : vec3(0.0)) * (tn.x * u_normal_scale)
                + (lb > 0.0 ? v_bitangent / lb : vec3(0.0)) * (tn.y * u_normal_scale) + n * tn.z;
    float lm = length(mapped);
    if (lm > 1e-12) n = mapped / lm;
#endif
    // Two-sided: imported models are not reliably closed, so a back face shows its back.
    if (gl_FrontFacing == (v_mirrored != 0)) n = -n;
#if METAL_ROUGH
    vec3 albedo = u_base;
#else
    vec3 albedo = v_albedo;
#endif
#if TEXTURED
    albedo *= texture(s_texture, UV_OF(u_uv_base)).rgb;
#endif
#if VERTEX_COLOR
    albedo *= v_color;
#endif
    vec3 specular = v_specular.rgb;
    float power = v_specular.a;
#if METAL_ROUGH
    float metal = u_metal_rough.x, rough = u_metal_rough.y;
#if MR_MAP
    vec4 mr = texture(s_metal_rough, UV_OF(u_uv_mr));
    metal *= mr.b;
    rough *= mr.g;
#endif
    specular = mix(vec3(DIELECTRIC_F0), albedo, metal);
    albedo *= 1.0 - metal;
    power = roughness_power(rough);
#endif
#if SPECULAR_MAP
    specular *= texture(s_specular_map, UV_OF(u_uv_specular)).rgb;
#endif
    gbuffer_encode(n, power, albedo, u_material, specular, o_normal, o_albedo, o_specular);
#if EMISSION
    vec3 emitted = u_emissive;
#if EMISSIVE_MAP
    emitted *= texture(s_emissive_map, UV_OF(u_uv_emissive)).rgb;
#endif
    float occlusion = 1.0;
#if OCCLUSION_MAP
    occlusion += u_occlusion_strength * (texture(s_occlusion_map, UV_OF(u_uv_occlusion)).r - 1.0);
#endif
    o_emission = vec4(emitted, occlusion);
#endif
#if IDS
    o_instance = v_instance;
#endif
    o_depth = depth;
}
