// The renderer's display image (the "color" slot), pixel for pixel, into the window.
// Both are bottom-up GL images of the same size, so gl_FragCoord addresses the same texel.
uniform sampler2D s_color;

out vec4 o_color;

void main() {
    o_color = vec4(texelFetch(s_color, ivec2(gl_FragCoord.xy), 0).rgb, 1.0);
}
