// Cube-face conventions shared by shadow rendering and lookup. Faces are stored as six
// layers of a 2D array in OpenGL's cube-map order (+X, -X, +Y, -Y, +Z, -Z) and orientation:
// for a light-relative vector l, face f maps l to (sc, tc, ma) = CUBE_FACE[f] * l and the
// texel coordinate is ((sc, tc) / ma + 1) / 2.
const mat3 CUBE_FACE[6] = mat3[](
    // mat3 columns are the images of x, y, z: rows (sc, tc, ma) read down the columns.
    mat3(0, 0, 1,   0, -1, 0,   -1, 0, 0),    // +X: sc = -z, tc = -y, ma =  x
    mat3(0, 0, -1,  0, -1, 0,    1, 0, 0),    // -X: sc =  z, tc = -y, ma = -x
    mat3(1, 0, 0,   0, 0, 1,     0, 1, 0),    // +Y: sc =  x, tc =  z, ma =  y
    mat3(1, 0, 0,   0, 0, -1,    0, -1, 0),   // -Y: sc =  x, tc = -z, ma = -y
    mat3(1, 0, 0,   0, -1, 0,    0, 0, 1),    // +Z: sc =  x, tc = -y, ma =  z
    mat3(-1, 0, 0,  0, -1, 0,    0, 0, -1));  // -Z: sc = -x, tc = -y, ma = -z

// Clip position of light-relative l on face f: a 90-degree frustum from u_near to the
// light's extent. Only near/far clipping uses z: the nearest occluder is kept by MIN blending.
vec4 face_clip(vec3 f_l, float near, float far) {   // f_l = CUBE_FACE[f] * l
    float a = (far + near) / (far - near);
    float b = 2.0 * far * near / (far - near);
    return vec4(f_l.xy, a * f_l.z - b, f_l.z);
}

// The face whose frustum contains direction l (ties go to the first axis).
int cube_face(vec3 l) {
    vec3 m = abs(l);
    if (m.x >= m.y && m.x >= m.z) return l.x >= 0.0 ? 0 : 1;
    if (m.y >= m.z) return l.y >= 0.0 ? 2 : 3;
    return l.z >= 0.0 ? 4 : 5;
}
