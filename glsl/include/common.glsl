// Shared conventions of rawk (see docs/scene-format.md, "Conventions"). The constants in
// capitals are rawk/model.py's, defined in every program (rawk/shaders.py).

// Rec. 709 luminance, the weights docs/scene-format.md gives ("Shading model").
float lum(vec3 c) { return dot(c, LUM_WEIGHTS); }

// Exact sRGB transfer functions (IEC 61966-2-1), not the 2.2 gamma approximation.
vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(SRGB_SLOPE * c, SRGB_SCALE * pow(c, vec3(1.0 / SRGB_GAMMA)) - SRGB_OFFSET,
               step(vec3(SRGB_ENCODE_KNEE), c));
}
