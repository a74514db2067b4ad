// ---------------------------------------------------------------------------------------
// Jittered screen-space subsurface scattering, one pass (RawK: Engel, FMX 2011, after
// Hable, Borshukov, Hejl, "Fast Skin Shading", ShaderX7 ch. 2.4, 2009): a disc of jittered
// taps, one direct, a mid ring and a wide ring, with per-channel weights so red scatters
// farthest (the tables and their derivation are in rawk/materials.py: Hable's for skin, a
// ring kernel built from the profile for other kinds; KIND_ID selects the pixels). Hable
// blurs in texture space; here, as in RawK, the taps are laid on the screen, but in metres
// on the surface (not Engel's tuned step ssLevel * width * pixelSize / (depth + correction
// * min(|d depth|, maxdd))), stretched to pixels by depth and its gradient and guarded per
// tap (include/sss.glsl, Jimenez et al. 2009). Taps off the kind's pixels, off the tangent
// plane or off screen carry no weight and the sum is renormalised per channel by the
// weight that did count, so a uniformly lit patch stays as it is. Specular and ambient are
// added in the same pass.
// ---------------------------------------------------------------------------------------
#include "sss.glsl"
#include "specular.glsl"
#include "gbuffer.glsl"
#include "ambient.glsl"

uniform sampler2D s_diffuse;   // the kind's irradiance, rgb premultiplied by its mask in a
uniform sampler2D s_light;
uniform vec2 u_offsets[TAPS];  // tap positions in the kernel's units (Hable's, or mm)
uniform vec3 u_weights[TAPS];  // per-channel tap weights
uniform float u_unit;          // metres on the surface per tap unit

out vec4 o_color;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
#if MASK_DISCARD
    if (gbuffer_material(texel) != float(KIND_ID)) discard;
#endif
    float d = texelFetch(s_depth, texel, 0).r;
    vec2 g = sss_slope(texel, d);
    vec2 scale = u_unit * sss_pixels_per_metre(d, g);   // pixels per tap unit
    vec2 size = vec2(textureSize(s_diffuse, 0));
    vec3 sum = vec3(0.0);
    vec3 weight = vec3(0.0);
    for (int i = 0; i < TAPS; ++i) {
        vec2 o = u_offsets[i] * scale;
        vec2 pos = gl_FragCoord.xy + o;
        float guard = sss_guard(pos, o, d, g);
        if (guard > 0.0) {
            vec4 c = texture(s_diffuse, pos / size);
            sum += u_weights[i] * guard * c.rgb;
            weight += u_weights[i] * guard * c.a;
        }
    }
    // The centre tap always counts (the kind's own pixel, on its own plane) and weighs > 0
    // in every channel.
    vec4 light = light_texel(s_light, texel);
    vec3 spec = light_specular(light, texel) * gbuffer_specular(texel);
    vec3 ambient = ambient_light(gbuffer_normal(texel)) * gbuffer_albedo(texel);
    o_color = vec4(sum / weight + ambient + spec, 1.0);
}
