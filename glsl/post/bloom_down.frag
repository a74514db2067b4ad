// ---------------------------------------------------------------------------------------
// Bloom downsample, 13 bilinear taps (Jimenez, "Next Generation Post Processing in Call of
// Duty: Advanced Warfare", SIGGRAPH 2014 course): five overlapping 2x2-texel boxes of the
// source, the centre box weighted 1/2 and the four corner boxes 1/8 each, so a halving
// does not alias the way a single 2x2 box does. Offsets are in source texels from the
// destination pixel's centre, which lies on a source texel corner.
// ---------------------------------------------------------------------------------------
uniform sampler2D s_source;   // bilinear, clamped at the edge
uniform vec2 u_size;          // destination size in pixels

out vec4 o_color;

vec3 tap(vec2 uv, vec2 t, float x, float y) { return texture(s_source, uv + t * vec2(x, y)).rgb; }

void main() {
    vec2 uv = gl_FragCoord.xy / u_size;
    vec2 t = 1.0 / vec2(textureSize(s_source, 0));
    vec3 inner = tap(uv, t, -1.0, -1.0) + tap(uv, t, 1.0, -1.0) + tap(uv, t, -1.0, 1.0) + tap(uv, t, 1.0, 1.0);
    vec3 edges = tap(uv, t, 0.0, -2.0) + tap(uv, t, -2.0, 0.0) + tap(uv, t, 2.0, 0.0) + tap(uv, t, 0.0, 2.0);
    vec3 corners = tap(uv, t, -2.0, -2.0) + tap(uv, t, 2.0, -2.0) + tap(uv, t, -2.0, 2.0) + tap(uv, t, 2.0, 2.0);
    // The centre box: 1/2 over its 4 taps. Each corner box: 1/8 over its 4 taps, which
    // share the centre tap (all 4 boxes), the edge taps (2 boxes each), a corner (1 box).
    o_color = vec4(0.125 * inner + 0.125 * tap(uv, t, 0.0, 0.0) + 0.0625 * edges + 0.03125 * corners, 1.0);
}
