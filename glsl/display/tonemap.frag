// HDR radiance -> display (include/display.glsl).
#include "common.glsl"
#include "display.glsl"

uniform sampler2D s_hdr;

out vec4 o_color;

void main() {
    o_color = display(texelFetch(s_hdr, ivec2(gl_FragCoord.xy), 0).rgb);
}
