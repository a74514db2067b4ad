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

// The same sub-pixel offset moves every varying: with o the pixel centre's offset in pixels
// from the point they were evaluated at, a varying's value at the centre, to first order
// (call in uniform control flow, before any discard: it takes screen derivatives).
vec3 at_centre(vec3 v, vec2 o) { return v + o.x * dFdx(v) + o.y * dFdy(v); }
float at_centre(float v, vec2 o) { return v + o.x * dFdx(v) + o.y * dFdy(v); }

// That offset o: p, the interpolated view position, projected back to the screen.
vec2 centre_offset(vec3 p) {
    vec2 ndc = (p.xy / view_scale(-p.z) - u_unproject.zw) / u_unproject.xy;
    return gl_FragCoord.xy - (ndc * 0.5 + 0.5) * u_viewport;
}

float surface_depth(vec3 p) {
    float interpolated = -p.z;
    vec3 face = cross(dFdx(p), dFdy(p));
    vec2 k = (gl_FragCoord.xy / u_viewport * 2.0 - 1.0) * u_unproject.xy + u_unproject.zw;
    bool parallel = u_orthographic > 0.5;
    vec3 origin = parallel ? vec3(k, 0.0) : vec3(0.0);
    vec3 dir = parallel ? vec3(0.0, 0.0, -1.0) : vec3(k, -1.0);   // dir.z = -1: t is the depth
    float along = dot(face, dir);
    float depth = dot(face, p - origin) / along;
    // A ray grazing the plane (cos < 1e-4), derivatives of nothing, or a plane met far from
    // the interpolated point (farther than NVIDIA's 3e-3 near the horizon): the interpolated
    // depth stands.
    bool usable = abs(along) > 1e-4 * length(face) * length(dir)
               && abs(depth - interpolated) <= 2e-2 * interpolated;
    return usable ? depth : interpolated;
}
