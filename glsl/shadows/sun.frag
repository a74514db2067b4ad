// Cascade texel: depth along the light over the scene's range; the nearest occluder wins by
// MIN blending, as in the cube maps (distance.frag).
in float v_depth;
out float o_distance;
void main() {
    o_distance = clamp(v_depth, 0.0, 1.0);
}
