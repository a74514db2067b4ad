// A cascade of a directional light's shadow map (rawk/stages/sun.py): an orthographic
// projection along the light; the depth along it over the scene's range, in [0, 1].
uniform mat4 u_model;
uniform mat4 u_cascade;   // world -> the cascade's clip space
in vec3 in_position;
out float v_depth;
void main() {
    gl_Position = u_cascade * (u_model * vec4(in_position, 1.0));
    v_depth = gl_Position.z * 0.5 + 0.5;
}
