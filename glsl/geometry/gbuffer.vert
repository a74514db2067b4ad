// Geometry pass: view-space position and normal for the G-buffer.
uniform mat4 u_model_view;
uniform mat3 u_normal_matrix;  // inverse transpose of u_model_view's 3x3, from the CPU
uniform mat4 u_proj;

in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
in vec3 in_color;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_color;

void main() {
    vec4 p = u_model_view * vec4(in_position, 1.0);
    v_position = p.xyz;
    v_normal = u_normal_matrix * in_normal;
    v_uv = in_texcoord_0;
    v_color = in_color;
    gl_Position = u_proj * p;
}
