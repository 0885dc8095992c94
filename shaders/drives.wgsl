// Mirror of src/physics/drives.rs: position-mode PD with effort limits and gravity compensation, passive
// damping (all linearised into `sys_a` / `rhs`), the applied actuator torque, and the joint rows.

var<private> drive_linear: array<bool, MAX_DOFS>;
var<private> drive_tau: array<f32, MAX_DOFS>;

fn filter_share(h: f32) -> f32 {
    return h / (max(param(P_VELOCITY_FILTER), 0.0) + h);
}

fn integral_term(d: u32) -> f32 {
    let effort = DOF_EFFORT[d];
    return clamp(param(P_INTEGRAL_RATE) * param(P_KP + d) * state(S_INTEGRAL + d), -effort, effort);
}

fn integrate_error(h: f32) {
    let rate = param(P_INTEGRAL_RATE);
    if (rate <= 0.0) {
        return;
    }
    for (var k = 0u; k < N_ROBOT_DOFS; k++) {
        let d = ROBOT_DOFS[k];
        let bound = DOF_EFFORT[d] / max(rate * param(P_KP + d), 1e-9);
        let next = state(S_INTEGRAL + d) + h * (delayed[d] - (q[d] + param(P_Q_OFFSET + d)));
        set_state(S_INTEGRAL + d, clamp(next, -bound, bound));
    }
}

fn add_drives(h: f32) {
    for (var d = 0u; d < N_DOFS; d++) {
        drive_linear[d] = false;
        drive_tau[d] = 0.0;
    }
    let share = filter_share(h);
    for (var k = 0u; k < N_ROBOT_DOFS; k++) {
        let d = ROBOT_DOFS[k];
        let kp = param(P_KP + d);
        let kd = param(P_KD + d);
        // The derivative term acts on the filtered velocity at the end of the step (implicit part).
        let filtered = (1.0 - share) * state(S_QD_FILTERED + d) + share * qd[d];
        // The effort limit bounds the position loop; the gravity compensation comes on top.
        let drive = kp * (delayed[d] - (q[d] + param(P_Q_OFFSET + d))) - kd * filtered + integral_term(d);
        let effort = DOF_EFFORT[d];
        if (abs(drive) <= effort) {
            drive_linear[d] = true;
            sys_a[d * STRIDE + d] += h * share * kd + h * h * kp;
            rhs[d] += h * (drive + comp[d]) - h * h * kp * qd[d];
            drive_tau[d] = drive + comp[d];
        } else {
            let sat = min(max(drive, -effort), effort) + comp[d];
            rhs[d] += h * sat;
            drive_tau[d] = sat;
        }
    }
    for (var d = 0u; d < N_DOFS; d++) {
        let c = param(P_DAMPING + d);
        sys_a[d * STRIDE + d] += h * c;
        rhs[d] -= h * c * qd[d];
    }
}

fn applied_torque(h: f32) {
    let share = filter_share(h);
    for (var k = 0u; k < N_ROBOT_DOFS; k++) {
        let d = ROBOT_DOFS[k];
        var t = drive_tau[d];
        if (drive_linear[d]) {
            t = drive_tau[d] - share * param(P_KD + d) * (qd_new[d] - qd[d]) - param(P_KP + d) * h * qd_new[d];
        }
        set_state(S_TAU_ACTUATOR + d, t);
    }
}

fn filter_velocity(h: f32) {
    let share = filter_share(h);
    for (var d = 0u; d < N_DOFS; d++) {
        set_state(S_QD_FILTERED + d, (1.0 - share) * state(S_QD_FILTERED + d) + share * qd_new[d]);
    }
}

struct JointRow {
    dof: u32,
    lo: f32,
    hi: f32,
    target_velocity: f32,
}

var<private> rows: array<JointRow, MAX_ROWS>;

fn joint_rows(h: f32) -> u32 {
    var n = 0u;
    let inf = 3.4028235e38;
    for (var d = 0u; d < N_DOFS; d++) {
        let f = param(P_FRICTION + d);
        if (f > 0.0) {
            rows[n] = JointRow(d, -h * f, h * f, 0.0);
            n++;
        }
        let next = q[d] + h * qd_new[d];
        if (next < DOF_LOWER[d]) {
            rows[n] = JointRow(d, 0.0, inf, (DOF_LOWER[d] - q[d]) / h);
            n++;
        } else if (next > DOF_UPPER[d]) {
            rows[n] = JointRow(d, -inf, 0.0, (DOF_UPPER[d] - q[d]) / h);
            n++;
        }
    }
    return n;
}
