// ---------------------------------------------------------------------------------------
// One light's contribution in the light pre-pass (Engel, "Light Pre-Pass Renderer", 2008;
// "Deferred Lighting / Shadows / Materials", FMX 2011), with the attenuation of
// docs/scene-format.md: d = |diag(1/r) R^T (p - c)|, Att = clamp(1 - d^2, 0, 1)^2, times a
// spot light's cone factor; a directional light has Att = 1 and a fixed direction.
// ---------------------------------------------------------------------------------------
#include "common.glsl"

struct LightTerms {
    float diffuse;   // Att * max(N.L, 0)
    float specular;  // max(N.H, 0)^n, the Blinn-Phong lobe without Att * N.L
};

// The cone of every light that is not a spot: attenuation() leaves out the cone factor.
const vec2 NO_CONE = vec2(-2.0);

// Blinn-Phong lobe with the edge cases pinned down: pow(0, 0) is NaN on NVIDIA, so x <= 0
// gives 0 for n > 0 and 1 for n == 0 (numpy's 0**0 = 1, as the CPU reference has it).
float blinn_phong(float n_dot_h, float power) {
    if (power <= 0.0) return 1.0;
    return n_dot_h > 0.0 ? pow(n_dot_h, power) : 0.0;
}

// A spot light's cone factor, smoothstep(cos outer, cos inner, cos theta), with theta the
// angle between the spot's axis and p - c. The spot's volume is its sphere in a frame whose
// z axis is the axis (rawk.scene.SpotLight), so at u = to_unit (p - c), cos theta is
// u.z / |u|. cone = (cos inner, cos outer); equal edges are a hard edge (1 from cos outer
// on); at the apex itself (u = 0) the light is on, as it is head-on there.
float cone_factor(vec3 u, float d2, vec2 cone) {
    if (!(d2 > 0.0)) return 1.0;
    float cos_theta = u.z * inversesqrt(d2);
    if (!(cone.x > cone.y)) return cos_theta >= cone.y ? 1.0 : 0.0;
    float s = clamp((cos_theta - cone.y) / (cone.x - cone.y), 0.0, 1.0);
    return s * s * (3.0 - 2.0 * s);
}

// Att of docs/scene-format.md at u = to_unit (p - c), the point in the light's unit sphere:
// clamp(1 - |u|^2, 0, 1)^2, times the cone factor of a spot (cone.y > -1: a cosine of an
// angle under 90 degrees). 0 outside the volume (also for NaN). Every light path calls this.
float attenuation(vec3 u, vec2 cone) {
    float d2 = dot(u, u);
    if (!(d2 < 1.0)) return 0.0;
    float att = (1.0 - d2) * (1.0 - d2);
    if (cone.y > -1.0) att *= cone_factor(u, d2, cone);
    return att;
}

// An orthographic camera's view direction (towards it) in the space p is given in; zero for
// a perspective camera, whose direction is towards the eye at the origin of that space.
uniform vec3 u_ortho_view;

// The terms of a light reaching p from unit direction l with attenuation att > 0: false
// when the surface faces away from it.
bool surface_terms(vec3 p, vec3 n, float power, vec3 l, float att, out LightTerms t) {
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

// p, n, c in view space (or any space with the eye at the origin); to_unit maps a view-space
// offset from c into the unit sphere; cone: a spot's (cos inner, cos outer), else NO_CONE.
// Returns false when the light does not reach p (outside its volume or facing away).
bool light_terms(vec3 p, vec3 n, float power, vec3 c, mat3 to_unit, vec2 cone, out LightTerms t) {
    float att = attenuation(to_unit * (p - c), cone);
    if (!(att > 0.0)) return false;
    vec3 to_light = c - p;
    // At (or some ulps from) the centre the light has no direction: lit head-on (model.py).
    float dist = length(to_light);
    vec3 l = dist > HEAD_ON * length(p) ? to_light / dist : n;
    return surface_terms(p, n, power, l, att, t);
}

bool light_terms(vec3 p, vec3 n, float power, vec3 c, mat3 to_unit, out LightTerms t) {
    return light_terms(p, n, power, c, to_unit, NO_CONE, t);
}

// A directional light (sun) travelling along unit `direction`: Att = 1, L = -direction.
bool sun_terms(vec3 p, vec3 n, float power, vec3 direction, out LightTerms t) {
    return surface_terms(p, n, power, -direction, 1.0, t);
}
