//! Counter-based randomness shared bit for bit by the CPU and the GPU (`shaders/random.wgsl`): Philox
//! 4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011), keyed by the seed and
//! counted by (draw, episode, environment, stream). No state is carried, so a reset on either backend
//! draws the same numbers for the same (seed, env, episode).
//!
//! Only integer operations and exact float operations are used, so both backends agree exactly:
//! uniforms take the top 24 bits (exact in f32), and normals are the Irwin-Hall sum of twelve uniforms
//! minus six (mean 0, variance 1, bounded at +-6) rather than Box-Muller, whose `log` and `cos` are not
//! correctly rounded on GPUs.

const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

/// High and low words of the 64-bit product, from 16-bit halves as the WGSL twin computes it (WGSL has
/// no 64-bit integers); a test checks it against `u64` arithmetic.
pub fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let (a_lo, a_hi) = (a & 0xFFFF, a >> 16);
    let (b_lo, b_hi) = (b & 0xFFFF, b >> 16);
    let lo_lo = a_lo * b_lo;
    let hi_lo = a_hi * b_lo;
    let lo_hi = a_lo * b_hi;
    let hi_hi = a_hi * b_hi;
    let cross = (lo_lo >> 16) + (hi_lo & 0xFFFF) + (lo_hi & 0xFFFF);
    let hi = hi_hi + (hi_lo >> 16) + (lo_hi >> 16) + (cross >> 16);
    let lo = (cross << 16) | (lo_lo & 0xFFFF);
    (hi, lo)
}

pub fn philox4x32_10(mut c: [u32; 4], mut k: [u32; 2]) -> [u32; 4] {
    for _ in 0..10 {
        let (hi0, lo0) = mulhilo(M0, c[0]);
        let (hi1, lo1) = mulhilo(M1, c[2]);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
        k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
    }
    c
}

/// What a draw is for, so that independent quantities never share numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Stream {
    Reset = 1,
    Action = 2,
    Observation = 3,
    /// The learner: replay batches, exploration and reparameterisation noise.
    Replay = 4,
    Explore = 5,
    Policy = 6,
    /// Network initialisation.
    Init = 7,
    /// The Twin-Net: its dataset's beliefs and sensor noise, its minibatches.
    Twin = 8,
    /// Diagnose: the replays that measure how sensitive a replay is to its own initial state.
    Diagnose = 9,
    /// The emulated robot's own sensor drift and noise.
    Emulator = 10,
    Test = 0xFFFF,
}

/// The numbers of one (seed, env, episode, stream), drawn in order.
#[derive(Clone, Debug)]
pub struct Draws {
    key: [u32; 2],
    counter: [u32; 4],
    block: [u32; 4],
    used: usize,
}

impl Draws {
    pub fn new(seed: u64, env: u32, episode: u32, stream: Stream) -> Draws {
        Draws { key: [seed as u32, (seed >> 32) as u32], counter: [0, episode, env, stream as u32], block: [0; 4], used: 4 }
    }

    /// The same numbers from block `block` on (four per block): a stream that needs a fresh, disjoint
    /// range every control step starts at `step * blocks_per_step`.
    pub fn starting_at(mut self, block: u32) -> Draws {
        self.counter[0] = block;
        self.used = 4;
        self
    }

    pub fn next_u32(&mut self) -> u32 {
        if self.used == 4 {
            self.block = philox4x32_10(self.counter, self.key);
            self.counter[0] = self.counter[0].wrapping_add(1);
            self.used = 0;
        }
        self.used += 1;
        self.block[self.used - 1]
    }

    /// Uniform in [0, 1), a multiple of 2^-24.
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Approximately standard normal (Irwin-Hall of twelve uniforms).
    pub fn normal(&mut self) -> f32 {
        let mut s = 0.0f32;
        for _ in 0..12 {
            s += self.uniform();
        }
        s - 6.0
    }
}
