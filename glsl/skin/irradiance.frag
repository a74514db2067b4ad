// ---------------------------------------------------------------------------------------
// Irradiance of a screen-space kind (RawK material pass, Engel FMX 2011; the kinds are
// rawk/materials.py's, KIND_ID the one this program is built for): the diffuse term
// L_rgb * albedo of the kind's pixels into its own target, the one subsurface scattering
// blurs; specular and ambient stay apart and are added after the blur. rgb is premultiplied
// by the kind's mask in alpha (the target is cleared to 0), so a filtered tap's alpha is the
// share of the kind's pixels in it.
// ---------------------------------------------------------------------------------------
#include "gbuffer.glsl"
#include "light_buffer.glsl"

uniform sampler2D s_light;

out vec4 o_irradiance;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
#if MASK_DISCARD
    if (gbuffer_material(texel) != float(KIND_ID)) discard;
#endif
    o_irradiance = vec4(light_texel(s_light, texel).rgb * gbuffer_albedo(texel), 1.0);
}
