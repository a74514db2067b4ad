// ---------------------------------------------------------------------------------------
// FXAA (T. Lottes, "FXAA", NVIDIA white paper, 2009; the "quality" variant of FXAA 3.11):
// where the local luma contrast is high, find whether the edge runs horizontally or
// vertically and on which side of the pixel it lies, walk along it both ways until the
// luma along the edge leaves the edge's average, and blend the pixel towards its neighbour
// across the edge by how near the nearer end of the edge is (0.5 at an end, 0 in the
// middle of a long edge); a sub-pixel term blends thin features by their contrast against
// the 3x3 average. Written from the white paper's description; the thresholds are its
// documented defaults.
// ---------------------------------------------------------------------------------------
#include "aa.glsl"

// Local contrast below max(EDGE_MIN, EDGE_REL * brightest) is left alone: 1/8 is Lottes'
// "high quality" relative threshold, 1/16 his absolute floor that skips dark noise.
const float EDGE_REL = 0.125;
const float EDGE_MIN = 0.0625;
// Share of the sub-pixel blend (Lottes' default 0.75: softer than 0.5, keeps detail vs 1).
const float SUBPIX = 0.75;
// Edge search: 12 samples a side at growing steps (as Lottes' quality presets grow them),
// reaching 26 pixels: edges flatter than 1/26 are treated as ending there.
const int SEARCH = 12;
const float STEPS[SEARCH] = float[](1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0);

out vec4 o_color;

// Mean luma of the two pixels at p and p + n, t * k pixels along the edge (k whole).
float edge_luma(ivec2 p, ivec2 n, ivec2 t, float k) {
    ivec2 q = p + t * int(k);
    return 0.5 * (aa_luma(q) + aa_luma(q + n));
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 centre = aa_color(p);
    float m = lum(centre);
    float n = aa_luma(p + ivec2(0, 1)), s = aa_luma(p - ivec2(0, 1));
    float e = aa_luma(p + ivec2(1, 0)), w = aa_luma(p - ivec2(1, 0));
    float hi = max(m, max(max(n, s), max(e, w)));
    float lo = min(m, min(min(n, s), min(e, w)));
    float range = hi - lo;
    if (range < max(EDGE_MIN, hi * EDGE_REL)) {
        o_color = vec4(centre, 1.0);
        return;
    }
    float ne = aa_luma(p + ivec2(1, 1)), nw = aa_luma(p + ivec2(-1, 1));
    float se = aa_luma(p + ivec2(1, -1)), sw = aa_luma(p + ivec2(-1, -1));
    // Second differences across rows (a horizontal edge) and across columns (vertical).
    float across_rows = 2.0 * abs(n + s - 2.0 * m) + abs(nw + sw - 2.0 * w) + abs(ne + se - 2.0 * e);
    float across_cols = 2.0 * abs(e + w - 2.0 * m) + abs(ne + nw - 2.0 * n) + abs(se + sw - 2.0 * s);
    bool horizontal = across_rows >= across_cols;
    ivec2 t = horizontal ? ivec2(1, 0) : ivec2(0, 1);       // along the edge
    ivec2 nrm = horizontal ? ivec2(0, 1) : ivec2(1, 0);     // across it, towards l_pos
    float l_neg = horizontal ? s : w, l_pos = horizontal ? n : e;
    bool negative = abs(l_neg - m) >= abs(l_pos - m);       // the edge is on the steeper side
    if (negative) nrm = -nrm;
    float other = negative ? l_neg : l_pos;
    float gradient = 0.25 * max(abs(l_neg - m), abs(l_pos - m));   // Lottes' end test: 1/4
    float average = 0.5 * (m + other);

    float dist_neg = 0.0, dist_pos = 0.0, end_neg = 0.0, end_pos = 0.0;
    bool done_neg = false, done_pos = false;
    for (int i = 0; i < SEARCH && !(done_neg && done_pos); ++i) {
        if (!done_neg) {
            dist_neg += STEPS[i];
            end_neg = edge_luma(p, nrm, -t, dist_neg) - average;
            done_neg = abs(end_neg) >= gradient;
        }
        if (!done_pos) {
            dist_pos += STEPS[i];
            end_pos = edge_luma(p, nrm, t, dist_pos) - average;
            done_pos = abs(end_pos) >= gradient;
        }
    }
    // The edge ends where the luma along it crosses to the centre's side of the average;
    // an end that does not is a different feature, and the pixel is not moved.
    bool nearer_neg = dist_neg < dist_pos;
    float end = nearer_neg ? end_neg : end_pos;
    bool good = (end < 0.0) != (m < average);
    float edge_offset = good ? 0.5 - min(dist_neg, dist_pos) / (dist_neg + dist_pos) : 0.0;

    float full = (2.0 * (n + s + e + w) + ne + nw + se + sw) / 12.0;   // 3x3 tent mean
    float sub = clamp(abs(full - m) / range, 0.0, 1.0);
    sub = (-2.0 * sub + 3.0) * sub * sub;                               // smoothstep
    float offset = max(edge_offset, sub * sub * SUBPIX);

    vec3 lin = mix(srgb_decode(centre), srgb_decode(aa_color(p + nrm)), offset);
    o_color = vec4(srgb_encode(lin), 1.0);
}
