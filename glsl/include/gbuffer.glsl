// ---------------------------------------------------------------------------------------
// The G-buffer's layout (setting `gbuffer`, rawk/stages/geometry.py LAYOUTS): how the
// geometry pass encodes a surface and how every later pass decodes it, in one place.
//   GBUFFER_COMPACT 0 (full, 28 bytes of colour a pixel with the R32F depth):
//     gbuffer.normal   RGBA16F  xyz view normal, w specular power
//     gbuffer.albedo   RGBA16F  rgb linear albedo, a material id
//     gbuffer.specular RGBA16F  rgb specular colour
//   GBUFFER_COMPACT 1 (compact, 16 bytes):
//     gbuffer.normal   RG16     octahedral view normal (Cigolle, Donow, Evangelakos, Mara,
//                               McGuire, Meyer, "A Survey of Efficient Representations for
//                               Independent Unit Vectors", JCGT 3(2), 2014)
//     gbuffer.albedo   RGBA8    rgb sqrt(albedo), a material id (code = id)
//     gbuffer.specular RGBA8    rgb sqrt(specular colour), a specular power as
//                               log2(1 + power) / POWER_LOG2_MAX
// Colours are stored with a gamma of 2 (the square root; decoded by a multiply): a code
// step is about 2 / (255 sqrt(c)) of c (1.2 % at 0.4, 3.5 % at 0.05), finer than sRGB8's
// above 0.2 and within 1.3x of it above 0.01. Rounded here rather than by the hardware's
// sRGB conversion, which cost llvmpipe a quarter of the pass and whose rounding GL leaves
// to the implementation: every code is chosen here, the same on any GPU.
// Errors of each encoding: docs/NUMERICS.md, "G-buffer layouts".
// ---------------------------------------------------------------------------------------
#ifndef GBUFFER_COMPACT
#error "GBUFFER_COMPACT undefined: pass rawk.stages.gbuffer_defines(settings) to this program"
#endif

uniform sampler2D s_normal;
uniform sampler2D s_albedo;
uniform sampler2D s_specular;

#if GBUFFER_COMPACT
// Octahedral codes: 2^16 - 2 steps, so -1, 0 and 1 are codes (0, OCT_CENTRE, 65534) and a
// normal along a view axis is stored exactly; code 65535 is unused.
const float UNORM16_MAX = 65535.0;
const float OCT_CENTRE = 32767.0;
const float UNORM8_MAX = 255.0;
// Specular powers up to 2^12 - 1 = 4095 (twice the largest the tests shade); a wider range
// would coarsen every one of the 255 steps (each a factor 2^(12/255) on 1 + power).
const float POWER_LOG2_MAX = 12.0;

// The value that stores integer code k in an UNORM channel of max + 1 levels whichever way
// the implementation converts (GL prefers rounding to nearest but allows the other
// neighbour): a quarter step above k rounds and truncates to k alike.
float unorm_code(float k, float max_code) { return (k + 0.25) / max_code; }
vec3 unorm_code(vec3 k, float max_code) { return (k + 0.25) / max_code; }

// Colour c in [0, 1] as its gamma-2 code, and back.
vec3 colour_code(vec3 c) { return round(sqrt(clamp(c, 0.0, 1.0)) * UNORM8_MAX); }
vec3 colour_decode(vec3 stored) {
    vec3 g = round(stored * UNORM8_MAX) / UNORM8_MAX;
    return g * g;
}

// Sign with +1 at 0, so the fold below maps the equator (z = 0) onto itself.
vec2 oct_sign(vec2 v) { return vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0); }

// Unit vector -> [-1, 1]^2: projected onto the octahedron |x| + |y| + |z| = 1, the lower
// half's triangles folded out over the square's corners.
vec2 oct_encode(vec3 n) {
    vec2 p = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    return n.z >= 0.0 ? p : (1.0 - abs(p.yx)) * oct_sign(p);
}

vec3 oct_decode(vec2 e) {
    vec3 v = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (v.z < 0.0) v.xy = (1.0 - abs(v.yx)) * oct_sign(v.xy);
    return normalize(v);
}

float power_code(float power) {
    return clamp(round(log2(1.0 + power) / POWER_LOG2_MAX * UNORM8_MAX), 0.0, UNORM8_MAX);
}

// Code 0 is power 0 exactly (blinn_phong's pow(0, 0) = 1 case).
float power_decode(float stored) {
    return exp2(round(stored * UNORM8_MAX) / UNORM8_MAX * POWER_LOG2_MAX) - 1.0;
}
#endif

// The geometry pass's colour outputs for a surface: unit view normal n, specular power,
// linear albedo, material id (geometry.py MATERIAL_ID), linear specular colour.
void gbuffer_encode(vec3 n, float power, vec3 albedo, float material, vec3 specular,
                    out vec4 out_normal, out vec4 out_albedo, out vec4 out_specular) {
#if GBUFFER_COMPACT
    vec2 code = round(oct_encode(n) * OCT_CENTRE) + OCT_CENTRE;
    out_normal = vec4(unorm_code(code.x, UNORM16_MAX), unorm_code(code.y, UNORM16_MAX), 0.0, 0.0);
    // Colours clamp to [0, 1].
    out_albedo = vec4(unorm_code(colour_code(albedo), UNORM8_MAX), unorm_code(material, UNORM8_MAX));
    out_specular = vec4(unorm_code(colour_code(specular), UNORM8_MAX),
                        unorm_code(power_code(power), UNORM8_MAX));
#else
    out_normal = vec4(n, power);
    out_albedo = vec4(albedo, material);     // ids are small integers: exact in fp16
    out_specular = vec4(specular, 1.0);
#endif
}

// The unit view-space normal at texel.
vec3 gbuffer_normal(ivec2 texel) {
#if GBUFFER_COMPACT
    vec2 code = round(texelFetch(s_normal, texel, 0).rg * UNORM16_MAX);
    return oct_decode((code - OCT_CENTRE) / OCT_CENTRE);
#else
    // fp16 storage leaves |n| off by up to ~3e-4, which (N.H)^n multiplies by n: renormalise.
    return normalize(texelFetch(s_normal, texel, 0).xyz);
#endif
}

// xyz: the unit view-space normal at texel, w: its specular power.
vec4 gbuffer_normal_power(ivec2 texel) {
#if GBUFFER_COMPACT
    return vec4(gbuffer_normal(texel), power_decode(texelFetch(s_specular, texel, 0).a));
#else
    return vec4(gbuffer_normal(texel), texelFetch(s_normal, texel, 0).w);
#endif
}

vec3 gbuffer_albedo(ivec2 texel) {
#if GBUFFER_COMPACT
    return colour_decode(texelFetch(s_albedo, texel, 0).rgb);
#else
    return texelFetch(s_albedo, texel, 0).rgb;
#endif
}

// The material id (geometry.py MATERIAL_ID), an exact integer in either layout.
float gbuffer_material(ivec2 texel) {
#if GBUFFER_COMPACT
    return round(texelFetch(s_albedo, texel, 0).a * UNORM8_MAX);
#else
    return texelFetch(s_albedo, texel, 0).a;
#endif
}

vec3 gbuffer_specular(ivec2 texel) {
#if GBUFFER_COMPACT
    return colour_decode(texelFetch(s_specular, texel, 0).rgb);
#else
    return texelFetch(s_specular, texel, 0).rgb;
#endif
}
