// Mirror of src/physics/collision.rs: the narrow phase (signed distance, normal and witness points of a
// point or sphere against a box, a capsule against a box, a capsule against a capsule), function for
// function and in the same operation order, so that the f32 results agree with the Rust f32 ones to
// rounding (tests/gpu_collision.rs holds them to that). Read the Rust file for the derivations.
//
// Conventions (A is the first shape of the function name): distance > 0 is the gap, < 0 the penetration
// depth; `normal` is a world unit vector from B toward A; `point_a` lies on A, `point_b` on B;
// point_a - point_b = distance * normal.
//
// Differences from the Rust text, none numerical: the helpers that Rust names `sign`, `flipped`,
// `inflated` and `to_world` are `sign_pm` (WGSL has a builtin `sign` with another value at 0),
// `contact_flipped`, `contact_inflated` and `contact_to_world`; tuples are vec2 (s, t) and (t, f);
// `capsule_box` runs the separating-axis branch only when it is taken (Rust computes both and picks).

struct Contact {
    distance: f32,
    normal: vec3<f32>,
    point_a: vec3<f32>,
    point_b: vec3<f32>,
}

// f32::EPSILON, exactly (2^-23).
const F32_EPSILON: f32 = 1.1920928955078125e-7;

fn contact_flipped(c: Contact) -> Contact {
    return Contact(c.distance, -c.normal, c.point_b, c.point_a);
}

fn contact_inflated(c: Contact, radius: f32) -> Contact {
    return Contact(c.distance - radius, c.normal, c.point_a - c.normal * radius, c.point_b);
}

fn contact_to_world(c: Contact, pose: Transform) -> Contact {
    return Contact(c.distance, pose.rot * c.normal, point(pose, c.point_a), point(pose, c.point_b));
}

fn contact_tolerance(scale: f32) -> f32 {
    return 256.0 * F32_EPSILON * max(scale, 1e-3);
}

fn safe_div(a: f32, b: f32) -> f32 {
    let bb = select(1e-30, b, abs(b) > 1e-30);
    return a / bb;
}

// +1 or -1 (+1 for zero).
fn sign_pm(x: f32) -> f32 {
    return select(1.0, -1.0, x < 0.0);
}

fn clamp_box(p: vec3<f32>, half: vec3<f32>) -> vec3<f32> {
    return clamp(p, -half, half);
}

fn axis(i: u32) -> vec3<f32> {
    var v = vec3<f32>(0.0);
    v[i] = 1.0;
    return v;
}

fn any_perpendicular(v: vec3<f32>) -> vec3<f32> {
    let a = abs(v);
    let other = select(select(axis(2u), axis(1u), a.y <= a.z), axis(0u), a.x <= a.y && a.x <= a.z);
    let p = normalize_or_zero(cross(v, other));
    return select(axis(0u), p, dot(p, p) > 0.0);
}

fn point_box_local(p: vec3<f32>, half: vec3<f32>, tol: f32) -> Contact {
    let c = clamp_box(p, half);
    let d = p - c;
    let gap = length(d);

    var best = 0u;
    var best_s = half.x - abs(p.x);
    for (var i = 1u; i < 3u; i++) {
        let s = half[i] - abs(p[i]);
        if (s < best_s) {
            best = i;
            best_s = s;
        }
    }
    let face_sign = sign_pm(p[best]);
    let face_normal = axis(best) * face_sign;
    var on_face = c;
    on_face[best] = face_sign * half[best];

    if (gap > tol) {
        return Contact(gap, d * (1.0 / gap), p, c);
    }
    return Contact(-best_s, face_normal, p, on_face);
}

fn point_box(p: vec3<f32>, box_pose: Transform, half: vec3<f32>) -> Contact {
    let tol = contact_tolerance(half.x + half.y + half.z);
    return contact_to_world(point_box_local(inv_point(box_pose, p), half, tol), box_pose);
}

fn sphere_box(center: vec3<f32>, radius: f32, box_pose: Transform, half: vec3<f32>) -> Contact {
    let tol = contact_tolerance(half.x + half.y + half.z + radius);
    return contact_to_world(contact_inflated(point_box_local(inv_point(box_pose, center), half, tol), radius), box_pose);
}

// Closest points between p1 + s (q1 - p1) and p2 + t (q2 - p2): returns (s, t).
fn closest_segment_segment(p1: vec3<f32>, q1: vec3<f32>, p2: vec3<f32>, q2: vec3<f32>) -> vec2<f32> {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let b = dot(d1, d2);
    let c = dot(d1, r);
    let f = dot(d2, r);
    let eps = F32_EPSILON;
    let scale = max(max(a, e), 1e-30);
    let a_ok = a > eps * scale;
    let e_ok = e > eps * scale;
    let n = cross(d1, d2);
    let denom = dot(n, n);
    let parallel = denom <= eps * a * e;
    let s_general = clamp(safe_div(dot(n, cross(d2, r)), denom), 0.0, 1.0);
    let s_p2 = safe_div(-c, a);
    let s_q2 = safe_div(b - c, a);
    let lo = max(min(s_p2, s_q2), 0.0);
    let hi = min(max(s_p2, s_q2), 1.0);
    let s_parallel = clamp((lo + hi) * 0.5, 0.0, 1.0);
    let s0 = select(select(s_general, s_parallel, parallel), 0.0, !a_ok);
    let t = select(0.0, clamp(safe_div(b * s0 + f, e), 0.0, 1.0), e_ok);
    let s = select(0.0, clamp(safe_div(b * t - c, a), 0.0, 1.0), a_ok);
    return vec2<f32>(s, t);
}

fn capsule_capsule(pose_a: Transform, radius_a: f32, half_length_a: f32, pose_b: Transform, radius_b: f32, half_length_b: f32) -> Contact {
    let za = vec3<f32>(0.0, 0.0, half_length_a);
    let zb = vec3<f32>(0.0, 0.0, half_length_b);
    let p1 = point(pose_a, -za);
    let q1 = point(pose_a, za);
    let p2 = point(pose_b, -zb);
    let q2 = point(pose_b, zb);
    let st = closest_segment_segment(p1, q1, p2, q2);
    let c1 = p1 + (q1 - p1) * st.x;
    let c2 = p2 + (q2 - p2) * st.y;
    let d = c1 - c2;
    let gap = length(d);
    let tol = contact_tolerance(half_length_a + half_length_b + radius_a + radius_b);

    let cr = normalize_or_zero(cross(q1 - p1, q2 - p2));
    let fb = select(any_perpendicular(q1 - p1), cr, dot(cr, cr) > 0.0);
    let fallback = select(fb, -fb, dot(fb, d) < 0.0);
    let normal = select(fallback, d * (1.0 / gap), gap > tol);
    let core = select(dot(d, normal), gap, gap > tol);
    return Contact(core - radius_a - radius_b, normal, c1 - normal * radius_a, c2 + normal * radius_b);
}

// Squared distance from a + t d to the box of half extents h (box frame).
fn segment_box_sq(a: vec3<f32>, d: vec3<f32>, h: vec3<f32>, t: f32) -> f32 {
    let p = a + d * t;
    let v = p - clamp_box(p, h);
    return dot(v, v);
}

// The exact minimiser of the piecewise-quadratic squared distance of the segment a + t d, t in [0, 1],
// to the box: returns (t, squared distance).
fn segment_box_closest(a: vec3<f32>, d: vec3<f32>, h: vec3<f32>) -> vec2<f32> {
    let tiny = 1e-30;
    var ts: array<f32, 8>;
    ts[0] = 0.0;
    ts[7] = 1.0;
    for (var i = 0u; i < 3u; i++) {
        let ai = a[i];
        let di = d[i];
        let hi = h[i];
        let moving = abs(di) > tiny;
        ts[1u + 2u * i] = select(0.0, clamp(safe_div(-hi - ai, di), 0.0, 1.0), moving);
        ts[2u + 2u * i] = select(0.0, clamp(safe_div(hi - ai, di), 0.0, 1.0), moving);
    }
    // Fixed insertion sort of ts[1..7].
    for (var i = 2u; i < 7u; i++) {
        for (var j = i; j >= 2u; j--) {
            let lo = min(ts[j - 1u], ts[j]);
            let hi = max(ts[j - 1u], ts[j]);
            ts[j - 1u] = lo;
            ts[j] = hi;
        }
    }
    var best_t = 0.0;
    var best_f = segment_box_sq(a, d, h, 0.0);
    for (var k = 0u; k < 7u; k++) {
        let lo = ts[k];
        let hi = ts[k + 1u];
        let mid = a + d * ((lo + hi) * 0.5);
        var qa = 0.0;
        var qb = 0.0;
        for (var i = 0u; i < 3u; i++) {
            let mi = mid[i];
            let hi_i = h[i];
            let di = d[i];
            let ai = a[i];
            let s = select(select(0.0, -1.0, mi < -hi_i), 1.0, mi > hi_i);
            let on = s * s;
            qa += on * di * di;
            qb += on * di * (ai - s * hi_i);
        }
        let is_flat = qa <= tiny;
        let t = select(clamp(safe_div(-qb, qa), lo, hi), (lo + hi) * 0.5, is_flat);
        let f = segment_box_sq(a, d, h, t);
        if (f < best_f || (is_flat && f <= best_f)) {
            best_f = f;
            best_t = t;
        }
    }
    return vec2<f32>(best_t, best_f);
}

// The segment a..b (box frame) touching or entering the box of half extents h: separating-axis depth
// over the three face axes and the three products d x e_i, witnesses, then inflated by `radius`.
fn segment_box_penetration(a: vec3<f32>, b: vec3<f32>, h: vec3<f32>, radius: f32) -> Contact {
    let big = 1e30;
    let d = b - a;
    let m = (a + b) * 0.5;
    let e = d * 0.5;
    let e_len = length(e);

    var best_overlap = big;
    var best_axis = 0u; // 0..3: face k, 3..6: cross product with box axis k - 3
    var best_normal = axis(0u);
    for (var k = 0u; k < 3u; k++) {
        let overlap = h[k] + abs(e[k]) - abs(m[k]);
        if (overlap < best_overlap) {
            best_overlap = overlap;
            best_axis = k;
            best_normal = axis(k) * sign_pm(m[k]);
        }
    }
    for (var i = 0u; i < 3u; i++) {
        let l0 = cross(e, axis(i));
        let len = length(l0);
        let valid = len > 1e-6 * e_len && len > 1e-30;
        let l = l0 * safe_div(1.0, len);
        let ml = dot(m, l);
        let overlap0 = h.x * abs(l.x) + h.y * abs(l.y) + h.z * abs(l.z) - abs(ml);
        let overlap = select(big, overlap0, valid);
        if (overlap < best_overlap) {
            best_overlap = overlap;
            best_axis = 3u + i;
            best_normal = l * sign_pm(ml);
        }
    }
    let n = best_normal;

    // Face witness: the segment clipped to the slab |p_j| <= h_j of the two axes j != k.
    let k = best_axis % 3u;
    var t_lo = 0.0;
    var t_hi = 1.0;
    for (var j = 0u; j < 3u; j++) {
        let aj = a[j];
        let dj = d[j];
        let hj = h[j];
        let moving = abs(dj) > 1e-30;
        let t1 = safe_div(-hj - aj, dj);
        let t2 = safe_div(hj - aj, dj);
        let inside = abs(aj) <= hj;
        let enter = select(select(big, -big, inside), min(t1, t2), moving);
        let leave = select(select(-big, big, inside), max(t1, t2), moving);
        let clip = j != k;
        t_lo = select(t_lo, max(t_lo, enter), clip);
        t_hi = select(t_hi, min(t_hi, leave), clip);
    }
    let empty = t_lo > t_hi;
    let c_lo = select(t_lo, 0.0, empty);
    let c_hi = select(t_hi, 1.0, empty);
    let depth_lo = dot(n, a + d * c_lo);
    let depth_hi = dot(n, a + d * c_hi);
    let level = abs(depth_lo - depth_hi) <= contact_tolerance(h.x + h.y + h.z + e_len);
    let t_face = select(select(c_hi, c_lo, depth_lo < depth_hi), (c_lo + c_hi) * 0.5, level);
    let seg_face = a + d * t_face;
    var box_face = clamp_box(seg_face, h);
    box_face[k] = sign_pm(n[k]) * h[k];

    // Edge witness: the box edge along e_k with the other coordinates at sign(n_j) h_j.
    var corner = vec3<f32>(sign_pm(n.x) * h.x, sign_pm(n.y) * h.y, sign_pm(n.z) * h.z);
    corner[k] = -h[k];
    var corner2 = corner;
    corner2[k] = h[k];
    let st = closest_segment_segment(a, b, corner, corner2);
    let seg_edge = a + d * st.x;
    let box_edge = corner + (corner2 - corner) * st.y;

    let is_face = best_axis < 3u;
    let seg_point = select(seg_edge, seg_face, is_face);
    let box_point = select(box_edge, box_face, is_face);
    return contact_inflated(Contact(-best_overlap, n, seg_point, box_point), radius);
}

fn capsule_box(capsule_pose: Transform, radius: f32, half_length: f32, box_pose: Transform, half: vec3<f32>) -> Contact {
    let z = vec3<f32>(0.0, 0.0, half_length);
    let a = inv_point(box_pose, point(capsule_pose, -z));
    let b = inv_point(box_pose, point(capsule_pose, z));
    let d = b - a;
    let tol = contact_tolerance(half.x + half.y + half.z + half_length + radius);

    let tf = segment_box_closest(a, d, half);
    let p = a + d * tf.x;
    let c = clamp_box(p, half);
    let gap = sqrt(tf.y);
    var core = Contact(gap, (p - c) * safe_div(1.0, gap), p, c);
    if (!(gap > tol)) {
        core = segment_box_penetration(a, b, half, 0.0);
    }
    return contact_to_world(contact_inflated(core, radius), box_pose);
}

fn box_capsule(box_pose: Transform, half: vec3<f32>, capsule_pose: Transform, radius: f32, half_length: f32) -> Contact {
    return contact_flipped(capsule_box(capsule_pose, radius, half_length, box_pose, half));
}
