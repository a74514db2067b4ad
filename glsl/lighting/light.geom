// ---------------------------------------------------------------------------------------
// Light bounds in a geometry shader (RawK, Engel FMX 2011): each light point becomes the
// screen-space bounding box of its ellipsoid. The box is exact: an ellipsoid is the image
// of the unit sphere under H = [A c; 0 1], so its dual quadric is H diag(1,1,1,-1) H^T and
// the clip-space planes x = s*w tangent to it solve D33 s^2 - 2 D03 s + D00 = 0 with
// D = P H diag(1,1,1,-1) H^T P^T (the same for y). When the eye is inside the ellipsoid or
// it crosses the near plane the box is the whole viewport (BOUNDS_FULLSCREEN: always).
// A spot light's box is also held to its cone's (cone_box): the screen box of a convex
// hull around the part of its sphere inside the cone, clipped to the near plane.
// The box lies at the depth of the light's far side, and the depth test (GEQUAL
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
in vec2 v_cone[];

flat out vec3 g_center;
flat out mat3 g_to_unit;
flat out vec3 g_color;
flat out vec2 g_cone;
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

#if !BOUNDS_FULLSCREEN
// The NDC box and farthest view z of the points added so far (cone_box).
vec2 box_lo, box_hi;
float box_far;

void add_point(vec3 q) {
    vec4 clip = u_proj * vec4(q, 1.0);
    vec2 ndc = clip.xy / clip.w;
    box_lo = min(box_lo, ndc);
    box_hi = max(box_hi, ndc);
    box_far = min(box_far, q.z);
}

// The segment a-b where it lies in front of the near plane: its end points there and its
// crossing of the plane, so the hull's clipped image is the box of what is added.
void add_edge(vec3 a, vec3 b) {
    float sa = a.z + u_near, sb = b.z + u_near;   // < 0: in front of the near plane
    if ((sa < 0.0) != (sb < 0.0)) add_point(mix(a, b, sa / (sa - sb)));
}

// A spot's lit region (its sphere of radius r, semi-axes a, inside the cone of half-angle
// outer about a[2]) lies in the hull of its apex c, an octagon around the circle where the
// cone meets the sphere (height r cos, radius r sin) and that octagon moved up to height r
// (the cap). Whether any of it is in front of the near plane; if so, its screen box and
// farthest view z.
bool cone_box(vec3 c, mat3 a, float cos_outer, out vec2 lo, out vec2 hi, out float far_z) {
    float sin_outer = sqrt(max(1.0 - cos_outer * cos_outer, 0.0));
    float spread = sin_outer / cos(3.14159265 / 8.0) * 1.0001;   // circumscribed octagon
    vec3 low[8], high[8];
    for (int k = 0; k < 8; ++k) {
        float phi = float(k) * (3.14159265 / 4.0);
        vec3 side = spread * (cos(phi) * a[0] + sin(phi) * a[1]);
        low[k] = c + cos_outer * a[2] + side;
        high[k] = c + a[2] + side;
    }
    box_lo = vec2(1e30);
    box_hi = vec2(-1e30);
    box_far = 0.0;
    if (c.z + u_near <= 0.0) add_point(c);
    for (int k = 0; k < 8; ++k) {
        int j = (k + 1) % 8;
        if (low[k].z + u_near <= 0.0) add_point(low[k]);
        if (high[k].z + u_near <= 0.0) add_point(high[k]);
        add_edge(c, low[k]);
        add_edge(low[k], low[j]);
        add_edge(low[k], high[k]);
        add_edge(high[k], high[j]);
    }
    lo = box_lo;
    hi = box_hi;
    far_z = box_far;
    return box_lo.x <= box_hi.x;            // nothing added: wholly behind the near plane
}
#endif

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
    if (v_cone[0].y > -1.0) {                             // a spot: within its cone's box too
        vec2 clo, chi;
        float far_z;
        if (!cone_box(c, a, v_cone[0].y, clo, chi, far_z)) return;
        lo = max(lo, max(clo - u_pixel, vec2(-1.0)));
        hi = min(hi, min(chi + u_pixel, vec2(1.0)));
        if (any(greaterThanEqual(lo, hi))) return;        // off screen
        depth = far_depth(max(far_z, c.z - rz), 0.0);
    }
#endif
    vec2 corners[4] = vec2[](lo, vec2(hi.x, lo.y), vec2(lo.x, hi.y), hi);
    for (int i = 0; i < 4; ++i) {
        g_center = c;
        g_to_unit = v_to_unit[0];
        g_color = v_color[0];
        g_cone = v_cone[0];
#if SHADOWS
        g_shadow = v_shadow[0];
#endif
        gl_Position = vec4(corners[i], depth, 1.0);
        EmitVertex();
    }
    EndPrimitive();
}
