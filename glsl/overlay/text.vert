// Overlay text: quads placed in window pixels (origin top-left, y down) -> clip space.
uniform vec2 u_viewport;   // window size in pixels

in vec2 in_position;
in vec2 in_texcoord_0;     // font atlas, v = 0 at the atlas image's top row
in vec4 in_color;

out vec2 v_uv;
out vec4 v_color;

void main() {
    v_uv = in_texcoord_0;
    v_color = in_color;
    vec2 ndc = in_position / u_viewport * 2.0 - 1.0;
    gl_Position = vec4(ndc.x, -ndc.y, 0.0, 1.0);
}
