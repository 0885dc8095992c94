// Mirror of src/physics/dynamics.rs: world-frame inertias, the mass matrix by CRBA into `sys_a`, bias
// forces by RNEA, gravity torques from subtree masses and first moments.

struct WorldInertia {
    mass: f32,
    com: vec3<f32>,
    inertia: mat3x3<f32>,
}

var<private> world: array<WorldInertia, MAX_BODIES>;

fn combine(a: WorldInertia, o: WorldInertia) -> WorldInertia {
    let mass = a.mass + o.mass;
    if (!(mass > 0.0)) {
        return a;
    }
    let com = (a.com * a.mass + o.com * o.mass) * (1.0 / mass);
    let inertia = a.inertia + parallel_axis(a.mass, a.com - com) + o.inertia + parallel_axis(o.mass, o.com - com);
    return WorldInertia(mass, com, inertia);
}

// The true bodies of this environment: mass and rotational inertia scaled per body.
fn world_inertias() {
    for (var b = 0u; b < N_BODIES; b++) {
        let ms = param(P_MASS_SCALE + b);
        let x = kin_x[b];
        let inertia = BODY_INERTIA[b] * (ms * param(P_INERTIA_SCALE + b));
        world[b] = WorldInertia(BODY_MASS[b] * ms, point(x, BODY_COM[b]), x.rot * inertia * transpose(x.rot));
    }
}

fn mass_matrix() {
    for (var r = 0u; r < N_DOFS; r++) {
        for (var c = 0u; c < N_DOFS; c++) {
            sys_a[r * STRIDE + c] = 0.0;
        }
    }
    var composite = world;
    for (var k = 0u; k < N_BODIES; k++) {
        let b = N_BODIES - 1u - k;
        let p = BODY_PARENT[b];
        if (p >= 0) {
            composite[u32(p)] = combine(composite[u32(p)], composite[b]);
        }
    }
    for (var j = 0u; j < N_BODIES; j++) {
        if (BODY_PARENT[j] < 0) {
            continue;
        }
        let s = composite[j];
        let aj = kin_axis[j];
        var lin_momentum: vec3<f32>;
        var ang_momentum_com: vec3<f32>;
        if (BODY_KIND[j] == JOINT_REVOLUTE) {
            lin_momentum = cross(aj, s.com - kin_x[j].pos) * s.mass;
            ang_momentum_com = s.inertia * aj;
        } else {
            lin_momentum = aj * s.mass;
            ang_momentum_com = vec3<f32>(0.0);
        }
        var i = j;
        loop {
            let parent = BODY_PARENT[i];
            if (parent < 0) {
                break;
            }
            let ai = kin_axis[i];
            var mij: f32;
            if (BODY_KIND[i] == JOINT_REVOLUTE) {
                mij = dot(ai, ang_momentum_com + cross(s.com - kin_x[i].pos, lin_momentum));
            } else {
                mij = dot(ai, lin_momentum);
            }
            let v = mij * BODY_GAIN[i] * BODY_GAIN[j];
            sys_a[BODY_DOF[i] * STRIDE + BODY_DOF[j]] += v;
            if (i != j) {
                sys_a[BODY_DOF[j] * STRIDE + BODY_DOF[i]] += v;
            }
            i = u32(parent);
        }
    }
}

// RNEA at zero acceleration: c(q, qd) + g(q) into `bias`.
fn bias_forces(gravity: vec3<f32>) {
    var w: array<vec3<f32>, MAX_BODIES>;
    var dw: array<vec3<f32>, MAX_BODIES>;
    var acc: array<vec3<f32>, MAX_BODIES>;
    var f: array<vec3<f32>, MAX_BODIES>;
    var n: array<vec3<f32>, MAX_BODIES>;
    for (var b = 0u; b < N_BODIES; b++) {
        let pi = BODY_PARENT[b];
        if (pi < 0) {
            w[b] = vec3<f32>(0.0);
            dw[b] = vec3<f32>(0.0);
            acc[b] = -gravity;
            continue;
        }
        let p = u32(pi);
        let rate = qd[BODY_DOF[b]] * BODY_GAIN[b];
        let a = kin_axis[b];
        let r = kin_x[b].pos - kin_x[p].pos;
        let base = acc[p] + cross(dw[p], r) + cross(w[p], cross(w[p], r));
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            w[b] = w[p] + a * rate;
            dw[b] = dw[p] + cross(w[p], a * rate);
            acc[b] = base;
        } else {
            w[b] = w[p];
            dw[b] = dw[p];
            acc[b] = base + cross(w[p], a * rate) * 2.0;
        }
        let wi = world[b];
        let rc = wi.com - kin_x[b].pos;
        let acom = acc[b] + cross(dw[b], rc) + cross(w[b], cross(w[b], rc));
        let force = acom * wi.mass;
        let iw = wi.inertia * w[b];
        f[b] = force;
        n[b] = wi.inertia * dw[b] + cross(w[b], iw) + cross(rc, force);
    }
    for (var d = 0u; d < N_DOFS; d++) {
        bias[d] = 0.0;
    }
    for (var k = 0u; k < N_BODIES; k++) {
        let b = N_BODIES - 1u - k;
        let pi = BODY_PARENT[b];
        if (pi < 0) {
            continue;
        }
        let p = u32(pi);
        let a = kin_axis[b];
        var t: f32;
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            t = dot(a, n[b]);
        } else {
            t = dot(a, f[b]);
        }
        bias[BODY_DOF[b]] += t * BODY_GAIN[b];
        if (BODY_PARENT[p] >= 0) {
            let r = kin_x[b].pos - kin_x[p].pos;
            let fb = f[b];
            let nb = n[b];
            f[p] += fb;
            n[p] += nb + cross(r, fb);
        }
    }
}

// Gravity torques of the robot's own nominal model (masses unscaled, no payload) into `g_model`.
fn gravity_model(gravity: vec3<f32>) {
    var mass: array<f32, MAX_BODIES>;
    var moment: array<vec3<f32>, MAX_BODIES>;
    for (var b = 0u; b < N_BODIES; b++) {
        mass[b] = BODY_MASS[b];
        moment[b] = point(kin_x[b], BODY_COM[b]) * BODY_MASS[b];
    }
    for (var d = 0u; d < N_DOFS; d++) {
        g_model[d] = 0.0;
    }
    for (var k = 0u; k < N_BODIES; k++) {
        let b = N_BODIES - 1u - k;
        let pi = BODY_PARENT[b];
        if (pi < 0) {
            continue;
        }
        let p = u32(pi);
        let a = kin_axis[b];
        let weight = -gravity;
        var t: f32;
        if (BODY_KIND[b] == JOINT_REVOLUTE) {
            t = dot(a, cross(moment[b] - kin_x[b].pos * mass[b], weight));
        } else {
            t = dot(a, weight * mass[b]);
        }
        g_model[BODY_DOF[b]] += t * BODY_GAIN[b];
        let mb = mass[b];
        let hb = moment[b];
        mass[p] += mb;
        moment[p] += hb;
    }
}
