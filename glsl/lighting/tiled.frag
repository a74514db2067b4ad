// ---------------------------------------------------------------------------------------
// Tiled light pass (light_bounds=tiled, rawk/stages/tiled.py): the light buffer of
// light.frag in one full-screen pass. Each pixel loops over the lights whose screen box
// touches its tile (a bit mask per tile) and sums in fp32 registers:
//   RGB = sum Att N.L C,  A = sum lum(Att N.L (N.H)^n C)   (with SPECULAR_RGB also the RGB sum)
// More lights than one uniform block holds take one pass per block, summed by blending.
// ---------------------------------------------------------------------------------------
#include "lighting.glsl"
#include "view.glsl"
#include "gbuffer.glsl"

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit
layout(std140) uniform Lights {   // BLOCK_LIGHTS lights from mask word u_first_word on
    // (centre, r), (to_unit col 0, g), (col 1, b), (col 2, 0); with LIGHT_VEC4S 5 also
    // (cos inner, cos outer, 0, 0): the cone (tiled.py)
    vec4 u_lights[LIGHT_VEC4S * BLOCK_LIGHTS];
};
uniform usampler2D s_masks;   // R32UI: word w of tile (x, y) at (x, y + w * u_tiles.y)
uniform ivec2 u_tiles;        // tile grid
uniform int u_first_word;     // this pass's mask words: [u_first_word, u_first_word + u_words)
uniform int u_words;
uniform int u_range_word;     // the word holding each tile's nonzero word range (tiled.py)
uniform int u_tile;           // tile size, pixels
uniform vec2 u_viewport;      // pixels

layout(location = 0) out vec4 o_light;
#if SPECULAR_RGB
layout(location = 1) out vec4 o_specular;
#endif

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    o_light = vec4(0.0);
#if SPECULAR_RGB
    o_specular = vec4(0.0);
#endif
    float depth = texelFetch(s_depth, texel, 0).r;
    if (!(depth > 0.0)) return;                  // written, not discarded: no clear needed
    vec4 np = gbuffer_normal_power(texel);   // unit normal, power
    vec2 ndc = gl_FragCoord.xy / u_viewport * 2.0 - 1.0;
    vec3 p = view_position(ndc, depth);
    vec3 n = np.xyz;
    ivec2 tile = texel / u_tile;
    uint range = texelFetch(s_masks, ivec2(tile.x, tile.y + u_range_word * u_tiles.y), 0).r;
    int lo = max(int(range & 0xffffu), u_first_word);
    int hi = min(int(range >> 16u), u_first_word + u_words);
    for (int word = lo; word < hi; ++word) {
        int w = word - u_first_word;
        uint bits = texelFetch(s_masks, ivec2(tile.x, tile.y + word * u_tiles.y), 0).r;
        while (bits != 0u) {
            uint low = bits & (~bits + 1u);      // lowest set bit (GLSL 3.30 has no findLSB)
            bits ^= low;
            int i = w * 32 + int(log2(float(low)) + 0.5);   // powers of two are exact in fp32
#if COUNT_PIXELS
            o_light.r += 1.0;                    // measurement: lights visited by this pixel
            continue;
#endif
            int b = LIGHT_VEC4S * i;
            vec4 l0 = u_lights[b], l1 = u_lights[b + 1], l2 = u_lights[b + 2];
            mat3 to_unit = mat3(l1.xyz, l2.xyz, u_lights[b + 3].xyz);
#if LIGHT_VEC4S > 4
            vec2 cone = u_lights[b + 4].xy;
#else
            vec2 cone = NO_CONE;
#endif
            LightTerms t;
            if (!light_terms(p, n, np.w, l0.xyz, to_unit, cone, t)) continue;
            vec3 diffuse = t.diffuse * vec3(l0.w, l1.w, l2.w);
            o_light += vec4(diffuse, lum(diffuse * t.specular));
#if SPECULAR_RGB
            o_specular.rgb += diffuse * t.specular;
#endif
        }
    }
}
