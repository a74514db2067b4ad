// The renderer's display image (the "color" slot), pixel for pixel, into the window. Its
// rows are top-down (stages/base.py FLIP_Y), the window's bottom-up: row y is row H-1-y.
uniform sampler2D s_color;

out vec4 o_color;

void main() {
    ivec2 size = textureSize(s_color, 0);
    ivec2 texel = ivec2(gl_FragCoord.x, size.y - 1 - int(gl_FragCoord.y));
    o_color = vec4(texelFetch(s_color, texel, 0).rgb, 1.0);
}
