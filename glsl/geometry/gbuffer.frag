// ---------------------------------------------------------------------------------------
// Light pre-pass G-buffer (Engel 2008): normal + specular power, linear depth, and the
// material colours the resolve pass needs (albedo for ambient + diffuse, specular colour),
// and the material id (geometry.py MATERIAL_ID) for passes that select pixels by material,
// in the layout of include/gbuffer.glsl (setting `gbuffer`).
// ---------------------------------------------------------------------------------------
#include "depth.glsl"
#include "gbuffer.glsl"

uniform float u_material;     // material id, exact in either layout
uniform sampler2D s_texture;  // the material's sRGB8_ALPHA8 texture: the hardware decodes to linear

in vec3 v_position;
in vec3 v_normal;
#if TEXTURED
in vec2 v_uv;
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

void main() {
    vec3 n = v_normal;
    float len = length(n);
    // Opposite vertex normals can interpolate to zero: fall back to the face normal.
    n = len > 1e-12 ? n / len : normalize(cross(dFdx(v_position), dFdy(v_position)));
    // Two-sided: imported models are not reliably closed, so a back face shows its back.
    if (gl_FrontFacing == (v_mirrored != 0)) n = -n;
    vec3 albedo = v_albedo;
#if TEXTURED
    albedo *= texture(s_texture, v_uv).rgb;
#endif
#if VERTEX_COLOR
    albedo *= v_color;
#endif
    gbuffer_encode(n, v_specular.a, albedo, u_material, v_specular.rgb, o_normal, o_albedo, o_specular);
#if IDS
    o_instance = v_instance;
#endif
    // The pixel centre's ray against the triangle's plane, not an interpolated value.
    o_depth = surface_depth(v_position);
}
