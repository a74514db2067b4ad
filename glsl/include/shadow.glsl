// ---------------------------------------------------------------------------------------
// Exponential shadow map lookup on a cube stored as six array layers (Annen et al. 2008;
// Salvi 2008; Engel FMX 2011 form): V = clamp(2 - exp(k (z - d)), 0, 1), evaluated on the
// difference z - d so nothing overflows for any k (the split form exp(kz) exp(-kd) gives
// inf * 0 = NaN on NVIDIA for a receiver lying on its occluder, NUMERICS A.1). Four texels
// around the lookup are compared and blended bilinearly, which softens the penumbra without
// filtering depth itself (filtering d would leak light at contact).
// ---------------------------------------------------------------------------------------
#include "cube_faces.glsl"

uniform sampler2DArray s_shadow;
uniform float u_shadow_res;
uniform float u_esm_k;
uniform float u_bias;        // normal offset, in shadow-map texels at the receiver

float esm(float z, float d) {
    // exp(80) is finite in fp32 and already makes V = 0; the cap only keeps inf out.
    return clamp(2.0 - exp(min(u_esm_k * (z - d), 80.0)), 0.0, 1.0);
}

// l (receiver relative to the light centre) moved u_bias texels along the receiver's unit
// normal n, against acne: a texel at distance r on a face centre spans 2r / res.
vec3 shadow_offset(vec3 l, vec3 n) {
    return l + n * (u_bias * 2.0 * length(l) / u_shadow_res);
}

// l: receiver relative to the light centre, world axes; z: |l| / extent.
float shadow_visibility(vec3 l, float z, int base_layer) {
    int f = cube_face(l);
    vec3 fl = CUBE_FACE[f] * l;
    vec2 st = (fl.xy / fl.z * 0.5 + 0.5) * u_shadow_res - 0.5;   // texel centres on integers
    vec2 i0 = floor(st);
    vec2 w = st - i0;
    int last = int(u_shadow_res) - 1;
    float v = 0.0;
    for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
            // Taps past a face edge clamp to it: the seam costs half a texel of filter width.
            ivec2 t = clamp(ivec2(i0) + ivec2(dx, dy), ivec2(0), ivec2(last));
            float d = texelFetch(s_shadow, ivec3(t, base_layer + f), 0).r;
            v += (dx == 1 ? w.x : 1.0 - w.x) * (dy == 1 ? w.y : 1.0 - w.y) * esm(z, d);
        }
    }
    return v;
}
