// WBOIT composite (McGuire & Bavoil 2013): the weighted average colour of the blended
// layers, covering the opaque image by 1 - prod(1 - a). Blended with SRC_ALPHA.
uniform sampler2D s_accum;     // (sum c a w, prod (1 - a))
uniform sampler2D s_weight;    // (sum a w)
out vec4 o_color;
void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 accum = texelFetch(s_accum, texel, 0);
    float weight = texelFetch(s_weight, texel, 0).r;
    float revealage = accum.a;
    if (revealage >= 1.0) discard;                 // nothing blended here
    o_color = vec4(accum.rgb / max(weight, 1e-5), 1.0 - revealage);
}
