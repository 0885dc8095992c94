// Mirror of src/physics/math.rs: rigid transforms, Rodrigues rotation, the parallel-axis term, and the
// Cholesky factorisation of the dense DOF matrices (row stride STRIDE).
//
// WGSL matrices are column-major: `rot * v` here is `rot.mul_vec(v)` in Rust, and the Rust rows are the
// columns of `transpose(rot)`.

struct Transform {
    rot: mat3x3<f32>,
    pos: vec3<f32>,
}

fn transform_identity() -> Transform {
    return Transform(mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0)), vec3<f32>(0.0));
}

fn compose(a: Transform, b: Transform) -> Transform {
    return Transform(a.rot * b.rot, a.rot * b.pos + a.pos);
}

fn point(x: Transform, p: vec3<f32>) -> vec3<f32> {
    return x.rot * p + x.pos;
}

fn inv_point(x: Transform, p: vec3<f32>) -> vec3<f32> {
    return transpose(x.rot) * (p - x.pos);
}

// Rotation by `angle` about the unit `axis` (Rodrigues), entry for entry as the Rust version.
fn from_axis_angle(axis: vec3<f32>, angle: f32) -> mat3x3<f32> {
    let s = sin(angle);
    let c = cos(angle);
    let t = 1.0 - c;
    let x = axis.x;
    let y = axis.y;
    let z = axis.z;
    // Columns of the Rust rows.
    return transpose(mat3x3<f32>(
        vec3<f32>(t * x * x + c, t * x * y - s * z, t * x * z + s * y),
        vec3<f32>(t * x * y + s * z, t * y * y + c, t * y * z - s * x),
        vec3<f32>(t * x * z - s * y, t * y * z + s * x, t * z * z + c)));
}

// m (|d|^2 I - d d^T)
fn parallel_axis(m: f32, d: vec3<f32>) -> mat3x3<f32> {
    let dd = dot(d, d);
    return mat3x3<f32>(
        vec3<f32>(m * (dd - d.x * d.x), -m * d.y * d.x, -m * d.z * d.x),
        vec3<f32>(-m * d.x * d.y, m * (dd - d.y * d.y), -m * d.z * d.y),
        vec3<f32>(-m * d.x * d.z, -m * d.y * d.z, m * (dd - d.z * d.z)));
}

fn normalize_or_zero(v: vec3<f32>) -> vec3<f32> {
    let l = length(v);
    if (l > 0.0) {
        return v * (1.0 / l);
    }
    return vec3<f32>(0.0);
}
