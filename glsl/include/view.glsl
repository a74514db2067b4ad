// ---------------------------------------------------------------------------------------
// A pixel's view-space position from its linear view depth, for every projection a Camera
// makes (pipeline.View.unproject): pinhole, off-centre (intrinsics K) or orthographic.
// ---------------------------------------------------------------------------------------
uniform vec4 u_unproject;      // (sx, sy, ox, oy): xy = (ndc * s + o) * depth, or without * depth
uniform float u_orthographic;  // 1: orthographic (parallel rays), 0: perspective

// View depth per unit of the lateral offset's scale: depth (perspective) or 1 (parallel rays).
float view_scale(float depth) {
    return u_orthographic > 0.5 ? 1.0 : depth;
}

vec3 view_position(vec2 ndc, float depth) {
    return vec3((ndc * u_unproject.xy + u_unproject.zw) * view_scale(depth), -depth);
}
