// Shared conventions of rawk (see docs/scene-format.md, "Conventions").

// Rec. 709 luminance, the weights docs/scene-format.md gives ("Shading model").
float lum(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }

// Exact sRGB transfer functions (IEC 61966-2-1), not the 2.2 gamma approximation.
vec3 srgb_encode(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
