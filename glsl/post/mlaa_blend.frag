// ---------------------------------------------------------------------------------------
// MLAA, pass 3 of 3: neighbourhood blending (Jimenez et al. 2011). Each pixel takes from
// each of its four neighbours the share the weights pass gave it for the edge between
// them, in linear light; shares summing over 1 (a pixel inside a corner) are normalised.
// ---------------------------------------------------------------------------------------
#include "aa.glsl"

uniform sampler2D s_weights;   // rg: (this, below) for the lower edge; ba: (this, left) for the left edge

out vec4 o_color;

vec4 weights_at(ivec2 p) {
    if (any(greaterThanEqual(p, textureSize(s_weights, 0)))) return vec4(0.0);
    return texelFetch(s_weights, p, 0);
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 centre = aa_color(p);
    vec4 own = weights_at(p);
    vec4 w = vec4(own.r, own.b, weights_at(p + ivec2(0, 1)).g, weights_at(p + ivec2(1, 0)).a);
    float total = w.x + w.y + w.z + w.w;   // below, left, above, right
    if (total == 0.0) {
        o_color = vec4(centre, 1.0);
        return;
    }
    vec3 mixed = w.x * srgb_decode(aa_color(p - ivec2(0, 1))) + w.y * srgb_decode(aa_color(p - ivec2(1, 0)))
               + w.z * srgb_decode(aa_color(p + ivec2(0, 1))) + w.w * srgb_decode(aa_color(p + ivec2(1, 0)));
    vec3 lin = total > 1.0 ? mixed / total : mixed + (1.0 - total) * srgb_decode(centre);
    o_color = vec4(srgb_encode(lin), 1.0);
}
