//! Narrow phase: signed distance, normal and witness points for the primitive pairs the solver
//! meets (a point or sphere against a box, a capsule against a box, a capsule against a capsule).
//!
//! The contact model is compliant, so every query returns a [`Contact`] whether the shapes touch or
//! not: the force law decides what a gap or a depth means. The code is written to be mirrored in
//! WGSL: no allocation, no recursion, fixed loop bounds and `if`s that only pick between values
//! already computed (the shader spells them `select`). Every division is guarded so that the branch
//! a `select` throws away cannot produce a NaN either.
//!
//! Conventions, shared by all queries (`A` is the first shape of the function name):
//! - `distance > 0` is the gap, `distance < 0` the penetration depth (`depth = -distance`);
//! - `normal` is a world unit vector from B toward A: moving A along it separates the pair;
//! - `point_a` lies on A's surface and `point_b` on B's;
//! - `point_a - point_b = distance * normal`.

use super::math::{vec3, Real, Transform, Vec3};

/// Result of a narrow-phase query between shape A and shape B.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact<T> {
    /// Signed distance: positive = separation gap, negative = penetration depth (so depth =
    /// -distance).
    pub distance: T,
    /// Unit normal in world frame pointing from B toward A (moving A along it separates them).
    pub normal: Vec3<T>,
    /// Witness point in world frame on A's surface.
    pub point_a: Vec3<T>,
    /// Witness point in world frame on B's surface.
    pub point_b: Vec3<T>,
}

impl<T: Real> Contact<T> {
    /// The same contact seen with A and B swapped: the normal turns round and the witnesses trade
    /// places, the distance is symmetric.
    #[inline(always)]
    pub fn flipped(self) -> Self {
        Contact { distance: self.distance, normal: -self.normal, point_a: self.point_b, point_b: self.point_a }
    }

    /// The contact of A's core with B when A is that core inflated by `radius` (a sphere from a
    /// point, a capsule from a segment): the gap shrinks by the radius along the same normal, and
    /// A's witness moves from the core onto the inflated surface, against the normal.
    #[inline(always)]
    fn inflated(self, radius: T) -> Self {
        Contact {
            distance: self.distance - radius,
            normal: self.normal,
            point_a: self.point_a - self.normal * radius,
            point_b: self.point_b,
        }
    }

    /// From the box frame into the world frame.
    #[inline(always)]
    fn to_world(self, pose: &Transform<T>) -> Self {
        Contact {
            distance: self.distance,
            normal: pose.rot.mul_vec(self.normal),
            point_a: pose.point(self.point_a),
            point_b: pose.point(self.point_b),
        }
    }
}

/// Machine epsilon of `T`, decided by rounding (`1 + 1e-10` is `1` in f32 only) so that the trait
/// needs no extra constant; the comparison folds away at compile time.
#[inline(always)]
fn epsilon<T: Real>() -> T {
    if T::of(1.0 + 1e-10) > T::ONE {
        T::of(f64::EPSILON)
    } else {
        T::of(f32::EPSILON as f64)
    }
}

/// A length below which a gap is treated as contact: the direction of a difference vector `v`
/// computed from coordinates of size `scale` carries an error of about `eps * scale / |v|`, so
/// under `256 eps scale` the direction is no longer trustworthy and the queries switch to a normal
/// that does not come from that difference (a face normal, a separating axis, a cross product). The
/// distance stays right to within this length either way.
#[inline(always)]
fn contact_tolerance<T: Real>(scale: T) -> T {
    T::of(256.0) * epsilon::<T>() * scale.max(T::of(1e-3))
}

/// `a / b` where the caller knows `b` may vanish only when the quotient is about to be discarded.
#[inline(always)]
fn safe_div<T: Real>(a: T, b: T) -> T {
    let tiny = T::of(1e-30);
    let b = if b.abs() > tiny { b } else { tiny };
    a / b
}

/// +1 or -1 (+1 for zero): which side of a plane through the box centre a coordinate is on.
#[inline(always)]
fn sign<T: Real>(x: T) -> T {
    if x < T::ZERO {
        -T::ONE
    } else {
        T::ONE
    }
}

#[inline(always)]
fn clamp_box<T: Real>(p: Vec3<T>, half: Vec3<T>) -> Vec3<T> {
    vec3(p.x.clamp(-half.x, half.x), p.y.clamp(-half.y, half.y), p.z.clamp(-half.z, half.z))
}

#[inline(always)]
fn axis<T: Real>(i: usize) -> Vec3<T> {
    let mut v = Vec3::zero();
    v.set(i, T::ONE);
    v
}

/// A unit vector perpendicular to `v` (which need not be normalised), for contacts whose normal is
/// undetermined: built from the smallest component so that it never degenerates.
#[inline(always)]
fn any_perpendicular<T: Real>(v: Vec3<T>) -> Vec3<T> {
    let a = v.abs();
    let other = if a.x <= a.y && a.x <= a.z {
        axis(0)
    } else if a.y <= a.z {
        axis(1)
    } else {
        axis(2)
    };
    let p = v.cross(other).normalize_or_zero();
    if p.length_squared() > T::ZERO {
        p
    } else {
        axis(0)
    }
}

/// A point against an axis-aligned box centred at the origin, both in the box frame. A is the
/// point.
///
/// Outside, the closest box point is the point clamped to the box, and the gap and normal follow
/// from the difference. Inside, clamping gives the point itself, so the nearest face decides
/// instead: the smallest `h_i - |p_i|` is both the depth and (with the sign of `p_i`) the face
/// normal, the shortest way out. Near the surface (`gap <= tol`) the face rule is also used from
/// outside: there the clamped difference is too short to give a direction, and the face rule's
/// value `-min(h_i - |p_i|)` is within `tol` of the gap.
#[inline(always)]
fn point_box_local<T: Real>(p: Vec3<T>, half: Vec3<T>, tol: T) -> Contact<T> {
    let c = clamp_box(p, half);
    let d = p - c;
    let gap = d.length();

    // Nearest face, a fixed three-way scan (ties go to the lower axis).
    let mut best = 0;
    let mut best_s = half.x - p.x.abs();
    for i in 1..3 {
        let s = half.get(i) - p.get(i).abs();
        if s < best_s {
            best = i;
            best_s = s;
        }
    }
    let face_sign = sign(p.get(best));
    let face_normal = axis::<T>(best) * face_sign;
    let mut on_face = c;
    on_face.set(best, face_sign * half.get(best));

    if gap > tol {
        Contact { distance: gap, normal: d * (T::ONE / gap), point_a: p, point_b: c }
    } else {
        Contact { distance: -best_s, normal: face_normal, point_a: p, point_b: on_face }
    }
}

/// A point (a zero-radius sphere, shape A) against a box (shape B) at `box_pose` with half extents
/// `half`.
pub fn point_box<T: Real>(p: Vec3<T>, box_pose: &Transform<T>, half: Vec3<T>) -> Contact<T> {
    let tol = contact_tolerance(half.x + half.y + half.z);
    point_box_local(box_pose.inv_point(p), half, tol).to_world(box_pose)
}

/// A sphere (shape A) against a box (shape B): the point query for the centre, inflated by the
/// radius (a sphere is the set of points within `radius` of its centre, so every distance to it is
/// the distance to the centre minus the radius, along the same normal).
pub fn sphere_box<T: Real>(center: Vec3<T>, radius: T, box_pose: &Transform<T>, half: Vec3<T>) -> Contact<T> {
    let tol = contact_tolerance(half.x + half.y + half.z + radius);
    point_box_local(box_pose.inv_point(center), half, tol).inflated(radius).to_world(box_pose)
}

/// Closest points between the segments `p1 + s (q1 - p1)` and `p2 + t (q2 - p2)`, `s, t` in [0, 1]
/// (Ericson, Real-Time Collision Detection, 5.1.9). Returns `(s, t)`.
///
/// The squared distance is a convex quadratic in `(s, t)` over the unit square. The unconstrained
/// minimiser solves the 2x2 normal equations; Ericson clamps `s`, takes the best `t` for it, and if
/// that `t` had to be clamped takes the best `s` for the clamped `t`, which is the exact
/// constrained minimiser. Here the last step is always done (when `t` needed no clamp it gives back
/// the same `s`), so the code has no data-dependent control flow. Parallel segments (the normal
/// equations singular) have a whole range of closest pairs; the middle of the overlap of the two
/// segments' projections is taken instead of Ericson's `s = 0`, so that a capsule lying along
/// another touches it at the centre of the overlap, and a point-like segment (zero length) is
/// handled by pinning its parameter to 0.
fn closest_segment_segment<T: Real>(p1: Vec3<T>, q1: Vec3<T>, p2: Vec3<T>, q2: Vec3<T>) -> (T, T) {
    let (zero, one) = (T::ZERO, T::ONE);
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(d1);
    let e = d2.dot(d2);
    let b = d1.dot(d2);
    let c = d1.dot(r);
    let f = d2.dot(r);
    let eps = epsilon::<T>();
    // Lengths are compared relatively so that the rule is scale-free.
    let scale = a.max(e).max(T::of(1e-30));
    let a_ok = a > eps * scale;
    let e_ok = e > eps * scale;
    // The normal equations' determinant `a e - b^2` and numerator `b f - c e` are formed through
    // cross products, `|d1 x d2|^2` and `(d1 x d2).(d2 x r)` (Lagrange's identity), which avoids
    // the cancellation of the dot-product form for nearly parallel segments. Parallel means
    // `sin^2(angle) <= eps`; below that the middle of the overlap is within `L sqrt(eps)` of
    // optimal.
    let n = d1.cross(d2);
    let denom = n.dot(n);
    let parallel = denom <= eps * a * e;
    let s_general = safe_div(n.dot(d2.cross(r)), denom).clamp(zero, one);
    // Projections of segment 2's ends onto line 1, and the middle of their overlap with [0, 1]
    // (clamped into [0, 1] when they do not overlap).
    let s_p2 = safe_div(-c, a);
    let s_q2 = safe_div(b - c, a);
    let lo = s_p2.min(s_q2).max(zero);
    let hi = s_p2.max(s_q2).min(one);
    let s_parallel = ((lo + hi) * T::of(0.5)).clamp(zero, one);
    let s0 = if !a_ok {
        zero
    } else if parallel {
        s_parallel
    } else {
        s_general
    };
    let t = if e_ok { safe_div(b * s0 + f, e).clamp(zero, one) } else { zero };
    let s = if a_ok { safe_div(b * t - c, a).clamp(zero, one) } else { zero };
    (s, t)
}

/// Two capsules (A, then B) given by pose, radius and half-length along their local z.
///
/// A capsule is the set of points within `radius` of its core segment, so the signed distance is
/// the distance between the two cores minus both radii, along the line joining the closest core
/// points. That also holds in penetration as long as the cores are apart. When they cross (core
/// distance under `tol`), the Minkowski difference of the cores is a flat parallelogram containing
/// the origin, so the shortest way out is perpendicular to both cores, `d1 x d2`, with depth
/// `r1 + r2`; for parallel crossing cores any direction perpendicular to them is as good.
pub fn capsule_capsule<T: Real>(
    pose_a: &Transform<T>,
    radius_a: T,
    half_length_a: T,
    pose_b: &Transform<T>,
    radius_b: T,
    half_length_b: T,
) -> Contact<T> {
    let za = vec3(T::ZERO, T::ZERO, half_length_a);
    let zb = vec3(T::ZERO, T::ZERO, half_length_b);
    let (p1, q1) = (pose_a.point(-za), pose_a.point(za));
    let (p2, q2) = (pose_b.point(-zb), pose_b.point(zb));
    let (s, t) = closest_segment_segment(p1, q1, p2, q2);
    let c1 = p1 + (q1 - p1) * s;
    let c2 = p2 + (q2 - p2) * t;
    let d = c1 - c2;
    let gap = d.length();
    let tol = contact_tolerance(half_length_a + half_length_b + radius_a + radius_b);

    let cross = (q1 - p1).cross(q2 - p2).normalize_or_zero();
    let fallback = if cross.length_squared() > T::ZERO { cross } else { any_perpendicular(q1 - p1) };
    // Orient the fallback like the (short) difference so that the normal is continuous with the
    // separated case whenever the closest points are interior (then `d` is parallel to `d1 x d2`).
    let fallback = if fallback.dot(d) < T::ZERO { -fallback } else { fallback };
    let normal = if gap > tol { d * (T::ONE / gap) } else { fallback };
    // With the fallback normal the core distance counts as zero, consistent with the witnesses
    // below.
    let core = if gap > tol { gap } else { d.dot(normal) };
    Contact { distance: core - radius_a - radius_b, normal, point_a: c1 - normal * radius_a, point_b: c2 + normal * radius_b }
}

/// Squared distance from the point `a + t d` to the box of half extents `h` (box frame).
#[inline(always)]
fn segment_box_sq<T: Real>(a: Vec3<T>, d: Vec3<T>, h: Vec3<T>, t: T) -> T {
    let p = a + d * t;
    (p - clamp_box(p, h)).length_squared()
}

/// The parameter `t` in [0, 1] of the point of the segment `a + t d` closest to the box of half
/// extents `h` centred at the origin (box frame), and that squared distance.
///
/// `f(t) = sum_i max(|a_i + t d_i| - h_i, 0)^2` is convex (a sum of convex functions of an affine
/// map) and piecewise quadratic: its pieces change only where a coordinate crosses a face plane,
/// `a_i + t d_i = +-h_i`, at most six breakpoints. Between two consecutive breakpoints the set of
/// clamped coordinates and their sides `s_i` are fixed, so on that piece
/// `f(t) = sum_active (a_i + t d_i - s_i h_i)^2`, a quadratic `A t^2 + 2 B t + C` with
/// `A = sum d_i^2` and `B = sum d_i (a_i - s_i h_i)`, minimised at `-B/A` clamped into the piece.
/// The global minimum is the best over the seven pieces: exact, no iteration, no tolerance. The
/// breakpoints are sorted by a fixed insertion sort of six values.
fn segment_box_closest<T: Real>(a: Vec3<T>, d: Vec3<T>, h: Vec3<T>) -> (T, T) {
    let (zero, one) = (T::ZERO, T::ONE);
    let tiny = T::of(1e-30);
    let mut ts = [zero; 8];
    ts[7] = one;
    for i in 0..3 {
        let (ai, di, hi) = (a.get(i), d.get(i), h.get(i));
        let moving = di.abs() > tiny;
        // A coordinate that does not move has no breakpoint; 0 is a harmless duplicate.
        let lo = if moving { safe_div(-hi - ai, di).clamp(zero, one) } else { zero };
        let up = if moving { safe_div(hi - ai, di).clamp(zero, one) } else { zero };
        ts[1 + 2 * i] = lo;
        ts[2 + 2 * i] = up;
    }
    // Insertion sort of ts[1..7] (ts[0] = 0 and ts[7] = 1 bound everything after the clamp above),
    // without the early exit so that both loops have fixed bounds: each new value sinks to its
    // place by compare-and-swap.
    for i in 2..7 {
        for j in (2..=i).rev() {
            let (lo, hi) = (ts[j - 1].min(ts[j]), ts[j - 1].max(ts[j]));
            ts[j - 1] = lo;
            ts[j] = hi;
        }
    }
    let mut best_t = zero;
    let mut best_f = segment_box_sq(a, d, h, zero);
    for k in 0..7 {
        let (lo, hi) = (ts[k], ts[k + 1]);
        let mid = a + d * ((lo + hi) * T::of(0.5));
        let mut qa = zero;
        let mut qb = zero;
        for i in 0..3 {
            let (mi, hi_i, di, ai) = (mid.get(i), h.get(i), d.get(i), a.get(i));
            // Side of the clamp on this piece: +1 above the box, -1 below, 0 inside (unclamped).
            let s = if mi > hi_i {
                one
            } else if mi < -hi_i {
                -one
            } else {
                zero
            };
            let active = s * s;
            qa += active * di * di;
            qb += active * di * (ai - s * hi_i);
        }
        // A flat piece (qa = 0: the segment parallel to every face it is clamped to) has its
        // minimum everywhere; its middle is taken, and it wins ties with the ends of its
        // neighbours, so that a capsule lying along a face gets its witness at the centre of the
        // contact patch.
        let flat = qa <= tiny;
        let t = if flat { (lo + hi) * T::of(0.5) } else { safe_div(-qb, qa).clamp(lo, hi) };
        // Evaluated directly rather than from the piece's quadratic, so that a misread side on a
        // zero-length piece cannot matter.
        let f = segment_box_sq(a, d, h, t);
        if f < best_f || (flat && f <= best_f) {
            best_f = f;
            best_t = t;
        }
    }
    (best_t, best_f)
}

/// The core of a capsule (the segment from `a` to `b`, box frame) penetrating or touching the box
/// of half extents `h`: the exact penetration of the segment by the separating-axis test, then
/// inflated.
///
/// The Minkowski difference of the box and the segment is a polytope whose faces have normals among
/// the three box axes and the three products `d x e_i` of the segment direction with the box axes
/// (a segment adds no face normal of its own). For a convex set containing the origin the
/// penetration depth is the smallest support distance over all directions, reached at a face
/// normal, so the minimum over these six axes is exact. Along a unit axis `L` the segment (centre
/// `m`, half vector `e`) must move `overlap = sum_j h_j |L_j| + |e.L| - |m.L|` in the direction
/// `sign(m.L) L` (from the box toward the segment) to clear the box. A cross axis whose length
/// vanishes (segment parallel to that box axis) is skipped; any axis gives an upper bound on the
/// depth, so skipping or including a noisy one never makes the answer too shallow. Face axes are
/// tested first and win ties.
///
/// Witnesses: for a face axis the deepest part of the segment is an end (or, parallel to the face,
/// the whole segment); it is searched for only within the part of the segment that lies over the
/// face (clipped to the slab of the two other axes), which is where a valid witness lies when that
/// face gives the minimum, and the middle of that part is used when it is parallel to the face. The
/// box witness is that point pushed onto the face plane. For a cross axis the witnesses are the
/// closest points of the segment and of the box edge parallel to `e_i` that is extreme along the
/// axis.
fn segment_box_penetration<T: Real>(a: Vec3<T>, b: Vec3<T>, h: Vec3<T>, radius: T) -> Contact<T> {
    let (zero, one, half) = (T::ZERO, T::ONE, T::of(0.5));
    let big = T::of(1e30);
    let d = b - a;
    let m = (a + b) * half;
    let e = d * half;
    let e_len = e.length();

    let mut best_overlap = big;
    let mut best_axis = 0usize; // 0..3: face k, 3..6: cross product with box axis k - 3
    let mut best_normal = axis::<T>(0);
    for k in 0..3 {
        let overlap = h.get(k) + e.get(k).abs() - m.get(k).abs();
        if overlap < best_overlap {
            best_overlap = overlap;
            best_axis = k;
            best_normal = axis::<T>(k) * sign(m.get(k));
        }
    }
    for i in 0..3 {
        let l = e.cross(axis(i));
        let len = l.length();
        let valid = len > T::of(1e-6) * e_len && len > T::of(1e-30);
        let l = l * safe_div(one, len);
        let ml = m.dot(l);
        // `e.L = 0` for these axes, so the segment's own extent drops out.
        let overlap = h.x * l.x.abs() + h.y * l.y.abs() + h.z * l.z.abs() - ml.abs();
        let overlap = if valid { overlap } else { big };
        if overlap < best_overlap {
            best_overlap = overlap;
            best_axis = 3 + i;
            best_normal = l * sign(ml);
        }
    }
    let n = best_normal;

    // Face witness: clip the segment to the slab |p_j| <= h_j of the two axes j != k.
    let k = best_axis % 3;
    let mut t_lo = zero;
    let mut t_hi = one;
    for j in 0..3 {
        let (aj, dj, hj) = (a.get(j), d.get(j), h.get(j));
        let moving = dj.abs() > T::of(1e-30);
        let t1 = safe_div(-hj - aj, dj);
        let t2 = safe_div(hj - aj, dj);
        // A coordinate that does not move is either inside the slab for all t or for none.
        let inside = aj.abs() <= hj;
        let enter = if moving {
            t1.min(t2)
        } else if inside {
            -big
        } else {
            big
        };
        let leave = if moving {
            t1.max(t2)
        } else if inside {
            big
        } else {
            -big
        };
        let clip = j != k;
        t_lo = if clip { t_lo.max(enter) } else { t_lo };
        t_hi = if clip { t_hi.min(leave) } else { t_hi };
    }
    // An empty clip can only come from rounding: fall back to the whole segment.
    let empty = t_lo > t_hi;
    let (t_lo, t_hi) = if empty { (zero, one) } else { (t_lo, t_hi) };
    let depth_lo = n.dot(a + d * t_lo);
    let depth_hi = n.dot(a + d * t_hi);
    let level = (depth_lo - depth_hi).abs() <= contact_tolerance(h.x + h.y + h.z + e_len);
    let t_face = if level {
        (t_lo + t_hi) * half
    } else if depth_lo < depth_hi {
        t_lo
    } else {
        t_hi
    };
    let seg_face = a + d * t_face;
    let mut box_face = clamp_box(seg_face, h);
    box_face.set(k, sign(n.get(k)) * h.get(k));

    // Edge witness: the box edge along e_i with the other coordinates at sign(n_j) h_j.
    let i = k;
    let mut corner = vec3(sign(n.x) * h.x, sign(n.y) * h.y, sign(n.z) * h.z);
    corner.set(i, -h.get(i));
    let mut corner2 = corner;
    corner2.set(i, h.get(i));
    let (s, t) = closest_segment_segment(a, b, corner, corner2);
    let seg_edge = a + d * s;
    let box_edge = corner + (corner2 - corner) * t;

    let is_face = best_axis < 3;
    let seg_point = if is_face { seg_face } else { seg_edge };
    let box_point = if is_face { box_face } else { box_edge };
    Contact { distance: -best_overlap, normal: n, point_a: seg_point, point_b: box_point }.inflated(radius)
}

/// A capsule (shape A: pose, radius, half-length along its local z) against a box (shape B), exact.
///
/// In the box frame the capsule's core is a segment. Its squared distance to the box is minimised
/// in closed form (see `segment_box_closest`); if the core stays clear of the box (gap above `tol`)
/// the capsule contact is that gap minus the radius, with the normal from the box's closest point
/// to the core's. Otherwise the core itself touches or enters the box, the closest-point direction
/// is undefined, and the separating-axis penetration of the core (`segment_box_penetration`) gives
/// the depth and normal; both branches agree on the distance as the gap goes to zero.
pub fn capsule_box<T: Real>(
    capsule_pose: &Transform<T>,
    radius: T,
    half_length: T,
    box_pose: &Transform<T>,
    half: Vec3<T>,
) -> Contact<T> {
    let z = vec3(T::ZERO, T::ZERO, half_length);
    let a = box_pose.inv_point(capsule_pose.point(-z));
    let b = box_pose.inv_point(capsule_pose.point(z));
    let d = b - a;
    let tol = contact_tolerance(half.x + half.y + half.z + half_length + radius);

    let (t, f) = segment_box_closest(a, d, half);
    let p = a + d * t;
    let c = clamp_box(p, half);
    let gap = f.sqrt();
    let clear = Contact { distance: gap, normal: (p - c) * safe_div(T::ONE, gap), point_a: p, point_b: c };
    let core = if gap > tol { clear } else { segment_box_penetration(a, b, half, T::ZERO) };
    core.inflated(radius).to_world(box_pose)
}

/// A box (shape A) against a capsule (shape B): [`capsule_box`] with the roles swapped.
pub fn box_capsule<T: Real>(
    box_pose: &Transform<T>,
    half: Vec3<T>,
    capsule_pose: &Transform<T>,
    radius: T,
    half_length: T,
) -> Contact<T> {
    capsule_box(capsule_pose, radius, half_length, box_pose, half).flipped()
}
