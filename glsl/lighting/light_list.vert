// ---------------------------------------------------------------------------------------
// The compute light pass's light list (light_bounds=compute, rawk/stages/compute.py): one
// vertex per light, captured by transform feedback into a storage buffer, nothing drawn.
// The same view-space centre, semi-axes and unit-sphere map light.vert hands the box path,
// so both paths shade with identical per-light values. Seven vec4 a light:
//   (centre, colour r), (to_unit col 0, colour g), (col 1, colour b), (col 2, shadow layer),
//   (semi-axis 0, shadow extent), (semi-axis 1, cos inner), (semi-axis 2, cos outer)
// with shadow layer -1 for a light without a cube map and the cone NO_CONE but for spots.
// ---------------------------------------------------------------------------------------
#include "light_volume.glsl"

uniform mat4 u_view;

in vec3 in_center;
in vec3 in_axis_x;   // columns of R * diag(r): the ellipsoid's semi-axes in world space
in vec3 in_axis_y;
in vec3 in_axis_z;
in vec3 in_color;    // colour * intensity
in vec2 in_cone;     // a spot's (cos inner, cos outer), else NO_CONE
#if SHADOWS
in vec2 in_shadow;   // first array layer of the light's cube map, its extent
#endif

out vec4 t_light0;
out vec4 t_light1;
out vec4 t_light2;
out vec4 t_light3;
out vec4 t_light4;
out vec4 t_light5;
out vec4 t_light6;

void main() {
    vec3 center = (u_view * vec4(in_center, 1.0)).xyz;
    mat3 axes = mat3(u_view) * mat3(in_axis_x, in_axis_y, in_axis_z);
    mat3 to_unit = unit_map(axes);
    cull_unrepresentable(center, axes, to_unit);
#if SHADOWS
    vec2 shadow = in_shadow;
#else
    vec2 shadow = vec2(-1.0, 0.0);   // layer -1: unshadowed
#endif
    t_light0 = vec4(center, in_color.r);
    t_light1 = vec4(to_unit[0], in_color.g);
    t_light2 = vec4(to_unit[1], in_color.b);
    t_light3 = vec4(to_unit[2], shadow.x);
    t_light4 = vec4(axes[0], shadow.y);
    t_light5 = vec4(axes[1], in_cone.x);
    t_light6 = vec4(axes[2], in_cone.y);
}
