// ---------------------------------------------------------------------------------------
// Vertex-shader projection for the cube shadow map (Engel 2011, the variant for GPUs whose
// geometry shader is slow): the three axis projections are one light-relative vector, and
// the clip z of the positive and the negative faces ("the extra z") is computed here, so
// the geometry shader only unpacks faces by sign flips and culls.
// ---------------------------------------------------------------------------------------
uniform mat4 u_model;
uniform vec3 u_center;
uniform float u_near;
uniform float u_extent;
in vec3 in_position;
out vec3 v_l;       // light-relative position: ma of +X/+Y/+Z is v_l.x/y/z
out vec3 v_zpos;    // clip z for the positive faces, per axis
out vec3 v_zneg;    // ... and for the negative ones (ma = -v_l)
void main() {
    v_l = (u_model * vec4(in_position, 1.0)).xyz - u_center;
    float a = (u_extent + u_near) / (u_extent - u_near);
    float b = 2.0 * u_extent * u_near / (u_extent - u_near);
    v_zpos = a * v_l - b;
    v_zneg = -a * v_l - b;
}
