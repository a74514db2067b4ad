// Overlay text: the atlas holds glyph coverage; the vertex colour tints it (alpha-blended).
uniform sampler2D s_font;

in vec2 v_uv;
in vec4 v_color;

out vec4 o_color;

void main() {
    o_color = vec4(v_color.rgb, v_color.a * texture(s_font, v_uv).r);
}
