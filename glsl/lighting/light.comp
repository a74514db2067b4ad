// ---------------------------------------------------------------------------------------
// Compute light pass (light_bounds=compute, rawk/stages/compute.py): tiled deferred
// lighting with the lists built on the GPU (Lauritzen, "Deferred Rendering for Current and
// Future Rendering Pipelines", SIGGRAPH 2010; Andersson, "DirectX 11 Rendering in
// Battlefield 3", GDC 2011; Olsson & Assarsson, "Tiled Shading", JGT 2011). One work group
// is one TILE x TILE tile of the light buffer:
//   1. the tile's depth range: min/max of its pixels' linear depth, in shared memory;
//   2. per chunk of CHUNK lights, every invocation tests some of the chunk's ellipsoids
//      against the tile's frustum (four side planes through the eye, the depth range) and
//      sets their bits in a shared mask, which is compacted into a shared list of the
//      lights' data in light order (a chunk's list holds all of it: it cannot overflow);
//   3. each pixel sums the chunk's listed lights in fp32 registers with light.frag's model,
//   and the sums are stored once (imageStore): the light buffer light.frag's blending builds,
//   RGB = sum Att N.L C,  A = sum lum(Att N.L (N.H)^n C)   (with SPECULAR_RGB also the RGB sum)
// in the same order (light order), so with rgba32f the two agree to fp32 rounding.
// With ACCUMULATE the sums are added to the buffer's contents (later shadow batches).
// ---------------------------------------------------------------------------------------
// Every invocation of a group reads the same list: saying so (readFirstInvocationARB) lets
// a SIMD compiler load each listed light once per group of lanes instead of once per lane
// (llvmpipe: 2-3x the pass). Without GL_ARB_shader_ballot the value is used as it is.
#extension GL_ARB_shader_ballot : enable
#ifdef GL_ARB_shader_ballot
#define GROUP_UNIFORM(x) readFirstInvocationARB(x)
#else
#define GROUP_UNIFORM(x) (x)
#endif
#include "lighting.glsl"
#include "view.glsl"
#include "gbuffer.glsl"
#if SHADOWS
#include "shadow.glsl"
uniform mat3 u_view_to_world;   // rotation part of the inverse view matrix
#endif

layout(local_size_x = TILE, local_size_y = TILE) in;

// Seven vec4 a light (light_list.vert): (centre, r), (to_unit col 0, g), (col 1, b),
// (col 2, shadow layer or -1), (semi-axis 0, shadow extent), (semi-axis 1, cos inner),
// (semi-axis 2, cos outer): a spot's cone, NO_CONE for other lights.
layout(std430, binding = 0) readonly buffer Lights {
    vec4 u_lights[];
};
uniform int u_first;          // this dispatch shades lights [u_first, u_first + u_count)
uniform int u_count;

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit
uniform ivec2 u_size;         // viewport, pixels
uniform vec2 u_viewport;      // the same, as floats

#if ACCUMULATE
layout(IMAGE_FORMAT, binding = 0) uniform image2D i_light;
#if SPECULAR_RGB
layout(IMAGE_FORMAT, binding = 1) uniform image2D i_specular;
#endif
#else
layout(IMAGE_FORMAT, binding = 0) writeonly uniform image2D i_light;
#if SPECULAR_RGB
layout(IMAGE_FORMAT, binding = 1) writeonly uniform image2D i_specular;
#endif
#endif

const uint THREADS = uint(TILE * TILE);
const uint WORDS = uint(CHUNK / 32);   // mask words of one chunk (Python keeps it <= THREADS)

shared uint tile_zmin;          // float bits of the tile's depth range: positive floats
shared uint tile_zmax;          // order as their bits do, so uint atomics reduce them
shared uint tile_mask[WORDS];   // bit j: light u_first + chunk + j reaches the tile
shared uint tile_base[WORDS];   // list position of each word's first set bit
shared uint tile_count;         // lights listed this chunk
shared vec4 tile_lights[4 * CHUNK];   // their first four vec4 (centre, to_unit, colour, layer)
shared vec2 tile_cone[CHUNK];
#if SHADOWS
shared float tile_extent[CHUNK];
#endif

// Culling margin: the plane, support and depth terms are each a few fp32 roundings off; a
// light kept by the margin costs only its tests per pixel, one dropped would lose light.
const float MARGIN = 1e-4;

// Whether the ellipsoid (centre c, semi-axes a) can reach a surface of this tile: for a
// plane dot(m, p) + w = 0, its farthest point lies at dot(m, c) + w + |A^T m|. The tile's
// side planes keep view points whose (x, y) lie in [kmin, kmax] times view_scale(depth):
// planes through the eye for a perspective view, parallel to the view axis for parallel rays.
bool reaches(vec3 c, mat3 a, vec2 kmin, vec2 kmax, float zmin, float zmax) {
    float persp = 1.0 - u_orthographic, ortho = u_orthographic;
    vec4 planes[4] = vec4[](vec4(1.0, 0.0, kmin.x * persp, -kmin.x * ortho),
                            vec4(-1.0, 0.0, -kmax.x * persp, kmax.x * ortho),
                            vec4(0.0, 1.0, kmin.y * persp, -kmin.y * ortho),
                            vec4(0.0, -1.0, -kmax.y * persp, kmax.y * ortho));
    for (int k = 0; k < 4; ++k) {
        vec3 m = planes[k].xyz;
        float reach = length(m * a);              // |A^T m|
        float s = dot(m, c) + planes[k].w;
        if (s + reach * (1.0 + MARGIN) < -MARGIN * (abs(dot(m, c)) + abs(planes[k].w)))
            return false;
    }
    float rz = length(vec3(a[0].z, a[1].z, a[2].z));   // half extent along view z
    float slack = MARGIN * (abs(c.z) + rz);
    return c.z - rz <= -zmin + slack && c.z + rz >= -zmax - slack;
}

// A spot lights only the sector of its sphere (radius r) inside its cone (half-angle t about
// semi-axis 2): the smallest sphere round that sector, as the light's scaled about a point of
// its axis. Under 45 degrees it passes through the apex and the rim (centre r / (2 cos t) up
// the axis, that radius); from 45 on it is the rim's own (centre r cos t, radius r sin t).
void cone_sphere(inout vec3 c, inout mat3 a, float cos_outer) {
    bool narrow = cos_outer > 0.70710678;
    float up = narrow ? 0.5 / cos_outer : cos_outer;
    c += up * a[2];
    a *= narrow ? up : sqrt(max(1.0 - cos_outer * cos_outer, 0.0));
}

void main() {
    ivec2 texel = ivec2(gl_GlobalInvocationID.xy);
    bool inside = all(lessThan(texel, u_size));
    uint local = gl_LocalInvocationIndex;
    if (local == 0u) {
        tile_zmin = 0xffffffffu;
        tile_zmax = 0u;
    }
    barrier();
    float depth = inside ? texelFetch(s_depth, texel, 0).r : 0.0;
    bool hit = depth > 0.0;                      // also false for NaN
    if (hit) {
        atomicMin(tile_zmin, floatBitsToUint(depth));
        atomicMax(tile_zmax, floatBitsToUint(depth));
    }
    barrier();
    vec4 sum = vec4(0.0);
#if SPECULAR_RGB
    vec3 spec = vec3(0.0);
#endif
#if ACCUMULATE
    // Onto the buffer's contents first, as blending adds each light to them in turn.
    if (inside) {
        sum = imageLoad(i_light, texel);
#if SPECULAR_RGB
        spec = imageLoad(i_specular, texel).rgb;
#endif
    }
#endif
    if (tile_zmax != 0u) {                       // the same for the whole group: barriers stay uniform
        float zmin = uintBitsToFloat(tile_zmin), zmax = uintBitsToFloat(tile_zmax);
        // The tile's side planes at its pixel edges, as view.glsl's (x, y) / view_scale(depth).
        vec2 lo = vec2(gl_WorkGroupID.xy * uint(TILE));
        vec2 hi = min(lo + float(TILE), u_viewport);
        vec2 k0 = (lo / u_viewport * 2.0 - 1.0) * u_unproject.xy + u_unproject.zw;
        vec2 k1 = (hi / u_viewport * 2.0 - 1.0) * u_unproject.xy + u_unproject.zw;
        vec2 kmin = min(k0, k1), kmax = max(k0, k1);   // u_unproject.y < 0 (the flipped projection)

        vec4 np = hit ? gbuffer_normal_power(texel) : vec4(0.0, 0.0, 1.0, 0.0);   // unit normal, power
        vec2 ndc = (vec2(texel) + 0.5) / u_viewport * 2.0 - 1.0;   // gl_FragCoord.xy of light.frag
        vec3 p = view_position(ndc, depth);
        vec3 n = np.xyz;
        for (int chunk = 0; chunk < u_count; chunk += CHUNK) {
            if (local < WORDS) tile_mask[local] = 0u;
            barrier();
            for (uint j = local; j < uint(CHUNK); j += THREADS) {
                int i = chunk + int(j);
                if (i >= u_count) break;
                int b = 7 * (u_first + i);
                vec3 c = u_lights[b].xyz;
                mat3 a = mat3(u_lights[b + 4].xyz, u_lights[b + 5].xyz, u_lights[b + 6].xyz);
                if (u_lights[b + 6].w > -1.0) cone_sphere(c, a, u_lights[b + 6].w);
                if (reaches(c, a, kmin, kmax, zmin, zmax))
                    atomicOr(tile_mask[j >> 5u], 1u << (j & 31u));
            }
            barrier();
            if (local == 0u) {                   // list position of each mask word's first light
                uint total = 0u;
                for (uint w = 0u; w < WORDS; ++w) {
                    tile_base[w] = total;
                    total += uint(bitCount(tile_mask[w]));
                }
                tile_count = total;
            }
            barrier();
            // The listed lights' shading terms into shared memory, in light order: every pixel
            // reads each of them, and storage-buffer loads cost more than the lighting on llvmpipe.
            for (uint j = local; j < uint(CHUNK); j += THREADS) {
                uint word = tile_mask[j >> 5u], bit = 1u << (j & 31u);
                if ((word & bit) == 0u) continue;
                uint slot = tile_base[j >> 5u] + uint(bitCount(word & (bit - 1u)));
                int b = 7 * (u_first + chunk + int(j));
                for (int k = 0; k < 4; ++k) tile_lights[4u * slot + uint(k)] = u_lights[b + k];
                tile_cone[slot] = vec2(u_lights[b + 5].w, u_lights[b + 6].w);
#if SHADOWS
                tile_extent[slot] = u_lights[b + 4].w;
#endif
            }
            barrier();
            uint count = GROUP_UNIFORM(tile_count);
            for (uint k = 0u; k < count; ++k) {
                vec4 l0 = tile_lights[4u * k], l1 = tile_lights[4u * k + 1u];
                vec4 l2 = tile_lights[4u * k + 2u], l3 = tile_lights[4u * k + 3u];
                LightTerms t;
                if (!hit || !light_terms(p, n, np.w, l0.xyz, mat3(l1.xyz, l2.xyz, l3.xyz), tile_cone[k], t))
                    continue;
                float vis = 1.0;
#if SHADOWS
                if (l3.w >= 0.0) {
                    vec3 l_world = u_view_to_world * shadow_offset(p - l0.xyz, n);
                    vis = shadow_visibility(l_world, length(l_world) / tile_extent[k], int(l3.w));
                    if (vis <= 0.0) continue;        // light.frag discards: adds nothing
                }
#endif
                vec3 diffuse = vis * t.diffuse * vec3(l0.w, l1.w, l2.w);
                sum += vec4(diffuse, lum(diffuse * t.specular));
#if SPECULAR_RGB
                spec += diffuse * t.specular;
#endif
            }
            barrier();                           // the list is read before the next chunk's
        }
    }
    if (!inside) return;
    imageStore(i_light, texel, sum);
#if SPECULAR_RGB
    imageStore(i_specular, texel, vec4(spec, 0.0));
#endif
}
