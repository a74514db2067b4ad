// Geometry pass: view-space position and normal for the G-buffer, one instanced draw per
// batch of parts that share a mesh. Each instance's matrices and material come from the
// instance texture (geometry.py INSTANCE_TEXELS has the layout).
uniform sampler2D s_instances;
uniform int u_first;           // this batch's first instance in the texture
uniform mat4 u_proj;

in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
in vec3 in_color;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_color;
flat out vec3 v_albedo;
flat out vec4 v_specular;      // rgb specular colour, a power
flat out int v_mirrored;       // the model matrix flips handedness, and with it the winding

void main() {
    int i = u_first + gl_InstanceID;
    ivec2 at = ivec2((i % INSTANCES_PER_ROW) * INSTANCE_TEXELS, i / INSTANCES_PER_ROW);
    mat4 model_view = mat4(texelFetch(s_instances, at, 0), texelFetch(s_instances, at + ivec2(1, 0), 0),
                           texelFetch(s_instances, at + ivec2(2, 0), 0), texelFetch(s_instances, at + ivec2(3, 0), 0));
    // Inverse transpose of model_view's 3x3, from the CPU.
    mat3 normal_matrix = mat3(texelFetch(s_instances, at + ivec2(4, 0), 0).xyz,
                              texelFetch(s_instances, at + ivec2(5, 0), 0).xyz,
                              texelFetch(s_instances, at + ivec2(6, 0), 0).xyz);
    vec4 albedo = texelFetch(s_instances, at + ivec2(7, 0), 0);
    v_albedo = albedo.rgb;
    v_mirrored = int(albedo.a);
    v_specular = texelFetch(s_instances, at + ivec2(8, 0), 0);
    vec4 p = model_view * vec4(in_position, 1.0);
    v_position = p.xyz;
    v_normal = normal_matrix * in_normal;
    v_uv = in_texcoord_0;
    v_color = in_color;
    gl_Position = u_proj * p;
}
