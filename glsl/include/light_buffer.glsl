// ---------------------------------------------------------------------------------------
// Reading the light pre-pass light buffer (rawk/stages/lighting.py), for every pass that
// reads it: resolve and the screen-space material passes.
// ---------------------------------------------------------------------------------------

// A light buffer texel, with a sum that ran past its format to inf read as HALF_MAX
// (rawk/model.py): finite for every product and ratio that follows.
vec4 light_texel(sampler2D s, ivec2 texel) {
    vec4 v = texelFetch(s, texel, 0);
    return mix(v, vec4(HALF_MAX), isinf(v));
}
