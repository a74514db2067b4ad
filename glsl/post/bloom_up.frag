// ---------------------------------------------------------------------------------------
// Bloom upsample (Jimenez, SIGGRAPH 2014, as above): a 3x3 tent over the smaller level,
// one source texel apart. Between levels it is added (by blending) onto the level above,
// so after the chain the largest level holds the sum of every level's blur; with
// COMPOSITE it is the last step, radiance + strength * sum / levels into ``post``.
// ---------------------------------------------------------------------------------------
uniform sampler2D s_source;   // the smaller level, bilinear, clamped at the edge
uniform vec2 u_size;          // destination size in pixels
#if COMPOSITE
uniform sampler2D s_hdr;
uniform float u_gain;         // strength / levels
#endif

out vec4 o_color;

vec3 tap(vec2 uv, vec2 t, float x, float y) { return texture(s_source, uv + t * vec2(x, y)).rgb; }

void main() {
    vec2 uv = gl_FragCoord.xy / u_size;
    vec2 t = 1.0 / vec2(textureSize(s_source, 0));
    vec3 c = 4.0 * tap(uv, t, 0.0, 0.0)
           + 2.0 * (tap(uv, t, 1.0, 0.0) + tap(uv, t, -1.0, 0.0) + tap(uv, t, 0.0, 1.0) + tap(uv, t, 0.0, -1.0))
           + tap(uv, t, 1.0, 1.0) + tap(uv, t, -1.0, -1.0) + tap(uv, t, 1.0, -1.0) + tap(uv, t, -1.0, 1.0);
    c /= 16.0;   // the tent's weights 1 2 1 / 2 4 2 / 1 2 1 sum to 16
#if COMPOSITE
    o_color = vec4(texelFetch(s_hdr, ivec2(gl_FragCoord.xy), 0).rgb + u_gain * c, 1.0);
#else
    o_color = vec4(c, 1.0);
#endif
}
