// Six-pass baseline: one draw per cube face, no geometry shader; the face's layer is
// attached to the framebuffer and the rasteriser culls back faces.
#include "cube_faces.glsl"
uniform mat4 u_model;
uniform vec3 u_center;
uniform float u_near;
uniform float u_extent;
uniform int u_face;
in vec3 in_position;
out vec3 g_l;
void main() {
    g_l = (u_model * vec4(in_position, 1.0)).xyz - u_center;
    gl_Position = face_clip(CUBE_FACE[u_face] * g_l, u_near, u_extent);
}
