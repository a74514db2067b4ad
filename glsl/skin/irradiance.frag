// ---------------------------------------------------------------------------------------
// Skin irradiance (RawK material pass, Engel FMX 2011): the diffuse term L_rgb * albedo of
// skin pixels into its own target, the one subsurface scattering blurs; specular and
// ambient stay apart and are added after the blur. rgb is premultiplied by the skin mask in
// alpha (the target is cleared to 0), so a filtered tap's alpha is the share of skin in it.
// ---------------------------------------------------------------------------------------
uniform sampler2D s_albedo;   // rgb albedo, a material id
uniform sampler2D s_light;

out vec4 o_irradiance;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy);
    vec4 albedo = texelFetch(s_albedo, texel, 0);
#if MASK_DISCARD
    if (albedo.a != float(SKIN_ID)) discard;
#endif
    o_irradiance = vec4(texelFetch(s_light, texel, 0).rgb * albedo.rgb, 1.0);
}
