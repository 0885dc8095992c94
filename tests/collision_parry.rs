//! The narrow phase against parry3d, the geometry oracle.
//!
//! Our side runs in f64, parry in f32 (the only precision the crate enables). Conventions: we call
//! parry with A as its shape 1 and B as its shape 2, so with parry's `normal1` pointing from shape
//! 1 toward shape 2 (outward from A) the mapping is
//!   `normal = -normal1`, `point_a = point1`, `point_b = point2`, `distance = dist`.

use glam::{DMat3, DQuat, DVec3};
use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query;
use parry3d::shape::SharedShape;
use simtwin::model::Shape;
use simtwin::physics::collision::*;
use simtwin::physics::math::*;

mod common;
use common::{box_size, capsule_size, Rng, HANDLE_HL, HANDLE_R, PAD};

/// One pose on both sides.
#[derive(Clone, Copy)]
struct Both {
    ours: Transform<f64>,
    parry: Pose,
}

fn both(q: DQuat, t: DVec3) -> Both {
    let ours = Transform { rot: Mat3::from_f64(DMat3::from_quat(q)), pos: Vec3::from_f64(t) };
    let rot = Rotation::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize();
    let parry = Pose::from_parts(pv(t * SCALE), rot);
    Both { ours, parry }
}

/// parry's tolerances are absolute and tuned for shapes of about a metre (`f32::EPSILON` compared
/// with squared lengths, EPA's `1.2e-5` stopping gap): at the centimetre scale of a finger pad they
/// make its segment-segment routine take crossing segments as parallel and its GJK stop early.
/// Geometry is scale-covariant, so parry gets the scene scaled up by `SCALE`; distances and points
/// are scaled back, normals are unchanged.
const SCALE: f64 = 100.0;

fn pv(v: DVec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_pv(v: Vector) -> DVec3 {
    DVec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// parry's answer in our convention (A = shape 1), in f64: `(distance, normal, point_a, point_b)`.
struct Oracle {
    distance: f64,
    normal: DVec3,
    point_a: DVec3,
    point_b: DVec3,
}

/// A parry shape at a pose, and the radius it is inflated by in our query (0 unless the shape is a
/// capsule's core).
struct Side<'a> {
    pose: &'a Pose,
    shape: &'a SharedShape,
    radius: f64,
}

/// `query::contact` on the (core) shapes, mapped to our convention and inflated by the radii: a
/// capsule is its core segment swept by a ball, so every distance to it is the distance to the core
/// minus the radius, along the same normal, and its witness is the core's moved by the radius
/// against the normal.
fn oracle_contact(a: &Side, b: &Side, prediction: f64) -> Option<Oracle> {
    let c = query::contact(a.pose, &**a.shape, b.pose, &**b.shape, (prediction * SCALE) as f32).unwrap()?;
    let normal = -from_pv(c.normal1);
    Some(Oracle {
        distance: c.dist as f64 / SCALE - a.radius - b.radius,
        normal,
        point_a: from_pv(c.point1) / SCALE - normal * a.radius,
        point_b: from_pv(c.point2) / SCALE + normal * b.radius,
    })
}

/// `query::distance` on the (core) shapes minus the radii.
fn oracle_distance(a: &Side, b: &Side) -> f64 {
    query::distance(a.pose, &**a.shape, b.pose, &**b.shape).unwrap().distance as f64 / SCALE - a.radius - b.radius
}

/// The signed distance certified by the direction `n` (from B toward A), from parry's support maps:
/// `min over A of n.x - max over B of n.y`. Every direction gives a lower bound (the exact signed
/// distance is the maximum over directions, in separation and in penetration alike) and the exact
/// normal gives the exact value, so this checks parry's normal against parry's own geometry.
fn certified_along(a: &Side, b: &Side, n: DVec3) -> f64 {
    let sa = a.shape.as_support_map().unwrap().support_point(a.pose, pv(-n));
    let sb = b.shape.as_support_map().unwrap().support_point(b.pose, pv(n));
    n.dot(from_pv(sa) - from_pv(sb)) / SCALE - a.radius - b.radius
}

/// How far `p` (world, unscaled) is from the surface of a side: from its shape's boundary by
/// parry's exact point projection, less the radius for a capsule's core.
fn off_surface(side: &Side, p: DVec3) -> f64 {
    let proj = side.shape.project_point(side.pose, pv(p * SCALE), false);
    ((from_pv(proj.point) / SCALE - p).length() - side.radius).abs()
}

#[derive(Default, Debug)]
struct Stats {
    separated: usize,
    penetrating: usize,
    /// Penetrating samples whose normal and witnesses were not compared (tied minimum).
    skipped: usize,
    /// Samples where parry's own answer is not converged: its value and the value certified by its
    /// normal differ by more than the tolerance. Only the bracket is checked there.
    parry_unconverged: usize,
    /// Samples where parry's witnesses are another valid pair (on both surfaces, as close): nearly
    /// parallel features, where sliding the pair along them changes the distance only to second
    /// order.
    witness_slides: usize,
    max_gap_err: f64,
    max_depth_err: f64,
    min_normal_dot: f64,
    max_witness_err: f64,
}

impl Stats {
    fn new() -> Self {
        Stats { min_normal_dot: 1.0, ..Default::default() }
    }
}

const GAP_TOL: f64 = 1e-5;
const DEPTH_TOL: f64 = 1e-5;
const WITNESS_TOL: f64 = 1e-4;
const NORMAL_DOT: f64 = 0.999;
/// Two candidate minima closer than this make the normal ambiguous.
const TIE_TOL: f64 = 1e-6;
/// What rounding parry's f32 inputs (poses, sizes) can move a distance by.
const F32_SLACK: f64 = 2e-7;

/// Checks one of our contacts (A first) against parry on the same shapes and poses. `ambiguous`
/// says the minimum is (nearly) tied, so that the normal and the witnesses are not unique.
///
/// parry's value is an upper bound of the signed distance (GJK measures between points of the
/// shapes; EPA's polytope lies inside the Minkowski difference, so its depth is short) and the
/// value certified along parry's normal a lower bound. Ours must lie in that bracket, and must
/// match parry's value to the tolerance whenever the bracket is that tight, which is almost always.
fn check(ours: &Contact<f64>, a: &Side, b: &Side, ambiguous: bool, st: &mut Stats, what: &str) {
    let normal = ours.normal.to_f64();
    let (point_a, point_b) = (ours.point_a.to_f64(), ours.point_b.to_f64());
    assert!((normal.length() - 1.0).abs() < 1e-9, "{what}: normal not unit: {ours:?}");
    // Our own invariant: point_a - point_b = distance * normal.
    let self_err = (point_a - point_b - normal * ours.distance).length();
    assert!(self_err < 1e-9, "{what}: witnesses inconsistent with distance and normal ({self_err:e}): {ours:?}");

    let separated = ours.distance > 0.0;
    // `prediction` of 1 m (scaled): parry reports the contact in both regimes.
    let o = oracle_contact(a, b, 1.0).expect("parry finds the contact");
    let upper = if separated { oracle_distance(a, b) } else { o.distance };
    let lower = certified_along(a, b, o.normal);
    let tol = if separated { GAP_TOL } else { DEPTH_TOL };
    assert!(
        ours.distance > lower - F32_SLACK && ours.distance < upper + F32_SLACK,
        "{what}: distance {} outside parry's bracket [{lower}, {upper}]: {ours:?}",
        ours.distance
    );
    let err = (upper - ours.distance).abs();
    let converged = upper - lower < tol;
    if separated {
        st.separated += 1;
    } else {
        st.penetrating += 1;
    }
    if !converged {
        st.parry_unconverged += 1;
    } else if separated {
        st.max_gap_err = st.max_gap_err.max(err);
        assert!(err < GAP_TOL, "{what}: gap {} vs parry {upper} (err {err:e}): {ours:?}", ours.distance);
    } else {
        st.max_depth_err = st.max_depth_err.max(err);
        assert!(err < DEPTH_TOL, "{what}: depth {} vs parry {} (err {err:e}): {ours:?}", -ours.distance, -upper);
    }
    if ambiguous {
        st.skipped += 1;
        return;
    }
    let dot = normal.dot(o.normal);
    st.min_normal_dot = st.min_normal_dot.min(dot);
    assert!(dot > NORMAL_DOT, "{what}: normal dot {dot}: ours {ours:?} parry {:?}", (o.normal, o.point_a, o.point_b));
    // Our witnesses lie on the surfaces (with the exact distance and normal checked above, that
    // makes them a valid closest or deepest pair).
    let off = off_surface(a, point_a).max(off_surface(b, point_b));
    assert!(off < F32_SLACK, "{what}: witness {off:e} off the surface: {ours:?}");
    if converged {
        let werr = (point_a - o.point_a).length().max((point_b - o.point_b).length());
        let parry_off = off_surface(a, o.point_a).max(off_surface(b, o.point_b));
        if werr >= WITNESS_TOL && parry_off < tol {
            st.witness_slides += 1;
        } else {
            st.max_witness_err = st.max_witness_err.max(werr);
            assert!(werr < WITNESS_TOL, "{what}: witness err {werr:e}: ours {ours:?} parry {:?}", (o.point_a, o.point_b));
        }
    }
}

/// The regimes a test is about must be well represented, or it proves little: at least
/// `min_separated` and `min_penetrating` samples of each.
fn assert_mix(st: &Stats, what: &str, min_separated: usize, min_penetrating: usize) {
    eprintln!("{what}: {st:?}");
    assert!(st.separated >= min_separated, "{what}: only {} separated samples", st.separated);
    assert!(st.penetrating >= min_penetrating, "{what}: only {} penetrating samples", st.penetrating);
    assert!(st.skipped <= st.penetrating / 50, "{what}: {} of {} normals skipped as ties", st.skipped, st.penetrating);
    assert!(st.parry_unconverged <= N / 50, "{what}: parry unconverged on {} samples", st.parry_unconverged);
    assert!(st.witness_slides <= N / 50, "{what}: {} witness pairs slid", st.witness_slides);
}

/// The model's primitive as parry3d's, the oracle (parry3d is a test-only dependency).
fn to_parry(shape: Shape) -> SharedShape {
    match shape {
        Shape::Box { half_extents: h } => SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
        Shape::Capsule { radius, half_length } => SharedShape::capsule_z(half_length as f32, radius as f32),
        Shape::Sphere { radius } => SharedShape::ball(radius as f32),
    }
}

fn cuboid(h: DVec3) -> SharedShape {
    to_parry(Shape::Box { half_extents: h * SCALE })
}

fn sphere(radius: f64) -> SharedShape {
    to_parry(Shape::Sphere { radius: radius * SCALE })
}

/// A capsule's core: the segment along local z that the radius inflates.
fn core(half_length: f64) -> SharedShape {
    let z = Vector::new(0.0, 0.0, (half_length * SCALE) as f32);
    SharedShape::segment(-z, z)
}

const N: usize = 2000;

/// The two smallest face distances `h_i - |p_i|` are within `tol`: the nearest face is not unique.
fn face_tie(p: DVec3, h: DVec3, tol: f64) -> bool {
    let mut s = [h.x - p.x.abs(), h.y - p.y.abs(), h.z - p.z.abs()];
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    s[1] - s[0] < tol
}

#[test]
fn point_box_matches_parry() {
    let mut rng = Rng(1);
    let mut st = Stats::new();
    let point = sphere(0.0);
    for i in 0..N {
        let h = box_size(&mut rng, i);
        let bx = both(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let local = rng.vec_in(h * 1.5);
        let p = bx.ours.point(Vec3::from_f64(local));
        let pp = both(DQuat::IDENTITY, p.to_f64());
        let ours = point_box(p, &bx.ours, Vec3::from_f64(h));
        let a = Side { pose: &pp.parry, shape: &point, radius: 0.0 };
        let b = Side { pose: &bx.parry, shape: &cuboid(h), radius: 0.0 };
        check(&ours, &a, &b, face_tie(local, h, TIE_TOL), &mut st, "point_box");
    }
    assert_mix(&st, "point_box", N / 5, N / 5);
}

#[test]
fn sphere_box_matches_parry() {
    let mut rng = Rng(2);
    let mut st = Stats::new();
    for i in 0..N {
        let h = box_size(&mut rng, i);
        let r = if i % 2 == 0 { HANDLE_R } else { rng.range(0.002, 0.05) };
        let bx = both(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let local = rng.vec_in(h + DVec3::splat(1.5 * r));
        let c = bx.ours.point(Vec3::from_f64(local));
        let cp = both(DQuat::IDENTITY, c.to_f64());
        let ours = sphere_box(c, r, &bx.ours, Vec3::from_f64(h));
        let a = Side { pose: &cp.parry, shape: &sphere(r), radius: 0.0 };
        let b = Side { pose: &bx.parry, shape: &cuboid(h), radius: 0.0 };
        check(&ours, &a, &b, face_tie(local, h, TIE_TOL), &mut st, "sphere_box");
    }
    assert_mix(&st, "sphere_box", N / 5, N / 5);
}

/// The six separating-axis overlaps of a segment (box frame) against the box, written out again
/// here only to tell whether the two smallest are tied.
fn sat_tie(a: DVec3, b: DVec3, h: DVec3, tol: f64) -> bool {
    let m = (a + b) * 0.5;
    let e = (b - a) * 0.5;
    let mut o = Vec::new();
    for k in 0..3 {
        o.push(h[k] + e[k].abs() - m[k].abs());
    }
    for ax in [DVec3::X, DVec3::Y, DVec3::Z] {
        let l = e.cross(ax);
        if l.length() > 1e-6 * e.length() {
            let l = l.normalize();
            o.push(h.x * l.x.abs() + h.y * l.y.abs() + h.z * l.z.abs() - m.dot(l).abs());
        }
    }
    o.sort_by(|a, b| a.partial_cmp(b).unwrap());
    o.len() > 1 && o[1] - o[0] < tol
}

#[derive(Default, Debug)]
struct Regimes {
    separated: usize,
    shallow: usize,
    deep: usize,
    /// The largest amount by which our gap exceeded parry's GJK gap on the rounded capsule
    /// (an upper bound of the true gap, so this must stay at rounding level).
    gap_above_rounded: f64,
}

/// Random capsule-box pairs, the capsule centre uniform in the box grown by `spread` (box frame).
/// `flip` runs `box_capsule` instead, checked against parry with the box as shape 1.
fn capsule_box_run(seed: u64, spread: f64, flip: bool, what: &str) -> Regimes {
    let mut rng = Rng(seed);
    let mut st = Stats::new();
    let mut rg = Regimes::default();
    for i in 0..N {
        let h = box_size(&mut rng, i);
        let (r, hl) = capsule_size(&mut rng, i);
        let bx = both(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let local = rng.vec_in((h + DVec3::splat(r)) * spread);
        let cp = both(rng.quat(), bx.ours.point(Vec3::from_f64(local)).to_f64());
        let hv = Vec3::from_f64(h);
        let ours = if flip { box_capsule(&bx.ours, hv, &cp.ours, r, hl) } else { capsule_box(&cp.ours, r, hl, &bx.ours, hv) };

        let (cube, seg) = (cuboid(h), core(hl));
        let core_hits = query::intersection_test(&cp.parry, &*seg, &bx.parry, &*cube).unwrap().intersecting;
        let z = Vec3::new(0.0, 0.0, hl);
        let (sa, sb) = (bx.ours.inv_point(cp.ours.point(-z)), bx.ours.inv_point(cp.ours.point(z)));
        let ambiguous = core_hits && sat_tie(sa.to_f64(), sb.to_f64(), h, TIE_TOL);
        match (ours.distance > 0.0, core_hits) {
            (true, _) => rg.separated += 1,
            (false, false) => rg.shallow += 1,
            (false, true) => rg.deep += 1,
        }
        if ours.distance > 0.0 {
            let rounded = to_parry(Shape::Capsule { radius: r * SCALE, half_length: hl * SCALE });
            let d = query::distance(&cp.parry, &*rounded, &bx.parry, &*cube).unwrap().distance as f64 / SCALE;
            rg.gap_above_rounded = rg.gap_above_rounded.max(ours.distance - d);
        }

        let capsule = Side { pose: &cp.parry, shape: &seg, radius: r };
        let boxed = Side { pose: &bx.parry, shape: &cube, radius: 0.0 };
        if flip {
            check(&ours, &boxed, &capsule, ambiguous, &mut st, what);
        } else {
            check(&ours, &capsule, &boxed, ambiguous, &mut st, what);
        }
    }
    eprintln!("{what}: {rg:?}");
    assert_mix(&st, what, 0, N / 5);
    assert!(rg.gap_above_rounded < F32_SLACK, "{what}: gap above parry's rounded-capsule GJK: {rg:?}");
    rg
}

#[test]
fn capsule_box_matches_parry() {
    let rg = capsule_box_run(3, 2.0, false, "capsule_box");
    assert!(rg.separated >= N / 5 && rg.shallow >= N / 10 && rg.deep >= N / 10, "capsule_box: regimes {rg:?}");
}

#[test]
fn capsule_box_deep_matches_parry() {
    let rg = capsule_box_run(4, 0.8, false, "capsule_box deep");
    assert!(rg.deep >= N / 2, "capsule_box deep: regimes {rg:?}");
}

#[test]
fn box_capsule_matches_parry() {
    let rg = capsule_box_run(5, 1.5, true, "box_capsule");
    assert!(rg.separated >= N / 5 && rg.shallow >= N / 10 && rg.deep >= N / 10, "box_capsule: regimes {rg:?}");
}

#[test]
fn capsule_capsule_matches_parry() {
    let mut rng = Rng(6);
    let mut st = Stats::new();
    for i in 0..N {
        let (ra, hla) = capsule_size(&mut rng, i);
        let (rb, hlb) = capsule_size(&mut rng, i + 1);
        let pa = both(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let offset = rng.vec_in(DVec3::splat(ra + rb + 0.5 * (hla + hlb)));
        let pb = both(rng.quat(), pa.ours.pos.to_f64() + offset);
        let ours = capsule_capsule(&pa.ours, ra, hla, &pb.ours, rb, hlb);
        let (ca, cb) = (core(hla), core(hlb));
        let a = Side { pose: &pa.parry, shape: &ca, radius: ra };
        let b = Side { pose: &pb.parry, shape: &cb, radius: rb };
        check(&ours, &a, &b, false, &mut st, "capsule_capsule");
    }
    assert_mix(&st, "capsule_capsule", N / 5, N / 5);
}

fn t32(t: &Transform<f64>) -> Transform<f32> {
    Transform { rot: Mat3::from_f64(t.rot.to_f64()), pos: Vec3::from_f64(t.pos.to_f64()) }
}

fn v32(v: DVec3) -> Vec3<f32> {
    Vec3::from_f64(v)
}

/// The f32 instantiation (what the simulator and the shaders run) against the f64 one on the same
/// inputs, rounded to f32. Cases where the f64 normal is ill-conditioned are not excluded: at these
/// sizes f32 keeps every field to 1e-5 m (and the normal to 0.999) regardless.
#[test]
fn f32_agrees_with_f64() {
    const TOL: f64 = 1e-5;
    let mut rng = Rng(7);
    let mut worst = (0.0f64, 1.0f64);
    let mut count = [0usize; 2];
    let mut agree = |what: &str, x: Contact<f64>, y: Contact<f32>| {
        let err = (x.distance - y.distance as f64)
            .abs()
            .max((x.point_a.to_f64() - y.point_a.to_f64()).length())
            .max((x.point_b.to_f64() - y.point_b.to_f64()).length());
        let dot = x.normal.to_f64().dot(y.normal.to_f64());
        worst = (worst.0.max(err), worst.1.min(dot));
        count[(x.distance <= 0.0) as usize] += 1;
        assert!(err < TOL && dot > NORMAL_DOT, "{what}: f32 {y:?} vs f64 {x:?} (err {err:e}, dot {dot})");
    };
    for i in 0..300 {
        let h = box_size(&mut rng, i);
        let (r, hl) = capsule_size(&mut rng, i);
        let bx = both(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let (b64, b32, h64, h32) = (bx.ours, t32(&bx.ours), Vec3::from_f64(h), v32(h));

        let p = bx.ours.point(Vec3::from_f64(rng.vec_in(h * 1.5)));
        agree("point_box", point_box(p, &b64, h64), point_box(v32(p.to_f64()), &b32, h32));
        let c = bx.ours.point(Vec3::from_f64(rng.vec_in(h + DVec3::splat(1.5 * r))));
        agree("sphere_box", sphere_box(c, r, &b64, h64), sphere_box(v32(c.to_f64()), r as f32, &b32, h32));

        let spread = if i % 2 == 0 { 2.0 } else { 0.8 };
        let local = rng.vec_in((h + DVec3::splat(r)) * spread);
        let cp = both(rng.quat(), bx.ours.point(Vec3::from_f64(local)).to_f64()).ours;
        let (c64, c32, r32, hl32) = (cp, t32(&cp), r as f32, hl as f32);
        agree("capsule_box", capsule_box(&c64, r, hl, &b64, h64), capsule_box(&c32, r32, hl32, &b32, h32));
        agree("box_capsule", box_capsule(&b64, h64, &c64, r, hl), box_capsule(&b32, h32, &c32, r32, hl32));

        let (rb, hlb) = capsule_size(&mut rng, i + 1);
        let offset = rng.vec_in(DVec3::splat(r + rb + 0.5 * (hl + hlb)));
        let q = both(rng.quat(), cp.pos.to_f64() + offset).ours;
        agree(
            "capsule_capsule",
            capsule_capsule(&c64, r, hl, &q, rb, hlb),
            capsule_capsule(&c32, r32, hl32, &t32(&q), rb as f32, hlb as f32),
        );
    }
    eprintln!("f32 vs f64: worst field error {:e}, worst normal dot {}, {count:?}", worst.0, worst.1);
    assert!(count[0] >= 300 && count[1] >= 300, "f32 vs f64: separated/penetrating {count:?}");
}

fn close(x: Vec3<f64>, y: DVec3) -> bool {
    (x.to_f64() - y).length() < 1e-12
}

/// Configurations where the answer is known by hand, most of them degenerate on purpose (parallel
/// features, crossing cores, ties), where parry's choice among equally valid answers is arbitrary.
#[test]
fn special_configurations() {
    let id = Transform::<f64>::identity();
    let at = |x: f64, y: f64, z: f64| Transform { rot: Mat3::identity(), pos: Vec3::new(x, y, z) };
    // A capsule along x instead of z.
    let along_x = |x: f64, y: f64, z: f64| Transform {
        rot: Mat3::from_axis_angle(Vec3::new(0.0, 1.0, 0.0), std::f64::consts::FRAC_PI_2),
        pos: Vec3::new(x, y, z),
    };
    let pad = Vec3::from_f64(PAD);
    let (r, hl) = (HANDLE_R, HANDLE_HL);

    // The handle lying along the pad's face, 1 mm deep, its core outside: the witness is the middle
    // of the stretch of the core that lies over the face.
    let c = capsule_box(&at(PAD.x + r - 0.001, 0.0, 0.03), r, hl, &id, pad);
    let mid = 0.5 * (0.03 - hl + PAD.z);
    assert!((c.distance + 0.001).abs() < 1e-12, "{c:?}");
    assert!(close(c.normal, DVec3::X) && close(c.point_b, DVec3::new(PAD.x, 0.0, mid)), "{c:?}");
    assert!(close(c.point_a, DVec3::new(PAD.x - 0.001, 0.0, mid)), "{c:?}");

    // The same, 2 mm clear.
    let c = capsule_box(&at(PAD.x + r + 0.002, 0.0, 0.03), r, hl, &id, pad);
    assert!((c.distance - 0.002).abs() < 1e-12 && close(c.point_b, DVec3::new(PAD.x, 0.0, mid)), "{c:?}");

    // The handle through the pad along x, 2 mm off centre in y: its core penetrates. The shallowest
    // way out is +y (the face y ties with the product of the handle with z, and faces win ties),
    // the core's depth being h_y - 2 mm; the witness is the middle of the part of the core over
    // that face.
    let c = capsule_box(&along_x(0.0, 0.002, 0.0), r, hl, &id, pad);
    assert!((c.distance + (PAD.y - 0.002 + r)).abs() < 1e-12, "{c:?}");
    assert!(close(c.normal, DVec3::Y) && close(c.point_b, DVec3::new(0.0, PAD.y, 0.0)), "{c:?}");
    assert!(close(c.point_a, DVec3::new(0.0, 0.002 - r, 0.0)), "{c:?}");
    let f = box_capsule(&id, pad, &along_x(0.0, 0.002, 0.0), r, hl);
    assert!(f.distance == c.distance && f.normal == -c.normal && f.point_a == c.point_b && f.point_b == c.point_a);

    // A zero-length capsule is a sphere, and a sphere with zero radius a point, whatever the pose.
    let mut rng = Rng(8);
    for _ in 0..200 {
        let bx = both(rng.quat(), rng.vec_in(DVec3::splat(0.05))).ours;
        let cp = both(rng.quat(), rng.vec_in(DVec3::splat(0.05))).ours;
        let a = capsule_box(&cp, 0.01, 0.0, &bx, pad);
        let b = sphere_box(cp.pos, 0.01, &bx, pad);
        assert!((a.distance - b.distance).abs() < 1e-12 && close(a.normal, b.normal.to_f64()), "{a:?} {b:?}");
        assert!(close(a.point_a, b.point_a.to_f64()) && close(a.point_b, b.point_b.to_f64()), "{a:?} {b:?}");
        let (p, q) = (sphere_box(cp.pos, 0.0, &bx, pad), point_box(cp.pos, &bx, pad));
        assert!(p.distance == q.distance && p.normal == q.normal && p.point_b == q.point_b, "{p:?} {q:?}");
    }

    // A point at the centre of the pad: the nearest face is the thinnest one.
    let c = point_box(Vec3::zero(), &id, pad);
    assert!(c.distance == -PAD.x && close(c.normal, DVec3::X), "{c:?}");

    // A sphere resting exactly on a face.
    let c = sphere_box(Vec3::new(0.0, PAD.y + 0.01, 0.0), 0.01, &id, pad);
    assert!(c.distance.abs() < 1e-15 && close(c.normal, DVec3::Y), "{c:?}");

    // Crossing cores: depth r_a + r_b along the common perpendicular, here y = z x x.
    let c = capsule_capsule(&id, 0.01, 0.05, &along_x(0.0, 0.0, 0.0), 0.02, 0.05);
    assert!((c.distance + 0.03).abs() < 1e-15 && close(c.normal.abs(), DVec3::Y), "{c:?}");
    assert!(close(c.point_a, -c.normal.to_f64() * 0.01) && close(c.point_b, c.normal.to_f64() * 0.02), "{c:?}");

    // Parallel cores, overlapping over z in [-0.01, 0.05]: the witnesses face each other at its
    // middle.
    let c = capsule_capsule(&id, 0.01, 0.05, &at(0.03, 0.0, 0.04), 0.01, 0.05);
    assert!((c.distance - 0.01).abs() < 1e-15 && close(c.normal, -DVec3::X), "{c:?}");
    assert!(close(c.point_a, DVec3::new(0.01, 0.0, 0.02)) && close(c.point_b, DVec3::new(0.02, 0.0, 0.02)), "{c:?}");

    // A sphere against a capsule, as `contacts` asks for it (a capsule of zero length), off its
    // end.
    let c = capsule_capsule(&at(0.0, 0.0, 0.09), 0.01, 0.0, &id, 0.02, 0.05);
    assert!((c.distance - 0.01).abs() < 1e-15 && close(c.normal, DVec3::Z), "{c:?}");
    assert!(close(c.point_a, DVec3::new(0.0, 0.0, 0.08)) && close(c.point_b, DVec3::new(0.0, 0.0, 0.07)), "{c:?}");
}
