//! The counter-based generator: known-answer vectors of Philox 4x32-10, the 16-bit product against
//! 64-bit arithmetic, the moments of the draws, and the WGSL twin drawing the same bits on the GPU.

mod common;

use simtwin::backend::gpu::shaders;
use simtwin::backend::random::{mulhilo, philox4x32_10, Draws, Stream};

#[test]
fn philox_matches_the_published_known_answers() {
    // Random123's kat_vectors for philox4x32_10.
    assert_eq!(philox4x32_10([0; 4], [0; 2]), [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]);
    assert_eq!(philox4x32_10([u32::MAX; 4], [u32::MAX; 2]), [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd]);
    assert_eq!(
        philox4x32_10([0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344], [0xa4093822, 0x299f31d0]),
        [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1]
    );
}

#[test]
fn mulhilo_equals_64_bit_multiplication() {
    let mut x = 0x1234_5678u32;
    for _ in 0..100_000 {
        x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        let y = x.rotate_left(13) ^ 0xDEAD_BEEF;
        let p = x as u64 * y as u64;
        assert_eq!(mulhilo(x, y), ((p >> 32) as u32, p as u32), "{x:#x} * {y:#x}");
    }
    assert_eq!(mulhilo(u32::MAX, u32::MAX), (0xFFFF_FFFE, 1));
}

#[test]
fn draws_have_the_right_moments_and_differ_by_key() {
    let mut d = Draws::new(7, 3, 0, Stream::Test);
    let n = 200_000;
    let (mut su, mut sn, mut sn2) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..n {
        su += d.uniform() as f64;
        let z = d.normal() as f64;
        sn += z;
        sn2 += z * z;
    }
    assert!((su / n as f64 - 0.5).abs() < 0.005);
    assert!((sn / n as f64).abs() < 0.01, "normal mean {}", sn / n as f64);
    assert!((sn2 / n as f64 - 1.0).abs() < 0.02, "normal variance {}", sn2 / n as f64);
    let first = |seed, env, ep| Draws::new(seed, env, ep, Stream::Reset).next_u32();
    assert_ne!(first(7, 3, 0), first(7, 4, 0));
    assert_ne!(first(7, 3, 0), first(7, 3, 1));
    assert_ne!(first(7, 3, 0), first(8, 3, 0));
    assert_eq!(first(7, 3, 0), first(7, 3, 0));
}

#[test]
fn gpu_draws_the_same_bits() {
    let Some(ctx) = common::software() else { return };
    let threads = 256u32;
    let per = 8usize; // 4 u32 (as bits), 2 uniforms, 2 normals per thread
    let seed: u64 = 0x0123_4567_89AB_CDEF;
    let src = format!(
        "{}\n@group(0) @binding(0) var<storage, read_write> out: array<f32>;\n\
         @compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) {{\n\
           let t = id.x; if (t >= {threads}u) {{ return; }}\n\
           var d = draws_new({}u, {}u, t, t / 7u, 1u);\n\
           for (var i = 0u; i < 4u; i++) {{ out[t * {per}u + i] = bitcast<f32>(next_u32(&d)); }}\n\
           out[t * {per}u + 4u] = uniform01(&d); out[t * {per}u + 5u] = uniform01(&d);\n\
           out[t * {per}u + 6u] = normal(&d); out[t * {per}u + 7u] = normal(&d);\n}}\n",
        shaders::RANDOM,
        seed as u32,
        (seed >> 32) as u32
    );
    let out = ctx.run_kernel("random", &src, "main", &[&vec![0.0; threads as usize * per]], threads).unwrap();
    for t in 0..threads {
        let mut d = Draws::new(seed, t, t / 7, Stream::Reset);
        let mut expect: Vec<u32> = (0..4).map(|_| d.next_u32()).collect();
        expect.extend([d.uniform().to_bits(), d.uniform().to_bits(), d.normal().to_bits(), d.normal().to_bits()]);
        let got: Vec<u32> = out[0][t as usize * per..(t as usize + 1) * per].iter().map(|f| f.to_bits()).collect();
        assert_eq!(got, expect, "thread {t}");
    }
}
