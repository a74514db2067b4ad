// ---------------------------------------------------------------------------------------
// The frame's linear depth as Frame.depth holds it: inf where nothing was hit (0 in the
// G-buffer, which later passes test with depth > 0). Done here rather than in numpy,
// whose masked fill over a 1920x1080 frame costs milliseconds.
// ---------------------------------------------------------------------------------------
uniform sampler2D s_depth;

out float o_depth;

void main() {
    float d = texelFetch(s_depth, ivec2(gl_FragCoord.xy), 0).r;
    o_depth = d > 0.0 ? d : uintBitsToFloat(0x7F800000u);   // NaN also reads as not hit
}
