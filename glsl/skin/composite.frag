// ---------------------------------------------------------------------------------------
// Composite of a screen-space kind (KIND_ID) after the separable blur (RawK material pass,
// Engel FMX 2011): the scattered diffuse light plus the ambient and specular terms, which
// do not scatter.
// ---------------------------------------------------------------------------------------
#include "specular.glsl"
#include "gbuffer.glsl"
#include "ambient.glsl"

uniform sampler2D s_blur;      // sum of the profile's weighted Gaussian blurs
uniform sampler2D s_light;

out vec4 o_color;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
#if MASK_DISCARD
    if (gbuffer_material(texel) != float(KIND_ID)) discard;
#endif
    vec3 albedo = gbuffer_albedo(texel);
    vec4 light = light_texel(s_light, texel);
    vec3 spec = light_specular(light, texel) * gbuffer_specular(texel);
    vec3 ambient = ambient_light(gbuffer_normal(texel)) * albedo;
    o_color = vec4(texelFetch(s_blur, texel, 0).rgb + ambient + spec, 1.0);
}
