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
