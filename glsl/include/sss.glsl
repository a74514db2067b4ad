// ---------------------------------------------------------------------------------------
// Depth awareness shared by the screen-space subsurface scattering kernels (Jimenez,
// Sundstedt, Gutierrez, "Screen-Space Perceptual Rendering of Human Skin", ACM TAP 2009):
// the kernel, given in metres on the skin, is stretched to pixels by the depth and its
// screen-space gradient, so it shrinks with distance and where the surface turns away,
// and each tap counts only as far as it lies on the centre's tangent plane, so nothing
// scatters across a depth discontinuity.
// ---------------------------------------------------------------------------------------
#include "view.glsl"

uniform sampler2D s_depth;    // linear view depth, 0 where nothing was hit
uniform vec2 u_pixel_size;    // view-space extent of one pixel per unit of view_scale(depth) (x, y)
uniform float u_guard;        // metres off the centre's tangent plane where a tap stops counting

// Depth at texel p, 0 (nothing hit) outside the viewport.
float sss_depth(ivec2 p) {
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, textureSize(s_depth, 0)))) return 0.0;
    return texelFetch(s_depth, p, 0).r;
}

// One-sided depth differences d - a (towards a) and b - d (towards b); the smaller one,
// so a pixel beside a silhouette keeps the slope of its own surface (taps across the
// discontinuity are rejected by sss_guard). Neighbours that hit nothing do not count.
float sss_slope1(float d, float a, float b) {
    float da = a > 0.0 ? d - a : 1e30;   // 1e30: "no such side", larger than any depth step
    float db = b > 0.0 ? b - d : 1e30;
    float s = abs(da) < abs(db) ? da : db;
    return abs(s) < 1e30 ? s : 0.0;
}

// Depth change per pixel along screen x and y at texel p of depth d.
vec2 sss_slope(ivec2 p, float d) {
    return vec2(sss_slope1(d, sss_depth(p - ivec2(1, 0)), sss_depth(p + ivec2(1, 0))),
                sss_slope1(d, sss_depth(p - ivec2(0, 1)), sss_depth(p + ivec2(0, 1))));
}

// Pixels per metre of surface along screen x and y: a pixel spans d * u_pixel_size
// across the view and `slope` in depth, so on the surface it spans their hypotenuse. This
// is the foreshortening that Jimenez' kernel width alpha / (d + beta |grad d|) bounds with
// a sum (beta = 1 in pixel units makes his form at most sqrt(2) narrower than this).
vec2 sss_pixels_per_metre(float d, vec2 slope) {
    vec2 lateral = view_scale(d) * u_pixel_size;
    return inversesqrt(lateral * lateral + slope * slope);
}

// Weight factor of a tap read bilinearly at window position pos, offset o pixels from a
// centre of depth d and slope g: each texel the bilinear footprint blends counts 1 on the
// centre's tangent plane, falling linearly to 0 at u_guard metres off it, and the tap gets
// the smallest of these, so a tap straddling a depth discontinuity is dropped rather than
// blended across it. 0 where a blended texel hit nothing or lies outside the viewport.
float sss_guard(vec2 pos, vec2 o, float d, vec2 g) {
    vec2 corner = floor(pos - 0.5);          // the footprint's lower-left texel
    vec2 f = pos - 0.5 - corner;             // bilinear weights of the upper/right texels
    float guard = 1.0;
    for (int i = 0; i < 4; ++i) {
        vec2 c = vec2(i & 1, i >> 1);
        if ((c.x == 1.0 && f.x == 0.0) || (c.y == 1.0 && f.y == 0.0)) continue;   // weight 0
        vec2 texel = corner + c;
        float t = sss_depth(ivec2(texel));
        if (!(t > 0.0)) return 0.0;
        vec2 ot = o + (texel + 0.5 - pos);   // this texel's offset from the centre
        guard = min(guard, clamp(1.0 - abs(t - (d + dot(g, ot))) / u_guard, 0.0, 1.0));
    }
    return guard;
}
