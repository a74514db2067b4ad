// Unpacks the six cube faces from the vertex shader's projections by swizzles and sign
// flips (see cube_faces.glsl for the orientations), culls, emits to gl_Layer.
layout(triangles) in;
layout(triangle_strip, max_vertices = 18) out;

uniform float u_near;
uniform int u_base_layer;
uniform bool u_mirrored;
uniform int u_faces;        // bit f set: face f is drawn (a spot's cone misses the others)

in vec3 v_l[];
in vec3 v_zpos[];
in vec3 v_zneg[];
out vec3 g_l;

vec4 unpack(int f, int i) {
    vec3 l = v_l[i];
    if (f == 0) return vec4(-l.z, -l.y, v_zpos[i].x,  l.x);
    if (f == 1) return vec4( l.z, -l.y, v_zneg[i].x, -l.x);
    if (f == 2) return vec4( l.x,  l.z, v_zpos[i].y,  l.y);
    if (f == 3) return vec4( l.x, -l.z, v_zneg[i].y, -l.y);
    if (f == 4) return vec4( l.x, -l.y, v_zpos[i].z,  l.z);
    return vec4(-l.x, -l.y, v_zneg[i].z, -l.z);
}

void main() {
    vec3 n = cross(v_l[1] - v_l[0], v_l[2] - v_l[0]);
    if (u_mirrored) n = -n;
    if (dot(n, v_l[0]) >= 0.0) return;               // faces away from the light
    for (int f = 0; f < 6; ++f) {
        if ((u_faces & (1 << f)) == 0) continue;
        vec4 c0 = unpack(f, 0), c1 = unpack(f, 1), c2 = unpack(f, 2);
        vec3 w = vec3(c0.w, c1.w, c2.w);
        if (all(lessThan(w, vec3(u_near)))) continue;
        if (all(greaterThan(vec3(c0.x, c1.x, c2.x) - w, vec3(0.0)))) continue;
        if (all(lessThan(vec3(c0.x, c1.x, c2.x) + w, vec3(0.0)))) continue;
        if (all(greaterThan(vec3(c0.y, c1.y, c2.y) - w, vec3(0.0)))) continue;
        if (all(lessThan(vec3(c0.y, c1.y, c2.y) + w, vec3(0.0)))) continue;
        vec4 c[3] = vec4[](c0, c1, c2);
        for (int i = 0; i < 3; ++i) {
            g_l = v_l[i];
            gl_Layer = u_base_layer + f;
            gl_Position = c[i];
            EmitVertex();
        }
        EndPrimitive();
    }
}
