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

// A light whose view-space centre is past fp32's range (inf, or NaN from inf - inf) reaches
// no pixel (scene values stop at fp32's range, so it is ~1e38 m away): it becomes a point
// behind the eye, which every pass culls and no pixel's attenuation reaches. Left as it
// was, its NaN reached the light buffer on NVIDIA.
void cull_unrepresentable(inout vec3 center, inout mat3 axes, inout mat3 to_unit) {
    if (!any(isinf(center)) && !any(isnan(center))) return;
    center = vec3(0.0, 0.0, 1e30);
    axes = mat3(0.0);
    to_unit = mat3(1.0);
}
