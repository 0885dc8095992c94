// Mirror of src/backend/random.rs: Philox 4x32-10 keyed by the seed and counted by (draw, episode, env,
// stream); uniforms from the top 24 bits, normals as the Irwin-Hall sum of twelve uniforms minus six.
// Integer and exact float operations only, so that the CPU and the GPU draw the same bits.

fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let a_lo = a & 0xFFFFu;
    let a_hi = a >> 16u;
    let b_lo = b & 0xFFFFu;
    let b_hi = b >> 16u;
    let lo_lo = a_lo * b_lo;
    let hi_lo = a_hi * b_lo;
    let lo_hi = a_lo * b_hi;
    let hi_hi = a_hi * b_hi;
    let cr = (lo_lo >> 16u) + (hi_lo & 0xFFFFu) + (lo_hi & 0xFFFFu);
    let hi = hi_hi + (hi_lo >> 16u) + (lo_hi >> 16u) + (cr >> 16u);
    let lo = (cr << 16u) | (lo_lo & 0xFFFFu);
    return vec2<u32>(hi, lo);
}

fn philox4x32_10(counter: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    var c = counter;
    var k = key;
    for (var i = 0u; i < 10u; i++) {
        let p0 = mulhilo(0xD2511F53u, c.x);
        let p1 = mulhilo(0xCD9E8D57u, c.z);
        c = vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
        k = k + vec2<u32>(0x9E3779B9u, 0xBB67AE85u);
    }
    return c;
}

struct Draws {
    key: vec2<u32>,
    counter: vec4<u32>,
    block: vec4<u32>,
    used: u32,
}

fn draws_new(seed_lo: u32, seed_hi: u32, env: u32, episode: u32, stream: u32) -> Draws {
    return Draws(vec2<u32>(seed_lo, seed_hi), vec4<u32>(0u, episode, env, stream), vec4<u32>(0u), 4u);
}

fn next_u32(d: ptr<function, Draws>) -> u32 {
    if ((*d).used == 4u) {
        (*d).block = philox4x32_10((*d).counter, (*d).key);
        (*d).counter.x = (*d).counter.x + 1u;
        (*d).used = 0u;
    }
    (*d).used = (*d).used + 1u;
    return (*d).block[(*d).used - 1u];
}

// `uniform` in Rust; WGSL reserves the name for an address space.
fn uniform01(d: ptr<function, Draws>) -> f32 {
    return f32(next_u32(d) >> 8u) * (1.0 / 16777216.0);
}

fn normal(d: ptr<function, Draws>) -> f32 {
    var s = 0.0;
    for (var i = 0u; i < 12u; i++) {
        s += uniform01(d);
    }
    return s - 6.0;
}
