//! Pieces several subcommands share.

use crate::backend::{AdapterKind, BackendKind};
use crate::physics::step::base_transform;
use crate::physics::{control_step, Params, Scene, SolverConfig, State};

/// `--wait-for-arm` and `--no-wait`, for the subcommands that run the twin loop with a policy.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct WaitArgs {
    /// The twin waits for the robot: its clock slows while the arm is more than this from the last
    /// command (rad) and on its way, stops at twice it, and stops while the robot's gripper is still
    /// on its way, so that a robot whose servos or gripper lag the twin's is not left behind.
    #[arg(long, default_value_t = crate::twin::looper::WAIT_FOR_ARM)]
    pub wait_for_arm: f64,
    /// The twin runs on the loop's clock whatever the robot does (the paper's loop).
    #[arg(long)]
    pub no_wait: bool,
}

impl WaitArgs {
    /// [`crate::twin::LoopConfig::wait_for_arm`].
    pub fn wait_for_arm(&self) -> anyhow::Result<Option<f64>> {
        anyhow::ensure!(self.wait_for_arm > 0.0, "--wait-for-arm must be positive (rad)");
        Ok((!self.no_wait).then_some(self.wait_for_arm))
    }
}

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

/// The gripper closed on the handle, settled for half a second: the state benchmarks and demos start from.
pub fn grasped_state(scene: &Scene<f32>, params: &Params<f32>, cfg: &SolverConfig) -> anyhow::Result<State<f32>> {
    let roots = [base_transform(&params.robot_base), base_transform(&params.cabinet_base)];
    let (q, _, _) = scene.grasp_configuration(&roots, &scene.reset_configuration(), 0.015);
    let mut s = State::at_rest(&q);
    s.q_target[scene.gripper_dof] = scene.tree.dofs[scene.gripper_dof].lower;
    let steps = (0.5 / cfg.control_dt).ceil() as usize;
    for _ in 0..steps {
        control_step(scene, params, &mut s, cfg.physics_dt() as f32, cfg.substeps)
            .map_err(|e| anyhow::anyhow!("closing the gripper on the handle failed: {e}; check [physics] and the scene"))?;
    }
    Ok(s)
}
