// ---------------------------------------------------------------------------------------
// A light's volume in view space as light.vert and light_list.vert hand it on: the centre,
// the semi-axes (unit sphere -> view) and their inverse (view offset -> unit sphere).
// ---------------------------------------------------------------------------------------

// inverse() divides by the determinant, the product of the radii: past ~7e12 m it overflows
// fp32 (at 1e30 m inf / inf made the map NaN on NVIDIA), under ~2e-13 m it underflows. The
// axes scaled to their largest entry have a determinant near 1 for any radius.
mat3 unit_map(mat3 axes) {
    vec3 m = max(max(abs(axes[0]), abs(axes[1])), abs(axes[2]));
    float s = max(max(m.x, m.y), m.z);
    return inverse(axes * (1.0 / s)) * (1.0 / s);
}

// A centre past fp32's range in view space (inf, or NaN from inf - inf): such a light
// reaches no pixel (scene values stop at fp32's range, so its volume is ~1e38 m away).
bool representable(vec3 center) {
    return !any(isinf(center)) && !any(isnan(center));
}
