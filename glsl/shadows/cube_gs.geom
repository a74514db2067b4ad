// ---------------------------------------------------------------------------------------
// One-pass cube shadow map in a geometry shader (Engel, "Shadows - Thoughts on Ellipsoid
// Light Shadow Rendering", 2011): each triangle facing the light is projected onto all six
// faces, dropped for every face whose frustum it lies outside, and emitted to that face's
// layer (gl_Layer).
// ---------------------------------------------------------------------------------------
#include "cube_faces.glsl"
layout(triangles) in;
layout(triangle_strip, max_vertices = 18) out;

uniform vec3 u_center;
uniform float u_near;
uniform float u_extent;
uniform int u_base_layer;
uniform bool u_mirrored;    // model matrix flips winding
uniform int u_faces;        // bit f set: face f is drawn (a spot's cone misses the others)

in vec3 v_world[];
out vec3 g_l;

void main() {
    vec3 l0 = v_world[0] - u_center, l1 = v_world[1] - u_center, l2 = v_world[2] - u_center;
    vec3 n = cross(l1 - l0, l2 - l0);
    if (u_mirrored) n = -n;
    if (dot(n, l0) >= 0.0) return;                   // faces away from the light
    vec3 l[3] = vec3[](l0, l1, l2);
    for (int f = 0; f < 6; ++f) {
        if ((u_faces & (1 << f)) == 0) continue;
        vec4 c[3];
        for (int i = 0; i < 3; ++i) c[i] = face_clip(CUBE_FACE[f] * l[i], u_near, u_extent);
        // Outside this face's frustum when all three vertices are beyond one of its planes.
        if (all(lessThan(vec3(c[0].w, c[1].w, c[2].w), vec3(u_near)))) continue;
        if (all(greaterThan(vec3(c[0].x - c[0].w, c[1].x - c[1].w, c[2].x - c[2].w), vec3(0.0)))) continue;
        if (all(lessThan(vec3(c[0].x + c[0].w, c[1].x + c[1].w, c[2].x + c[2].w), vec3(0.0)))) continue;
        if (all(greaterThan(vec3(c[0].y - c[0].w, c[1].y - c[1].w, c[2].y - c[2].w), vec3(0.0)))) continue;
        if (all(lessThan(vec3(c[0].y + c[0].w, c[1].y + c[1].w, c[2].y + c[2].w), vec3(0.0)))) continue;
        for (int i = 0; i < 3; ++i) {
            g_l = l[i];
            gl_Layer = u_base_layer + f;
            gl_Position = c[i];
            EmitVertex();
        }
        EndPrimitive();
    }
}
