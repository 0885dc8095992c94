//! Soft actor-critic from demonstrations on burn, trained on the simulator's device: the networks, the
//! replay with a permanent demonstration part, the update, the training loop and its checkpoints.

#[cfg(feature = "gpu-learner")]
pub mod bridge;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod networks;
pub mod replay;
#[cfg(feature = "gpu-learner")]
pub mod resident;
pub mod sac;
pub mod train;

pub use config::SacConfig;
pub use sac::Sac;
