// ---------------------------------------------------------------------------------------
// What the anti-aliasing passes share. They work on the display colour (sRGB-encoded, 8
// bit): edges are found on its luma, which is perceptual, and colours are blended in linear
// light, where a pixel half covered by an edge is the mean of the two sides' radiance (the
// way a supersampled image averages).
// ---------------------------------------------------------------------------------------
#include "common.glsl"

uniform sampler2D s_color;    // display colour, sRGB-encoded

// Inverse of srgb_encode (IEC 61966-2-1).
vec3 srgb_decode(vec3 c) {
    return mix(c / SRGB_SLOPE, pow((c + SRGB_OFFSET) / SRGB_SCALE, vec3(SRGB_GAMMA)),
               step(vec3(SRGB_DECODE_KNEE), c));
}

ivec2 aa_clamp(ivec2 p) { return clamp(p, ivec2(0), textureSize(s_color, 0) - 1); }

vec3 aa_color(ivec2 p) { return texelFetch(s_color, aa_clamp(p), 0).rgb; }

// Luma of the display colour: the Rec. 709 weights of lum() on the encoded values.
float aa_luma(ivec2 p) { return lum(aa_color(p)); }
