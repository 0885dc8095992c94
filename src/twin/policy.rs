//! The policy the twin simulator runs: an observation in, an action out. The scripted demonstration
//! needs simulator truth (it is made in simulation, knowing where the handle is), so the simulator is
//! passed along; a learned policy reads only the observation.

use crate::task::CabinetEnv;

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
