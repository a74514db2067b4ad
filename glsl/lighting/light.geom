// ---------------------------------------------------------------------------------------
// Light bounds in a geometry shader (RawK, Engel FMX 2011): each light point becomes the
// screen-space bounding box of its ellipsoid. The box is exact: an ellipsoid is the image
// of the unit sphere under H = [A c; 0 1], so its dual quadric is H diag(1,1,1,-1) H^T and
// the clip-space planes x = s*w tangent to it solve D33 s^2 - 2 D03 s + D00 = 0 with
// D = P H diag(1,1,1,-1) H^T P^T (the same for y). When the eye is inside the ellipsoid or
// it crosses the near plane the box is the whole viewport (BOUNDS_FULLSCREEN: always).
// The box lies at the depth of the ellipsoid's far side, and the depth test (GEQUAL
// against the G-buffer's depth, no writes) drops, before shading, every pixel whose
// surface is farther than the light can reach: the background behind a small light.
// ---------------------------------------------------------------------------------------
layout(points) in;
layout(triangle_strip, max_vertices = 4) out;

uniform mat4 u_proj;
uniform float u_near;
uniform vec2 u_pixel;   // size of one pixel in NDC: the box grows by it against rounding

in vec3 v_center[];
in mat3 v_axes[];
in mat3 v_to_unit[];
in vec3 v_color[];

flat out vec3 g_center;
flat out mat3 g_to_unit;
flat out vec3 g_color;
#if SHADOWS
in vec2 v_shadow[];
flat out vec2 g_shadow;
#endif

// NDC depth of the ellipsoid's far side (view z = c.z - rz), pushed out by 1e-4 of its
// depth and then by 4 steps of a 24-bit depth buffer, so rounding never drops a surface the
// light reaches, whatever the near plane; 1 past the far plane.
float far_depth(float cz, float rz) {
    vec4 clip = u_proj * vec4(0.0, 0.0, (cz - rz) * 1.0001, 1.0);
    return min(clip.z / clip.w + 8.0 / 16777216.0, 1.0);
}

// One emit path, in main.
void main() {
    vec3 c = v_center[0];
    mat3 a = v_axes[0];
    vec2 lo = vec2(-1.0), hi = vec2(1.0);                 // the whole viewport unless bounded
#if BOUNDS_FULLSCREEN
    float depth = 0.0;                                    // no depth test: every pixel
#else
    // Half extent of the ellipsoid along view z: |row z of A|.
    float rz = length(vec3(a[0].z, a[1].z, a[2].z));
    if (c.z - rz > -u_near) return;                       // wholly behind the near plane
    float depth = far_depth(c.z, rz);
    vec3 eye = v_to_unit[0] * (-c);
    if (dot(eye, eye) > 1.0 && c.z + rz <= -u_near) {     // eye outside, in front of near: exact box
        mat4 h = mat4(vec4(a[0], 0.0), vec4(a[1], 0.0), vec4(a[2], 0.0), vec4(c, 1.0));
        mat4 dual = h * mat4(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1) * transpose(h);
        mat4 d = u_proj * dual * transpose(u_proj);
        // d is symmetric, so d[i][j] reads the same in GLSL's column-major order.
        float d33 = d[3][3];
        vec2 d03 = vec2(d[0][3], d[1][3]);
        vec2 disc = d03 * d03 - vec2(d[0][0], d[1][1]) * d33;
        if (all(greaterThanEqual(disc, vec2(0.0)))) {     // < 0 only by rounding: keep the screen
            vec2 r0 = (d03 - sqrt(disc)) / d33;
            vec2 r1 = (d03 + sqrt(disc)) / d33;
            lo = max(min(r0, r1) - u_pixel, vec2(-1.0));
            hi = min(max(r0, r1) + u_pixel, vec2(1.0));
            if (any(greaterThanEqual(lo, hi))) return;    // off screen
        }
    }
#endif
    vec2 corners[4] = vec2[](lo, vec2(hi.x, lo.y), vec2(lo.x, hi.y), hi);
    for (int i = 0; i < 4; ++i) {
        g_center = c;
        g_to_unit = v_to_unit[0];
        g_color = v_color[0];
#if SHADOWS
        g_shadow = v_shadow[0];
#endif
        gl_Position = vec4(corners[i], depth, 1.0);
        EmitVertex();
    }
    EndPrimitive();
}
