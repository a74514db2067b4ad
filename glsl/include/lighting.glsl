// ---------------------------------------------------------------------------------------
// One light's contribution in the light pre-pass (Engel, "Light Pre-Pass Renderer", 2008;
// "Deferred Lighting / Shadows / Materials", FMX 2011), with the ellipsoidal attenuation of
// docs/scene-format.md: d = |diag(1/r) R^T (p - c)|, Att = clamp(1 - d^2, 0, 1)^2.
// ---------------------------------------------------------------------------------------
#include "common.glsl"

struct LightTerms {
    float diffuse;   // Att * max(N.L, 0)
    float specular;  // max(N.H, 0)^n, the Blinn-Phong lobe without Att * N.L
};

// Blinn-Phong lobe with the edge cases pinned down: pow(0, 0) is NaN on NVIDIA, so x <= 0
// gives 0 for n > 0 and 1 for n == 0 (numpy's 0**0 = 1, as the CPU reference has it).
float blinn_phong(float n_dot_h, float power) {
    if (power <= 0.0) return 1.0;
    return n_dot_h > 0.0 ? pow(n_dot_h, power) : 0.0;
}

// An orthographic camera's view direction (towards it) in the space p is given in; zero for
// a perspective camera, whose direction is towards the eye at the origin of that space.
uniform vec3 u_ortho_view;

// p, n, c in view space (or any space with the eye at the origin); to_unit maps a view-space offset from c into the unit sphere.
// Returns false when the light does not reach p (outside its ellipsoid or facing away).
bool light_terms(vec3 p, vec3 n, float power, vec3 c, mat3 to_unit, out LightTerms t) {
    vec3 u = to_unit * (p - c);
    float d2 = dot(u, u);
    if (!(d2 < 1.0)) return false;          // also rejects NaN
    float att = (1.0 - d2) * (1.0 - d2);
    vec3 to_light = c - p;
    // At (or some ulps from) the centre the light has no direction: lit head-on (model.py).
    float dist = length(to_light);
    vec3 l = dist > HEAD_ON * length(p) ? to_light / dist : n;
    float n_dot_l = dot(n, l);
    if (!(n_dot_l > 0.0)) return false;
    // p is never the eye: depth > 0
    vec3 h = l + (dot(u_ortho_view, u_ortho_view) > 0.0 ? u_ortho_view : normalize(-p));
    float h_len = length(h);
    // l == -v leaves the half vector undefined; no highlight there.
    float n_dot_h = h_len > 0.0 ? dot(n, h) / h_len : 0.0;
    t.diffuse = att * n_dot_l;
    t.specular = blinn_phong(n_dot_h, power);
    return true;
}
