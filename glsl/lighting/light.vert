// Light pass, per light: world-space ellipsoid to view space. One vertex per light.
#include "light_volume.glsl"

uniform mat4 u_view;

in vec3 in_center;
in vec3 in_axis_x;   // columns of R * diag(r): the ellipsoid's semi-axes in world space
in vec3 in_axis_y;
in vec3 in_axis_z;
in vec3 in_color;    // colour * intensity
in vec2 in_cone;     // a spot's (cos inner, cos outer), else NO_CONE (its axis: in_axis_z)
#if SHADOWS
in vec2 in_shadow;   // first array layer of the light's cube map, its extent
out vec2 v_shadow;
#endif

out vec3 v_center;
out mat3 v_axes;     // semi-axes in view space (unit sphere -> view)
out mat3 v_to_unit;  // its inverse (view offset -> unit sphere)
out vec3 v_color;
out vec2 v_cone;

void main() {
    v_center = (u_view * vec4(in_center, 1.0)).xyz;
    v_axes = mat3(u_view) * mat3(in_axis_x, in_axis_y, in_axis_z);
    v_to_unit = unit_map(v_axes);
    cull_unrepresentable(v_center, v_axes, v_to_unit);
    v_color = in_color;
    v_cone = in_cone;
#if SHADOWS
    v_shadow = in_shadow;
#endif
}
