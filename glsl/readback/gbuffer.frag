// ---------------------------------------------------------------------------------------
// A G-buffer output decoded to fp32 (Frame.normal, Frame.albedo; Pipeline.readback_gbuffer)
// for layouts whose targets are not float: include/gbuffer.glsl's decoding, so the frame
// holds what the light and resolve passes read. 0 where nothing was hit, as the full
// layout's cleared targets read.
// ---------------------------------------------------------------------------------------
#include "gbuffer.glsl"

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit

out vec4 o_value;             // NORMAL: xyz unit view normal; else rgb linear albedo

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    if (!(texelFetch(s_depth, texel, 0).r > 0.0)) {
        o_value = vec4(0.0);
        return;
    }
#if NORMAL
    o_value = vec4(gbuffer_normal_power(texel).xyz, 0.0);
#else
    o_value = vec4(gbuffer_albedo(texel), 0.0);
#endif
}
