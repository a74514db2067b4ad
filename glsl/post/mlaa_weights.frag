// ---------------------------------------------------------------------------------------
// MLAA, pass 2 of 3: blend weights from the shapes of the edges (Reshetov 2009, section
// 2.2; Jimenez et al. 2011). For this pixel's lower and left edges: walk along the edge to
// both ends of its straight run; at each end a crossing edge on this pixel's side or on
// the other side makes the run's end the midpoint (+-1/2) of that crossing edge. The
// silhouette is rebuilt as lines through those points: with crossings at both ends, each
// end's line reaches the run's middle (Z shapes become one straight line, U shapes a
// wedge); with one, the line spans the run (L shapes). The area between the edge and the
// line over each of the two pixels is the share of the other side's colour it takes
// (computed exactly here where Jimenez et al. look it up in a precomputed texture).
// Output: rg = (this pixel, the one below) for the lower edge; ba = (this, left) for the
// left edge.
// ---------------------------------------------------------------------------------------
uniform sampler2D s_edges;    // r: left edge, g: lower edge

// The search stops this many pixels either way; a run that goes on is taken to end there
// without a crossing, so edges flatter than about 1/32 are blended less than they should.
const int MAX_SEARCH = 32;

out vec4 o_weights;

bool edge(ivec2 p, int channel) {
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, textureSize(s_edges, 0)))) return false;
    return texelFetch(s_edges, p, 0)[channel] > 0.5;
}

// Integral over the pixel [0, 1] of max(0, h) along the segment (t0, h0) - (t1, h1).
float area(float t0, float h0, float t1, float h1) {
    float lo = max(0.0, t0), hi = min(1.0, t1);
    if (!(hi > lo)) return 0.0;
    float ha = mix(h0, h1, (lo - t0) / (t1 - t0));
    float hb = mix(h0, h1, (hi - t0) / (t1 - t0));
    if (ha >= 0.0 && hb >= 0.0) return 0.5 * (ha + hb) * (hi - lo);
    if (ha <= 0.0 && hb <= 0.0) return 0.0;
    float up = max(ha, hb), down = min(ha, hb);
    return 0.5 * up * up / (up - down) * (hi - lo);   // the triangle above zero
}

// Height of the rebuilt silhouette at an end: +1/2 towards p if the crossing edge is in
// p's row (or column), -1/2 if in the other pixel's, 0 if in both or neither.
float end_height(bool on_p, bool on_other) {
    return on_p == on_other ? 0.0 : (on_p ? 0.5 : -0.5);
}

// The edge between p and p + across runs along t and is marked in `run`; crossing edges at
// its ends are marked in `cross`. Returns (share p takes of the other pixel, and v.v.).
vec2 weights(ivec2 p, ivec2 t, ivec2 across, int run, int cross) {
    int l = 0, r = 0;
    while (l < MAX_SEARCH && edge(p - (l + 1) * t, run)) ++l;
    while (r < MAX_SEARCH && edge(p + (r + 1) * t, run)) ++r;
    // The run spans [-l, r + 1] in pixels along t, p at [0, 1].
    float hl = l < MAX_SEARCH ? end_height(edge(p - l * t, cross), edge(p - l * t + across, cross)) : 0.0;
    float hr = r < MAX_SEARCH ? end_height(edge(p + (r + 1) * t, cross), edge(p + (r + 1) * t + across, cross)) : 0.0;
    float a = -float(l), b = float(r + 1), mid = 0.5 * (a + b);
    if (hl != 0.0 && hr != 0.0) {
        return vec2(area(a, hl, mid, 0.0) + area(mid, 0.0, b, hr),
                    area(a, -hl, mid, 0.0) + area(mid, 0.0, b, -hr));
    }
    return vec2(area(a, hl, b, hr), area(a, -hl, b, -hr));
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 e = texelFetch(s_edges, p, 0).rg;
    o_weights = vec4(0.0);
    // Lower edge: runs along x, crossings are left edges (channel 0) of the two rows.
    if (e.g > 0.5) o_weights.rg = weights(p, ivec2(1, 0), ivec2(0, -1), 1, 0);
    // Left edge: runs along y, crossings are lower edges (channel 1) of the two columns.
    if (e.r > 0.5) o_weights.ba = weights(p, ivec2(0, 1), ivec2(-1, 0), 0, 1);
}
