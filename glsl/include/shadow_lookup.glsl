// ---------------------------------------------------------------------------------------
// rawk's cube shadow-map lookup for a program of your own (docs/stages.md, "rawk's shadow
// maps in your own shader"): shadow.glsl's ESM visibility with the normal offset the
// built-in passes apply, in world space. Get the text with rawk.shaders.source(
// "include/shadow_lookup.glsl") (its includes inlined) and put it after your #version line,
// or #include it in a shader rawk's ProgramCache builds.
//
// Uniforms (from Renderer.value("shadows"), a ShadowMaps, and the frame's settings):
//   sampler2DArray s_shadow   maps.texture: every shadowed light's cube, six layers each
//   float u_shadow_res        float(maps.resolution)
//   float u_esm_k             settings.shadow.esm_k
//   float u_bias              settings.shadow.bias (normal offset, texels at the receiver)
// Per light:
//   vec3 light_pos            light.position
//   float extent              max(light.radii): what the maps' distances are divided by
//   int first_layer           maps.layers[id(light)]
//
// float rawk_shadow(vec3 p, vec3 n, vec3 light_pos, float extent, int first_layer)
//   p: receiver, n: its unit normal, both in world space (or any space with world axes,
//   such as eye-relative world coordinates); returns visibility in [0, 1].
// ---------------------------------------------------------------------------------------
#include "shadow.glsl"

float rawk_shadow(vec3 p, vec3 n, vec3 light_pos, float extent, int first_layer) {
    vec3 l = shadow_offset(p - light_pos, n);   // the built-in passes' normal offset
    return shadow_visibility(l, length(l) / extent, first_layer);
}
