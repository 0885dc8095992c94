//! The open-cabinet task of the paper: observations, actions, reward, success, resets, domain
//! randomisation, abstract states and the scripted demonstration, over any batched engine.

pub mod abstract_state;
pub mod config;
pub mod demo;
pub mod env;
pub mod evaluation;
pub mod gpu;
pub mod observation;
pub mod randomization;
pub mod reward;

pub use config::TaskConfig;
pub use env::{CabinetEnv, EpisodeStats, Info, StepOutput};
pub use observation::OBS_DIM;

use crate::physics::Scene;

/// How close to its end stop (m) the drawer counts as fully open. Past it the task is done and pulling
/// on only loads the stop: the force then depends on the stiffness of every part between the arm and
/// the stop, the least certain thing in any model of the scene.
pub const DRAWER_DONE_MARGIN: f64 = 0.01;

/// The drawer at joint positions `q` is open to within [`DRAWER_DONE_MARGIN`] of its travel.
pub fn drawer_fully_open(scene: &Scene<f32>, q: &[f32]) -> bool {
    (q[scene.drawer_dof] as f64) >= scene.tree.dofs[scene.drawer_dof].upper as f64 - DRAWER_DONE_MARGIN
}
