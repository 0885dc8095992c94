//! The policy the twin simulator runs: an observation in, an action out. The scripted demonstration
//! needs simulator truth (it is made in simulation, knowing where the handle is), so the simulator is
//! passed along; a learned policy reads only the observation.

use crate::rl::SacConfig;
use crate::task::{CabinetEnv, TaskConfig};

pub trait Policy {
    fn name(&self) -> String;
    /// The action (the task's action space, one environment) for `obs`.
    fn act(&mut self, obs: &[f32], twin: &mut CabinetEnv) -> anyhow::Result<Vec<f32>>;
}

/// The task's scripted demonstration.
pub struct DemoPolicy;

impl Policy for DemoPolicy {
    fn name(&self) -> String {
        "demo".into()
    }

    fn act(&mut self, _obs: &[f32], twin: &mut CabinetEnv) -> anyhow::Result<Vec<f32>> {
        twin.demo_actions()
    }
}

/// A policy trained with SAC (`simtwin train`): deterministic actions, the squashed Gaussian mean.
pub struct SacPolicy {
    pub sac: crate::rl::Sac,
    pub run: std::path::PathBuf,
}

impl SacPolicy {
    /// The trained actor of run folder `run`, on the learner device beside `twin`; `task` and `sac`: the
    /// run's own sections (its config.toml's `[task]` and `[sac]`).
    pub fn load(run: &std::path::Path, task: &TaskConfig, sac: &SacConfig, twin: &CabinetEnv) -> anyhow::Result<SacPolicy> {
        anyhow::ensure!(
            task.preset == twin.task.preset,
            "--run {}: the policy was trained with the `{:?}` preset, the twin runs `{:?}`; give the run's config (--config {}/config.toml)",
            run.display(),
            task.preset,
            twin.task.preset,
            run.display()
        );
        Ok(SacPolicy { sac: crate::rl::train::load_policy(run, sac, twin)?, run: run.to_path_buf() })
    }
}

impl Policy for SacPolicy {
    fn name(&self) -> String {
        format!("sac ({})", self.run.display())
    }

    fn act(&mut self, obs: &[f32], _twin: &mut CabinetEnv) -> anyhow::Result<Vec<f32>> {
        self.sac.act(obs, true, 0)
    }
}
