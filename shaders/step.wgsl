// Mirror of src/physics/step.rs: one physics step and one control step of one environment per
// invocation. Positions, velocities and the solver workspace live in private memory; the rest of the
// state (targets, delay ring, springs, sensors) is read and written in place in the structure-of-arrays
// buffer.

var<private> q: array<f32, MAX_DOFS>;
var<private> qd: array<f32, MAX_DOFS>;
var<private> qd_new: array<f32, MAX_DOFS>;
var<private> delayed: array<f32, MAX_DOFS>;
var<private> sys_a: array<f32, MAX_DOFS_SQ>;
var<private> rhs: array<f32, MAX_DOFS>;
var<private> bias: array<f32, MAX_DOFS>;
var<private> g_model: array<f32, MAX_DOFS>;
var<private> comp: array<f32, MAX_DOFS>;

fn base_transform(off: u32) -> Transform {
    let z = vec3<f32>(0.0, 0.0, 1.0);
    return Transform(from_axis_angle(z, param(off + 3u)), vec3<f32>(param(off), param(off + 1u), param(off + 2u)));
}

fn root_pose(root: u32) -> Transform {
    if (root == 0u) {
        return base_transform(P_ROBOT_BASE);
    }
    return base_transform(P_CABINET_BASE);
}

// Returns 0 on success, else a StepError code.
fn physics_step(h: f32, sense: bool) -> u32 {
    let n = N_DOFS;
    for (var d = 0u; d < n; d++) {
        let t = state(S_Q_TARGET + d);
        let f = state(S_APPLIED + d);
        if (!is_finite(t) || !is_finite(f)) {
            return ERR_NON_FINITE_INPUT;
        }
    }
    for (var i = 0u; i < 3u; i++) {
        if (!is_finite(state(S_EXT_FORCE + i))) {
            return ERR_NON_FINITE_INPUT;
        }
    }

    // Actuation delay.
    let head = (u32(state(S_HEAD)) + 1u) % MAX_DELAY;
    set_state(S_HEAD, f32(head));
    for (var d = 0u; d < MAX_DOFS; d++) {
        set_state(S_HISTORY + head * MAX_DOFS + d, state(S_Q_TARGET + d));
    }
    let delay = min(u32(max(param(P_DELAY), 0.0)), MAX_DELAY - 1u);
    let slot = (head + MAX_DELAY - delay) % MAX_DELAY;
    for (var d = 0u; d < MAX_DOFS; d++) {
        delayed[d] = state(S_HISTORY + slot * MAX_DOFS + d);
    }

    forward_kinematics();
    world_inertias();
    let payload = param(P_PAYLOAD_MASS);
    if (payload > 0.0) {
        let e = ENDPOINT_BODY;
        let com = point(kin_x[e], param_vec3(P_PAYLOAD_COM));
        world[e] = combine(world[e], WorldInertia(payload, com, mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0))));
    }
    mass_matrix();
    bias_forces(GRAVITY);
    gravity_model(GRAVITY);
    for (var d = 0u; d < MAX_DOFS; d++) {
        comp[d] = 0.0;
    }
    for (var k = 0u; k < N_ROBOT_DOFS; k++) {
        let d = ROBOT_DOFS[k];
        comp[d] = param(P_GRAVITY_COMP) * g_model[d];
    }

    for (var d = 0u; d < MAX_DOFS; d++) {
        rhs[d] = 0.0;
    }
    for (var d = 0u; d < n; d++) {
        rhs[d] = h * (state(S_APPLIED + d) - bias[d]);
    }
    let endpoint = point(kin_x[ENDPOINT_BODY], ENDPOINT_LOCAL);
    let ext = state_vec3(S_EXT_FORCE);
    if (dot(ext, ext) > 0.0) {
        point_jacobian(ENDPOINT_BODY, endpoint);
        for (var d = 0u; d < n; d++) {
            rhs[d] += h * dot(jac_lin[d], ext);
        }
    }

    add_drives(h);
    add_contacts(h);

    if (!solve_velocity(n)) {
        return ERR_NOT_POSITIVE_DEFINITE;
    }
    for (var d = 0u; d < MAX_DOFS; d++) {
        qd_new[d] = 0.0;
    }
    for (var d = 0u; d < n; d++) {
        qd_new[d] = qd[d] + rhs[d];
    }
    let nrows = joint_rows(h);
    project_joint_rows(n, nrows);
    let nforces = finish_contacts(h);
    applied_torque(h);
    filter_velocity(h);
    integrate_positions(n, h);
    integrate_error(h);
    for (var d = 0u; d < n; d++) {
        qd[d] = qd_new[d];
        if (!is_finite(q[d]) || !is_finite(qd[d])) {
            return ERR_NOT_FINITE;
        }
    }
    if (sense) {
        let base = root_pose(0u);
        contact_wrench(base, endpoint, nforces);
        estimated_wrench(base, endpoint);
    }
    return 0u;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn control_step(@builtin(global_invocation_id) id: vec3<u32>) {
    ENV = id.x;
    if (ENV >= n_envs()) {
        return;
    }
    for (var d = 0u; d < MAX_DOFS; d++) {
        q[d] = state(S_Q + d);
        qd[d] = state(S_QD + d);
    }
    let h = control.physics_dt;
    var err = 0u;
    for (var k = 0u; k < control.substeps; k++) {
        err = physics_step(h, k + 1u == control.substeps);
        if (err != 0u) {
            break;
        }
    }
    for (var d = 0u; d < MAX_DOFS; d++) {
        set_state(S_Q + d, q[d]);
        set_state(S_QD + d, qd[d]);
    }
    // The guard: a failed environment goes back to the reset state and is counted; its error stays.
    if (err != 0u) {
        reset_env();
        guard_resets[ENV] = guard_resets[ENV] + 1u;
        status[ENV] = err;
    }
}

fn reset_env() {
    for (var w = 0u; w < STATE_WORDS; w++) {
        set_state(w, reset_state[w]);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn reset_masked(@builtin(global_invocation_id) id: vec3<u32>) {
    ENV = id.x;
    if (ENV >= n_envs() || reset_mask[ENV] == 0u) {
        return;
    }
    reset_env();
    status[ENV] = 0u;
}
