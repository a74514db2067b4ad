// Geometry pass: view-space position and normal for the G-buffer, one instanced draw per
// batch of parts that share a mesh. Each instance's matrices and material are per-instance
// vertex attributes (geometry.py INSTANCE_VEC4S has the layout). UV and VERTEX_COLOR pass
// the texture coordinates and vertex colours on only where a batch has them; NORMAL_MAP the
// tangent frame (rawk/gpu_surface.py lists the variants).
uniform mat4 u_proj;

in vec3 in_position;
in vec3 in_normal;
in vec2 in_texcoord_0;
in vec3 in_color;
#if NORMAL_MAP
in vec4 in_tangent;                         // xyz along increasing u, w the handedness
out vec3 v_tangent;
out vec3 v_bitangent;
#endif
in vec4 i_model_view0, i_model_view1, i_model_view2, i_model_view3;   // columns
in vec4 i_normal0, i_normal1, i_normal2;   // normal-matrix columns (w unused)
in vec4 i_albedo;                           // rgb albedo, a mirrored flag
in vec4 i_specular;                         // rgb specular colour, a power
#if IDS
in int i_instance;                          // the MeshInstance id (i_normal0.w's bits)
flat out int v_instance;
#endif

out vec3 v_position;
out vec3 v_normal;
#if UV
out vec2 v_uv;
#endif
#if VERTEX_COLOR
out vec3 v_color;
#endif
flat out vec3 v_albedo;
flat out vec4 v_specular;      // rgb specular colour, a power
flat out int v_mirrored;       // the model matrix flips handedness, and with it the winding

void main() {
    mat4 model_view = mat4(i_model_view0, i_model_view1, i_model_view2, i_model_view3);
    // Inverse transpose of model_view's 3x3, from the CPU.
    mat3 normal_matrix = mat3(i_normal0.xyz, i_normal1.xyz, i_normal2.xyz);
    v_albedo = i_albedo.rgb;
    v_mirrored = int(i_albedo.a);
    v_specular = i_specular;
#if IDS
    v_instance = i_instance;
#endif
    vec4 p = model_view * vec4(in_position, 1.0);
    v_position = p.xyz;
    v_normal = normal_matrix * in_normal;
#if NORMAL_MAP
    // The map's normal is a normal of the object: all three axes go by the normal matrix.
    v_tangent = normal_matrix * in_tangent.xyz;
    v_bitangent = normal_matrix * (cross(in_normal, in_tangent.xyz) * in_tangent.w);
#endif
#if UV
    v_uv = in_texcoord_0;
#endif
#if VERTEX_COLOR
    v_color = in_color;
#endif
    gl_Position = u_proj * p;
}
