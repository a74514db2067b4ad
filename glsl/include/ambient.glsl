// ---------------------------------------------------------------------------------------
// Ambient light (docs/scene-format.md, "Ambient light"): one colour, or with
// AMBIENT_HEMISPHERE a sky and a ground colour, A(N) = ground + (sky - ground)(1 + N.up)/2,
// here as centre + half (N.up) (rawk.scene.ambient.ambient_terms): sky = ground gives
// half = 0 and so the colour exactly. n and u_ambient_up are in the pass's shading space
// (view space for the G-buffer's passes, world space for forward shading). A colour
// compiles to the constant, so the passes read no normal for it.
// ---------------------------------------------------------------------------------------
#ifndef AMBIENT_HEMISPHERE
#error "AMBIENT_HEMISPHERE undefined: pass rawk.stages.ambient_defines(scene) to this program"
#endif

uniform vec3 u_ambient;          // the colour, or the hemisphere's centre (sky + ground) / 2
#if AMBIENT_HEMISPHERE
uniform vec3 u_ambient_half;     // (sky - ground) / 2
uniform vec3 u_ambient_up;       // unit, in the shading space
#endif

// A(n) at the unit normal n.
vec3 ambient_light(vec3 n) {
#if AMBIENT_HEMISPHERE
    return u_ambient + u_ambient_half * dot(n, u_ambient_up);
#else
    return u_ambient;
#endif
}
