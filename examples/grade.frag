// Colour grade of examples/custom_stage.py, on linear radiance: a 3x3 colour matrix, a
// saturation about Rec. 709 luminance (rawk's lum(), from its include), then gain and lift.
// Negative results clamp to 0: radiance is never negative.
#include "include/common.glsl"

uniform sampler2D s_hdr;     // the slot's contents before this pass (an in-place update)
uniform mat3 u_matrix;       // rgb' = u_matrix * rgb
uniform float u_saturation;  // 0: grey, 1: as is
uniform vec3 u_gain;
uniform vec3 u_lift;

out vec4 o_color;

void main() {
    vec4 c = texelFetch(s_hdr, ivec2(gl_FragCoord.xy), 0);
    vec3 rgb = u_matrix * c.rgb;
    rgb = mix(vec3(lum(rgb)), rgb, u_saturation);
    o_color = vec4(max(rgb * u_gain + u_lift, 0.0), c.a);
}
