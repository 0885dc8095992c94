//! Soft actor-critic from demonstrations on burn, trained on the simulator's device: the networks, the
//! replay with a permanent demonstration part, the update, the training loop (one skeleton, `run`, with
//! a host-mediated and a device-resident step) and its checkpoints.

#[cfg(feature = "gpu-learner")]
pub mod bridge;
pub mod checkpoint;
pub mod config;
pub mod device;
mod host;
pub mod metrics;
pub mod networks;
pub mod replay;
#[cfg(feature = "gpu-learner")]
mod resident;
mod run;
pub mod sac;
pub mod train;

pub use config::{SacConfig, TrainConfig};
pub use sac::Sac;
