// ---------------------------------------------------------------------------------------
// MLAA, pass 1 of 3: edges (Reshetov, "Morphological Antialiasing", HPG 2009; the GPU
// formulation of Jimenez, Masia, Echevarria, Navarro, Gutierrez, "Practical Morphological
// Antialiasing", GPU Pro 2, 2011). r: an edge between this pixel and its left neighbour,
// g: between it and the one below; an edge is a luma step of more than 0.1, Jimenez et
// al.'s threshold on the display colour.
// ---------------------------------------------------------------------------------------
#include "aa.glsl"

const float THRESHOLD = 0.1;

out vec4 o_edges;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    float m = aa_luma(p);
    float left = p.x > 0 && abs(m - aa_luma(p - ivec2(1, 0))) > THRESHOLD ? 1.0 : 0.0;
    float below = p.y > 0 && abs(m - aa_luma(p - ivec2(0, 1))) > THRESHOLD ? 1.0 : 0.0;
    o_edges = vec4(left, below, 0.0, 0.0);
}
