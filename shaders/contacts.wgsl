// Mirror of src/physics/contacts.rs: narrow phase per contact slot, the compliant normal law and the
// Cundall-Strack tangential spring, linearised into the implicit step; then the forces the step applied
// and the new spring stretches. The relative-velocity Jacobian of a contact is recomputed in
// `finish_contacts` rather than stored (the kinematics have not changed in between).

var<private> c_active: array<bool, MAX_CONTACTS>;
var<private> c_normal: array<vec3<f32>, MAX_CONTACTS>;
var<private> c_point: array<vec3<f32>, MAX_CONTACTS>;
var<private> c_penetration: array<f32, MAX_CONTACTS>;
var<private> c_spring: array<vec3<f32>, MAX_CONTACTS>;
var<private> c_slipping: array<bool, MAX_CONTACTS>;
var<private> c_slip_force: array<vec3<f32>, MAX_CONTACTS>;
// Forces on the robot and their points, for sensing.
var<private> f_force: array<vec3<f32>, MAX_CONTACTS>;
var<private> f_point: array<vec3<f32>, MAX_CONTACTS>;

fn collider_pose(c: u32) -> Transform {
    return compose(kin_x[COLL_BODY[c]], COLL_POSE[c]);
}

// Shape size of a collider, with the handle's per-environment radius and half length.
fn collider_size(c: u32) -> vec3<f32> {
    if (i32(c) == HANDLE_COLLIDER) {
        return vec3<f32>(param(P_HANDLE_RADIUS), param(P_HANDLE_HALF_LENGTH), 0.0);
    }
    return COLL_SIZE[c];
}

fn slot_geometry(slot: u32) -> Contact {
    let a = SLOT_A[slot];
    let b = SLOT_B[slot];
    let xa = collider_pose(a);
    let xb = collider_pose(b);
    let sa = collider_size(a);
    let sb = collider_size(b);
    let ka = COLL_SHAPE[a];
    let kb = COLL_SHAPE[b];
    let corner = SLOT_CORNER[slot];
    if (ka == SHAPE_BOX && kb == SHAPE_BOX) {
        let k = u32(corner);
        var sx = -1.0;
        var sy = -1.0;
        var sz = -1.0;
        if ((k & 1u) != 0u) { sx = 1.0; }
        if ((k & 2u) != 0u) { sy = 1.0; }
        if ((k & 4u) != 0u) { sz = 1.0; }
        let c = vec3<f32>(sa.x * sx, sa.y * sy, sa.z * sz);
        return point_box(point(xa, c), xb, sb);
    }
    if (ka == SHAPE_BOX && kb == SHAPE_CAPSULE) {
        return box_capsule(xa, sa, xb, sb.x, sb.y);
    }
    if (ka == SHAPE_CAPSULE && kb == SHAPE_BOX) {
        return capsule_box(xa, sa.x, sa.y, xb, sb);
    }
    if (ka == SHAPE_SPHERE && kb == SHAPE_BOX) {
        return sphere_box(xa.pos, sa.x, xb, sb);
    }
    if (ka == SHAPE_CAPSULE && kb == SHAPE_CAPSULE) {
        return capsule_capsule(xa, sa.x, sa.y, xb, sb.x, sb.y);
    }
    // Sphere against capsule: the scene builder admits no other pair.
    return capsule_capsule(xa, sa.x, 0.0, xb, sb.x, sb.y);
}

fn boxes_apart(slot: u32) -> bool {
    let a = SLOT_A[slot];
    let b = SLOT_B[slot];
    if (COLL_SHAPE[a] != SHAPE_BOX || COLL_SHAPE[b] != SHAPE_BOX) {
        return false;
    }
    let centre = point(kin_x[COLL_BODY[a]], COLL_POSE[a].pos);
    return point_box(centre, collider_pose(b), COLL_SIZE[b]).distance > length(COLL_SIZE[a]);
}

// J_a(p) - J_b(p) over the DOFs, for the robot collider A and the cabinet collider B of `slot`.
fn contact_jacobian(slot: u32, p: vec3<f32>, jac: ptr<function, array<vec3<f32>, MAX_DOFS>>) {
    point_jacobian(COLL_BODY[SLOT_A[slot]], p);
    *jac = jac_lin;
    point_jacobian(COLL_BODY[SLOT_B[slot]], p);
    for (var d = 0u; d < N_DOFS; d++) {
        (*jac)[d] -= jac_lin[d];
    }
}

fn add_contacts(h: f32) {
    let stiffness = param(P_CONTACT_STIFFNESS);
    let damping = param(P_CONTACT_DAMPING);
    let kt = param(P_CONTACT_TANGENTIAL_STIFFNESS);
    let ct = param(P_CONTACT_TANGENTIAL_DAMPING);
    let mu = param(P_CONTACT_FRICTION);
    var corners_apart = false;
    for (var slot = 0u; slot < N_SLOTS; slot++) {
        c_active[slot] = false;
        let corner = SLOT_CORNER[slot];
        if (corner >= 0) {
            if (corner == 0) {
                corners_apart = boxes_apart(slot);
            }
            if (corners_apart) {
                continue;
            }
        }
        let geo = slot_geometry(slot);
        if (!(geo.distance < 0.0)) {
            continue;
        }
        let p = (geo.point_a + geo.point_b) * 0.5;
        var jac: array<vec3<f32>, MAX_DOFS>;
        contact_jacobian(slot, p, &jac);
        var v = vec3<f32>(0.0);
        for (var d = 0u; d < N_DOFS; d++) {
            v += jac[d] * qd[d];
        }
        let nrm = geo.normal;
        let pen = -geo.distance;
        let vn = dot(nrm, v);
        let fn_trial = stiffness * pen - damping * vn;
        if (!(fn_trial > 0.0)) {
            continue;
        }
        let u0 = state_vec3(S_SPRING + 3u * slot);
        let spring = u0 - nrm * dot(nrm, u0);
        let vt = v - nrm * vn;
        let ft_trial = -(spring * kt) - vt * ct;
        let cap = mu * fn_trial;
        let ft_mag = length(ft_trial);
        let slipping = ft_mag > cap;
        var slip_force = vec3<f32>(0.0);
        if (slipping) {
            slip_force = ft_trial * (cap / ft_mag);
        }
        let gn = h * damping + h * h * stiffness;
        let gt = h * ct + h * h * kt;
        var jn: array<f32, MAX_DOFS>;
        for (var d = 0u; d < N_DOFS; d++) {
            jn[d] = dot(nrm, jac[d]);
        }
        for (var r = 0u; r < N_DOFS; r++) {
            rhs[r] += h * jn[r] * fn_trial - h * h * stiffness * jn[r] * vn;
            if (slipping) {
                rhs[r] += h * dot(jac[r], slip_force);
            } else {
                rhs[r] += h * dot(jac[r], ft_trial) - h * h * kt * dot(jac[r], vt);
            }
            for (var c = 0u; c < N_DOFS; c++) {
                let nn = jn[r] * jn[c];
                var val = gn * nn;
                if (!slipping) {
                    val += gt * (dot(jac[r], jac[c]) - nn);
                }
                sys_a[r * STRIDE + c] += val;
            }
        }
        c_active[slot] = true;
        c_normal[slot] = nrm;
        c_point[slot] = p;
        c_penetration[slot] = pen;
        c_spring[slot] = spring;
        c_slipping[slot] = slipping;
        c_slip_force[slot] = slip_force;
    }
}

fn finish_contacts(h: f32) -> u32 {
    let stiffness = param(P_CONTACT_STIFFNESS);
    let damping = param(P_CONTACT_DAMPING);
    let kt = param(P_CONTACT_TANGENTIAL_STIFFNESS);
    let ct = param(P_CONTACT_TANGENTIAL_DAMPING);
    let mu = param(P_CONTACT_FRICTION);
    var k = 0u;
    for (var slot = 0u; slot < N_SLOTS; slot++) {
        if (!c_active[slot]) {
            set_state_vec3(S_SPRING + 3u * slot, vec3<f32>(0.0));
            set_state(S_CONTACT_FORCE + slot, 0.0);
            continue;
        }
        var jac: array<vec3<f32>, MAX_DOFS>;
        contact_jacobian(slot, c_point[slot], &jac);
        var v = vec3<f32>(0.0);
        for (var d = 0u; d < N_DOFS; d++) {
            v += jac[d] * qd_new[d];
        }
        let nrm = c_normal[slot];
        let vn = dot(nrm, v);
        let fn_ = max(stiffness * c_penetration[slot] - (damping + h * stiffness) * vn, 0.0);
        let vt = v - nrm * vn;
        let cap = mu * fn_;
        var ft: vec3<f32>;
        var spring: vec3<f32>;
        if (c_slipping[slot]) {
            let dir = normalize_or_zero(c_slip_force[slot]);
            ft = dir * cap;
            spring = -(dir * (cap / kt));
        } else {
            let u = c_spring[slot] + vt * h;
            ft = -(u * kt) - vt * ct;
            let mag = length(ft);
            if (mag > cap) {
                let dir = ft * (1.0 / mag);
                ft = dir * cap;
                spring = -(dir * (cap / kt));
            } else {
                spring = u;
            }
        }
        set_state_vec3(S_SPRING + 3u * slot, spring);
        set_state(S_CONTACT_FORCE + slot, fn_);
        f_force[k] = nrm * fn_ + ft;
        f_point[k] = c_point[slot];
        k++;
    }
    return k;
}
