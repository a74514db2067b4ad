// ---------------------------------------------------------------------------------------
// Linear view depth of the surface seen at a fragment's pixel centre: where the pixel's
// exact ray (view.glsl) meets the plane of the triangle being drawn.
// Rasterisers interpolate attributes from vertices snapped to their sub-pixel grid, so
// 1/gl_FragCoord.w and every varying are those of a point a fraction of a pixel away
// (NVIDIA: 1e-4 of the depth on a tilted plane, 3e-3 near the horizon; docs/NUMERICS.md).
// That point still lies in the triangle's plane, and the plane's normal from its screen
// derivatives is close enough: its error enters times that sub-pixel offset only.
// ---------------------------------------------------------------------------------------
#include "view.glsl"

uniform vec2 u_viewport;      // pixels

// The varyings at the pixel centre. Each varying is an affine function of the position on
// the triangle's plane, so with p the interpolated position and q the pixel ray's hit (the
// same space), q - p = a dFdx(p) + b dFdy(p) gives v(q) = v(p) + a dFdx(v) + b dFdy(v),
// exactly: screen differences of affine functions, however far off the rasteriser's point
// was. plane_steps() is (a, b), by least squares (0 for a degenerate quad); call both in
// uniform control flow, before any discard: they take screen derivatives.
vec2 plane_steps(vec3 p, vec3 q) {
    vec3 dx = dFdx(p), dy = dFdy(p), d = q - p;
    float xx = dot(dx, dx), xy = dot(dx, dy), yy = dot(dy, dy);
    float det = xx * yy - xy * xy;
    if (!(det > 1e-6 * xx * yy)) return vec2(0.0);
    return vec2(yy * dot(dx, d) - xy * dot(dy, d), xx * dot(dy, d) - xy * dot(dx, d)) / det;
}
vec3 at_centre(vec3 v, vec2 ab) { return v + ab.x * dFdx(v) + ab.y * dFdy(v); }

// The pixel ray's point at view depth `depth` (view space).
vec3 pixel_point(float depth) {
    return view_position(gl_FragCoord.xy / u_viewport * 2.0 - 1.0, depth);
}

float surface_depth(vec3 p) {
    float interpolated = -p.z;
    vec3 face = cross(dFdx(p), dFdy(p));
    // The pixel's ray: its points at depth 0 and 1 (dir.z = -1, so t is the depth).
    vec3 origin = pixel_point(0.0);
    vec3 dir = pixel_point(1.0) - origin;
    float along = dot(face, dir);
    float depth = dot(face, p - origin) / along;
    // A ray grazing the plane (cos < 1e-4), derivatives of nothing, or a plane met far from
    // the interpolated point (farther than NVIDIA's 3e-3 near the horizon): the interpolated
    // depth stands.
    bool usable = abs(along) > 1e-4 * length(face) * length(dir)
               && abs(depth - interpolated) <= 2e-2 * interpolated;
    return usable ? depth : interpolated;
}
