// Mirror of src/physics/kinematics.rs: forward kinematics, point Jacobians and point velocities in the
// world frame. The per-invocation workspace (`kin_x`, `kin_axis`, `jac_lin`, `jac_ang`) replaces the
// Rust `Kinematics` struct and Jacobian arrays.

var<private> kin_x: array<Transform, MAX_BODIES>;
var<private> kin_axis: array<vec3<f32>, MAX_BODIES>;
var<private> jac_lin: array<vec3<f32>, MAX_DOFS>;
var<private> jac_ang: array<vec3<f32>, MAX_DOFS>;

fn joint_coordinate(b: u32) -> f32 {
    return BODY_GAIN[b] * q[BODY_DOF[b]] + BODY_OFFSET[b];
}

fn forward_kinematics() {
    for (var b = 0u; b < N_BODIES; b++) {
        let parent = BODY_PARENT[b];
        if (parent < 0) {
            kin_x[b] = root_pose(BODY_ROOT[b]);
            continue;
        }
        let frame = compose(kin_x[u32(parent)], BODY_ORIGIN[b]);
        let qj = joint_coordinate(b);
        kin_axis[b] = frame.rot * BODY_AXIS[b];
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            kin_x[b] = Transform(frame.rot * from_axis_angle(BODY_AXIS[b], qj), frame.pos);
        } else {
            kin_x[b] = Transform(frame.rot, frame.pos + kin_axis[b] * qj);
        }
    }
}

// Linear and angular Jacobian columns of the world point `p` on `body`, into `jac_lin` / `jac_ang`.
fn point_jacobian(body: u32, p: vec3<f32>) {
    for (var d = 0u; d < N_DOFS; d++) {
        jac_lin[d] = vec3<f32>(0.0);
        jac_ang[d] = vec3<f32>(0.0);
    }
    var b = body;
    loop {
        let parent = BODY_PARENT[b];
        if (parent < 0) {
            break;
        }
        let a = kin_axis[b];
        let d = BODY_DOF[b];
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            jac_lin[d] += cross(a, p - kin_x[b].pos) * BODY_GAIN[b];
            jac_ang[d] += a * BODY_GAIN[b];
        } else {
            jac_lin[d] += a * BODY_GAIN[b];
        }
        b = u32(parent);
    }
}

fn point_velocity(body: u32, p: vec3<f32>) -> vec3<f32> {
    var v = vec3<f32>(0.0);
    var b = body;
    loop {
        let parent = BODY_PARENT[b];
        if (parent < 0) {
            break;
        }
        let rate = qd[BODY_DOF[b]] * BODY_GAIN[b];
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            v += cross(kin_axis[b], p - kin_x[b].pos) * rate;
        } else {
            v += kin_axis[b] * rate;
        }
        b = u32(parent);
    }
    return v;
}
