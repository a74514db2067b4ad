// Forward-lit geometry (blended objects): world position relative to the eye, world normal.
uniform mat4 u_model;
uniform mat3 u_normal_matrix;   // inverse transpose of u_model's 3x3
uniform mat4 u_view_proj;
uniform vec3 u_eye;

in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
in vec3 in_color;

out vec3 v_position;   // world position minus the eye: the shading model's V is -p
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_color;

void main() {
    vec4 world = u_model * vec4(in_position, 1.0);
    v_position = world.xyz - u_eye;
    v_normal = u_normal_matrix * in_normal;
    v_uv = in_texcoord_0;
    v_color = in_color;
    gl_Position = u_view_proj * world;
}
