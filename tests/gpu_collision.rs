//! The WGSL narrow phase (`shaders/collision.wgsl`) against its Rust twin (`src/physics/collision.rs`):
//! one kernel dispatch on a software Vulkan adapter (lavapipe) evaluates thousands of seeded random
//! queries of every pair type, and each answer must agree with the Rust f32 one on the same f32 inputs
//! to rounding.

use glam::{DMat3, DQuat, DVec3};
use simtwin::backend::gpu::shaders::{COLLISION, MATH};
use simtwin::physics::collision::*;
use simtwin::physics::math::{Mat3, Transform, Vec3};

mod common;
use common::{box_size, capsule_size, software, Rng, HANDLE_R};

/// Queries per pair type.
const N: usize = 1000;
/// Words per query: kind, pose A (rotation rows, position), pose B, six sizes, one pad word.
const IN: usize = 32;
/// Words per answer: distance, normal, point_a, point_b.
const OUT: usize = 10;
/// Two smallest candidates of a min-selection closer than this (m) are a near-tie: rounding may pick
/// either on either side.
const TIE: f64 = 1e-6;

const KINDS: [&str; 5] = ["point_box", "sphere_box", "capsule_box", "box_capsule", "capsule_capsule"];

fn pose(q: DQuat, t: DVec3) -> Transform<f32> {
    Transform { rot: Mat3::from_f64(DMat3::from_quat(q)), pos: Vec3::from_f64(t) }
}

fn put_pose(w: &mut [f32], x: &Transform<f32>) {
    for (r, row) in x.rot.rows.iter().enumerate() {
        w[3 * r..3 * r + 3].copy_from_slice(&row.to_array());
    }
    w[9..12].copy_from_slice(&x.pos.to_array());
}

fn get_pose(w: &[f32]) -> Transform<f32> {
    let v = |i: usize| Vec3::new(w[i], w[i + 1], w[i + 2]);
    Transform { rot: Mat3 { rows: [v(0), v(3), v(6)] }, pos: v(9) }
}

/// One query, as the kernel reads it.
struct Query {
    words: [f32; IN],
}

fn query(kind: usize, a: &Transform<f32>, b: &Transform<f32>, sizes: [f64; 6]) -> Query {
    let mut words = [0.0f32; IN];
    words[0] = kind as f32;
    put_pose(&mut words[1..13], a);
    put_pose(&mut words[13..25], b);
    for (k, s) in sizes.iter().enumerate() {
        words[25 + k] = *s as f32;
    }
    Query { words }
}

/// The Rust f32 answer to a query, read from its words exactly as the kernel reads them.
fn rust_answer(w: &[f32]) -> Contact<f32> {
    let (a, b) = (get_pose(&w[1..13]), get_pose(&w[13..25]));
    let s = &w[25..31];
    let h = Vec3::new(s[0], s[1], s[2]);
    match w[0] as usize {
        0 => point_box(a.pos, &b, h),
        1 => sphere_box(a.pos, s[3], &b, h),
        2 => capsule_box(&a, s[3], s[4], &b, h),
        3 => box_capsule(&a, h, &b, s[3], s[4]),
        _ => capsule_capsule(&a, s[0], s[1], &b, s[2], s[3]),
    }
}

fn d64(v: Vec3<f32>) -> DVec3 {
    v.to_f64()
}

/// The two smallest of `v` are within `tol` of each other.
fn two_smallest_tied(mut v: Vec<f64>, tol: f64) -> bool {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v.len() > 1 && v[1] - v[0] < tol
}

/// Where the Rust answer rests on a choice that rounding can flip (the two smallest of a minimum
/// nearly equal, or a branch threshold met to rounding), so that the WGSL may validly pick the other
/// candidate: the nearest face of a point inside a box, the separating axis of a penetrating capsule
/// core, the direction of crossing capsule cores. Evaluated in f64 on the query's f32 words.
fn near_tie(w: &[f32], c: &Contact<f32>) -> bool {
    let (a, b) = (get_pose(&w[1..13]), get_pose(&w[13..25]));
    let s: Vec<f64> = w[25..31].iter().map(|&x| x as f64).collect();
    let h = DVec3::new(s[0], s[1], s[2]);
    let local = |x: &Transform<f32>, p: DVec3| x.rot.to_f64().transpose() * (p - d64(x.pos));
    let world = |x: &Transform<f32>, p: DVec3| x.rot.to_f64() * p + d64(x.pos);
    let faces = |p: DVec3| vec![h.x - p.x.abs(), h.y - p.y.abs(), h.z - p.z.abs()];
    match w[0] as usize {
        0 | 1 => {
            let r = if w[0] as usize == 1 { s[3] } else { 0.0 };
            c.distance as f64 + r <= TIE && two_smallest_tied(faces(local(&b, d64(a.pos))), TIE)
        }
        2 | 3 => {
            let (cap, bx, r, hl) = if w[0] as usize == 2 { (&a, &b, s[3], s[4]) } else { (&b, &a, s[3], s[4]) };
            let z = DVec3::new(0.0, 0.0, hl);
            let (p, q) = (local(bx, world(cap, -z)), local(bx, world(cap, z)));
            let (m, e) = ((p + q) * 0.5, (q - p) * 0.5);
            let mut o = faces(m).iter().zip(e.to_array()).map(|(f, ek)| f + ek.abs()).collect::<Vec<_>>();
            for ax in [DVec3::X, DVec3::Y, DVec3::Z] {
                let l = e.cross(ax);
                if l.length() > 1e-6 * e.length() {
                    let l = l.normalize();
                    o.push(h.x * l.x.abs() + h.y * l.y.abs() + h.z * l.z.abs() - m.dot(l).abs());
                }
            }
            c.distance as f64 + r <= TIE && two_smallest_tied(o, TIE)
        }
        _ => {
            // Crossing cores: the normal's sign follows a difference vector at rounding level.
            let core = c.distance as f64 + s[0] + s[2];
            core.abs() <= TIE
        }
    }
}

fn kernel_source() -> String {
    let kernel = r#"
@group(0) @binding(0) var<storage, read_write> queries: array<f32>;
@group(0) @binding(1) var<storage, read_write> answers: array<f32>;

fn load_pose(base: u32) -> Transform {
    let r0 = vec3<f32>(queries[base], queries[base + 1u], queries[base + 2u]);
    let r1 = vec3<f32>(queries[base + 3u], queries[base + 4u], queries[base + 5u]);
    let r2 = vec3<f32>(queries[base + 6u], queries[base + 7u], queries[base + 8u]);
    // The words hold the Rust rows; WGSL matrices are built from columns.
    return Transform(transpose(mat3x3<f32>(r0, r1, r2)), vec3<f32>(queries[base + 9u], queries[base + 10u], queries[base + 11u]));
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = arrayLength(&answers) / OUT_WORDSu;
    let qi = id.x;
    if (qi >= n) {
        return;
    }
    let base = qi * IN_WORDSu;
    let kind = u32(queries[base]);
    let pa = load_pose(base + 1u);
    let pb = load_pose(base + 13u);
    let s = base + 25u;
    let h = vec3<f32>(queries[s], queries[s + 1u], queries[s + 2u]);
    var c: Contact;
    switch kind {
        case 0u: { c = point_box(pa.pos, pb, h); }
        case 1u: { c = sphere_box(pa.pos, queries[s + 3u], pb, h); }
        case 2u: { c = capsule_box(pa, queries[s + 3u], queries[s + 4u], pb, h); }
        case 3u: { c = box_capsule(pa, h, pb, queries[s + 3u], queries[s + 4u]); }
        default: { c = capsule_capsule(pa, queries[s], queries[s + 1u], pb, queries[s + 2u], queries[s + 3u]); }
    }
    let o = qi * OUT_WORDSu;
    answers[o] = c.distance;
    for (var k = 0u; k < 3u; k++) {
        answers[o + 1u + k] = c.normal[k];
        answers[o + 4u + k] = c.point_a[k];
        answers[o + 7u + k] = c.point_b[k];
    }
}
"#
    .replace("OUT_WORDS", &OUT.to_string())
    .replace("IN_WORDS", &IN.to_string());
    format!("{MATH}\n{COLLISION}\n{kernel}")
}

/// Seeded queries of the five pair types, N each, with separated, shallow and deep cases.
fn queries() -> Vec<Query> {
    let mut rng = Rng(0x5eed_c011);
    let mut out = Vec::with_capacity(5 * N);
    let id = Transform::<f32>::identity();
    for i in 0..N {
        let h = box_size(&mut rng, i);
        let bx = pose(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let p = bx.point(Vec3::from_f64(rng.vec_in(h * 1.5)));
        out.push(query(0, &Transform { pos: p, ..id }, &bx, [h.x, h.y, h.z, 0.0, 0.0, 0.0]));
    }
    for i in 0..N {
        let h = box_size(&mut rng, i);
        let r = if i % 2 == 0 { HANDLE_R } else { rng.range(0.002, 0.05) };
        let bx = pose(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let c = bx.point(Vec3::from_f64(rng.vec_in(h + DVec3::splat(1.5 * r))));
        out.push(query(1, &Transform { pos: c, ..id }, &bx, [h.x, h.y, h.z, r, 0.0, 0.0]));
    }
    for kind in [2, 3] {
        for i in 0..N {
            let h = box_size(&mut rng, i);
            let (r, hl) = capsule_size(&mut rng, i);
            // Alternately spread wide (mostly separated and shallow) and narrow (mostly deep); one in
            // twenty capsules is axis-aligned with its box.
            let spread = if (i / 2) % 2 == 0 { 2.0 } else { 0.8 };
            let bq = rng.quat();
            let bx = pose(bq, rng.vec_in(DVec3::splat(0.1)));
            let local = rng.vec_in((h + DVec3::splat(r)) * spread);
            let cq = if i % 20 == 7 { bq * rng.aligned() } else { rng.quat() };
            let cp = Transform { rot: Mat3::from_f64(DMat3::from_quat(cq)), pos: bx.point(Vec3::from_f64(local)) };
            let sizes = [h.x, h.y, h.z, r, hl, 0.0];
            out.push(if kind == 2 { query(2, &cp, &bx, sizes) } else { query(3, &bx, &cp, sizes) });
        }
    }
    for i in 0..N {
        let (ra, hla) = capsule_size(&mut rng, i);
        let (rb, hlb) = capsule_size(&mut rng, i + 1);
        let pa = pose(rng.quat(), rng.vec_in(DVec3::splat(0.1)));
        let offset = rng.vec_in(DVec3::splat(ra + rb + 0.5 * (hla + hlb)));
        let mut pb = pose(rng.quat(), d64(pa.pos) + offset);
        if i % 64 == 9 {
            // Crossing cores (to rounding): the cross-product normal.
            let (u, w) = (rng.range(-1.0, 1.0) as f32, rng.range(-1.0, 1.0) as f32);
            pb.pos = pa.point(Vec3::new(0.0, 0.0, u * hla as f32)) - pb.rot.mul_vec(Vec3::new(0.0, 0.0, w * hlb as f32));
        }
        out.push(query(4, &pa, &pb, [ra, hla, rb, hlb, 0.0, 0.0]));
    }
    out
}

#[derive(Default, Debug, Clone, Copy)]
struct Stats {
    separated: usize,
    penetrating: usize,
    /// Capsule cores inside the box (`capsule_box`'s separating-axis branch) or crossing each other.
    deep: usize,
    /// Near-ties in the Rust answer (compared like the rest; excused only where they disagree).
    ties: usize,
    /// Near-ties where the WGSL resolved the tie the other way: not compared.
    skipped: usize,
    max_distance_err: f64,
    max_witness_err: f64,
    min_normal_dot: f64,
}

#[test]
fn wgsl_collision_matches_rust() {
    let Some(ctx) = software() else { return };
    let qs = queries();
    let input: Vec<f32> = qs.iter().flat_map(|q| q.words).collect();
    let n = qs.len();
    let start = std::time::Instant::now();
    let out = ctx
        .run_kernel("collision", &kernel_source(), "main", &[&input, &vec![f32::NAN; n * OUT]], n as u32)
        .unwrap_or_else(|e| panic!("{e}"));
    let gpu_time = start.elapsed();
    let got = &out[1];

    let mut stats = [Stats { min_normal_dot: 1.0, ..Default::default() }; 5];
    let mut failures = Vec::new();
    for (qi, q) in qs.iter().enumerate() {
        let kind = q.words[0] as usize;
        let st = &mut stats[kind];
        let r = rust_answer(&q.words);
        let g = &got[qi * OUT..qi * OUT + OUT];
        let v = |k: usize| DVec3::new(g[k] as f64, g[k + 1] as f64, g[k + 2] as f64);
        let (gd, gn, ga, gb) = (g[0] as f64, v(1), v(4), v(7));
        assert!(g.iter().all(|x| x.is_finite()), "{}: query {qi}: non-finite WGSL answer {g:?}", KINDS[kind]);

        let rd = r.distance as f64;
        let radii = match kind {
            1 | 2 | 3 => q.words[28] as f64,
            4 => (q.words[25] + q.words[27]) as f64,
            _ => 0.0,
        };
        if rd > 0.0 {
            st.separated += 1;
        } else {
            st.penetrating += 1;
        }
        if kind >= 2 && rd + radii < TIE {
            st.deep += 1;
        }
        let tied = near_tie(&q.words, &r);
        st.ties += tied as usize;
        let tol = |x: f64| 2e-5 + 1e-5 * x.abs();
        let de = (gd - rd).abs();
        let we = (ga - d64(r.point_a)).length().max((gb - d64(r.point_b)).length());
        let wt = tol(d64(r.point_a).length().max(d64(r.point_b).length()));
        let nd = gn.dot(d64(r.normal));
        if de > tol(rd) || we > wt || nd <= 0.9999 {
            // A near-tie may validly be resolved the other way: excused, and counted.
            if tied {
                st.skipped += 1;
            } else {
                failures.push(format!("{} query {qi}: rust {r:?}, wgsl {g:?}", KINDS[kind]));
            }
            continue;
        }
        st.max_distance_err = st.max_distance_err.max(de);
        st.max_witness_err = st.max_witness_err.max(we);
        st.min_normal_dot = st.min_normal_dot.min(nd);
    }
    eprintln!(
        "gpu_collision: {n} queries on {} in {:.2?} (compile + dispatch); worst |distance|, |witness|, min normal dot: {}",
        ctx.info.name,
        gpu_time,
        KINDS
            .iter()
            .zip(&stats)
            .map(|(k, s)| format!(
                "{k} {:.1e} {:.1e} {:.7} (separated {}, penetrating {}, deep {}, ties {}, skipped {})",
                s.max_distance_err, s.max_witness_err, s.min_normal_dot, s.separated, s.penetrating, s.deep, s.ties, s.skipped
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    assert!(
        failures.is_empty(),
        "{} disagreements, first ones:\n{}",
        failures.len(),
        failures[..failures.len().min(10)].join("\n")
    );

    for (k, s) in KINDS.iter().zip(&stats) {
        assert!(s.skipped * 100 < N, "{k}: {} near-ties skipped (over 1%): {s:?}", s.skipped);
        assert!(s.separated >= N / 5 && s.penetrating >= N / 5, "{k}: regimes not both represented: {s:?}");
    }
    assert!(stats[4].deep >= 10, "capsule_capsule: too few crossing cores: {:?}", stats[4]);
    for k in [2, 3] {
        assert!(stats[k].deep >= N / 5, "{}: the separating-axis branch is under-represented: {:?}", KINDS[k], stats[k]);
    }
}
