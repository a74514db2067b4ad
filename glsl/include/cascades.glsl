// ---------------------------------------------------------------------------------------
// Cascaded shadow maps of directional lights (rawk/stages/sun.py): a receiver at view depth
// `depth` is looked up in the first cascade that ends past it (beyond the last it is lit),
// moved along its normal by u_sun_bias texels of that cascade, with shadow.glsl's ESM
// clamp(2 - exp(k (z - d)), 0, 1) over four texels blended bilinearly; z and d are depths
// over the scene's range along the light, k the cascade's (shadow.esm_k per unit of the
// cascade's width, in those units). Uniforms: rawk.stages.slots.SunShadows.uniforms.
// ---------------------------------------------------------------------------------------

uniform sampler2DArray s_sun_shadow;
uniform float u_sun_res;
uniform int u_sun_cascades;
uniform vec4 u_sun_ends;      // view depth where each cascade ends
uniform vec4 u_sun_texel;     // world size of one texel of each cascade
uniform float u_sun_bias;     // normal offset, in texels of the receiver's cascade
uniform mat4 u_cascade[MAX_SHADOWED_SUNS * MAX_CASCADES];   // shading space -> cascade clip
uniform float u_sun_k[MAX_SHADOWED_SUNS * MAX_CASCADES];    // ESM k over stored depths

float cascade_esm(float k, float z, float d) {
    return clamp(2.0 - exp(min(k * (z - d), 80.0)), 0.0, 1.0);   // as shadow.glsl's esm()
}

// p, n: the receiver and its unit normal in the shading space; shadow: the light's index
// among this pass's shadowed suns; first_layer: its first cascade's layer.
float cascade_visibility(vec3 p, vec3 n, float depth, int shadow, int first_layer) {
    // The cascade: how many ends lie at or before depth (the ends rise; those past the last
    // cascade repeat its end), by vector compares: a loop reading u_sun_ends[c] left every
    // pixel past the first cascade unshadowed on NVIDIA (docs/NUMERICS.md).
    vec4 past = vec4(greaterThanEqual(vec4(depth), u_sun_ends));
    int c = int(dot(past, vec4(1.0)));
    if (c >= u_sun_cascades) return 1.0;
    int m = shadow * MAX_CASCADES + c;
    float texel = dot(u_sun_texel, vec4(equal(ivec4(c), ivec4(0, 1, 2, 3))));
    vec4 q = u_cascade[m] * vec4(p + n * (u_sun_bias * texel), 1.0);
    float k = u_sun_k[m];
    vec2 st = (q.xy * 0.5 + 0.5) * u_sun_res - 0.5;      // texel centres on integers
    float z = clamp(q.z * 0.5 + 0.5, 0.0, 1.0);
    vec2 i0 = floor(st);
    vec2 w = st - i0;
    int last = int(u_sun_res) - 1;
    float v = 0.0;
    for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
            ivec2 t = clamp(ivec2(i0) + ivec2(dx, dy), ivec2(0), ivec2(last));
            float d = texelFetch(s_sun_shadow, ivec3(t, first_layer + c), 0).r;
            v += (dx == 1 ? w.x : 1.0 - w.x) * (dy == 1 ? w.y : 1.0 - w.y) * cascade_esm(k, z, d);
        }
    }
    return v;
}
