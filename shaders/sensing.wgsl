// Mirror of src/physics/sensing.rs: the contact wrench on the gripper and Baxter's estimate of it from
// joint torques, both in the robot base frame, written to the state.

fn contact_wrench(base: Transform, endpoint: vec3<f32>, count: u32) {
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    for (var k = 0u; k < count; k++) {
        f += f_force[k];
        t += cross(f_point[k] - endpoint, f_force[k]);
    }
    let fb = transpose(base.rot) * f;
    let tb = transpose(base.rot) * t;
    set_state_vec3(S_CONTACT_WRENCH, fb);
    set_state_vec3(S_CONTACT_WRENCH + 3u, tb);
}

fn jac_row(r: u32, d: u32) -> f32 {
    if (r < 3u) {
        return jac_lin[d][r];
    }
    return jac_ang[d][r - 3u];
}

fn estimated_wrench(base: Transform, endpoint: vec3<f32>) {
    point_jacobian(ENDPOINT_BODY, endpoint);
    let lambda2 = 1e-6;
    var a: array<f32, 36>;
    var y: array<f32, 6>;
    for (var r = 0u; r < 6u; r++) {
        for (var c = 0u; c < 6u; c++) {
            var s = 0.0;
            for (var k = 0u; k < N_ARM_DOFS; k++) {
                let d = ARM_DOFS[k];
                s += jac_row(r, d) * jac_row(c, d);
            }
            var diag = 0.0;
            if (r == c) {
                diag = lambda2;
            }
            a[r * 6u + c] = s + diag;
        }
        y[r] = 0.0;
        for (var k = 0u; k < N_ARM_DOFS; k++) {
            let d = ARM_DOFS[k];
            y[r] += jac_row(r, d) * (g_model[d] - state(S_TAU_ACTUATOR + d));
        }
    }
    // Cholesky of the 6x6 system, as cholesky_in_place / cholesky_solve with stride 6.
    for (var j = 0u; j < 6u; j++) {
        var dj = a[j * 6u + j];
        for (var k = 0u; k < j; k++) {
            dj -= a[j * 6u + k] * a[j * 6u + k];
        }
        if (!(dj > 0.0)) {
            set_state_vec3(S_ESTIMATED_WRENCH, vec3<f32>(0.0));
            set_state_vec3(S_ESTIMATED_WRENCH + 3u, vec3<f32>(0.0));
            return;
        }
        dj = sqrt(dj);
        a[j * 6u + j] = dj;
        let inv = 1.0 / dj;
        for (var i = j + 1u; i < 6u; i++) {
            var v = a[i * 6u + j];
            for (var k = 0u; k < j; k++) {
                v -= a[i * 6u + k] * a[j * 6u + k];
            }
            a[i * 6u + j] = v * inv;
        }
    }
    for (var i = 0u; i < 6u; i++) {
        var v = y[i];
        for (var k = 0u; k < i; k++) {
            v -= a[i * 6u + k] * y[k];
        }
        y[i] = v / a[i * 6u + i];
    }
    for (var k2 = 0u; k2 < 6u; k2++) {
        let i = 5u - k2;
        var v = y[i];
        for (var k = i + 1u; k < 6u; k++) {
            v -= a[k * 6u + i] * y[k];
        }
        y[i] = v / a[i * 6u + i];
    }
    set_state_vec3(S_ESTIMATED_WRENCH, transpose(base.rot) * vec3<f32>(y[0], y[1], y[2]));
    set_state_vec3(S_ESTIMATED_WRENCH + 3u, transpose(base.rot) * vec3<f32>(y[3], y[4], y[5]));
}
