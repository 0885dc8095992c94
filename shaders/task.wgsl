// Mirror of src/task/{observation,reward,abstract_state,randomization}.rs and of the per-environment
// bookkeeping of src/task/env.rs: actions onto targets with action noise, then after the control step
// the features, reward, abstract state, observation with sensor noise, and at an episode's end the
// statistics, a fresh Table I draw and the reset, all on the device. The T_*/R_*/DR_*/F_* constants come
// from src/task/gpu.rs.

@group(0) @binding(7) var<storage, read_write> actions: array<f32>;
@group(0) @binding(8) var<storage, read_write> task_state: array<f32>;
@group(0) @binding(9) var<storage, read_write> outputs: array<f32>;
@group(0) @binding(10) var<storage, read_write> nominal: array<f32>;

fn ts(w: u32) -> f32 { return task_state[w * control.n_envs + ENV]; }
fn set_ts(w: u32, v: f32) { task_state[w * control.n_envs + ENV] = v; }
fn set_out(w: u32, v: f32) { outputs[w * control.n_envs + ENV] = v; }
fn set_param(w: u32, v: f32) { params_buf[w * control.n_envs + ENV] = v; }

// ---- observation.rs

struct Features {
    base: Transform,
    left_point: vec3<f32>,
    right_point: vec3<f32>,
    grasp_point: vec3<f32>,
    handle_point: vec3<f32>,
    gripper_y: vec3<f32>,
    gripper_z: vec3<f32>,
    drawer_x: vec3<f32>,
    drawer_z: vec3<f32>,
    opening: f32,
    opening_rate: f32,
}

// Features of the positions in `q` (private) and the velocities in `qd`.
fn features() -> Features {
    forward_kinematics();
    let wrist = kin_x[F_WRIST].pos;
    let left_point = kin_x[F_LEFT_FINGER].pos * 1.55 - wrist * 0.55;
    let right_point = kin_x[F_RIGHT_FINGER].pos * 1.55 - wrist * 0.55;
    let e = kin_x[ENDPOINT_BODY].rot;
    let d = kin_x[F_DRAWER_BODY].rot;
    return Features(
        root_pose(0u),
        left_point,
        right_point,
        (left_point + right_point) * 0.5,
        compose(kin_x[F_HANDLE_BODY], F_HANDLE_LOCAL).pos,
        e[1],
        e[2],
        d[0],
        d[2],
        q[DRAWER_DOF],
        qd[DRAWER_DOF]);
}

fn scaled(v: f32, lo: f32, hi: f32) -> f32 {
    return 2.0 * (v - lo) / (hi - lo) - 1.0;
}

fn observe(f: Features) -> array<f32, OBS_DIM> {
    var o: array<f32, OBS_DIM>;
    let rt = transpose(f.base.rot);
    if (!T_PAPER) {
        for (var i = 0u; i < N_ARM_DOFS; i++) {
            let d = ARM_DOFS[i];
            o[i] = scaled(q[d], DOF_LOWER[d], DOF_UPPER[d]);
        }
        let lo = DOF_LOWER[GRIPPER_DOF];
        let hi = DOF_UPPER[GRIPPER_DOF];
        let qg = q[GRIPPER_DOF];
        o[7] = scaled(qg, lo, hi);
        let qr = F_RIGHT_GAIN * qg;
        let a = F_RIGHT_GAIN * hi;
        let b = F_RIGHT_GAIN * lo;
        o[8] = scaled(qr, min(a, b), max(a, b));
        let h = rt * (f.handle_point - f.grasp_point);
        let lr = rt * (f.left_point - f.right_point);
        o[9] = h.x; o[10] = h.y; o[11] = h.z;
        o[12] = lr.x; o[13] = lr.y; o[14] = lr.z;
    } else {
        for (var i = 0u; i < 6u; i++) {
            o[i] = q[PAPER_DOFS[i]];
        }
        let h = inv_point(f.base, f.handle_point);
        let l = inv_point(f.base, f.left_point);
        let r = inv_point(f.base, f.right_point);
        o[6] = h.x; o[7] = h.y; o[8] = h.z;
        o[9] = l.x; o[10] = l.y; o[11] = l.z;
        o[12] = r.x; o[13] = r.y; o[14] = r.z;
    }
    o[15] = f.opening;
    return o;
}

// ---- reward.rs

fn signed_square(v: f32) -> f32 {
    return sign(v) * v * v;
}

fn reward(f: Features) -> f32 {
    let d = f.grasp_point - f.handle_point;
    var dist = (0.2 - abs(d.z)) + (0.4 - 2.0 * abs(d.x - R_DIST_OFFSET)) + (0.2 - abs(d.y));
    if (dist > 0.6) {
        dist *= 2.0;
    }
    let d1 = dot(f.gripper_z, -f.drawer_x);
    let d2 = dot(f.gripper_y, f.drawer_z);
    let rot = 0.5 * (signed_square(d1) + signed_square(d2));
    let straddles = f.left_point.z > f.handle_point.z && f.right_point.z < f.handle_point.z;
    var around = 0.0;
    if (straddles) {
        around = 0.5;
    }
    let behind = d.x < 0.0 && d.x > -0.03;
    var finger = 0.0;
    if (behind && abs(d.y) < 0.07 && straddles) {
        finger = (0.07 - abs(d.y)) + 2.0 * (0.04 - abs(f.left_point.z - f.handle_point.z)) + 2.0 * (0.04 - abs(f.right_point.z - f.handle_point.z));
    }
    var action_sq = 0.0;
    for (var j = 0u; j < T_ACTION_DIM; j++) {
        let a = actions[ENV * T_ACTION_DIM + j];
        action_sq += a * a;
    }
    var bonus = 0.0;
    for (var k = 0u; k < BONUS_N; k++) {
        if (f.opening > BONUS_ABOVE[k]) {
            bonus = BONUS_VALUE[k];
            break;
        }
    }
    let t_dist = R_DIST * dist;
    let t_rot = R_ROT * rot;
    let t_around = R_AROUND * around;
    let t_open = R_OPEN * f.opening;
    let t_finger = R_FINGER * finger;
    let t_action = -R_ACTION * action_sq;
    return t_dist + t_rot + t_around + t_open + t_finger + t_action + bonus;
}

// ---- abstract_state.rs

fn abstract_state(opening_rate: f32) -> u32 {
    var touching = false;
    for (var k = 0u; k < N_SLOTS; k++) {
        touching = touching || state(S_CONTACT_FORCE + k) > AS_CONTACT;
    }
    if (!touching) {
        return 0u;
    }
    if (opening_rate > AS_PULL) {
        return 2u;
    }
    return 1u;
}

// ---- randomization.rs

fn additive(d: ptr<function, Draws>, mean: f32, spread: f32) -> f32 {
    return mean + spread * normal(d);
}

fn scaling(d: ptr<function, Draws>, mean: f32, spread: f32) -> f32 {
    return max(1.0 + additive(d, mean, spread), 0.05);
}

fn nominal_param(w: u32) -> f32 {
    return nominal[w];
}

// Writes this environment's parameters for `episode` (nominal when randomisation is off).
fn randomize(episode: u32) {
    for (var w = 0u; w < PARAMS_WORDS; w++) {
        set_param(w, nominal_param(w));
    }
    if (!DR_ENABLED) {
        return;
    }
    var d = draws_new(SEED_LO, SEED_HI, ENV, episode, 1u);
    for (var axis = 0u; axis < 3u; axis++) {
        set_param(P_CABINET_BASE + axis, nominal_param(P_CABINET_BASE + axis) + additive(&d, DR_CABINET_MEAN[axis], DR_CABINET_STD[axis]));
    }
    for (var b = 0u; b < N_BODIES; b++) {
        let s = scaling(&d, DR_INERTIA.x, DR_INERTIA.y);
        if (BODY_IS_ROBOT[b] && BODY_PARENT[b] >= 0) {
            set_param(P_INERTIA_SCALE + b, nominal_param(P_INERTIA_SCALE + b) * s);
        }
    }
    let baxter_friction = scaling(&d, DR_BAXTER_FRICTION.x, DR_BAXTER_FRICTION.y);
    for (var k = 0u; k < N_ROBOT_DOFS; k++) {
        let dof = ROBOT_DOFS[k];
        set_param(P_DAMPING + dof, nominal_param(P_DAMPING + dof) * baxter_friction);
        set_param(P_FRICTION + dof, nominal_param(P_FRICTION + dof) * baxter_friction);
    }
    let cabinet_friction = scaling(&d, DR_CABINET_FRICTION.x, DR_CABINET_FRICTION.y);
    set_param(P_DAMPING + DRAWER_DOF, nominal_param(P_DAMPING + DRAWER_DOF) * cabinet_friction);
    set_param(P_FRICTION + DRAWER_DOF, nominal_param(P_FRICTION + DRAWER_DOF) * cabinet_friction);
    set_param(P_CONTACT_FRICTION, nominal_param(P_CONTACT_FRICTION) * cabinet_friction);
    let mass = scaling(&d, DR_CABINET_MASS.x, DR_CABINET_MASS.y);
    set_param(P_MASS_SCALE + F_DRAWER_BODY, nominal_param(P_MASS_SCALE + F_DRAWER_BODY) * mass);
}

fn observation_noise(o: ptr<function, array<f32, OBS_DIM>>, episode: u32, step: u32) {
    if (OBS_NOISE == 0.0) {
        return;
    }
    var d = draws_new(SEED_LO, SEED_HI, ENV, episode, 3u);
    d.counter.x = step * 48u;
    for (var i = 0u; i < OBS_DIM; i++) {
        (*o)[i] += OBS_NOISE * normal(&d);
    }
}

// ---- env.rs: actions onto position targets, before the control step.

@compute @workgroup_size(WORKGROUP_SIZE)
fn apply_actions(@builtin(global_invocation_id) id: vec3<u32>) {
    ENV = id.x;
    if (ENV >= n_envs()) {
        return;
    }
    let episode = u32(ts(TS_EPISODE));
    let step = u32(ts(TS_STEP));
    var noise: array<f32, 8>;
    if (DR_ENABLED && !(DR_ACTIONS.y == 0.0 && DR_ACTIONS.x == 0.0)) {
        var d = draws_new(SEED_LO, SEED_HI, ENV, episode, 2u);
        d.counter.x = step * 48u;
        for (var j = 0u; j < T_ACTION_DIM; j++) {
            noise[j] = additive(&d, DR_ACTIONS.x, DR_ACTIONS.y);
        }
    }
    let scale = T_DT * T_ACTION_SPEED;
    for (var i = 0u; i < N_ACTION_DOFS; i++) {
        let dof = ACTION_DOFS[i];
        let a = actions[ENV * T_ACTION_DIM + i] + noise[i];
        let t = state(S_Q_TARGET + dof) + scale * clamp(a, -1.0, 1.0);
        set_state(S_Q_TARGET + dof, clamp(t, DOF_LOWER[dof], DOF_UPPER[dof]));
    }
    var open_fraction = 0.0;
    if (!T_PAPER) {
        open_fraction = 0.5 * (clamp(actions[ENV * T_ACTION_DIM + 7u] + noise[7], -1.0, 1.0) + 1.0);
    } else {
        if (ts(TS_GRIP_DIST) < T_AUTO_GRIP) {
            set_ts(TS_GRIPPED, 1.0);
        }
        if (ts(TS_GRIPPED) == 0.0) {
            open_fraction = 1.0;
        }
    }
    let lo = DOF_LOWER[GRIPPER_DOF];
    let hi = DOF_UPPER[GRIPPER_DOF];
    set_state(S_Q_TARGET + GRIPPER_DOF, lo + open_fraction * (hi - lo));
}

fn load_positions() {
    for (var d = 0u; d < MAX_DOFS; d++) {
        q[d] = state(S_Q + d);
        qd[d] = state(S_QD + d);
    }
}

// ---- env.rs: after the control step.

@compute @workgroup_size(WORKGROUP_SIZE)
fn task_observe(@builtin(global_invocation_id) id: vec3<u32>) {
    ENV = id.x;
    if (ENV >= n_envs()) {
        return;
    }
    load_positions();
    let f = features();
    let r = reward(f);
    let a_state = abstract_state(f.opening_rate);
    let step = u32(ts(TS_STEP)) + 1u;
    let ret = ts(TS_RETURN) + r;
    var episode = u32(ts(TS_EPISODE));
    let guard = f32(guard_resets[ENV]);
    let failed = guard != ts(TS_GUARD_SEEN);
    set_ts(TS_GUARD_SEEN, guard);
    set_out(O_REWARD, r);
    set_out(O_STATE, f32(a_state));
    set_out(O_OPENING, f.opening);
    for (var k = 0u; k < 3u; k++) {
        set_out(O_WRENCH + k, state(S_CONTACT_WRENCH + k));
        set_out(O_EST + k, state(S_ESTIMATED_WRENCH + k));
    }
    set_ts(TS_STEP, f32(step));
    set_ts(TS_RETURN, ret);
    set_ts(TS_GRIP_DIST, length(f.grasp_point - f.handle_point));
    var o = observe(f);
    observation_noise(&o, episode, step);
    set_out(O_DONE, 0.0);
    if (failed || step >= T_EPISODE_STEPS) {
        set_out(O_DONE, 1.0);
        set_out(O_END_EPISODE, f32(episode));
        set_out(O_END_RETURN, ret);
        set_out(O_END_OPENING, f.opening);
        set_out(O_SUCCESS, select(0.0, 1.0, !failed && f.opening >= T_SUCCESS_OPENING));
        set_out(O_FAILURE, select(0.0, 1.0, failed));
        for (var i = 0u; i < OBS_DIM; i++) {
            set_out(O_FINAL_OBS + i, o[i]);
        }
        // The next episode: fresh parameters, the reset state, its first observation.
        episode += 1u;
        randomize(episode);
        reset_env();
        status[ENV] = 0u;
        load_positions();
        let f0 = features();
        set_ts(TS_EPISODE, f32(episode));
        set_ts(TS_STEP, 0.0);
        set_ts(TS_RETURN, 0.0);
        set_ts(TS_GRIPPED, 0.0);
        set_ts(TS_GRIP_DIST, length(f0.grasp_point - f0.handle_point));
        o = observe(f0);
        observation_noise(&o, episode, 0u);
    }
    for (var i = 0u; i < OBS_DIM; i++) {
        set_out(O_OBS + i, o[i]);
    }
}
