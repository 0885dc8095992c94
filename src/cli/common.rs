//! Pieces several subcommands share.

use crate::backend::{AdapterKind, BackendKind};

/// `--backend` and `--adapter`, for every subcommand that simulates on one device.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct DeviceArgs {
    /// `auto`: a hardware GPU if there is one, else the CPU.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendKind,
    /// With the GPU backend: `software` runs the shaders on a software adapter (lavapipe) on purpose.
    #[arg(long, value_enum, default_value = "hardware")]
    pub adapter: AdapterKind,
}

impl Default for DeviceArgs {
    fn default() -> DeviceArgs {
        DeviceArgs { backend: BackendKind::Auto, adapter: AdapterKind::Hardware }
    }
}

use crate::physics::step::base_transform;
use crate::physics::{control_step, Params, Scene, SolverConfig, State};

/// SplitMix64: a tiny seeded generator for benchmarks and demos (the task's randomisation uses its own
/// counter-based generator).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// A generator for one (environment, step) of a stream, so that parallel callers draw reproducibly.
    pub fn keyed(seed: u64, env: u64, step: u64) -> Rng {
        let mut r = Rng::new(seed ^ env.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ step.wrapping_mul(0xAEF1_7502_108E_F2D9));
        r.next_u64();
        r
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
}

/// The gripper closed on the handle, settled for half a second: the state benchmarks and demos start from.
pub fn grasped_state(scene: &Scene<f32>, params: &Params<f32>, cfg: &SolverConfig) -> State<f32> {
    let roots = [base_transform(&params.robot_base), base_transform(&params.cabinet_base)];
    let (q, _, _) = scene.grasp_configuration(&roots, &scene.reset_configuration(), 0.015);
    let mut s = State::at_rest(&q);
    s.q_target[scene.gripper_dof] = scene.tree.dofs[scene.gripper_dof].lower;
    let steps = (0.5 / cfg.control_dt).ceil() as usize;
    for _ in 0..steps {
        control_step(scene, params, &mut s, cfg.physics_dt() as f32, cfg.substeps).expect("the grasp settles");
    }
    s
}
